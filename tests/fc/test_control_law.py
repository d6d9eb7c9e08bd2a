"""Control-law tests: position control, mixer, arm allocation, attitude modes and the cascade.

Expected numbers are derived independently of the code under test: angle inversions from the
small-angle formulas and the rotation R = Rz(psi) Ry(theta) Rx(phi) written out by hand, rotor
deltas from tau = J alpha and the linearised mixer, arm torques from sum rho_i x F_i with the
rotor lever arms the airframe model reports at the displaced arm position.
"""

import math
import random

import pytest

from firmware_sim.emulator_params import default_store
from slidequad_fc.airframe import Airframe, AirframeGeometry
from slidequad_fc.attitude_control import AttitudeControl, AttitudeGains
from slidequad_fc import cascade_kernel
from slidequad_fc.cascade import Cascade
from slidequad_fc.messages import (ArmState, AttitudeSetpoint, ControlMode, TrajectorySetpoint,
                                   VehicleState)
from slidequad_fc.mixer import ActuatorLimits, Mixer
from slidequad_fc.position_control import PositionControl, PositionGains

G = 9.80665
AIRFRAME = Airframe.from_geometry()
MASS0 = AIRFRAME.mass_properties(0.0, 0.0)
M = MASS0.mass_kg
ARM_L = AirframeGeometry().arm_length_m


def params(**overrides):
    store = default_store()
    for name, value in overrides.items():
        store.set(name, value)
    return store.values()


def position_control(**overrides):
    v = params(**overrides)
    return PositionControl(PositionGains.from_params(v), v["CA_KF"]), v


def mixer(**overrides):
    v = params(**overrides)
    return Mixer(v["CA_KF"], v["CA_KM"], ARM_L,
                 ActuatorLimits(v["CA_W_MIN"], v["CA_W_MAX"], v["CA_ARM_STROKE"])), v


def state(position=(0.0, 0.0, -1.0), velocity=(0.0, 0.0, 0.0), roll=0.0, pitch=0.0, yaw=0.0,
          rate=(0.0, 0.0, 0.0), t_us=0):
    return VehicleState(t_us, tuple(position), tuple(velocity), (1.0, 0.0, 0.0, 0.0), tuple(rate),
                        roll, pitch, yaw)


def thrust_direction_ned(roll, pitch, yaw):
    """Body z axis in NED, R e3 with R = Rz Ry Rx, written out by hand."""
    cf, sf = math.cos(roll), math.sin(roll)
    ct, st = math.cos(pitch), math.sin(pitch)
    cp, sp = math.cos(yaw), math.sin(yaw)
    return (cp * st * cf + sp * sf, sp * st * cf - cp * sf, ct * cf)


def small_angle(a_n, a_e, yaw):
    pitch = -(a_n * math.cos(yaw) + a_e * math.sin(yaw)) / G
    roll = (-a_n * math.sin(yaw) + a_e * math.cos(yaw)) / G
    return roll, pitch


def hover_speed(v):
    return math.sqrt(M * G / (4.0 * v["CA_KF"]))


# ============================================================ position control


def test_zero_error_gives_level_hover_setpoint():
    # GIVEN the vehicle exactly on its setpoint, at rest, no feed-forward
    pc, v = position_control()
    sp = TrajectorySetpoint(0, (1.0, 2.0, -1.5))
    # WHEN the position loop runs
    att = pc.update(sp, state(position=(1.0, 2.0, -1.5)), M, 0.01)
    # THEN the attitude is level, thrust carries the weight, w_h = sqrt(m g / (4 kf))
    assert att.roll_rad == 0.0 and att.pitch_rad == 0.0 and att.yaw_rad == 0.0
    assert att.thrust_n == pytest.approx(M * G, rel=1e-12)
    assert att.hover_speed_radps == pytest.approx(math.sqrt(M * G / (4 * 2.2e-4)), rel=1e-12)
    assert att.hover_speed_radps == pytest.approx(131.85, abs=0.01)  # 1.56 kg, kf 2.2e-4


def test_north_error_pitches_nose_down():
    # GIVEN a setpoint 0.05 m north of the vehicle, yaw 0
    pc, v = position_control()
    sp = TrajectorySetpoint(0, (0.05, 0.0, -1.0))
    # WHEN the position loop runs once (integrator still empty, so a_N = MPC_XY_P * 0.05)
    att = pc.update(sp, state(), M, 0.01)
    # THEN pitch is negative (nose down in FRD) by about a_N / g, roll is zero
    a_n = v["MPC_XY_P"] * 0.05
    assert att.pitch_rad < 0.0
    assert att.pitch_rad == pytest.approx(-a_n / G, rel=0.01)
    assert att.roll_rad == pytest.approx(0.0, abs=1e-12)


def test_east_error_rolls_right():
    # GIVEN a setpoint 0.05 m east of the vehicle, yaw 0
    pc, v = position_control()
    sp = TrajectorySetpoint(0, (0.0, 0.05, -1.0))
    # WHEN the position loop runs once
    att = pc.update(sp, state(), M, 0.01)
    # THEN roll is positive (right side down) by about a_E / g, pitch is zero
    a_e = v["MPC_XY_P"] * 0.05
    assert att.roll_rad > 0.0
    assert att.roll_rad == pytest.approx(a_e / G, rel=0.01)
    assert att.pitch_rad == pytest.approx(0.0, abs=1e-12)


