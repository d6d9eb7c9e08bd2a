"""PathFollower: the speed profile of a leg, per-axis limits, retargeting, bounded lead, yaw, idling.

The expected numbers come from the kinematics of a trapezoidal profile written out here (time of
a leg L at cruise v with acceleration a: L / v + v / a), not from the code under test.
"""

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from slidequad_fc.messages import VehicleState
from slidequad_fc.navigation import (MotionLimits, PathFollower, SpeedLimits, apply_speed_change, within)

G = 9.80665
DT_US = 10_000  # 100 Hz (the firmware runs the position loop at 125 Hz; the follower takes any rate)
LIMITS = MotionLimits(acc_horizontal_mps2=2.0, acc_up_mps2=3.0, acc_down_mps2=1.0, max_lead_m=2.0,
                      yaw_rate_radps=math.radians(45.0))
SPEEDS = SpeedLimits(horizontal_mps=4.0, up_mps=2.0, down_mps=1.0)


def at(position, t_us=0, yaw=0.0):
    return VehicleState(t_us, tuple(position), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, yaw)


def follower(position=(0.0, 0.0, -5.0), speeds=SPEEDS, limits=LIMITS):
    return PathFollower(limits, speeds, position, 0.0)


def fly(f: PathFollower, seconds: float, vehicle=None, start_us=0):
    """Update for `seconds`; the vehicle sits on the setpoint unless a fixed position is given."""
    setpoints = []
    position = f.position_ned_m
    for k in range(int(round(seconds * 1e6 / DT_US))):
        t_us = start_us + k * DT_US
        sp = f.update(t_us, at(vehicle if vehicle is not None else position, t_us))
        position = sp.position_ned_m
        setpoints.append(sp)
    return setpoints


def speeds_of(setpoints):
    return [math.sqrt(sum(v * v for v in sp.velocity_ned_mps)) for sp in setpoints]


def test_a_leg_accelerates_cruises_and_stops_exactly_on_the_target():
    # GIVEN a follower at rest and a 20 m leg north at 4 m/s cruise, 2 m/s^2
    f = follower()
    f.go_to((20.0, 0.0, -5.0))
    # WHEN it is updated at 100 Hz with a vehicle that tracks perfectly
    sps = fly(f, 12.0)
    speeds = speeds_of(sps)
    # THEN it reaches cruise and never exceeds it, changes speed at most a dt per step,
    assert max(speeds) == pytest.approx(4.0, abs=1e-9)
    steps = [abs(b - a) for a, b in zip(speeds, speeds[1:])]
    assert max(steps) <= 2.0 * DT_US * 1e-6 + 1e-9
    # and arrives, at rest, on the target after the trapezoid's time L/v + v/a = 5 + 2 s
    arrival = next(k for k, sp in enumerate(sps) if sp.position_ned_m == (20.0, 0.0, -5.0)) * DT_US * 1e-6
    assert arrival == pytest.approx(7.0, abs=0.05)
    assert f.arrived and sps[-1].velocity_ned_mps == (0.0, 0.0, 0.0)
    # and the feed-forward is consistent: the velocity integrates to the positions flown
    travelled = sum(sp.velocity_ned_mps[0] for sp in sps) * DT_US * 1e-6
    assert travelled == pytest.approx(20.0, abs=0.05)


def test_the_deceleration_ramp_keeps_speed_below_sqrt_2_a_d():
    f = follower()
    f.go_to((20.0, 0.0, -5.0))
    for sp, v in zip(sps := fly(f, 8.0), speeds_of(sps)):
        remaining = 20.0 - sp.position_ned_m[0]
        assert v <= math.sqrt(2.0 * 2.0 * remaining) + 2.0 * DT_US * 1e-6
    # and the acceleration feed-forward is -a while braking
    braking = [sp.acceleration_ned_mps2[0] for sp in sps if 6.2 * 1e6 > sp.timestamp_us > 5.2 * 1e6]
    assert braking and all(a == pytest.approx(-2.0, abs=1e-6) for a in braking)


