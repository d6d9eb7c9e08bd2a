"""Who steps the plant, and when: one runner per timing mode of `firmware_sim.runtime.pacing`.

Every runner has a `clock` for the scheduler, `start()`/`stop()`, a `meter` (the achieved factor)
and `dilations` (how often a stall was too long to repay). The firmware sleeps on the clock until
its next release; what that sleep does is the mode:

- LOCKSTEP, STEPPED and PACED, `LockstepPlant`: the sleep steps the plant to the release time, in the
  firmware's own thread, so firmware and plant strictly alternate and the trajectory depends on
  nothing but the seed and the inputs. Paced, a `WallPacer` then holds simulated time to the wall
  clock x speed-up. The plant has no thread of its own here: with strict alternation a thread
  adds only hand-offs, and measured on the 2-core VM one hand-off per 4 ms cycle (two thread
  switches) cost about a third of a paced vehicle's CPU at 1x, and halved the number of vehicles
  that keep up at 1x (`bench/bench_swarm.py`).
- FREE_RUNNING, `FreeRunningPlantThread`: the plant keeps the wall clock on a thread of its own,
  and the firmware is released by the wall clock, so a late firmware sees a plant that has moved
  on, and its scheduler skips the releases it missed.
"""

from __future__ import annotations

import threading

from firmware_sim.runtime.clock import LockstepClock, MonotonicClock
from firmware_sim.sim.hal import Hal
from firmware_sim.runtime.pacing import FREE_RUNNING, LOCKSTEP, PACED, STEPPED, PaceMeter, WallPacer


def _steps_to(plant, target_us: int) -> int:
    """Whole plant steps from now to the first step boundary at or after `target_us`."""
    step_us = plant.config.step_us
    return max(0, -(-(target_us - plant.time_us) // step_us))


class LockstepPlant:
    """The plant stepped inside the firmware's sleeps: flat out, or held to the wall clock by `pacer`."""

    def __init__(self, hal: Hal, pacer: WallPacer | None = None):
        self.hal = hal
        self.pacer = pacer
        plant = hal.plant
        self.clock = LockstepClock(lambda: plant.time_us, self._advance_to)
        self.meter = PaceMeter(pacer.requested, plant.time_us, pacer.wall_ns) if pacer else PaceMeter(None, plant.time_us)
        self.error: BaseException | None = None  # nothing runs apart from the firmware to fail

    @property
    def dilations(self) -> int:
        return self.pacer.dilations if self.pacer else 0

    def _advance_to(self, target_us: int) -> None:
        plant = self.hal.plant
        self.hal.advance_plant(_steps_to(plant, target_us))
        if self.pacer is not None:
            self.pacer.hold(plant.time_us)
        self.meter.note(plant.time_us)

    def start(self) -> None:
        """Nothing runs on its own."""

    def stop(self) -> None:
        """Nothing to stop."""


class FreeRunningPlantThread:
    """The plant on the wall clock (x speed-up), stepping on its own; the firmware follows the clock.
    A failure in the thread ends it and is kept in `error` (the vehicle checks it and stops)."""

    MAX_BURST_STEPS = 50  # catch-up steps between checks of the stop flag
    dilations = 0         # simulated time follows the wall clock, whatever happens

    def __init__(self, hal: Hal, speedup: float = 1.0):
        self.hal = hal
        self.clock = MonotonicClock(speedup)
        self.meter = PaceMeter(speedup, hal.plant.time_us)
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._guarded, name="plant", daemon=True)

    def start(self) -> None:
        self.clock.restart()  # simulated time starts with the thread, not at construction
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def _guarded(self) -> None:
        try:
            self._run()
        except BaseException as exc:  # kept for whoever asks, never lost silently
            self.error = exc

    def _run(self) -> None:
        hal, plant, clock, meter = self.hal, self.hal.plant, self.clock, self.meter
        step_us = plant.config.step_us
        stop = self._stop
        while not stop.is_set():
            behind = (clock.now_us() - plant.time_us) // step_us
            if behind > 0:
                hal.advance_plant(min(behind, self.MAX_BURST_STEPS))
                meter.note(plant.time_us)
            clock.sleep_until_us(plant.time_us + step_us)


def make_plant_runner(hal: Hal, timing: str, speedup: float = 1.0):
    """The runner of `timing` (see `firmware_sim.runtime.pacing`)."""
    if timing in (LOCKSTEP, STEPPED):  # stepped: the same runner, run only when told
        return LockstepPlant(hal)
    if timing == PACED:
        return LockstepPlant(hal, WallPacer(speedup))
    if timing == FREE_RUNNING:
        return FreeRunningPlantThread(hal, speedup)
    raise ValueError(f"unknown timing {timing!r}")
