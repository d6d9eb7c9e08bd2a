"""The plant in its own thread, stepped behind the HAL (`firmware_sim.hal`). Two ways to pace it:

- real time / speed-up N: the thread keeps the plant's time caught up with the (scaled) wall
  clock: it steps until it has reached the clock, then sleeps for one step's worth. When it falls
  behind (a slow step, a descheduled thread) it repays the debt by stepping back to back, as
  ArduPilot SITL's `sync_frame_time` does, so the average rate stays exact; the firmware runs on
  the same `MonotonicClock`, and sees truth at most about one step old.
- lockstep: the firmware's clock is the plant's time; when the scheduler sleeps until t, the plant
  thread steps up to t and hands back. Firmware and plant strictly alternate: deterministic.
"""

from __future__ import annotations

import threading

from firmware_sim.clock import LockstepClock, MonotonicClock
from firmware_sim.hal import Hal


class PlantThread:
    """Runs the plant in a thread, paced to a `MonotonicClock` or in lockstep with the firmware."""

    MAX_BURST_STEPS = 50  # catch-up steps between checks of the stop flag

    def __init__(self, hal: Hal, lockstep: bool, speedup: float = 1.0):
        self.hal = hal
        self.lockstep = lockstep
        self.step_us = hal.plant.config.step_us
        self._stop = threading.Event()
        self._target_us = 0
        self._wake = threading.Lock()
        self._done = threading.Lock()
        self._wake.acquire()
        self._done.acquire()
        self.error: BaseException | None = None
        if lockstep:
            self.clock = LockstepClock(lambda: hal.plant.time_us, self._advance_to)
        else:
            self.clock = MonotonicClock(speedup)
        self._thread = threading.Thread(target=self._run, name="plant", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self.lockstep:
            self._release(self._wake)
        self._thread.join(timeout=5.0)

    @staticmethod
    def _release(lock: threading.Lock) -> None:
        try:
            lock.release()
        except RuntimeError:
            pass  # already released

    # -------------------------------------------------------------- lockstep hand-off
    def _advance_to(self, target_us: int) -> None:
        """Firmware side: let the plant run to `target_us`, wait until it has."""
        if not self._thread.is_alive():
            raise RuntimeError("the plant thread is not running") from self.error
        self._target_us = target_us
        self._wake.release()
        self._done.acquire()
        if self.error is not None:
            raise RuntimeError("the plant thread failed") from self.error

    def _run(self) -> None:
        try:
            if self.lockstep:
                self._run_lockstep()
            else:
                self._run_paced()
        except BaseException as exc:  # reported to the firmware thread, never lost
            self.error = exc
            self._release(self._done)

    def _run_lockstep(self) -> None:
        hal, plant = self.hal, self.hal.plant
        while True:
            self._wake.acquire()
            if self._stop.is_set():
                return
            while plant.time_us < self._target_us:
                hal.step_plant()
            self._done.release()

    def _run_paced(self) -> None:
        hal, plant, clock = self.hal, self.hal.plant, self.clock
        step_us = self.step_us
        stop = self._stop
        while not stop.is_set():
            behind = (clock.now_us() - plant.time_us) // step_us
            for _ in range(min(behind, self.MAX_BURST_STEPS)):
                hal.step_plant()
            clock.sleep_until_us(plant.time_us + step_us)