@pytest.mark.parametrize("target, horizontal_limit, vertical_limit", [
    ((30.0, 0.0, -35.0), 4.0, 2.0),   # climbing: the up limit binds
    ((30.0, 0.0, 25.0), 4.0, 1.0),    # descending: the down limit binds
])
def test_per_axis_limits_bind_along_a_diagonal_leg(target, horizontal_limit, vertical_limit):
    # GIVEN a 45 deg diagonal leg: the vertical limit binds, so the horizontal speed equals it too
    f = follower()
    f.go_to(target)
    sps = fly(f, 40.0)
    v_h = max(math.hypot(*sp.velocity_ned_mps[:2]) for sp in sps)
    v_z = max(abs(sp.velocity_ned_mps[2]) for sp in sps)
    # THEN no axis exceeds its limit and the binding one is reached
    assert v_z == pytest.approx(vertical_limit, abs=1e-9)
    assert v_h == pytest.approx(vertical_limit, abs=1e-9) and v_h <= horizontal_limit
    assert f.arrived and f.position_ned_m == target


def test_a_new_target_mid_leg_brakes_on_the_line_then_turns_without_a_velocity_step():
    # GIVEN a follower cruising north at 4 m/s
    f = follower()
    f.go_to((100.0, 0.0, -5.0))
    fly(f, 5.0)
    before = f.position_ned_m[0]
    # WHEN it is sent east
    f.go_to((before, 30.0, -5.0))
    stop = f.stopping_point_ned_m
    sps = fly(f, 30.0, start_us=5_000_000)
    # THEN it first stops where braking at 2 m/s^2 from 4 m/s takes it (4 m further north),
    assert stop[0] - before == pytest.approx(4.0 ** 2 / (2 * 2.0), abs=0.05)
    assert max(sp.position_ned_m[0] for sp in sps) == pytest.approx(stop[0], abs=1e-6)
    # with velocity changing by at most a dt per step in each axis, then reaches the new target
    for a, b in zip(sps, sps[1:]):
        assert all(abs(vb - va) <= 2.0 * DT_US * 1e-6 + 1e-9
                   for va, vb in zip(a.velocity_ned_mps, b.velocity_ned_mps))
    assert f.arrived and f.position_ned_m == (before, 30.0, -5.0)


def test_a_target_further_along_the_same_line_continues_without_stopping():
    f = follower()
    f.go_to((20.0, 0.0, -5.0))
    fly(f, 3.0)
    f.go_to((40.0, 0.0, -5.0))
    sps = fly(f, 6.0, start_us=3_000_000)
    assert min(speeds_of(sps)[:400]) == pytest.approx(4.0)


def test_the_setpoint_waits_for_a_vehicle_that_cannot_follow():
    # GIVEN a leg of 50 m and a vehicle stuck at the start
    f = follower()
    f.go_to((50.0, 0.0, -5.0))
    sps = fly(f, 20.0, vehicle=(0.0, 0.0, -5.0))
    # THEN the setpoint stops at MPC_XY_ERR_MAX from it, with no velocity feed-forward left
    assert max(sp.position_ned_m[0] for sp in sps) <= 2.0 + 1e-9
    assert sps[-1].position_ned_m[0] > 1.0
    assert sps[-1].velocity_ned_mps == pytest.approx((0.0, 0.0, 0.0), abs=0.2)
    # and it resumes when the vehicle catches up
    fly(f, 20.0, start_us=20_000_000)
    assert f.arrived


def test_a_lower_cruise_speed_mid_leg_is_reached_at_the_deceleration_limit():
    f = follower()
    f.go_to((100.0, 0.0, -5.0))
    fly(f, 4.0)
    f.set_speeds(SpeedLimits(1.0, 2.0, 1.0))
    speeds = speeds_of(fly(f, 3.0, start_us=4_000_000))
    assert speeds[0] == pytest.approx(4.0 - 2.0 * 0.01, abs=1e-6)   # no step
    assert speeds[100] == pytest.approx(2.0, abs=0.03)             # one second at 2 m/s^2
    assert speeds[-1] == pytest.approx(1.0)


def test_descend_goes_down_without_end_and_brake_stops_it():
    f = follower()
    f.descend(0.7)
    sps = fly(f, 5.0)
    assert sps[-1].velocity_ned_mps == pytest.approx((0.0, 0.0, 0.7))
    assert not f.arrived
    f.brake()
    fly(f, 2.0, start_us=5_000_000)
    assert f.arrived
    # it stopped v^2 / (2 a_up) further down: braking a descent accelerates upwards (3 m/s^2)
    assert f.position_ned_m[2] - sps[-1].position_ned_m[2] == pytest.approx(0.7 ** 2 / 6.0, abs=1e-3)


