"""The vehicle's MAVLink side: the link, the protocol servers and the telemetry, as two scheduled tasks.

`mavlink_rx` drains every endpoint and routes each message to its server (commands, missions,
parameters) and runs their timers; `mavlink_tx` turns the commander's events into STATUSTEXT,
MISSION_ITEM_REACHED, MISSION_CURRENT and HOME_POSITION, and sends whatever each endpoint's stream
table says is due. Neither blocks: the control loop never waits for the network, and a tick with
nothing to do costs one select (receive) and one comparison (transmit).

Two clocks. Simulated time (`now_us`, the tasks' argument) is what messages say and what streams
are paced by. The housekeeping clock (wall time, `housekeeping_clock_us`) is what ground stations
time out and retry by, so the link's peer expiry, the mission server's re-requests and give-up,
the parameter server's pacing, the transfer slice and the heartbeat's at-least-once-a-second run
on it: a vehicle whose simulated time runs at 0.3x or at 50x still looks alive and answers in time.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.commands import FLIGHT_SW_VERSION, RELATIVE_INT_FRAMES, VEHICLE_UID, CommandHandler
from firmware_sim.mavlink.link import Link, Peer
from firmware_sim.mavlink.mission import BROADCAST, MissionServer
from firmware_sim.mavlink.params import ParamServer
from firmware_sim.mavlink.profiles import Profile
from firmware_sim.mavlink.streams import DEFAULT_RATES_HZ, NEVER_US, StreamTable
from firmware_sim.mavlink.telemetry import TelemetryBuilder
from firmware_sim.runtime.scheduler import Task
from slidequad_fc.geodesy import GeodeticPoint, LocalProjection

LINK_RATE_HZ = 250  # both tasks: receive latency and the fastest stream (4 ms)
TRANSFER_SLICE_US = 2_000  # wall time the receive task may spend per tick answering a mission transfer
# the sockets are polled at most this often in wall time (outside transfers): a select is a system
# call of tens of microseconds on a virtual machine, and flat out or in a paced burst the ticks come
# far faster than any ground station talks
RX_POLL_INTERVAL_US = 1_000
STATUSTEXT_MAX_CHARS = 50
_UNBUILT = object()


def monotonic_us() -> int:
    """The default housekeeping clock: the wall clock, monotonic, in integer microseconds."""
    return time.monotonic_ns() // 1000


class MavlinkVehicle:
    """Everything a ground station talks to. `endpoint_kinds` maps each endpoint to "gcs" or "api"
    (which default stream rates it gets: PX4's NORMAL and ONBOARD link modes);
    `housekeeping_clock_us` is the wall clock the protocol timers run on (tests inject a fake)."""

    def __init__(self, firmware, link: Link, endpoint_kinds: dict, profile: Profile, system_id: int,
                 component_id: int = mavlink.MAV_COMP_ID_AUTOPILOT1, on_params_changed: Callable | None = None,
                 on_mission_changed: Callable | None = None,
                 housekeeping_clock_us: Callable[[], int] | None = None):
        self.firmware = firmware
        self.link = link
        self.profile = profile
        self.system_id, self.component_id = system_id, component_id
        self.origin: GeodeticPoint = firmware.origin
        self._clock_us = housekeeping_clock_us or monotonic_us
        self._projection = LocalProjection(self.origin)
        self.mission_server = MissionServer(firmware.missions, system_id, component_id, self._send,
                                            item0_is_home=profile.item0_is_home,
                                            mission_status=firmware.commander.mission_status)
        self.param_server = ParamServer(firmware.store, system_id, component_id, self._send,
                                        on_change=on_params_changed)
        self.commands = CommandHandler(self, self._send)
        self.telemetry = TelemetryBuilder(firmware, self.mission_server, profile, self._projection)
        self._streams = {endpoint: StreamTable(DEFAULT_RATES_HZ[endpoint_kinds[endpoint]])
                         for endpoint in link.endpoints}
        self._next_due_us = self._next_wall_due_us = 0  # of any stream of any endpoint with an audience
        self._peers_version = link.peers_version
        self._next_poll_us = 0  # wall time of the next poll of the sockets
        self._routes = {}  # message type -> (handler, whether its timers run on the housekeeping clock)
        for server, on_wall_clock in ((self.commands, False), (self.mission_server, True), (self.param_server, True)):
            for kind in server.MESSAGE_TYPES:
                self._routes[kind] = (server.handle, on_wall_clock)
        self._mission_generation = firmware.missions.generation
        self._on_mission_changed = on_mission_changed
        self._events: list[tuple] = []
        self._failed_kinds: set[str] = set()
        firmware.event_listeners.append(self._events.append)

    def tasks(self) -> tuple[Task, ...]:
        return (Task("mavlink_rx", self._receive, LINK_RATE_HZ, 500, 20),
                Task("mavlink_tx", self._transmit, LINK_RATE_HZ, 800, 21))

    def close(self) -> None:
        self.link.close()

    # ------------------------------------------------------------------ receive
    def _receive(self, now_us: int) -> None:
        busy = self.mission_server.transfer_in_progress or self.param_server.listing
        if not busy and self._clock_us() < self._next_poll_us:
            return
        received = self._drain(now_us)
        # A mission transfer is one round trip per item: while the peer keeps answering, keep
        # answering it for a bounded slice of wall time instead of one item per tick (a slow peer
        # costs no waiting). The control tasks of this tick have run already (they come first in
        # the table) and the next tick is 4 ms away.
        if self.mission_server.transfer_in_progress:
            deadline_us = self._clock_us() + TRANSFER_SLICE_US
            while received and (remaining_us := deadline_us - self._clock_us()) > 0 \
                    and self.link.wait_readable(remaining_us / 1e6):
                received = self._drain(now_us)
            self.mission_server.update(self._clock_us())
        if self.param_server.listing:
            self.param_server.update(self._clock_us())

    def _drain(self, now_us: int) -> bool:
        """Handle everything that has arrived; whether anything had."""
        wall_us = self._clock_us()
        self._next_poll_us = wall_us + RX_POLL_INTERVAL_US
        received = self.link.poll(wall_us)
        if self.link.peers_version != self._peers_version:  # an endpoint gained or lost its audience
            self._peers_version = self.link.peers_version
            self._next_due_us = 0
        if not received:
            return False
        for msg, peer in received:
            try:
                self._dispatch(msg, peer, now_us, wall_us)
            except Exception as exc:  # SAFETY: a malformed request must not take the flight stack down
                self._report_failure(msg.get_type(), exc)
        generation = self.firmware.missions.generation
        if generation != self._mission_generation:
            self._mission_generation = generation
            if self._on_mission_changed is not None:
                self._on_mission_changed()
        return True

    def _dispatch(self, msg, peer: Peer, now_us: int, wall_us: int) -> None:
        kind = msg.get_type()
        route = self._routes.get(kind)
        if route is not None:
            handler, on_wall_clock = route
            handler(msg, peer, wall_us if on_wall_clock else now_us)
        elif kind == "TIMESYNC" and msg.tc1 == 0:
            self._send(mavlink.MAVLink_timesync_message(now_us * 1000, msg.ts1), peer)
        elif kind == "FILE_TRANSFER_PROTOCOL" and msg.target_system in (0, self.system_id):
            self._send(ftp_nak(msg, self.system_id), peer)
        elif kind == "PING" and msg.target_system == 0:  # a request; answer it to the sender
            self._send(mavlink.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                                    msg.get_srcComponent()), peer)

    def _report_failure(self, kind: str, exc: Exception) -> None:
        """Once per message type: what failed, on stderr and as a STATUSTEXT."""
        if kind in self._failed_kinds:
            return
        self._failed_kinds.add(kind)
        print(f"slidequad: error handling {kind}: {exc!r}", file=sys.stderr)
        self.status_text(mavlink.MAV_SEVERITY_ERROR, f"Internal error on {kind}")

    # ------------------------------------------------------------------ transmit
    def _transmit(self, now_us: int) -> None:
        if self._events:
            events, self._events[:] = list(self._events), []
            for event in events:
                self._forward_event(event, now_us)
        if now_us >= self._next_due_us:
            self._stream(now_us, self._clock_us())
        elif self._next_wall_due_us != NEVER_US and (wall_us := self._clock_us()) >= self._next_wall_due_us:
            self._stream(now_us, wall_us)

    def _stream(self, now_us: int, wall_us: int) -> None:
        """Send what is due on every endpoint with an audience; note when anything next will be.
        A message due on several endpoints in one tick is built once."""
        built = {}
        next_due_us = next_wall_due_us = NEVER_US
        for endpoint, streams in self._streams.items():
            if not endpoint.has_targets:
                continue
            batch = []
            for msg_id in streams.due(now_us, wall_us):
                message = built.get(msg_id, _UNBUILT)
                if message is _UNBUILT:
                    message = built[msg_id] = self.telemetry.build(msg_id, now_us)
                if type(message) is list:
                    batch.extend(message)
                elif message is not None:
                    batch.append(message)
            if batch:
                self.link.send_batch(endpoint, batch)
            next_due_us = min(next_due_us, streams.next_due_us)
            next_wall_due_us = min(next_wall_due_us, streams.next_wall_due_us)
        self._next_due_us, self._next_wall_due_us = next_due_us, next_wall_due_us

    def _forward_event(self, event: tuple, now_us: int) -> None:
        kind = event[0]
        if kind == "status_text":
            self.status_text(event[1], event[2])
        elif kind == "mission_item_reached":
            self._send(mavlink.MAVLink_mission_item_reached_message(event[1]), BROADCAST)
        elif kind == "mission_current":
            self._send(self.mission_server.current_message(), BROADCAST)
        elif kind == "home":
            self._send(self.telemetry.home_position(now_us), BROADCAST)

    # ------------------------------------------------------------------ for the servers
    def _send(self, message, target: Peer | None) -> None:
        self.link.send(message, target)

    def status_text(self, severity: int, text: str, target: Peer | None = BROADCAST) -> None:
        self._send(mavlink.MAVLink_statustext_message(severity, text[:STATUSTEXT_MAX_CHARS].encode()), target)

    def streams_for(self, peer: Peer) -> StreamTable:
        """The stream table of the peer's endpoint, for a request to change or read it."""
        self._next_due_us = 0  # it may change: look at every table on the next tick
        return self._streams[peer.endpoint]

    def message_for_request(self, msg_id: int, now_us: int):
        """What MAV_CMD_REQUEST_MESSAGE answers with, or None (-> UNSUPPORTED)."""
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self.autopilot_version()
        return self.telemetry.build(msg_id, now_us)

    def autopilot_version(self):
        capabilities = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                        | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                        | self.profile.param_encoding_capability)
        return mavlink.MAVLink_autopilot_version_message(capabilities, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8,
                                                         [0] * 8, 0, 0, VEHICLE_UID + self.system_id)

    def ned_of(self, x: float, y: float, z: float, is_int: bool, frame: int | None):
        """A command's position in the local frame; NaN components stay NaN ("keep")."""
        lat = x / 1e7 if is_int else x
        lon = y / 1e7 if is_int else y
        if math.isfinite(lat) != math.isfinite(lon):
            return None
        if math.isfinite(lat) and not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return None
        alt = z
        if math.isfinite(z) and frame in RELATIVE_INT_FRAMES:
            home = self.firmware.commander.home_geodetic or self.origin
            alt = z + home.alt_m
        north, east, down = (math.nan,) * 3
        if math.isfinite(lat):
            north, east, _ = self._projection.to_ned(lat, lon, self.origin.alt_m)
        if math.isfinite(alt):
            down = self.origin.alt_m - alt
        return north, east, down


FTP_OPCODE_NAK = 129
FTP_ERROR_UNKNOWN_COMMAND = 7


def ftp_nak(request, system_id: int):
    """MAVLink FTP is not implemented: NAK every request at once (MAVProxy and QGC then fall back
    to the parameter and mission protocols instead of waiting for their FTP retries)."""
    payload = bytes(request.payload)
    seq = int.from_bytes(payload[0:2], "little")
    session, opcode = payload[2], payload[3]
    header = ((seq + 1) & 0xFFFF).to_bytes(2, "little") + bytes([session, FTP_OPCODE_NAK, 1, opcode, 0, 0]) \
        + bytes(4)
    body = header + bytes([FTP_ERROR_UNKNOWN_COMMAND])
    return mavlink.MAVLink_file_transfer_protocol_message(0, request.get_srcSystem(), request.get_srcComponent(),
                                                          list(body.ljust(251, b"\0")))

