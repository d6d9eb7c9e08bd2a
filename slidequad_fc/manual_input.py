"""Whether a pilot's sticks are there: PX4's manual control selection and loss detection, and
ArduCopter's radio failsafe.

Why a module of its own: which input the vehicle flies on (RC or a MAVLink joystick), when it counts
as lost and what the operator is told are the autopilots' rules, and the commander and the failsafe
only need the verdict. The link decodes MANUAL_CONTROL / RC_CHANNELS_OVERRIDE into `ManualInput`
samples and hands them here with their source; the commander asks `present(now_us)` and `latest`.

PX4 (`ManualInputMonitor`; commander's ManualControl selector and rcAndDataLinkCheck):
- Sources: RC (PX4's input_rc) and one per MAVLink instance (a joystick's MANUAL_CONTROL).
  COM_RC_IN_MODE (INT32, default 3) says which are taken: 0 RC only, 1 MAVLink only (the first
  instance heard while it stays valid), 2 RC or MAVLink, switching only when the current one
  times out, 3 the first valid source, kept until reboot, 4 none (manual control disabled),
  5-8 priorities (5 RC > MAVLink 1 > 2, 6 MAVLink 1 > 2 > RC, 7 RC > MAVLink 2 > 1, 8 MAVLink 2 >
  1 > RC): a source of higher priority takes over as soon as it is valid.
- Present: the chosen source's last sample is no older than COM_RC_LOSS_T (default 0.5 s).
- Lost (the failsafe flag, `lost`): not present, except with COM_RC_IN_MODE 4, where it is never
  lost. "Manual control lost" (critical) when a once-valid input times out, "Manual control
  regained after N.N s" (info) when it returns; nothing before the first valid sample.
- Arming: "No manual control input" blocks only a mode that needs the sticks (PX4's mode
  requirements: Position, Altitude, Stabilized, Acro, Manual), which can then neither arm nor be
  selected (PX4 clears their arming and can-run bits); `arming_failure` says it.
- COM_RCL_EXCEPT (INT32 bitmask, default 0): where a loss is no failsafe: bit 0 Mission, bit 1
  the other auto modes (Hold, Takeoff, Land, Return...), bit 2 Offboard (`loss_excepted`).

ArduCopter (`RadioFailsafe`; Copter::read_radio, set_throttle_and_failsafe): with FS_THR_ENABLE
(default 1) on, the radio fails when no new frame has arrived for RC_FS_TIMEOUT (1 s) once one
was seen, or when the throttle PWM is below FS_THR_VALUE (975) for 3 frames in a row; a good
throttle counts back down and clears it. ArduCopter also fails an armed vehicle that never had a
radio; its SITL always has a simulated receiver, this vehicle has none, so a vehicle flown
without sticks (GUIDED, AUTO over MAVLink) keeps flying. "Radio Failsafe" / "Radio Failsafe Cleared".
"""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

from slidequad_fc.events import Severity, StatusText
from slidequad_fc.params import ParamDef, ParamKind
from slidequad_fc.setpoints import ManualInput

PARAMS = (
    ParamDef("COM_RC_LOSS_T", 0.5, 0.0, 35.0, "s", "Manual control is lost after this long without input"),
    ParamDef("COM_RC_IN_MODE", 3, 0, 8, "enum",
             "Manual input source: 0 RC, 1 MAVLink, 2 either (fallback), 3 first kept, 4 none, 5-8 priorities",
             kind=ParamKind.INT32),
    ParamDef("COM_RCL_EXCEPT", 0, 0, 7, "bitmask",
             "No manual control loss failsafe in: bit 0 Mission, bit 1 other auto modes, bit 2 Offboard",
             kind=ParamKind.INT32),
    ParamDef("FS_THR_ENABLE", 1, 0, 7, "enum", "ArduCopter radio failsafe: 0 disabled, else its action",
             kind=ParamKind.INT32),
    ParamDef("FS_THR_VALUE", 975, 910, 1100, "PWM", "ArduCopter: throttle PWM below this is a radio failsafe",
             kind=ParamKind.INT32),
    ParamDef("RC_FS_TIMEOUT", 1.0, 0.5, 10.0, "s", "ArduCopter: radio failsafe after this long without a frame"),
)

LOST_TEXT = "Manual control lost"
NO_INPUT_TEXT = "No manual control input"
RADIO_FAILSAFE_TEXT = "Radio Failsafe"
RADIO_FAILSAFE_CLEARED_TEXT = "Radio Failsafe Cleared"
FS_COUNTER = 3  # ArduCopter: low-throttle frames in a row before the radio failsafe


def regained_text(gap_s: float) -> str:
    return f"Manual control regained after {gap_s:.1f} s"


class SourceKind(IntEnum):
    RC = 0
    MAVLINK = 1


class InputSource(NamedTuple):
    """Where a sample came from: RC, or the MAVLink instance (1, 2...: the link's endpoint order)."""

    kind: SourceKind
    instance: int = 0


class RcLossException(IntEnum):
    """COM_RCL_EXCEPT's bits: the kinds of mode in which a manual control loss is no failsafe."""

    MISSION = 0
    AUTO = 1
    OFFBOARD = 2


def loss_excepted(kind: RcLossException, except_bits: float) -> bool:
    return bool(int(except_bits) & (1 << int(kind)))


def _priority(mode: int, source: InputSource) -> int:
    """Higher wins, in COM_RC_IN_MODE's priority modes 5-8."""
    rc = source.kind is SourceKind.RC
    if mode == 5:
        return 100 if rc else 50 - source.instance
    if mode == 6:
        return 0 if rc else 50 - source.instance
    if mode == 7:
        return 100 if rc else source.instance
    return 0 if rc else 1 + source.instance  # mode 8


