"""QGroundControl's fly-view actions put on the wire as QGC puts them, played by pymavlink.

Only MAVLink crosses this boundary (nothing here imports the emulator). What QGC sends, and how it
waits, is QGC's own (summarised with its sources in the issue-10 research; QGC 2024-25:
src/Vehicle/MavCommandQueue.cc, Vehicle.cc, src/FirmwarePlugin/FirmwarePlugin.cc,
PX4/PX4FirmwarePlugin.cc, APM/APMFirmwarePlugin.cc, APM/ArduCopterFirmwarePlugin.cc,
src/MissionManager/PlanManager.cc):

- Commands (MavCommandQueue): COMMAND_LONG / COMMAND_INT to the autopilot component; QGC waits
  ACK_TIMEOUT_S for the COMMAND_ACK, matched by (sending component, command). Only
  RETRIED_COMMANDS are sent again, MAX_TRIES in all, with confirmation = try - 1; every other
  command (arm, takeoff, reposition, DO_SET_MODE ...) goes once and, unanswered, ends as
  NO_RESPONSE. IN_PROGRESS keeps the entry waiting, with no further tries. The same command again
  while one is pending is refused locally (LOCAL_REFUSAL), never sent.
- Mode changes (`_setFlightModeAndValidate`): nothing if the HEARTBEAT already shows the mode, else
  up to MODE_TRIES attempts, each one request and MODE_POLLS x POLL_S of watching the HEARTBEAT.
  PX4: the SET_MODE message (the heartbeat's base_mode with the custom-mode flag, custom_mode);
  ArduPilot: DO_SET_MODE 1, mode.
- Arming (`_armVehicleAndValidate`): one ARM (QGC never retries arming), then ARM_POLLS x POLL_S
  watching the armed flag.
- Mission upload (PlanManager): MISSION_COUNT, sent again up to PLAN_MAX_TRIES times while no
  request arrives within PLAN_ACK_TIMEOUT_S; each MISSION_REQUEST(_INT) answered with its
  MISSION_ITEM_INT (frame GLOBAL_RELATIVE_ALT), until the MISSION_ACK.

Every wait is on this machine's clock, as QGC's timers are, while the vehicle may run faster than
real time: when something happened in the vehicle's time is read from its time_boot_ms (the
newest one received), so tests can state the vehicle's timings without timing the wall clock.
The connection also sends QGC's 1 Hz GCS heartbeat.
"""

from __future__ import annotations

import math
import os
import time
from abc import ABC, abstractmethod
from collections import Counter
from dataclasses import dataclass, field
from typing import NamedTuple

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavextra, mavutil  # noqa: E402  (after choosing the protocol version)

from gcs_scripts.mission_client import item_message  # noqa: E402
from gcs_scripts.plan_files import PlanItem  # noqa: E402

mavlink = mavutil.mavlink
if mavlink.WIRE_PROTOCOL_VERSION != "2.0":
    raise ImportError("pymavlink was imported before MAVLINK20 was set: import qgc_sequences first")

ACK_TIMEOUT_S = 1.2                     # MavCommandQueue::_ackTimeoutMSecs
RETRIED_COMMANDS = frozenset({mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, mavlink.MAV_CMD_REQUEST_MESSAGE,
                              mavlink.MAV_CMD_PREFLIGHT_STORAGE, mavlink.MAV_CMD_RUN_PREARM_CHECKS})
MAX_TRIES = 3                           # MavCommandQueue kMaxRetryCount
MODE_TRIES, MODE_POLLS = 3, 13          # _setFlightModeAndValidate
ARM_POLLS = 15                          # _armVehicleAndValidate
POLL_S = 0.1
PLAN_ACK_TIMEOUT_S, PLAN_MAX_TRIES = 1.5, 5  # PlanManager::_ackTimeoutMilliseconds, _maxRetryCount
PLAN_POLL_S = 0.01                      # how often the upload looks for the vehicle's next request (QGC: at once)
GCS_HEARTBEAT_S = 1.0
QGC_SYSTEM_ID, QGC_COMPONENT_ID = 255, mavlink.MAV_COMP_ID_MISSIONPLANNER
AUTOPILOT_COMPONENT = mavlink.MAV_COMP_ID_AUTOPILOT1

