"""The simulated sensors (firmware_sim.sim.sensors) against their parameters.

Statistics use fixed seeds and enough samples that the tolerances sit at about four standard errors.
Expected values come from outside the models where possible: the ISA formula written out here,
rotations with scipy, geodetic conversion with pymap3d.
"""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from firmware_sim.sim import plant, sensors
from firmware_sim.sim.sensors import (EARTH_FIELD_NED_GAUSS, ArmEncoderModel, BaroModel, GpsModel, ImuModel, MagModel,
                                  NormalStream, SensorSuite)
from slidequad_fc.atmosphere import altitude_from_pressure_m
from slidequad_fc.frames import euler_from_quat, quat_from_euler
from slidequad_fc.geodesy import GeodeticPoint, LocalProjection
from slidequad_fc.messages import ArmState, VehicleState
from slidequad_fc.params import ParamStore

HOME = GeodeticPoint(47.397742, 8.545594, 488.0)
DEFAULTS = ParamStore(sensors.PARAMS).values()


def _state(t_us, position=(0.0, 0.0, -1.0), velocity=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0),
           rate=(0.0, 0.0, 0.0)) -> VehicleState:
    return VehicleState(t_us, position, velocity, q, rate, *euler_from_quat(*q))


def _imu(seed=1, gyro=0.0, gyro_rw=0.0, gyro_b0=0.0, acc=0.0, acc_rw=0.0, acc_b0=0.0) -> ImuModel:
    return ImuModel(NormalStream(seed, 0, 12), gyro, gyro_rw, gyro_b0, acc, acc_rw, acc_b0)


def _assert_noise(errors, sd, tolerance=0.04):
    """Zero mean (within four standard errors) and the given 1-sigma (within `tolerance`)."""
    errors = np.asarray(errors)
    assert abs(errors.mean()) < 4.0 * sd / math.sqrt(errors.size)
    assert errors.std() == pytest.approx(sd, rel=tolerance)


# ----------------------------------------------------------------------------- parameters
def test_every_noise_level_is_a_sim_parameter_with_a_realistic_default():
    names = [d.name for d in sensors.PARAMS]
    assert all(n.startswith("SIM_") for n in names) and len(set(names)) == len(names)
    assert not set(names) & {d.name for d in plant.PARAMS}
    assert DEFAULTS["SIM_GYRO_NOISE"] == 0.003 and DEFAULTS["SIM_ACC_NOISE"] == 0.1
    assert DEFAULTS["SIM_GPS_XY_NOISE"] == 0.3 and DEFAULTS["SIM_GPS_V_NOISE"] == 0.05
    assert DEFAULTS["SIM_GPS_LAG_MS"] == 100.0 and DEFAULTS["SIM_BARO_NOISE"] == 0.1
    # the suite reads every one of them: a missing value is an error, not a silent default
    for name in names:
        partial = {k: v for k, v in DEFAULTS.items() if k != name}
        with pytest.raises(KeyError):
            SensorSuite(partial, HOME, 1)


# ----------------------------------------------------------------------------- IMU
def test_imu_adds_zero_mean_noise_of_the_configured_sigma_to_the_truth():
    # GIVEN a rotating, accelerating truth and an IMU with white noise only
    imu = _imu(gyro=0.003, acc=0.03)
    rate, force = (0.1, -0.2, 0.3), (0.5, -0.4, -9.0)
    samples = [imu.sample(_state(k * 2000, rate=rate), force, k * 2000) for k in range(20_000)]
    # THEN each axis reads the truth plus N(0, sigma)
    for axis in range(3):
        _assert_noise([s.gyro_frd_radps[axis] - rate[axis] for s in samples], 0.003)
        _assert_noise([s.accel_frd_mps2[axis] - force[axis] for s in samples], 0.03)
    assert samples[7].timestamp_us == 14_000


