"""The pace meter and the slow-pace warning, on a fake wall clock."""

from __future__ import annotations

import pytest

from firmware_sim.pacing import SLOW_WARNING_WINDOWS, PaceMeter, SlowPaceWarning


class FakeWall:
    def __init__(self):
        self.ns = 0

    def __call__(self) -> int:
        return self.ns


def run_seconds(meter: PaceMeter, wall: FakeWall, sim_us: int, factor: float, seconds: int) -> int:
    """Advance both clocks in 4 ms wall cycles at `factor`; returns the simulated time reached."""
    for _ in range(seconds * 250):
        wall.ns += 4_000_000
        sim_us += round(4000 * factor)
        meter.note(sim_us)
    return sim_us


def test_the_meter_measures_simulated_seconds_per_wall_second_over_closed_windows():
    wall = FakeWall()
    meter = PaceMeter(2.0, 0, wall)
    assert meter.factor is None  # no window has closed yet
    sim = run_seconds(meter, wall, 0, 2.0, 1)
    assert meter.factor == pytest.approx(2.0) and meter.slow_windows == 0
    run_seconds(meter, wall, sim, 0.5, 1)
    assert meter.factor == pytest.approx(0.5) and meter.slow_windows == 1


def test_a_slow_pace_is_reported_once_after_five_seconds_and_once_when_it_recovers():
    wall = FakeWall()
    meter = PaceMeter(1.0, 0, wall)
    warning = SlowPaceWarning(meter)
    sim = run_seconds(meter, wall, 0, 1.0, 2)
    assert warning.check() is None
    # WHEN the machine manages only 0.4x for one second less than the limit, then for the limit
    sim = run_seconds(meter, wall, sim, 0.4, SLOW_WARNING_WINDOWS - 1)
    assert warning.check() is None
    sim = run_seconds(meter, wall, sim, 0.4, 1)
    # THEN the user is told once, with the achieved and the requested factor
    assert warning.check() == "Sim slow: 0.40x of 1x (CPU busy)"
    assert warning.check() is None and len(warning.check() or "") <= 50
    # AND once more when the pace is back
    run_seconds(meter, wall, sim, 1.0, 1)
    assert warning.check() == "Sim pace back: 1.00x of 1x" and warning.check() is None


def test_a_factor_just_under_the_request_is_not_slow_and_flat_out_never_is():
    wall = FakeWall()
    meter = PaceMeter(1.0, 0, wall)
    run_seconds(meter, wall, 0, 0.95, SLOW_WARNING_WINDOWS + 1)
    assert meter.slow_windows == 0
    flat_out = PaceMeter(None, 0, wall)
    run_seconds(flat_out, wall, 0, 0.1, SLOW_WARNING_WINDOWS + 1)
    assert flat_out.slow_windows == 0 and SlowPaceWarning(flat_out).check() is None
