"""Live control in scripted tests: steps that stream setpoints or sticks for a while, then judge
where the vehicle got to. A scenario (gcs_scripts/scenario.py) with `[[step]]` tables instead of a
mission flies them in order:

    [[step]]
    type = "position"          # SET_POSITION_TARGET_LOCAL_NED: x, y, z [m] local NED, yaw_deg optional
    x = 1.0
    y = 0.0
    z = -2.0
    duration_s = 6             # vehicle seconds, counted once the vehicle is in the mode and armed
    rate_hz = 10               # setpoints per vehicle second (default 10)
    expect = { within_m = 0.2, mode = "OFFBOARD" }

    type = "velocity"          # vx, vy, vz [m/s] NED; yaw_deg or yaw_rate_dps optional
    type = "attitude"          # SET_ATTITUDE_TARGET: roll_deg, pitch_deg, yaw_deg, thrust as the
                               # autopilot reads it (PX4: collective 0..1; ArduCopter: climb demand, 0.5 holds)
    type = "sticks"            # roll, pitch, yaw -1..1, throttle 0..1: MANUAL_CONTROL (PX4) or
                               # RC_CHANNELS_OVERRIDE (ArduPilot), scaled as `slidequad-gcs joystick` sends them;
                               # mode = "position" (PX4's default), "altitude", "stabilized"; "loiter"
                               # (ArduPilot's default), "althold", "stabilize", ...; none after a sticks
                               # step: the mode that step flew
    type = "takeoff"           # arm and MAV_CMD_NAV_TAKEOFF to altitude_m above home, then wait duration_s
    type = "land"              # MAV_CMD_NAV_LAND, then wait up to duration_s for the disarm

The mode a setpoint step flies in is the autopilot's: OFFBOARD for PX4 (the stream runs
WARM_UP_S before the switch, as PX4 takes the switch only with a live stream), GUIDED for ArduPilot.
A step streams from its start to its end, mode switch and arming included, so there is never a gap
between steps; the vehicle is armed by the first step that needs it. Rates and durations are on the
vehicle's clock (time_boot_ms of its telemetry), so a vehicle running faster than real time flies the
same scenario; the ground station's requests are retried on its own clock.

Expectations of a step, measured at its end (`expect = {...}`):
    within_m          distance to the position target (position steps)
    velocity_within_mps  |velocity - target| (velocity steps)
    attitude_within_deg  the larger roll / pitch error (attitude steps)
    min_travel_m      horizontal distance flown during the step
    min_climb_m       height gained during the step (negative: at most this much lost)
    min_altitude_m    height above home at the end
    mode              the mode the vehicle shows (pymavlink's name: OFFBOARD, POSCTL, GUIDED, ...)
    armed             true or false
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from gcs_scripts import joystick
from gcs_scripts import mission_client as mc
from gcs_scripts.gcs_clock import now_s

mavlink = mc.mavlink

STEP_TYPES = ("position", "velocity", "attitude", "sticks", "takeoff", "land")
_SETPOINT_TYPES = ("position", "velocity", "attitude")
_FIELDS = {"position": {"x", "y", "z", "yaw_deg"}, "velocity": {"vx", "vy", "vz", "yaw_deg", "yaw_rate_dps"},
           "attitude": {"roll_deg", "pitch_deg", "yaw_deg", "thrust"},
           "sticks": {"roll", "pitch", "yaw", "throttle", "mode"}, "takeoff": {"altitude_m"}, "land": set()}
_REQUIRED = {"position": {"x", "y", "z"}, "velocity": {"vx", "vy", "vz"}, "attitude": {"thrust"},
             "sticks": {"throttle"}, "takeoff": {"altitude_m"}, "land": set()}
_COMMON = {"type", "duration_s", "rate_hz", "expect"}
_EXPECT = {"within_m": {"position"}, "velocity_within_mps": {"velocity"}, "attitude_within_deg": {"attitude"},
           "min_travel_m": set(STEP_TYPES), "min_climb_m": set(STEP_TYPES), "min_altitude_m": set(STEP_TYPES),
           "mode": set(STEP_TYPES), "armed": set(STEP_TYPES)}
DEFAULT_RATE_HZ = 10.0
# what a step is judged on (and the vehicle's clock read from), asked for at the scenario's start
TELEMETRY_RATES_HZ = {"LOCAL_POSITION_NED": 25.0, "ATTITUDE": 25.0, "GLOBAL_POSITION_INT": 10.0}
WARM_UP_S = 0.5  # vehicle seconds of stream before asking for the mode that flies it
RETRY_S = 0.5
MAX_ATTEMPTS = 5
COMMAND_PUMP_S = 0.01

# mode name -> DO_SET_MODE (param2, param3): PX4 main and sub modes, ArduCopter mode numbers
PX4_MODES = {"offboard": (6, 0), "position": (3, 0), "altitude": (2, 0), "stabilized": (7, 0),
             "hold": (4, 3), "return": (4, 5), "land": (4, 6)}
ARDUCOPTER_MODES = {"guided": (4, 0), "loiter": (5, 0), "althold": (2, 0), "stabilize": (0, 0), "rtl": (6, 0),
                    "land": (9, 0), "poshold": (16, 0)}

POS_IGNORE = (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
              | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE)
VEL_IGNORE = (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
              | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
ACC_IGNORE = (mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
              | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
YAW_IGNORE, YAW_RATE_IGNORE = (mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE,
                               mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
BODY_RATES_IGNORE = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                     | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                     | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)


class StepError(ValueError):
    """A step table that cannot be flown as written."""


class LiveControlError(RuntimeError):
    """The vehicle did not take a step's mode, arming or command."""


