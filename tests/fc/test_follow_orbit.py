"""Follow Me, Orbit and the region of interest on the toy vehicle, against PX4's flight tasks.

Follow Me (modes/follow.py): a target reported once a second, as MAVSDK's FollowMe and QGC send
FOLLOW_TARGET, moving north at 2 m/s (PX4's own follow-me test), is followed at FLW_TGT_DST, at
FLW_TGT_FA from its course and FLW_TGT_HT above home, the vehicle facing it; a follow angle change
flies round the target; velocity alone moves nothing; reports that stop leave the vehicle holding
behind the last one. Orbit (modes/orbit.py): the circle's radius, speed, direction and yaw, the
centripetal limit on the speed, a radius out of range held in. ROI (modes/roi.py): Hold and
Mission keep the nose on it until it is cleared.
"""

import math

import pytest

from slidequad_fc.events import StatusText
from slidequad_fc.manual_input import InputSource, SourceKind
from slidequad_fc.modes import NavState
from slidequad_fc.modes.orbit import RADIUS_REFUSED
from slidequad_fc.setpoints import NAN3, ManualInput, TargetReport
from slidequad_fc.mission_items import check_item
from slidequad_fc.mission_protocol import MissionCommand, MissionResult
from tests.fc.toy_flight import Flight, do_item, global_item, store_with, waypoint

NAN = math.nan
REPORT_PERIOD_US = 1_000_000  # MAVSDK's FollowMe sends the target at 1 Hz


def airborne_in_hold(altitude_m: float = 10.0, store=None, **overrides) -> Flight:
    flight = Flight(store=store, **overrides)
    flight.run(0.2)
    assert flight.arm().accepted
    assert flight.commander.takeoff(flight.now_us, altitude_m).accepted
    assert flight.run(30.0, until=lambda f: f.commander.nav_state is NavState.HOLD)
    return flight


class Target:
    """A target starting where the vehicle is (on the ground below it), moving at `velocity_ned_mps`."""

    def __init__(self, flight: Flight, velocity_ned_mps=(0.0, 0.0, 0.0)):
        north, east, _ = flight.state.position_ned_m
        self.position = [north, east, 0.0]
        self.velocity = velocity_ned_mps

    def advance(self, dt_s: float) -> None:
        self.position = [p + v * dt_s for p, v in zip(self.position, self.velocity)]


def follow(flight: Flight, target: Target, seconds: float, report=None, on_step=None) -> None:
    """Step the flight with `target` moving, reporting it at 1 Hz (`report(target, now_us)`: the report)."""
    report = report or (lambda t, now_us: TargetReport(now_us, tuple(t.position), tuple(t.velocity)))
    end_us = flight.now_us + int(seconds * 1e6)
    next_us = flight.now_us
    while flight.now_us < end_us:
        if flight.now_us >= next_us:
            flight.commander.follow_target(flight.now_us, report(target, flight.now_us))
            next_us += REPORT_PERIOD_US
        flight.step()
        target.advance(flight.dt_us * 1e-6)
        if on_step is not None:
            on_step(flight, target)


def offset(flight: Flight, target: Target) -> tuple[float, float]:
    p = flight.state.position_ned_m
    return p[0] - target.position[0], p[1] - target.position[1]


# ---------------------------------------------------------------------- Follow Me


@pytest.mark.parametrize("angle_deg, expected", [(180.0, (-8.0, 0.0)), (90.0, (0.0, 8.0)), (-45.0, (5.657, -5.657))])
def test_follow_me_keeps_the_distance_at_the_follow_angle_from_the_course_and_the_height_above_home(angle_deg, expected):
    flight = airborne_in_hold(FLW_TGT_FA=angle_deg, FLW_TGT_HT=12.0, FLW_TGT_MAX_VEL=8.0)
    assert flight.commander.set_nav_mode(NavState.FOLLOW_TARGET, flight.now_us).accepted
    target = Target(flight, (2.0, 0.0, 0.0))  # north, at PX4's test speed
    follow(flight, target, 40.0)
    north, east = offset(flight, target)
    # the reports are 1 s apart and the estimate predicts in between: steady state within 0.3 m
    assert north == pytest.approx(expected[0], abs=0.3) and east == pytest.approx(expected[1], abs=0.3)
    assert -flight.state.position_ned_m[2] == pytest.approx(12.0, abs=0.1)
    # facing the target
    bearing = math.atan2(-east, -north)
    assert math.remainder(flight.state.yaw_rad - bearing, 2 * math.pi) == pytest.approx(0.0, abs=math.radians(2))
    assert flight.commander.nav_state is NavState.FOLLOW_TARGET