@pytest.mark.parametrize("deceleration_mps2", [None, 6.0])
def test_a_brake_stops_on_the_line_at_the_limit_or_at_the_harder_deceleration_given(deceleration_mps2):
    # GIVEN a follower cruising north at 4 m/s (MPC_ACC_HOR here 2 m/s^2)
    f = follower()
    f.go_to((100.0, 0.0, -5.0))
    cruise = fly(f, 5.0)
    north_m = cruise[-1].position_ned_m[0]
    # WHEN it brakes (ArduCopter's BRAKE gives its own deceleration)
    f.brake(deceleration_mps2)
    sps = fly(f, 5.0, start_us=5_000_000)
    # THEN it stops v^2 / (2 a) further on, slowing at no more than a, and holds there
    a = 2.0 if deceleration_mps2 is None else deceleration_mps2
    assert sps[-1].position_ned_m[0] - north_m == pytest.approx(16.0 / (2.0 * a), abs=0.05)
    speeds = speeds_of(sps)
    assert max(b - a_ for b, a_ in zip(speeds[1:], speeds)) <= 1e-9  # never speeds up
    assert max(a_ - b for a_, b in zip(speeds, speeds[1:])) <= a * DT_US * 1e-6 + 1e-9
    assert f.arrived and sps[-1].position_ned_m[1:] == (0.0, -5.0)


def test_yaw_turns_the_short_way_at_the_yaw_rate_and_nan_keeps_it():
    f = follower()
    f.reset((0.0, 0.0, -5.0), math.radians(170.0))
    f.set_yaw(math.radians(-170.0))  # 20 deg across +-180, not 340 back
    sps = fly(f, 1.0)
    assert math.degrees(sps[22].yaw_rad) == pytest.approx(170.0 + 45.0 * 0.22, abs=1e-6)
    assert math.degrees(sps[30].yaw_rad) == pytest.approx(170.0 + 45.0 * 0.30 - 360.0, abs=1e-6)
    assert math.degrees(sps[-1].yaw_rad) == pytest.approx(-170.0, abs=1e-6)
    f.set_yaw(math.nan)
    assert math.degrees(fly(f, 0.5, start_us=1_000_000)[-1].yaw_rad) == pytest.approx(-170.0, abs=1e-6)


def test_resting_on_the_ground_asks_for_no_thrust_where_the_vehicle_sits():
    f = follower()
    f.go_to((10.0, 0.0, -5.0))
    sp = f.rest_on_ground(0, at((3.0, 4.0, 0.0)))
    assert sp.position_ned_m == (3.0, 4.0, 0.0) and sp.velocity_ned_mps == (0.0, 0.0, 0.0)
    assert sp.acceleration_ned_mps2 == (0.0, 0.0, G)
    assert f.arrived and f.position_ned_m == (3.0, 4.0, 0.0)


def test_speed_changes_follow_do_change_speed():
    defaults = SpeedLimits(5.0, 3.0, 1.5)
    current = SpeedLimits(2.0, 3.0, 1.5)
    ground, climb = mavlink.SPEED_TYPE_GROUNDSPEED, mavlink.SPEED_TYPE_CLIMB_SPEED
    assert apply_speed_change(current, defaults, ground, 8.0, 12.0).horizontal_mps == 8.0
    assert apply_speed_change(current, defaults, ground, 30.0, 12.0).horizontal_mps == 12.0   # MPC_XY_VEL_MAX
    assert apply_speed_change(current, defaults, ground, -1.0, 12.0) == current
    assert apply_speed_change(current, defaults, ground, -2.0, 12.0) == defaults
    assert apply_speed_change(current, defaults, climb, 1.0, 12.0) == SpeedLimits(2.0, 1.0, 1.5)
    assert apply_speed_change(current, defaults, climb, 9.0, 12.0).up_mps == 3.0              # the limit
    with pytest.raises(ValueError, match="speed 0"):
        apply_speed_change(current, defaults, ground, 0.0, 12.0)
    with pytest.raises(ValueError, match="speed type"):
        apply_speed_change(current, defaults, 7, 3.0, 12.0)


def test_within_is_a_cylinder():
    assert within((0.0, 0.0, -2.0), (0.3, 0.4, -2.4), 0.5, 0.5)
    assert not within((0.0, 0.0, -2.0), (0.3, 0.41, -2.0), 0.5, 0.5)
    assert not within((0.0, 0.0, -2.0), (0.0, 0.0, -2.6), 0.5, 0.5)