NO_RESPONSE = -1    # QGC's MavCmdResultFailureNoResponseToCommand, where a MAV_RESULT would be
LOCAL_REFUSAL = -2  # "Waiting on previous response to same command": not sent

# PX4 custom_mode = main << 16 | sub << 24 (QGC px4_custom_mode.h), by QGC's mode names
PX4_MODES = {"Takeoff": 0x2040000, "Hold": 0x3040000, "Mission": 0x4040000, "Return": 0x5040000,
             "Land": 0x6040000}
# ArduCopter's Mode::Number, by QGC's names
ARDUCOPTER_MODES = {"Stabilize": 0, "Auto": 3, "Guided": 4, "Loiter": 5, "RTL": 6, "Land": 9, "Brake": 17}
DO_REPOSITION_CHANGE_MODE = 1  # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
NAN = math.nan


class QgcError(AssertionError):
    """The vehicle did not let a QGC action happen the way QGC expects (what QGC would pop up)."""


@dataclass
class PendingCommand:
    """One entry of QGC's command queue; `result` is set once it is answered or given up."""

    command: int
    is_int: bool
    params: tuple
    frame: int = 0
    max_tries: int = 1
    tries: int = 0
    sent_at_s: float = 0.0
    result: int | None = None
    answered_sim_s: float = math.nan  # the vehicle's time when the ACK came


@dataclass
class Sample:
    """One GLOBAL_POSITION_INT, in SI units, at the vehicle's time."""

    sim_s: float
    lat_deg: float
    lon_deg: float
    amsl_m: float
    relative_m: float
    ground_speed_m_s: float
    climb_m_s: float


@dataclass
class Change:
    sim_s: float
    value: int


class Ack(NamedTuple):
    command: int
    result: int
    sim_s: float


@dataclass
class Record:
    """Everything seen from the vehicle, in order, for the tests to read after (or during) an action."""

    samples: list[Sample] = field(default_factory=list)
    modes: list[Change] = field(default_factory=list)          # HEARTBEAT custom_mode, as it changed
    armed: list[Change] = field(default_factory=list)          # 0/1, as it changed
    landed: list[Change] = field(default_factory=list)         # EXTENDED_SYS_STATE landed_state, as it changed
    reached: list[Change] = field(default_factory=list)        # MISSION_ITEM_REACHED seq (repeats folded)
    acks: list[Ack] = field(default_factory=list)               # every COMMAND_ACK, in or not in the queue
    texts: list[str] = field(default_factory=list)


def _changed(history: list[Change], sim_s: float, value: int) -> None:
    if not history or history[-1].value != value:
        history.append(Change(sim_s, value))


