"""An IMU bias that appears in flight (MAV_CMD_INJECT_FAILURE WRONG and DRIFT with the SYS_FAIL_*
defaults), as PX4's test_hold_altitude_through_imu_failure injects it into a 10 m hover: the EKF
learns it as its bias state and the vehicle holds its height and place, then lands and disarms.

What makes it learnable: the filter's bias random walks are above the sensor's, and the GPS velocity
gate is as wide in m/s as PX4's (30 SD of the 0.05 m/s sensor noise, PX4's 5 SD of its 0.3 m/s).
With the gate at 5 SD of the sensor noise a tilt from a 0.1 rad/s gyro bias was gated out within a
few seconds and the vehicle flew away; with the random walks at the sensor's a 0.5 m/s^2 bias was
learned at 3 % in 20 s and the vehicle climbed 19 m on an estimate that said 2.7 m.
"""

from __future__ import annotations

import math

import pytest

from firmware_sim.sim.fault_injection import Outcome, Unit
from firmware_sim.sim.sensors import Injected
from slidequad_fc.modes import NavState

from tests.runtime.failsafe_flight import Flight

HOVER_M = 10.0
FAULT_S = 20.0
STEP_S = 0.2


def _hover(flight: Flight) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Take off to HOVER_M and settle; the estimated and the true position there."""
    flight.take_off()
    flight.sitl.run_for(5.0)
    return flight.firmware.bus.latest("vehicle_state").position_ned_m, flight.firmware.latest_truth.state.position_ned_m


def _fly_fault(flight: Flight, unit: Unit, failure: Injected, estimate_ned, truth_ned) -> dict[str, float]:
    """Inject `failure` for FAULT_S, then OK; the largest deviations from the hover meanwhile."""
    assert flight.firmware.inject_failure(unit, failure, 1) is Outcome.ACCEPTED
    worst = dict(estimate_down_m=0.0, true_down_m=0.0, true_horizontal_m=0.0)
    modes = set()
    for _ in range(round(FAULT_S / STEP_S)):
        flight.sitl.run_for(STEP_S)
        estimate = flight.firmware.bus.latest("vehicle_state").position_ned_m
        truth = flight.firmware.latest_truth.state.position_ned_m
        worst["estimate_down_m"] = max(worst["estimate_down_m"], abs(estimate[2] - estimate_ned[2]))
        worst["true_down_m"] = max(worst["true_down_m"], abs(truth[2] - truth_ned[2]))
        worst["true_horizontal_m"] = max(worst["true_horizontal_m"],
                                         math.hypot(truth[0] - truth_ned[0], truth[1] - truth_ned[1]))
        modes.add(flight.commander.nav_state)
    assert modes == {NavState.HOLD}  # no estimator failsafe on the way
    return worst


def _lands(flight: Flight) -> bool:
    assert flight.commander.land(flight.sitl.now_us()).accepted
    disarmed = flight.run_until_disarmed(40.0)
    flight.sitl.run_for(0.1)
    return disarmed and flight.ended_landed_and_disarmed()


@pytest.mark.slow
def test_an_accelerometer_bias_and_drift_are_learned_and_the_height_held():
    # GIVEN a 10 m hover
    with Flight(MIS_TAKEOFF_ALT=HOVER_M) as flight:
        estimate, truth = _hover(flight)
        # WHEN the accelerometer reads 0.5 m/s^2 high on every axis for 20 s (WRONG)
        wrong = _fly_fault(flight, Unit.ACCEL, Injected.WRONG, estimate, truth)
        # THEN the EKF has learned the vertical part (measured 0.50 m/s^2 with the 0.02 turn-on bias)
        # and the height estimate stayed within 1 m (PX4's test's bound; measured 0.22 m), the true
        # height within 2 m (measured 1.0 m: the baro's bias learns part of the error before the EKF does)
        _, accel_bias_z = flight.firmware.estimator.bias_estimates()
        assert 0.4 < accel_bias_z < 0.6
        assert wrong["estimate_down_m"] < 1.0 and wrong["true_down_m"] < 2.0 and wrong["true_horizontal_m"] < 2.0
        assert flight.firmware.inject_failure(Unit.ACCEL, Injected.OK, 1) is Outcome.ACCEPTED
        # WHEN it then drifts by 0.02 m/s^2 a second for 20 s (DRIFT: 0.4 m/s^2 at the end)
        drift = _fly_fault(flight, Unit.ACCEL, Injected.DRIFT, estimate, truth)
        # THEN it is followed as well (measured: bias 0.34 m/s^2 at the end, estimate within 0.23 m,
        # truth 0.94 m)
        assert drift["estimate_down_m"] < 1.0 and drift["true_down_m"] < 2.0 and drift["true_horizontal_m"] < 2.0
        assert flight.firmware.inject_failure(Unit.ACCEL, Injected.OK, 1) is Outcome.ACCEPTED
        # AND it lands and disarms: the land detector sees the touchdown
        assert _lands(flight)


@pytest.mark.slow
def test_a_gyro_bias_and_drift_are_learned_and_the_vehicle_holds_its_place():
    # GIVEN a 10 m hover
    with Flight(MIS_TAKEOFF_ALT=HOVER_M) as flight:
        estimate, truth = _hover(flight)
        # WHEN the gyro reads 0.1 rad/s high on every axis for 20 s (WRONG)
        wrong = _fly_fault(flight, Unit.GYRO, Injected.WRONG, estimate, truth)
        # THEN the EKF has learned it on every axis (roll and pitch from the GPS velocity, yaw from
        # the magnetometer: measured 0.101, 0.094, 0.092 rad/s) and the vehicle stayed within a few
        # metres of its place (measured 3.0 m) and 1 m of its height (0.16 m), in Hold throughout
        gyro_bias, _ = flight.firmware.estimator.bias_estimates()
        assert all(0.08 < b < 0.12 for b in gyro_bias), gyro_bias
        assert wrong["estimate_down_m"] < 1.0 and wrong["true_down_m"] < 1.0 and wrong["true_horizontal_m"] < 5.0
        assert flight.firmware.inject_failure(Unit.GYRO, Injected.OK, 1) is Outcome.ACCEPTED
        # WHEN it then drifts by 0.005 rad/s a second for 20 s (DRIFT: 0.1 rad/s at the end)
        drift = _fly_fault(flight, Unit.GYRO, Injected.DRIFT, estimate, truth)
        # THEN it is followed as well (measured: within 2.8 m and 0.16 m)
        assert drift["estimate_down_m"] < 1.0 and drift["true_down_m"] < 1.0 and drift["true_horizontal_m"] < 5.0
        assert flight.firmware.inject_failure(Unit.GYRO, Injected.OK, 1) is Outcome.ACCEPTED
        # AND it lands and disarms
        assert _lands(flight)
