"""The EKF (slidequad_fc.estimator) open loop, on real flights and on exact synthetic motion.

Flights: the runtime flies the controller on truth while the simulated sensors
(firmware_sim.sim.sensors, default noise) sample the plant at the firmware's rates: IMU 250 Hz, baro
and mag 50 Hz, GPS 10 Hz with 100 ms latency. The recorded messages are replayed into estimators,
which are compared with truth at 50 Hz. Attitude error is the angle of q_est^-1 q_true; tilt error
the angle between the estimated and true directions of gravity in body axes (heading left out).

Each flight starts with 5 s armed at idle on the ground (the filter aligns and learns the gyro
bias there, as before a real take-off). The accuracies reached airborne with the default
parameters (seed 1) are written next to the bounds of `_assert_accurate`; `bench/bench_estimator.py`
prints the firmware's own EKF's. Most of the attitude error is the horizontal accelerometer bias, unobservable without
yaw turns: it reads as a tilt of b / g (0.19 deg for seed 1; seeds 2-4 reach 0.55, 0.16, 0.46 deg
RMS for their biases) and twice that in heading through the 63 deg field inclination. Without it
the error is 0.12-0.14 deg RMS (tilt 0.05 deg).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from firmware_sim.sim.sensors import SensorSuite
from slidequad_fc import estimator as ekf
from slidequad_fc.atmosphere import altitude_from_pressure_m, pressure_from_altitude_pa
from slidequad_fc.estimator import Estimator, EstimatorParams
from slidequad_fc.frames import GRAVITY_MPS2, euler_from_quat, quat_from_euler, rotate_ned_to_body
from slidequad_fc.messages import SensorGps, SensorMag, VehicleState
from tests.fc.estimator_flights import (BARO_MAG_US, EKF_DEFAULTS, GPS_US, GROUND_S, HOME, IMU_US, Q_ACCEL,
                                        SENSOR_DEFAULTS, THRUST_MPS2, accelerating, fly, shift_east, starting_at,
                                        wrong_start)



def _angle_rad(a, b) -> float:
    """Angle of a^-1 b for unit quaternions."""
    dot = abs(a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3])
    return 2.0 * math.acos(min(1.0, dot))


def _tilt_rad(a, b) -> float:
    """Angle between the directions of gravity in the body axes of two attitudes: the roll/pitch
    part of the error, blind to heading (turning an attitude about NED down leaves it unchanged)."""
    za, zb = rotate_ned_to_body(*a, 0.0, 0.0, 1.0), rotate_ned_to_body(*b, 0.0, 0.0, 1.0)
    return math.acos(max(-1.0, min(1.0, sum(x * y for x, y in zip(za, zb)))))


def _replay(events, estimator: Estimator, edit=None) -> dict[str, np.ndarray]:
    """Feed the messages (optionally `edit(kind, message, last_imu_us)` -> message) and compare."""
    fuse = {"imu": estimator.update_imu, "gps": estimator.fuse_gps, "baro": estimator.fuse_baro,
            "mag": estimator.fuse_mag}
    rows = []
    last_imu_us = 0
    for kind, message in events:
        if kind == "truth":
            est = estimator.state(message.timestamp_us)
            dp = [a - b for a, b in zip(est.position_ned_m, message.position_ned_m)]
            dv = [a - b for a, b in zip(est.velocity_ned_mps, message.velocity_ned_mps)]
            rows.append((message.timestamp_us * 1e-6, _angle_rad(est.q, message.q), _tilt_rad(est.q, message.q),
                         math.hypot(dp[0], dp[1]), abs(dp[2]), math.sqrt(sum(x * x for x in dv)),
                         _tilt_rad((1.0, 0.0, 0.0, 0.0), message.q),
                         float(estimator.status(message.timestamp_us).position_valid)))
            continue
        if kind == "imu":
            last_imu_us = message.timestamp_us
        if edit is not None:
            message = edit(kind, message, last_imu_us)
        fuse[kind](message)
    table = np.array(rows)
    return dict(zip(("t_s", "att_rad", "tilt_rad", "pos_h_m", "down_m", "vel_mps", "true_tilt_rad",
                          "position_valid"), table.T))


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _after(result, t0_s: float) -> dict[str, np.ndarray]:
    keep = result["t_s"] >= t0_s
    return {k: v[keep] for k, v in result.items()}


NO_ACCEL_BIAS = {"SIM_ACC_BIAS0": 0.0, "SIM_ACC_BIAS_RW": 0.0}
TRACKING_S = GROUND_S + 6.0  # the figure-eight starts after 6 s of hover


@pytest.fixture(scope="module")
def hover_events():
    # on the ground, take-off, then holding 1 m for 32 s
    return fly(32.0, variants={"no_accel_bias": NO_ACCEL_BIAS})


@pytest.fixture(scope="module")
def figure_eight_events():
    # on the ground, take-off, 6 s of hover, then two laps of the figure-eight (T = 20 s)
    return fly(6.0, laps=2, variants={"no_accel_bias": NO_ACCEL_BIAS})


@pytest.fixture(scope="module")
def hover_result(hover_events):
    estimator = Estimator(EKF_DEFAULTS, HOME)
    return _replay(hover_events["default"].events, estimator), estimator


@pytest.fixture(scope="module")
def figure_eight_result(figure_eight_events):
    return _replay(figure_eight_events["default"].events, Estimator(EKF_DEFAULTS, HOME))


# ----------------------------------------------------------------------------- accuracy in flight
def _assert_accurate(result):
    """Bounds: measured on seed 1 (hover / figure-eight, RMS and max), plus about 25 %: the flights are
    deterministic, so the margin is for changes that re-draw the noise, not for run-to-run scatter.
    The process noise is above the sensors' (PX4's way, so that a bias appearing in flight is
    learned): the steady-flight errors are a little larger than those of a filter tuned to the sensors
    exactly (then: attitude 0.28 deg RMS, max 0.60; height 0.009 m; velocity 0.022 m/s)."""
    r = _after(result, GROUND_S)  # airborne
    # attitude 0.304 / 0.309 deg RMS, max 0.69; tilt 0.209 / 0.211 deg RMS
    assert _rms(r["att_rad"]) < math.radians(0.37) and r["att_rad"].max() < math.radians(0.82)
    assert _rms(r["tilt_rad"]) < math.radians(0.26)
    # horizontal position 0.055 / 0.054 m RMS, max 0.125; height 0.012 / 0.012 m, max 0.034
    assert _rms(r["pos_h_m"]) < 0.07 and r["pos_h_m"].max() < 0.16
    assert _rms(r["down_m"]) < 0.014 and r["down_m"].max() < 0.044
    # velocity 0.026 m/s RMS, max 0.060
    assert _rms(r["vel_mps"]) < 0.03 and r["vel_mps"].max() < 0.07


@pytest.mark.slow
def test_hover_estimate_follows_truth(hover_result):
    # GIVEN alignment and 5 s on the ground, take-off and 32 s of hover, the EKF on the sensors
    result, estimator = hover_result
    # THEN it has settled on the ground by take-off, and follows truth in the air
    at_take_off = dict(zip(np.round(result["t_s"], 2), result["att_rad"]))[GROUND_S]
    assert at_take_off < math.radians(1.0)
    _assert_accurate(result)
    # and every fusion is healthy at the end
    status = estimator.status(result["t_s"][-1] * 1e6)
    assert status.attitude_valid and status.velocity_valid and status.position_valid
    assert status.gps_fused and status.baro_fused and status.mag_fused


@pytest.mark.slow
def test_figure_eight_estimate_follows_truth(figure_eight_result):
    _assert_accurate(figure_eight_result)
    # the flight really tilts (the paper's noise in the loop): a level estimate would fail the bounds
    assert _after(figure_eight_result, TRACKING_S)["true_tilt_rad"].max() > math.radians(4.0)


@pytest.mark.parametrize("flight", ["hover", "figure_eight"])
def test_without_accelerometer_bias_the_attitude_error_is_about_a_tenth_of_a_degree(
        flight, hover_events, figure_eight_events):
    # GIVEN the same flight sensed by an accelerometer without bias: the horizontal bias, which
    # reads exactly like a tilt of b / g and is unobservable without yaw turns, is gone
    events = (hover_events if flight == "hover" else figure_eight_events)["no_accel_bias"].events
    estimator = Estimator(EKF_DEFAULTS, HOME)
    r = _after(_replay(events, estimator), GROUND_S)
    # THEN what remains is the filter's own error (0.15-0.16 deg RMS, tilt 0.09)
    assert _rms(r["att_rad"]) < math.radians(0.2)
    assert _rms(r["tilt_rad"]) < math.radians(0.1)
    # and the filter knows it: the tilt error is of the covariance's size (measured 0.61-0.63 of it:
    # the process noise is above the sensors', so the filter is on the cautious side)
    sd_north, sd_east, _ = estimator.attitude_sd_rad()
    assert 0.4 < _rms(_after(r, GROUND_S + 15.0)["tilt_rad"]) / math.hypot(sd_north, sd_east) < 2.0


def test_gyro_and_vertical_accelerometer_biases_are_learned(hover_events, hover_result):
    # GIVEN turn-on biases of about 1 sigma (0.01 rad/s gyro, 0.02 m/s^2 accel) that then random-walk
    _, estimator = hover_result
    imu = hover_events["default"].imu
    gyro_bias, accel_bias_z = estimator.bias_estimates()
    # THEN by the end of the hover the EKF holds them to a few percent of their size (gyro within
    # 6.5e-4 rad/s: its bias random walk lets it follow a bias that moves in flight)
    assert gyro_bias == pytest.approx(imu.gyro_bias_radps, abs=1e-3)
    assert accel_bias_z == pytest.approx(imu.accel_bias_mps2[2], abs=3e-3)
    assert max(abs(b) for b in imu.gyro_bias_radps) > 5e-3  # there was something to learn


def test_tilt_comes_from_gps_aiding_because_the_accelerometer_never_sees_it(
        figure_eight_events, figure_eight_result):
    # GIVEN the figure-eight, where the vehicle tilts to accelerate and there is no drag
    accel_tilt_errors = []
    imu = None
    for kind, message in starting_at(figure_eight_events["default"].events, TRACKING_S):
        if kind == "imu":
            imu = message
        elif kind == "truth":
            fx, fy, fz = imu.accel_frd_mps2
            level_roll, level_pitch = math.atan2(-fy, -fz), math.atan2(fx, math.hypot(fy, fz))
            accel_tilt_errors.append(_tilt_rad(quat_from_euler(level_roll, level_pitch, message.yaw_rad), message.q))
    tracking = _after(figure_eight_result, TRACKING_S)
    # THEN levelling on the accelerometer would be off by about the whole true tilt (it reads thrust
    # only), while the EKF's tilt error is several times smaller
    assert _rms(accel_tilt_errors) > 0.8 * _rms(tracking["true_tilt_rad"])
    assert _rms(tracking["tilt_rad"]) < 0.25 * _rms(accel_tilt_errors)


def test_gps_latency_compensation_beats_fusing_the_fix_as_if_it_were_current(
        figure_eight_events, figure_eight_result):
    def restamp(kind, message, last_imu_us):  # pretend each fix describes the moment it arrives
        return replace(message, timestamp_us=last_imu_us) if kind == "gps" else message

    naive = _after(_replay(figure_eight_events["default"].events, Estimator(EKF_DEFAULTS, HOME), restamp), GROUND_S)
    honest = _after(figure_eight_result, GROUND_S)
    # measured: velocity RMS 0.032 vs 0.025 m/s, horizontal position 0.061 vs 0.054 m
    assert _rms(naive["vel_mps"]) > 1.2 * _rms(honest["vel_mps"])
    assert _rms(naive["pos_h_m"]) > 1.05 * _rms(honest["pos_h_m"])


# ----------------------------------------------------------------------------- wrong initial attitude
SWITCH_ON_S = TRACKING_S + 10.0  # half-way round the first lap


def _converged_after_s(result, bound_rad) -> float:
    """How long after the start the attitude error stays below the bound."""
    above = np.nonzero(result["att_rad"] >= bound_rad)[0]
    end = result["t_s"][above[-1] + 1] if above.size else result["t_s"][0]
    return float(end - result["t_s"][0])


def test_converges_in_flight_from_a_wrong_attitude_given_with_its_uncertainty(figure_eight_events):
    # GIVEN an EKF switched on during the figure-eight 15 deg off in roll, -10 in pitch, 40 in yaw,
    # declared 0.7 rad uncertain, and knowing nothing of the gyro bias
    events = starting_at(figure_eight_events["default"].events, SWITCH_ON_S)
    estimator = Estimator(EKF_DEFAULTS, HOME, initial_attitude=wrong_start(events), initial_attitude_sd_rad=0.7)
    result = _replay(events, estimator)
    assert result["att_rad"][0] > math.radians(40.0)
    # THEN it is within 2 deg after 5 s, and as accurate as a settled filter 10 s later
    assert _converged_after_s(result, math.radians(2.0)) < 5.0
    assert _rms(_after(result, SWITCH_ON_S + 10.0)["att_rad"]) < math.radians(0.5)


def test_recovers_from_an_overconfident_wrong_attitude_by_resetting_the_yaw(figure_eight_events):
    # GIVEN the same wrong start with the default (small) uncertainty: the 40 deg heading innovation
    # fails the gate, so at first only the GPS-observed tilt converges
    events = starting_at(figure_eight_events["default"].events, SWITCH_ON_S)
    result = _replay(events, Estimator(EKF_DEFAULTS, HOME, initial_attitude=wrong_start(events)))
    before_reset = _after(result, SWITCH_ON_S + 4.0)
    assert before_reset["att_rad"][0] > math.radians(10.0) and before_reset["tilt_rad"][0] < math.radians(3.0)
    # THEN after EKF_RESET_S (5 s) of rejected headings the yaw is reset to the magnetometer
    assert 5.0 <= _converged_after_s(result, math.radians(2.0)) < 7.0
    assert _rms(_after(result, SWITCH_ON_S + 10.0)["att_rad"]) < math.radians(0.5)


def test_a_gps_glitch_is_gated_out(hover_events):
    # GIVEN 20 m jumps east in every fix stamped between 15 and 17 s
    def glitch(kind, message, _):
        if kind == "gps" and 15_000_000 <= message.timestamp_us < 17_000_000:
            return shift_east(message, 20.0)
        return message

    result = _replay(hover_events["default"].events, Estimator(EKF_DEFAULTS, HOME), glitch)
    # THEN the position never follows them; the GPS position counts as not fused a second into it
    assert _after(result, 14.0)["pos_h_m"].max() < 0.3
    valid = dict(zip(np.round(result["t_s"], 2), result["position_valid"]))
    assert valid[14.9] and not valid[16.5] and valid[17.5]
    assert _rms(_after(result, GROUND_S)["att_rad"]) < math.radians(0.5)


def test_a_lasting_gps_jump_is_accepted_after_the_reset_timeout(hover_events):
    # GIVEN every fix from 15 s on moved 20 m east (a datum change, or a receiver that relocked)
    def jump(kind, message, _):
        return shift_east(message, 20.0) if kind == "gps" and message.timestamp_us >= 15_000_000 else message

    result = _replay(hover_events["default"].events, Estimator(EKF_DEFAULTS, HOME), jump)
    error = dict(zip(np.round(result["t_s"], 2), result["pos_h_m"]))
    # THEN the estimate holds on truth for EKF_RESET_S, then resets onto the new position
    assert max(e for t, e in error.items() if 15.0 <= t <= 19.5) < 0.3
    assert all(abs(e - 20.0) < 0.5 for t, e in error.items() if t >= 21.0)


def test_a_magnetic_heading_error_turns_the_yaw_but_not_the_tilt(figure_eight_events, figure_eight_result):
    # GIVEN a magnetometer whose field turns 3 deg about body z (inside the gate) from 25 s on
    c, s = math.cos(math.radians(3.0)), math.sin(math.radians(3.0))

    def disturb(kind, message, _):
        if kind == "mag" and message.timestamp_us >= 25_000_000:
            x, y, z = message.field_frd_gauss
            return SensorMag(message.timestamp_us, (c * x + s * y, -s * x + c * y, z))
        return message

    estimator = Estimator(EKF_DEFAULTS, HOME)
    tilt_steps, yaw_steps = [], []
    original_fuse_mag = estimator.fuse_mag

    def watched_fuse_mag(message):  # what each heading update does to roll, pitch and yaw
        aligned = estimator.status(message.timestamp_us).attitude_valid
        before = estimator.state(message.timestamp_us)
        original_fuse_mag(message)
        if not aligned:
            return  # the sample that aligns the filter sets every angle
        after = estimator.state(message.timestamp_us)
        tilt_steps.append(max(abs(after.roll_rad - before.roll_rad), abs(after.pitch_rad - before.pitch_rad)))
        yaw_steps.append(abs(after.yaw_rad - before.yaw_rad))

    estimator.fuse_mag = watched_fuse_mag
    disturbed = _after(_replay(figure_eight_events["default"].events, estimator, disturb), 35.0)
    clean = _after(figure_eight_result, 35.0)
    # THEN every heading update turns the yaw and leaves roll and pitch exactly as they were
    assert max(tilt_steps) < 1e-12 and max(yaw_steps) > 1e-4
    # and the estimate settles on the magnetometer's heading, 3 deg off
    assert np.median(disturbed["att_rad"]) == pytest.approx(math.radians(3.0), abs=math.radians(0.5))
    # the tilt then differs only through the GPS aiding of a vehicle accelerating along a wrong
    # heading (the paper's noise keeps it accelerating): below 0.15 deg (0.09 measured)
    assert np.max(np.abs(disturbed["tilt_rad"] - clean["tilt_rad"])) < math.radians(0.15)


def _exact_run(seconds: float, restamp_gps: bool,
               backend: str = "auto") -> tuple[Estimator, list[tuple[float, float, float]]]:
    """Constant 1 m/s^2 north from rest, noise-free sensors; returns (estimator, [(t, |dv|, |dp|)])."""
    quiet = {name: 0.0 for name in SENSOR_DEFAULTS if name != "SIM_GPS_LAG_MS"}
    suite = SensorSuite({**SENSOR_DEFAULTS, **quiet}, HOME, 1)
    estimator = Estimator(EKF_DEFAULTS, HOME, initial_attitude=Q_ACCEL, backend=backend)
    errors = []
    for t_us in range(0, round(seconds * 1e6) + 1, IMU_US):
        truth = accelerating(t_us)
        estimator.update_imu(suite.imu.sample(truth, (0.0, 0.0, -THRUST_MPS2), t_us))
        if t_us % BARO_MAG_US == 0:
            estimator.fuse_baro(suite.baro.sample(truth, t_us))
            estimator.fuse_mag(suite.mag.sample(truth, t_us))
        if t_us % GPS_US == 0:
            fix = suite.gps.sample(truth, t_us)
            if fix is not None:
                estimator.fuse_gps(replace(fix, timestamp_us=t_us) if restamp_gps else fix)
        est = estimator.state(t_us)
        errors.append((t_us * 1e-6, math.dist(est.velocity_ned_mps, truth.velocity_ned_mps),
                       math.dist(est.position_ned_m, truth.position_ned_m)))
    return estimator, errors


def test_delayed_fixes_fused_at_their_own_time_leave_an_exact_estimate_exact():
    # GIVEN exact sensors and a vehicle accelerating at 1 m/s^2, GPS 100 ms late
    estimator, errors = _exact_run(8.0, restamp_gps=False)
    # THEN once the first fixes have set the position (the filter starts at the origin), every fix
    # agrees with the stored past state and the estimate stays on truth
    assert max(dv for t, dv, _ in errors if t >= 0.5) < 1e-5
    assert max(dp for t, _, dp in errors if t >= 0.5) < 1e-5
    # and between IMU samples the state is carried forward at the measured acceleration
    later = estimator.state(8_001_000)
    truth = accelerating(8_001_000)
    assert math.dist(later.position_ned_m, truth.position_ned_m) < 1e-3
    assert math.dist(later.velocity_ned_mps, truth.velocity_ned_mps) < 1e-3


@pytest.mark.parametrize("backend", ["python", "auto"])
def test_a_held_imu_sample_is_carried_one_sample_period_at_most(backend):
    # GIVEN the exact accelerating run, its last IMU sample at 8 s
    estimator, _ = _exact_run(8.0, restamp_gps=False, backend=backend)
    one_period = estimator.state(8_000_000 + IMU_US)
    # WHEN the state is asked for 20 s later with no newer sample (in free-running real time, a
    # plant 20 s behind the firmware's clock after a slow boot, or a stalled one)
    later = estimator.state(28_000_000)
    # THEN it is the last sample's estimate carried one sample period, not 20 s at the last
    # rate and acceleration (that put it 360 m ahead); the same either side of the sample
    assert later.timestamp_us == 28_000_000
    assert later.position_ned_m == one_period.position_ned_m
    assert later.velocity_ned_mps == one_period.velocity_ned_mps and later.q == one_period.q
    truth = accelerating(8_000_000 + IMU_US)
    assert math.dist(later.position_ned_m, truth.position_ned_m) < 1e-3
    earlier = estimator.state(8_000_000 - 20_000_000)
    assert math.dist(earlier.position_ned_m, accelerating(8_000_000 - IMU_US).position_ned_m) < 1e-3


def test_ignoring_the_gps_latency_costs_about_acceleration_times_lag():
    _, errors = _exact_run(8.0, restamp_gps=True)
    # the same run fusing each fix as if current: velocity pulled back by up to a * lag = 0.1 m/s
    late = [dv for t, dv, _ in errors if t > 4.0]
    assert 0.03 < float(np.mean(late)) < 0.12


def test_aligns_from_a_stationary_tilted_vehicle_on_the_first_samples():
    # GIVEN a vehicle at rest on a slope (roll 4, pitch -3 deg), heading 120 deg, exact sensors
    q = quat_from_euler(math.radians(4.0), math.radians(-3.0), math.radians(120.0))
    quiet = {name: 0.0 for name in SENSOR_DEFAULTS}
    suite = SensorSuite({**SENSOR_DEFAULTS, **quiet}, HOME, 1)
    truth = VehicleState(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0), *euler_from_quat(*q))
    force = rotate_ned_to_body(*q, 0.0, 0.0, -GRAVITY_MPS2)  # the push of the ground
    estimator = Estimator(EKF_DEFAULTS, HOME)
    assert not estimator.status(0).attitude_valid
    for k in range(ekf.ALIGN_MIN_SAMPLES):
        estimator.update_imu(suite.imu.sample(replace(truth, timestamp_us=k * IMU_US), force, k * IMU_US))
    estimator.fuse_mag(suite.mag.sample(truth, 18_000))
    # THEN roll, pitch and yaw are the truth's, from gravity and the tilt-compensated field
    assert _angle_rad(estimator.state(18_000).q, q) < math.radians(0.01)
    assert estimator.status(18_000).attitude_valid


def test_parameters_are_ekf_names_assuming_at_least_the_simulated_noise():
    names = [d.name for d in ekf.PARAMS]
    # ours EKF_, PX4's own where a ground station or test sets it by name (EKF2_HGT_REF)
    assert all(n.startswith(("EKF_", "EKF2_")) for n in names) and len(set(names)) == len(names)
    pairs = {"EKF_GYR_NOISE": "SIM_GYRO_NOISE", "EKF_ACC_NOISE": "SIM_ACC_NOISE", "EKF_GB_RW": "SIM_GYRO_BIAS_RW",
             "EKF_AB_RW": "SIM_ACC_BIAS_RW", "EKF_GB_INIT": "SIM_GYRO_BIAS0", "EKF_AB_INIT": "SIM_ACC_BIAS0",
             "EKF_GPS_XY_NOISE": "SIM_GPS_XY_NOISE", "EKF_GPS_Z_NOISE": "SIM_GPS_Z_NOISE",
             "EKF_GPS_V_NOISE": "SIM_GPS_V_NOISE", "EKF_BARO_NOISE": "SIM_BARO_NOISE",
             "EKF_MAG_NOISE": "SIM_MAG_NOISE"}
    # the filter assumes at least the noise the sensors have, and (PX4's EKF2 way: its defaults are 5
    # to 15 times its SITL's) more on the gyro and much faster bias random walks, so that a bias
    # appearing in flight (an injected WRONG or DRIFT) is learned instead of rejected by the gates
    assert all(EKF_DEFAULTS[e] >= SENSOR_DEFAULTS[s] for e, s in pairs.items())
    assert EKF_DEFAULTS["EKF_GYR_NOISE"] >= 5 * SENSOR_DEFAULTS["SIM_GYRO_NOISE"]
    assert EKF_DEFAULTS["EKF_GB_RW"] > 2 * SENSOR_DEFAULTS["SIM_GYRO_BIAS_RW"]
    assert EKF_DEFAULTS["EKF_AB_RW"] >= 5 * SENSOR_DEFAULTS["SIM_ACC_BIAS_RW"]
    # the store's values and the typed parameters build the same filter
    assert Estimator(EKF_DEFAULTS, HOME).params == Estimator(EstimatorParams.from_values(EKF_DEFAULTS), HOME).params


# ----------------------------------------------------------------------------- the height reference
BARO_REF = {**EKF_DEFAULTS, "EKF2_HGT_REF": 0.0}
GPS_REF = {**EKF_DEFAULTS, "EKF2_HGT_REF": 1.0}


def _raise_gps(fix: SensorGps, up_m: float) -> SensorGps:
    return replace(fix, alt_amsl_m=fix.alt_amsl_m + up_m)


def _raise_baro(message, up_m: float):
    return replace(message, pressure_pa=pressure_from_altitude_pa(altitude_from_pressure_m(message.pressure_pa) + up_m))


def _height_error_m(result, t0_s: float) -> float:
    return float(_after(result, t0_s)["down_m"].max())


def test_the_default_height_reference_is_pxs_gps():
    assert EKF_DEFAULTS["EKF2_HGT_REF"] == 1.0 and Estimator(EKF_DEFAULTS, HOME).height_reference == "gps_vertical"
    # 0 baro; 2 range finder and 3 vision (none fitted): PX4's fallback order for them reaches the baro
    for value in (0.0, 2.0, 3.0):
        assert Estimator({**EKF_DEFAULTS, "EKF2_HGT_REF": value}, HOME).height_reference == "baro"


def test_with_the_baro_as_reference_a_gps_altitude_offset_is_carried_as_its_bias(hover_events):
    # GIVEN every fix 10 m too high, from boot
    def high(kind, message, _):
        return _raise_gps(message, 10.0) if kind == "gps" else message

    baro_ref, gps_ref = Estimator(BARO_REF, HOME), Estimator(GPS_REF, HOME)
    on_baro = _replay(hover_events["default"].events, baro_ref, high)
    on_gps = _replay(hover_events["default"].events, gps_ref, high)
    # THEN with EKF2_HGT_REF 0 the height is the baro's all flight long, the GPS altitude fused
    # 10 m off (PX4 starts a non-reference height sensor with the offset it shows)
    assert _height_error_m(on_baro, 1.0) < 0.05
    assert baro_ref.height_bias_m("gps_vertical") == pytest.approx(-10.0, abs=0.5)
    assert baro_ref.height_bias_m("baro") == 0.0 and baro_ref.height_reference == "baro"
    end_us = hover_events["default"].events[-1][1].timestamp_us
    assert baro_ref.status(end_us).gps_fused and baro_ref.status(end_us).baro_fused
    # AND with EKF2_HGT_REF 1 the height is the GPS's: 10 m up, the baro carried 10 m off instead
    assert _after(on_gps, GROUND_S)["down_m"].min() == pytest.approx(10.0, abs=0.3)
    assert gps_ref.height_bias_m("baro") == pytest.approx(10.0, abs=0.5)


def test_a_stuck_baro_is_learned_as_its_bias_with_gps_as_reference_and_believed_as_the_reference(hover_events):
    # GIVEN a baro stuck from 3 s (on the ground) on: it reads the ground's pressure through the
    # take-off at 5 s and the hover 1 m up, 1 m below the vehicle
    def stuck(kind, message, _):
        nonlocal held
        if kind == "baro" and message.timestamp_us >= 3_000_000:
            held = held or message
            return replace(held, timestamp_us=message.timestamp_us)
        return message

    held = None
    gps_ref = Estimator(GPS_REF, HOME)
    on_gps = _replay(hover_events["default"].events, gps_ref, stuck)
    held = None
    baro_ref = Estimator(BARO_REF, HOME)
    on_baro = _replay(hover_events["default"].events, baro_ref, stuck)
    # THEN with EKF2_HGT_REF 1 its innovations show an offset, which its bias learns: the height,
    # dragged down in the climb (the baro is 25 times more precise than the GPS altitude), goes back
    # to the GPS's (measured 0.50 m off at take-off, 0.32 m at 30 s and 35 s); the bias is most of
    # the 1 m the stuck baro reads below the vehicle (measured 0.79 m)
    errors = [_height_error_m(on_gps, t) for t in (GROUND_S, 30.0, 35.0)]
    assert errors[0] < 0.8 and errors[1] < 0.45 and errors[2] < 0.42
    assert gps_ref.height_bias_m("baro") == pytest.approx(0.85, abs=0.15)
    # AND with EKF2_HGT_REF 0 the stuck baro is the height, 1 m below the vehicle, as it is in PX4
    assert _after(on_baro, 20.0)["down_m"].min() > 0.9
    assert baro_ref.height_bias_m("baro") == 0.0


def test_a_baro_step_falls_back_to_gps_as_reference_and_a_gps_step_to_the_baro(hover_events):
    # GIVEN the baro reading 5 m high from 15 s with the baro as reference
    def baro_step(kind, message, _):
        return _raise_baro(message, 5.0) if kind == "baro" and message.timestamp_us >= 15_000_000 else message

    def gps_step(kind, message, _):
        return _raise_gps(message, 5.0) if kind == "gps" and message.timestamp_us >= 15_000_000 else message

    for reference, step, failed in ((BARO_REF, baro_step, "baro"), (GPS_REF, gps_step, "gps_vertical")):
        estimator = Estimator(reference, HOME)
        result = _replay(hover_events["default"].events, estimator, step)
        # THEN the height stays on truth, on the other sensor, which becomes the reference
        assert _height_error_m(result, 14.0) < 0.3, failed
        assert estimator.height_reference != failed and estimator.height_bias_m(failed) == pytest.approx(-5.0, abs=0.3)


def test_a_new_height_reference_applies_in_flight_without_a_jump(hover_events):
    # GIVEN EKF2_HGT_REF 1 and every fix 10 m too high: the height is the GPS's, the baro 10 m off
    def high(kind, message, _):
        return _raise_gps(message, 10.0) if kind == "gps" else message

    estimator = Estimator(GPS_REF, HOME)
    events = hover_events["default"].events
    switch = next(i for i, (kind, m) in enumerate(events) if kind == "imu" and m.timestamp_us >= 20_000_000)
    before = _replay(events[:switch], estimator, high)
    # WHEN EKF2_HGT_REF becomes 0 in flight
    estimator.set_params(BARO_REF)
    after = _replay(events[switch:], estimator, high)
    # THEN the baro is the reference at once, with the bias it had: the height does not move
    assert estimator.height_reference == "baro"
    assert estimator.height_bias_m("baro") == pytest.approx(10.0, abs=0.5)
    assert abs(after["down_m"][0] - before["down_m"][-1]) < 0.05
    assert abs(after["down_m"] - 10.0).max() < 0.3
    # (unchanged values change nothing)
    estimator.set_params(BARO_REF)
    assert estimator.height_reference == "baro"


# ----------------------------------------------------------------------------- test ratios and accuracy
def _statuses(events, estimator: Estimator, edit=None, every_us: int = 100_000) -> dict[float, object]:
    """The status at every `every_us` of truth time, by time [s] (rounded to 10 ms)."""
    fuse = {"imu": estimator.update_imu, "gps": estimator.fuse_gps, "baro": estimator.fuse_baro,
            "mag": estimator.fuse_mag}
    out = {}
    for kind, message in events:
        if kind == "truth":
            if message.timestamp_us % every_us == 0:
                out[round(message.timestamp_us * 1e-6, 2)] = estimator.status(message.timestamp_us)
            continue
        fuse[kind](edit(kind, message) if edit is not None else message)
    return out


RATIOS = ("vel_horiz_ratio", "vel_vert_ratio", "pos_horiz_ratio", "pos_vert_ratio", "mag_ratio")


def test_test_ratios_in_a_healthy_hover_are_well_below_one_and_the_accuracy_matches_the_errors(
        hover_events, hover_result):
    statuses = _statuses(hover_events["default"].events, Estimator(EKF_DEFAULTS, HOME))
    hovering = [s for t, s in statuses.items() if t >= GROUND_S + 3.0]
    # measured (seed 1, 32 s at 1 m): means 0.022 vel horizontal, 0.019 vertical (their gate is 30 SD
    # of the sensor's 0.05 m/s, PX4's 1.5 m/s), 0.14 position, 0.13 height, 0.08 heading; none above 0.3
    for name in RATIOS:
        values = [getattr(s, name) for s in hovering]
        low = 0.01 if name.startswith("vel") else 0.03
        assert low < float(np.mean(values)) < 0.3 and max(values) < 0.5, name
    assert not any(s.gps_glitch for s in hovering)
    # the reported 1-sigma (sqrt of the covariance) is the size of the actual error
    result, _ = hover_result
    airborne = _after(result, GROUND_S + 3.0)
    horizontal = float(np.mean([s.pos_horiz_accuracy_m for s in hovering]))
    vertical = float(np.mean([s.pos_vert_accuracy_m for s in hovering]))
    assert 0.5 < horizontal / _rms(airborne["pos_h_m"]) < 2.0
    assert 0.5 < vertical / _rms(airborne["down_m"]) < 2.0


def test_a_gps_jump_sends_the_position_ratio_past_one_with_a_glitch_flag_then_it_decays(hover_events):
    # GIVEN 20 m jumps east in every fix stamped between 15 and 17 s
    def glitch(kind, message):
        if kind == "gps" and 15_000_000 <= message.timestamp_us < 17_000_000:
            return shift_east(message, 20.0)
        return message

    statuses = _statuses(hover_events["default"].events, Estimator(EKF_DEFAULTS, HOME), glitch)
    assert statuses[14.9].pos_horiz_ratio < 0.5 and not statuses[14.9].gps_glitch
    # THEN (the fixes arrive 100 ms late) the ratio is past the gate and the glitch flagged
    during = statuses[16.5]
    assert during.pos_horiz_ratio > 1.0 and during.gps_glitch
    assert during.vel_horiz_ratio < 0.5 and during.pos_vert_ratio < 0.5  # nothing else is off
    # AND after the glitch the low-pass (tau 0.5 s) brings it back under PX4's pre-flight 0.5
    assert not statuses[17.5].gps_glitch
    assert statuses[21.0].pos_horiz_ratio < 0.5


def test_a_baro_offset_sends_the_height_ratio_past_one(hover_events):
    def biased(kind, message):
        if kind == "baro" and message.timestamp_us >= 15_000_000:
            return replace(message, pressure_pa=message.pressure_pa - 60.0)  # about 5 m higher
        return message

    statuses = _statuses(hover_events["default"].events, Estimator(EKF_DEFAULTS, HOME), biased)
    assert statuses[14.9].pos_vert_ratio < 0.5
    assert statuses[16.0].pos_vert_ratio > 1.0 and not statuses[16.0].baro_fused
    assert statuses[16.0].pos_horiz_ratio < 0.5 and not statuses[16.0].gps_glitch


def test_without_imu_samples_the_attitude_stops_being_valid(hover_events):
    estimator = Estimator(EKF_DEFAULTS, HOME)
    events = hover_events["default"].events
    _statuses(events, estimator)
    last_imu_us = next(m.timestamp_us for k, m in reversed(events) if k == "imu")
    assert estimator.status(last_imu_us).attitude_valid
    assert not estimator.status(last_imu_us + ekf.FUSION_TIMEOUT_US + 4000).attitude_valid
