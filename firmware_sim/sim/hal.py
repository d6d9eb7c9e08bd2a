"""The HAL: the board's hardware boundary, where the firmware meets the simulated world.

The firmware reads a consistent truth sample (what the sensor drivers see) and writes the actuator
command; the plant runner steps the plant with the latest command. Both sides go through one lock,
so a plant stepped in another thread is never read half-way through a step.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

from firmware_sim.sim.plant import Plant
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
        """A consistent snapshot; its specific force is the rotors' alone (an accelerometer's view,
        ground impulses included, is `firmware_sim.sim.imu_truth.ImuReader`)."""
        with self.lock:
            now_us, state, force, arm, rotors, on_ground, _ = self.plant.truth()
        return TruthSample(now_us, state, force, arm, rotors, on_ground)

    def set_faults(self, values: dict[str, float]) -> None:
        """The actuator faults of the SIM_ parameters `values` (`Plant.set_faults`), between two steps."""
        with self.lock:
            self.plant.set_faults(values)

    def set_motors_off(self, off: tuple[bool, bool, bool, bool]) -> None:
        """Stop or release each motor (`Plant.set_motors_off`: an injected failure), between two steps."""
        with self.lock:
            self.plant.set_motors_off(off)

    def set_arms_stuck(self, stuck: tuple[bool, bool]) -> None:
        """Stick or release each arm servo (`Plant.set_arms_stuck`: an injected failure), between two steps."""
        with self.lock:
            self.plant.set_arms_stuck(stuck)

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
