"""Injected failures (firmware_sim.sim.fault_injection) against what each one means on real hardware:
off delivers nothing, stuck repeats the last reading, a wrong GPS is offset by PX4 SITL's amounts,
a stopped motor spins down with its first-order lag (w0 exp(-t / tau), exact), a stuck arm servo
jams where it is, and none of them touches a noise stream or a SIM_ parameter's fault."""

from __future__ import annotations

import dataclasses
import math

import pytest

from firmware_sim.sim import fault_injection, sensors
from firmware_sim.sim.fault_injection import FaultInjector, Unit
from firmware_sim.sim.hal import Hal
from firmware_sim.sim.plant import Plant, PlantConfig
from firmware_sim.sim.sensors import Injected, SensorSuite
from slidequad_fc.frames import euler_from_quat
from slidequad_fc.geodesy import GeodeticPoint
from slidequad_fc.messages import VehicleState
from slidequad_fc.params import ParamKind, ParamStore

HOME = GeodeticPoint(47.397742, 8.545594, 488.0)
DEFAULTS = ParamStore(sensors.PARAMS + fault_injection.PARAMS).values()
W = 130.0
TAU_S = 0.03  # SIM_MOT_TAU's default
BACKENDS = ("python", "numba")


def _truth(t_us: int) -> VehicleState:
    t = t_us * 1e-6
    q = (math.cos(0.1 * t), 0.0, 0.0, math.sin(0.1 * t))
    return VehicleState(t_us, (3.0 * t, -2.0 * t, -1.0 - 0.1 * t), (3.0, -2.0, -0.1), q, (0.0, 0.0, 0.2),
                        *euler_from_quat(*q))


def _readings(suite: SensorSuite, t_us: int):
    truth = _truth(t_us)
    return (suite.imu.sample(truth, (0.1, 0.0, -9.8), t_us), suite.baro.sample(truth, t_us),
            suite.mag.sample(truth, t_us), suite.gps.sample(truth, t_us))


def _injector(seed=4, values=DEFAULTS):
    suite = SensorSuite(values, HOME, seed)
    return suite, FaultInjector(suite, Hal(Plant(PlantConfig(ground_enabled=False, backend="python"))), values)


SENSORS = [(Unit.GYRO, 0), (Unit.ACCEL, 0), (Unit.BARO, 1), (Unit.MAG, 2), (Unit.GPS, 3)]


@pytest.mark.parametrize("unit, index", SENSORS)
def test_a_sensor_injected_off_delivers_nothing_and_after_ok_reads_what_it_would_have(unit, index):
    # GIVEN two suites of one seed, one with `unit` injected off from 0.2 s to 0.5 s
    healthy = SensorSuite(DEFAULTS, HOME, 4)
    faulty, injector = _injector()
    for k in range(10):
        t_us = k * 100_000
        if t_us == 200_000:
            assert injector.inject(unit, Injected.OFF, 1)
        if t_us == 500_000:
            assert injector.inject(unit, Injected.OK, 0)
        expected, got = _readings(healthy, t_us), _readings(faulty, t_us)
        if 200_000 <= t_us < 500_000:
            # THEN nothing from it (the GPS: no message at all, not a fix-less one), the rest untouched
            assert got[index] is None
            assert all(g == e for n, (g, e) in enumerate(zip(got, expected)) if n != index)
        else:
            # AND once cleared it reads exactly what it would have read: its noise went on
            assert got == expected


