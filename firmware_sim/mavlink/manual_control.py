"""The pilot's sticks on MAVLink: MANUAL_CONTROL (#69) and RC_CHANNELS_OVERRIDE (#70), read as the
profile's autopilot reads them, handed to the flight code as `ManualInput`; and RC_CHANNELS (#65).

PX4 (mavlink_receiver; the generic profile reads as PX4): MANUAL_CONTROL addressed to us (target 0 or our system id) is a joystick
sample of its MAVLink instance: x pitch (forward positive), y roll, r yaw over +-1000, z thrust
0..1000 (QGroundControl's range, which PX4 maps onto its -1..1 throttle; here 0..1); buttons are
not sticks. Values beyond the range are clamped, as PX4's stick consumers clamp them.
RC_CHANNELS_OVERRIDE becomes PX4's RC input, which flies nothing until a radio calibration maps
its channels (RC_MAP_ROLL... default 0, unassigned): taken but ignored. PX4 sends RC_CHANNELS only
from an RC receiver, so `rc_channels` has nothing to say for it.

ArduPilot (GCS_MAVLINK::handle_rc_channels_override, handle_manual_control, RC_Channel):
- Only from SYSID_MYGCS (default 255). RC_CHANNELS_OVERRIDE: channels 1-8 UINT16_MAX ignored, 0
  releases the channel; 9-18 0 and UINT16_MAX ignored, UINT16_MAX-1 releases. An override lasts
  RC_OVERRIDE_TIME (3 s; 0 overrides off, negative for ever), then the channel goes back to the
  radio, which this vehicle has not: no value.
- MANUAL_CONTROL addressed exactly to our system id overrides the RCMAP_ROLL, _PITCH, _THROTTLE,
  _YAW channels (defaults 1-4): y roll, -x pitch (forward is low PWM), r yaw map +-1000 onto
  RCn_MIN..RCn_MAX, z 0..1000 the throttle; a negative z drops the message (Copter has no negative
  thrust), INT16_MAX releases that channel.
- Sticks from the channels as the modes get them: roll, pitch, yaw around RCn_TRIM with their dead
  zones, clamped to RCn_MIN..MAX; throttle above RCn_MIN plus its dead zone (stick_shaping's AC_RC_*).
- The flight-mode channel FLTMODE_CH (5; 0 none) in bands <1231, <1361, <1491, <1621, <1750, and
  above (PWM <= 800 or >= 2200 is an error, ignored), a new position held 200 ms (the switch
  debounce), selects FLTMODE1..6 (`sink.select_mode`): so MAVProxy's `switch N` changes the mode.
  Read only while the radio is valid.
- The radio failsafe (slidequad_fc.manual_input.RadioFailsafe: FS_THR_ENABLE, FS_THR_VALUE,
  RC_FS_TIMEOUT) on every frame (a message that changed channels) with a throttle value, and
  timed in `update`; each change goes to `on_radio_failsafe(now_us, failsafe)` with ArduCopter's text.
- RC_CHANNELS: the channels' PWM (0: no value), chancount up to the last channel with a value,
  rssi 255 (unknown: no receiver).
"""

from __future__ import annotations

from typing import Callable, Hashable, Protocol

from pymavlink.dialects.v20 import common as mavlink

from slidequad_fc.manual_input import InputSource, RadioFailsafe, SourceKind
from slidequad_fc.params import ParamDef, ParamKind, ParamStore
from slidequad_fc.setpoints import ManualInput
from slidequad_fc.stick_shaping import (AC_DZ_ROLL_PITCH_PWM, AC_DZ_THROTTLE_PWM, AC_DZ_YAW_PWM, AC_RC_MAX_PWM,
                                        AC_RC_MIN_PWM, AC_RC_TRIM_PWM)

