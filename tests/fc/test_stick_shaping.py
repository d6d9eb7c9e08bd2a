"""The stick curves against PX4's and ArduCopter's formulas, worked out by hand at the defaults:
dead-zone edges, expo, full deflection = the parameter."""

from __future__ import annotations

import math

import pytest

from slidequad_fc import navigation, position_control, stick_shaping
from slidequad_fc.params import ParamStore
from slidequad_fc.setpoints import ManualInput
from slidequad_fc.stick_shaping import (AC_THROTTLE_MID, G_MPS2, StickAccelerationXY, ac_climb_rate,
                                        ac_lean_angles, ac_loiter_acceleration_ne, ac_pilot_throttle,
                                        ac_stick_lean_angles, ac_yaw_rate, acro, altctl_acceleration_ne, deadzone,
                                        expo, stabilized, superexpo, throttle_curve, vertical_velocity_demand,
                                        yaw_rate_demand)


def params(**overrides) -> dict[str, float]:
    store = ParamStore(stick_shaping.PARAMS + navigation.PARAMS + position_control.PARAMS)
    for name, value in overrides.items():
        store.set(name, value)
    return store.values()


P = params()


def sticks(roll=0.0, pitch=0.0, yaw=0.0, throttle=0.5) -> ManualInput:
    return ManualInput(0, roll, pitch, yaw, throttle)


def test_deadzone_is_zero_to_its_edge_then_linear_to_one():
    assert deadzone(0.1, 0.1) == 0.0 and deadzone(-0.1, 0.1) == 0.0
    assert deadzone(0.55, 0.1) == pytest.approx(0.5)      # (0.55 - 0.1) / 0.9
    assert deadzone(-0.55, 0.1) == pytest.approx(-0.5)
    assert deadzone(1.0, 0.1) == 1.0 and deadzone(3.0, 0.1) == 1.0  # clamped
    assert deadzone(math.nan, 0.1) == 0.0


def test_expo_and_superexpo_keep_full_deflection_and_soften_the_middle():
    assert expo(0.5, 0.6) == pytest.approx(0.4 * 0.5 + 0.6 * 0.125)
    assert expo(1.0, 0.6) == 1.0 and expo(-1.0, 0.6) == -1.0
    assert superexpo(1.0, 0.69, 0.7) == pytest.approx(1.0)
    assert superexpo(0.5, 0.69, 0.7) == pytest.approx((0.31 * 0.5 + 0.69 * 0.125) * 0.3 / 0.65)


def test_px4_yaw_rate_full_stick_is_mpc_man_y_max_and_the_dead_zone_holds_the_heading():
    assert yaw_rate_demand(sticks(yaw=1.0), P) == pytest.approx(math.radians(150.0))
    assert yaw_rate_demand(sticks(yaw=0.1), P) == 0.0
    assert yaw_rate_demand(sticks(yaw=-0.55), P) == pytest.approx(-math.radians(150.0) * 0.275)
    assert yaw_rate_demand(sticks(yaw=1.0), params(MPC_MAN_Y_MAX=90.0)) == pytest.approx(math.radians(90.0))


def test_px4_vertical_velocity_up_to_max_up_and_down_to_max_dn_zero_around_mid_stick():
    assert vertical_velocity_demand(sticks(throttle=1.0), P) == pytest.approx(-3.0)   # MPC_Z_VEL_MAX_UP
    assert vertical_velocity_demand(sticks(throttle=0.0), P) == pytest.approx(1.5)    # MPC_Z_VEL_MAX_DN
    assert vertical_velocity_demand(sticks(throttle=0.549), P) == 0.0                 # inside stick 0.1
    assert vertical_velocity_demand(sticks(throttle=0.451), P) == 0.0
    assert vertical_velocity_demand(sticks(throttle=0.56), P) < 0.0                   # just past the edge
    x = 0.5 / 0.9 - 0.1 / 0.9                                                         # throttle 0.25: stick 0.5 down
    assert vertical_velocity_demand(sticks(throttle=0.25), P) == pytest.approx(1.5 * (0.4 * x + 0.6 * x ** 3))


