"""The HAL (firmware_sim.sim.hal): actuator latching, multi-step plant advances and truth samples; and
the accelerometer reader through it (firmware_sim.sim.imu_truth), its view of the ground's impulses;
on both plant backends."""

from __future__ import annotations

import math

import pytest

from firmware_sim.sim.hal import Hal, TruthSample
from firmware_sim.sim.imu_truth import ImuReader
from firmware_sim.sim.plant import Plant, PlantConfig
from slidequad_fc.messages import ActuatorCommand

G = 9.80665
W_H = math.sqrt(1.56 * G / (4 * 2.2e-4))


def _numba_installed() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.fixture(params=["python", pytest.param("numba", marks=pytest.mark.skipif(
    not _numba_installed(), reason="numba is not installed"))])
def backend(request):
    return request.param


def command(rotors, arms=(0.0, 0.0)):
    return ActuatorCommand(0, tuple(rotors), tuple(arms), (0.0, 0.0, 0.0))


def _truth_from_accessors(plant: Plant) -> TruthSample:
    return TruthSample(plant.time_us, plant.vehicle_state(), plant.specific_force_frd(), plant.arm_state(),
                       plant.rotor_speeds(), plant.on_ground)


def test_advance_plant_latches_once_and_equals_as_many_single_steps(backend):
    # GIVEN two HALs on identical plants resting on the ground
    one_by_one, batched = Hal(Plant(PlantConfig(backend=backend))), Hal(Plant(PlantConfig(backend=backend)))
    for k in range(150):
        # WHEN each 4 ms cycle writes a command (take-off, then a cut), and one HAL steps the plant
        #      four times while the other advances it by four
        rotors = (1.15 * W_H, 1.1 * W_H, 1.15 * W_H, 1.1 * W_H) if k < 100 else (0.2 * W_H,) * 4
        for hal in (one_by_one, batched):
            hal.write_actuators(command(rotors, (0.01 * math.sin(k / 10), 0.0)))
        for _ in range(4):
            one_by_one.advance_plant(1)
        batched.advance_plant(4)
        # THEN the two plants are identical to the last bit
        assert batched.sample_truth() == one_by_one.sample_truth()
        assert batched.plant.state == one_by_one.plant.state
    assert batched.plant.time_us == 600_000
    assert batched.sample_truth().state.position_ned_m[2] < -0.1  # it did take off


def test_a_command_written_after_an_advance_waits_for_the_next_one(backend):
    hal = Hal(Plant(PlantConfig(backend=backend)))
    hal.write_actuators(command((W_H,) * 4))
    hal.advance_plant(4)
    speeds = hal.plant.rotor_speeds()
    assert all(w > 0.0 for w in speeds)
    # WHEN a new command is written after the advance
    hal.write_actuators(command((0.0,) * 4))
    # THEN nothing has changed until the next advance, which applies it from its first step
    assert hal.plant.rotor_speeds() == speeds
    hal.advance_plant(0)
    assert hal.plant.time_us == 4000 and hal.plant.rotor_speeds() == speeds
    hal.advance_plant(1)
    assert all(w < s for w, s in zip(hal.plant.rotor_speeds(), speeds))


def test_sample_truth_is_what_the_plant_accessors_say(backend):
    # GIVEN a plant in flight with the arms moving
    hal = Hal(Plant(PlantConfig(backend=backend)))
    hal.plant.reset((1.0, 2.0, -3.0), roll_rad=0.1, yaw_rad=0.5, rotor_speed_radps=(W_H,) * 4)
    hal.write_actuators(command((W_H + 5.0, W_H, W_H, W_H), (0.03, -0.02)))
    for _ in range(5):
        hal.advance_plant(4)
        # WHEN the HAL samples the truth
        truth = hal.sample_truth()
        # THEN it holds what the plant's own accessors report, at the plant's time
        assert truth == _truth_from_accessors(hal.plant)
        assert truth.timestamp_us == truth.state.timestamp_us == truth.arm.timestamp_us == hal.plant.time_us
    assert truth.arm.velocity_mps[0] > 0.0 and not truth.on_ground


def test_imu_reader_in_flight_reads_the_rotor_force_alone(backend):
    # GIVEN a plant hovering 5 m up
    hal = Hal(Plant(PlantConfig(backend=backend)))
    hal.plant.reset((0.0, 0.0, -5.0), rotor_speed_radps=(W_H,) * 4)
    hal.write_actuators(command((W_H,) * 4))
    reader = ImuReader(hal)
    for _ in range(10):
        hal.advance_plant(4)
        # WHEN the reader samples: THEN, with no ground impulse, it is the plain truth sample
        assert reader.sample() == hal.sample_truth()
    assert reader.sample().specific_force_frd_mps2[2] == pytest.approx(-G, rel=1e-3)


def test_imu_reader_resting_on_the_ground_reads_minus_g(backend):
    # GIVEN a plant at rest on the ground with the rotors stopped (their force is zero)
    hal = Hal(Plant(PlantConfig(backend=backend)))
    reader = ImuReader(hal)
    for _ in range(5):
        hal.advance_plant(4)
        # WHEN the reader samples every 4 ms
        sample = reader.sample()
        # THEN the ground's impulses, averaged over the interval, read as -g along body z
        assert hal.sample_truth().specific_force_frd_mps2 == (0.0, 0.0, 0.0)
        assert sample.specific_force_frd_mps2 == pytest.approx((0.0, 0.0, -G), abs=1e-9)
        assert sample.on_ground


def test_imu_reader_repeats_its_reading_over_no_plant_time(backend):
    hal = Hal(Plant(PlantConfig(backend=backend)))
    reader = ImuReader(hal)
    hal.advance_plant(4)
    first = reader.sample()
    # WHEN it samples again before the plant has moved on
    again = reader.sample()
    # THEN the reading is repeated (not the rotors' force alone, which is zero)
    assert again.specific_force_frd_mps2 == first.specific_force_frd_mps2
    assert again.specific_force_frd_mps2[2] == pytest.approx(-G, abs=1e-9)
    assert again.timestamp_us == first.timestamp_us == 4000


def test_imu_reader_sees_the_touchdown_as_a_deceleration(backend):
    # GIVEN a plant dropped from 0.5 m, rotors off
    hal = Hal(Plant(PlantConfig(backend=backend)))
    hal.plant.reset((0.0, 0.0, -0.5))
    reader = ImuReader(hal)
    readings = []
    while not hal.plant.on_ground:
        hal.advance_plant(4)
        readings.append(reader.sample().specific_force_frd_mps2[2])
    # THEN it reads free fall until the interval with the touchdown, which shows the impact speed
    # (sqrt(2 g h), about 3.1 m/s) stopped within that interval: a large upward force
    assert len(readings) > 50 and all(r == 0.0 for r in readings[:-1])
    impact_mps = math.sqrt(2 * G * 0.5)
    assert readings[-1] < -0.5 * impact_mps / 0.004
