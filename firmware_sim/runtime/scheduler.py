"""A fixed-rate task table on an integer-microsecond clock: a cyclic executive (AP_Scheduler /
Crazyflie style).

Every task has a rate that divides the base tick and 1 000 000 us exactly, so its releases fall on
the microsecond: task k runs at n * period_us. The releases of the whole table repeat every
hyperperiod (the least common multiple of the periods), so the scheduler works out once, for
every release time inside it, which tasks are due there, in priority order (lower first): a frame.
It then sleeps on its clock until the next frame and runs it. Per task it keeps runs, budget
overruns (execution time, on the CPU clock, above budget_us), releases skipped, and lateness
against the release time.

On a lockstep clock (`clock.releases_on_time`) every frame runs at exactly its time: nothing is
late, nothing is skipped, and the clock is not even read between tasks. On a wall clock a frame
may start late: each task's lateness is measured, and when the following frames are due as well,
every task runs once, for its latest release, and its earlier ones are counted as skipped (a late
loop skips rather than bursts, as on a board whose loop overruns).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

US_PER_S = 1_000_000
EXACT_LATENESS_US = 32  # lateness below this is counted exactly; above, in buckets of 1/16 octave
_SUB_BUCKETS = 16


class TaskTableError(ValueError):
    """The task table cannot be scheduled; the message names the task and the rule."""


@dataclass(frozen=True)
class Task:
    """One row of the table: `run(now_us)` every 1/rate_hz seconds, expected to take budget_us."""

    name: str
    run: Callable[[int], None]
    rate_hz: int
    budget_us: int
    priority: int


def _bucket(lateness_us: int) -> int:
    if lateness_us < EXACT_LATENESS_US:
        return lateness_us if lateness_us > 0 else 0
    octave = lateness_us.bit_length() - 5  # >= 1: the top five bits pick the bucket
    return EXACT_LATENESS_US + (octave - 1) * _SUB_BUCKETS + ((lateness_us >> octave) & (_SUB_BUCKETS - 1))


def _bucket_upper_us(bucket: int) -> int:
    if bucket < EXACT_LATENESS_US:
        return bucket
    octave, sub = divmod(bucket - EXACT_LATENESS_US, _SUB_BUCKETS)
    octave += 1
    return ((_SUB_BUCKETS + sub + 1) << octave) - 1


@dataclass
class LatenessHistogram:
    """Lateness counts in buckets about 6 % wide: percentiles at a fixed cost however long the run."""

    counts: dict[int, int] = field(default_factory=dict)
    total: int = 0
    max_us: int = 0

    def add(self, lateness_us: int) -> None:
        bucket = _bucket(lateness_us)
        self.counts[bucket] = self.counts.get(bucket, 0) + 1
        self.total += 1
        if lateness_us > self.max_us:
            self.max_us = lateness_us

    def percentile_us(self, fraction: float) -> int:
        """An upper bound of the `fraction` quantile (exact when it is below 32 us or the maximum)."""
        if not self.total:
            return 0
        rank = min(self.total - 1, int(fraction * self.total))
        seen = 0
        for bucket in sorted(self.counts):
            seen += self.counts[bucket]
            if seen > rank:
                return min(_bucket_upper_us(bucket), self.max_us)
        return self.max_us


@dataclass
class TaskStats:
    name: str
    period_us: int
    budget_us: int
    runs: int = 0
    overruns: int = 0
    skipped: int = 0
    max_exec_us: int = 0
    total_exec_ns: int = 0
    lateness: LatenessHistogram = field(default_factory=LatenessHistogram)

    def reset(self) -> None:
        self.runs = self.overruns = self.skipped = self.max_exec_us = self.total_exec_ns = 0
        self.lateness = LatenessHistogram()

    def record(self, exec_ns: int) -> None:
        self.runs += 1
        self.total_exec_ns += exec_ns
        exec_us = exec_ns // 1000
        if exec_us > self.budget_us:
            self.overruns += 1
        if exec_us > self.max_exec_us:
            self.max_exec_us = exec_us

    @property
    def max_lateness_us(self) -> int:
        return self.lateness.max_us

    def lateness_percentile_us(self, fraction: float) -> int:
        return self.lateness.percentile_us(fraction)

    def summary(self) -> dict:
        return {"task": self.name, "rate_hz": US_PER_S // self.period_us, "runs": self.runs,
                "overruns": self.overruns, "skipped": self.skipped, "budget_us": self.budget_us,
                "mean_exec_us": round(self.total_exec_ns / 1000 / self.runs, 1) if self.runs else 0.0,
                "max_exec_us": self.max_exec_us,
                "lateness_p50_us": self.lateness_percentile_us(0.50),
                "lateness_p99_us": self.lateness_percentile_us(0.99),
                "lateness_max_us": self.max_lateness_us}


def validate_task_table(tasks: tuple[Task, ...], base_rate_hz: int) -> None:
    if base_rate_hz <= 0 or US_PER_S % base_rate_hz:
        raise TaskTableError(f"base tick {base_rate_hz} Hz does not divide 1 000 000 us")
    if not tasks:
        raise TaskTableError("the task table is empty")
    names = set()
    for task in tasks:
        if task.name in names:
            raise TaskTableError(f"task {task.name!r} appears twice")
        names.add(task.name)
        if task.rate_hz <= 0 or base_rate_hz % task.rate_hz or US_PER_S % task.rate_hz:
            raise TaskTableError(f"task {task.name!r}: {task.rate_hz} Hz must divide the {base_rate_hz} Hz "
                                 f"base tick and 1 000 000 us exactly")
        if task.budget_us <= 0:
            raise TaskTableError(f"task {task.name!r}: budget must be positive")


class Scheduler:
    """Runs a task table on a clock until stopped; `cpu_ns` measures execution time."""

    def __init__(self, tasks: tuple[Task, ...], base_rate_hz: int, clock,
                 cpu_ns: Callable[[], int] = time.perf_counter_ns, stop_event: threading.Event | None = None):
        validate_task_table(tasks, base_rate_hz)
        self.clock = clock
        self._cpu_ns = cpu_ns
        self._on_time = getattr(clock, "releases_on_time", False)
        ordered = sorted(tasks, key=lambda t: t.priority)
        self.stats = {t.name: TaskStats(t.name, US_PER_S // t.rate_hz, t.budget_us) for t in tasks}
        periods = [US_PER_S // t.rate_hz for t in ordered]
        self.hyperperiod_us = math.lcm(*periods)
        self.frame_step_us = math.gcd(*periods)
        # (offset in the hyperperiod, (task, its stats) due there in priority order), where any are due
        self._frames: list[tuple[int, tuple[tuple[Task, TaskStats], ...]]] = []
        for offset in range(0, self.hyperperiod_us, self.frame_step_us):
            due = tuple((t, self.stats[t.name]) for t, period in zip(ordered, periods) if offset % period == 0)
            if due:
                self._frames.append((offset, due))
        self._task_order = {t.name: k for k, t in enumerate(ordered)}
        self.start_us = start = clock.now_us()
        # the first frame at or after boot
        self._cycle_us = start - start % self.hyperperiod_us
        self._frame = 0
        while self._release_us() < start:
            self._next_frame()
        self.stop_event = stop_event or threading.Event()

    def _release_us(self) -> int:
        return self._cycle_us + self._frames[self._frame][0]

    def _next_frame(self) -> None:
        self._frame += 1
        if self._frame == len(self._frames):
            self._frame = 0
            self._cycle_us += self.hyperperiod_us

    def run(self, until_us: int | None = None) -> None:
        """Sleep until each frame and run it, until `until_us` or `stop_event`."""
        clock, stop = self.clock, self.stop_event
        while not stop.is_set():
            release = self._release_us()
            if until_us is not None and release >= until_us:
                clock.sleep_until_us(until_us)
                return
            clock.sleep_until_us(release)
            if self._on_time:
                self._run_on_time(self._frames[self._frame][1], release)
                self._next_frame()
            else:
                self._run_late_or_not(release)

    def _run_on_time(self, frame, release_us: int) -> None:
        cpu_ns = self._cpu_ns
        started = cpu_ns()
        for task, stats in frame:
            task.run(release_us)
            ended = cpu_ns()
            stats.record(ended - started)
            started = ended

    def _run_late_or_not(self, release_us: int) -> None:
        """On a wall clock: run the frame, or, when later frames are due too, every task of all of
        them once, for its latest release, counting the earlier releases as skipped."""
        clock = self.clock
        now = clock.now_us()
        due: dict[str, tuple[Task, TaskStats, int]] = {}
        while True:
            for task, stats in self._frames[self._frame][1]:
                if task.name in due:
                    stats.skipped += 1
                due[task.name] = (task, stats, release_us)
            self._next_frame()
            release_us = self._release_us()
            if release_us > now:
                break
        cpu_ns = self._cpu_ns
        for task, stats, release in sorted(due.values(), key=lambda entry: self._task_order[entry[0].name]):
            stats.lateness.add(now - release)
            started = cpu_ns()
            task.run(release)
            stats.record(cpu_ns() - started)
            now = clock.now_us()

    def reset_stats(self) -> None:
        """Start the statistics afresh (e.g. after a warm-up)."""
        for stats in self.stats.values():
            stats.reset()

    def summaries(self) -> list[dict]:
        return [self.stats[name].summary() for name in sorted(self.stats, key=self._task_order.get)]