def test_imu_turn_on_bias_is_drawn_per_seed_and_then_held():
    # GIVEN many IMUs (seeds) with a turn-on bias and no random walk
    gyro_bias, accel_bias = [], []
    for seed in range(400):
        imu = _imu(seed, gyro_b0=0.01, acc_b0=0.02)
        first = imu.sample(_state(0), (0.0, 0.0, -9.8), 0)
        later = imu.sample(_state(1_000_000), (0.0, 0.0, -9.8), 1_000_000)
        assert later.gyro_frd_radps == first.gyro_frd_radps  # no noise, no walk: constant
        gyro_bias.extend(first.gyro_frd_radps)
        accel_bias.extend(a - f for a, f in zip(first.accel_frd_mps2, (0.0, 0.0, -9.8)))
    # THEN the biases spread with the configured 1-sigma per axis (1200 draws: 2 % standard error)
    _assert_noise(gyro_bias, 0.01, tolerance=0.08)
    _assert_noise(accel_bias, 0.02, tolerance=0.08)


@pytest.mark.parametrize("rate_hz, seconds", [(100, 4.0), (1000, 1.0)])
def test_imu_bias_random_walk_spreads_as_sqrt_time_whatever_the_rate(rate_hz, seconds):
    # GIVEN 300 noise-free IMUs whose biases only random-walk with sigma_rw
    rw_gyro, rw_acc = 0.01, 0.02
    period_us = 1_000_000 // rate_hz
    checkpoints = (round(0.25 * seconds * rate_hz), round(seconds * rate_hz))
    gyro_at = {c: [] for c in checkpoints}
    acc_at = {c: [] for c in checkpoints}
    truth = _state(0)
    for seed in range(300):
        imu = _imu(seed, gyro_rw=rw_gyro, acc_rw=rw_acc)
        for k in range(checkpoints[-1] + 1):
            s = imu.sample(truth, (0.0, 0.0, 0.0), k * period_us)
            if k in gyro_at:
                gyro_at[k].append(s.gyro_frd_radps[0])
                acc_at[k].append(s.accel_frd_mps2[2])
    # THEN the spread at time t is sigma_rw * sqrt(t) (so it doubles from t/4 to t)
    for k in checkpoints:
        t_s = k * period_us * 1e-6
        assert statistics.pstdev(gyro_at[k]) == pytest.approx(rw_gyro * math.sqrt(t_s), rel=0.16)
        assert statistics.pstdev(acc_at[k]) == pytest.approx(rw_acc * math.sqrt(t_s), rel=0.16)


# ----------------------------------------------------------------------------- GPS
def _moving_truth(t_us):
    t = t_us * 1e-6
    return _state(t_us, (3.0 * t, -2.0 * t + 0.5 * t * t, -1.0 - 0.1 * t), (3.0, -2.0 + t, -0.1))


@pytest.mark.parametrize("call_hz", [10, 50])
def test_gps_fix_describes_the_truth_exactly_one_lag_ago(call_hz):
    # GIVEN a noise-free receiver with 100 ms latency, sampled along a curving path
    gps = GpsModel(NormalStream(1, 1, 6), HOME, 100_000, 0.0, 0.0, 0.0)
    projection = LocalProjection(HOME)
    period_us = 1_000_000 // call_hz
    delivered = 0
    for k in range(3 * call_hz):
        t_us = k * period_us
        fix = gps.sample(_moving_truth(t_us), t_us)
        if t_us < 100_000:
            assert fix is None  # nothing is 100 ms old yet
            continue
        # THEN the fix arriving at t is stamped t - lag and equals the truth at t - lag
        assert fix.timestamp_us == t_us - 100_000
        past = _moving_truth(t_us - 100_000)
        ned = projection.to_ned(fix.lat_deg, fix.lon_deg, fix.alt_amsl_m)
        assert ned == pytest.approx(past.position_ned_m, abs=1e-6)
        assert fix.velocity_ned_mps == past.velocity_ned_mps
        assert fix.fix_type == 3
        delivered += 1
    assert delivered == 3 * call_hz - 100_000 // period_us


def test_gps_lag_not_a_multiple_of_the_call_period_rounds_up_and_stays_honest():
    # GIVEN 150 ms latency sampled at 10 Hz: no stored truth is exactly 150 ms old
    gps = GpsModel(NormalStream(1, 1, 6), HOME, 150_000, 0.0, 0.0, 0.0)
    fixes = [gps.sample(_moving_truth(k * 100_000), k * 100_000) for k in range(10)]
    # THEN each fix is the newest at least 150 ms old (200 ms here), stamped with its own time
    assert fixes[:2] == [None, None]
    for k, fix in enumerate(fixes[2:], start=2):
        assert fix.timestamp_us == (k - 2) * 100_000
        assert fix.velocity_ned_mps == _moving_truth(fix.timestamp_us).velocity_ned_mps


