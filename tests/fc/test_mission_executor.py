"""Mission execution end to end on the toy vehicle: the paper's plan, every item type, the frames,
jumps, speed changes, and plans changed under a flying vehicle.

Items are built as a GCS uploads them (MISSION_ITEM_INT: degE7 for global frames, converted from
metres with LocalProjection; metres * 1e4 for LOCAL_NED) into a real MissionStore.
"""

import dataclasses
import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from slidequad_fc.modes import NavState
from slidequad_fc.events import ActuatorSet, Disarmed, MissionCurrentChanged, MissionItemReached, Severity, StatusText
from slidequad_fc.geodesy import LocalProjection
from slidequad_fc.land_detector import LandedState
from slidequad_fc.mission_executor import MissionState, item_position_ned
from slidequad_fc.mission_items import MissionItem
from slidequad_fc.trajectories import PAPER_WAYPOINTS_M
from tests.fc.toy_flight import HOME, Flight, ToyVehicle, do_item, global_item, local_item, store_with, waypoint

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
TAKEOFF, LAND, RTL = mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
LOITER_TIME, WAYPOINT = mavlink.MAV_CMD_NAV_LOITER_TIME, mavlink.MAV_CMD_NAV_WAYPOINT
GROUND_SPEED = mavlink.SPEED_TYPE_GROUNDSPEED


def mission_flight(*items, vehicle=None, **overrides) -> Flight:
    """Armed on the ground at home in MISSION mode with `items` as the plan."""
    flight = Flight(store=store_with(*items), vehicle=vehicle, **overrides)
    flight.run(0.2)
    assert flight.commander.set_nav_mode(NavState.MISSION, flight.now_us).accepted
    assert flight.arm().accepted
    return flight


def finished(flight: Flight) -> bool:
    return flight.commander.mission_status()[0] is MissionState.COMPLETE


def state_at(flight: Flight, t_s: float):
    return min(flight.trace, key=lambda row: abs(row[0] - t_s))[1]


def distance_to_segment(p, a, b) -> float:
    ab = [y - x for x, y in zip(a, b)]
    ap = [y - x for x, y in zip(a, p)]
    s = max(0.0, min(1.0, sum(x * y for x, y in zip(ap, ab)) / sum(c * c for c in ab)))
    return math.dist(p, [x + s * c for x, c in zip(a, ab)])


def takeoff_item(seq: int, alt_m: float):
    return global_item(seq, TAKEOFF, alt_m=alt_m)


# ---------------------------------------------------------------------- whole missions


def test_the_papers_four_waypoints_fly_in_order_from_the_ground_and_end_holding():
    # GIVEN the paper's waypoints relative to home as GLOBAL_RELATIVE_ALT_INT items
    ned = [(north, east, -up) for north, east, up in PAPER_WAYPOINTS_M]
    flight = mission_flight(*[waypoint(seq, n, e, -d) for seq, (n, e, d) in enumerate(ned)])
    # WHEN the mission runs from the ground
    assert flight.run(60.0, until=finished)
    # THEN each waypoint was reached in order, with the vehicle inside its acceptance cylinder
    # (NAV_ACC_RAD across, NAV_MC_ALT_RAD up and down: PX4's test), current items announced,
    assert flight.reached() == [0, 1, 2, 3]
    assert [e.seq for e in flight.kinds(MissionCurrentChanged)] == [1, 2, 3]
    for t_s, point in zip(flight.times(MissionItemReached), ned):
        position = state_at(flight, t_s).position_ned_m
        assert math.dist(position[:2], point[:2]) <= 0.5 and abs(position[2] - point[2]) <= 0.5
    # the flight began with a vertical climb to the first waypoint's altitude (1 m),
    climb = [s.position_ned_m for _, s, _ in flight.trace if s.position_ned_m[2] > -0.95]
    assert max(math.hypot(p[0], p[1]) for p in climb) < 0.02
    # the setpoint then stayed on the legs between the waypoints except where it rounded the
    # passed ones (no hold time: PX4 flies through them; the arc stays inside the 0.5 m corner
    # radius, 0.21 m from the legs at these 90 deg corners), and on the straight parts exactly
    # (1 cm: degE7 rounding)
    legs = list(zip([(0.0, 0.0, -1.0)] + ned[:-1], ned))
    for _, _, sp in flight.trace:
        if sp is not None and sp.position_ned_m[2] < -0.999:
            off_m = min(distance_to_segment(sp.position_ned_m, a, b) for a, b in legs)
            corner_m = min(math.dist(sp.position_ned_m, p) for p in ned[:-1])
            assert off_m < 0.01 or (corner_m <= 0.5 and off_m < 0.22)
    # and it ends holding on the last waypoint, armed, in MISSION
    flight.run(5.0)
    assert flight.state.position_ned_m == pytest.approx(ned[-1], abs=0.02)
    assert flight.commander.armed and flight.commander.nav_state is NavState.MISSION
    assert StatusText(Severity.INFO, "Mission finished, holding") in flight.events


