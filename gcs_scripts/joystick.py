"""A joystick on the keyboard: keys move sticks, streamed to the vehicle as a ground station's
virtual joystick streams them, with mode and arming keys and a live status panel.

A terminal reports key presses, never releases, so a stick cannot be held by holding a key down
the way a gimbal is: each press moves its stick one step and the key's auto-repeat keeps it
moving; roll, pitch and yaw spring back to centre once their keys have been quiet for `spring_s`
(longer than a terminal's auto-repeat delay, so a held key never lets go), and the throttle stays
where it was put, as a throttle stick without a spring does.

What goes on the wire is decided by HEARTBEAT.autopilot:
- PX4 (and any other autopilot): MANUAL_CONTROL at `rate_hz` (QGroundControl's default joystick
  rate is 25 Hz) scaled as QGroundControl scales it: x pitch (forward positive), y roll (right
  positive), r yaw (nose right positive) over -1000..1000, z thrust over 0..1000.
- ArduPilot: RC_CHANNELS_OVERRIDE at the same rate, as MAVProxy's joystick sends it: the
  channels RCMAP_ROLL, _PITCH, _THROTTLE, _YAW (read from the vehicle; 1-4 if it has none) as PWM
  on ArduPilot's default RCn_MIN..RCn_MAX of 1100..1900 about a 1500 trim, pitch forward low PWM
  as a transmitter sends it; every other channel left alone (UINT16_MAX on 1-8, 0 on 9-18).
Modes are asked for with DO_SET_MODE (PX4 main/sub modes, ArduCopter mode numbers) and arming
with COMPONENT_ARM_DISARM; neither blocks the stream: answers are matched as they arrive and a
request unanswered for RETRY_S is sent again, up to MAX_ATTEMPTS times.

`StickPanel`, the message builders and `JoystickSession` need no terminal (tests drive them with
their own clock); `run_terminal` is the curses screen around a session.
"""

from __future__ import annotations

import curses
import math
import os
import sys
import time
from dataclasses import dataclass

from gcs_scripts import mission_client as mc
from gcs_scripts import param_client
from gcs_scripts.status_text import StatusTextJoiner

mavlink = mc.mavlink

STREAM_RATE_HZ = 25.0
HEARTBEAT_PERIOD_S = 1.0
STICK_STEP = 0.25  # one press of a roll, pitch or yaw key
THROTTLE_STEP = 0.05  # one press of a throttle key
SPRING_S = 0.7  # a spring stick centres after this long without a press of its keys
RETRY_S = 1.0
MAX_ATTEMPTS = 3
TELEMETRY_RATES_HZ = {"LOCAL_POSITION_NED": 10.0, "GLOBAL_POSITION_INT": 5.0}
UINT16_MAX = 0xFFFF
RC_MIN_PWM, RC_TRIM_PWM, RC_MAX_PWM = 1100, 1500, 1900  # ArduPilot's RCn_MIN, _TRIM, _MAX defaults
RCMAP_NAMES = ("RCMAP_ROLL", "RCMAP_PITCH", "RCMAP_THROTTLE", "RCMAP_YAW")
DEFAULT_CHANNELS = (1, 2, 3, 4)  # roll, pitch, throttle, yaw: ArduPilot's RCMAP defaults (AETR)
QUIT = "quit"

# key -> (stick, direction); the arrows and i/k for the throttle, the arrows and ,/. for yaw
STICK_KEYS = {"w": ("pitch", 1), "s": ("pitch", -1), "d": ("roll", 1), "a": ("roll", -1),
              "right": ("yaw", 1), "left": ("yaw", -1), ".": ("yaw", 1), ",": ("yaw", -1),
              "up": ("throttle", 1), "down": ("throttle", -1), "i": ("throttle", 1), "k": ("throttle", -1)}
SPRING_STICKS = ("roll", "pitch", "yaw")
ARM_KEY, DISARM_KEY = "A", "D"

PX4_MAIN_ALTCTL, PX4_MAIN_POSCTL, PX4_MAIN_AUTO, PX4_MAIN_STABILIZED = 2, 3, 4, 7
PX4_SUB_LOITER, PX4_SUB_RTL, PX4_SUB_LAND = 3, 5, 6
# key -> (name, DO_SET_MODE param2, param3): PX4's main and sub modes (px4_custom_mode.h)
PX4_MODE_KEYS = {"p": ("Position", PX4_MAIN_POSCTL, 0), "t": ("Altitude", PX4_MAIN_ALTCTL, 0),
                 "z": ("Stabilized", PX4_MAIN_STABILIZED, 0), "h": ("Hold", PX4_MAIN_AUTO, PX4_SUB_LOITER),
                 "r": ("Return", PX4_MAIN_AUTO, PX4_SUB_RTL), "l": ("Land", PX4_MAIN_AUTO, PX4_SUB_LAND)}