class Qgc(ABC):
    """One QGC connected to one vehicle: the transport and the firmware-independent fly-view pieces;
    the firmware plugins below add how modes are requested and their own actions."""

    AUTOPILOT: int  # the MAV_AUTOPILOT the plugin is for

    def __init__(self, url: str, timeout_s: float = 30.0):
        self.master = mavutil.mavlink_connection(url, source_system=QGC_SYSTEM_ID, source_component=QGC_COMPONENT_ID)
        self.record = Record()
        self.sim_s = 0.0
        self.heartbeat = None
        self.landed_state = mavlink.MAV_LANDED_STATE_UNDEFINED
        self.position: Sample | None = None
        self.home_amsl_m: float | None = None
        self.home_lat_lon: tuple[float, float] | None = None
        self.mission_current = -1
        self.capabilities = 0
        self.received: Counter = Counter()  # messages from the autopilot, by type
        self.latest: dict = {}              # the newest of each type
        self._pending: dict[int, PendingCommand] = {}
        self._mission_replies: list = []
        self._next_heartbeat_s = 0.0
        self.target_system = 0
        deadline = time.monotonic() + timeout_s
        while self.heartbeat is None:
            if time.monotonic() > deadline:
                self.master.close()
                raise QgcError(f"no autopilot heartbeat on {url} within {timeout_s:g} s")
            self.pump(0.2)
        if self.heartbeat.autopilot != self.AUTOPILOT:
            self.master.close()
            raise QgcError(f"{type(self).__name__} is for autopilot {self.AUTOPILOT}, the vehicle is "
                           f"{self.heartbeat.autopilot}")
        # what QGC asks for first on connecting (InitialConnectStateMachine): the capabilities
        version = self.request_message(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION")
        self.capabilities = version.capabilities

    def close(self) -> None:
        self.master.close()

    # ------------------------------------------------------------------ receiving
    def pump(self, duration_s: float = 0.0) -> None:
        """Receive (and keep QGC's timers going) for `duration_s` wall seconds; 0: what has arrived."""
        deadline = time.monotonic() + duration_s
        while True:
            self._tick()
            remaining = deadline - time.monotonic()
            msg = self.master.recv_match(blocking=remaining > 0, timeout=min(max(remaining, 0.0), 0.02))
            if msg is not None:
                self._handle(msg)
            elif remaining <= 0:
                return

    def wait(self, condition, timeout_s: float, what: str):
        """Receive until `condition()` is truthy (returned), at most `timeout_s` wall seconds."""
        deadline = time.monotonic() + timeout_s
        while True:
            value = condition()
            if value:
                return value
            if time.monotonic() > deadline:
                raise QgcError(f"{what}: not within {timeout_s:g} s wall; {self.describe()}")
            self.pump(0.05)

    def fresh(self, *kinds: str, timeout_s: float = 10.0) -> None:
        """Until a new message of each of `kinds` has arrived (state read after this is current)."""
        before = {kind: self.received[kind] for kind in kinds}
        self.wait(lambda: all(self.received[kind] > count for kind, count in before.items()), timeout_s,
                  f"new {', '.join(kinds)}")

    def describe(self) -> str:
        """The vehicle's state as QGC shows it, for failure messages."""
        p = self.position
        where = "no position" if p is None else f"rel alt {p.relative_m:.2f} m, AMSL {p.amsl_m:.2f} m, " \
                                                f"ground speed {p.ground_speed_m_s:.2f} m/s"
        return (f"t={self.sim_s:.1f} s, mode {self.custom_mode:#x}, armed {self.armed}, landed state "
                f"{self.landed_state}, {where}, mission current {self.mission_current}, "
                f"acks {[(a.command, a.result) for a in self.record.acks[-6:]]}, texts {self.record.texts[-6:]}")

    @property
    def custom_mode(self) -> int:
        return self.heartbeat.custom_mode

    @property
    def armed(self) -> bool:
        return bool(self.heartbeat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def _tick(self) -> None:
        now = time.monotonic()
        if now >= self._next_heartbeat_s:
            self.master.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._next_heartbeat_s = now + GCS_HEARTBEAT_S
        for entry in list(self._pending.values()):
            if now - entry.sent_at_s < ACK_TIMEOUT_S:
                continue
            if entry.tries < entry.max_tries:
                self._transmit(entry)
            else:
                entry.result = NO_RESPONSE
                del self._pending[entry.command]

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if msg.get_srcComponent() != AUTOPILOT_COMPONENT or (self.target_system
                                                             and msg.get_srcSystem() != self.target_system):
            return
        if hasattr(msg, "time_boot_ms"):
            self.sim_s = max(self.sim_s, msg.time_boot_ms / 1000.0)
        self.received[kind] += 1
        self.latest[kind] = msg
        record = self.record
        if kind == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS:
                return
            if self.heartbeat is None:
                self.target_system = msg.get_srcSystem()
            self.heartbeat = msg
            _changed(record.modes, self.sim_s, msg.custom_mode)
            _changed(record.armed, self.sim_s, int(self.armed))
        elif kind == "GLOBAL_POSITION_INT":
            self.position = Sample(self.sim_s, msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0,
                                   msg.relative_alt / 1000.0, math.hypot(msg.vx, msg.vy) / 100.0, -msg.vz / 100.0)
            record.samples.append(self.position)
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
            _changed(record.landed, self.sim_s, msg.landed_state)
        elif kind == "HOME_POSITION":
            self.home_amsl_m = msg.altitude / 1000.0
            self.home_lat_lon = (msg.latitude / 1e7, msg.longitude / 1e7)
        elif kind == "MISSION_CURRENT":
            self.mission_current = msg.seq
        elif kind == "MISSION_ITEM_REACHED":
            _changed(record.reached, self.sim_s, msg.seq)
        elif kind == "STATUSTEXT":
            record.texts.append(msg.text)
        elif kind == "COMMAND_ACK":
            record.acks.append(Ack(msg.command, msg.result, self.sim_s))
            self._on_ack(msg)
        elif kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"):
            if msg.target_system in (0, QGC_SYSTEM_ID):
                self._mission_replies.append(msg)

    # ------------------------------------------------------------------ commands (MavCommandQueue)
    def send_command(self, command: int, *params: float, is_int: bool = False, frame: int = 0) -> PendingCommand:
        """Queue a command as QGC does (unset params 0.0); it is answered while receiving."""
        entry = PendingCommand(command, is_int, tuple(params) + (0.0,) * (7 - len(params)), frame,
                               max_tries=MAX_TRIES if command in RETRIED_COMMANDS else 1)
        if command in self._pending:
            entry.result = LOCAL_REFUSAL
            return entry
        self._pending[command] = entry
        self._transmit(entry)
        return entry

    def result_of(self, entry: PendingCommand) -> int:
        """Receive until QGC has a result for `entry` (its timeouts bound the wait)."""
        bound_s = (MAX_TRIES + 1) * ACK_TIMEOUT_S + 30.0  # IN_PROGRESS restarts the timer; 30 s is plenty
        self.wait(lambda: entry.result is not None, bound_s, f"a result for command {entry.command}")
        return entry.result

    def command(self, command: int, *params: float, is_int: bool = False, frame: int = 0) -> int:
        return self.result_of(self.send_command(command, *params, is_int=is_int, frame=frame))

    def _transmit(self, entry: PendingCommand) -> None:
        p = entry.params
        if entry.is_int:  # x, y: degrees * 1e7 (params 5, 6); z = param 7
            x, y = (int(round(v * 1e7)) if math.isfinite(v) else 0 for v in p[4:6])
            self.master.mav.command_int_send(self.target_system, AUTOPILOT_COMPONENT, entry.frame, entry.command,
                                             0, 0, *p[:4], x, y, p[6])
        else:
            self.master.mav.command_long_send(self.target_system, AUTOPILOT_COMPONENT, entry.command, entry.tries,
                                              *p)
        entry.tries += 1
        entry.sent_at_s = time.monotonic()

    def _on_ack(self, msg) -> None:
        entry = self._pending.get(msg.command)
        if entry is None:
            return  # QGC: "Ack not in list" (PX4's ACK for a SET_MODE, say)
        if msg.result == mavlink.MAV_RESULT_IN_PROGRESS:
            entry.max_tries, entry.sent_at_s = 1, time.monotonic()
            return
        entry.result, entry.answered_sim_s = msg.result, self.sim_s
        del self._pending[msg.command]

    def request_message(self, msg_id: int, name: str):
        """REQUEST_MESSAGE (a retried command); the message it brings."""
        before = self.received[name]
        result = self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, msg_id)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise QgcError(f"REQUEST_MESSAGE {name}: result {result}")
        self.wait(lambda: self.received[name] > before, ACK_TIMEOUT_S, f"{name} after REQUEST_MESSAGE")
        return self.latest[name]

    # ------------------------------------------------------------------ modes and arming
    @abstractmethod
    def _request_mode(self, custom_mode: int) -> None:
        """Send one request for `custom_mode` (the plugin's way)."""

    def set_flight_mode_and_validate(self, custom_mode: int) -> bool:
        """`_setFlightModeAndValidate`: True once a HEARTBEAT shows the mode."""
        if self.custom_mode == custom_mode:
            return True
        for _ in range(MODE_TRIES):
            self._request_mode(custom_mode)
            if self._poll(lambda: self.custom_mode == custom_mode, MODE_POLLS):
                return True
        return False

    def arm_vehicle_and_validate(self) -> bool:
        """`_armVehicleAndValidate`: one ARM, True once a HEARTBEAT shows the vehicle armed."""
        if self.armed:
            return True
        self.send_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        return self._poll(lambda: self.armed, ARM_POLLS)

    def _poll(self, condition, polls: int, interval_s: float = POLL_S) -> bool:
        """QGC's validation loops: `polls` times, wait `interval_s`, then look."""
        for _ in range(polls):
            self.pump(interval_s)
            if condition():
                return True
        return False

    def arm(self) -> int:
        """The Arm slider: COMPONENT_ARM_DISARM 1 (`Vehicle::setArmed`); the ACK's result."""
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def disarm(self) -> int:
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)

    # ------------------------------------------------------------------ shared fly-view actions
    def go_to_location(self, lat_deg: float, lon_deg: float) -> int:
        """"Go to location": COMMAND_INT DO_REPOSITION in MAV_FRAME_GLOBAL at the current AMSL altitude
        (the vehicle declares COMMAND_INT; QGC checks)."""
        if not self.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT:
            raise QgcError("the vehicle does not declare MAV_PROTOCOL_CAPABILITY_COMMAND_INT")
        return self.command(mavlink.MAV_CMD_DO_REPOSITION, -1, DO_REPOSITION_CHANGE_MODE, 0, NAN, lat_deg, lon_deg,
                            self.amsl_m(), is_int=True, frame=mavlink.MAV_FRAME_GLOBAL)

    def change_speed(self, ground_speed_m_s: float) -> int:
        """"Change speed" (multirotor): DO_CHANGE_SPEED ground speed, m/s, throttle unchanged, absolute."""
        return self.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, ground_speed_m_s, -1, 0, NAN, NAN, NAN)

    def amsl_m(self) -> float:
        """The vehicle's AMSL altitude as QGC knows it (GLOBAL_POSITION_INT)."""
        if self.position is None:
            raise QgcError("vehicle position not known")
        return self.position.amsl_m

    def upload_mission(self, items: list[PlanItem]) -> int:
        """PlanManager's upload; returns the MISSION_ACK type."""
        self._mission_replies.clear()
        holder = _Target(self.target_system)
        polls = round(PLAN_ACK_TIMEOUT_S / PLAN_POLL_S)
        for _ in range(PLAN_MAX_TRIES):
            self.master.mav.mission_count_send(self.target_system, AUTOPILOT_COMPONENT, len(items),
                                               mavlink.MAV_MISSION_TYPE_MISSION)
            if self._poll(lambda: self._mission_replies, polls, PLAN_POLL_S):
                break
        else:
            raise QgcError(f"no MISSION_REQUEST after {PLAN_MAX_TRIES} MISSION_COUNTs")
        while True:
            if not self._poll(lambda: self._mission_replies, polls, PLAN_POLL_S):
                raise QgcError("mission upload: the vehicle went quiet")
            reply = self._mission_replies.pop(0)
            if reply.get_type() == "MISSION_ACK":
                return reply.type
            if 0 <= reply.seq < len(items):
                self.master.mav.send(item_message(holder, reply.seq, items[reply.seq]))

    def mark(self) -> dict[str, int]:
        """Where each record list ends now: `since(mark)` gives what came after."""
        return {name: len(getattr(self.record, name)) for name in ("samples", "modes", "armed", "landed", "reached")}

    def since(self, mark: dict[str, int], name: str) -> list:
        return getattr(self.record, name)[mark[name]:]


