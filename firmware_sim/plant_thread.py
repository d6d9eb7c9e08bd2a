"""The plant in its own thread, and the HAL through which it meets the firmware.

The HAL is the board's hardware boundary: the firmware reads a consistent truth sample (what the
sensor drivers see) and writes the actuator command, both under one lock that the plant thread
also holds while it steps. Three ways to pace the plant:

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
from dataclasses import dataclass

from firmware_sim.clock import LockstepClock, MonotonicClock
from firmware_sim.plant import Plant
from slidequad_fc.frames import rotate_ned_to_body
from slidequad_fc.messages import ActuatorCommand, ArmState, VehicleState


@dataclass(frozen=True, slots=True)
class TruthSample:
    """What the simulated sensors measure from: ground truth at one plant step."""

    timestamp_us: int
    state: VehicleState
    specific_force_frd_mps2: tuple[float, float, float]
    arm: ArmState
    rotor_speed_radps: tuple[float, ...]
    on_ground: bool


class Hal:
    """Thread-safe exchange of truth samples and actuator commands with the plant."""

    def __init__(self, plant: Plant):
        self.plant = plant
        self.lock = threading.Lock()
        self._command: ActuatorCommand | None = None

    def sample_truth(self) -> TruthSample:
        """A consistent snapshot; its specific force is the rotors' alone (see `ImuReader`)."""
        with self.lock:
            p = self.plant
            return TruthSample(p.time_us, p.vehicle_state(), p.specific_force_frd(), p.arm_state(),
                               p.rotor_speeds(), p.on_ground)

    def imu_reader(self) -> "ImuReader":
        return ImuReader(self)

    def write_actuators(self, command: ActuatorCommand) -> None:
        self._command = command  # a reference swap is atomic; the plant latches it before its next step

    def step_plant(self) -> None:
        """One plant step with the latest actuator command (called by the plant thread)."""
        with self.lock:
            command = self._command
            if command is not None:
                self.plant.set_actuators(command.rotor_speed_radps, command.arm_displacement_m)
                self._command = None
            self.plant.step()


class ImuReader:
    """An accelerometer's view of the truth: the specific force averaged over the interval since
    this reader's previous sample, so the ground's impulses (touchdown, resting) are in it."""

    def __init__(self, hal: Hal):
        self._hal = hal
        self._last_us = hal.plant.time_us
        self._last_dv = tuple(hal.plant.contact_dv_total_ned)
        self._last_force = hal.plant.specific_force_frd()

    def sample(self) -> TruthSample:
        """The sample is stamped with the plant's time: in real time the reader's clock and the
        plant's drift apart by a step or so, and an interval of no plant time repeats the last
        reading (there is nothing new to average) instead of reading the rotors' force alone."""
        hal = self._hal
        with hal.lock:
            p = hal.plant
            dv_total = tuple(p.contact_dv_total_ned)
            interval_s = (p.time_us - self._last_us) * 1e-6
            if interval_s <= 0.0:
                force = self._last_force
            else:
                force = p.specific_force_frd()
                if dv_total != self._last_dv:
                    qw, qx, qy, qz = p.state[6:10]
                    mean = [(now - before) / interval_s for now, before in zip(dv_total, self._last_dv)]
                    kick = rotate_ned_to_body(qw, qx, qy, qz, *mean)
                    force = (force[0] + kick[0], force[1] + kick[1], force[2] + kick[2])
            self._last_us, self._last_dv, self._last_force = p.time_us, dv_total, force
            return TruthSample(p.time_us, p.vehicle_state(), force, p.arm_state(), p.rotor_speeds(), p.on_ground)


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