def test_north_error_with_yaw_90_gives_negative_roll():
    # GIVEN yaw = 90 deg (nose east, right side pointing south) and a setpoint 0.05 m north
    pc, v = position_control()
    yaw = math.pi / 2
    sp = TrajectorySetpoint(0, (0.05, 0.0, -1.0), yaw_rad=yaw)
    # WHEN the position loop runs once
    att = pc.update(sp, state(yaw=yaw), M, 0.01)
    # THEN roll_d ~ (-a_N sin psi + a_E cos psi)/g = -a_N/g < 0 (left side down, tilt north),
    #      pitch_d ~ -(a_N cos psi + a_E sin psi)/g = 0
    a_n = v["MPC_XY_P"] * 0.05
    assert att.roll_rad < 0.0
    assert att.roll_rad == pytest.approx(-a_n / G, rel=0.01)
    assert att.pitch_rad == pytest.approx(0.0, abs=1e-9)
    assert att.yaw_rad == yaw


def test_up_demand_raises_thrust():
    # GIVEN a setpoint 0.5 m above the vehicle (negative down error)
    pc, v = position_control()
    sp = TrajectorySetpoint(0, (0.0, 0.0, -1.5))
    # WHEN the position loop runs once: a_D = MPC_Z_P * (-0.5) = -2 m/s^2 (inside MPC_ACC_Z_MAX)
    att = pc.update(sp, state(position=(0.0, 0.0, -1.0)), M, 0.01)
    # THEN thrust = m (g - a_D) = m (g + 2), level, and w_h follows the thrust
    a_d = v["MPC_Z_P"] * -0.5
    assert att.thrust_n == pytest.approx(M * (G - a_d), rel=1e-12)
    assert att.thrust_n > M * G
    assert att.hover_speed_radps == pytest.approx(math.sqrt(M * (G - a_d) / (4 * v["CA_KF"])), rel=1e-12)
    assert att.roll_rad == 0.0 and att.pitch_rad == 0.0


@pytest.mark.parametrize("a_n, a_e", [(20.0, 0.0), (0.0, -20.0), (15.0, 20.0), (-7.0, 3.0)])
def test_tilt_limit_caps_tilt_and_keeps_direction(a_n, a_e):
    # GIVEN a horizontal demand far beyond g tan(MPC_TILTMAX_DEG), level vertical demand, yaw 0.3
    pc, v = position_control()
    tilt_max = math.radians(v["MPC_TILTMAX_DEG"])
    yaw = 0.3
    # WHEN it is inverted to an attitude setpoint
    att = pc.attitude_from_acceleration((a_n, a_e, 0.0), yaw, M, 0)
    # THEN the total tilt (angle of the thrust axis from vertical) is exactly the limit
    zn, ze, zd = thrust_direction_ned(att.roll_rad, att.pitch_rad, att.yaw_rad)
    assert math.acos(zd) == pytest.approx(tilt_max, rel=1e-9)
    assert abs(att.roll_rad) <= tilt_max + 1e-12 and abs(att.pitch_rad) <= tilt_max + 1e-12
    # AND the horizontal thrust (along -R e3) points along the demanded direction
    hn, he = -zn, -ze
    assert math.atan2(he, hn) == pytest.approx(math.atan2(a_e, a_n), abs=1e-9)
    # AND the thrust is the weight over cos(tilt)
    assert att.thrust_n == pytest.approx(M * G / math.cos(tilt_max), rel=1e-9)


def test_tilt_limit_holds_while_accelerating_down():
    # GIVEN the vehicle 2 m above and 5 m south of its setpoint (descending step plus horizontal step)
    pc, v = position_control()
    tilt_max = math.radians(v["MPC_TILTMAX_DEG"])
    sp = TrajectorySetpoint(0, (5.0, 0.0, -1.0))
    # WHEN the position loop runs: a_N saturates, a_D = min(MPC_Z_P * 2, MPC_ACC_Z_MAX) = +6 m/s^2
    att = pc.update(sp, state(position=(0.0, 0.0, -3.0)), M, 0.01)
    # THEN the pitch setpoint still respects MPC_TILTMAX_DEG ("Largest roll/pitch setpoint")
    assert abs(att.pitch_rad) <= tilt_max + 1e-9


@pytest.mark.parametrize("a_n, a_e, a_d, yaw", [(0.1, 0.0, 0.0, 0.0), (0.0, -0.08, 0.0, 0.0),
                                                (0.1, -0.05, 0.0, math.radians(30)),
                                                (-0.06, 0.09, 0.0, math.radians(-135))])
def test_exact_inversion_matches_small_angle_formulas(a_n, a_e, a_d, yaw):
    # GIVEN a small acceleration demand
    pc, _ = position_control()
    # WHEN it is inverted
    att = pc.attitude_from_acceleration((a_n, a_e, a_d), yaw, M, 0)
    # THEN roll and pitch match the paper's small-angle formulas (NED signs) within 1 %
    roll_ref, pitch_ref = small_angle(a_n, a_e, yaw)
    for got, ref in ((att.roll_rad, roll_ref), (att.pitch_rad, pitch_ref)):
        if ref == 0.0:
            assert got == pytest.approx(0.0, abs=1e-12)
        else:
            assert got == pytest.approx(ref, rel=0.01)
    # AND the attitude reproduces the demand exactly: -T/m R e3 + g e3 = a
    zn, ze, zd = thrust_direction_ned(att.roll_rad, att.pitch_rad, att.yaw_rad)
    t = att.thrust_n / M
    assert (-t * zn, -t * ze, -t * zd + G) == pytest.approx((a_n, a_e, a_d), abs=1e-9)


