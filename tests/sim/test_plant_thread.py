"""The plant runner and the HAL: lockstep stepping, actuator latching, pacing in the sleeper's thread, errors."""

from __future__ import annotations

import time

import pytest

from firmware_sim.clock import PacedClock
from firmware_sim.plant import Plant, PlantConfig
from firmware_sim.plant_thread import Hal, PlantRunner
from slidequad_fc.messages import ActuatorCommand


def command(rotors, arms=(0.0, 0.0)):
    return ActuatorCommand(0, tuple(rotors), tuple(arms), (0.0, 0.0, 0.0))


@pytest.fixture
def lockstep():
    hal = Hal(Plant(PlantConfig(backend="python")))
    return hal, PlantRunner(hal, lockstep=True)


def test_lockstep_sleep_runs_the_plant_exactly_to_the_wake_time(lockstep):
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


def test_a_failure_in_the_plant_reaches_the_firmware_as_it_is(lockstep):
    hal, runner = lockstep

    def broken_step():
        raise ZeroDivisionError("boom")
    hal.plant.step = broken_step
    with pytest.raises(ZeroDivisionError, match="boom"):
        runner.clock.sleep_until_us(1000)


def test_the_paced_clock_advances_to_the_wake_time_before_sleeping_and_to_the_clock_after():
    calls = []
    clock = PacedClock(calls.append, speedup=20.0)
    clock.sleep_until_us(3000)
    # first the plant up to the wake time (ahead of the wall clock), then a catch-up to when it woke
    assert calls[0] == 3000 and calls[1] >= 3000 and clock.now_us() >= calls[1]


@pytest.mark.parametrize("speedup", [1.0, 20.0])
def test_paced_plant_follows_the_clock_in_whole_steps_and_a_late_sleeper_catches_up(speedup):
    hal = Hal(Plant(PlantConfig(backend="python")))
    runner = PlantRunner(hal, lockstep=False, speedup=speedup)
    step_us = hal.plant.config.step_us
    # WHEN the firmware sleeps until 5 ms: the plant has reached it (or the clock, if it woke late)
    runner.clock.sleep_until_us(5000)
    assert 5000 <= hal.plant.time_us <= runner.clock.now_us()
    # WHEN it wakes for a time long past (it was busy): the plant catches up to the clock
    time.sleep(0.02)
    before = runner.clock.now_us()
    runner.clock.sleep_until_us(6000)
    assert before - step_us < hal.plant.time_us <= runner.clock.now_us()
    assert hal.plant.time_us % step_us == 0
