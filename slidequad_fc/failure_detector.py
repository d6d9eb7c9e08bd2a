"""Arm servo failure detection (PX4's failure detector: FD_ parameters, a condition held for a time).

Why: the sliding arms are actuators, and the paper's point is that the vehicle should still fly
when one of them is in trouble. An arm servo that stops following its command (a jammed lead
screw, a dead servo) is seen by comparing, for each arm, the displacement commanded (what the
last actuator command sent) with what its encoder measures. The servo is a second-order lag with
a slew limit, so a healthy arm trails a command step by up to the whole stroke for a quarter of a
second, but it is then on its way, moving towards the command at up to the slew rate; a stuck
one stays wrong and still. So an arm counts towards a failure while its error is above
FD_ARM_ERR *and* it moves towards the command slower than FD_ARM_VEL (the encoder's velocity);
when that has held for FD_ARM_TTRI seconds the servo is declared failed. That is the shape of
PX4's detector (a threshold held for a trigger time) with the servo's own motion as the witness,
which lets the trigger time be short: in arm_only control a stuck arm leaves roll or pitch with
no actuator at all, and every tenth of a second tilts the vehicle further.

The failure is latched until `reset` (the runtime calls it on disarming): a servo that jammed once
is not trusted again in the same flight. Only fresh encoder samples are judged: while the
encoders deliver nothing new (SIM_ENC_FAIL) the count restarts, so a lost encoder is not taken for
a stuck servo. The runtime runs the detector only while armed. The defaults come from healthy
flights (docs/actuator_faults.md).
"""

from __future__ import annotations

from enum import IntFlag

from slidequad_fc.messages import ArmState
from slidequad_fc.params import ParamDef

PARAMS = (
    ParamDef("FD_ARM_ERR", 0.01, 0.001, 0.2, "m", "Arm tracking error that counts towards a servo failure"),
    ParamDef("FD_ARM_VEL", 0.05, 0.0, 1.0, "m/s", "...while the arm closes in on its command slower than this"),
    ParamDef("FD_ARM_TTRI", 0.15, 0.02, 10.0, "s", "Time both must hold before the servo is failed"),
)


class ArmFault(IntFlag):
    """Which arm servos have failed (the bits of SIM_ARM_STUCK)."""

    NONE = 0
    X = 1
    Y = 2

    def label(self) -> str:
        """"X", "Y" or "X and Y", as the operator is told."""
        return " and ".join(name for bit, name in ((ArmFault.X, "X"), (ArmFault.Y, "Y")) if self & bit)


class ArmFailureDetector:
    """Per arm: how long it has stayed off its command without closing in; `failed` is latched."""

    def __init__(self, params: dict[str, float]):
        self.set_params(params)
        self.reset()

    def set_params(self, v: dict[str, float]) -> None:
        self.error_threshold_m = v["FD_ARM_ERR"]
        self.closing_speed_mps = v["FD_ARM_VEL"]
        self.trigger_us = int(round(v["FD_ARM_TTRI"] * 1e6))

    def reset(self) -> None:
        """Forget every failure and count (on disarming)."""
        self.failed = ArmFault.NONE
        self._suspect_since_us: list[int | None] = [None, None]
        self._last_sample_us: int | None = None

    def update(self, now_us: int, commanded_m: tuple[float, float], measured: ArmState) -> ArmFault:
        """Judge one encoder sample against the command; return the failures latched by this call."""
        if measured.timestamp_us == self._last_sample_us:  # nothing new from the encoders
            self._suspect_since_us = [None, None]
            return ArmFault.NONE
        self._last_sample_us = measured.timestamp_us
        new = ArmFault.NONE
        for k, bit in enumerate((ArmFault.X, ArmFault.Y)):
            if self.failed & bit:
                continue
            error = commanded_m[k] - measured.displacement_m[k]
            closing = measured.velocity_mps[k] if error > 0.0 else -measured.velocity_mps[k]
            if abs(error) <= self.error_threshold_m or closing >= self.closing_speed_mps:
                self._suspect_since_us[k] = None
                continue
            since = self._suspect_since_us[k]
            if since is None:
                self._suspect_since_us[k] = now_us
            elif now_us - since >= self.trigger_us:
                new |= bit
        self.failed |= new
        return new