def test_a_mission_ending_with_a_landing_lands_at_its_position_and_disarms():
    flight = mission_flight(takeoff_item(0, 3.0), waypoint(1, 5.0, 5.0, 3.0),
                            global_item(2, LAND, 8.0, 2.0, 0.0))
    phases = []
    assert flight.run(60.0, until=lambda f: phases.append(f.commander.landed_state) or f.disarmed())
    assert flight.reached() == [0, 1, 2]
    assert flight.state.position_ned_m == pytest.approx((8.0, 2.0, 0.0), abs=0.02)
    assert flight.kinds(Disarmed) == [Disarmed("auto: landed")]
    assert {LandedState.TAKEOFF, LandedState.LANDING} <= set(phases)
    assert finished(flight) or flight.commander.nav_state is NavState.HOLD


def test_a_return_to_launch_item_hands_over_to_rtl_which_lands_at_home():
    flight = mission_flight(takeoff_item(0, 4.0), waypoint(1, 6.0, 0.0, 4.0), global_item(2, RTL),
                            RTL_RETURN_ALT=2.0)
    assert flight.run(40.0, until=lambda f: f.commander.nav_state is NavState.RTL)
    assert flight.reached() == [0, 1, 2]
    start = len(flight.trace)
    assert flight.run(60.0, until=Flight.disarmed)
    # above RTL_RETURN_ALT already: it flew home at 4 m, then landed there
    assert all(s.position_ned_m[2] < -3.9 for _, s, _ in flight.trace[start:] if s.position_ned_m[0] > 0.1)
    assert flight.state.position_ned_m == pytest.approx((0.0, 0.0, 0.0), abs=0.03)


def test_a_takeoff_item_climbs_at_the_current_position_and_never_descends():
    flight = mission_flight(takeoff_item(0, 3.0), takeoff_item(1, 1.0), waypoint(2, 0.0, 2.0, 3.0))
    assert flight.run(30.0, until=finished)
    assert flight.reached() == [0, 1, 2]
    assert max(s.position_ned_m[2] for t, s, _ in flight.trace if t > 3.0) < -2.9
    assert max(math.hypot(*s.position_ned_m[:2]) for t, s, _ in flight.trace if t < 2.5) < 1e-9


# ---------------------------------------------------------------------- items


@pytest.mark.parametrize("repeats, expected", [(2, [0, 1, 2, 1, 2, 1, 2, 4]), (0, [0, 1, 2, 4])])
def test_do_jump_repeats_exactly_the_number_of_times_asked(repeats, expected):
    flight = mission_flight(takeoff_item(0, 2.0), waypoint(1, 2.0, 0.0, 2.0), waypoint(2, 2.0, 2.0, 2.0),
                            do_item(3, mavlink.MAV_CMD_DO_JUMP, 1, repeats), waypoint(4, 0.0, 2.0, 2.0))
    assert flight.run(120.0, until=finished)
    assert flight.reached() == expected  # never 3: a jump is not an item reached (PX4, ArduPilot)
    assert 3 not in [e.seq for e in flight.kinds(MissionCurrentChanged)]  # DO items pass unannounced