# ============================================================ rotor mixer


def test_mixer_zero_demand_gives_hover_speed_on_all_rotors():
    # GIVEN the mixer and w_h = hover speed
    mix, v = mixer()
    w_h = hover_speed(v)
    # WHEN there is no angular-acceleration demand
    speeds, deltas = mix.rotor_speeds(w_h, (0.0, 0.0, 0.0), MASS0, True)
    # THEN every rotor runs at w_h and every delta is zero
    assert speeds == pytest.approx((w_h,) * 4, abs=1e-12)
    assert deltas == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def _torque_from_speeds(mass, speeds, kf, km):
    """tau = sum rho_i x (0, 0, -kf w_i^2) + yaw reaction (-1)^i km w_i^2, by hand."""
    forces = [kf * w * w for w in speeds]
    tau_x = -sum(r[1] * f for r, f in zip(mass.rotor_arm_m, forces))
    tau_y = sum(r[0] * f for r, f in zip(mass.rotor_arm_m, forces))
    tau_z = km * (-speeds[0] ** 2 + speeds[1] ** 2 - speeds[2] ** 2 + speeds[3] ** 2)
    return tau_x, tau_y, tau_z


def test_mixer_positive_roll_raises_rotor_4_lowers_rotor_2():
    # GIVEN a roll acceleration demand of 10 rad/s^2 at hover, arms centred
    mix, v = mixer()
    w_h = hover_speed(v)
    alpha = 10.0
    # WHEN it is mixed
    speeds, deltas = mix.rotor_speeds(w_h, (alpha, 0.0, 0.0), MASS0, True)
    # THEN rotor 4 (left) rises and rotor 2 (right) drops by tau/(4 kf w_h l), tau = Jxx alpha
    delta = MASS0.inertia_kg_m2[0] * alpha / (4.0 * v["CA_KF"] * w_h * ARM_L)
    assert delta == pytest.approx(0.0189598 * 10 / (4 * 2.2e-4 * 131.85 * 0.25), rel=1e-4)
    assert speeds[3] - w_h == pytest.approx(delta, rel=1e-9)
    assert w_h - speeds[1] == pytest.approx(delta, rel=1e-9)
    assert speeds[0] == pytest.approx(w_h, abs=1e-9) and speeds[2] == pytest.approx(w_h, abs=1e-9)
    # AND the real (nonlinear) torque of those speeds is J alpha to within linearisation error
    tau = _torque_from_speeds(MASS0, speeds, v["CA_KF"], v["CA_KM"])
    assert tau[0] == pytest.approx(MASS0.inertia_kg_m2[0] * alpha, rel=0.01)
    assert tau[1] == pytest.approx(0.0, abs=1e-9)


def test_mixer_positive_pitch_raises_rotor_1():
    # GIVEN a pitch acceleration demand of 8 rad/s^2
    mix, v = mixer()
    w_h = hover_speed(v)
    alpha = 8.0
    # WHEN it is mixed
    speeds, _ = mix.rotor_speeds(w_h, (0.0, alpha, 0.0), MASS0, True)
    # THEN rotor 1 (front) rises and rotor 3 (back) drops by Jyy alpha / (4 kf w_h l)
    delta = MASS0.inertia_kg_m2[1] * alpha / (4.0 * v["CA_KF"] * w_h * ARM_L)
    assert speeds[0] - w_h == pytest.approx(delta, rel=1e-9)
    assert w_h - speeds[2] == pytest.approx(delta, rel=1e-9)
    assert speeds[1] == pytest.approx(w_h, abs=1e-9) and speeds[3] == pytest.approx(w_h, abs=1e-9)
    tau = _torque_from_speeds(MASS0, speeds, v["CA_KF"], v["CA_KM"])
    assert tau[1] == pytest.approx(MASS0.inertia_kg_m2[1] * alpha, rel=0.01)


def test_mixer_positive_yaw_raises_rotors_2_and_4():
    # GIVEN a yaw acceleration demand of 3 rad/s^2
    mix, v = mixer()
    w_h = hover_speed(v)
    alpha = 3.0
    # WHEN it is mixed
    speeds, deltas = mix.rotor_speeds(w_h, (0.0, 0.0, alpha), MASS0, True)
    # THEN rotors 2, 4 (counter-clockwise) rise and 1, 3 drop by tau_z / (8 km w_h)
    delta = MASS0.inertia_kg_m2[2] * alpha / (8.0 * v["CA_KM"] * w_h)
    assert speeds[1] - w_h == pytest.approx(delta, rel=1e-9)
    assert speeds[3] - w_h == pytest.approx(delta, rel=1e-9)
    assert w_h - speeds[0] == pytest.approx(delta, rel=1e-9)
    assert w_h - speeds[2] == pytest.approx(delta, rel=1e-9)
    tau = _torque_from_speeds(MASS0, speeds, v["CA_KF"], v["CA_KM"])
    assert tau[2] == pytest.approx(MASS0.inertia_kg_m2[2] * alpha, rel=0.01)
    assert tau[0] == pytest.approx(0.0, abs=1e-9) and tau[1] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("alpha", [(25.0, -40.0, 5.0), (-60.0, 60.0, -2.0), (1e-3, 0.0, 0.0)])