def test_altctl_tilts_for_g_tan_tilt_max_in_the_heading_frame():
    north, east = altctl_acceleration_ne(sticks(pitch=1.0), math.pi / 2, P)      # forward, facing east
    assert north == pytest.approx(0.0, abs=1e-12) and east == pytest.approx(G_MPS2 * math.tan(math.radians(35.0)))
    north, east = altctl_acceleration_ne(sticks(roll=1.0, pitch=1.0), 0.0, P)    # the diagonal: unit length
    assert math.hypot(north, east) == pytest.approx(G_MPS2 * math.tan(math.radians(35.0)))


def test_stabilized_thrust_curve_goes_through_min_hover_and_max():
    assert throttle_curve(sticks(throttle=0.0), P) == pytest.approx(0.08)
    assert throttle_curve(sticks(throttle=0.5), P) == pytest.approx(0.25)  # this airframe's hover thrust
    assert throttle_curve(sticks(throttle=1.0), P) == pytest.approx(1.0)
    assert throttle_curve(sticks(throttle=0.25), P) == pytest.approx(0.08 + 0.17 * 0.5)
    assert throttle_curve(sticks(throttle=0.5), params(MPC_THR_HOVER=0.3)) == pytest.approx(0.3)
    assert throttle_curve(sticks(throttle=0.5), params(MPC_THR_CURVE=1)) == pytest.approx(0.54)


def test_stabilized_full_roll_is_tilt_max_about_x_and_the_diagonal_is_limited_to_it():
    demand = stabilized(sticks(roll=1.0, yaw=1.0), 0.0, P)
    half = math.radians(35.0) / 2
    assert demand.attitude_wxyz == pytest.approx((math.cos(half), math.sin(half), 0.0, 0.0))
    assert demand.yaw_rate_radps == pytest.approx(math.radians(150.0))
    w, x, y, z = stabilized(sticks(roll=1.0, pitch=1.0), 0.0, P).attitude_wxyz
    assert 2 * math.acos(w) == pytest.approx(math.radians(35.0))
    assert x == pytest.approx(-y) and x > 0.0                      # right roll, nose down
    w, x, y, z = stabilized(sticks(pitch=1.0), math.pi / 2, P).attitude_wxyz
    # about the yaw setpoint: q_yaw * q_tilt, the tilt nose down (negative about body y)
    c = math.cos(math.pi / 4)  # = sin(pi / 4)
    assert (w, x, y, z) == pytest.approx((c * math.cos(half), c * math.sin(half), -c * math.sin(half),
                                          c * math.cos(half)))


def test_acro_full_stick_is_the_max_rates_and_thrust_the_throttle():
    demand = acro(sticks(roll=1.0, pitch=-1.0, yaw=-1.0, throttle=0.7), P)
    assert demand.body_rates_frd_radps == pytest.approx((math.radians(720.0), math.radians(720.0),
                                                         -math.radians(540.0)))
    assert demand.thrust == pytest.approx(0.7)
    half = acro(sticks(roll=0.5), P).body_rates_frd_radps[0]
    assert half == pytest.approx(math.radians(720.0) * (0.31 * 0.5 + 0.69 * 0.125) * 0.3 / 0.65)


def test_position_mode_first_step_is_jerk_limited_then_the_speed_settles_at_mpc_vel_manual():
    xy = StickAccelerationXY(P)
    dt = 0.02
    assert xy.update(sticks(pitch=1.0), 0.0, dt) == pytest.approx((8.0 * dt * dt, 0.0))  # MPC_JERK_MAX x dt, once
    for _ in range(2000):
        velocity = xy.update(sticks(pitch=1.0), 0.0, dt)
    assert velocity[0] == pytest.approx(10.0, rel=1e-3) and velocity[1] == pytest.approx(0.0, abs=1e-9)
    for _ in range(1000):
        velocity = xy.update(sticks(), 0.0, dt)
    assert velocity == (0.0, 0.0) and xy.holding                    # braked to a stop: hold


