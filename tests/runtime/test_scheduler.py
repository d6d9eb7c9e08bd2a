"""The task table on a fake clock: exact releases, rates, priorities, overruns, lateness, bad tables."""

from __future__ import annotations

import pytest

from firmware_sim.runtime.clock import FakeClock
from firmware_sim.runtime.scheduler import Scheduler, Task, TaskTableError


class FakeCpu:
    """A CPU clock the tasks advance themselves, so execution times are exact."""

    def __init__(self):
        self.ns = 0

    def __call__(self) -> int:
        return self.ns


def recorder(log, name, cpu=None, cost_us=0, clock=None, delay_us=0):
    def run(now_us):
        log.append((name, now_us))
        if cpu is not None:
            cpu.ns += cost_us * 1000
        if clock is not None:
            clock.advance_us(delay_us)
    return run


def test_releases_fall_exactly_on_the_microsecond_and_rates_are_honoured():
    # GIVEN three tasks at 500, 250 and 100 Hz on a 1 kHz base tick
    clock, log = FakeClock(), []
    tasks = (Task("fast", recorder(log, "fast"), 500, 10, 0),
             Task("mid", recorder(log, "mid"), 250, 10, 1),
             Task("slow", recorder(log, "slow"), 100, 10, 2))
    scheduler = Scheduler(tasks, 1000, clock, cpu_ns=FakeCpu())
    # WHEN one simulated second runs
    scheduler.run(until_us=1_000_000)
    # THEN each ran at exactly n * period, rate times, and the clock stopped at the end
    for name, period in (("fast", 2000), ("mid", 4000), ("slow", 10_000)):
        times = [t for n, t in log if n == name]
        assert times == list(range(0, 1_000_000, period))
        assert scheduler.stats[name].runs == 1_000_000 // period
        assert scheduler.stats[name].lateness_percentile_us(0.99) == 0
    assert clock.now_us() == 1_000_000


def test_due_tasks_run_in_priority_order_whatever_the_table_order():
    clock, log = FakeClock(), []
    tasks = (Task("c", recorder(log, "c"), 100, 10, 9),
             Task("a", recorder(log, "a"), 100, 10, 1),
             Task("b", recorder(log, "b"), 50, 10, 5))
    Scheduler(tasks, 1000, clock, cpu_ns=FakeCpu()).run(until_us=20_000)
    assert [n for n, t in log if t == 0] == ["a", "b", "c"]
    assert [n for n, t in log if t == 10_000] == ["a", "c"]


def test_budget_overruns_are_counted_from_execution_time():
    # GIVEN a task whose every third run costs 150 us against a 100 us budget
    clock, cpu, calls = FakeClock(), FakeCpu(), []

    def run(now_us):
        calls.append(now_us)
        cpu.ns += (150 if len(calls) % 3 == 0 else 50) * 1000
    scheduler = Scheduler((Task("t", run, 100, 100, 0),), 1000, clock, cpu_ns=cpu)
    scheduler.run(until_us=300_000)
    stats = scheduler.stats["t"]
    assert stats.runs == 30 and stats.overruns == 10 and stats.max_exec_us == 150


def test_lateness_is_measured_against_the_release_and_a_late_task_skips_instead_of_bursting():
    # GIVEN a first task that takes 300 us of clock time, and a slow one that sometimes takes 2.5 periods
    clock, log = FakeClock(), []
    slow_runs = []

    def slow(now_us):
        slow_runs.append(now_us)
        if len(slow_runs) == 2:
            clock.advance_us(5000)  # 2.5 periods of 2 ms
    tasks = (Task("first", recorder(log, "first", clock=clock, delay_us=300), 100, 1000, 0),
             Task("second", recorder(log, "second"), 100, 1000, 1),
             Task("slow", slow, 500, 1000, 2))
    scheduler = Scheduler(tasks, 1000, clock, cpu_ns=FakeCpu())
    scheduler.run(until_us=100_000)
    # THEN the second task, released with the first, is late by exactly the first one's 300 us
    second = scheduler.stats["second"]
    assert second.lateness_percentile_us(0.5) == 300 and second.max_lateness_us == 300
    # AND after its overlong run the slow task runs once, for its latest release, and skips the one it
    # missed entirely, rather than running both back to back
    slow_stats = scheduler.stats["slow"]
    assert slow_stats.skipped == 1
    assert slow_runs[1:4] == [2000, 6000, 8000]
    assert slow_stats.max_lateness_us == 1000
    assert all(b - a >= 2000 for a, b in zip(slow_runs, slow_runs[1:]))


@pytest.mark.parametrize("rate_hz, base_hz, message", [
    (300, 1000, "'bad': 300 Hz must divide the 1000 Hz base tick"),
    (7, 1000, "'bad': 7 Hz must divide"),
    (1000, 3000, "base tick 3000 Hz does not divide 1 000 000 us"),
    (2000, 1000, "'bad': 2000 Hz must divide the 1000 Hz base tick"),
])
def test_a_task_table_that_does_not_divide_is_rejected_with_a_clear_message(rate_hz, base_hz, message):
    with pytest.raises(TaskTableError, match=message):
        Scheduler((Task("bad", lambda now: None, rate_hz, 10, 0),), base_hz, FakeClock())


def test_duplicate_names_are_rejected():
    with pytest.raises(TaskTableError, match="twice"):
        Scheduler((Task("x", lambda n: None, 10, 10, 0), Task("x", lambda n: None, 20, 10, 1)), 1000, FakeClock())


def test_a_task_can_stop_the_run():
    clock = FakeClock()
    scheduler = None

    def stopper(now_us):
        if now_us == 50_000:
            scheduler.stop_event.set()
    scheduler = Scheduler((Task("stop", stopper, 100, 10, 0),), 1000, clock, cpu_ns=FakeCpu())
    scheduler.run(until_us=None)
    assert scheduler.stats["stop"].runs == 6 and clock.now_us() == 50_000


def test_releases_start_at_the_first_multiple_of_each_period_after_boot():
    clock, log = FakeClock(start_us=1500), []
    Scheduler((Task("t", recorder(log, "t"), 500, 10, 0),), 1000, clock, cpu_ns=FakeCpu()).run(until_us=8000)
    assert [t for _, t in log] == [2000, 4000, 6000]
