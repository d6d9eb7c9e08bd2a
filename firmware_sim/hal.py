"""The HAL: the board's hardware boundary, where the firmware meets the simulated world.

The firmware reads a consistent truth sample (what the sensor drivers see) and writes the actuator
command; the plant runner steps the plant with the latest command. Both sides go through one lock,
so a plant stepped in another thread is never read half-way through a step.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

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

    def advance_plant(self, steps: int) -> None:
        """`steps` plant steps with the latest actuator command, under one lock acquisition."""
        with self.lock:
            command = self._command
            if command is not None:
                self.plant.set_actuators(command.rotor_speed_radps, command.arm_displacement_m)
                self._command = None
            for _ in range(steps):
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