@dataclass(frozen=True)
class Step:
    type: str
    duration_s: float
    rate_hz: float = DEFAULT_RATE_HZ
    values: dict = field(default_factory=dict)
    expect: dict = field(default_factory=dict)

    def value(self, name: str, default=0.0):
        return self.values.get(name, default)


def _number(where: str, value, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise StepError(f"{where}: expected a number, got {value!r}")
    if positive and value <= 0:
        raise StepError(f"{where}: must be positive, got {value!r}")
    return float(value)


def parse_steps(where: str, entries) -> list[Step]:
    """Checked steps; every mistake names the step and the key."""
    if not isinstance(entries, list) or not entries:
        raise StepError(f"{where}: [[step]] must be a non-empty list of tables")
    return [_parse_step(f"{where}: step[{n}]", entry) for n, entry in enumerate(entries)]


def _parse_step(where: str, entry) -> Step:
    if not isinstance(entry, dict):
        raise StepError(f"{where}: must be a table")
    kind = entry.get("type")
    if kind not in STEP_TYPES:
        raise StepError(f"{where}.type: expected one of {', '.join(STEP_TYPES)}, got {kind!r}")
    allowed = _COMMON | _FIELDS[kind]
    extra = sorted(set(entry) - allowed)
    if extra:
        raise StepError(f"{where}: unknown key(s) {', '.join(extra)} for a {kind} step "
                        f"(allowed: {', '.join(sorted(allowed))})")
    missing = sorted(_REQUIRED[kind] - set(entry))
    if missing or "duration_s" not in entry:
        raise StepError(f"{where}: a {kind} step needs {', '.join(missing + ['duration_s'])}")
    values = {}
    for name in _FIELDS[kind] & set(entry):
        if name == "mode":
            if not isinstance(entry[name], str) or entry[name].lower() not in {*PX4_MODES, *ARDUCOPTER_MODES}:
                raise StepError(f"{where}.mode: expected one of {', '.join(sorted({*PX4_MODES, *ARDUCOPTER_MODES}))}, "
                                f"got {entry[name]!r}")
            values[name] = entry[name].lower()
        else:
            values[name] = _number(f"{where}.{name}", entry[name])
    for name, (low, high) in {"roll": (-1, 1), "pitch": (-1, 1), "yaw": (-1, 1), "throttle": (0, 1),
                              "thrust": (0, 1)}.items():
        if name in values and not low <= values[name] <= high:
            raise StepError(f"{where}.{name}: must be within {low}..{high}, got {values[name]!r}")
    if "yaw_deg" in values and "yaw_rate_dps" in values:
        raise StepError(f"{where}: give yaw_deg or yaw_rate_dps, not both")
    return Step(kind, _number(f"{where}.duration_s", entry["duration_s"], positive=True),
                _number(f"{where}.rate_hz", entry.get("rate_hz", DEFAULT_RATE_HZ), positive=True),
                values, _parse_expect(f"{where}.expect", kind, entry.get("expect", {})))


def _parse_expect(where: str, kind: str, table) -> dict:
    if not isinstance(table, dict):
        raise StepError(f"{where}: expected a table")
    out = {}
    for name, value in table.items():
        if name not in _EXPECT or kind not in _EXPECT[name]:
            allowed = sorted(n for n, kinds in _EXPECT.items() if kind in kinds)
            raise StepError(f"{where}: unknown key {name} for a {kind} step (allowed: {', '.join(allowed)})")
        if name == "mode":
            if not isinstance(value, str):
                raise StepError(f"{where}.mode: expected a mode name, got {value!r}")
            out[name] = value.upper()
        elif name == "armed":
            if not isinstance(value, bool):
                raise StepError(f"{where}.armed: expected true or false, got {value!r}")
            out[name] = value
        else:
            out[name] = _number(f"{where}.{name}", value, positive=name != "min_climb_m")
    return out


# ---- messages ---------------------------------------------------------------------------------
def quaternion_wxyz(roll_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[float, float, float, float]:
    """Body FRD -> NED, Z-Y-X Euler angles (MAVLink's attitude convention)."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def _yaw_fields(step: Step) -> tuple[int, float, float]:
    """(ignore bits, yaw, yaw rate) of a position or velocity step."""
    if "yaw_deg" in step.values:
        return YAW_RATE_IGNORE, math.radians(step.values["yaw_deg"]), 0.0
    if "yaw_rate_dps" in step.values:
        return YAW_IGNORE, 0.0, math.radians(step.values["yaw_rate_dps"])
    return YAW_IGNORE | YAW_RATE_IGNORE, 0.0, 0.0


def setpoint_message(mav, step: Step, target_system: int, target_component: int, time_boot_ms: int = 0):
    """The SET_POSITION_TARGET_LOCAL_NED or SET_ATTITUDE_TARGET a setpoint step streams."""
    v = step.value
    if step.type == "attitude":
        q = quaternion_wxyz(*(math.radians(v(name)) for name in ("roll_deg", "pitch_deg", "yaw_deg")))
        return mav.set_attitude_target_encode(time_boot_ms, target_system, target_component, BODY_RATES_IGNORE,
                                              q, 0.0, 0.0, 0.0, v("thrust"))
    yaw_bits, yaw, yaw_rate = _yaw_fields(step)
    if step.type == "position":
        mask = VEL_IGNORE | ACC_IGNORE | yaw_bits
        position, velocity = (v("x"), v("y"), v("z")), (0.0, 0.0, 0.0)
    else:
        mask = POS_IGNORE | ACC_IGNORE | yaw_bits
        position, velocity = (0.0, 0.0, 0.0), (v("vx"), v("vy"), v("vz"))
    return mav.set_position_target_local_ned_encode(time_boot_ms, target_system, target_component,
                                                    mavlink.MAV_FRAME_LOCAL_NED, mask, *position, *velocity,
                                                    0.0, 0.0, 0.0, yaw, yaw_rate)


def mode_of(step: Step, ardupilot: bool) -> tuple[int, int] | None:
    """DO_SET_MODE's (param2, param3) of the mode `step` flies in (None: the step changes no mode)."""
    modes = ARDUCOPTER_MODES if ardupilot else PX4_MODES
    if step.type in _SETPOINT_TYPES:
        return modes["guided" if ardupilot else "offboard"]
    if step.type == "sticks":
        name = step.values.get("mode", "loiter" if ardupilot else "position")
        if name not in modes:
            raise LiveControlError(f"the {'ArduPilot' if ardupilot else 'PX4'} vehicle has no mode {name!r}")
        return modes[name]
    if step.type == "takeoff" and ardupilot:
        return modes["guided"]  # ArduCopter takes off from GUIDED
    return None


def custom_mode_of(mode: tuple[int, int], ardupilot: bool) -> int:
    """HEARTBEAT.custom_mode of a DO_SET_MODE (param2, param3)."""
    main, sub = mode
    return main if ardupilot else (sub << 24) | (main << 16)


# ---- flying -----------------------------------------------------------------------------------
class _Vehicle:
    """What the runner knows of the vehicle: its clock and latest messages."""

    def __init__(self, master):
        self.master = master
        self.latest: dict[str, object] = {}
        self.boot_s: float | None = None
        self.acks: list = []

    def handle(self, msg) -> None:
        if msg.get_type() == "BAD_DATA" or not mc.from_target(self.master, msg) \
                or msg.get_srcComponent() != mc.AUTOPILOT_COMPONENT:
            return
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            self.boot_s = boot_ms / 1000.0
        if msg.get_type() == "COMMAND_ACK":
            self.acks.append(msg)
        else:
            self.latest[msg.get_type()] = msg

    @property
    def armed(self) -> bool:
        beat = self.latest.get("HEARTBEAT")
        return beat is not None and bool(beat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def custom_mode(self) -> int | None:
        beat = self.latest.get("HEARTBEAT")
        return None if beat is None else beat.custom_mode

    @property
    def mode_name(self) -> str:
        beat = self.latest.get("HEARTBEAT")
        return "" if beat is None else mc.mavutil.mode_string_v10(beat)

    def snapshot(self) -> dict:
        local, att, pos = (self.latest.get(k) for k in ("LOCAL_POSITION_NED", "ATTITUDE", "GLOBAL_POSITION_INT"))
        return {"time_s": self.boot_s,
                "ned_m": None if local is None else [local.x, local.y, local.z],
                "velocity_mps": None if local is None else [local.vx, local.vy, local.vz],
                "attitude_deg": None if att is None else [math.degrees(a) for a in (att.roll, att.pitch, att.yaw)],
                "altitude_m": None if pos is None else pos.relative_alt / 1000.0,
                "mode": self.mode_name, "armed": self.armed}


class StepRunner:
    """Flies steps on the connection's target vehicle (module notes); `run` returns one record per
    step flown, with what the vehicle showed at its start and end."""

    def __init__(self, master, autopilot: int, home_alt_m: float, wall_deadline: float):
        self.master = master
        self.ardupilot = autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        self.autopilot = autopilot
        self.home_alt_m = home_alt_m
        self.deadline = wall_deadline
        self.vehicle = _Vehicle(master)
        self._stream: Step | None = None
        self._next_send_s = -math.inf
        self._next_beat = -math.inf
        self.channels = joystick.DEFAULT_CHANNELS
        self.sent = 0
        self._previous_type: str | None = None

    # ---- the pump: read, stream, beat -----------------------------------------------------------
    def pump(self, wait_s: float = COMMAND_PUMP_S) -> None:
        if now_s(self.master) > self.deadline:
            raise LiveControlError("the scenario ran out of time")
        msg = self.master.recv_match(blocking=True, timeout=wait_s)
        while msg is not None:
            self.vehicle.handle(msg)
            msg = self.master.recv_match(blocking=False)
        now = now_s(self.master)
        if now >= self._next_beat:
            self.master.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._next_beat = now + 1.0
        step, boot_s = self._stream, self.vehicle.boot_s
        if step is not None and boot_s is not None and boot_s >= self._next_send_s:
            self.master.mav.send(self._message(step, boot_s))
            self.sent += 1
            self._next_send_s = max(self._next_send_s + 1.0 / step.rate_hz, boot_s)

    def _message(self, step: Step, boot_s: float):
        m = self.master
        if step.type == "sticks":
            sticks = joystick.Sticks(*(step.value(n) for n in ("roll", "pitch", "yaw", "throttle")))
            return joystick.stick_message(m.mav, self.autopilot, m.target_system, m.target_component, sticks,
                                          self.channels)
        return setpoint_message(m.mav, step, m.target_system, m.target_component, int(boot_s * 1000) & 0xFFFFFFFF)

    def wait_vehicle_s(self, seconds: float) -> None:
        """Pump for `seconds` of the vehicle's clock."""
        while self.vehicle.boot_s is None:
            self.pump()
        until = self.vehicle.boot_s + seconds
        while self.vehicle.boot_s < until:
            self.pump()

    def wait_for(self, condition, what: str, vehicle_timeout_s: float) -> None:
        while self.vehicle.boot_s is None:
            self.pump()
        until = self.vehicle.boot_s + vehicle_timeout_s
        while not condition():
            if self.vehicle.boot_s > until:
                raise LiveControlError(f"{what} not seen within {vehicle_timeout_s:g} vehicle seconds")
            self.pump()

    def command(self, label: str, command_id: int, *params: float) -> None:
        """COMMAND_LONG, resent until its COMMAND_ACK (the stream running meanwhile); raises unless ACCEPTED."""
        values = list(params) + [0.0] * (7 - len(params))
        for _ in range(MAX_ATTEMPTS):
            self.vehicle.acks.clear()
            self.master.mav.command_long_send(self.master.target_system, self.master.target_component,
                                              command_id, 0, *values)
            until = now_s(self.master) + RETRY_S
            while now_s(self.master) < until:
                self.pump()
                answers = [a for a in self.vehicle.acks if a.command == command_id
                           and a.result != mavlink.MAV_RESULT_IN_PROGRESS]
                if answers:
                    if answers[0].result != mavlink.MAV_RESULT_ACCEPTED:
                        raise LiveControlError(f"{label} refused: {mc.result_name(answers[0].result)}")
                    return
        raise LiveControlError(f"no answer to {label}")

    # ---- steps ----------------------------------------------------------------------------------
    def run(self, steps: list[Step]) -> list[dict]:
        if self.ardupilot and any(s.type == "sticks" for s in steps):
            self.channels = joystick.stick_channels(self.master)
        records = []
        for index, step in enumerate(steps):
            record = {"step": index, "type": step.type, "start": None, "end": None, "error": None}
            records.append(record)
            try:
                self._fly(step, record)
            except LiveControlError as exc:
                record["error"] = str(exc)
                break
        self._stream = None
        return records

    def _fly(self, step: Step, record: dict) -> None:
        self.wait_for(lambda: "HEARTBEAT" in self.vehicle.latest, "a heartbeat", 5.0)
        previous_type = self._previous_type
        self._previous_type = step.type
        if step.type in _SETPOINT_TYPES or step.type == "sticks":
            previous, self._stream = self._stream, step
            if previous is None or previous.type != step.type and "sticks" in (previous.type, step.type):
                self.wait_vehicle_s(WARM_UP_S)  # PX4 takes its OFFBOARD / pilot modes only on a live stream
        elif step.type == "takeoff":
            self._stream = None  # a land step keeps the stream until the vehicle has left its mode
        # a sticks step that names no mode stays in the one the sticks before it flew
        keeps_mode = step.type == "sticks" and "mode" not in step.values and previous_type == "sticks"
        mode = None if keeps_mode else mode_of(step, self.ardupilot)
        if mode is not None and self.vehicle.custom_mode != custom_mode_of(mode, self.ardupilot):
            self.command(f"mode {mode}", mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                         *mode)
            self.wait_for(lambda: self.vehicle.custom_mode == custom_mode_of(mode, self.ardupilot),
                          f"mode {mode} in the heartbeat", 5.0)
        if step.type != "land" and not self.vehicle.armed:
            self.command("arm", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            self.wait_for(lambda: self.vehicle.armed, "arming in the heartbeat", 5.0)
        record["start"] = self.vehicle.snapshot()
        if step.type == "takeoff":
            altitude = step.value("altitude_m")
            self.command("takeoff", mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                         altitude if self.ardupilot else self.home_alt_m + altitude)
            self.wait_vehicle_s(step.duration_s)
        elif step.type == "land":
            self.command("land", mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
            self._stream = None
            self.wait_for(lambda: not self.vehicle.armed, "the disarm after landing", step.duration_s)
        else:
            self.wait_vehicle_s(step.duration_s)
        record["end"] = self.vehicle.snapshot()


# ---- judging ----------------------------------------------------------------------------------
def _check(name: str, expected, measured, passed: bool) -> dict:
    return {"check": name, "expected": expected, "measured": measured, "passed": bool(passed)}


def _rounded(value):
    return None if value is None or not math.isfinite(value) else round(value, 3)


def step_checks(steps: list[Step], records: list[dict]) -> list[dict]:
    """One check per expectation of every step (a step never flown fails each of its checks)."""
    checks = []
    for index, step in enumerate(steps):
        record = records[index] if index < len(records) else None
        start, end = (record or {}).get("start"), (record or {}).get("end")
        for name, expected in step.expect.items():
            measured = _measure(name, step, start, end) if end is not None and start is not None else None
            if name == "mode":
                passed = measured == expected
            elif name == "armed":
                passed = measured is expected
            elif name.startswith("min_"):
                passed = measured is not None and measured >= expected
            else:
                passed = measured is not None and measured <= expected
            checks.append(_check(f"step {index} ({step.type}) {name}", expected, measured, passed))
    return checks


def _measure(name: str, step: Step, start: dict, end: dict):
    ned, velocity, attitude = end["ned_m"], end["velocity_mps"], end["attitude_deg"]
    v = step.value
    if name == "mode":
        return end["mode"]
    if name == "armed":
        return end["armed"]
    if name == "within_m" and ned is not None:
        return _rounded(math.dist(ned, (v("x"), v("y"), v("z"))))
    if name == "velocity_within_mps" and velocity is not None:
        return _rounded(math.dist(velocity, (v("vx"), v("vy"), v("vz"))))
    if name == "attitude_within_deg" and attitude is not None:
        return _rounded(max(abs(attitude[0] - v("roll_deg")), abs(attitude[1] - v("pitch_deg"))))
    if name == "min_travel_m" and ned is not None and start["ned_m"] is not None:
        return _rounded(math.dist(ned[:2], start["ned_m"][:2]))
    if name == "min_climb_m" and end["altitude_m"] is not None and start["altitude_m"] is not None:
        return _rounded(end["altitude_m"] - start["altitude_m"])
    if name == "min_altitude_m":
        return _rounded(end["altitude_m"]) if end["altitude_m"] is not None else None
    return None
