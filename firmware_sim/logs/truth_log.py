"""`truth.csv`: the plant's truth next to the estimator's estimate, a row per tick of a scheduled task.

What the tlog cannot show: the real state of the vehicle. Each row pairs a fresh truth sample from
the HAL with what the firmware's bus holds at that tick (estimate, status, setpoint, actuator
command), so estimator and controller errors can be plotted directly. Floats get 9 significant
digits (0.1 mm at 10 km; the exact `repr` would triple the formatting cost, the bulk of a row's).
Columns: `COLUMNS`, declared here only: the header line names them, and readers (the ground
station's `gcs_scripts.log_plots`) find them by those names. Units and frames in docs/flight_logs.md.
"""

from __future__ import annotations

import math
from pathlib import Path

from firmware_sim.runtime.firmware import BASE_RATE_HZ, Firmware
from firmware_sim.sim.hal import Hal

COLUMNS = (
    "time_us", "armed", "on_ground", "ctrl_mode",
    "true_north_m", "true_east_m", "true_down_m", "est_north_m", "est_east_m", "est_down_m",
    "true_vn_mps", "true_ve_mps", "true_vd_mps", "est_vn_mps", "est_ve_mps", "est_vd_mps",
    "true_roll_rad", "true_pitch_rad", "true_yaw_rad", "est_roll_rad", "est_pitch_rad", "est_yaw_rad",
    "sp_north_m", "sp_east_m", "sp_down_m",
    "rotor1_radps", "rotor2_radps", "rotor3_radps", "rotor4_radps",
    "arm_x_m", "arm_y_m", "arm_x_cmd_m", "arm_y_cmd_m",
)
_ROW = "%d,%d,%d,%d," + ",".join(["%.9g"] * (len(COLUMNS) - 4)) + "\n"
_NAN3 = (math.nan,) * 3
BUFFER_BYTES = 1 << 16
DEFAULT_RATE_HZ = 50
TASK_BUDGET_US = 100
# after the control tasks (0-11), so a row holds its tick's estimate and command; before the MAVLink
# tasks (20, 21), whose bursts of telemetry would otherwise make the row late
TASK_PRIORITY = 12


def check_rate(rate_hz: int) -> int:
    """The rate, if the scheduler can run a task at it (it divides the base tick); else ValueError."""
    if rate_hz <= 0 or BASE_RATE_HZ % rate_hz:
        divisors = ", ".join(str(d) for d in range(1, BASE_RATE_HZ + 1) if BASE_RATE_HZ % d == 0)
        raise ValueError(f"truth log rate {rate_hz} Hz must divide the firmware's {BASE_RATE_HZ} Hz base tick "
                         f"({divisors})")
    return rate_hz


class TruthLog:
    """The scheduled task (`__call__(now_us)`) writing one row per run; `close` flushes the file."""

    def __init__(self, path: Path, firmware: Firmware, hal: Hal):
        self.path = path
        self._hal = hal
        self._bus = firmware.bus
        self._setpoints = firmware.bus.subscribe("trajectory_setpoint")
        self._setpoint = None  # the one the cascade flies to: the latest published while armed
        self._file = open(path, "w", buffering=BUFFER_BYTES, newline="")
        self._file.write(",".join(COLUMNS) + "\n")

    def __call__(self, now_us: int) -> None:
        truth = self._hal.sample_truth()
        bus = self._bus
        status = bus.latest("vehicle_status")
        new_setpoint = self._setpoints.update()
        if not status.armed:
            self._setpoint = None
        elif new_setpoint is not None:
            self._setpoint = new_setpoint
        estimate = bus.latest("vehicle_state")  # None only before the estimator's first tick
        command = bus.latest("actuator_command")
        true = truth.state
        self._file.write(_ROW % (
            now_us, status.armed, truth.on_ground, status.control_mode,
            *true.position_ned_m, *(estimate.position_ned_m if estimate else _NAN3),
            *true.velocity_ned_mps, *(estimate.velocity_ned_mps if estimate else _NAN3),
            true.roll_rad, true.pitch_rad, true.yaw_rad,
            *((estimate.roll_rad, estimate.pitch_rad, estimate.yaw_rad) if estimate else _NAN3),
            *(self._setpoint.position_ned_m if self._setpoint else _NAN3),
            *truth.rotor_speed_radps, *truth.arm.displacement_m,
            *(command.arm_displacement_m if command else _NAN3[:2])))

    def close(self) -> None:
        self._file.close()