@dataclass
class _Target:
    """What `mission_client.item_message` reads off a connection: whom the item is for."""

    target_system: int
    target_component: int = AUTOPILOT_COMPONENT


def mission_item(command: int, lat_deg: float, lon_deg: float, relative_alt_m: float,
                 params: tuple = (0.0, 0.0, 0.0, NAN)) -> PlanItem:
    """A plan item as QGC uploads it: MISSION_ITEM_INT in MAV_FRAME_GLOBAL_RELATIVE_ALT."""
    return PlanItem(command, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, params, lat_deg, lon_deg, relative_alt_m)


def offset(lat_deg: float, lon_deg: float, north_m: float, east_m: float) -> tuple[float, float]:
    return mavextra.gps_offset(lat_deg, lon_deg, east_m, north_m)


def distance_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    return mavextra.distance_lat_lon(a[0], a[1], b[0], b[1])


class Px4FlyView(Qgc):
    """QGC's PX4 plugin."""

    AUTOPILOT = mavlink.MAV_AUTOPILOT_PX4

    def _request_mode(self, custom_mode: int) -> None:
        base_mode = self.heartbeat.base_mode | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        self.master.mav.set_mode_send(self.target_system, base_mode, custom_mode)

    def takeoff(self, relative_alt_m: float) -> tuple[int, int | None]:
        """Takeoff: NAV_TAKEOFF -1, 0, 0, NaN x3, AMSL = current + slider, still disarmed; on ACCEPTED
        (and not armed) one ARM. Returns (takeoff result, arm result or None if not sent)."""
        takeoff = self.command(mavlink.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, self.amsl_m() + relative_alt_m)
        if takeoff != mavlink.MAV_RESULT_ACCEPTED or self.armed:
            return takeoff, None
        return takeoff, self.arm()

    def land(self) -> bool:
        return self.set_flight_mode_and_validate(PX4_MODES["Land"])

    def rtl(self) -> bool:
        return self.set_flight_mode_and_validate(PX4_MODES["Return"])

    def hold(self) -> int:
        """Pause / Hold (`pauseVehicle`): DO_REPOSITION -1, CHANGE_MODE, 0, yaw lat lon alt all NaN."""
        return self.command(mavlink.MAV_CMD_DO_REPOSITION, -1, DO_REPOSITION_CHANGE_MODE, 0, NAN, NAN, NAN, NAN)

    def change_altitude(self, delta_m: float) -> int:
        """Change altitude: DO_REPOSITION with only param7 = home AMSL + current relative + delta."""
        if self.home_amsl_m is None:
            raise QgcError("Unable to change altitude, home position unknown.")
        return self.command(mavlink.MAV_CMD_DO_REPOSITION, -1, DO_REPOSITION_CHANGE_MODE, 0, NAN, NAN, NAN,
                            self.home_amsl_m + self.position.relative_m + delta_m)

    def pause(self, delta_m: float) -> tuple[int, int | None]:
        """The fly view's Pause (`guidedModeChangeAltitude(delta, pause)`): the Hold reposition, and
        only if it is ACCEPTED the altitude change. Returns both results (None: not sent)."""
        first = self.hold()
        if first != mavlink.MAV_RESULT_ACCEPTED:
            return first, None
        return first, self.change_altitude(delta_m)

    def start_mission(self) -> tuple[bool, bool]:
        """Start / continue mission: SET_MODE Mission validated, then arm validated (no MISSION_START)."""
        if not self.set_flight_mode_and_validate(PX4_MODES["Mission"]):
            return False, False
        return True, self.arm_vehicle_and_validate()

    def set_current_mission_item(self, qgc_index: int) -> int:
        """Set waypoint: QGC's item 0 is home, PX4's list starts without it, so seq = index - 1;
        DO_SET_MISSION_CURRENT, the legacy MISSION_SET_CURRENT if that is UNSUPPORTED."""
        seq = qgc_index - 1
        result = self.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, seq)
        if result == mavlink.MAV_RESULT_UNSUPPORTED:
            self.master.mav.mission_set_current_send(self.target_system, AUTOPILOT_COMPONENT, seq)
        return result