def test_gps_noise_matches_the_parameters_and_the_reported_accuracy():
    # GIVEN the default receiver at rest 300 m north, 200 m west of home, 50 m up
    gps = SensorSuite(DEFAULTS, HOME, 3).gps
    truth_ned, truth_vel = (300.0, -200.0, -50.0), (1.0, -0.5, 0.2)
    projection = LocalProjection(HOME)
    fixes = [gps.sample(_state(k * 100_000, truth_ned, truth_vel), k * 100_000) for k in range(5001)]
    fixes = [f for f in fixes if f is not None]
    assert len(fixes) == 5000
    errors = np.array([[a - b for a, b in zip(projection.to_ned(f.lat_deg, f.lon_deg, f.alt_amsl_m), truth_ned)]
                       for f in fixes])
    vel_errors = np.array([[a - b for a, b in zip(f.velocity_ned_mps, truth_vel)] for f in fixes])
    # THEN position noise is 0.3 m per horizontal axis and 0.5 m vertical, velocity 0.05 m/s
    _assert_noise(errors[:, 0], 0.3)
    _assert_noise(errors[:, 1], 0.3)
    _assert_noise(errors[:, 2], 0.5)
    for axis in range(3):
        _assert_noise(vel_errors[:, axis], 0.05)
    assert {(f.eph_m, f.epv_m, f.fix_type) for f in fixes} == {(0.3, 0.5, 3)}
    assert all(f.satellites_visible >= 6 for f in fixes)


def test_gps_lat_lon_agree_with_an_ellipsoidal_conversion():
    pymap3d = pytest.importorskip("pymap3d")
    gps = GpsModel(NormalStream(1, 1, 6), HOME, 0, 0.0, 0.0, 0.0)
    fix = gps.sample(_state(0, (300.0, -200.0, -50.0)), 0)
    # THEN the fix round-trips through LocalProjection and sits where an exact tangent plane puts it
    assert LocalProjection(HOME).to_ned(fix.lat_deg, fix.lon_deg, fix.alt_amsl_m) == \
        pytest.approx((300.0, -200.0, -50.0), abs=1e-6)
    exact = pymap3d.geodetic2ned(fix.lat_deg, fix.lon_deg, fix.alt_amsl_m, HOME.lat_deg, HOME.lon_deg, HOME.alt_m)
    assert exact == pytest.approx((300.0, -200.0, -50.0), abs=0.05)


# ----------------------------------------------------------------------------- baro, mag, encoders
def _isa_pressure_pa(alt_m):
    """ISA troposphere written out: p0 (1 - L h / T0)^(g M / (R L))."""
    exponent = 9.80665 * 0.0289644 / (8.3144598 * 0.0065)
    return 101_325.0 * (1.0 - 0.0065 * alt_m / 288.15) ** exponent


def test_baro_reads_the_isa_pressure_at_the_true_altitude():
    baro = BaroModel(NormalStream(1, 2, 1), HOME, 0.0)
    for down in (0.0, -10.0, -120.0):
        sample = baro.sample(_state(5000, (1.0, 2.0, down)), 5000)
        assert sample.pressure_pa == pytest.approx(_isa_pressure_pa(HOME.alt_m - down), abs=0.2)
        assert sample.temperature_degc == pytest.approx(15.0 - 0.0065 * (HOME.alt_m - down), abs=1e-9)
        assert sample.timestamp_us == 5000
    # and climbing lowers the pressure by about rho g = 11.5 Pa per metre at 488 m
    low, high = (baro.sample(_state(0, (0.0, 0.0, d)), 0).pressure_pa for d in (0.0, -1.0))
    assert low - high == pytest.approx(11.5, abs=0.3)