def test_mission_start_resets_the_jump_counters_and_starts_at_the_item_asked():
    flight = mission_flight(takeoff_item(0, 2.0), waypoint(1, 2.0, 0.0, 2.0),
                            do_item(2, mavlink.MAV_CMD_DO_JUMP, 1, 1), waypoint(3, 0.0, 2.0, 2.0))
    assert flight.run(60.0, until=finished)
    assert flight.reached() == [0, 1, 1, 3]
    assert flight.commander.mission_start(flight.now_us, 1).accepted
    assert flight.run(60.0, until=finished)
    assert flight.reached() == [0, 1, 1, 3, 1, 1, 3]
    assert not flight.commander.mission_start(flight.now_us, 9).accepted


def test_do_change_speed_sets_the_speed_of_the_next_legs_and_minus_two_restores_it():
    flight = mission_flight(takeoff_item(0, 3.0), do_item(1, mavlink.MAV_CMD_DO_CHANGE_SPEED, GROUND_SPEED, 2.0, -1),
                            waypoint(2, 40.0, 0.0, 3.0),
                            do_item(3, mavlink.MAV_CMD_DO_CHANGE_SPEED, GROUND_SPEED, -2.0, -1),
                            waypoint(4, 80.0, 0.0, 3.0))
    assert flight.run(120.0, until=finished)
    # every item is reported reached with its own seq, the speed changes too (PX4), each as it is
    # done: in the cycle the item before it completes
    assert flight.reached() == [0, 1, 2, 3, 4]
    times = flight.times(MissionItemReached)
    assert times[1] == times[0] and times[3] == times[2]
    speeds_first = [sp.velocity_ned_mps[0] for _, _, sp in flight.trace if sp and 10 < sp.position_ned_m[0] < 30]
    speeds_second = [sp.velocity_ned_mps[0] for _, _, sp in flight.trace if sp and 50 < sp.position_ned_m[0] < 70]
    assert min(speeds_first) == pytest.approx(2.0, abs=0.01) and max(speeds_first) == pytest.approx(2.0, abs=0.01)
    assert min(speeds_second) == pytest.approx(5.0, abs=0.01)


def test_loiter_unlimited_holds_at_its_point_until_the_operator_moves_the_mission_on():
    flight = mission_flight(takeoff_item(0, 2.0), global_item(1, mavlink.MAV_CMD_NAV_LOITER_UNLIM, 3.0, 0.0, 2.0),
                            waypoint(2, 3.0, 3.0, 2.0))
    assert flight.run(30.0, until=lambda f: f.reached() == [0, 1])
    # a minute later it is still there, the mission active on item 1
    flight.run(60.0)
    assert flight.reached() == [0, 1] and flight.store.current_seq == 1
    assert flight.state.position_ned_m == pytest.approx((3.0, 0.0, -2.0), abs=0.05)
    assert flight.commander.mission_status()[0] is MissionState.ACTIVE
    # WHEN the operator makes the next item current THEN it is flown
    assert flight.commander.set_mission_current(flight.now_us, 2).accepted
    assert flight.run(30.0, until=finished) and flight.reached() == [0, 1, 2]


def test_a_delay_holds_where_the_vehicle_is_for_its_time_then_is_reached():
    flight = mission_flight(takeoff_item(0, 2.0), do_item(1, mavlink.MAV_CMD_NAV_DELAY, 4.0, -1.0),
                            waypoint(2, 3.0, 0.0, 2.0))
    assert flight.run(60.0, until=finished)
    assert flight.reached() == [0, 1, 2]
    took_off, delayed, _ = flight.times(MissionItemReached)
    assert delayed - took_off == pytest.approx(4.0, abs=0.05)
    for t, state, _ in flight.trace:
        if took_off + 0.5 <= t < delayed:
            assert math.hypot(*state.position_ned_m[:2]) < 0.02


