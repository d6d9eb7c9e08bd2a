"""The height bias estimator (slidequad_fc.height_bias) against PX4's BiasEstimator rules."""

from __future__ import annotations

import numpy as np
import pytest

from slidequad_fc.height_bias import BIAS_GATE_SD, OFFSET_TAU_S, HeightBias

BARO_VAR_M2 = 0.01  # EKF_BARO_NOISE 0.1 m
HEIGHT_VAR_M2 = 0.003
STEP_US = 20_000    # the baro's 50 Hz


def _feed(bias: HeightBias, innovations) -> None:
    for k, innovation in enumerate(innovations):
        bias.update(k * STEP_US, float(innovation), BARO_VAR_M2, HEIGHT_VAR_M2)


def test_white_innovations_leave_the_bias_exactly_zero():
    # GIVEN a healthy sensor: zero-mean innovations of its noise, 60 s of them
    bias = HeightBias()
    _feed(bias, np.random.default_rng(1).normal(0.0, 0.1, 3000))
    # THEN no offset ever shows and the bias stays exactly what it was (the fusion is unchanged)
    assert not bias.offset_detected() and bias.value == 0.0 and bias.variance == 0.0


def test_one_sign_for_longer_than_the_monitor_time_constant_is_an_offset_and_is_learned():
    # GIVEN an offset of 0.1 m (inside the gate: 3 SD of 0.11 m)
    bias = HeightBias()
    _feed(bias, [0.1] * round(OFFSET_TAU_S * 1e6 / STEP_US))
    assert not bias.offset_detected()  # exactly the time constant: not yet
    bias.update(round(OFFSET_TAU_S * 1e6) + STEP_US, 0.1, BARO_VAR_M2, HEIGHT_VAR_M2)
    assert bias.offset_detected()
    # THEN the next sample is learned, with a gain of at most a half (the variance stops at the reading's)
    before = bias.value
    bias.update(round(OFFSET_TAU_S * 1e6) + 2 * STEP_US, 0.1, BARO_VAR_M2, HEIGHT_VAR_M2)
    gain = (bias.value - before) / 0.1
    assert 0.0 < gain <= BARO_VAR_M2 / (2 * BARO_VAR_M2 + HEIGHT_VAR_M2) + 1e-12
    assert 0.0 < bias.variance <= BARO_VAR_M2


def test_an_innovation_past_the_gate_is_not_learned_but_shifts_move_the_bias():
    bias = HeightBias()
    _feed(bias, [0.1] * 200)  # an offset: learning
    learned = bias.value
    gate_m = BIAS_GATE_SD * (bias.variance + BARO_VAR_M2 + HEIGHT_VAR_M2) ** 0.5
    bias.update(200 * STEP_US, 2.0 * gate_m, BARO_VAR_M2, HEIGHT_VAR_M2)
    assert bias.value == learned
    bias.shift(-5.0)
    assert bias.value == pytest.approx(learned - 5.0)
