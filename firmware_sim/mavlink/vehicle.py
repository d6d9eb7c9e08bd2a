"""The vehicle's MAVLink side: the link, the protocol servers and the telemetry, as two scheduled tasks.

MavlinkVehicle assembles the pieces and routes what arrives. `mavlink_rx` drains every endpoint
and routes each message to its server (commands, missions, parameters, SETUP_SIGNING, log download) or
answers it itself (TIMESYNC, PING, FTP), passes on to the other links what is not only for this autopilot
(forwarding.py: PX4's or ArduPilot's rules), and runs the servers' timers; `mavlink_tx` sends the messages the
flight code's events call for (event_messages), CURRENT_MODE when the mode has changed
(standard_modes), and whatever each endpoint's stream table says is due (outbound). Neither
blocks: the control loop never waits for the network, and a tick with nothing to do costs one
select (receive) and two comparisons (transmit).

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

from firmware_sim.mavlink.batteries import MavlinkBatteries
from firmware_sim.mavlink.command_position import CommandPositions
from firmware_sim.mavlink.extensions import ProtocolVersion
from firmware_sim.mavlink.commands import CommandHandler
from firmware_sim.mavlink.event_messages import EventMessages
from firmware_sim.mavlink.component_metadata import MAVLINK_MSG_ID_COMPONENT_METADATA, ComponentMetadata
from firmware_sim.mavlink.follow_target import FollowTargetReceiver
from firmware_sim.mavlink.forwarding import FORWARDING
from firmware_sim.mavlink.ftp import FtpServer
from firmware_sim.mavlink.gcs_presence import GcsPresence
from firmware_sim.mavlink.identity import FIRMWARE_VERSION, autopilot_version, protocol_version
from firmware_sim.mavlink.link import Link, Peer
from firmware_sim.mavlink.log_files import MavLogDirectory
from firmware_sim.mavlink.log_transfer import LogTransfer
from firmware_sim.mavlink.manual_control import ManualControlServer
from firmware_sim.mavlink.mission import MissionServer
from firmware_sim.mavlink.outbound import OutboundStreams
from firmware_sim.mavlink.param_pack import ParamPackFile
from firmware_sim.mavlink.params import ParamServer
from firmware_sim.mavlink.profiles import Profile
from firmware_sim.mavlink.service import BROADCAST, statustext_messages
from firmware_sim.mavlink.setpoint_targets import SetpointTargets
from firmware_sim.mavlink.signing import Signing
from firmware_sim.mavlink.standard_modes import AVAILABLE_MODES_ID, CURRENT_MODE_ID, StandardModes
from firmware_sim.mavlink.telemetry import TelemetryBuilder
from firmware_sim.runtime.log_store import ULOG, LogStore
from firmware_sim.runtime.scheduler import Task
from slidequad_fc.events import Event
from slidequad_fc.geodesy import GeodeticPoint, LocalProjection

LINK_RATE_HZ = 250  # both tasks: a 4 ms tick bounds the receive latency and the streams' timing
# wall time the receive task may spend per tick reading, parsing and handling what arrived
# (receive.py): 5 % of a 4 ms tick, room for over a thousand messages a second, and a flood costs
# no more (bench/bench_fuzz.py: about 400 us a tick, the last chunk and its messages included)
RX_BUDGET_US = 200
TRANSFER_SLICE_US = 2_000  # wall time the receive task may spend per tick answering a mission transfer
# the sockets are polled at most this often in wall time (outside transfers): a select is a system
# call of tens of microseconds on a virtual machine, and flat out or in a paced burst the ticks come
# far faster than any ground station talks
RX_POLL_INTERVAL_US = 1_000


def monotonic_us() -> int:
    """The default housekeeping clock: the wall clock, monotonic, in integer microseconds."""
    return time.monotonic_ns() // 1000


class MavlinkVehicle:
    """Everything a ground station talks to. `endpoint_kinds` maps each endpoint to "gcs" or "api"
    (which default stream rates it gets: PX4's NORMAL and ONBOARD link modes);
    `housekeeping_clock_us` is the wall clock the protocol timers run on (tests inject a fake);
    `signing` the MAVLink 2 signing state (default: off until a SETUP_SIGNING turns it on);
    `log_store` the onboard logs log download serves (default: none)."""

    def __init__(self, firmware, link: Link, endpoint_kinds: dict, profile: Profile, system_id: int,
                 component_id: int = mavlink.MAV_COMP_ID_AUTOPILOT1, on_params_changed: Callable | None = None,
                 on_mission_changed: Callable | None = None,
                 housekeeping_clock_us: Callable[[], int] | None = None, signing: Signing | None = None,
                 log_store: LogStore | None = None):
        self.firmware = firmware
        self.link = link
        self.profile = profile
        self.text_listeners: list[Callable[[int, str], None]] = []  # (MAV_SEVERITY, text) of each status text
        self.system_id, self.component_id = system_id, component_id
        origin: GeodeticPoint = firmware.origin
        self._clock_us = housekeeping_clock_us or monotonic_us
        link.set_clock(self._clock_us)  # an impaired link delays on the same wall clock
        self.signing = signing or Signing()
        self.signing.system_id, self.signing.component_id = system_id, component_id
        self.signing.status_text, self.signing.armed = self.status_text, lambda: firmware.armed
        link.sign_with(self.signing)
        commander = firmware.commander
        self.mission_server = MissionServer(firmware.missions, system_id, component_id, self._send,
                                            item0_is_home=profile.item0_is_home,
                                            busy_result=profile.mission_busy_result,
                                            download_during_upload=profile.mission_download_during_upload,
                                            partial_writes=profile.mission_partial_writes,
                                            mission_status=commander.mission_status,
                                            rejects_reserved_params=profile.rejects_reserved_params,
                                            plan_rules=profile.plan_rules)
        self.param_server = ParamServer(firmware.store, system_id, component_id, self._send,
                                        encoding=profile.param_encoding_capability, on_change=on_params_changed,
                                        echo_broadcast=profile.param_set_echo_broadcast,
                                        announce_delay_us=profile.param_announce_delay_us)
        if not profile.announces_calibrations:
            firmware.param_listeners.append(lambda name, _value: self.param_server.note_quiet_change(name))
        self.standard_modes = StandardModes(profile, lambda: commander.nav_state)
        self.component_metadata = ComponentMetadata(firmware.store, FIRMWARE_VERSION)
        self.param_file = ParamPackFile(firmware.store, on_change=on_params_changed)
        log_store = log_store or LogStore(None, ULOG)
        self.ftp = FtpServer(self.component_metadata.files, virtual=(self.param_file,),
                             directories=(MavLogDirectory(log_store),))
        self.telemetry = TelemetryBuilder(firmware, self.mission_server, profile, LocalProjection(origin))
        self.outbound = OutboundStreams(link, endpoint_kinds, self._build, self._clock_us)
        positions = CommandPositions(origin, lambda: commander.home_geodetic)
        self.setpoints = SetpointTargets(system_id, component_id, profile=profile, sink=commander,
                                         estimate=lambda: firmware.bus.latest("vehicle_state"), positions=positions,
                                         status_text=self.status_text)
        self.commands = CommandHandler(
            system_id, component_id, self._send, commander=commander, arm=firmware.arm, disarm=firmware.disarm,
            profile=profile, positions=positions,
            streams_for=self.outbound.table, message_for_request=self._message_for_request,
            status_text=self.status_text, set_current_item=self.mission_server.set_current,
            standard_mode_state=self.standard_modes.standard_mode_state,
            preflight_failures=lambda now_us: firmware.assess_health(now_us).arming_failures,
            inject_failure=firmware.inject_failure, set_actuators=firmware.set_actuators)
        self.log_transfer = LogTransfer(log_store, system_id, component_id, self._send,
                                        self.link.send_batch_to,
                                        clock_us=self._clock_us,
                                        ardupilot=profile.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                        armed=lambda: firmware.armed, status_text=self.status_text)
        self.follow_target = FollowTargetReceiver(profile, origin, commander.follow_target)
        self.manual_control = ManualControlServer(
            system_id, component_id, profile.autopilot, firmware.store, self, instance_of=lambda peer: 1,
            status_text=self.status_text, on_radio_failsafe=self._radio_failsafe)
        self.telemetry.builders[mavlink.MAVLINK_MSG_ID_RC_CHANNELS] = self.manual_control.rc_channels
        self.forwarding = FORWARDING[profile.forwarding](link.endpoints, system_id, component_id)
        self.batteries = MavlinkBatteries(system_id, component_id) if profile.mavlink_batteries else None
        if self.batteries is not None:
            self.telemetry.builders[mavlink.MAVLINK_MSG_ID_BATTERY_STATUS] = self._battery_status
        self._event_messages = EventMessages(self.mission_server.current_message, self.telemetry.home_position)
        self._next_poll_us = 0  # wall time of the next poll of the sockets
        self._routes = {}  # message type -> (handler, whether its timers run on the housekeeping clock)
        self.gcs_presence = GcsPresence(firmware.store, commander.note_data_link)
        servers = [(self.commands, False), (self.mission_server, True), (self.param_server, True),
                   (self.gcs_presence, True), (self.signing, False), (self.setpoints, False),
                   (self.manual_control, False), (self.follow_target, False), (self.log_transfer, True)]
        if self.batteries is not None:
            servers.append((self.batteries, False))
        for server, on_wall_clock in servers:
            for kind in server.MESSAGE_TYPES:
                self._routes[kind] = (server.handle, on_wall_clock)
        self._mission_generation = firmware.missions.generation
        self._on_mission_changed = on_mission_changed
        self._events: list[Event] = []
        self._failed_kinds: set[str] = set()
        firmware.event_listeners.append(self._events.append)

    def tasks(self) -> tuple[Task, ...]:
        return (Task("mavlink_rx", self._receive, LINK_RATE_HZ, 500, 20),
                Task("mavlink_tx", self._transmit, LINK_RATE_HZ, 800, 21))

    def close(self) -> None:
        self.link.close()

    def status_text(self, severity: int, text: str, target: Peer | None = BROADCAST) -> None:
        """STATUSTEXT with MAV_SEVERITY `severity` to `target` (BROADCAST: every peer); each
        `text_listeners` entry hears it too (the onboard log)."""
        for message in statustext_messages(severity, text):
            self._send(message, target)
        for listener in self.text_listeners:
            listener(severity, text)

    # ------------------------------------------------------------------ receive
    def _receive(self, now_us: int) -> None:
        self.gcs_presence.update(self._clock_us())
        self.param_server.update(self._clock_us())  # announces parameter changes, whoever made them
        self.manual_control.update(now_us)
        busy = self.mission_server.transfer_in_progress or self.param_server.listing or self.link.backlogged
        if not busy and self._clock_us() < self._next_poll_us:
            return
        started_us = self._clock_us()
        moved = self.mission_server.items_moved
        self._drain(now_us, RX_BUDGET_US)
        # A mission transfer is one round trip per item: while the peer keeps answering, keep
        # answering it for a bounded slice of wall time instead of one item per tick. The control
        # tasks of this tick have run already (they come first in the table) and the next tick is
        # 4 ms away. Only a transfer that moves keeps the slice going, and the work done stays
        # within the tick's RX_BUDGET_US: a flood, during a transfer or not, gets no more time.
        if self.mission_server.transfer_in_progress:
            spent_us = self._clock_us() - started_us
            deadline_us = started_us + TRANSFER_SLICE_US
            while self.mission_server.items_moved != moved and not self.link.backlogged \
                    and spent_us < RX_BUDGET_US and (remaining_us := deadline_us - self._clock_us()) > 0 \
                    and self.link.wait_readable(remaining_us / 1e6):
                moved = self.mission_server.items_moved
                drain_start_us = self._clock_us()
                self._drain(now_us, RX_BUDGET_US - spent_us)
                spent_us += self._clock_us() - drain_start_us
            self.mission_server.update(self._clock_us())
        self.param_server.update(self._clock_us())  # the list's next entries; a change made just now

    def serve_idle(self, now_us: int, timeout_s: float) -> None:
        """Spend the pacer's idle wall time (`WallPacer.idle_work`) on what arrives, as it arrives:
        a transfer's next request, a command, the rest of a flood's backlog. Returns after `timeout_s`.
        Nothing arriving changes nothing, so a flight without ground stations is the same flight."""
        deadline_us = self._clock_us() + int(timeout_s * 1e6)
        while (remaining_us := deadline_us - self._clock_us()) > 0:
            if not self.link.wait_readable(remaining_us / 1e6):
                continue
            self._drain(now_us, remaining_us)
            if self.mission_server.transfer_in_progress:
                self.mission_server.update(self._clock_us())
            if self.param_server.listing:
                self.param_server.update(self._clock_us())

    def serve_pending(self, now_us: int, max_passes: int = 64) -> None:
        """Handle what has arrived, at simulated time `now_us`, without waiting and without a budget:
        a stepped vehicle's pause (firmware_sim/stepping), which answers its ground stations between
        two steps. At most `max_passes` reads of the sockets, so a flood cannot hold the pause forever."""
        for _ in range(max_passes):
            if not self.link.wait_readable(0.0):
                break
            self._drain(now_us, None)
        if self.mission_server.transfer_in_progress:
            self.mission_server.update(self._clock_us())
        self.param_server.update(self._clock_us())

    def _drain(self, now_us: int, budget_us: int | None) -> None:
        """Handle what has arrived, within `budget_us` of wall time (None: all of it)."""
        wall_us = self._clock_us()
        self._next_poll_us = wall_us + RX_POLL_INTERVAL_US

        def handle(msg, peer: Peer) -> None:
            for step in (self._dispatch, self._forward):
                try:
                    step(msg, peer, now_us, wall_us)
                except Exception as exc:  # SAFETY: a malformed request must not take the flight stack down
                    self._report_failure(msg.get_type(), exc)

        received = self.link.poll(wall_us, budget_us, deliver=handle)
        self.outbound.check_audience()
        if received and self.firmware.missions.generation != self._mission_generation:
            self._mission_generation = self.firmware.missions.generation
            if self._on_mission_changed is not None:
                self._on_mission_changed()

    def _dispatch(self, msg, peer: Peer, now_us: int, wall_us: int) -> None:
        kind = msg.get_type()
        route = self._routes.get(kind)
        if route is not None:
            handler, on_wall_clock = route
            handler(msg, peer, wall_us if on_wall_clock else now_us)
        elif kind == "TIMESYNC" and msg.tc1 == 0:
            self._send(mavlink.MAVLink_timesync_message(now_us * 1000, msg.ts1), peer)
        elif kind == "FILE_TRANSFER_PROTOCOL" and msg.target_system in (0, self.system_id):
            self.link.send_batch_to(peer, self.ftp.replies(msg))  # a burst in as few datagrams as hold it
        elif kind == "PING" and msg.target_system == 0:  # a request; answer it to the sender
            self._send(mavlink.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                                    msg.get_srcComponent()), peer)

    def _forward(self, msg, peer: Peer, now_us: int, wall_us: int) -> None:
        self.forwarding.forward(msg, peer)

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
                for message in self._event_messages.messages(event, now_us):
                    self._send(message, BROADCAST)
        current_mode = self.standard_modes.current_mode_if_changed()
        if current_mode is not None:
            self._send(current_mode, BROADCAST)
        self.outbound.send_due(now_us)
        if self.log_transfer.busy:  # a log download streams at the link's pace, within its share of the tick
            self.log_transfer.send_due()
        if self.link.impaired:  # delayed datagrams go out when due, traffic or not
            self.link.flush(self._clock_us())

    # ------------------------------------------------------------------ the pilot's input
    def manual_input(self, now_us: int, sample, source) -> None:
        self.firmware.commander.manual_input(now_us, sample, source)

    def select_mode(self, now_us: int, custom_mode: int) -> None:
        self.commands.select_custom_mode(now_us, custom_mode)

    def _radio_failsafe(self, now_us: int, failing: bool) -> None:
        self.firmware.commander.note_radio_failsafe(now_us, failing)

    # ------------------------------------------------------------------ for the servers
    def _send(self, message, target: Peer | None) -> None:
        self.link.send(message, target)

    def _build(self, msg_id: int, now_us: int):
        """A streamed message: the telemetry's, or CURRENT_MODE."""
        if msg_id == CURRENT_MODE_ID:
            return self.standard_modes.current_mode()
        return self.telemetry.build(msg_id, now_us)

    def _battery_status(self, now_us: int) -> list:
        """The vehicle's own battery (id 0) and those other components report (batteries.py)."""
        own = self.telemetry.battery_status(now_us)
        return ([own] if own is not None else []) + self.batteries.messages(now_us)

    def _message_for_request(self, msg_id: int, now_us: int, params=()):
        """What MAV_CMD_REQUEST_MESSAGE answers with, or None (-> UNSUPPORTED); `params`: its
        param2 on, the message-specific ones (AVAILABLE_MODES: param2 the mode index, 0 all)."""
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return autopilot_version(self.profile, self.system_id)
        if msg_id == ProtocolVersion.id:
            return protocol_version()
        if msg_id == MAVLINK_MSG_ID_COMPONENT_METADATA:
            return self.component_metadata.message(now_us)
        if msg_id == AVAILABLE_MODES_ID:
            index = params[0] if params and math.isfinite(params[0]) else 0  # unset (NaN, MAVSDK): all
            return self.standard_modes.available_modes(int(index))
        return self._build(msg_id, now_us)