def test_baro_noise_is_the_configured_altitude_sigma():
    baro = SensorSuite(DEFAULTS, HOME, 4).baro
    truth = _state(0, (0.0, 0.0, -2.0))
    heights = [altitude_from_pressure_m(baro.sample(truth, k).pressure_pa) - (HOME.alt_m + 2.0)
               for k in range(10_000)]
    _assert_noise(heights, 0.1)


def test_mag_is_the_earth_field_rotated_into_body_plus_noise():
    q = quat_from_euler(math.radians(20.0), math.radians(-35.0), math.radians(130.0))
    rotation = Rotation.from_quat([q[1], q[2], q[3], q[0]])  # scipy: scalar last, body -> NED
    expected = rotation.inv().apply(EARTH_FIELD_NED_GAUSS)
    exact = MagModel(NormalStream(1, 3, 3), 0.0).sample(_state(0, q=q), 0)
    assert exact.field_frd_gauss == pytest.approx(tuple(expected), abs=1e-12)
    noisy = MagModel(NormalStream(1, 3, 3), 0.003)
    samples = np.array([noisy.sample(_state(k, q=q), k).field_frd_gauss for k in range(10_000)])
    for axis in range(3):
        _assert_noise(samples[:, axis] - expected[axis], 0.003)


def test_arm_encoders_add_noise_to_displacement_and_rate():
    encoders = ArmEncoderModel(NormalStream(1, 4, 4), 2e-4, 2e-3)
    truth = ArmState(0, (0.02, -0.01), (0.1, 0.0))
    samples = [encoders.sample(truth, k * 4000) for k in range(10_000)]
    assert samples[3].timestamp_us == 12_000
    for axis in range(2):
        _assert_noise([s.displacement_m[axis] - truth.displacement_m[axis] for s in samples], 2e-4)
        _assert_noise([s.velocity_mps[axis] - truth.velocity_mps[axis] for s in samples], 2e-3)


# ----------------------------------------------------------------------------- determinism
def _sequence(suite: SensorSuite, with_gps: bool = True):
    out = []
    for k in range(200):
        t_us = k * 2000
        truth = _moving_truth(t_us)
        out.append(suite.imu.sample(truth, (0.1, 0.0, -9.8), t_us))
        if k % 10 == 0:
            out.append(suite.baro.sample(truth, t_us))
            out.append(suite.mag.sample(truth, t_us))
            out.append(suite.encoders.sample(ArmState(t_us, (0.0, 0.0), (0.0, 0.0)), t_us))
        if with_gps and k % 50 == 0:
            out.append(suite.gps.sample(truth, t_us))
    return out


def test_sensors_are_deterministic_by_seed_and_independent_of_each_other():
    first = _sequence(SensorSuite(DEFAULTS, HOME, 7))
    assert first == _sequence(SensorSuite(DEFAULTS, HOME, 7))
    assert first != _sequence(SensorSuite(DEFAULTS, HOME, 8))
    # sampling the GPS or not leaves every other sensor's noise unchanged
    without_gps = _sequence(SensorSuite(DEFAULTS, HOME, 7), with_gps=False)
    assert [m for m in first if not (m is None or type(m).__name__ == "SensorGps")] == without_gps


# ----------------------------------------------------------------------------- faults
def _fault(**overrides) -> dict[str, float]:
    return {**DEFAULTS, **overrides}


def _samples_at(suite: SensorSuite, t_us: int):
    truth = _moving_truth(t_us)
    return (suite.imu.sample(truth, (0.1, 0.0, -9.8), t_us), suite.baro.sample(truth, t_us),
            suite.mag.sample(truth, t_us), suite.encoders.sample(ArmState(t_us, (0.01, 0.0), (0.0, 0.0)), t_us),
            suite.gps.sample(truth, t_us))


def test_fault_parameters_default_off_and_are_read_by_the_suite():
    names = ("SIM_GYRO_FAIL", "SIM_ACC_FAIL", "SIM_GPS_FAIL", "SIM_BARO_FAIL", "SIM_MAG_FAIL", "SIM_ENC_FAIL",
             "SIM_GPS_GLITCH_N", "SIM_GPS_GLITCH_E", "SIM_BARO_GLITCH")
    assert all(DEFAULTS[name] == 0.0 for name in names)
    suite = SensorSuite(DEFAULTS, HOME, 1)
    for name in names:
        partial = {k: v for k, v in DEFAULTS.items() if k != name}
        with pytest.raises(KeyError):
            suite.set_params(partial)