def test_mixer_arm_only_roll_pitch_deltas_exactly_zero(alpha):
    # GIVEN displaced arms (products of inertia non-zero) and non-zero demands on all axes
    mass = AIRFRAME.mass_properties(0.04, 0.03)
    jxy, jxz, jyz = mass.inertia_kg_m2[3:]
    assert jxy != 0.0 and jxz != 0.0 and jyz != 0.0
    mix, v = mixer()
    w_h = hover_speed(v)
    # WHEN mixed with steer_roll_pitch False (arm_only)
    speeds, (d_roll, d_pitch, d_yaw) = mix.rotor_speeds(w_h, alpha, mass, False)
    # THEN the roll and pitch deltas are exactly 0.0, rotors 1/3 and 2/4 are exactly equal
    assert d_roll == 0.0 and d_pitch == 0.0
    assert speeds[0] == speeds[2] and speeds[1] == speeds[3]
    # AND yaw still acts with the full-tensor torque (Jxz ar + Jyz ap + Jzz ay) / (8 km w_h)
    expected_yaw = (jxz * alpha[0] + jyz * alpha[1] + mass.inertia_kg_m2[2] * alpha[2]) / (8 * v["CA_KM"] * w_h)
    assert d_yaw == pytest.approx(expected_yaw, rel=1e-9, abs=1e-15)


def test_mixer_saturation_keeps_rotors_in_range_and_gives_roll_pitch_priority():
    # GIVEN the default limits and w_h = hover: headroom = min(w_max - w_h, w_h - w_min)
    mix, v = mixer()
    w_min, w_max = v["CA_W_MIN"], v["CA_W_MAX"]
    w_h = hover_speed(v)
    headroom = min(w_max - w_h, w_h - w_min)
    # WHEN a huge roll demand is combined with a huge yaw demand
    speeds, (d_roll, d_pitch, d_yaw) = mix.rotor_speeds(w_h, (1e4, 0.0, 1e4), MASS0, True)
    # THEN every rotor stays in [CA_W_MIN, CA_W_MAX], roll takes all the headroom, yaw none
    assert all(w_min - 1e-9 <= w <= w_max + 1e-9 for w in speeds)
    assert d_roll == pytest.approx(headroom, rel=1e-12)
    assert d_yaw == pytest.approx(0.0, abs=1e-12)
    assert min(speeds) == pytest.approx(w_min, abs=1e-9)  # rotor 2 on its floor


def test_mixer_partial_saturation_roll_pitch_unchanged_yaw_trimmed():
    # GIVEN a pitch demand using 40 % of the headroom and a yaw demand far beyond what is left
    mix, v = mixer()
    w_min, w_max = v["CA_W_MIN"], v["CA_W_MAX"]
    w_h = hover_speed(v)
    headroom = min(w_max - w_h, w_h - w_min)
    scale = 4.0 * v["CA_KF"] * w_h * ARM_L
    alpha_pitch = 0.4 * headroom * scale / MASS0.inertia_kg_m2[1]
    # WHEN mixed
    speeds, (d_roll, d_pitch, d_yaw) = mix.rotor_speeds(w_h, (0.0, alpha_pitch, -1e4), MASS0, True)
    # THEN pitch gets exactly what it asked for and yaw only the remaining 60 % (sign kept)
    assert d_pitch == pytest.approx(0.4 * headroom, rel=1e-9)
    assert d_yaw == pytest.approx(-0.6 * headroom, rel=1e-9)
    assert all(w_min - 1e-9 <= w <= w_max + 1e-9 for w in speeds)
    assert max(speeds) == pytest.approx(w_h + headroom, rel=1e-9)  # rotor 1: w_h + d_pitch - d_yaw


@pytest.mark.parametrize("w_h", [500.0, 5.0])
def test_mixer_out_of_range_collective_stays_in_limits(w_h):
    # GIVEN a collective above CA_W_MAX or below CA_W_MIN and a large demand on every axis
    mix, v = mixer()
    # WHEN mixed
    speeds, _ = mix.rotor_speeds(w_h, (50.0, -50.0, 50.0), MASS0, True)
    # THEN no rotor leaves [CA_W_MIN, CA_W_MAX]
    assert all(v["CA_W_MIN"] - 1e-9 <= w <= v["CA_W_MAX"] + 1e-9 for w in speeds)


# ============================================================ arm allocation


def _kf_forces(speeds, kf):
    return [kf * w * w for w in speeds]


def test_arm_allocation_signs():
    # GIVEN hover rotor speeds and centred arms
    mix, v = mixer()
    speeds = (hover_speed(v),) * 4
    # WHEN a positive pitch demand, then a positive roll demand, is allocated to the arms
    dx, dy_p = mix.arm_displacements(0.0, 5.0, MASS0, speeds)
    dx_r, dy = mix.arm_displacements(5.0, 0.0, MASS0, speeds)
    # THEN pitch slides arm X forward (dX > 0) and roll slides arm Y left (dY < 0)
    assert dx > 0.0 and dy_p == pytest.approx(0.0, abs=1e-15)
    assert dy < 0.0 and dx_r == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("alpha_pitch", [5.0, -12.0])
