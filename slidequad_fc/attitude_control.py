"""Inner loops: attitude PID for the rotors and PID for the sliding arms (paper eq. 9).

Both act on the Euler-angle error with the derivative taken on the measured body rate. They output
angular-acceleration demands [rad/s^2] rather than raw rotor-speed or stroke numbers: the mixer and
the arm allocation turn those into rotor-speed deltas and arm displacements through the live mass
properties (inertia about the current CoG, the arms' CoG authority), so the loop behaves the same
whatever the shape of the vehicle.

Which channel is active is the control mode: conventional runs the rotor PIDs for roll, pitch and
yaw; arm_only runs the arm PIDs for roll and pitch and the rotor PID for yaw only; combined runs
both, in parallel as the paper does.
"""

from __future__ import annotations

from dataclasses import dataclass

from slidequad_fc.frames import wrap_pi
from slidequad_fc.messages import AttitudeSetpoint, ControlMode
from slidequad_fc.params import ParamDef, ParamKind
from slidequad_fc.pid import Pid

PARAMS = (
    ParamDef("MC_ROLL_P", 100.0, 0.0, 1000.0, "1/s^2", "Roll: rad/s^2 per rad of error (rotors)"),
    ParamDef("MC_ROLL_I", 20.0, 0.0, 1000.0, "1/s^3", "Roll integral gain (rotors)"),
    ParamDef("MC_ROLL_D", 16.0, 0.0, 100.0, "1/s", "Roll: rad/s^2 per rad/s of rate error (rotors)"),
    ParamDef("MC_PITCH_P", 100.0, 0.0, 1000.0, "1/s^2", "Pitch: rad/s^2 per rad of error (rotors)"),
    ParamDef("MC_PITCH_I", 20.0, 0.0, 1000.0, "1/s^3", "Pitch integral gain (rotors)"),
    ParamDef("MC_PITCH_D", 16.0, 0.0, 100.0, "1/s", "Pitch: rad/s^2 per rad/s of rate error (rotors)"),
    ParamDef("MC_YAW_P", 16.0, 0.0, 500.0, "1/s^2", "Yaw: rad/s^2 per rad of error"),
    ParamDef("MC_YAW_I", 2.0, 0.0, 500.0, "1/s^3", "Yaw integral gain"),
    ParamDef("MC_YAW_D", 8.0, 0.0, 100.0, "1/s", "Yaw: rad/s^2 per rad/s of rate error"),
    ParamDef("MC_I_MAX", 10.0, 0.0, 200.0, "rad/s^2", "Attitude integral limit"),
    ParamDef("MC_ACC_MAX", 60.0, 1.0, 1000.0, "rad/s^2", "Largest angular-acceleration demand"),
    ParamDef("ARM_X_P", 25.0, 0.0, 500.0, "1/s^2", "Arm X (pitch): rad/s^2 per rad of pitch error"),
    ParamDef("ARM_X_I", 2.0, 0.0, 500.0, "1/s^3", "Arm X (pitch) integral gain"),
    ParamDef("ARM_X_D", 7.0, 0.0, 100.0, "1/s", "Arm X (pitch): rad/s^2 per rad/s of rate error"),
    ParamDef("ARM_Y_P", 25.0, 0.0, 500.0, "1/s^2", "Arm Y (roll): rad/s^2 per rad of roll error"),
    ParamDef("ARM_Y_I", 2.0, 0.0, 500.0, "1/s^3", "Arm Y (roll) integral gain"),
    ParamDef("ARM_Y_D", 7.0, 0.0, 100.0, "1/s", "Arm Y (roll): rad/s^2 per rad/s of rate error"),
    ParamDef("ARM_I_MAX", 3.0, 0.0, 100.0, "rad/s^2", "Arm loop integral limit"),
    ParamDef("SQ_CTRL_MODE", 2, 0, 2, "enum", "0 conventional, 1 arm_only, 2 combined", kind=ParamKind.INT32),
)


@dataclass(frozen=True, slots=True)
class AxisGains:
    p: float
    i: float
    d: float


@dataclass(frozen=True, slots=True)
class AttitudeGains:
    roll: AxisGains
    pitch: AxisGains
    yaw: AxisGains
    integral_max_radps2: float
    acc_max_radps2: float
    arm_x: AxisGains
    arm_y: AxisGains
    arm_integral_max_radps2: float

    @classmethod
    def from_params(cls, v: dict[str, float]) -> "AttitudeGains":
        def axis(prefix: str) -> AxisGains:
            return AxisGains(v[prefix + "_P"], v[prefix + "_I"], v[prefix + "_D"])
        return cls(axis("MC_ROLL"), axis("MC_PITCH"), axis("MC_YAW"), v["MC_I_MAX"], v["MC_ACC_MAX"],
                   axis("ARM_X"), axis("ARM_Y"), v["ARM_I_MAX"])


