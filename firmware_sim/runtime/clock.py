"""Clocks: integer microseconds since boot, injected into everything that needs time.

- `MonotonicClock`: the wall clock (time.monotonic_ns), optionally run N times faster.
- `LockstepClock`: time is the plant's; sleeping steps the plant, in the sleeper's thread, until then.
- `FakeClock`: set and advanced by tests.

`releases_on_time` tells the scheduler whether waking up late is possible at all: on a lockstep
clock every release runs at exactly its time, so there is no lateness to measure.
"""

from __future__ import annotations

import time
from typing import Protocol

WAKE_LEAD_NS = 400_000  # a sleep of more than this wakes once this much early (see MonotonicClock)


class Clock(Protocol):
    def now_us(self) -> int: ...

    def sleep_until_us(self, wake_us: int) -> None: ...


class FakeClock:
    """A clock that only moves when told to (or when someone sleeps on it)."""

    releases_on_time = False

    def __init__(self, start_us: int = 0):
        self._now_us = start_us

    def now_us(self) -> int:
        return self._now_us

    def advance_us(self, delta_us: int) -> None:
        self._now_us += delta_us

    def sleep_until_us(self, wake_us: int) -> None:
        self._now_us = max(self._now_us, wake_us)


class MonotonicClock:
    """Wall time since construction, scaled by `speedup` (1 = real time)."""

    releases_on_time = False

    def __init__(self, speedup: float = 1.0):
        if speedup <= 0:
            raise ValueError("speedup must be positive")
        self.speedup = speedup
        self._start_ns = time.monotonic_ns()

    def restart(self) -> None:
        """Time 0 is now."""
        self._start_ns = time.monotonic_ns()

    def now_us(self) -> int:
        return int((time.monotonic_ns() - self._start_ns) * self.speedup) // 1000

    def wall_ns_at(self, sim_us: int) -> int:
        """The monotonic_ns at which simulated time `sim_us` falls."""
        return self._start_ns + int(sim_us * 1000 / self.speedup)

    def sleep_until_us(self, wake_us: int) -> None:
        # Two sleeps: the first ends WAKE_LEAD_NS early, the second on time. Waking an idle CPU is
        # what is slow (on the 2-core build VM one sleep overshoots 96 us median, 296 us p99);
        # woken moments before, the second overshoots 61 us median, 93 us p99, for 0.3 % of a core.
        # Spinning instead would cost more CPU than the whole flight stack.
        wake_ns = self.wall_ns_at(wake_us)
        remaining_ns = wake_ns - time.monotonic_ns()
        if remaining_ns > WAKE_LEAD_NS:
            time.sleep((remaining_ns - WAKE_LEAD_NS) * 1e-9)
            remaining_ns = wake_ns - time.monotonic_ns()
        if remaining_ns > 0:
            time.sleep(remaining_ns * 1e-9)


class LockstepClock:
    """Simulated time owned by the plant: `sleep_until_us` runs the plant up to that time.

    `advance` is the plant runner's blocking step-to function; the firmware and the plant thus
    strictly alternate, and a run is deterministic whatever the machine's load.
    """

    releases_on_time = True

    def __init__(self, now_fn, advance_fn):
        self._now_fn = now_fn
        self._advance_fn = advance_fn

    def now_us(self) -> int:
        return self._now_fn()

    def sleep_until_us(self, wake_us: int) -> None:
        if wake_us > self._now_fn():
            self._advance_fn(wake_us)
