"""Outer loop: position PID with gravity feed-forward -> roll/pitch setpoints and w_h (paper eqs. 5-8).

Paper eq. 5 gives desired accelerations from PIDs on the position error. Eqs. 7-8 turn the
horizontal part into roll and pitch about the desired yaw with a small-angle inversion written for
an ENU frame; here the thrust vector f = m (a_des - g) is inverted exactly in NED, which reduces to
the paper's formulas with NED signs for small angles:
    pitch_d ~ -(a_N cos psi + a_E sin psi) / g,   roll_d ~ (-a_N sin psi + a_E cos psi) / g.
The collective is |f|, so the tilt compensation the paper leaves out (docs/paper_errata.md, E7) is built in, and
w_h = sqrt(|f| / (4 k_f)) is eq. 6 with gravity included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from slidequad_fc.frames import GRAVITY_MPS2
from slidequad_fc.messages import AttitudeSetpoint, TrajectorySetpoint, VehicleState
from slidequad_fc.params import ParamDef
from slidequad_fc.pid import Pid

PARAMS = (
    ParamDef("MPC_XY_P", 2.0, 0.0, 20.0, "1/s^2", "Horizontal position gain: m/s^2 per m of error"),
    ParamDef("MPC_XY_I", 0.2, 0.0, 10.0, "1/s^3", "Horizontal position integral gain"),
    ParamDef("MPC_XY_D", 2.4, 0.0, 20.0, "1/s", "Horizontal velocity-error gain"),
    ParamDef("MPC_XY_I_MAX", 1.0, 0.0, 10.0, "m/s^2", "Horizontal integral limit"),
    ParamDef("MPC_Z_P", 4.0, 0.0, 40.0, "1/s^2", "Vertical position gain"),
    ParamDef("MPC_Z_I", 1.0, 0.0, 20.0, "1/s^3", "Vertical position integral gain"),
    ParamDef("MPC_Z_D", 3.5, 0.0, 40.0, "1/s", "Vertical velocity-error gain"),
    ParamDef("MPC_Z_I_MAX", 3.0, 0.0, 10.0, "m/s^2", "Vertical integral limit"),
    ParamDef("MPC_I_ZONE", 0.3, 0.01, 100.0, "m", "Position integrators run only inside this error"),
    ParamDef("MPC_TILTMAX_DEG", 30.0, 1.0, 60.0, "deg", "Largest roll/pitch setpoint"),
    ParamDef("MPC_ACC_Z_MAX", 6.0, 0.5, 9.0, "m/s^2", "Largest vertical acceleration demand (below g)"),
)


@dataclass(frozen=True, slots=True)
class PositionGains:
    xy_p: float
    xy_i: float
    xy_d: float
    xy_i_max_mps2: float
    z_p: float
    z_i: float
    z_d: float
    z_i_max_mps2: float
    integration_zone_m: float
    tilt_max_rad: float
    acc_z_max_mps2: float

    @classmethod
    def from_params(cls, v: dict[str, float]) -> "PositionGains":
        return cls(v["MPC_XY_P"], v["MPC_XY_I"], v["MPC_XY_D"], v["MPC_XY_I_MAX"],
                   v["MPC_Z_P"], v["MPC_Z_I"], v["MPC_Z_D"], v["MPC_Z_I_MAX"], v["MPC_I_ZONE"],
                   math.radians(v["MPC_TILTMAX_DEG"]), v["MPC_ACC_Z_MAX"])


class PositionControl:
    """PID per NED axis -> desired acceleration -> attitude setpoint and collective thrust."""

    def __init__(self, gains: PositionGains, kf: float):
        self.kf = kf
        self.pids = (Pid(0, 0, 0, 0, 0), Pid(0, 0, 0, 0, 0), Pid(0, 0, 0, 0, 0))  # north, east, down
        self.set_gains(gains)

    def set_gains(self, gains: PositionGains) -> None:
        self.gains = g = gains
        self._tan_tilt_max = math.tan(g.tilt_max_rad)
        self._acc_z_max = g.acc_z_max_mps2
        acc_xy_max = GRAVITY_MPS2 * self._tan_tilt_max
        for pid in self.pids[:2]:
            pid.set_gains(g.xy_p, g.xy_i, g.xy_d, g.xy_i_max_mps2, acc_xy_max, g.integration_zone_m)
        self.pids[2].set_gains(g.z_p, g.z_i, g.z_d, g.z_i_max_mps2, g.acc_z_max_mps2, g.integration_zone_m)

    def reset(self) -> None:
        for pid in self.pids:
            pid.reset()

    def update(self, setpoint: TrajectorySetpoint, state: VehicleState, mass_kg: float,
               dt_s: float) -> AttitudeSetpoint:
        sp_n, sp_e, sp_d = setpoint.position_ned_m
        p_n, p_e, p_d = state.position_ned_m
        vsp_n, vsp_e, vsp_d = setpoint.velocity_ned_mps
        v_n, v_e, v_d = state.velocity_ned_mps
        ff_n, ff_e, ff_d = setpoint.acceleration_ned_mps2
        pid_n, pid_e, pid_d = self.pids
        acc = (pid_n.update(sp_n - p_n, vsp_n - v_n, dt_s) + ff_n,
               pid_e.update(sp_e - p_e, vsp_e - v_e, dt_s) + ff_e,
               pid_d.update(sp_d - p_d, vsp_d - v_d, dt_s) + ff_d)
        return self.attitude_from_acceleration(acc, setpoint.yaw_rad, mass_kg, state.timestamp_us)

    def attitude_from_acceleration(self, acc_ned_mps2, yaw_rad: float, mass_kg: float,
                                   timestamp_us: int) -> AttitudeSetpoint:
        """Exact inversion of the thrust vector m (a - g) for roll and pitch about the given yaw."""
        a_n, a_e, a_d = acc_ned_mps2
        # clamps as conditional expressions: min/max calls cost more (same results, NaN included)
        a_z_max = self._acc_z_max
        a_d = a_d if a_d < a_z_max else a_z_max
        a_d = a_d if a_d > -a_z_max else -a_z_max
        # tilt = atan(|a_xy| / (g - a_d)): limit the horizontal demand as a vector, keeping its direction
        acc_xy_max = (GRAVITY_MPS2 - a_d) * self._tan_tilt_max
        norm_xy = math.hypot(a_n, a_e)
        if norm_xy > acc_xy_max:
            a_n, a_e = a_n * acc_xy_max / norm_xy, a_e * acc_xy_max / norm_xy
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        f_x = c * a_n + s * a_e          # specific thrust demand in the yaw-rotated frame
        f_y = -s * a_n + c * a_e
        f_z = a_d - GRAVITY_MPS2         # negative: thrust points up
        f_norm = math.sqrt(f_x * f_x + f_y * f_y + f_z * f_z)
        sin_roll = f_y / f_norm
        sin_roll = sin_roll if sin_roll < 1.0 else 1.0
        roll = math.asin(sin_roll if sin_roll > -1.0 else -1.0)
        pitch = math.atan2(-f_x, -f_z)
        thrust_n = mass_kg * f_norm
        return AttitudeSetpoint(timestamp_us, roll, pitch, yaw_rad, thrust_n,
                                math.sqrt(thrust_n / (4.0 * self.kf)))