PARAMS = (
    ParamDef("SYSID_MYGCS", 255, 1, 255, "", "ArduPilot: the ground station whose sticks are taken",
             kind=ParamKind.INT32),
    ParamDef("RC_OVERRIDE_TIME", 3.0, -1.0, 120.0, "s", "ArduPilot: an RC override lasts this long (0 off, <0 ever)"),
    ParamDef("FLTMODE_CH", 5, 0, 16, "", "ArduPilot: flight-mode channel (0: none)", kind=ParamKind.INT32),
    ParamDef("FLTMODE1", 0, 0, 30, "", "ArduCopter mode of switch position 1 (PWM below 1231)", kind=ParamKind.INT32),
    ParamDef("FLTMODE2", 0, 0, 30, "", "ArduCopter mode of switch position 2 (1231-1360)", kind=ParamKind.INT32),
    ParamDef("FLTMODE3", 0, 0, 30, "", "ArduCopter mode of switch position 3 (1361-1490)", kind=ParamKind.INT32),
    ParamDef("FLTMODE4", 0, 0, 30, "", "ArduCopter mode of switch position 4 (1491-1620)", kind=ParamKind.INT32),
    ParamDef("FLTMODE5", 0, 0, 30, "", "ArduCopter mode of switch position 5 (1621-1749)", kind=ParamKind.INT32),
    ParamDef("FLTMODE6", 0, 0, 30, "", "ArduCopter mode of switch position 6 (1750 and above)", kind=ParamKind.INT32),
    ParamDef("RCMAP_ROLL", 1, 1, 16, "", "ArduPilot: roll channel", kind=ParamKind.INT32),
    ParamDef("RCMAP_PITCH", 2, 1, 16, "", "ArduPilot: pitch channel", kind=ParamKind.INT32),
    ParamDef("RCMAP_THROTTLE", 3, 1, 16, "", "ArduPilot: throttle channel", kind=ParamKind.INT32),
    ParamDef("RCMAP_YAW", 4, 1, 16, "", "ArduPilot: yaw channel", kind=ParamKind.INT32),
)
# ArduPilot's integer types: SYSID_MYGCS INT16; FLTMODE_CH, FLTMODE1-6, RCMAP_* INT8

CHANNELS = 18
UINT16_MAX = 0xFFFF
INT16_MAX = 0x7FFF
RC_MIN_LIMIT_PWM, RC_MAX_LIMIT_PWM = 800, 2200  # a mode switch reading outside is an error
MODE_BANDS_PWM = (1231, 1361, 1491, 1621, 1750)  # upper bounds of positions 1-5
SWITCH_DEBOUNCE_US = 200_000
ANGLE_HIGH_IN, RANGE_HIGH_IN = 4500, 1000  # ArduPilot's control_in scale of angle and range channels
PX4, ARDUPILOT = mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
StatusTextSender = Callable[[int, str, Hashable], None]  # (MAV_SEVERITY, text, target; None: every peer)


class ManualInputSink(Protocol):
    """Where the sticks go (the commander's side, wired by the vehicle)."""

    def manual_input(self, now_us: int, sample: ManualInput, source: InputSource) -> None: ...

    def select_mode(self, now_us: int, custom_mode: int) -> None: ...