class ManualInputMonitor:
    """PX4's manual control selection and loss detection (see the module notes)."""

    def __init__(self, params: dict[str, float]):
        self.set_params(params)
        self._source: InputSource | None = None  # the chosen source
        self._first: InputSource | None = None  # COM_RC_IN_MODE 3: the first valid source, for good
        self._latest: ManualInput | None = None
        self._last_valid_us: int | None = None  # last sample of the chosen source (None: never one)
        self._lost_flag = True
        self._seen_before = False  # valid at an earlier update (PX4 words no first "regained")
        self._previous_valid_us = 0  # the last sample time an update found valid
        self._texts: list[StatusText] = []

    def set_params(self, params: dict[str, float]) -> None:
        self._loss_us = int(params["COM_RC_LOSS_T"] * 1e6)
        self._mode = int(params["COM_RC_IN_MODE"])
        self._except_bits = params["COM_RCL_EXCEPT"]

    def note_input(self, now_us: int, source: InputSource, sample: ManualInput) -> bool:
        """One decoded sample; True when it is the one the vehicle flies on."""
        if not self._accepts(now_us, source):
            return False
        self._source, self._latest, self._last_valid_us = source, sample, now_us
        if self._mode == 3 and self._first is None:
            self._first = source
        return True

    def _accepts(self, now_us: int, source: InputSource) -> bool:
        mode = self._mode
        if mode == 4 or (mode == 0 and source.kind is not SourceKind.RC) or (
                mode == 1 and source.kind is not SourceKind.MAVLINK):
            return False
        if mode == 3 and self._first is not None:
            return source == self._first
        if source == self._source or not self.present(now_us):
            return True
        return mode >= 5 and _priority(mode, source) > _priority(mode, self._source)

    def present(self, now_us: int) -> bool:
        """The chosen input is fresh (COM_RC_LOSS_T) and the parameters allow manual control."""
        return (self._mode != 4 and self._last_valid_us is not None
                and now_us - self._last_valid_us <= self._loss_us)

    @property
    def latest(self) -> ManualInput | None:
        """The chosen source's last sample (stale once `present` is False), None before any."""
        return self._latest

    @property
    def source(self) -> InputSource | None:
        return self._source

    @property
    def lost(self) -> bool:
        """PX4's failsafe flag as of the last `update`: never set with manual control disabled (4)."""
        return self._lost_flag

    def update(self, now_us: int) -> None:
        """Once per commander cycle: the loss and regain texts."""
        if self._mode == 4:
            self._lost_flag = False
            return
        present = self.present(now_us)
        if not present and not self._lost_flag and self._seen_before:
            self._texts.append(StatusText(Severity.CRITICAL, LOST_TEXT))
        elif present and self._lost_flag and self._seen_before:
            gap_s = (now_us - self._previous_valid_us) / 1e6
            self._texts.append(StatusText(Severity.INFO, regained_text(gap_s)))
        if present:
            self._previous_valid_us = self._last_valid_us
            self._seen_before = True
        self._lost_flag = not present

    def arming_failure(self, now_us: int, mode_needs_manual: bool) -> str | None:
        """PX4's "No manual control input", when the selected mode needs sticks that are not there."""
        if mode_needs_manual and not self.present(now_us):
            return NO_INPUT_TEXT
        return None

    def loss_excepted(self, kind: RcLossException) -> bool:
        return loss_excepted(kind, self._except_bits)

    def pop_texts(self) -> list[StatusText]:
        texts, self._texts = self._texts, []
        return texts


class RadioFailsafe:
    """ArduCopter's radio failsafe (see the module notes). `note_frame` per new RC frame (an
    override or a MANUAL_CONTROL), `update` per cycle; `failsafe` is the state."""

    def __init__(self, params: dict[str, float]):
        self.set_params(params)
        self.failsafe = False
        self._counter = 0
        self._last_frame_us: int | None = None
        self._texts: list[StatusText] = []

    def set_params(self, params: dict[str, float]) -> None:
        self._enabled = int(params["FS_THR_ENABLE"]) != 0
        self._threshold_pwm = params["FS_THR_VALUE"]
        self._timeout_us = int(params["RC_FS_TIMEOUT"] * 1e6)

    def note_frame(self, now_us: int, throttle_pwm: int) -> None:
        self._last_frame_us = now_us
        if not self._enabled:
            return
        if throttle_pwm < self._threshold_pwm:
            if self.failsafe:
                return
            self._counter = min(self._counter + 1, FS_COUNTER)
            if self._counter >= FS_COUNTER:
                self._set(True)
        else:
            self._counter = max(self._counter - 1, 0)
            if self._counter == 0 and self.failsafe:
                self._set(False)

    def update(self, now_us: int) -> None:
        if self.failsafe or not self._enabled or self._last_frame_us is None:
            return
        if now_us - self._last_frame_us >= self._timeout_us:
            self._set(True)

    @property
    def valid(self) -> bool:
        """ArduCopter's has_valid_input: no failsafe and no low-throttle count under way."""
        return not self.failsafe and self._counter == 0

    @property
    def present(self) -> bool:
        """The pilot's sticks count: a frame was seen and the input is valid (as of `update`)."""
        return self._last_frame_us is not None and self.valid

    def _set(self, failsafe: bool) -> None:
        self.failsafe = failsafe
        self._texts.append(StatusText(Severity.WARNING, RADIO_FAILSAFE_TEXT if failsafe
                                      else RADIO_FAILSAFE_CLEARED_TEXT))

    def pop_texts(self) -> list[StatusText]:
        texts, self._texts = self._texts, []
        return texts