def test_camera_and_gimbal_items_are_done_at_once_and_reported_reached():
    # GIVEN a survey-like plan with a gimbal pitch, photo start and stop (no camera or gimbal here)
    flight = mission_flight(takeoff_item(0, 2.0), do_item(1, mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, -90.0, 0.0),
                            do_item(2, mavlink.MAV_CMD_IMAGE_START_CAPTURE, 0.0, 1.0), waypoint(3, 3.0, 0.0, 2.0),
                            do_item(4, mavlink.MAV_CMD_IMAGE_STOP_CAPTURE, 0.0, 0.0))
    assert flight.run(60.0, until=finished)
    # THEN each is reached in the cycle of the item before it, and the flight is the waypoints'
    assert flight.reached() == [0, 1, 2, 3, 4]
    times = flight.times(MissionItemReached)
    assert times[0] == times[1] == times[2] and times[3] == times[4]


@pytest.mark.parametrize("command", [LOITER_TIME, WAYPOINT])
def test_loiter_time_and_hold_time_keep_the_vehicle_at_the_point(command):
    # GIVEN a loiter (or a waypoint hold) of 6 s at 4 m north, then a waypoint
    flight = mission_flight(takeoff_item(0, 2.0), global_item(1, command, 4.0, 0.0, 2.0, (6.0, 0.0, 0.0, math.nan)),
                            waypoint(2, 4.0, 3.0, 2.0))
    assert flight.run(60.0, until=finished)
    reached = dict(zip(flight.reached(), flight.times(MissionItemReached)))
    next_current = flight.times(MissionCurrentChanged)[-1]
    # THEN the next item became current 6 s after the point was reached, and it stayed there meanwhile
    assert next_current - reached[1] == pytest.approx(6.0, abs=0.03)
    for t, s, sp in flight.trace:
        if reached[1] <= t < next_current:
            assert sp.position_ned_m == pytest.approx((4.0, 0.0, -2.0), abs=0.01)


def test_waypoint_yaw_is_flown_and_nan_keeps_it():
    flight = mission_flight(waypoint(0, 0.0, 0.0, 2.0, yaw_deg=90.0), waypoint(1, 3.0, 0.0, 2.0))
    assert flight.run(30.0, until=finished)
    flight.run(1.0)
    assert flight.state.yaw_rad == pytest.approx(math.radians(90.0))


def test_a_far_waypoint_is_approached_at_cruise_speed_with_a_bounded_lead():
    # GIVEN a vehicle that accelerates at 1 m/s^2 only (the setpoint would at 3) and a 500 m leg
    flight = mission_flight(takeoff_item(0, 5.0), waypoint(1, 500.0, 0.0, 5.0), vehicle=ToyVehicle(acc_xy_max_mps2=1.0))
    assert flight.run(200.0, until=finished)
    assert flight.reached() == [0, 1]
    leads = [sp.position_ned_m[0] - s.position_ned_m[0] for _, s, sp in flight.trace if sp is not None]
    # THEN the setpoint never ran more than MPC_XY_ERR_MAX ahead (unbounded, it would lead by 8 m
    # when the vehicle reaches cruise: 5 t - 25/6 against t^2 / 2 at t = 5 s)
    assert max(leads) <= 2.0
    assert max(leads) > 1.0  # it did have to wait
    # and the vehicle cruised at MPC_XY_CRUISE in the middle of the leg
    cruise = [s.velocity_ned_mps[0] for _, s, _ in flight.trace if 100.0 < s.position_ned_m[0] < 400.0]
    assert min(cruise) == pytest.approx(5.0, abs=0.02) and max(cruise) == pytest.approx(5.0, abs=0.02)