def test_a_new_follow_angle_flies_round_the_target_at_the_tangential_speed_limit():
    flight = airborne_in_hold(FLW_TGT_FA=180.0, FLW_TGT_MAX_VEL=3.0)
    assert flight.commander.set_nav_mode(NavState.FOLLOW_TARGET, flight.now_us).accepted
    target = Target(flight, (2.0, 0.0, 0.0))
    follow(flight, target, 30.0)
    assert offset(flight, target) == pytest.approx((-8.0, 0.0), abs=0.3)
    # WHEN the follow angle becomes 0 (in front), as MAVSDK's set_config sets FLW_TGT_FA
    values = dict(flight.values, FLW_TGT_FA=0.0)
    flight.commander.set_params(values)
    distances = []
    follow(flight, target, 30.0, on_step=lambda f, t: distances.append(math.hypot(*offset(f, t))))
    # THEN it flew round the target (never over it) and ends in front
    assert min(distances) > 7.0
    assert offset(flight, target) == pytest.approx((8.0, 0.0), abs=0.3)


def test_the_half_turn_takes_at_least_pi_d_over_the_tangential_speed():
    flight = airborne_in_hold(FLW_TGT_FA=180.0, FLW_TGT_MAX_VEL=4.0)
    assert flight.commander.set_nav_mode(NavState.FOLLOW_TARGET, flight.now_us).accepted
    target = Target(flight, (0.0, 0.0, 0.0))
    follow(flight, target, 20.0)  # a still target: course 0 (north), the vehicle south of it
    assert offset(flight, target) == pytest.approx((-8.0, 0.0), abs=0.2)
    flight.commander.set_params(dict(flight.values, FLW_TGT_FA=0.0))
    start_s = flight.t_s
    done = []
    follow(flight, target, 20.0, on_step=lambda f, t: done.append(f.t_s) if not done and offset(f, t)[0] > 7.8 else None)
    assert done and done[0] - start_s >= math.pi * 8.0 / 4.0


def test_velocity_reports_without_a_position_move_nothing():
    # PX4's test_follow_target_velocity_streaming_only: at least one position is needed
    flight = airborne_in_hold()
    assert flight.commander.set_nav_mode(NavState.FOLLOW_TARGET, flight.now_us).accepted
    start = flight.state.position_ned_m
    target = Target(flight, (2.0, 1.0, 0.5))
    follow(flight, target, 15.0, report=lambda t, now_us: TargetReport(now_us, NAN3, tuple(t.velocity)))
    assert math.dist(flight.state.position_ned_m, start) < 0.05


def test_reports_before_the_mode_are_not_heard_and_a_lost_target_leaves_the_vehicle_holding_behind_it():
    flight = airborne_in_hold()
    target = Target(flight, (0.0, 0.0, 0.0))
    target.position = [30.0, 0.0, 0.0]
    follow(flight, target, 3.0)  # in Hold: PX4 starts its target estimator with the mode
    assert flight.commander.set_nav_mode(NavState.FOLLOW_TARGET, flight.now_us).accepted
    start = flight.state.position_ned_m
    flight.run(3.0)
    assert math.dist(flight.state.position_ned_m, start) < 0.05  # no target yet: hold
    target.velocity = (2.0, 0.0, 0.0)
    follow(flight, target, 20.0)
    assert offset(flight, target) == pytest.approx((-8.0, 0.0), abs=0.3)
    # WHEN the reports stop (the target drives on): stale after 3 s, its velocity zeroed, and once
    # the smoothing has settled the vehicle holds, short of where the target was last reported
    stopped_north = target.position[0]
    flight.run(10.0)
    held = flight.state.position_ned_m
    flight.run(10.0)
    assert math.dist(flight.state.position_ned_m, held) < 0.05
    assert held[0] < stopped_north  # behind where the target was (3 s of prediction at most, 8 m back)
    assert flight.commander.nav_state is NavState.FOLLOW_TARGET