def _pid(axis: AxisGains, integral_max: float, output_max: float) -> Pid:
    return Pid(axis.p, axis.i, axis.d, integral_max, output_max)


class AttitudeControl:
    """Euler-angle PIDs -> angular-acceleration demands for the rotor and the arm channels."""

    def __init__(self, gains: AttitudeGains, mode: ControlMode):
        self.gains = gains
        g = gains
        self._roll = _pid(g.roll, g.integral_max_radps2, g.acc_max_radps2)
        self._pitch = _pid(g.pitch, g.integral_max_radps2, g.acc_max_radps2)
        self._yaw = _pid(g.yaw, g.integral_max_radps2, g.acc_max_radps2)
        self._arm_roll = _pid(g.arm_y, g.arm_integral_max_radps2, g.acc_max_radps2)
        self._arm_pitch = _pid(g.arm_x, g.arm_integral_max_radps2, g.acc_max_radps2)
        self.pids = (self._roll, self._pitch, self._yaw, self._arm_roll, self._arm_pitch)
        self._set_mode(mode)

    def set_gains(self, gains: AttitudeGains) -> None:
        self.gains = g = gains
        for pid, axis, imax in ((self._roll, g.roll, g.integral_max_radps2),
                                (self._pitch, g.pitch, g.integral_max_radps2),
                                (self._yaw, g.yaw, g.integral_max_radps2),
                                (self._arm_roll, g.arm_y, g.arm_integral_max_radps2),
                                (self._arm_pitch, g.arm_x, g.arm_integral_max_radps2)):
            pid.set_gains(axis.p, axis.i, axis.d, imax, g.acc_max_radps2)

    def set_mode(self, mode: ControlMode) -> None:
        """Switch channels in flight; a channel that comes on starts with an empty integrator."""
        if mode != self.mode:
            for pid in (self._roll, self._pitch, self._arm_roll, self._arm_pitch):
                pid.reset()
            self._set_mode(mode)

    def _set_mode(self, mode: ControlMode) -> None:
        self.mode = mode
        # which channels steer roll and pitch, as plain bools: read on every 250 Hz cycle
        self.rotors_steer_roll_pitch = mode != ControlMode.ARM_ONLY
        self.arms_steer = mode != ControlMode.CONVENTIONAL

    def reset(self) -> None:
        for pid in self.pids:
            pid.reset()

    def update_rotor(self, setpoint: AttitudeSetpoint, roll_rad: float, pitch_rad: float, yaw_rad: float,
                     rate_frd_radps, dt_s: float) -> tuple[float, float, float]:
        """Angular-acceleration demand (roll, pitch, yaw) for the rotors [rad/s^2].

        Roll and pitch are exactly 0.0 in arm_only mode: the rotors then steer yaw alone.
        """
        p, q, r = rate_frd_radps
        yaw = self._yaw.update(wrap_pi(setpoint.yaw_rad - yaw_rad), -r, dt_s)
        if not self.rotors_steer_roll_pitch:
            return 0.0, 0.0, yaw
        roll = self._roll.update(setpoint.roll_rad - roll_rad, -p, dt_s)
        pitch = self._pitch.update(setpoint.pitch_rad - pitch_rad, -q, dt_s)
        return roll, pitch, yaw

    def update_arm(self, setpoint: AttitudeSetpoint, roll_rad: float, pitch_rad: float,
                   rate_frd_radps, acc_limit_radps2: tuple[float, float], dt_s: float) -> tuple[float, float]:
        """Angular-acceleration demand (roll, pitch) for the arms [rad/s^2]; zero when they are off.

        `acc_limit_radps2` is what full stroke delivers now (from the mixer): the PIDs saturate
        there, so their integrators stop winding up when the arms hit the end stops.
        """
        if not self.arms_steer:
            return 0.0, 0.0
        p, q, _ = rate_frd_radps
        acc_max = self.gains.acc_max_radps2
        roll_limit, pitch_limit = acc_limit_radps2  # each min(acc_max, limit), written out (250 Hz)
        self._arm_roll.output_limit = roll_limit if roll_limit < acc_max else acc_max
        self._arm_pitch.output_limit = pitch_limit if pitch_limit < acc_max else acc_max
        roll = self._arm_roll.update(setpoint.roll_rad - roll_rad, -p, dt_s)
        pitch = self._arm_pitch.update(setpoint.pitch_rad - pitch_rad, -q, dt_s)
        return roll, pitch

