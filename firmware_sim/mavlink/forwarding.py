"""MAVLink forwarding between the vehicle's links: PX4's `mavlink start -f` or ArduPilot's routing.

A companion, a camera or a smart battery on one link talks to a ground station or a MAVSDK app on
another through the autopilot. What arrives on a forwarding endpoint and is not only for this
autopilot goes out again on the other forwarding endpoints, never back to the one it came from, as
the bytes that arrived (signature and sequence number included): nothing is decoded beyond what
the receive path has parsed already, nothing is re-encoded. Forwarded packets are not written to
the telemetry log a second time (their arrival is).

Where it goes is decided from the targets the message carries (its `target_system` and
`target_component` fields; none: a broadcast) and from the components each endpoint has heard from:

- `Px4Forwarding` (mavlink_main's forward_message): SETUP_SIGNING is never forwarded; a message
  addressed exactly to this autopilot (system and component) is kept; HEARTBEAT is forwarded
  (MAV_HB_FORW_EN's default). Every other forwarding endpoint gets it if it has heard from the
  target: any component at all for a system broadcast (target system 0), else one of the target
  system, of the target component unless that is 0 (the receiver's component_was_seen, at most
  MAX_COMPONENTS_SEEN remembered per endpoint).
- `ArduPilotForwarding` (GCS_MAVLink's MAVLink_routing): routes are learned from every sender but
  ourselves (and system 0), at most MAX_ROUTES for the whole vehicle; RADIO, RADIO_STATUS and
  ADSB_VEHICLE are not forwarded; a HEARTBEAT goes to every other endpoint that is not a route to
  its sender; a message addressed to this autopilot alone is kept; any other goes to each endpoint
  with a route matching its target (every route for a system broadcast; a route of the target
  system for a component broadcast, or whatever its component when the system is not ours).
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

MAX_COMPONENTS_SEEN = 16  # PX4: MavlinkReceiver's component states per link
MAX_ROUTES = 20  # ArduPilot: MAVLINK_MAX_ROUTES
MAVLINK_MSG_ID_RADIO = 166  # ardupilotmega's RADIO (the common dialect does not define it)
_ARDUPILOT_KEPT = frozenset({MAVLINK_MSG_ID_RADIO, mavlink.MAVLINK_MSG_ID_RADIO_STATUS,
                             mavlink.MAVLINK_MSG_ID_ADSB_VEHICLE})
_NO_TARGET = -1


def _targets(msg) -> tuple[int, int]:
    """(target system, target component) of `msg`, -1 for a field it does not have."""
    return getattr(msg, "target_system", _NO_TARGET), getattr(msg, "target_component", _NO_TARGET)


class Px4Forwarding:
    """PX4's rules between the endpoints whose `forwarding` is on; `forward(msg, peer)` for each
    message received (in the receive budget)."""

    def __init__(self, endpoints, system_id: int, component_id: int):
        self._endpoints = [endpoint for endpoint in endpoints if endpoint.forwarding]
        self._seen: dict[object, set[tuple[int, int]]] = {endpoint: set() for endpoint in self._endpoints}
        self._system_id, self._component_id = system_id, component_id

    def forward(self, msg, peer) -> None:
        source = peer.endpoint
        seen = self._seen.get(source)
        if seen is None or len(self._endpoints) < 2:
            return
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if sender not in seen and len(seen) < MAX_COMPONENTS_SEEN:
            seen.add(sender)
        if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_SETUP_SIGNING:
            return
        target_system, target_component = _targets(msg)
        target_system, target_component = max(target_system, 0), max(target_component, 0)
        if target_system == self._system_id and target_component == self._component_id:
            return
        packet = None
        for endpoint in self._endpoints:
            if endpoint is not source and self._has_seen(endpoint, target_system, target_component):
                packet = packet or bytes(msg.get_msgbuf())
                endpoint.forward(packet)

    def _has_seen(self, endpoint, system_id: int, component_id: int) -> bool:
        seen = self._seen[endpoint]
        if system_id == 0:
            return bool(seen)
        return any(s == system_id and component_id in (0, c) for s, c in seen)


class ArduPilotForwarding:
    """ArduPilot's MAVLink routing between the endpoints whose `forwarding` is on."""

    def __init__(self, endpoints, system_id: int, component_id: int):
        self._endpoints = [endpoint for endpoint in endpoints if endpoint.forwarding]
        self._routes: list[tuple[int, int, object]] = []  # (system, component, endpoint), learned
        self._system_id, self._component_id = system_id, component_id

    def forward(self, msg, peer) -> None:
        source = peer.endpoint
        if source not in self._endpoints:
            return
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if sender == (self._system_id, self._component_id):
            return  # our own messages looped back
        self._learn(sender, source)
        msg_id = msg.get_msgId()
        if msg_id in _ARDUPILOT_KEPT:
            return
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            known = {endpoint for s, c, endpoint in self._routes if (s, c) == sender}
            self._send(msg, [endpoint for endpoint in self._endpoints
                             if endpoint is not source and endpoint not in known])
            return
        target_system, target_component = _targets(msg)
        broadcast_system = target_system in (0, _NO_TARGET)
        broadcast_component = target_component in (0, _NO_TARGET)
        ours = broadcast_system or target_system == self._system_id
        if ours and not broadcast_system and not broadcast_component and target_component == self._component_id:
            return  # it can only be for us
        chosen = []
        for system_id, component_id, endpoint in self._routes:
            if endpoint is source or endpoint in chosen:
                continue
            if broadcast_system or (target_system == system_id
                                    and (broadcast_component or target_component == component_id or not ours)):
                chosen.append(endpoint)
        self._send(msg, chosen)

    def _learn(self, sender: tuple[int, int], endpoint) -> None:
        if sender[0] == 0 or len(self._routes) >= MAX_ROUTES:
            return
        route = (*sender, endpoint)
        if route not in self._routes:
            self._routes.append(route)

    @staticmethod
    def _send(msg, endpoints) -> None:
        if endpoints:
            packet = bytes(msg.get_msgbuf())
            for endpoint in endpoints:
                endpoint.forward(packet)


FORWARDING = {"px4": Px4Forwarding, "ardupilot": ArduPilotForwarding}