def test_local_ned_items_are_metres_from_the_origin():
    flight = mission_flight(local_item(0, WAYPOINT, 3.0, -2.0, -2.5), local_item(1, WAYPOINT, 0.0, 4.0, -1.5))
    positions = []
    flight.run(60.0, until=lambda f: positions.append(f.state.position_ned_m) or finished(f))
    assert flight.reached() == [0, 1]
    assert flight.state.position_ned_m == pytest.approx((0.0, 4.0, -1.5), abs=0.02)
    # the first one is passed (no hold time, PX4): within its acceptance radius, not on it
    assert min(math.dist(p, (3.0, -2.0, -2.5)) for p in positions) < 0.5


def test_item_positions_in_each_frame():
    projection = LocalProjection(HOME)
    home_ned = (1.0, 2.0, -1.0)  # home 1 m above the origin
    relative = waypoint(0, 10.0, -5.0, 2.0)
    assert item_position_ned(relative, projection, home_ned) == pytest.approx((10.0, -5.0, -3.0), abs=0.01)
    amsl = global_item(0, WAYPOINT, 10.0, -5.0, HOME.alt_m + 2.0, frame=mavlink.MAV_FRAME_GLOBAL_INT)
    assert item_position_ned(amsl, projection, home_ned) == pytest.approx((10.0, -5.0, -2.0), abs=0.01)
    legacy_amsl = global_item(0, WAYPOINT, 10.0, -5.0, HOME.alt_m + 2.0, frame=mavlink.MAV_FRAME_GLOBAL)
    assert item_position_ned(legacy_amsl, projection, home_ned) == pytest.approx((10.0, -5.0, -2.0), abs=0.01)
    local = local_item(0, WAYPOINT, 10.0, -5.0, -2.0)
    assert item_position_ned(local, projection, home_ned) == (10.0, -5.0, -2.0)
    with pytest.raises(ValueError, match="no position"):
        item_position_ned(do_item(0, mavlink.MAV_CMD_DO_JUMP, 0, 1), projection, home_ned)


# ---------------------------------------------------------------------- current item and plan changes


def line_mission(count: int = 4):
    return [takeoff_item(0, 2.0)] + [waypoint(seq, 4.0 * seq, 0.0, 2.0) for seq in range(1, count)]


def test_set_mission_current_jumps_to_the_item_at_once():
    flight = mission_flight(*line_mission(5))
    assert flight.run(30.0, until=lambda f: f.reached() == [0])
    assert flight.commander.set_mission_current(flight.now_us, 3).accepted
    assert flight.kinds(MissionCurrentChanged)[-1] == MissionCurrentChanged(3)
    assert flight.run(60.0, until=finished)
    assert flight.reached() == [0, 3, 4]
    assert not flight.commander.set_mission_current(flight.now_us, 5).accepted


def test_a_current_item_set_by_the_mission_server_is_followed():
    flight = mission_flight(*line_mission(5))
    assert flight.run(30.0, until=lambda f: f.reached() == [0, 1])
    assert flight.store.set_current(4)
    assert flight.run(60.0, until=finished)
    assert flight.reached() == [0, 1, 4]


def test_a_plan_replaced_in_flight_continues_at_the_same_item_of_the_new_plan():
    # GIVEN a vehicle flying to item 2 of a line plan
    flight = mission_flight(*line_mission(4))
    assert flight.run(30.0, until=lambda f: f.reached() == [0, 1])
    # WHEN a GCS uploads a different plan (which sets the store's current item to 0)
    flight.store.replace(MISSION, [takeoff_item(0, 2.0), waypoint(1, 4.0, 0.0, 2.0), waypoint(2, 4.0, 6.0, 2.0),
                                   waypoint(3, 0.0, 6.0, 2.0)])
    assert flight.run(60.0, until=finished)
    # THEN it went on with item 2 of the new plan, not back to item 0
    assert flight.reached() == [0, 1, 2, 3]
    assert flight.state.position_ned_m == pytest.approx((0.0, 6.0, -2.0), abs=0.02)
    assert flight.store.current_seq == 3