@pytest.mark.parametrize("unit, index", SENSORS)
def test_a_sensor_injected_stuck_repeats_its_last_reading_newly_stamped(unit, index):
    healthy = SensorSuite(DEFAULTS, HOME, 4)
    faulty, injector = _injector()
    last = None
    for k in range(8):
        t_us = k * 100_000
        if t_us == 300_000:
            injector.inject(unit, Injected.STUCK, 0)
        expected, got = _readings(healthy, t_us), _readings(faulty, t_us)
        if t_us < 300_000:
            assert got == expected
            last = got[index]
            continue
        reading = got[index]
        assert reading.timestamp_us == expected[index].timestamp_us  # now (the GPS: its fix time, a lag ago)
        live = expected[0]
        if unit is Unit.GYRO:  # the gyro repeats itself, the accelerometer lives on
            assert reading.gyro_frd_radps == last.gyro_frd_radps and reading.accel_frd_mps2 == live.accel_frd_mps2
        elif unit is Unit.ACCEL:
            assert reading.accel_frd_mps2 == last.accel_frd_mps2 and reading.gyro_frd_radps == live.gyro_frd_radps
        else:
            assert dataclasses.replace(reading, timestamp_us=last.timestamp_us) == last
        assert all(g == e for n, (g, e) in enumerate(zip(got, expected)) if n != index)


def test_a_gps_injected_wrong_is_offset_as_px4_sitl_offsets_it():
    healthy = SensorSuite(DEFAULTS, HOME, 4)
    faulty, injector = _injector()
    assert injector.inject(Unit.GPS, Injected.WRONG, 0)
    for k in range(4):
        t_us = k * 100_000
        a, b = healthy.gps.sample(_truth(t_us), t_us), faulty.gps.sample(_truth(t_us), t_us)
        if k == 0:  # the receiver's latency
            assert a is b is None
            continue
        assert b.lat_deg - a.lat_deg == pytest.approx(1.0, abs=1e-12)
        assert b.lon_deg - a.lon_deg == pytest.approx(1.0, abs=1e-12)
        assert b.alt_amsl_m - a.alt_amsl_m == pytest.approx(100.0, abs=1e-9)
        assert [v - u for u, v in zip(a.velocity_ned_mps, b.velocity_ned_mps)] == pytest.approx([5.0, -8.0, 2.0])
        assert (b.fix_type, b.eph_m) == (a.fix_type, a.eph_m)


def test_injections_and_sim_parameter_faults_are_separate_states():
    # GIVEN a GPS failed by its parameter (no fix) and then injected off, then cleared by OK
    suite, injector = _injector(values={**DEFAULTS, "SIM_GPS_FAIL": 1.0})
    injector.inject(Unit.GPS, Injected.OFF, 0)
    assert suite.gps.sample(_truth(0), 0) is None and suite.gps.sample(_truth(100_000), 100_000) is None
    injector.inject(Unit.GPS, Injected.OK, 0)
    # THEN the parameter's fault is still there: fixes come, without a fix
    assert suite.gps.sample(_truth(200_000), 200_000).fix_type == sensors.GPS_NO_FIX
    # AND a parameter change does not clear an injection
    injector.inject(Unit.BARO, Injected.OFF, 0)
    suite.set_params(DEFAULTS)
    assert suite.baro.sample(_truth(300_000), 300_000) is None
    assert suite.gps.sample(_truth(300_000), 300_000).fix_type == 3


@pytest.mark.parametrize("unit, failure, instance", [
    (Unit.GPS, Injected.WRONG, 2),     # one receiver only
    (Unit.GYRO, Injected.WRONG, 2),    # one IMU only
    (Unit.BARO, Injected.GARBAGE, 0),  # GARBAGE and DRIFT are the IMU's alone
    (Unit.GPS, Injected.DRIFT, 0),
    (Unit.MAG, Injected.WRONG, 0),
    (Unit.MOTOR, Injected.STUCK, 1),   # PX4's acts on ESC telemetry, which this vehicle has none of
    (Unit.MOTOR, Injected.WRONG, 1),
    (Unit.MOTOR, Injected.OFF, 5),     # four motors
    (Unit.BARO, Injected.OFF, -1),
    (Unit.ARM_SERVO, Injected.OFF, 1),  # a servo jams; it cannot be switched off
    (Unit.ARM_SERVO, Injected.STUCK, 3),
])
def test_what_the_board_cannot_do_is_refused_and_changes_nothing(unit, failure, instance):
    suite, injector = _injector()
    assert not injector.inject(unit, failure, instance)
    assert (suite.imu.gyro_injected, suite.gps.injected, suite.baro.injected) == (Injected.OK,) * 3
    assert injector._hal.plant.motors_off == (False,) * 4 and injector._hal.plant.faults[0] == (False, False)


