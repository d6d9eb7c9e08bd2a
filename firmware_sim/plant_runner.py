"""Who steps the plant, and when: one runner per timing mode of `firmware_sim.pacing`.

Every runner has a `clock` for the scheduler, `start()`/`stop()`, and a `meter` (the achieved
factor). The firmware sleeps on the clock until its next release; what that sleep does is the mode:

- `InlinePlant` (LOCKSTEP): the sleep steps the plant to the release time in the caller's thread.
  Firmware and plant strictly alternate, so a separate thread would be pure overhead.
- `PacedPlantThread` (PACED, the default): the sleep hands the step to the plant thread, which
  steps to the release time, then waits until the wall clock reaches that time / speed-up before
  handing back. The alternation is the same as inline, so the trajectory is too, bit for bit.
  Falling behind the wall clock (a slow cycle, a descheduled process) is repaid by not waiting, up
  to `MAX_DEBT_NS`; beyond that the pace is re-anchored and simulated time has simply run slower.
- `FreeRunningPlantThread` (FREE_RUNNING): the thread keeps the plant caught up with the wall
  clock on its own and the firmware runs on the wall clock, so a late firmware sees a plant that
  has moved on, and its scheduler skips the releases it missed.
"""

from __future__ import annotations

import math
import threading
import time

from firmware_sim.clock import LockstepClock, MonotonicClock
from firmware_sim.hal import Hal
from firmware_sim.pacing import FREE_RUNNING, LOCKSTEP, PACED, PaceMeter, WallPacer


def _steps_to(plant, target_us: int) -> int:
    """Whole plant steps from now to the first step boundary at or after `target_us`."""
    step_us = plant.config.step_us
    return max(0, -(-(target_us - plant.time_us) // step_us))


class InlinePlant:
    """Lockstep with the plant stepped in the firmware's own thread, inside its sleeps: flat out,
    or held to the wall clock by `pacer`."""

    def __init__(self, hal: Hal, pacer: WallPacer | None = None):
        self.hal = hal
        self.pacer = pacer
        plant = hal.plant
        self.clock = LockstepClock(lambda: plant.time_us, self._advance_to)
        self.meter = PaceMeter(pacer.speedup if pacer else None, plant.time_us)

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


class _PlantThread:
    """A daemon thread whose failure reaches the firmware instead of vanishing."""

    def __init__(self, hal: Hal):
        self.hal = hal
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._guarded, name="plant", daemon=True)

    def _guarded(self) -> None:
        try:
            self._run()
        except BaseException as exc:  # reported to the firmware thread, never lost
            self.error = exc
            self._failed()

    def _run(self) -> None:
        raise NotImplementedError

    def _failed(self) -> None:
        """Wake whoever waits for the thread."""

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)


class PacedPlantThread(_PlantThread):
    """Paced lockstep: strict alternation with the firmware, each hand-back held to the wall clock."""

    def __init__(self, hal: Hal, speedup: float = 1.0, wall_ns=time.monotonic_ns, sleep=time.sleep):
        """`speedup` may be infinite (flat out, in the thread); `wall_ns` and `sleep` are for tests."""
        super().__init__(hal)
        self.pacer = WallPacer(speedup, wall_ns, sleep)
        plant = hal.plant
        self.clock = LockstepClock(lambda: plant.time_us, self._advance_to)
        self.meter = PaceMeter(speedup if math.isfinite(speedup) else None, plant.time_us, wall_ns)
        self._target_us = 0
        self._wake = threading.Lock()
        self._done = threading.Lock()
        self._wake.acquire()
        self._done.acquire()

    @property
    def dilations(self) -> int:
        """Times the pace was re-anchored: simulated time fell behind for good."""
        return self.pacer.dilations

    def stop(self) -> None:
        self._stop.set()
        _release(self._wake)
        self._thread.join(timeout=5.0)

    def _failed(self) -> None:
        _release(self._done)

    def _advance_to(self, target_us: int) -> None:
        """Firmware side: hand the plant the step to `target_us`; wait until it hands back."""
        if not self._thread.is_alive():
            raise RuntimeError("the plant thread is not running") from self.error
        self._target_us = target_us
        self._wake.release()
        self._done.acquire()
        if self.error is not None:
            raise RuntimeError("the plant thread failed") from self.error

    def _run(self) -> None:
        hal, plant, meter, pacer = self.hal, self.hal.plant, self.meter, self.pacer
        while True:
            self._wake.acquire()
            if self._stop.is_set():
                return
            hal.advance_plant(_steps_to(plant, self._target_us))
            pacer.hold(plant.time_us)
            meter.note(plant.time_us)
            self._done.release()


class FreeRunningPlantThread(_PlantThread):
    """The plant on the wall clock (x speed-up), stepping on its own; the firmware follows the clock."""

    MAX_BURST_STEPS = 50  # catch-up steps between checks of the stop flag

    def __init__(self, hal: Hal, speedup: float = 1.0):
        super().__init__(hal)
        self.clock = MonotonicClock(speedup)
        self.meter = PaceMeter(speedup, hal.plant.time_us)

    def start(self) -> None:
        self.clock.restart()  # simulated time starts with the thread, not at construction
        super().start()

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
    """The runner of `timing` (see `firmware_sim.pacing`)."""
    if timing == LOCKSTEP:
        return InlinePlant(hal)
    if timing == PACED:
        return PacedPlantThread(hal, speedup)
    if timing == FREE_RUNNING:
        return FreeRunningPlantThread(hal, speedup)
    raise ValueError(f"unknown timing {timing!r}")


def _release(lock: threading.Lock) -> None:
    try:
        lock.release()
    except RuntimeError:
        pass  # already released