def test_position_mode_speed_follows_mpc_vel_manual_in_the_heading_frame():
    xy = StickAccelerationXY(params(MPC_VEL_MANUAL=4.0))
    for _ in range(2000):
        velocity = xy.update(sticks(roll=1.0), 0.0, 0.02)             # right, facing north: east
    assert velocity[1] == pytest.approx(4.0, rel=1e-3) and abs(velocity[0]) < 1e-9
    assert not xy.holding


def test_arducopter_lean_angles_full_stick_is_angle_max_and_the_diagonal_keeps_the_thrust_limit():
    roll, pitch = ac_stick_lean_angles(sticks(roll=1.0), P)
    assert (roll, pitch) == pytest.approx((math.radians(30.0), 0.0))
    roll, pitch = ac_stick_lean_angles(sticks(pitch=1.0), P)
    assert pitch == pytest.approx(-math.radians(30.0))                # forward: nose down
    t = math.tan(math.radians(30.0)) / math.sqrt(2.0)                 # the thrust vector cut to tan(30)
    roll, pitch = ac_stick_lean_angles(sticks(roll=1.0, pitch=1.0), P)
    assert pitch == pytest.approx(-math.atan(t)) and roll == pytest.approx(math.atan(math.cos(math.atan(t)) * t))
    assert ac_lean_angles(sticks(roll=1.0), 30.0, 5.0)[0] == pytest.approx(math.radians(10.0))  # limit >= 10


def test_arducopter_climb_rate_has_thr_dz_about_mid_and_pilot_speeds_at_the_ends():
    assert AC_THROTTLE_MID == 480                                    # (1500 - 1130) * 1000 // 770
    assert ac_climb_rate(sticks(throttle=1.0), P) == pytest.approx(2.5)
    assert ac_climb_rate(sticks(throttle=0.0), P) == pytest.approx(-2.5)
    assert ac_climb_rate(sticks(throttle=0.58), P) == 0.0 and ac_climb_rate(sticks(throttle=0.38), P) == 0.0
    assert ac_climb_rate(sticks(throttle=0.79), P) == pytest.approx(1.25)
    assert ac_climb_rate(sticks(throttle=0.0), params(PILOT_SPEED_DN=100)) == pytest.approx(-1.0)
    assert ac_climb_rate(sticks(throttle=0.62), params(THR_DZ=200)) == 0.0


def test_arducopter_stabilize_throttle_puts_mid_stick_at_hover():
    assert ac_pilot_throttle(sticks(throttle=0.48), P) == pytest.approx(0.25)  # this airframe's hover
    assert ac_pilot_throttle(sticks(throttle=1.0), P) == pytest.approx(1.0)
    assert ac_pilot_throttle(sticks(throttle=0.0), P) == 0.0
    assert ac_pilot_throttle(sticks(throttle=0.48), params(MOT_THST_HOVER=0.5)) == pytest.approx(0.5)


def test_arducopter_yaw_rate_and_loiter_acceleration():
    assert ac_yaw_rate(sticks(yaw=1.0), P) == pytest.approx(math.radians(202.5))
    assert ac_yaw_rate(sticks(yaw=0.5), params(PILOT_Y_EXPO=0.5)) == pytest.approx(
        math.radians(202.5) * 0.5 * 0.5 / 0.75)
    north, east = ac_loiter_acceleration_ne(sticks(pitch=1.0), 0.0, P)   # 2/3 of 30 degrees
    assert north == pytest.approx(G_MPS2 * math.tan(math.radians(20.0))) and east == pytest.approx(0.0, abs=1e-12)
    north, east = ac_loiter_acceleration_ne(sticks(pitch=1.0), 0.0, params(LOIT_ANG_MAX=10.0))
    assert north == pytest.approx(G_MPS2 * math.tan(math.radians(10.0)))
