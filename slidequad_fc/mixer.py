"""Allocation: angular-acceleration demands -> rotor speeds and arm displacements.

Rotor mixer (plus configuration, FRD, thrust along -z; rotors 1/3 clockwise, 2/4 counter-clockwise
seen from above, yaw reaction (-1)^i k_m w_i^2):
    w1 = w_h + d_pitch - d_yaw      w3 = w_h - d_pitch - d_yaw
    w2 = w_h - d_roll  + d_yaw      w4 = w_h + d_roll  + d_yaw
Linearised about w_h, d_roll gives tau_x = 2 k_f w_h (rho_y2 - rho_y4) d_roll = 4 k_f w_h l d_roll
(the spacing 2 l of a rotor pair does not change when its arm slides), likewise pitch, and
tau_z = 8 k_m w_h d_yaw. The torque demand is J alpha with J the full tensor about the current CoG.

Balancing a stuck arm (`balance_arm_offset`, conventional control after an arm servo failed): an
arm held off centre puts the CoG off the rotors' centre, so equal rotor thrusts F = k_f w_h^2 make
a torque tau = F (-sum rho_iy, sum rho_ix, 0), rho_i the rotor lever arms from the measured arm
positions' mass model. The roll and pitch deltas then carry J alpha - tau: the rotors cancel the
offset at once instead of waiting for the attitude integrators (which saturate at MC_I_MAX below
what an arm stuck at full stroke needs).

Arm allocation (derived from tau = sum rho_i x F_i with rho from the current CoG): sliding arm X by dX
moves rotors 1 and 3 by dX but the CoG by only k_x dX (k_x = mass fraction on arm X), so
    tau_y = [(F1 + F3) - k_x T] dX,      tau_x = -[(F2 + F4) - k_y T] dY.
A positive pitch demand (nose up) therefore slides arm X forward; a positive roll demand slides
arm Y to the left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from slidequad_fc.messages import MassProperties


@dataclass(frozen=True, slots=True)
class ActuatorLimits:
    rotor_speed_min_radps: float
    rotor_speed_max_radps: float
    arm_stroke_m: float


class Mixer:
    """Turns the attitude loops' demands into the six actuator commands.

    Runs at 250 Hz: clamps are written as conditional expressions (the min/max builtins cost
    several times more), with the same results, NaN and ties included."""

    def __init__(self, kf: float, km: float, arm_length_m: float, limits: ActuatorLimits):
        self.kf, self.km, self.arm_length_m = kf, km, arm_length_m
        self.limits = limits

    def rotor_speeds(self, hover_speed_radps: float, alpha_radps2: tuple[float, float, float],
                     mass: MassProperties, steer_roll_pitch: bool, balance_arm_offset: bool = False):
        """Rotor speeds [rad/s] and the applied (roll, pitch, yaw) deltas.

        In arm_only mode (`steer_roll_pitch` false) the roll and pitch deltas are exactly zero. When
        the rotors run out of headroom, roll and pitch keep priority over yaw. `balance_arm_offset`:
        the deltas also cancel the torque of the arms' CoG offset (see the module's docstring).
        """
        lim = self.limits
        w_min, w_max = lim.rotor_speed_min_radps, lim.rotor_speed_max_radps
        w_h = w_min if w_min > hover_speed_radps else hover_speed_radps
        w_h = w_max if w_max < w_h else w_h
        jxx, jyy, jzz, jxy, jxz, jyz = mass.inertia_kg_m2
        ar, ap, ay = alpha_radps2
        w_ref = 1.0 if 1.0 > w_h else w_h  # linearisation point; avoids a divide by zero on the ground
        d_yaw = (jxz * ar + jyz * ap + jzz * ay) / (8.0 * self.km * w_ref)
        up, down = w_max - w_h, w_h - w_min
        headroom = down if down < up else up
        if steer_roll_pitch:
            offset_x = offset_y = 0.0
            if balance_arm_offset:
                share = self.kf * w_h * w_h  # each rotor's thrust at w_h
                r1, r2, r3, r4 = mass.rotor_arm_m
                offset_x = -share * (r1[1] + r2[1] + r3[1] + r4[1])
                offset_y = share * (r1[0] + r2[0] + r3[0] + r4[0])
            scale = 4.0 * self.kf * w_ref * self.arm_length_m
            d_roll = _clamp((jxx * ar + jxy * ap + jxz * ay - offset_x) / scale, headroom)
            d_pitch = _clamp((jxy * ar + jyy * ap + jyz * ay - offset_y) / scale, headroom)
        else:
            d_roll = d_pitch = 0.0
        roll_used, pitch_used = abs(d_roll), abs(d_pitch)
        d_yaw = _clamp(d_yaw, headroom - (pitch_used if pitch_used > roll_used else roll_used))
        speeds = (w_h + d_pitch - d_yaw, w_h - d_roll + d_yaw, w_h - d_pitch - d_yaw, w_h + d_roll + d_yaw)
        return speeds, (d_roll, d_pitch, d_yaw)

    def _arm_authority_n(self, mass: MassProperties, rotor_speeds) -> tuple[float, float]:
        """d(tau_y)/d(dX) and -d(tau_x)/d(dY) [N m per m] at the commanded rotor speeds."""
        kf = self.kf
        w1, w2, w3, w4 = rotor_speeds
        f1, f2, f3, f4 = kf * w1 * w1, kf * w2 * w2, kf * w3 * w3, kf * w4 * w4
        total = f1 + f2 + f3 + f4
        kx, ky = mass.arm_mass_fraction
        return (f1 + f3) - kx * total, (f2 + f4) - ky * total

    def arm_acc_limits(self, mass: MassProperties, rotor_speeds) -> tuple[float, float]:
        """Largest roll and pitch acceleration the arms give at full stroke [rad/s^2]."""
        auth_x, auth_y = self._arm_authority_n(mass, rotor_speeds)
        jxx, jyy = mass.inertia_kg_m2[0], mass.inertia_kg_m2[1]
        stroke = self.limits.arm_stroke_m
        return abs(auth_y) * stroke / jxx, abs(auth_x) * stroke / jyy

    def arm_displacements(self, alpha_roll_radps2: float, alpha_pitch_radps2: float,
                          mass: MassProperties, rotor_speeds) -> tuple[float, float]:
        """Arm displacement commands (dX, dY) [m] that give the demanded roll/pitch torque."""
        jxx, jyy, _, jxy, _, _ = mass.inertia_kg_m2
        tau_x = jxx * alpha_roll_radps2 + jxy * alpha_pitch_radps2
        tau_y = jxy * alpha_roll_radps2 + jyy * alpha_pitch_radps2
        auth_x, auth_y = self._arm_authority_n(mass, rotor_speeds)
        stroke = self.limits.arm_stroke_m
        dx = _clamp(tau_y / auth_x, stroke) if auth_x > 1e-6 else 0.0
        dy = _clamp(-tau_x / auth_y, stroke) if auth_y > 1e-6 else 0.0
        return dx, dy


def _clamp(value: float, limit: float) -> float:
    """`value` limited to +-limit (a negative limit counts as zero)."""
    if limit < 0.0:
        limit = 0.0
    return limit if value > limit else -limit if value < -limit else value


def hover_speed_radps(mass_kg: float, kf: float, gravity_mps2: float) -> float:
    """Rotor speed at which four rotors carry the weight (paper eq. 6 with a_z = 0)."""
    return math.sqrt(mass_kg * gravity_mps2 / (4.0 * kf))