# ---------------------------------------------------------------------- passing a point

TURNING = MotionLimits(acc_horizontal_mps2=2.0, acc_up_mps2=3.0, acc_down_mps2=1.0, max_lead_m=2.0,
                       yaw_rate_radps=math.radians(45.0), turn_acc_mps2=1.0)


def test_a_passed_point_is_rounded_on_an_arc_at_the_turn_speed_with_a_continuous_velocity():
    # GIVEN a 90 deg corner at (20, 0) passed towards (20, 20) with a 2 m corner radius
    f = follower(limits=TURNING)
    f.go_to((20.0, 0.0, -5.0), then=(20.0, 20.0, -5.0), corner_radius_m=2.0)
    sps = fly(f, 20.0)
    # THEN on the arc (radius R tan 45 = 2 m, centre (18, 2)) the speed is sqrt(a_turn R tan 45),
    v_turn = math.sqrt(1.0 * 2.0 * 1.0)
    on_arc = [sp for sp in sps if sp.position_ned_m[0] > 18.0 + 1e-9 and sp.position_ned_m[1] < 2.0 - 1e-9]
    assert on_arc
    for sp in on_arc:
        assert math.dist(sp.position_ned_m[:2], (18.0, 2.0)) == pytest.approx(2.0, abs=1e-9)
        assert math.hypot(*sp.velocity_ned_mps[:2]) == pytest.approx(v_turn, abs=1e-9)
        assert math.hypot(*sp.acceleration_ned_mps2[:2]) == pytest.approx(v_turn ** 2 / 2.0, abs=1e-9)
    # the velocity never jumps by more than the turn's (or the legs') acceleration over a step,
    for a, b in zip(sps, sps[1:]):
        assert math.dist(a.velocity_ned_mps, b.velocity_ned_mps) <= 2.0 * DT_US * 1e-6 + 1e-6
    # it was passed (not stopped on), and the setpoint stops on the point after it
    assert f.passed((20.0, 0.0, -5.0)) and f.arrived and sps[-1].position_ned_m == (20.0, 20.0, -5.0)


@pytest.mark.parametrize("told_at_s", [5.0, 7.0, 9.0])  # before the arc (which starts at 5.9 s), on it, after it
def test_going_on_to_the_point_after_a_corner_extends_the_plan_without_braking(told_at_s):
    # GIVEN a follower passing (20, 0) towards (20, 20)
    f = follower(limits=TURNING)
    f.go_to((20.0, 0.0, -5.0), then=(20.0, 20.0, -5.0), corner_radius_m=2.0)
    sps = fly(f, told_at_s)
    # WHEN told to go on to (20, 20) and pass it towards (40, 20)
    f.go_to((20.0, 20.0, -5.0), then=(40.0, 20.0, -5.0), corner_radius_m=2.0)
    after = fly(f, 30.0, start_us=int(told_at_s * 1e6))
    # THEN it never slowed below the first corner's speed from then until the second corner (no brake),
    v_turn = math.sqrt(1.0 * 2.0 * 1.0)
    between = [s for sp, s in zip(after, speeds_of(after)) if sp.position_ned_m[1] < 18.0]
    assert between and min(between) >= v_turn - 1e-9
    sps += after
    # and stopped on (40, 20)
    assert sps[-1].position_ned_m == (40.0, 20.0, -5.0) and f.passed((20.0, 20.0, -5.0))


def test_points_in_a_line_are_passed_at_cruise_and_a_leg_shorter_than_the_radius_is_stopped_on():
    f = follower(limits=TURNING)
    f.go_to((20.0, 0.0, -5.0), then=(40.0, 0.0, -5.0), corner_radius_m=2.0)
    sps = fly(f, 8.0)
    assert f.passed((20.0, 0.0, -5.0)) and max(speeds_of(sps)) == pytest.approx(4.0, abs=1e-9)
    assert min(s for sp, s in zip(sps, speeds_of(sps)) if 10.0 < sp.position_ned_m[0]) == pytest.approx(4.0, abs=1e-9)
    g = follower(limits=TURNING)
    g.go_to((20.0, 0.0, -5.0), then=(21.0, 0.0, -5.0), corner_radius_m=2.0)  # 1 m on: overlapping points
    fly(g, 12.0)
    assert not g.passed((20.0, 0.0, -5.0)) and g.arrived and g.position_ned_m == (20.0, 0.0, -5.0)
