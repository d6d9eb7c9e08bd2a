"""The plant thread and the HAL: lockstep hand-off, actuator latching, pacing, errors, clean stop."""

from __future__ import annotations

import time

import pytest

from firmware_sim.plant import Plant, PlantConfig
from firmware_sim.hal import Hal
from firmware_sim.plant_thread import PlantThread
from slidequad_fc.messages import ActuatorCommand


def command(rotors, arms=(0.0, 0.0)):
    return ActuatorCommand(0, tuple(rotors), tuple(arms), (0.0, 0.0, 0.0))


@pytest.fixture
def lockstep():
    hal = Hal(Plant(PlantConfig(backend="python")))
    runner = PlantThread(hal, lockstep=True)
    runner.start()
    yield hal, runner
    runner.stop()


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


def test_a_failure_in_the_plant_thread_reaches_the_firmware():
    hal = Hal(Plant(PlantConfig(backend="python")))
    runner = PlantThread(hal, lockstep=True)

    def broken_step():
        raise ZeroDivisionError("boom")
    hal.plant.step = broken_step
    runner.start()
    with pytest.raises(RuntimeError, match="plant thread failed") as info:
        runner.clock.sleep_until_us(1000)
    assert isinstance(info.value.__cause__, ZeroDivisionError)
    runner.stop()


@pytest.mark.parametrize("speedup", [1.0, 20.0])
def test_paced_plant_advances_on_its_own_and_stops_cleanly(speedup):
    hal = Hal(Plant(PlantConfig(backend="python")))
    runner = PlantThread(hal, lockstep=False, speedup=speedup)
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