def test_arm_dx_produces_demanded_pitch_torque_equal_thrusts(alpha_pitch):
    # GIVEN equal rotor thrusts at hover
    mix, v = mixer()
    kf = v["CA_KF"]
    speeds = (hover_speed(v),) * 4
    # WHEN a pitch demand is allocated
    dx, _ = mix.arm_displacements(0.0, alpha_pitch, MASS0, speeds)
    assert abs(dx) < v["CA_ARM_STROKE"]
    # THEN with the arm at dX the lever arms about the shifted CoG give tau_y = Jyy alpha
    mass_at = AIRFRAME.mass_properties(dx, 0.0)
    tau_y = sum(r[0] * f for r, f in zip(mass_at.rotor_arm_m, _kf_forces(speeds, kf)))
    assert tau_y == pytest.approx(MASS0.inertia_kg_m2[1] * alpha_pitch, rel=0.02)
    # AND the arm's CoG shift is accounted for (the naive (F1+F3) dX would be 38 % too large)
    naive = (kf * speeds[0] ** 2 * 2) * dx
    assert abs(naive / tau_y - 1.0) > 0.3


def test_arm_dy_produces_demanded_roll_torque_equal_thrusts():
    # GIVEN equal rotor thrusts at hover
    mix, v = mixer()
    speeds = (hover_speed(v),) * 4
    alpha_roll = 7.0
    # WHEN a roll demand is allocated
    _, dy = mix.arm_displacements(alpha_roll, 0.0, MASS0, speeds)
    # THEN tau_x = -sum rho_y F at the displaced arm equals Jxx alpha
    mass_at = AIRFRAME.mass_properties(0.0, dy)
    tau_x = -sum(r[1] * f for r, f in zip(mass_at.rotor_arm_m, _kf_forces(speeds, v["CA_KF"])))
    assert tau_x == pytest.approx(MASS0.inertia_kg_m2[0] * alpha_roll, rel=0.02)


def test_arm_dx_torque_increment_with_unequal_thrusts():
    # GIVEN unequal rotor speeds (the rotors are also steering)
    mix, v = mixer()
    kf = v["CA_KF"]
    speeds = (140.0, 125.0, 120.0, 135.0)
    alpha_pitch = 6.0
    # WHEN a pitch demand is allocated to arm X
    dx, _ = mix.arm_displacements(0.0, alpha_pitch, MASS0, speeds)
    # THEN the torque the arm adds (tau_y at dX minus tau_y at 0) is Jyy alpha
    forces = _kf_forces(speeds, kf)
    tau_at = sum(r[0] * f for r, f in zip(AIRFRAME.mass_properties(dx, 0.0).rotor_arm_m, forces))
    tau_0 = sum(r[0] * f for r, f in zip(MASS0.rotor_arm_m, forces))
    assert tau_at - tau_0 == pytest.approx(MASS0.inertia_kg_m2[1] * alpha_pitch, rel=0.02)


def test_arm_displacement_clamped_to_stroke():
    # GIVEN hover speeds and a demand that would need far more than the stroke
    mix, v = mixer()
    speeds = (hover_speed(v),) * 4
    stroke = v["CA_ARM_STROKE"]
    # WHEN allocated
    dx, dy = mix.arm_displacements(500.0, 500.0, MASS0, speeds)
    dx_n, dy_n = mix.arm_displacements(-500.0, -500.0, MASS0, speeds)
    # THEN the commands sit exactly on +-CA_ARM_STROKE with the right signs
    assert (dx, dy) == (stroke, -stroke)
    assert (dx_n, dy_n) == (-stroke, stroke)


def test_arm_acc_limits_equal_acceleration_at_full_stroke():
    # GIVEN hover speeds and centred arms
    mix, v = mixer()
    kf = v["CA_KF"]
    speeds = (hover_speed(v),) * 4
    stroke = v["CA_ARM_STROKE"]
    forces = _kf_forces(speeds, kf)
    # WHEN the arm acceleration limits are asked for
    lim_roll, lim_pitch = mix.arm_acc_limits(MASS0, speeds)
    # THEN they are the torques of a full-stroke arm over the inertia, from the lever arms
    tau_y = sum(r[0] * f for r, f in zip(AIRFRAME.mass_properties(stroke, 0.0).rotor_arm_m, forces))
    tau_x = -sum(r[1] * f for r, f in zip(AIRFRAME.mass_properties(0.0, -stroke).rotor_arm_m, forces))
    assert lim_pitch == pytest.approx(tau_y / MASS0.inertia_kg_m2[1], rel=1e-6)
    assert lim_roll == pytest.approx(tau_x / MASS0.inertia_kg_m2[0], rel=1e-6)
    # AND demanding exactly that acceleration asks for the full stroke
    dx, dy = mix.arm_displacements(lim_roll, lim_pitch, MASS0, speeds)
    assert dx == pytest.approx(stroke, rel=1e-9) and dy == pytest.approx(-stroke, rel=1e-9)


# ============================================================ attitude control modes


def attitude_control(mode):
    return AttitudeControl(AttitudeGains.from_params(params()), mode), params()


