"""The four ways simulated time can relate to the wall clock, and the meter of how fast it went.

- `PACED` (the default): paced lockstep. The plant owns simulated time: the firmware and the plant
  strictly alternate, and after each hand-off the plant waits until the wall clock has caught up
  with simulated time / speed-up. No release is ever late or skipped; a process that cannot keep
  up makes simulated time run slower than asked, and the flight stays the same flight.
- `LOCKSTEP`: the same alternation, flat out (no waiting): tests, benchmarks, studies.
- `STEPPED`: the same alternation, only when told (firmware_sim/stepping): simulated time moves by
  `run_for` / `run_until` and holds in between, and the link's housekeeping runs on simulated time,
  so a test driving it sees every message at a simulated time that does not depend on the machine.
- `FREE_RUNNING`: the plant keeps wall-clock time on its own and the firmware is released by the
  wall clock; a late release is skipped and counted, as on a board whose loop overruns. For timing
  studies only: on a loaded machine the flight changes.

`PaceMeter` measures the achieved factor (simulated seconds per wall second) over one-second wall
windows, so a GCS user can be told when the machine is too slow for the speed asked.
"""

from __future__ import annotations

import math
import time
from typing import Callable

PACED, LOCKSTEP, FREE_RUNNING, STEPPED = "paced", "lockstep", "free-running", "stepped"
TIMINGS = (PACED, LOCKSTEP, FREE_RUNNING, STEPPED)

WINDOW_NS = 1_000_000_000  # the achieved factor is measured over windows of this much wall time
SLOW_FRACTION = 0.9        # below this share of the requested factor, a window counts as slow


class PaceMeter:
    """Achieved factor of simulated time over the wall clock, per one-second wall window.

    `note(sim_us)` is called once per hand-off by whoever advances simulated time; it is two
    comparisons unless a window has closed. `requested` is the speed-up asked for (None: flat out).
    """

    def __init__(self, requested: float | None, sim_us: int = 0, wall_ns=time.monotonic_ns):
        self.requested = requested
        self._wall_ns = wall_ns
        self._window_sim_us = sim_us
        self._window_start_ns = wall_ns()
        self._window_end_ns = self._window_start_ns + WINDOW_NS
        self.factor: float | None = None  # of the last closed window
        self.slow_windows = 0             # consecutive closed windows below SLOW_FRACTION of requested

    def note(self, sim_us: int) -> None:
        now_ns = self._wall_ns()
        if now_ns < self._window_end_ns:
            return
        self.factor = (sim_us - self._window_sim_us) * 1000 / (now_ns - self._window_start_ns)
        slow = self.requested is not None and self.factor < SLOW_FRACTION * self.requested
        self.slow_windows = self.slow_windows + 1 if slow else 0
        self._window_sim_us, self._window_start_ns = sim_us, now_ns
        self._window_end_ns = now_ns + WINDOW_NS


SLOW_WARNING_WINDOWS = 5  # consecutive slow windows (wall seconds) before the user is told


class SlowPaceWarning:
    """Tells the user, once, when simulated time has stayed below 90 % of the speed asked for 5 s,
    and once when it is back: `check()` returns the text to show, or None."""

    def __init__(self, meter: PaceMeter):
        self.meter = meter
        self.warned = False

    def check(self) -> str | None:
        meter = self.meter
        if meter.requested is None or meter.factor is None:
            return None
        if not self.warned and meter.slow_windows >= SLOW_WARNING_WINDOWS:
            self.warned = True
            return f"Sim slow: {meter.factor:.2f}x of {meter.requested:g}x (CPU busy)"
        if self.warned and meter.slow_windows == 0:
            self.warned = False
            return f"Sim pace back: {meter.factor:.2f}x of {meter.requested:g}x"
        return None


class WallPacer:
    """Holds simulated time to the wall clock x speed-up, sleeping as seldom as it can.

    `hold(sim_us)` is called after each step of simulated time. It sleeps only once simulated time
    is a whole quantum ahead of its pace, and then until it is on pace again: a wake-up costs tens
    of microseconds of CPU on a virtual machine, so one every 4 ms cycle would cost more than the
    flight stack. Simulated time thus leads the wall clock by less than a quantum. Falling behind
    (a slow cycle, a descheduled process) is repaid by not sleeping, up to `MAX_DEBT_NS`; beyond
    that the pace is re-anchored (`dilations` counts it) and simulated time has run slower for good.

    The sleep is wall time the flight code does not need, and `idle_work` may spend it: called as
    `idle_work(sim_us, timeout_s)` in place of the sleep, it returns after `timeout_s` of wall time
    (never sooner, or simulated time would run ahead of its pace), at the simulated time `sim_us` of
    the next release, before that release's tasks run. The vehicle answers its ground stations in it,
    so that a request waits for no sleep of the pacer.
    """

    QUANTUM_NS = 20_000_000
    MAX_DEBT_NS = 100_000_000

    def __init__(self, speedup: float, wall_ns=time.monotonic_ns, sleep=time.sleep):
        """`speedup` may be infinite (flat out); `wall_ns` and `sleep` are for tests."""
        if not speedup > 0:
            raise ValueError("speedup must be positive")
        self.requested = speedup if math.isfinite(speedup) else None
        self.dilations = 0
        self.wall_ns, self._sleep = wall_ns, sleep
        self._ns_per_us = 1000 / speedup if math.isfinite(speedup) else 0.0
        self._anchor_ns: int | None = None  # wall time of simulated time `_anchor_sim_us`
        self._anchor_sim_us = 0
        self.idle_work: Callable[[int, float], None] | None = None

    def hold(self, sim_us: int) -> None:
        now_ns = self.wall_ns()
        if self._anchor_ns is None:  # the first step starts the pace: boot time is not owed
            self._anchor_ns, self._anchor_sim_us = now_ns, sim_us
            return
        ahead_ns = self._anchor_ns + int((sim_us - self._anchor_sim_us) * self._ns_per_us) - now_ns
        if ahead_ns >= self.QUANTUM_NS:
            if self.idle_work is None:
                self._sleep(ahead_ns * 1e-9)
            else:
                self.idle_work(sim_us, ahead_ns * 1e-9)
        elif ahead_ns < -self.MAX_DEBT_NS:
            self._anchor_ns, self._anchor_sim_us = now_ns, sim_us
            self.dilations += 1
