"""The pace meter and the slow-pace warning, on a fake wall clock."""

from __future__ import annotations

import pytest
from tests.runtime.fake_wall import FakeWall

from firmware_sim.runtime.pacing import SLOW_WARNING_WINDOWS, PaceMeter, SlowPaceWarning, WallPacer


def hold_cycles(pacer: WallPacer, first_us: int, cycles: int, cycle_us: int = 4000) -> int:
    """`cycles` steps of simulated time taking no wall time; returns the simulated time reached."""
    sim_us = first_us
    for _ in range(cycles):
        sim_us += cycle_us
        pacer.hold(sim_us)
    return sim_us


def test_the_pacer_sleeps_a_quantum_at_a_time_and_keeps_the_average_speed_exact():
    wall = FakeWall()
    pacer = WallPacer(1.0, wall, wall.sleep)
    pacer.hold(0)  # starts the pace
    hold_cycles(pacer, 0, 250)
    # one second of simulated time took one second of wall time, in sleeps of one quantum
    assert wall.ns == 1_000_000_000 and wall.slept_ns == [WallPacer.QUANTUM_NS] * 50
    assert pacer.dilations == 0


def test_a_short_stall_is_repaid_by_not_sleeping_and_a_long_one_dilates_time():
    wall = FakeWall()
    pacer = WallPacer(1.0, wall, wall.sleep)
    pacer.hold(0)
    # WHEN the process loses 50 ms of wall time, less than the debt it may repay
    wall.ns += 50_000_000
    sim = hold_cycles(pacer, 0, 25)
    # THEN it ran flat out until it was a quantum ahead again, so the 50 ms were repaid: simulated
    #      time leads the wall clock by less than a quantum, and the pace was never re-anchored
    assert 0 <= sim * 1000 - wall.ns < WallPacer.QUANTUM_NS and pacer.dilations == 0
    assert wall.slept_ns[0] > WallPacer.QUANTUM_NS  # the first sleep came only once it was ahead
    # WHEN it then loses a whole second
    wall.ns += 1_000_000_000
    stalled_at_ns, stalled_at_us = wall.ns, sim
    sim = hold_cycles(pacer, sim, 10)
    # THEN the second is not repaid: the pace starts again from the first step after the stall
    assert pacer.dilations == 1
    elapsed_sim_ns = (sim - stalled_at_us - 4000) * 1000
    assert 0 <= elapsed_sim_ns - (wall.ns - stalled_at_ns) < WallPacer.QUANTUM_NS


def test_the_pacer_holds_to_the_speedup_and_never_sleeps_flat_out():
    wall = FakeWall()
    pacer = WallPacer(4.0, wall, wall.sleep)
    pacer.hold(0)
    hold_cycles(pacer, 0, 1000)  # 4 s simulated
    assert wall.ns == 1_000_000_000
    flat = WallPacer(float("inf"), wall, wall.sleep)
    flat.hold(0)
    wall.slept_ns.clear()
    hold_cycles(flat, 0, 1000)
    assert wall.slept_ns == []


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


def test_idle_work_gets_every_sleep_with_its_simulated_time_and_length():
    wall = FakeWall()
    pacer = WallPacer(1.0, wall, wall.sleep)
    spent = []

    def idle_work(sim_us: int, timeout_s: float) -> None:
        spent.append((sim_us, round(timeout_s * 1e9)))
        wall.ns += round(timeout_s * 1e9)

    pacer.idle_work = idle_work
    pacer.hold(0)
    hold_cycles(pacer, 0, 250)
    # the pacer slept not once: each quantum of lead went to the idle work, at the release it precedes
    assert wall.slept_ns == []
    assert spent == [(sim_us, WallPacer.QUANTUM_NS) for sim_us in range(20_000, 1_000_001, 20_000)]
    assert wall.ns == 1_000_000_000
