"""The HAL: the board's hardware boundary, where the firmware meets the simulated world.

The firmware reads a consistent truth sample (what the sensor drivers see) and writes the actuator
command; the plant runner steps the plant with the latest command. Both sides go through one lock,
so a plant stepped in another thread is never read half-way through a step.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

from firmware_sim.sim.plant import Plant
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
            now_us, state, force, arm, rotors, on_ground, _ = self.plant.truth()
        return TruthSample(now_us, state, force, arm, rotors, on_ground)

    def imu_reader(self) -> "ImuReader":
        return ImuReader(self)

    def write_actuators(self, command: ActuatorCommand) -> None:
        self._command = command  # a reference swap is atomic; the plant latches it before its next step

    def advance_plant(self, steps: int) -> None:
        """`steps` plant steps under one lock acquisition, with the latest actuator command latched
        before the first: a command written meanwhile by another thread waits for the next call."""
        with self.lock:
            command = self._command
            if command is not None:
                self.plant.set_actuators(command.rotor_speed_radps, command.arm_displacement_m)
                self._command = None
            self.plant.advance(steps)


class ImuReader:
    """An accelerometer's view of the truth: the specific force averaged over the interval since
    this reader's previous sample, so the ground's impulses (touchdown, resting) are in it."""

    def __init__(self, hal: Hal):
        self._hal = hal
        with hal.lock:
            self._last_us, _, self._last_force, _, _, _, self._last_dv = hal.plant.truth()

    def sample(self) -> TruthSample:
        """The sample is stamped with the plant's time: in real time the reader's clock and the
        plant's drift apart by a step or so, and an interval of no plant time repeats the last
        reading (there is nothing new to average) instead of reading the rotors' force alone."""
        hal = self._hal
        with hal.lock:
            now_us, state, force, arm, rotors, on_ground, dv_total = hal.plant.truth()
        interval_s = (now_us - self._last_us) * 1e-6
        if interval_s <= 0.0:
            force = self._last_force
        elif dv_total != self._last_dv:
            before = self._last_dv
            kick = rotate_ned_to_body(*state.q, (dv_total[0] - before[0]) / interval_s,
                                      (dv_total[1] - before[1]) / interval_s, (dv_total[2] - before[2]) / interval_s)
            force = (force[0] + kick[0], force[1] + kick[1], force[2] + kick[2])
        self._last_us, self._last_dv, self._last_force = now_us, dv_total, force
        return TruthSample(now_us, state, force, arm, rotors, on_ground)