# ArduCopter's mode numbers (its COPTER_MODE enum)
ARDUCOPTER_MODE_KEYS = {"p": ("Loiter", 5, 0), "t": ("AltHold", 2, 0), "z": ("Stabilize", 0, 0),
                        "g": ("Guided", 4, 0), "r": ("RTL", 6, 0), "l": ("Land", 9, 0)}


@dataclass(frozen=True)
class Sticks:
    """roll, pitch, yaw in -1..1 (right, forward, nose right positive), throttle in 0..1."""

    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    throttle: float = 0.0


def _clamp(value: float, low: float, high: float) -> float:
    return min(high, max(low, value))


class StickPanel:
    """The sticks the keys have put where they are, at time `now_s` (any monotonic clock)."""

    def __init__(self, step: float = STICK_STEP, throttle_step: float = THROTTLE_STEP, spring_s: float = SPRING_S,
                 throttle: float = 0.0):
        """`spring_s` 0: no spring, the sticks stay until centred with space."""
        self.step, self.throttle_step, self.spring_s = step, throttle_step, spring_s
        self._values = {"roll": 0.0, "pitch": 0.0, "yaw": 0.0, "throttle": _clamp(throttle, 0.0, 1.0)}
        self._pressed_s = dict.fromkeys(SPRING_STICKS, -math.inf)

    def press(self, key: str, now_s: float) -> bool:
        """Apply one key press; False if it is no stick key. Space centres roll, pitch and yaw,
        m puts the throttle at mid stick, x at zero."""
        self._spring(now_s)
        if key == " ":
            for name in SPRING_STICKS:
                self._values[name] = 0.0
        elif key == "m":
            self._values["throttle"] = 0.5
        elif key == "x":
            self._values["throttle"] = 0.0
        elif key in STICK_KEYS:
            name, direction = STICK_KEYS[key]
            if name == "throttle":
                self._values[name] = round(_clamp(self._values[name] + direction * self.throttle_step, 0.0, 1.0), 6)
            else:
                # a press against the stick's deflection starts from centre, as a sprung stick pushed the other way
                start = self._values[name] if self._values[name] * direction >= 0 else 0.0
                self._values[name] = round(_clamp(start + direction * self.step, -1.0, 1.0), 6)
                self._pressed_s[name] = now_s
        else:
            return False
        return True

    def _spring(self, now_s: float) -> None:
        if self.spring_s <= 0:
            return
        for name in SPRING_STICKS:
            if now_s - self._pressed_s[name] >= self.spring_s:
                self._values[name] = 0.0

    def sticks(self, now_s: float) -> Sticks:
        self._spring(now_s)
        return Sticks(**self._values)


def manual_control_axes(sticks: Sticks) -> tuple[int, int, int, int]:
    """MANUAL_CONTROL (x, y, z, r) as QGroundControl scales its joystick: x pitch, y roll, r yaw in
    -1000..1000, z thrust in 0..1000."""
    def axis(value: float, low: float) -> int:
        return int(round(1000 * _clamp(value, low, 1.0)))
    return axis(sticks.pitch, -1.0), axis(sticks.roll, -1.0), axis(sticks.throttle, 0.0), axis(sticks.yaw, -1.0)


def rc_override_channels(sticks: Sticks, channels: tuple[int, int, int, int] = DEFAULT_CHANNELS) -> list[int]:
    """The 18 chanN_raw values of RC_CHANNELS_OVERRIDE: `channels` (1-based roll, pitch, throttle,
    yaw) as PWM, every other channel ignored (UINT16_MAX on 1-8, 0 on 9-18)."""
    half = (RC_MAX_PWM - RC_MIN_PWM) / 2
    pwm = (RC_TRIM_PWM + half * _clamp(sticks.roll, -1.0, 1.0),
           RC_TRIM_PWM - half * _clamp(sticks.pitch, -1.0, 1.0),  # forward is low PWM on a transmitter
           RC_MIN_PWM + (RC_MAX_PWM - RC_MIN_PWM) * _clamp(sticks.throttle, 0.0, 1.0),
           RC_TRIM_PWM + half * _clamp(sticks.yaw, -1.0, 1.0))
    values = [UINT16_MAX] * 8 + [0] * 10
    for channel, value in zip(channels, pwm):
        values[channel - 1] = int(round(value))
    return values


def stick_message(mav, autopilot: int, target_system: int, target_component: int, sticks: Sticks,
                  channels: tuple[int, int, int, int] = DEFAULT_CHANNELS):
    """The message that carries `sticks` to an `autopilot` (see the module notes)."""
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return mav.rc_channels_override_encode(target_system, target_component,
                                               *rc_override_channels(sticks, channels))
    x, y, z, r = manual_control_axes(sticks)
    return mav.manual_control_encode(target_system, x, y, z, r, 0)