class ArduCopterFlyView(Qgc):
    """QGC's ArduCopter plugin."""

    AUTOPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA

    def _request_mode(self, custom_mode: int) -> None:
        self.send_command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode)

    def set_mode(self, name: str) -> bool:
        return self.set_flight_mode_and_validate(ARDUCOPTER_MODES[name])

    def takeoff(self, relative_alt_m: float) -> int:
        """Takeoff: Guided validated, arm validated, then NAV_TAKEOFF 0 x6, p7 = altitude above home
        (QGC's max(slider, PILOT_TKOFF_ALT): the caller's slider is taken as the larger). Returns its
        result; a failed mode change or arming raises, with QGC's message."""
        if not self.set_mode("Guided"):
            raise QgcError("Unable to takeoff: Vehicle failed to change to Guided mode.")
        if not self.arm_vehicle_and_validate():
            raise QgcError("Unable to takeoff: Vehicle failed to arm.")
        return self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, relative_alt_m)

    def start_mission(self) -> int:
        """Start mission, disarmed multirotor: Guided, arm (both validated), MISSION_START 0, 0."""
        if not self.set_mode("Guided"):
            raise QgcError("Unable to start mission: Vehicle failed to change to Guided mode.")
        if not self.arm_vehicle_and_validate():
            raise QgcError("Unable to start mission: Vehicle failed to arm.")
        return self.command(mavlink.MAV_CMD_MISSION_START, 0, 0)

    def home_item(self) -> PlanItem:
        """Mission item 0 as QGC sends it to ArduPilot: the home position (MAV_FRAME_GLOBAL, AMSL)."""
        lat, lon = self.home_lat_lon
        return PlanItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, (0.0, 0.0, 0.0, 0.0), lat, lon,
                        self.home_amsl_m)