SP = AttitudeSetpoint(0, 0.1, -0.05, 0.2, M * G, 131.85)


@pytest.mark.parametrize("seed", range(5))
def test_arm_only_update_rotor_returns_zero_roll_pitch(seed):
    # GIVEN arm_only mode and random attitude errors and rates
    ac, v = attitude_control(ControlMode.ARM_ONLY)
    rng = random.Random(seed)
    sp = AttitudeSetpoint(0, rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 0.2, M * G, 131.85)
    yaw_err, r = 0.05, -0.1
    # WHEN the rotor loop runs
    roll, pitch, yaw = ac.update_rotor(sp, rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 0.2 - yaw_err,
                                       (rng.uniform(-3, 3), rng.uniform(-3, 3), r), 0.002)
    # THEN roll and pitch are exactly 0.0 and yaw is the yaw PID: P e + D (-r) (empty integrator)
    assert roll == 0.0 and pitch == 0.0
    assert yaw == pytest.approx(v["MC_YAW_P"] * yaw_err + v["MC_YAW_D"] * -r, rel=1e-9)


def test_conventional_update_arm_returns_zero():
    # GIVEN conventional mode and large attitude errors
    ac, _ = attitude_control(ControlMode.CONVENTIONAL)
    # WHEN the arm loop runs repeatedly
    outs = [ac.update_arm(SP, -0.3, 0.4, (1.0, -2.0, 0.5), (20.0, 20.0), 0.004) for _ in range(10)]
    # THEN it asks the arms for nothing, exactly
    assert all(out == (0.0, 0.0) for out in outs)


def test_combined_mode_drives_both_channels_with_the_right_signs():
    # GIVEN combined mode, roll setpoint above the measured roll, pitch setpoint below
    ac, v = attitude_control(ControlMode.COMBINED)
    # WHEN both loops run once with zero rates
    roll, pitch, _ = ac.update_rotor(SP, 0.0, 0.0, 0.2, (0.0, 0.0, 0.0), 0.002)
    arm_roll, arm_pitch = ac.update_arm(SP, 0.0, 0.0, (0.0, 0.0, 0.0), (100.0, 100.0), 0.004)
    # THEN each channel outputs its P gain times the error
    assert roll == pytest.approx(v["MC_ROLL_P"] * 0.1, rel=1e-9)
    assert pitch == pytest.approx(v["MC_PITCH_P"] * -0.05, rel=1e-9)
    assert arm_roll == pytest.approx(v["ARM_Y_P"] * 0.1, rel=1e-9)
    assert arm_pitch == pytest.approx(v["ARM_X_P"] * -0.05, rel=1e-9)


def test_arm_demand_saturates_at_the_supplied_acc_limit():
    # GIVEN arm_only mode and a large roll/pitch error
    ac, _ = attitude_control(ControlMode.ARM_ONLY)
    # WHEN the arm loop runs with full-stroke limits of 4 (roll) and 3 (pitch) rad/s^2
    arm_roll, arm_pitch = ac.update_arm(AttitudeSetpoint(0, 0.5, -0.5, 0.0, M * G, 131.85),
                                        0.0, 0.0, (0.0, 0.0, 0.0), (4.0, 3.0), 0.004)
    # THEN the demands are clipped to those limits
    assert (arm_roll, arm_pitch) == (4.0, -3.0)


def _wind_up(ac, steps=200):
    for _ in range(steps):
        ac.update_rotor(SP, 0.0, 0.0, 0.15, (0.0, 0.0, 0.0), 0.002)
        ac.update_arm(SP, 0.0, 0.0, (0.0, 0.0, 0.0), (100.0, 100.0), 0.004)


def test_set_mode_resets_roll_pitch_integrators_but_not_yaw():
    # GIVEN combined mode with integrators wound up by a constant error (0.4 s)
    ac, v = attitude_control(ControlMode.COMBINED)
    _wind_up(ac)
    roll_before, pitch_before, yaw_before = ac.update_rotor(SP, 0.0, 0.0, 0.15, (0.0, 0.0, 0.0), 0.002)
    assert roll_before > v["MC_ROLL_P"] * 0.1 + 0.5   # the integral contributes
    # WHEN the mode is switched to conventional
    ac.set_mode(ControlMode.CONVENTIONAL)
    roll, pitch, yaw = ac.update_rotor(SP, 0.0, 0.0, 0.15, (0.0, 0.0, 0.0), 0.002)
    # THEN roll and pitch start again from the P term only; yaw keeps its integral
    assert roll == pytest.approx(v["MC_ROLL_P"] * 0.1, rel=1e-9)
    assert pitch == pytest.approx(v["MC_PITCH_P"] * -0.05, rel=1e-9)
    assert yaw == pytest.approx(yaw_before + v["MC_YAW_I"] * 0.05 * 0.002, rel=1e-9)
    # AND switching on the arms (arm_only) starts them from an empty integrator too
    ac2, _ = attitude_control(ControlMode.COMBINED)
    _wind_up(ac2)
    ac2.set_mode(ControlMode.ARM_ONLY)
    arm_roll, arm_pitch = ac2.update_arm(SP, 0.0, 0.0, (0.0, 0.0, 0.0), (100.0, 100.0), 0.004)
    assert arm_roll == pytest.approx(v["ARM_Y_P"] * 0.1, rel=1e-9)
    assert arm_pitch == pytest.approx(v["ARM_X_P"] * -0.05, rel=1e-9)