def mode_keys(autopilot: int) -> dict[str, tuple[str, int, int]]:
    return ARDUCOPTER_MODE_KEYS if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA else PX4_MODE_KEYS


@dataclass
class _Pending:
    """A command sent until its COMMAND_ACK arrives."""

    label: str
    message: object
    sent_s: float
    attempts: int = 1


class JoystickSession:
    """One vehicle flown from the keys: `key(name, now_s)` for each press, `tick(now_s)` as often as
    possible (it reads the link, streams the sticks, beats and retries), `lines(now_s)` to show."""

    def __init__(self, master, autopilot: int, panel: StickPanel | None = None, rate_hz: float = STREAM_RATE_HZ,
                 channels: tuple[int, int, int, int] = DEFAULT_CHANNELS):
        self.master, self.autopilot = master, autopilot
        self.panel = panel or StickPanel()
        self.period_s = 1.0 / rate_hz
        self.channels = channels
        self.modes = mode_keys(autopilot)
        self.latest: dict[str, object] = {}
        self.result = ""  # the answer to the last request
        self.status_text = ""
        self._texts = StatusTextJoiner()
        self._pending: dict[int, _Pending] = {}
        self._next_send_s = -math.inf
        self._next_beat_s = -math.inf
        self.sent = 0

    @property
    def ardupilot(self) -> bool:
        return self.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA

    def request_telemetry(self, now_s: float) -> None:
        """Ask for the position messages the status panel shows, at rates a person can read."""
        for name, hz in TELEMETRY_RATES_HZ.items():
            self._command(now_s, f"{name} at {hz:g} Hz", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                          getattr(mavlink, f"MAVLINK_MSG_ID_{name}"), 1e6 / hz, quiet=True)

    # ---- input ----------------------------------------------------------------------------------
    def key(self, name: str, now_s: float) -> str | None:
        """Apply one key; QUIT for q."""
        if name == "q":
            return QUIT
        if self.panel.press(name, now_s):
            return None
        if name in self.modes:
            label, main, sub = self.modes[name]
            self._command(now_s, label, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                          main, sub)
        elif name in (ARM_KEY, DISARM_KEY):
            self._command(now_s, "arm" if name == ARM_KEY else "disarm", mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                          1 if name == ARM_KEY else 0)
        return None

    def _command(self, now_s: float, label: str, command: int, *params: float, quiet: bool = False) -> None:
        values = list(params) + [0.0] * (7 - len(params))
        message = self.master.mav.command_long_encode(self.master.target_system, self.master.target_component,
                                                      command, 0, *values)
        self.master.mav.send(message)
        self._pending[command] = _Pending("" if quiet else label, message, now_s)
        if not quiet:
            self.result = f"{label} ..."

    # ---- the link -------------------------------------------------------------------------------
    def tick(self, now_s: float) -> None:
        while (msg := self.master.recv_match(blocking=False)) is not None:
            self._handle(msg)
        if now_s >= self._next_beat_s:
            self.master.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._next_beat_s = now_s + HEARTBEAT_PERIOD_S
        if now_s >= self._next_send_s:
            self.master.mav.send(stick_message(self.master.mav, self.autopilot, self.master.target_system,
                                               self.master.target_component, self.panel.sticks(now_s), self.channels))
            self.sent += 1
            # on schedule, but never a burst to catch up after a stall
            self._next_send_s = max(self._next_send_s + self.period_s, now_s)
        for command, pending in list(self._pending.items()):
            if now_s - pending.sent_s < RETRY_S:
                continue
            if pending.attempts >= MAX_ATTEMPTS:
                del self._pending[command]
                if pending.label:
                    self.result = f"{pending.label}: no answer"
            else:
                self.master.mav.send(pending.message)
                pending.sent_s, pending.attempts = now_s, pending.attempts + 1

    def _handle(self, msg) -> None:
        if msg.get_type() == "BAD_DATA" or not mc.from_target(self.master, msg) \
                or msg.get_srcComponent() != mc.AUTOPILOT_COMPONENT:
            return
        kind = msg.get_type()
        if kind == "COMMAND_ACK":
            pending = self._pending.get(msg.command)
            if pending is not None and msg.result != mavlink.MAV_RESULT_IN_PROGRESS:
                del self._pending[msg.command]
                if pending.label:
                    self.result = f"{pending.label}: {mc.result_name(msg.result).removeprefix('MAV_RESULT_')}"
        elif kind == "STATUSTEXT":
            self.status_text = self._texts.feed(msg) or self.status_text
        else:
            self.latest[kind] = msg

    # ---- what a person sees ---------------------------------------------------------------------
    @property
    def armed(self) -> bool | None:
        beat = self.latest.get("HEARTBEAT")
        return None if beat is None else bool(beat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> str:
        beat = self.latest.get("HEARTBEAT")
        return "-" if beat is None else mc.mavutil.mode_string_v10(beat)

    def status_line(self) -> str:
        """Mode, arming, position NED, altitude above home and ground speed, on one line."""
        armed = {None: "-", True: "ARMED", False: "disarmed"}[self.armed]
        line = f"{self.mode:10s} {armed:8s}"
        sys_status = self.latest.get("SYS_STATUS")
        if sys_status is not None and self.armed is False:
            ready = sys_status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
            line += " ready" if ready else " not-ready"
        if (position := self.latest.get("GLOBAL_POSITION_INT")) is not None:
            line += f"  alt {position.relative_alt / 1000:6.2f} m"
        if (local := self.latest.get("LOCAL_POSITION_NED")) is not None:
            line += (f"  speed {math.hypot(local.vx, local.vy):4.2f} m/s  climb {-local.vz:5.2f} m/s"
                     f"  NED {local.x:6.2f} {local.y:6.2f} {local.z:6.2f} m")
        return line

    def lines(self, now_s: float) -> list[str]:
        s = self.panel.sticks(now_s)
        wire = "RC_CHANNELS_OVERRIDE" if self.ardupilot else "MANUAL_CONTROL"
        modes = "  ".join(f"{key} {label}" for key, (label, _, _) in self.modes.items())
        return [f"slidequad-gcs joystick  vehicle {self.master.target_system}  {wire} at {1 / self.period_s:g} Hz"
                f"  ({self.sent} sent)",
                self.status_line(),
                f"sticks  roll {s.roll:+.2f}  pitch {s.pitch:+.2f}  yaw {s.yaw:+.2f}  throttle {s.throttle:.2f}",
                f"last    {self.result}",
                f"vehicle {self.status_text}",
                "",
                "w/s pitch  a/d roll  left/right or ,/. yaw  up/down or i/k throttle  "
                "space centre  m mid throttle  x zero throttle",
                f"{modes}  {ARM_KEY} arm  {DISARM_KEY} disarm  q quit"]


def stick_channels(master) -> tuple[int, int, int, int]:
    """ArduPilot's RCMAP channels of roll, pitch, throttle and yaw, read from the vehicle (its
    defaults when it has no such parameters)."""
    try:
        return tuple(int(param_client.get(master, name).value) for name in RCMAP_NAMES)
    except mc.GcsError:
        return DEFAULT_CHANNELS


_CURSES_KEYS = {curses.KEY_UP: "up", curses.KEY_DOWN: "down", curses.KEY_LEFT: "left", curses.KEY_RIGHT: "right"}


def key_name(code: int) -> str | None:
    """The name a curses key code has in the key tables (None: a key with no name)."""
    if code in _CURSES_KEYS:
        return _CURSES_KEYS[code]
    return chr(code) if 0 <= code < 256 else None


def run_terminal(session: JoystickSession, redraw_s: float = 0.1) -> None:
    """The curses screen: read keys, tick the session, redraw in place; returns on q. The terminal
    is restored however it ends (curses.wrapper), Ctrl-C included."""
    curses.wrapper(_screen, session, redraw_s)


def _screen(stdscr, session: JoystickSession, redraw_s: float) -> None:
    try:
        curses.curs_set(0)
    except curses.error:  # a terminal that cannot hide its cursor
        pass
    stdscr.nodelay(True)
    stdscr.keypad(True)
    session.request_telemetry(time.monotonic())
    next_draw = -math.inf
    while True:
        now = time.monotonic()
        while (code := stdscr.getch()) != -1:
            name = key_name(code)
            if name is not None and session.key(name, now) == QUIT:
                return
        session.tick(now)
        if now >= next_draw:
            next_draw = now + redraw_s
            _draw(stdscr, session.lines(now))
        time.sleep(0.005)


def _draw(stdscr, lines: list[str]) -> None:
    _follow_terminal_size(stdscr)
    height, width = stdscr.getmaxyx()
    stdscr.erase()
    for row, text in enumerate(lines[:height]):
        try:
            stdscr.addnstr(row, 0, text, max(0, width - 1))
        except curses.error:  # the bottom-right cell of a tiny terminal
            pass
    stdscr.refresh()


def _follow_terminal_size(stdscr) -> None:
    """Resize the screen to the terminal's size, even if the terminal changed size before curses
    could hear of it (a terminal multiplexer sizing its window as the program starts)."""
    try:
        columns, rows = os.get_terminal_size(sys.__stdout__.fileno())
    except OSError:
        return
    if (rows, columns) != stdscr.getmaxyx():
        curses.resizeterm(rows, columns)
