"""The plant runner, and the HAL through which the plant meets the firmware.

The HAL is the board's hardware boundary: the firmware reads a consistent truth sample (what the
sensor drivers see) and writes the actuator command, both under one lock that the plant's
stepping also holds. Two ways to pace the plant:

- real time / speed-up N: the firmware's `PacedClock` steps it whenever the scheduler goes to
  sleep until its next release t: up to t at once (the tick at t finds its truth ready), then it
  sleeps until t on the (scaled) wall clock, then catches up if it woke late. Every step uses the
  latest actuator command, as in lockstep. (A plant thread of its own only added GIL hand-offs and
  a wake-up per millisecond, and the firmware's lateness waited on both.)
- lockstep: the firmware's clock is the plant's time; when the scheduler sleeps until t, the
  plant steps up to t. Firmware and plant strictly alternate: deterministic.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

from firmware_sim.clock import LockstepClock, PacedClock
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
        """One plant step with the latest actuator command (called by the plant runner)."""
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


class PlantRunner:
    """Steps the plant in the firmware's own thread, whenever the scheduler sleeps on `clock`:
    up to each wake time in lockstep, or paced to the (scaled) wall clock by a `PacedClock`."""

    def __init__(self, hal: Hal, lockstep: bool, speedup: float = 1.0):
        self.hal = hal
        self.lockstep = lockstep
        self.step_us = hal.plant.config.step_us
        if lockstep:
            self.clock = LockstepClock(lambda: hal.plant.time_us, self._run_to)
        else:
            self.clock = PacedClock(self._step_to, speedup)

    def _run_to(self, target_us: int) -> None:
        """Lockstep: the plant steps until it has reached `target_us`."""
        hal, plant = self.hal, self.hal.plant
        while plant.time_us < target_us:
            hal.step_plant()

    def _step_to(self, target_us: int) -> None:
        """Paced: the plant steps up to the last whole step before `target_us`, never past it."""
        hal, plant, step_us = self.hal, self.hal.plant, self.step_us
        while plant.time_us + step_us <= target_us:
            hal.step_plant()
