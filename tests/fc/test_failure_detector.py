"""The arm servo failure detector: a stuck servo is failed FD_ARM_TTRI after its error and stillness
begin, a healthy servo lagging a command step never is, and stale encoder samples restart the count."""

from __future__ import annotations

import math

from slidequad_fc.failure_detector import PARAMS, ArmFailureDetector, ArmFault
from slidequad_fc.messages import ArmState

DEFAULTS = {p.name: p.default for p in PARAMS}
PERIOD_US = 8000  # the mass_properties task's rate, where the runtime runs it


def _arm(t_us, x, vx, y=0.0, vy=0.0):
    return ArmState(t_us, (x, y), (vx, vy))


def test_a_still_arm_off_its_command_is_failed_after_the_trigger_time_and_latched():
    detector = ArmFailureDetector(DEFAULTS)
    # GIVEN arm X held at 0.02 m while commanded to -0.03 m from t = 0 (arm Y following exactly)
    latched_at = None
    for k in range(100):
        t = k * PERIOD_US
        if detector.update(t, (-0.03, 0.01), _arm(t, 0.02, 0.0, 0.01, 0.0)):
            latched_at = t if latched_at is None else latched_at
    # THEN it is failed at the first sample FD_ARM_TTRI (0.15 s) after the first suspect one, X only
    trigger_us = int(DEFAULTS["FD_ARM_TTRI"] * 1e6)
    assert latched_at == math.ceil(trigger_us / PERIOD_US) * PERIOD_US
    assert detector.failed == ArmFault.X and detector.failed.label() == "X"
    # AND it stays failed when the arm comes back on command, until reset
    detector.update(10**6, (0.02, 0.01), _arm(10**6, 0.02, 0.0, 0.01, 0.0))
    assert detector.failed == ArmFault.X
    detector.reset()
    assert detector.failed == ArmFault.NONE


def test_a_healthy_servo_lagging_a_full_stroke_step_is_never_failed():
    # GIVEN the plant's servo model (w_n 15 rad/s, zeta 0.7, 0.5 m/s slew) stepping 0.06 m each way,
    #       integrated here at 1 ms, sampled at the detector's rate
    wn, zeta, vmax = 15.0, 0.7, 0.5
    detector = ArmFailureDetector(DEFAULTS)
    x = v = 0.0
    worst_error = 0.0
    for ms in range(4000):
        command = 0.06 if (ms // 1000) % 2 == 0 else -0.06
        a = wn * wn * (command - x) - 2.0 * zeta * wn * v
        v = max(-vmax, min(vmax, v + a * 1e-3))
        x += v * 1e-3
        if ms % 8 == 0:
            worst_error = max(worst_error, abs(command - x))
            # WHEN the detector judges it (arm Y idle)
            assert detector.update(ms * 1000, (command, 0.0), _arm(ms * 1000, x, v)) == ArmFault.NONE
    # THEN the error was many times the threshold, yet the servo was never failed: it was closing in
    assert worst_error > 5 * DEFAULTS["FD_ARM_ERR"]
    assert detector.failed == ArmFault.NONE


def test_stale_encoder_samples_restart_the_count():
    detector = ArmFailureDetector(DEFAULTS)
    sample = _arm(0, 0.0, 0.0, 0.03, 0.0)
    # GIVEN arm Y off its command and still, but the encoders deliver one sample and then nothing new
    for k in range(100):
        # THEN a held sample is never judged again: no failure, however long
        assert detector.update(k * PERIOD_US, (0.0, -0.02), sample) == ArmFault.NONE
    # AND fresh samples of both arms stuck fail both, told as "X and Y"
    for k in range(100, 200):
        t = k * PERIOD_US
        detector.update(t, (0.03, -0.02), _arm(t, 0.0, 0.0, 0.03, 0.0))
    assert detector.failed == ArmFault.X | ArmFault.Y and detector.failed.label() == "X and Y"