def test_set_mode_to_same_mode_keeps_integrators():
    # GIVEN combined mode with wound-up integrators
    ac, v = attitude_control(ControlMode.COMBINED)
    _wind_up(ac)
    # WHEN "switching" to the mode already active
    ac.set_mode(ControlMode.COMBINED)
    roll, _, _ = ac.update_rotor(SP, 0.0, 0.0, 0.15, (0.0, 0.0, 0.0), 0.002)
    # THEN nothing was reset: the output still carries the integral
    assert roll > v["MC_ROLL_P"] * 0.1 + 0.5


# ============================================================ cascade


def test_cascade_arm_only_rotor_roll_pitch_deltas_exactly_zero_under_noise():
    # GIVEN a cascade in arm_only mode
    v = params(SQ_CTRL_MODE=1)
    cascade = Cascade(v, AIRFRAME)
    rng = random.Random(1234)
    stroke = v["CA_ARM_STROKE"]
    arms_moved = 0.0
    # WHEN it runs over many random, noisy states, setpoints and arm positions
    for k in range(400):
        t = 2000 * k
        st = state(position=(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-3, 0)),
                   velocity=(rng.gauss(0, 1), rng.gauss(0, 1), rng.gauss(0, 0.5)),
                   roll=rng.gauss(0, 0.3), pitch=rng.gauss(0, 0.3), yaw=rng.uniform(-math.pi, math.pi),
                   rate=(rng.gauss(0, 2), rng.gauss(0, 2), rng.gauss(0, 1)), t_us=t)
        if k % 5 == 0:
            cascade.update_mass_properties(ArmState(t, (rng.uniform(-stroke, stroke), rng.uniform(-stroke, stroke)),
                                                    (0.0, 0.0)))
            cascade.update_position(TrajectorySetpoint(t, (rng.uniform(-2, 2), rng.uniform(-2, 2), -1.0),
                                                       yaw_rad=rng.uniform(-1, 1)), st, 0.01)
        command = cascade.update_attitude(st, 0.002)
        # THEN every rotor roll/pitch delta is exactly 0.0 and rotors 1/3, 2/4 pair exactly
        assert command.rotor_delta_radps[0] == 0.0
        assert command.rotor_delta_radps[1] == 0.0
        assert command.rotor_speed_radps[0] == command.rotor_speed_radps[2]
        assert command.rotor_speed_radps[1] == command.rotor_speed_radps[3]
        if k % 2 == 0:
            command = cascade.update_arms(st, 0.004)
            assert command.rotor_delta_radps[0] == 0.0 and command.rotor_delta_radps[1] == 0.0
            arms_moved = max(arms_moved, abs(command.arm_displacement_m[0]), abs(command.arm_displacement_m[1]))
    # AND the arms, not the rotors, did the roll/pitch work
    assert arms_moved > 0.01


# ============================================================ compiled backend


def _flat(message) -> str:
    """Every value of a message, exactly (repr keeps -0.0, NaN and the type of each number)."""
    return repr(tuple(getattr(message, name) for name in message.__slots__))


