"""The plant runners: lockstep stepping (flat out and paced to a fake wall clock), free-running on
the wall clock in a thread of its own, failures, clean stops."""

from __future__ import annotations

import time

import pytest
from tests.runtime.fake_wall import FakeWall

from firmware_sim.sim.hal import Hal
from firmware_sim.runtime.pacing import WallPacer
from firmware_sim.sim.plant import Plant, PlantConfig
from firmware_sim.runtime.plant_runner import FreeRunningPlantThread, LockstepPlant
from slidequad_fc.messages import ActuatorCommand


def command(rotors, arms=(0.0, 0.0)):
    return ActuatorCommand(0, tuple(rotors), tuple(arms), (0.0, 0.0, 0.0))


def new_hal() -> Hal:
    return Hal(Plant(PlantConfig(backend="python")))


@pytest.fixture(params=["flat out", "paced"])
def lockstep(request):
    hal = new_hal()
    wall = FakeWall()
    runner = LockstepPlant(hal, None if request.param == "flat out" else WallPacer(1.0, wall, wall.sleep))
    runner.start()
    yield hal, runner
    runner.stop()


def test_a_lockstep_sleep_runs_the_plant_exactly_to_the_wake_time(lockstep):
    hal, runner = lockstep
    # WHEN the firmware sleeps until 5 ms, then 12 ms
    runner.clock.sleep_until_us(5000)
    assert hal.plant.time_us == 5000 and runner.clock.now_us() == 5000
    runner.clock.sleep_until_us(12_000)
    # THEN the plant has taken exactly 12 steps of 1 ms, and sleeping into the past does nothing
    assert hal.plant.time_us == 12_000
    runner.clock.sleep_until_us(3000)
    assert hal.plant.time_us == 12_000


def test_an_actuator_command_takes_effect_on_the_next_plant_step(lockstep):
    hal, runner = lockstep
    w_h = hal.plant.hover_speed_radps()
    hal.write_actuators(command((2 * w_h,) * 4))
    assert hal.plant.rotor_speeds() == (0.0, 0.0, 0.0, 0.0)
    runner.clock.sleep_until_us(1000)
    assert all(w > 0.0 for w in hal.plant.rotor_speeds())
    truth = hal.sample_truth()
    assert truth.timestamp_us == 1000 and truth.rotor_speed_radps == hal.plant.rotor_speeds()


def test_a_failure_in_the_free_running_plant_thread_is_kept_and_ends_the_thread():
    hal = new_hal()
    runner = FreeRunningPlantThread(hal)

    def broken_advance(steps):
        raise ZeroDivisionError("boom")
    hal.advance_plant = broken_advance
    runner.start()
    runner._thread.join(timeout=5.0)
    assert isinstance(runner.error, ZeroDivisionError) and not runner._thread.is_alive()
    runner.stop()


def test_paced_lockstep_is_held_to_the_wall_clock_at_the_requested_speed():
    # GIVEN a paced runner at 2x on a fake wall clock
    wall = FakeWall()
    hal = new_hal()
    runner = LockstepPlant(hal, WallPacer(2.0, wall, wall.sleep))
    start_ns = wall.ns
    runner.clock.sleep_until_us(4000)  # the first step starts the pace
    # WHEN the firmware sleeps to 100 more 4 ms releases, each cycle taking no wall time
    for k in range(2, 102):
        runner.clock.sleep_until_us(4000 * k)
    # THEN the plant stepped to each, and simulated time was held until the wall clock had run
    #      (simulated time) / 2, a quantum at a time: 400 ms simulated in 200 ms of wall time
    assert hal.plant.time_us == 404_000
    assert wall.ns - start_ns == 200_000_000
    assert wall.slept_ns == [WallPacer.QUANTUM_NS] * 10 and runner.dilations == 0
    assert runner.meter.requested == 2.0


@pytest.mark.parametrize("speedup", [1.0, 2.0])
def test_a_free_running_clock_starts_with_the_plant_however_long_the_boot_took(speedup):
    # GIVEN a free-running plant thread whose clock was made 30 s before the vehicle starts (the
    #       rest of the vehicle is built in between: numba compiling the estimator, ~15 s cold)
    hal = new_hal()
    runner = FreeRunningPlantThread(hal, speedup=speedup)
    runner.clock._start_ns -= 30 * 10**9
    # WHEN it starts
    runner.start()
    try:
        # THEN the clock reads the plant's time, not 30 s (x speed-up) ahead of it: a plant that far
        #      behind the firmware takes seconds to catch up, its samples that old meanwhile (on a cold
        #      cache: estimates 10-80 m off, a home 12 m underground, missions flown 20 m away)
        assert runner.clock.now_us() - hal.plant.time_us < 1_000_000
    finally:
        runner.stop()


@pytest.mark.parametrize("speedup", [1.0, 20.0])
def test_a_free_running_plant_advances_on_its_own_and_stops_cleanly(speedup):
    hal = new_hal()
    runner = FreeRunningPlantThread(hal, speedup=speedup)
    runner.start()
    deadline = time.monotonic() + 5.0
    while hal.plant.time_us < 20_000 and time.monotonic() < deadline:
        time.sleep(0.005)
    runner.stop()
    stopped_at = hal.plant.time_us
    assert stopped_at >= 20_000
    # the plant never runs ahead of its clock by more than one step
    assert stopped_at <= runner.clock.now_us() + hal.plant.config.step_us
    time.sleep(0.02)
    assert hal.plant.time_us == stopped_at and not runner._thread.is_alive()