def test_items_edited_in_flight_leave_the_item_under_way_as_it_began_and_count_from_their_next_start():
    # GIVEN a vehicle flying to item 2 (a 1 s hold at 8 m north) of a line plan
    flight = mission_flight(takeoff_item(0, 2.0), waypoint(1, 4.0, 0.0, 2.0), waypoint(2, 8.0, 0.0, 2.0, hold_s=1.0),
                            waypoint(3, 12.0, 0.0, 2.0))
    assert flight.run(30.0, until=lambda f: f.reached() == [0, 1])
    # WHEN a partial write moves items 2 and 3 east, item 2 with a 20 s hold (ArduPilot's replace_cmd,
    # MissionStore.edit)
    flight.store.edit(MISSION, [waypoint(2, 8.0, 6.0, 2.0, hold_s=20.0), waypoint(3, 0.0, 6.0, 2.0)])
    flight.run(0.1)
    # THEN the current item stays 2 and nothing restarts (no "Mission changed")
    assert flight.store.current_seq == 2
    assert not [e for e in flight.kinds(StatusText) if e.text.startswith("Mission changed")]
    assert flight.run(60.0, until=finished)
    # AND item 2 was flown as it began, to 8 m north with its 1 s hold; item 3 as edited, to 6 m east of home
    assert flight.reached() == [0, 1, 2, 3]
    reached_2_s = flight.times(MissionItemReached)[2]
    assert math.dist(state_at(flight, reached_2_s).position_ned_m[:2], (8.0, 0.0)) <= 0.5
    left_2_s = flight.times(MissionCurrentChanged)[-1]  # item 3 became current
    assert flight.kinds(MissionCurrentChanged)[-1] == MissionCurrentChanged(3)
    assert left_2_s - reached_2_s == pytest.approx(1.0, abs=0.05)
    assert flight.state.position_ned_m == pytest.approx((0.0, 6.0, -2.0), abs=0.02)


def test_a_plan_cleared_in_flight_stops_the_mission_and_holds():
    flight = mission_flight(takeoff_item(0, 2.0), waypoint(1, 100.0, 0.0, 2.0))
    assert flight.run(30.0, until=lambda f: f.state.position_ned_m[0] > 20.0)
    cleared_at_m = flight.state.position_ned_m[0]
    flight.store.clear(MISSION)
    flight.run(10.0)
    # it braked from 5 m/s at MPC_ACC_HOR (25/6 m) and holds there
    assert flight.commander.nav_state is NavState.HOLD
    assert flight.state.position_ned_m[0] - cleared_at_m == pytest.approx(25.0 / 6.0, abs=0.3)
    assert flight.state.velocity_ned_mps[0] == pytest.approx(0.0, abs=0.01)
    assert StatusText(Severity.WARNING, "Mission cleared, holding") in flight.events


def test_a_mission_completed_on_the_ground_flies_again_from_the_start():
    flight = mission_flight(takeoff_item(0, 2.0), global_item(1, LAND, 1.0, 0.0, 0.0))
    assert flight.run(60.0, until=Flight.disarmed)
    assert flight.reached() == [0, 1]
    assert flight.commander.nav_state is NavState.HOLD  # disarming leaves the mission
    assert flight.commander.set_nav_mode(NavState.MISSION, flight.now_us).accepted
    assert flight.arm().accepted
    assert flight.run(60.0, until=Flight.disarmed)
    assert flight.reached() == [0, 1, 0, 1]


# ---------------------------------------------------------------------- passing waypoints (PX4 multicopter)


def speed_xy(state) -> float:
    return math.hypot(state.velocity_ned_mps[0], state.velocity_ned_mps[1])


