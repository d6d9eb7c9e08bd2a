"""Columnar record of a flight (truth, setpoint, actuator command), sampled by a task, for metrics and plots."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from firmware_sim.sim.hal import TruthSample
from slidequad_fc.messages import ActuatorCommand, TrajectorySetpoint

COLUMNS = (
    "time_s",
    "north_m", "east_m", "down_m",
    "sp_north_m", "sp_east_m", "sp_down_m",
    "roll_rad", "pitch_rad", "yaw_rad",
    "rotor1_radps", "rotor2_radps", "rotor3_radps", "rotor4_radps",
    "arm_x_m", "arm_y_m",
    "delta_roll_radps", "delta_pitch_radps", "delta_yaw_radps",
    "on_ground",
    "arm_cmd_x_m", "arm_cmd_y_m", "arm_vx_mps", "arm_vy_mps",
)


@dataclass
class FlightRecord:
    """Rows of `COLUMNS` appended by `sample`; `array(name)` returns one column."""

    rows: list[tuple[float, ...]] = field(default_factory=list)
    _arrays: dict[str, np.ndarray] | None = None

    def sample(self, truth: TruthSample, setpoint: TrajectorySetpoint, command: ActuatorCommand,
               t0_us: int = 0) -> None:
        """One row; time is counted from `t0_us`."""
        state = truth.state
        self.rows.append(((truth.timestamp_us - t0_us) * 1e-6, *state.position_ned_m, *setpoint.position_ned_m,
                          state.roll_rad, state.pitch_rad, state.yaw_rad, *truth.rotor_speed_radps,
                          *truth.arm.displacement_m, *command.rotor_delta_radps, float(truth.on_ground),
                          *command.arm_displacement_m, *truth.arm.velocity_mps))
        self._arrays = None

    def array(self, name: str) -> np.ndarray:
        if self._arrays is None:
            table = np.array(self.rows, dtype=float).reshape(-1, len(COLUMNS))
            self._arrays = {c: table[:, i] for i, c in enumerate(COLUMNS)}
        return self._arrays[name]

    def positions(self) -> np.ndarray:
        """N x 3 NED positions of the body reference point."""
        return np.column_stack([self.array("north_m"), self.array("east_m"), self.array("down_m")])