def _twin_flight(seconds: float = 20.0, seed: int = 7):
    """The plant flown by the reference cascade at the firmware's rates, on noisy truth, while a
    compiled twin gets the same inputs; yields (call name, reference output, twin output, mode).

    The script: a hold, a 6.4 m step with a yaw step (tilt limit, PID and rotor saturation), a
    step back across yaw +-pi, a figure-eight with feed-forward on a lowered rotor ceiling, a short
    arm stroke (arm end stops), an integrator reset, and mode switches 2 -> 1 -> 0 -> 2 -> 1."""
    from firmware_sim.sim.plant import Plant, PlantConfig
    values = params()
    plant = Plant(PlantConfig.from_params(values, airframe=AIRFRAME))
    plant.reset((0.0, 0.0, -1.0), rotor_speed_radps=(plant.hover_speed_radps(),) * 4)
    ref, fast = Cascade(values, AIRFRAME, backend="python"), Cascade(values, AIRFRAME, backend="numba")
    assert (ref.backend, fast.backend) == ("python", "numba")
    rng = random.Random(seed)
    changes = {3_000_000: {}, 6_000_000: {"SQ_CTRL_MODE": 1}, 10_000_000: {"SQ_CTRL_MODE": 0},
               12_000_000: {"CA_W_MAX": 225.0}, 14_000_000: {"SQ_CTRL_MODE": 2, "CA_ARM_STROKE": 0.015},
               17_000_000: {"SQ_CTRL_MODE": 1}}
    setpoint = TrajectorySetpoint(0, (0.0, 0.0, -1.0))
    while plant.time_us < seconds * 1e6:
        t_us = plant.time_us
        if t_us in changes:
            values.update(changes[t_us])
            ref.set_params(values)
            fast.set_params(values)
        if t_us == 16_000_000:
            ref.reset()
            fast.reset()
        if t_us % 4000 == 0:
            truth = plant.vehicle_state()
            p, q, r = truth.rate_frd_radps
            st = VehicleState(t_us, truth.position_ned_m, truth.velocity_ned_mps, truth.q,
                              (p + rng.gauss(0, 0.05), q + rng.gauss(0, 0.05), r + rng.gauss(0, 0.02)),
                              truth.roll_rad + rng.gauss(0, 0.01), truth.pitch_rad + rng.gauss(0, 0.01),
                              truth.yaw_rad + rng.gauss(0, 0.01))
            if t_us % 8000 == 0:
                (dx, dy), v_arm = plant.arm_state().displacement_m, plant.arm_state().velocity_mps
                arm = ArmState(t_us, (dx + rng.gauss(0, 2e-4), dy + rng.gauss(0, 2e-4)), v_arm)
                yield "mass", ref.update_mass_properties(arm), fast.update_mass_properties(arm), ref.attitude.mode
                t = t_us * 1e-6
                if t < 3.0:
                    setpoint = TrajectorySetpoint(t_us, (0.0, 0.0, -1.0))
                elif t < 8.0:
                    setpoint = TrajectorySetpoint(t_us, (5.0, -4.0, -3.0), yaw_rad=3.0)
                elif t < 12.0:
                    setpoint = TrajectorySetpoint(t_us, (0.0, 0.0, -1.5), yaw_rad=-3.0)
                else:
                    w = 2.0 * math.pi / 6.0
                    s, c = math.sin(w * t), math.cos(w * t)
                    setpoint = TrajectorySetpoint(t_us, (2.0 * s, 1.5 * s * c, -2.0), (2.0 * w * c, 1.5 * w * (c * c - s * s), 0.0),
                                                  (-2.0 * w * w * s, -6.0 * w * w * s * c, 0.0), 0.5 * s)
                yield ("position", ref.update_position(setpoint, st, 0.008), fast.update_position(setpoint, st, 0.008),
                       ref.attitude.mode)
            yield "attitude", ref.update_attitude(st, 0.004), fast.update_attitude(st, 0.004), ref.attitude.mode
            command = ref.update_arms(st, 0.004)
            yield "arms", command, fast.update_arms(st, 0.004), ref.attitude.mode
            plant.set_actuators(command.rotor_speed_radps, command.arm_displacement_m)
        plant.step()


@pytest.mark.skipif(not cascade_kernel.NUMBA_AVAILABLE, reason="numba is not installed: no compiled backend "
                    "(pip install 'numba>=0.59', the 'fast' extra)")
def test_compiled_cascade_gives_the_reference_bits_over_a_flight_in_every_mode():
    # GIVEN a noisy closed-loop flight with saturation, resets and mode switches (see _twin_flight)
    calls, modes, rotor_limited, arm_limited, tilt_limited = 0, set(), 0, 0, 0
    for name, ref, fast, mode in _twin_flight():
        # THEN the compiled cascade's every output equals the reference's, to the last bit
        assert _flat(fast) == _flat(ref), (name, ref, fast)
        calls += 1
        modes.add(mode)
        if name == "attitude":
            w_max = 225.0 if ref.timestamp_us >= 12_000_000 else 264.0
            rotor_limited += max(ref.rotor_speed_radps) == w_max or min(ref.rotor_speed_radps) == 20.0
            if mode == ControlMode.ARM_ONLY:  # AND in arm_only the rotors never steer roll or pitch
                assert fast.rotor_delta_radps[:2] == (0.0, 0.0)
        if name == "arms":
            stroke = 0.015 if ref.timestamp_us >= 14_000_000 else 0.06
            arm_limited += max(abs(d) for d in ref.arm_displacement_m) == stroke
        if name == "position":
            tilt_limited += math.hypot(ref.roll_rad, ref.pitch_rad) > math.radians(25.0)
    # AND the flight did go through every mode and every limit
    assert calls == 20 * (125 * 2 + 250 * 2)
    assert modes == set(ControlMode)
    assert rotor_limited > 10 and arm_limited > 10 and tilt_limited > 10, (rotor_limited, arm_limited, tilt_limited)


def test_compiled_hypot_is_pythons_to_the_last_bit():
    rng = random.Random(3)
    for _ in range(20000):
        x, y = (rng.gauss(0.0, 1.0) * 10.0 ** rng.uniform(-8, 4) for _ in range(2))
        assert cascade_kernel._hypot(x, y) == math.hypot(x, y), (x, y)
    for x, y in ((0.0, -0.0), (3.0, 4.0), (math.inf, math.nan), (math.nan, 1.0), (-math.inf, 2.0), (1e308, 1e308)):
        assert repr(cascade_kernel._hypot(x, y)) == repr(math.hypot(x, y)), (x, y)


def test_unknown_backend_is_refused_and_python_runs_the_reference_objects():
    with pytest.raises(ValueError, match="backend"):
        Cascade(params(), AIRFRAME, backend="fortran")
    assert Cascade(params(), AIRFRAME, backend="python").backend == "python"
    assert Cascade(params(), AIRFRAME).backend == ("numba" if cascade_kernel.NUMBA_AVAILABLE else "python")


def test_without_numba_auto_runs_python_and_numba_is_an_error(monkeypatch):
    monkeypatch.setattr(cascade_kernel, "NUMBA_AVAILABLE", False)
    assert Cascade(params(), AIRFRAME).backend == "python"
    with pytest.raises(RuntimeError, match="needs numba"):
        Cascade(params(), AIRFRAME, backend="numba")
