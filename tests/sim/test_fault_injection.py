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
from slidequad_fc.params import ParamStore

HOME = GeodeticPoint(47.397742, 8.545594, 488.0)
DEFAULTS = ParamStore(sensors.PARAMS).values()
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
    return suite, FaultInjector(suite, Hal(Plant(PlantConfig(ground_enabled=False, backend="python"))))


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
    (Unit.GYRO, Injected.WRONG, 0),    # WRONG is the GPS's alone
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
    (definition,) = fault_injection.PARAMS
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
    injector = FaultInjector(SensorSuite(DEFAULTS, HOME, 1), Hal(plant))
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
    injector = FaultInjector(SensorSuite(DEFAULTS, HOME, 1), Hal(plant))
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