def test_sys_failure_en_defaults_on_as_px4_sitl_and_is_a_boolean():
    definition = fault_injection.PARAMS[0]
    assert (definition.name, definition.default, definition.min_value, definition.max_value) == \
        ("SYS_FAILURE_EN", 1, 0, 1)
    assert not fault_injection.enabled(0.0) and fault_injection.enabled(1.0)


def _need(backend):
    if backend == "numba":
        pytest.importorskip("numba", reason="numba is not installed: no compiled plant")


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_motor_off_spins_down_with_its_lag_whatever_it_is_commanded_and_ok_releases_it(backend):
    _need(backend)
    # GIVEN the vehicle in free flight, every rotor turning at W and commanded W
    plant = Plant(PlantConfig(ground_enabled=False, backend=backend))
    plant.reset((0.0, 0.0, -50.0), rotor_speed_radps=(W,) * 4)
    plant.set_actuators((W,) * 4, (0.0, 0.0))
    injector = FaultInjector(SensorSuite(DEFAULTS, HOME, 1), Hal(plant), DEFAULTS)
    # WHEN motor 2 is injected off and the controller keeps commanding W, for one time constant
    assert injector.inject(Unit.MOTOR, Injected.OFF, 2)
    for _ in range(30):
        plant.set_actuators((W,) * 4, (0.0, 0.0))
        plant.step()
    # THEN it has lost 1 - 1/e of its speed (the lag's exact solution), the others turn at W
    r1, r2, r3, r4 = plant.rotor_speeds()
    assert r2 == pytest.approx(W * math.exp(-30e-3 / TAU_S), rel=1e-9)
    assert (r1, r3, r4) == pytest.approx((W, W, W), rel=1e-12)
    # WHEN it is released (OK), THEN it follows the command again
    assert injector.inject(Unit.MOTOR, Injected.OK, 0)
    plant.advance(300)
    assert plant.rotor_speeds()[1] == pytest.approx(W, rel=1e-3)
    # AND instance 0 stops every motor
    injector.inject(Unit.MOTOR, Injected.OFF, 0)
    plant.advance(1000)
    assert max(plant.rotor_speeds()) < 1e-6 * W


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_arm_servo_injected_stuck_jams_where_it_is_and_the_parameter_fault_is_a_separate_source(backend):
    _need(backend)
    # GIVEN arm Y sliding towards -0.03 m
    plant = Plant(PlantConfig(ground_enabled=False, backend=backend))
    plant.reset((0.0, 0.0, -50.0), rotor_speed_radps=(W,) * 4)
    plant.set_actuators((W,) * 4, (0.0, -0.03))
    plant.advance(60)
    assert plant.arm_state().velocity_mps[1] < -0.05
    injector = FaultInjector(SensorSuite(DEFAULTS, HOME, 1), Hal(plant), DEFAULTS)
    # WHEN arm Y's servo is injected stuck (instance 2) and commanded elsewhere
    assert injector.inject(Unit.ARM_SERVO, Injected.STUCK, 2)
    stuck_at = plant.arm_state().displacement_m[1]
    plant.set_actuators((W,) * 4, (0.02, 0.03))
    plant.advance(1000)
    # THEN it stays where it jammed, at rest, while arm X follows
    arms = plant.arm_state()
    assert (arms.displacement_m[1], arms.velocity_mps[1]) == (stuck_at, 0.0)
    assert arms.displacement_m[0] == pytest.approx(0.02, abs=1e-4)
    assert plant.faults[0] == (False, True)
    # WHEN SIM_ARM_STUCK also sticks it and the injection is cleared, THEN the parameter's fault holds it
    plant.set_faults({"SIM_ARM_STUCK": 2.0, "SIM_MOT_FAIL": 0.0, "SIM_MOT_LOSS": 0.0})
    assert injector.inject(Unit.ARM_SERVO, Injected.OK, 0)
    plant.advance(500)
    assert plant.arm_state().displacement_m[1] == stuck_at
    # AND with both cleared it follows its command again
    plant.set_faults({"SIM_ARM_STUCK": 0.0, "SIM_MOT_FAIL": 0.0, "SIM_MOT_LOSS": 0.0})
    plant.advance(1500)
    assert plant.arm_state().displacement_m[1] == pytest.approx(0.03, abs=1e-4)