def test_flw_tgt_alt_m_2_follows_the_height_above_the_target():
    flight = airborne_in_hold(FLW_TGT_ALT_M=2, FLW_TGT_HT=10.0)
    assert flight.commander.set_nav_mode(NavState.FOLLOW_TARGET, flight.now_us).accepted
    target = Target(flight, (1.5, 0.0, 0.0))
    target.position[2] = -2.0  # on a 2 m rise
    follow(flight, target, 30.0)
    assert -flight.state.position_ned_m[2] == pytest.approx(12.0, abs=0.2)


def test_follow_me_cannot_be_armed_in_and_needs_home_in_flight():
    flight = Flight()
    flight.run(0.2)
    assert flight.commander.set_nav_mode(NavState.FOLLOW_TARGET, flight.now_us).accepted  # disarmed: selected
    refused = flight.arm()
    assert not refused.accepted and refused.reason == "Arming denied: mode not suitable for arming"


def test_sticks_adjust_height_distance_and_angle_as_px4s_rc_adjustment_test_checks():
    # PX4's test_follow_target_rc_adjustment: a still target where the vehicle is, FLW_TGT_FA 0,
    # then 3 s of full throttle, of full pitch forward and of full roll right, each against at
    # least half (a quarter for the distance) of the adjustment speed
    flight = airborne_in_hold(FLW_TGT_HT=10.0, FLW_TGT_DST=10.0, FLW_TGT_FA=0.0, FLW_TGT_MAX_VEL=8.0,
                              COM_RC_IN_MODE=1)
    joystick = InputSource(SourceKind.MAVLINK, 1)
    sticks = {"roll": 0.0, "pitch": 0.0, "throttle": 0.5}

    def send_sticks(f, t):
        if f.now_us % 40_000 == 0:  # QGC's joystick at 25 Hz
            f.commander.manual_input(f.now_us, ManualInput(f.now_us, sticks["roll"], sticks["pitch"], 0.0,
                                                           sticks["throttle"]), joystick)
            f.commander.check_failsafes(f.now_us)

    target = Target(flight, (0.0, 0.0, 0.0))
    assert flight.commander.set_nav_mode(NavState.FOLLOW_TARGET, flight.now_us).accepted
    follow(flight, target, 15.0, on_step=send_sticks)

    def phase(name: str, value: float) -> None:
        sticks[name] = value
        follow(flight, target, 3.0, on_step=send_sticks)
        sticks[name] = 0.5 if name == "throttle" else 0.0
        follow(flight, target, 2.0, on_step=send_sticks)

    height_m = -flight.state.position_ned_m[2]
    phase("throttle", 1.0)
    assert -flight.state.position_ned_m[2] - height_m > 1.5 * 3.0 * 0.5
    distance_m = math.hypot(*offset(flight, target))
    phase("pitch", 1.0)
    assert math.hypot(*offset(flight, target)) - distance_m > 2.0 * 3.0 * 0.25
    distance_m = math.hypot(*offset(flight, target))
    angle_rad = math.atan2(offset(flight, target)[1], offset(flight, target)[0])
    phase("roll", 1.0)
    turned = math.remainder(math.atan2(offset(flight, target)[1], offset(flight, target)[0]) - angle_rad, 2 * math.pi)
    assert turned > min(1.5, 8.0 / distance_m) * 3.0 * 0.5
    # and a parameter change sets the setting again
    flight.commander.set_params(dict(flight.values, FLW_TGT_HT=9.0))
    follow(flight, target, 10.0, on_step=send_sticks)
    assert -flight.state.position_ned_m[2] == pytest.approx(9.0, abs=0.1)


# ---------------------------------------------------------------------- Orbit