def angle_control(pwm: int, dead_zone: int) -> float:
    """RC_Channel::pwm_to_angle_dz_trim / 4500: -1..1 around the trim, 0 inside the dead zone."""
    pwm = min(max(pwm, AC_RC_MIN_PWM), AC_RC_MAX_PWM)
    high, low = AC_RC_TRIM_PWM + dead_zone, AC_RC_TRIM_PWM - dead_zone
    if pwm > high:
        return (ANGLE_HIGH_IN * (pwm - high) // (AC_RC_MAX_PWM - high)) / ANGLE_HIGH_IN
    if pwm < low:
        return -(ANGLE_HIGH_IN * (low - pwm) // (low - AC_RC_MIN_PWM)) / ANGLE_HIGH_IN
    return 0.0


def yaw_control(pwm: int, dead_zone: int) -> float:
    """RC_Channel::norm_input_dz (the yaw the modes read): -1..1 around the trim."""
    high, low = AC_RC_TRIM_PWM + dead_zone, AC_RC_TRIM_PWM - dead_zone
    if pwm < low:
        value = (pwm - low) / (low - AC_RC_MIN_PWM)
    elif pwm > high:
        value = (pwm - high) / (AC_RC_MAX_PWM - high)
    else:
        value = 0.0
    return min(max(value, -1.0), 1.0)


def range_control(pwm: int, dead_zone: int) -> float:
    """RC_Channel::pwm_to_range_dz / 1000: 0..1 above the minimum plus the dead zone."""
    pwm = min(max(pwm, AC_RC_MIN_PWM), AC_RC_MAX_PWM)
    low = AC_RC_MIN_PWM + dead_zone
    if pwm > low:
        return (RANGE_HIGH_IN * (pwm - low) // (AC_RC_MAX_PWM - low)) / RANGE_HIGH_IN
    return 0.0


def mode_switch_position(pwm: int) -> int | None:
    """The 6-position switch (0-5), None for an out-of-range reading."""
    if pwm <= RC_MIN_LIMIT_PWM or pwm >= RC_MAX_LIMIT_PWM:
        return None
    for position, bound in enumerate(MODE_BANDS_PWM):
        if pwm < bound:
            return position
    return len(MODE_BANDS_PWM)


def _override_pwm(value_in: int, offset: int, scaler: float, reversed_: bool = False) -> int:
    """GCS_MAVLINK::manual_override: a MANUAL_CONTROL axis onto RCn_MIN..MAX (0: release)."""
    if value_in == INT16_MAX:
        return 0
    if reversed_:
        value_in = -value_in
    return int(AC_RC_MIN_PWM + (AC_RC_MAX_PWM - AC_RC_MIN_PWM) * (value_in + offset) / scaler)


class ManualControlServer:
    """Decodes the pilot's messages for the profile's autopilot (see the module notes).

    `instance_of(peer)`: the MAVLink instance a peer talks through (PX4's joystick sources);
    `status_text(severity, text, target)`: the vehicle's STATUSTEXT sender;
    `on_radio_failsafe(now_us, failsafe)`: ArduCopter's radio failsafe changed (the failsafe's action)."""

    MESSAGE_TYPES = ("MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE")

    def __init__(self, system_id: int, component_id: int, autopilot: int, store: ParamStore,
                 sink: ManualInputSink, instance_of: Callable[[Hashable], int],
                 status_text: StatusTextSender, on_radio_failsafe: Callable[[int, bool], None]):
        self.system_id, self.component_id = system_id, component_id
        self._autopilot = autopilot
        self._store = store
        self._sink = sink
        self._instance_of = instance_of
        self._status_text = status_text
        self._on_radio_failsafe = on_radio_failsafe
        self._generation = -1
        self._overrides = [0] * CHANNELS  # ArduPilot: each channel's override PWM (0: none)
        self._override_us = [0] * CHANNELS
        self.radio = RadioFailsafe(store.values())
        self._switch_position: int | None = None  # the debounced mode switch position
        self._debounce_position: int | None = None
        self._debounce_since_us = 0

    def _param(self, name: str) -> float:
        return self._store.get(name)

    def _refresh_params(self) -> None:
        if self._store.generation != self._generation:
            self._generation = self._store.generation
            self.radio.set_params(self._store.values())

    # ------------------------------------------------------------------ receive
    def handle(self, msg, peer: Hashable, now_us: int) -> None:
        self._refresh_params()
        kind = msg.get_type()
        if self._autopilot == ARDUPILOT:
            if msg.get_srcSystem() != int(self._param("SYSID_MYGCS")):
                return
            if kind == "RC_CHANNELS_OVERRIDE":
                if msg.target_system in (0, self.system_id) and msg.target_component in (0, self.component_id):
                    self._rc_override(msg, now_us)
            elif msg.target == self.system_id:
                self._ardupilot_manual_control(msg, now_us)
        elif kind == "MANUAL_CONTROL" and msg.target in (0, self.system_id):
            self._sink.manual_input(now_us, px4_manual_input(msg, now_us),
                                    InputSource(SourceKind.MAVLINK, self._instance_of(peer)))

    def _set_override(self, channel: int, pwm: int, now_us: int) -> None:
        if self._param("RC_OVERRIDE_TIME") == 0.0:  # overrides disabled
            return
        self._overrides[channel] = pwm
        self._override_us[channel] = now_us

    def _rc_override(self, msg, now_us: int) -> None:
        values = [getattr(msg, f"chan{n}_raw") for n in range(1, CHANNELS + 1)]
        for channel, value in enumerate(values):
            if channel < 8:
                if value != UINT16_MAX:
                    self._set_override(channel, value, now_us)
            elif value not in (0, UINT16_MAX):
                self._set_override(channel, 0 if value == UINT16_MAX - 1 else value, now_us)
        self._frame(now_us)

    def _ardupilot_manual_control(self, msg, now_us: int) -> None:
        if msg.z < 0:
            return
        self._set_override(self._mapped("RCMAP_ROLL"), _override_pwm(msg.y, 1000, 2000.0), now_us)
        self._set_override(self._mapped("RCMAP_PITCH"), _override_pwm(msg.x, 1000, 2000.0, True), now_us)
        self._set_override(self._mapped("RCMAP_THROTTLE"), _override_pwm(msg.z, 0, 1000.0), now_us)
        self._set_override(self._mapped("RCMAP_YAW"), _override_pwm(msg.r, 1000, 2000.0), now_us)
        self._frame(now_us)

    def _mapped(self, name: str) -> int:
        return int(self._param(name)) - 1

    # ------------------------------------------------------------------ ArduPilot's channels
    def channels_pwm(self, now_us: int) -> list[int]:
        """Each channel's PWM as the vehicle sees it now (0: no value)."""
        timeout_s = self._param("RC_OVERRIDE_TIME")
        if timeout_s == 0.0:
            return [0] * CHANNELS
        return [pwm if pwm and (timeout_s < 0.0 or now_us - since_us < timeout_s * 1e6) else 0
                for pwm, since_us in zip(self._overrides, self._override_us)]

    def _frame(self, now_us: int) -> None:
        """A new RC frame: the sticks to the flight code, the throttle to the radio failsafe."""
        pwm = self.channels_pwm(now_us)
        throttle_pwm = pwm[self._mapped("RCMAP_THROTTLE")]
        if throttle_pwm:
            was = self.radio.failsafe
            self.radio.note_frame(now_us, throttle_pwm)
            self._report_radio(now_us, was)
        self._sink.manual_input(now_us, self._ardupilot_sticks(now_us, pwm), InputSource(SourceKind.RC))

    def _ardupilot_sticks(self, now_us: int, pwm: list[int]) -> ManualInput:
        def angle(name: str, dead_zone: int) -> float:
            value = pwm[self._mapped(name)]
            return angle_control(value, dead_zone) if value else 0.0

        yaw_pwm = pwm[self._mapped("RCMAP_YAW")]
        throttle_pwm = pwm[self._mapped("RCMAP_THROTTLE")]
        return ManualInput(now_us, roll=angle("RCMAP_ROLL", AC_DZ_ROLL_PITCH_PWM),
                           pitch=-angle("RCMAP_PITCH", AC_DZ_ROLL_PITCH_PWM),
                           yaw=yaw_control(yaw_pwm, AC_DZ_YAW_PWM) if yaw_pwm else 0.0,
                           throttle=range_control(throttle_pwm, AC_DZ_THROTTLE_PWM) if throttle_pwm else 0.0,
                           mode_slot=self._switch_position)

    def update(self, now_us: int) -> None:
        """Every receive tick (ArduPilot): the radio failsafe's timeout and the mode switch."""
        if self._autopilot != ARDUPILOT:
            return
        self._refresh_params()
        was = self.radio.failsafe
        self.radio.update(now_us)
        self._report_radio(now_us, was)
        channel = int(self._param("FLTMODE_CH"))
        if channel == 0 or not self.radio.valid:
            return
        position = mode_switch_position(self.channels_pwm(now_us)[channel - 1])
        if position is None or position == self._switch_position:
            self._debounce_position = position
            return
        if position != self._debounce_position:
            self._debounce_position, self._debounce_since_us = position, now_us
        elif now_us - self._debounce_since_us >= SWITCH_DEBOUNCE_US:
            self._switch_position = position
            self._sink.select_mode(now_us, int(self._param(f"FLTMODE{position + 1}")))

    def _report_radio(self, now_us: int, was: bool) -> None:
        for text in self.radio.pop_texts():
            self._status_text(mavlink.MAV_SEVERITY_WARNING, text.text, None)
        if self.radio.failsafe != was:
            self._on_radio_failsafe(now_us, self.radio.failsafe)

    # ------------------------------------------------------------------ RC_CHANNELS
    def rc_channels(self, now_us: int):
        """RC_CHANNELS (#65) as the profile's autopilot sends it; None when it has no RC to show."""
        if self._autopilot != ARDUPILOT:
            return None
        pwm = self.channels_pwm(now_us)
        count = max((n + 1 for n, value in enumerate(pwm) if value), default=0)
        return mavlink.MAVLink_rc_channels_message((now_us // 1000) & 0xFFFFFFFF, count, *pwm, 255)


def px4_manual_input(msg, now_us: int) -> ManualInput:
    """PX4's reading of MANUAL_CONTROL: x pitch, y roll, r yaw /1000, z 0..1000 thrust."""
    def axis(value: int) -> float:
        return min(max(value / 1000.0, -1.0), 1.0)

    return ManualInput(now_us, roll=axis(msg.y), pitch=axis(msg.x), yaw=axis(msg.r),
                       throttle=min(max(msg.z / 1000.0, 0.0), 1.0))