@pytest.mark.parametrize("fail, silent", [("SIM_GYRO_FAIL", 0), ("SIM_ACC_FAIL", 0), ("SIM_BARO_FAIL", 1),
                                          ("SIM_MAG_FAIL", 2), ("SIM_ENC_FAIL", 3)])
def test_a_failed_sensor_delivers_nothing_until_cleared_and_its_noise_goes_on_as_if_it_had_not(fail, silent):
    # GIVEN two suites of one seed, one of them with the sensor failed from 20 ms to 40 ms
    healthy, faulty = SensorSuite(DEFAULTS, HOME, 3), SensorSuite(DEFAULTS, HOME, 3)
    for k in range(30):
        t_us = k * 2000
        if t_us == 20_000:
            faulty.set_params(_fault(**{fail: 1.0}))
        if t_us == 40_000:
            faulty.set_params(DEFAULTS)
        expected, got = _samples_at(healthy, t_us), _samples_at(faulty, t_us)
        if 20_000 <= t_us < 40_000:
            # THEN that sensor gives nothing while failed, the others are untouched
            assert got[silent] is None
            assert all(g == e for n, (g, e) in enumerate(zip(got, expected)) if n != silent)
        else:
            # and afterwards it reads exactly what it would have read
            assert got == expected
    # the IMU's devices say which of them stopped delivering, and when
    if fail == "SIM_GYRO_FAIL":
        assert (faulty.imu.gyro_data_us, faulty.imu.accel_data_us) == (58_000, 58_000)
        faulty.set_params(_fault(SIM_GYRO_FAIL=1.0))
        _samples_at(faulty, 60_000)
        assert (faulty.imu.gyro_data_us, faulty.imu.accel_data_us) == (58_000, 60_000)


def test_a_failed_gps_keeps_reporting_without_a_fix():
    suite = SensorSuite(_fault(SIM_GPS_FAIL=1.0), HOME, 1)
    fixes = [suite.gps.sample(_moving_truth(k * 100_000), k * 100_000) for k in range(5)]
    assert fixes[0] is None  # the receiver's latency, as ever
    for fix in fixes[1:]:
        assert (fix.fix_type, fix.satellites_visible) == (sensors.GPS_NO_FIX, 0)
        assert (fix.lat_deg, fix.lon_deg) == (0.0, 0.0) and fix.eph_m >= 100.0
    suite.set_params(DEFAULTS)
    assert suite.gps.sample(_moving_truth(500_000), 500_000).fix_type == 3


def test_glitches_move_the_gps_fix_and_the_baro_altitude_by_their_metres():
    # GIVEN the same seed with and without glitches: the noise is the same, the offset is the glitch
    plain = SensorSuite(DEFAULTS, HOME, 2)
    glitched = SensorSuite(_fault(SIM_GPS_GLITCH_N=12.0, SIM_GPS_GLITCH_E=-7.0, SIM_BARO_GLITCH=4.0), HOME, 2)
    projection = LocalProjection(HOME)
    for k in range(6):
        t_us = k * 100_000
        truth = _moving_truth(t_us)
        a, b = plain.gps.sample(truth, t_us), glitched.gps.sample(truth, t_us)
        if k == 0:  # the receiver's latency
            assert a is b is None
            continue
        (na, ea, da), (nb, eb, db) = (projection.to_ned(f.lat_deg, f.lon_deg, f.alt_amsl_m) for f in (a, b))
        assert (nb - na, eb - ea, db - da) == pytest.approx((12.0, -7.0, 0.0), abs=1e-6)
        assert b.velocity_ned_mps == a.velocity_ned_mps
        pa, pb = plain.baro.sample(truth, t_us), glitched.baro.sample(truth, t_us)
        # the noise is a pressure, so the glitch shows as height up to the pressure slope's change
        assert altitude_from_pressure_m(pb.pressure_pa) - altitude_from_pressure_m(pa.pressure_pa) == \
            pytest.approx(4.0, abs=1e-3)