def test_waypoints_in_a_line_are_passed_at_cruise_speed_and_only_the_last_is_stopped_on():
    # GIVEN five waypoints 20 m apart due north at 10 m, none with a hold time (PX4's straight
    #       mission test: more than 4 m/s along it)
    flight = mission_flight(takeoff_item(0, 10.0), *[waypoint(seq, 20.0 * seq, 0.0, 10.0) for seq in range(1, 6)])
    assert flight.run(120.0, until=finished)
    assert flight.reached() == [0, 1, 2, 3, 4, 5]
    times = flight.times(MissionItemReached)
    # THEN the vehicle went through every intermediate waypoint at more than 4 m/s (MPC_XY_CRUISE 5)
    for t_s in times[1:5]:
        assert speed_xy(state_at(flight, t_s)) > 4.0
    # and never slowed below that between the first and the last of them,
    assert min(speed_xy(s) for t, s, _ in flight.trace if times[1] <= t <= times[4]) > 4.0
    # while it stopped on the last one
    flight.run(3.0)
    assert flight.state.position_ned_m == pytest.approx((100.0, 0.0, -10.0), abs=0.02)
    assert speed_xy(flight.state) < 0.01


@pytest.mark.parametrize("traj_p", [0.5, 1.0])
def test_a_corner_is_passed_no_faster_than_the_turn_allows(traj_p):
    # GIVEN a 90 deg corner at (30, 0) with a 2 m acceptance radius between two 30 m legs at 5 m
    flight = mission_flight(takeoff_item(0, 5.0), waypoint(1, 30.0, 0.0, 5.0, radius_m=2.0),
                            waypoint(2, 30.0, 30.0, 5.0), MPC_XY_TRAJ_P=traj_p)
    assert flight.run(120.0, until=finished)
    assert flight.reached() == [0, 1, 2]
    # THEN the setpoint went round at PX4's corner speed sqrt(MPC_ACC_HOR * MPC_XY_TRAJ_P * R * tan(45 deg))
    v_corner = math.sqrt(3.0 * traj_p * 2.0 * 1.0)
    near = [sp for _, _, sp in flight.trace if sp is not None and math.dist(sp.position_ned_m[:2], (30.0, 0.0)) < 2.0]
    assert near and max(math.hypot(*sp.velocity_ned_mps[:2]) for sp in near) == pytest.approx(v_corner, rel=1e-6)
    assert min(math.hypot(*sp.velocity_ned_mps[:2]) for sp in near) == pytest.approx(v_corner, rel=0.02)
    # the vehicle never stopped there and was inside the acceptance radius when it was reached,
    reached_at = flight.times(MissionItemReached)[1]
    vehicle = state_at(flight, reached_at)
    assert math.dist(vehicle.position_ned_m[:2], (30.0, 0.0)) <= 2.01 and speed_xy(vehicle) > 0.8 * v_corner  # 1 cm: degE7
    # and the setpoint's path never cut further inside than its arc (R (1 - sin 45) / cos 45 from the corner)
    assert min(math.dist(sp.position_ned_m[:2], (30.0, 0.0)) for sp in near) == pytest.approx(
        2.0 * (1.0 - math.sqrt(0.5)) / math.sqrt(0.5), abs=0.02)


def test_a_hold_time_a_loiter_and_the_point_before_a_takeoff_are_stopped_on():
    # GIVEN waypoints that say to stop (a hold time), a loiter, and one a delay follows
    flight = mission_flight(takeoff_item(0, 5.0), waypoint(1, 10.0, 0.0, 5.0, hold_s=1.0),
                            global_item(2, LOITER_TIME, 20.0, 0.0, 5.0, (1.0, 0.0, 0.0, math.nan)),
                            waypoint(3, 30.0, 0.0, 5.0), do_item(4, mavlink.MAV_CMD_NAV_DELAY, 1.0, -1.0),
                            waypoint(5, 40.0, 0.0, 5.0))
    assert flight.run(120.0, until=finished)
    assert flight.reached() == [0, 1, 2, 3, 4, 5]
    # THEN the setpoint stood still on each of them when it was reached
    for seq, point in ((1, (10.0, 0.0, -5.0)), (2, (20.0, 0.0, -5.0)), (3, (30.0, 0.0, -5.0))):
        t_s = dict(zip(flight.reached(), flight.times(MissionItemReached)))[seq]
        setpoint = min(flight.trace, key=lambda row: abs(row[0] - t_s))[2]
        assert setpoint.position_ned_m == pytest.approx(point, abs=0.01)
        assert setpoint.velocity_ned_mps == (0.0, 0.0, 0.0)