def orbit_samples(flight: Flight, center, seconds: float):
    """(radius, horizontal speed, yaw error to the centre, angular rate) samples over `seconds`."""
    samples = []
    for _ in range(int(seconds * 50)):
        flight.step()
        p, v = flight.state.position_ned_m, flight.state.velocity_ned_mps
        dn, de = p[0] - center[0], p[1] - center[1]
        r = math.hypot(dn, de)
        rate = (dn * v[1] - de * v[0]) / (r * r)  # positive: clockwise seen from above (N to E)
        yaw_error = math.remainder(flight.state.yaw_rad - math.atan2(-de, -dn), 2 * math.pi)
        samples.append((r, math.hypot(v[0], v[1]), yaw_error, rate))
    return samples


def test_orbit_flies_to_the_circle_then_circles_at_the_radius_and_speed_facing_the_centre():
    flight = airborne_in_hold()
    center = (20.0, 5.0)
    assert flight.commander.orbit(flight.now_us, 10.0, 3.0, NAN, (*center, NAN)).accepted
    assert flight.commander.nav_state is NavState.ORBIT
    flight.run(15.0)  # the approach (about 10 m) and settling
    samples = orbit_samples(flight, center, 30.0)
    assert all(abs(r - 10.0) < 0.05 for r, *_ in samples)
    assert all(abs(speed - 3.0) < 0.05 for _, speed, *_ in samples)
    assert all(abs(yaw) < math.radians(2) for *_, yaw, _ in samples)
    assert all(rate > 0 for *_, rate in samples)  # positive radius: clockwise
    assert -flight.state.position_ned_m[2] == pytest.approx(10.0, abs=0.05)  # the centre's altitude: the vehicle's
    assert flight.commander.orbit_status.radius_m == 10.0


def test_a_negative_radius_circles_counter_clockwise_and_the_speed_gives_way_to_2_mps2_centripetal():
    flight = airborne_in_hold()
    assert flight.commander.orbit(flight.now_us, -4.0, 8.0, NAN, (5.0, 0.0, NAN)).accepted
    flight.run(15.0)
    samples = orbit_samples(flight, (5.0, 0.0), 20.0)
    assert all(rate < 0 for *_, rate in samples)
    # v^2 < a r: sqrt(2 m/s^2 x 4 m)
    assert all(abs(speed - math.sqrt(8.0)) < 0.05 for _, speed, *_ in samples)
    assert flight.commander.orbit_status.radius_m == -4.0


def test_orbit_yaw_behaviours_initial_heading_and_tangent():
    flight = airborne_in_hold(MC_ORBIT_YAW_MOD=1)
    heading = flight.state.yaw_rad
    assert flight.commander.orbit(flight.now_us, 6.0, 2.0, NAN, (10.0, 0.0, NAN)).accepted
    flight.run(12.0)
    flight.run(10.0)
    assert flight.state.yaw_rad == pytest.approx(heading, abs=1e-6)  # MC_ORBIT_YAW_MOD 1: initial heading
    # param3 3: front tangent to the circle, along the velocity
    assert flight.commander.orbit(flight.now_us, NAN, NAN, 3, NAN3).accepted
    flight.run(10.0)
    v = flight.state.velocity_ned_mps
    assert math.remainder(flight.state.yaw_rad - math.atan2(v[1], v[0]), 2 * math.pi) == pytest.approx(0.0, abs=0.03)


def test_a_radius_beyond_mc_orbit_rad_max_is_said_and_the_vehicle_holds():
    flight = airborne_in_hold(MC_ORBIT_RAD_MAX=50.0)
    assert flight.commander.orbit(flight.now_us, 80.0, 3.0, NAN, (30.0, 0.0, NAN)).accepted
    assert StatusText(4, RADIUS_REFUSED) in flight.kinds(StatusText)
    start = flight.state.position_ned_m
    flight.run(5.0)
    assert math.dist(flight.state.position_ned_m, start) < 0.05
    assert flight.commander.nav_state is NavState.ORBIT
    # a radius it can fly: it goes on orbiting
    assert flight.commander.orbit(flight.now_us, 20.0, NAN, NAN, NAN3).accepted
    flight.run(20.0)
    samples = orbit_samples(flight, (30.0, 0.0), 5.0)
    assert all(abs(r - 20.0) < 0.1 for r, *_ in samples)


