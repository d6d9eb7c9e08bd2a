"""The firmware against a plant that lags its clock, as in free-running real time when the plant
thread is descheduled or starts late: deterministic, one thread, no wall clock.

`LaggingPlantClock` is the firmware's clock; sleeping until t steps the plant only to t - lag(t), as
a plant thread that has fallen behind the (scaled) wall clock would, then repays the debt at once.
The firmware then reads held samples (the plant has not moved) and samples older than its release.
"""

from __future__ import annotations

import math

import pytest

from firmware_sim.runtime.firmware import BASE_RATE_HZ, Firmware
from firmware_sim.sim.hal import Hal
from firmware_sim.emulator_params import default_store
from firmware_sim.sim.plant import Plant, PlantConfig
from firmware_sim.runtime.scheduler import Scheduler
from firmware_sim.sitl import DEFAULT_HOME
from slidequad_fc.airframe import Airframe
from slidequad_fc.messages import TrajectorySetpoint


class LaggingPlantClock:
    def __init__(self, hal: Hal, lag_us, start_us: int = 0):
        self._hal, self._lag_us, self._now_us = hal, lag_us, start_us

    def now_us(self) -> int:
        return self._now_us

    def sleep_until_us(self, wake_us: int) -> None:
        self._now_us = max(self._now_us, wake_us)
        plant, target = self._hal.plant, self._now_us - self._lag_us(self._now_us)
        while plant.time_us + plant.config.step_us <= target:
            self._hal.advance_plant(1)


def _vehicle(lag_us, start_us: int = 0):
    store = default_store()
    airframe = Airframe.from_geometry()
    hal = Hal(Plant(PlantConfig.from_params(store.values(), airframe=airframe)))
    firmware = Firmware(store, hal, DEFAULT_HOME, 1, airframe)
    scheduler = Scheduler(firmware.tasks(), BASE_RATE_HZ, LaggingPlantClock(hal, lag_us, start_us))
    return firmware, hal, scheduler


def _horizontal_m(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def test_a_plant_far_behind_at_boot_leaves_the_estimate_and_home_where_the_vehicle_is():
    # GIVEN a firmware whose clock reads 10 s when the plant starts at 0 (a slow boot), the plant
    #       then catching up at 6x until it is level, 2 s later
    boot_us, catch_up = 10_000_000, 5.0

    def lag_us(t):
        return max(0, round(boot_us - (t - boot_us) * catch_up))
    firmware, hal, scheduler = _vehicle(lag_us, start_us=boot_us)
    # WHEN it runs on the ground until 5 s after the plant has caught up
    worst_m = 0.0

    def watch():
        nonlocal worst_m
        state = firmware.bus.latest("vehicle_state")
        if state is not None and firmware.estimator.status(scheduler.clock.now_us()).position_valid:
            worst_m = max(worst_m, math.dist(state.position_ned_m, hal.plant.vehicle_state().position_ned_m))
    for t_us in range(boot_us + 100_000, 17_000_000, 100_000):
        scheduler.run(t_us)
        watch()
    # THEN the estimate was never far from the vehicle (at rest at the origin) while valid, and home
    #      was taken where the vehicle is, at ground level, to within the first GPS fix's noise
    #      (before: the estimate 6 m away, home 3 m off and 2 m low; with the 29 s of a cold
    #      boot on the 2-core machine, 12-28 m off and 8-13 m above or below ground)
    assert worst_m < 1.0
    home = firmware.commander.home
    assert home is not None
    assert math.dist(home.position_ned_m, (0.0, 0.0, 0.0)) < 1.0
    assert home.alt_amsl_m == pytest.approx(DEFAULT_HOME.alt_m, abs=1.0)


@pytest.mark.parametrize("stall_ms", [0, 250])
def test_a_plant_that_stalls_while_the_vehicle_stops_at_a_waypoint_does_not_fly_away(stall_ms):
    # GIVEN a vehicle flying north-east at 0.5 m/s at 1 m, told to stop at 10.05 s
    stall_at_us, stall_us = 9_990_000, stall_ms * 1000

    def lag_us(t):  # the plant stands still from 9.99 s for `stall_ms`, then catches up at once
        return t - stall_at_us if stall_at_us <= t < stall_at_us + stall_us else 0
    firmware, hal, scheduler = _vehicle(lag_us)
    scheduler.run(3_000_000)
    stop_us, speed = 10_050_000, 0.5
    stop = speed * (stop_us - 6_000_000) * 1e-6

    def setpoint(now_us, state):
        if now_us < 6_000_000:
            return TrajectorySetpoint(now_us, (0.0, 0.0, -1.0))
        if now_us >= stop_us:
            return TrajectorySetpoint(now_us, (stop, stop, -1.0))
        x = speed * (now_us - 6_000_000) * 1e-6
        return TrajectorySetpoint(now_us, (x, x, -1.0), (speed, speed, 0.0))
    firmware.setpoint_source = setpoint
    assert firmware.arm(scheduler.clock.now_us(), force=True).accepted
    # WHEN it flies through the stall and 4 s beyond
    worst_estimate_m = worst_tilt_rad = 0.0
    for t_us in range(9_900_000, 14_000_000, 20_000):
        scheduler.run(t_us)
        truth, estimate = hal.plant.vehicle_state(), firmware.bus.latest("vehicle_state")
        worst_estimate_m = max(worst_estimate_m, _horizontal_m(truth.position_ned_m, estimate.position_ned_m))
        worst_tilt_rad = max(worst_tilt_rad, abs(truth.roll_rad), abs(truth.pitch_rad))
    # THEN the estimate stayed with the vehicle, which stopped at the waypoint without an upset
    #      (before: the loops wound up on the held samples, 0.4 rad of tilt when the plant caught up,
    #      GPS velocity rejected, the estimate 14 m from the vehicle)
    assert worst_estimate_m < 0.3
    assert worst_tilt_rad < 0.15
    assert _horizontal_m(hal.plant.vehicle_state().position_ned_m, (stop, stop)) < 0.3