def test_items_done_at_once_between_two_waypoints_do_not_stop_the_vehicle():
    # GIVEN a speed change between two waypoints in a line
    flight = mission_flight(takeoff_item(0, 5.0), waypoint(1, 30.0, 0.0, 5.0),
                            do_item(2, mavlink.MAV_CMD_DO_CHANGE_SPEED, GROUND_SPEED, 3.0), waypoint(3, 60.0, 0.0, 5.0))
    assert flight.run(120.0, until=finished)
    times = dict(zip(flight.reached(), flight.times(MissionItemReached)))
    # THEN waypoint 1 was passed at cruise speed and the vehicle then slowed to 3 m/s without stopping
    assert speed_xy(state_at(flight, times[1])) > 4.0
    assert min(speed_xy(s) for t, s, _ in flight.trace if times[1] <= t <= times[1] + 3.0) > 2.9
    assert speed_xy(state_at(flight, times[1] + 4.0)) == pytest.approx(3.0, abs=0.05)


def test_an_actuator_set_is_done_at_once_between_two_passed_waypoints_and_hands_on_its_values():
    # GIVEN an actuator set between two waypoints in a line: actuators 1, 2 in param1, param2, 3, 4
    #       unset (NaN), 5 in x (1e-7 units, PX4's scale), 6 unset (INT32_MAX), set index 0 in z
    set_actuator = dataclasses.replace(do_item(2, mavlink.MAV_CMD_DO_SET_ACTUATOR, 0.5, -1.0, math.nan),
                                       param4=math.nan, x=-2_500_000, y=2**31 - 1, z=0.0)
    flight = mission_flight(takeoff_item(0, 5.0), waypoint(1, 30.0, 0.0, 5.0), set_actuator,
                            waypoint(3, 60.0, 0.0, 5.0))
    assert flight.run(120.0, until=finished)
    # THEN it was reached in the same cycle as the waypoint before it, which was passed at cruise speed
    assert flight.reached() == [0, 1, 2, 3]
    times = flight.times(MissionItemReached)
    assert times[1] == times[2] and speed_xy(state_at(flight, times[1])) > 4.0
    # AND its values went out once, for the board's "Peripheral via Actuator Set" outputs
    (event,) = flight.kinds(ActuatorSet)
    assert event.index == 0 and event.values[:2] == (0.5, -1.0) and event.values[4] == -0.25
    assert all(math.isnan(v) for v in (event.values[2], event.values[3], event.values[5]))


def test_a_component_arm_disarm_item_disarms_once_landed_and_is_refused_in_the_air():
    # PX4 flies the item as the command: in the air a disarm is refused (and the plan goes on), after
    # the landing it disarms
    disarm = MissionItem(0, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1,
                         0.0, 0.0, 0.0, 0.0, 0, 0, 0.0)
    items = [global_item(0, mavlink.MAV_CMD_NAV_TAKEOFF, alt_m=3.0), dataclasses.replace(disarm, seq=1),
             global_item(2, mavlink.MAV_CMD_NAV_LAND), dataclasses.replace(disarm, seq=3)]
    flight = Flight(store_with(*items), COM_DISARM_LAND=-1.0)  # no auto-disarm: the item does it
    flight.run(0.2)
    assert flight.commander.set_nav_mode(NavState.MISSION, flight.now_us).accepted
    assert flight.arm().accepted
    assert flight.run(60.0, until=lambda f: f.disarmed())
    texts = [e.text for e in flight.kinds(StatusText)]
    assert "Disarm denied: vehicle in air" in texts
    assert flight.reached() == [0, 1, 2, 3] and flight.state.position_ned_m[2] == pytest.approx(0.0, abs=0.01)