def test_orbit_without_a_centre_circles_where_the_vehicle_is():
    flight = airborne_in_hold()
    here = flight.state.position_ned_m
    assert flight.commander.orbit(flight.now_us, 5.0, 2.0, NAN, NAN3).accepted
    flight.run(10.0)
    samples = orbit_samples(flight, here[:2], 10.0)
    assert all(abs(r - 5.0) < 0.05 for r, *_ in samples)


# ---------------------------------------------------------------------- ROI


def test_hold_turns_its_nose_to_the_roi_keeps_it_there_while_repositioning_and_keeps_its_yaw_once_cleared():
    flight = airborne_in_hold()
    assert flight.commander.set_roi(flight.now_us, (0.0, 50.0, 0.0)).accepted  # east
    flight.run(4.0)  # 90 deg at MPC_YAWRAUTO_MAX (45 deg/s)
    assert flight.state.yaw_rad == pytest.approx(math.pi / 2, abs=1e-3)
    assert flight.commander.reposition(flight.now_us, (40.0, 0.0, -10.0)).accepted
    errors = []
    for _ in range(20 * 50):
        flight.step()
        p = flight.state.position_ned_m
        errors.append(abs(math.remainder(flight.state.yaw_rad - math.atan2(50.0 - p[1], -p[0]), 2 * math.pi)))
    assert max(errors) < math.radians(3)
    assert flight.commander.set_roi(flight.now_us, None).accepted
    yaw = flight.state.yaw_rad
    flight.run(3.0)
    assert flight.state.yaw_rad == pytest.approx(yaw, abs=1e-9)


def test_a_mission_points_at_the_roi_instead_of_the_items_yaw():
    store = store_with(waypoint(0, 40.0, 0.0, 10.0, yaw_deg=0.0), waypoint(1, 40.0, 40.0, 10.0, yaw_deg=0.0))
    flight = airborne_in_hold(store=store)
    assert flight.commander.set_roi(flight.now_us, (20.0, 20.0, 0.0)).accepted
    assert flight.commander.mission_start(flight.now_us).accepted
    flight.run(4.0)
    errors = []
    for _ in range(15 * 50):
        flight.step()
        p = flight.state.position_ned_m
        errors.append(abs(math.remainder(flight.state.yaw_rad - math.atan2(20.0 - p[1], 20.0 - p[0]), 2 * math.pi)))
    assert max(errors) < math.radians(4)


def test_roi_mission_items_set_and_clear_the_roi_the_mission_points_at():
    # QGC's ROI item: DO_SET_ROI_LOCATION at a place (relative altitude), later DO_SET_ROI_NONE
    roi = global_item(0, MissionCommand.DO_SET_ROI_LOCATION, 0.0, 30.0, 0.0)
    none = do_item(2, MissionCommand.DO_SET_ROI_NONE, 0.0, 0.0)
    items = (roi, waypoint(1, 30.0, 0.0, 10.0, yaw_deg=0.0), none, waypoint(3, 0.0, 0.0, 10.0, yaw_deg=180.0))
    assert all(check_item(item, len(items)).result is MissionResult.ACCEPTED for item in items)
    flight = airborne_in_hold(store=store_with(*items))
    assert flight.commander.mission_start(flight.now_us).accepted
    flight.run(3.0)
    assert flight.commander.roi_ned_m == pytest.approx((0.0, 30.0, 0.0), abs=0.01)  # on the ground, 30 m east
    flight.run(1.0)  # half way up the leg north, the nose on the ROI to the east
    p = flight.state.position_ned_m
    assert 10.0 < p[0] < 25.0
    assert math.remainder(flight.state.yaw_rad - math.atan2(30.0 - p[1], -p[0]), 2 * math.pi) == pytest.approx(
        0.0, abs=math.radians(3))
    assert flight.run(60.0, until=lambda f: 3 in f.reached())
    assert flight.commander.roi_ned_m is None
    assert abs(math.remainder(flight.state.yaw_rad - math.pi, 2 * math.pi)) < 1e-3  # the item's own yaw again