# ------------------------------------------------------------ IMU garbage, wrong, drift (SYS_FAIL_*)

IMU_RATE_HZ = 250
FAULTS = {**DEFAULTS, "SYS_FAIL_G_NOISE": 0.2, "SYS_FAIL_G_BIAS": 0.07, "SYS_FAIL_G_DRIFT": 0.004,
          "SYS_FAIL_A_NOISE": 1.5, "SYS_FAIL_A_BIAS": -0.6, "SYS_FAIL_A_DRIFT": 0.03}


def _imu_run(failure, unit, seconds, values=FAULTS):
    """(healthy, faulty) IMU samples of two suites of one seed over `seconds` at 250 Hz, `unit`
    injected with `failure` from the first sample in the faulty one."""
    healthy = SensorSuite(values, HOME, 4)
    faulty, injector = _injector(values=values)
    assert injector.inject(unit, failure, 1)
    pairs = []
    for k in range(int(seconds * IMU_RATE_HZ)):
        t_us = k * 1_000_000 // IMU_RATE_HZ
        truth = _truth(t_us)
        pairs.append((healthy.imu.sample(truth, (0.1, 0.0, -9.8), t_us), faulty.imu.sample(truth, (0.1, 0.0, -9.8), t_us)))
    return pairs


def _device(sample, unit):
    return sample.gyro_frd_radps if unit is Unit.GYRO else sample.accel_frd_mps2


@pytest.mark.parametrize("unit, magnitude", [(Unit.GYRO, "SYS_FAIL_G_NOISE"), (Unit.ACCEL, "SYS_FAIL_A_NOISE")])
def test_an_imu_device_injected_garbage_adds_white_noise_of_its_parameter_and_nothing_else(unit, magnitude):
    pairs = _imu_run(Injected.GARBAGE, unit, 8.0)
    other = Unit.ACCEL if unit is Unit.GYRO else Unit.GYRO
    for axis in range(3):
        added = [_device(b, unit)[axis] - _device(a, unit)[axis] for a, b in pairs]
        n = len(added)
        mean = sum(added) / n
        sd = math.sqrt(sum((x - mean) ** 2 for x in added) / n)
        # THEN zero-mean noise of SYS_FAIL_*_NOISE's 1-sigma (2000 samples: the sd within 5 %, the mean 4 SE)
        assert sd == pytest.approx(FAULTS[magnitude], rel=0.05)
        assert abs(mean) < 4 * FAULTS[magnitude] / math.sqrt(n)
        # white: successive samples uncorrelated (|r| < 4 / sqrt(n))
        r = sum((x - mean) * (y - mean) for x, y in zip(added, added[1:])) / (n * sd * sd)
        assert abs(r) < 4 / math.sqrt(n)
    # AND the other device reads what the healthy suite's does, bit for bit (the sensor noise is untouched)
    assert all(_device(a, other) == _device(b, other) for a, b in pairs)


@pytest.mark.parametrize("unit, magnitude", [(Unit.GYRO, "SYS_FAIL_G_BIAS"), (Unit.ACCEL, "SYS_FAIL_A_BIAS")])
def test_an_imu_device_injected_wrong_reads_its_bias_parameter_off_on_every_axis(unit, magnitude):
    for a, b in _imu_run(Injected.WRONG, unit, 1.0):
        assert [y - x for x, y in zip(_device(a, unit), _device(b, unit))] == pytest.approx([FAULTS[magnitude]] * 3,
                                                                                           abs=1e-9)


@pytest.mark.parametrize("unit, magnitude", [(Unit.GYRO, "SYS_FAIL_G_DRIFT"), (Unit.ACCEL, "SYS_FAIL_A_DRIFT")])
def test_an_imu_device_injected_drift_reads_a_bias_growing_from_zero_at_its_rate(unit, magnitude):
    pairs = _imu_run(Injected.DRIFT, unit, 4.0)
    for a, b in pairs:
        elapsed_s = a.timestamp_us * 1e-6  # injected before the first sample, at t = 0
        expected = FAULTS[magnitude] * elapsed_s
        assert [y - x for x, y in zip(_device(a, unit), _device(b, unit))] == pytest.approx([expected] * 3, abs=1e-9)
    # after 4 s: 4 s worth of drift (0.016 rad/s, 0.12 m/s^2)
    assert _device(pairs[-1][1], unit)[0] - _device(pairs[-1][0], unit)[0] == pytest.approx(
        FAULTS[magnitude] * (len(pairs) - 1) / IMU_RATE_HZ, abs=1e-9)


def test_an_imu_drift_cleared_and_injected_again_starts_again_from_zero_and_ok_leaves_the_noise_untouched():
    healthy = SensorSuite(FAULTS, HOME, 4)
    faulty, injector = _injector(values=FAULTS)
    truth, force = _truth(0), (0.1, 0.0, -9.8)
    for k, t_us in enumerate(range(0, 3_000_000, 4000)):
        if t_us == 0:
            injector.inject(Unit.ACCEL, Injected.DRIFT, 1)
        if t_us == 1_000_000:
            injector.inject(Unit.ACCEL, Injected.GARBAGE, 0)  # a garbage draws from its own stream
        if t_us == 1_500_000:
            injector.inject(Unit.ACCEL, Injected.OK, 1)
        if t_us == 2_000_000:
            injector.inject(Unit.ACCEL, Injected.DRIFT, 0)
        a, b = healthy.imu.sample(truth, force, t_us), faulty.imu.sample(truth, force, t_us)
        offset = b.accel_frd_mps2[2] - a.accel_frd_mps2[2]
        if 1_500_000 <= t_us < 2_000_000:
            assert b == a  # cleared: exactly the healthy reading
        elif t_us >= 2_000_000:
            assert offset == pytest.approx(FAULTS["SYS_FAIL_A_DRIFT"] * (t_us - 2_000_000) * 1e-6, abs=1e-9)
        assert b.gyro_frd_radps == a.gyro_frd_radps


def test_the_imu_failure_magnitudes_are_read_again_on_a_parameter_change():
    suite, injector = _injector(values=FAULTS)
    injector.inject(Unit.GYRO, Injected.WRONG, 0)
    healthy = SensorSuite(FAULTS, HOME, 4)
    truth, force = _truth(0), (0.1, 0.0, -9.8)
    assert suite.imu.sample(truth, force, 0).gyro_frd_radps[0] - healthy.imu.sample(truth, force, 0).gyro_frd_radps[0] \
        == pytest.approx(0.07, abs=1e-12)
    injector.set_params({**FAULTS, "SYS_FAIL_G_BIAS": -0.3})
    assert suite.imu.sample(truth, force, 4000).gyro_frd_radps[1] - \
        healthy.imu.sample(truth, force, 4000).gyro_frd_radps[1] == pytest.approx(-0.3, abs=1e-12)


def test_the_sys_fail_magnitudes_are_floats_in_their_units():
    defs = {p.name: p for p in fault_injection.PARAMS}
    for name, unit in (("SYS_FAIL_G_NOISE", "rad/s"), ("SYS_FAIL_G_BIAS", "rad/s"), ("SYS_FAIL_G_DRIFT", "rad/s/s"),
                       ("SYS_FAIL_A_NOISE", "m/s^2"), ("SYS_FAIL_A_BIAS", "m/s^2"), ("SYS_FAIL_A_DRIFT", "m/s^2/s")):
        assert defs[name].kind is ParamKind.FLOAT and defs[name].unit == unit and defs[name].default > 0
