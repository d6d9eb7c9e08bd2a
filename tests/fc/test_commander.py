"""Commander and land detector: arming checks, home, the modes flown end to end on a toy vehicle.

The toy (toy_flight.py) follows the setpoint like a position loop would and rests on the ground,
and the real LandDetector judges it from its thrust, so takeoffs, touchdowns and auto-disarms
happen as they would in flight. One closed-loop flight on the full SITL runtime closes the file.
"""

import dataclasses
import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from slidequad_fc.commander import Commander
from slidequad_fc.modes import REQUIRES_POSITION, NavState
from slidequad_fc.events import Disarmed, HomeChanged, Landed, MissionItemReached, Severity, StatusText
from slidequad_fc.geodesy import GeodeticPoint
from slidequad_fc.land_detector import FlightPhase, LandDetector, LandedState, landed_state_of
from slidequad_fc.mission_executor import MissionState
from slidequad_fc.messages import VehicleState
from slidequad_fc.mission_items import MissionStore
from tests.fc.toy_flight import G, HOME, MASS_KG, VALID, Flight, params, store_with, waypoint

HOVER_N = MASS_KG * G


def airborne(altitude_m: float = 3.0, **overrides) -> Flight:
    """A flight armed on the ground at home and taken off to `altitude_m`, holding."""
    flight = Flight(**overrides)
    flight.run(0.2)
    assert flight.arm().accepted
    assert flight.commander.takeoff(flight.now_us, altitude_m).accepted
    assert flight.run(30.0, until=lambda f: f.commander.nav_state is NavState.HOLD)
    return flight


def vertical_speed(flight: Flight, t0_s: float, t1_s: float) -> float:
    samples = [s for t, s, _ in flight.trace if t0_s <= t <= t1_s]
    return (samples[-1].position_ned_m[2] - samples[0].position_ned_m[2]) / (t1_s - t0_s)


# ---------------------------------------------------------------------- arming


@pytest.mark.parametrize("field, words", [("attitude_valid", "attitude"), ("velocity_valid", "velocity"),
                                          ("position_valid", "position")])
def test_arming_is_refused_with_a_reason_while_the_estimate_is_not_valid(field, words):
    # GIVEN a vehicle on the ground whose estimator lacks one validity flag
    flight = Flight()
    flight.run(0.2)
    status = dataclasses.replace(VALID, **{field: False})
    # WHEN arming is asked
    result = flight.commander.arm(flight.now_us, flight.state, status)
    # THEN it is refused, saying which estimate, and nothing runs
    assert not result.accepted and words in result.reason
    assert not flight.commander.armed and flight.commander.home is None
    assert flight.commander.update(flight.now_us, flight.state, True) is None
    # and forcing skips the checks
    assert flight.commander.arm(flight.now_us, flight.state, status, force=True).accepted


def test_arming_twice_and_arming_in_the_air_are_refused():
    flight = airborne()
    result = flight.arm()
    assert not result.accepted and "already armed" in result.reason
    # a vehicle the land detector sees flying cannot be armed (after a forced disarm in the air)
    assert flight.commander.disarm(flight.now_us, force=True).accepted
    flight.commander.update(flight.now_us, flight.state, False)
    result = flight.arm()
    assert not result.accepted and "not landed" in result.reason


def test_disarming_in_the_air_needs_force():
    flight = airborne()
    result = flight.commander.disarm(flight.now_us)
    assert not result.accepted and "in air" in result.reason and flight.commander.armed
    assert flight.commander.disarm(flight.now_us, force=True).accepted
    assert flight.kinds(Disarmed)[-1] == Disarmed("forced in air")
    assert flight.commander.nav_state is NavState.HOLD


def test_arming_takes_home_from_the_estimate_unless_it_was_set_explicitly():
    # GIVEN a vehicle sitting 3 m north, 4 m east of the estimator origin
    flight = Flight()
    flight.vehicle.position = [3.0, 4.0, 0.0]
    flight.run(0.2)
    # WHEN it arms
    assert flight.arm().accepted
    # THEN home is where it sits, in both frames, and the telemetry layer is told
    home = flight.commander.home
    assert home.position_ned_m == pytest.approx((3.0, 4.0, 0.0)) and not home.manual
    assert flight.commander.home_geodetic.lat_deg == pytest.approx(HOME.lat_deg + 3.0 / 111_200, abs=1e-6)
    assert flight.kinds(HomeChanged)[-1] == HomeChanged(home)
    # WHEN home is set by command and the vehicle re-arms elsewhere
    assert flight.commander.disarm(flight.now_us).accepted
    assert flight.commander.set_home(flight.now_us, HOME).accepted
    flight.vehicle.position = [10.0, 0.0, 0.0]
    flight.run(0.2)
    assert flight.arm().accepted
    # THEN the commanded home sticks
    assert flight.commander.home.manual and flight.commander.home_ned_m == pytest.approx((0.0, 0.0, 0.0))
    # and "use current location" puts it where the estimate says the vehicle is
    assert flight.commander.set_home(flight.now_us).accepted
    assert flight.commander.home_ned_m == pytest.approx((10.0, 0.0, 0.0))


def texts(flight: Flight) -> list[str]:
    return [e.text for e in flight.kinds(StatusText)]


def test_an_armed_vehicle_that_never_takes_off_disarms_after_com_disarm_prflt():
    flight = Flight(COM_DISARM_PRFLT=3.0)
    flight.run(0.2)
    armed_at_s = flight.t_s
    assert flight.arm().accepted
    assert flight.run(10.0, until=Flight.disarmed)
    assert flight.t_s - armed_at_s == pytest.approx(3.0, abs=0.05)
    assert flight.kinds(Disarmed) == [Disarmed("auto: no takeoff")]
    assert "Disarmed by auto preflight disarming" in texts(flight)  # PX4's words


def test_a_negative_com_disarm_prflt_never_disarms_a_vehicle_on_the_ground():
    flight = Flight(COM_DISARM_PRFLT=-1.0)
    flight.run(0.2)
    assert flight.arm().accepted
    assert not flight.run(20.0, until=Flight.disarmed)


# ---------------------------------------------------------------------- modes


def test_takeoff_while_disarmed_is_taken_as_the_mode_and_climbs_once_armed():
    # GIVEN a vehicle on the ground, told to take off to 3 m while disarmed (QGC's PX4 takeoff)
    flight = Flight()
    flight.run(0.2)
    assert flight.commander.takeoff(flight.now_us, 3.0).accepted
    # THEN it is in TAKEOFF and nothing moves
    assert flight.commander.nav_state is NavState.TAKEOFF and not flight.commander.armed
    flight.run(2.0)
    assert flight.state.position_ned_m == (0.0, 0.0, 0.0)
    # WHEN it is armed, THEN it climbs to the stored altitude
    armed_s = flight.t_s
    assert flight.arm().accepted
    phases = []
    assert flight.run(20.0, until=lambda f: phases.append(f.commander.landed_state)
                      or f.commander.nav_state is NavState.HOLD)
    # THEN it climbed straight up at MPC_TKO_SPEED, reported TAKEOFF while climbing, holds at 3 m
    assert max(math.hypot(*s.position_ned_m[:2]) for _, s, _ in flight.trace) < 1e-9
    assert vertical_speed(flight, armed_s + 1.0, armed_s + 1.6) == pytest.approx(-1.5, abs=0.05)
    assert LandedState.TAKEOFF in phases
    flight.run(3.0)
    assert flight.state.position_ned_m[2] == pytest.approx(-3.0, abs=0.02)
    assert flight.commander.landed_state is LandedState.IN_AIR


def test_takeoff_without_an_altitude_climbs_mis_takeoff_alt_above_where_it_starts():
    # GIVEN home set 2 m below where the vehicle rests, MIS_TAKEOFF_ALT 4 m
    flight = Flight(MIS_TAKEOFF_ALT=4.0)
    flight.run(0.2)
    assert flight.commander.set_home(flight.now_us, GeodeticPoint(HOME.lat_deg, HOME.lon_deg, HOME.alt_m - 2.0)).accepted
    assert flight.commander.takeoff(flight.now_us).accepted  # MAVSDK's takeoff: every param NaN
    # WHEN armed
    assert flight.arm().accepted
    assert flight.run(20.0, until=lambda f: f.commander.nav_state is NavState.HOLD)
    flight.run(3.0)
    # THEN it holds 4 m above where it took off (not above home), and said so as PX4 does
    assert flight.state.position_ned_m[2] == pytest.approx(-4.0, abs=0.02)
    assert "Using default takeoff altitude: 4.0 m" in texts(flight)


def test_takeoff_in_the_air_climbs_to_a_higher_altitude_and_holds_below_it():
    flight = airborne(3.0)
    # a lower takeoff altitude is not flown down to: PX4's "Already higher than takeoff altitude"
    assert flight.commander.takeoff(flight.now_us, 1.0).accepted
    assert flight.run(5.0, until=lambda f: f.commander.nav_state is NavState.HOLD)
    flight.run(3.0)
    assert flight.state.position_ned_m[2] == pytest.approx(-3.0, abs=0.02)
    critical = [e.text for e in flight.kinds(StatusText) if e.severity is Severity.CRITICAL]
    assert critical == ["Already higher than takeoff altitude"]
    # a higher one is climbed to
    assert flight.commander.takeoff(flight.now_us, 5.0).accepted
    assert flight.run(10.0, until=lambda f: f.commander.nav_state is NavState.HOLD)
    flight.run(3.0)
    assert flight.state.position_ned_m[2] == pytest.approx(-5.0, abs=0.02)


def test_a_takeoff_in_loiter_climbs_without_leaving_it():
    # GIVEN a vehicle armed on the ground in LOITER (ArduCopter's user takeoff there)
    flight = Flight()
    flight.run(0.2)
    assert not flight.commander.takeoff(flight.now_us, 3.0, in_hold=True).accepted  # disarmed: no
    assert flight.commander.set_nav_mode(NavState.LOITER, flight.now_us).accepted
    assert flight.arm().accepted
    # WHEN it takes off in the mode
    assert flight.commander.takeoff(flight.now_us, 3.0, in_hold=True).accepted
    phases = []
    for _ in range(400):  # 8 s
        flight.step()
        phases.append(flight.commander.landed_state)
    # THEN it climbed (reported as taking off), holds 3 m, and stayed in LOITER throughout
    assert LandedState.TAKEOFF in phases and flight.commander.landed_state is LandedState.IN_AIR
    assert flight.state.position_ned_m[2] == pytest.approx(-3.0, abs=0.02)
    assert flight.commander.nav_state is NavState.LOITER


def test_land_descends_at_the_land_speed_touches_down_and_disarms_after_com_disarm_land():
    # GIVEN a vehicle holding 4 m up, 2 m from where it took off
    flight = airborne(4.0)
    assert flight.commander.reposition(flight.now_us, (2.0, 0.0, math.nan)).accepted
    flight.run(5.0)
    # WHEN it is told to land
    start_s = flight.t_s
    assert flight.commander.land(flight.now_us).accepted
    assert flight.commander.landed_state is LandedState.LANDING
    assert flight.run(30.0, until=lambda f: f.kinds(Landed))
    landed_s = flight.t_s
    assert flight.run(10.0, until=Flight.disarmed)
    # THEN it came down at MPC_LAND_SPEED where it was, was detected landed, and disarmed 2 s later
    assert vertical_speed(flight, start_s + 2.0, start_s + 4.0) == pytest.approx(0.7, abs=0.02)
    assert flight.state.position_ned_m == pytest.approx((2.0, 0.0, 0.0), abs=0.02)
    assert landed_s - start_s == pytest.approx(4.0 / 0.7, abs=2.0)
    assert flight.t_s - landed_s == pytest.approx(2.0, abs=0.05)
    assert flight.kinds(Disarmed) == [Disarmed("auto: landed")]
    assert "Disarmed by landing" in texts(flight)  # PX4's words
    assert flight.commander.landed_state is LandedState.ON_GROUND
    assert flight.commander.nav_state is NavState.HOLD


def test_rtl_climbs_first_flies_home_and_lands_there():
    # GIVEN a vehicle 3 m up and 10 m, 5 m away from home, RTL_RETURN_ALT 6 m
    flight = airborne(3.0, RTL_RETURN_ALT=6.0)
    assert flight.commander.reposition(flight.now_us, (10.0, 5.0, -3.0)).accepted
    flight.run(10.0)
    # WHEN it returns
    start = len(flight.trace)
    assert flight.commander.rtl(flight.now_us).accepted
    assert flight.run(60.0, until=Flight.disarmed)
    path = [s.position_ned_m for _, s, _ in flight.trace[start:]]
    # THEN it rose to 6 m before moving towards home, flew at 6 m, and landed at home
    first_move = next(p for p in path if math.hypot(p[0] - 10.0, p[1] - 5.0) > 0.1)
    assert first_move[2] == pytest.approx(-6.0, abs=0.5)
    assert min(p[2] for p in path) == pytest.approx(-6.0, abs=0.05)
    assert flight.state.position_ned_m == pytest.approx((0.0, 0.0, 0.0), abs=0.05)
    assert flight.kinds(Disarmed)[-1] == Disarmed("auto: landed")


def test_rtl_from_above_the_return_altitude_keeps_its_altitude():
    flight = airborne(8.0, RTL_RETURN_ALT=6.0)
    assert flight.commander.reposition(flight.now_us, (10.0, 0.0, math.nan)).accepted
    flight.run(10.0)
    start = len(flight.trace)
    assert flight.commander.rtl(flight.now_us).accepted
    assert flight.run(60.0, until=lambda f: math.hypot(*f.state.position_ned_m[:2]) < 0.05)
    assert all(s.position_ned_m[2] < -7.9 for _, s, _ in flight.trace[start:])


def test_reposition_flies_to_a_point_and_nan_components_keep_the_current_ones():
    flight = airborne(3.0)
    assert flight.commander.reposition(flight.now_us, (6.0, -2.0, -5.0), yaw_rad=math.radians(90.0)).accepted
    flight.run(10.0)
    assert flight.state.position_ned_m == pytest.approx((6.0, -2.0, -5.0), abs=0.02)
    assert flight.state.yaw_rad == pytest.approx(math.radians(90.0))
    assert flight.commander.nav_state is NavState.HOLD
    # "change altitude": only the altitude given
    assert flight.commander.reposition(flight.now_us, (math.nan, math.nan, -2.0)).accepted
    flight.run(10.0)
    assert flight.state.position_ned_m == pytest.approx((6.0, -2.0, -2.0), abs=0.02)


def test_reposition_on_the_ground_only_selects_hold():
    # GIVEN a vehicle on the ground with TAKEOFF selected
    flight = Flight()
    flight.run(0.2)
    assert flight.commander.takeoff(flight.now_us, 3.0).accepted
    # WHEN repositioned, disarmed and then armed: the mode becomes HOLD and nothing moves
    assert flight.commander.reposition(flight.now_us, (1.0, 0.0, -2.0)).accepted
    assert flight.commander.nav_state is NavState.HOLD
    assert flight.arm().accepted
    assert flight.commander.reposition(flight.now_us, (1.0, 0.0, -2.0)).accepted
    flight.run(3.0)
    assert flight.state.position_ned_m == (0.0, 0.0, 0.0) and flight.commander.landed_state is LandedState.ON_GROUND


@pytest.mark.parametrize("mode, stop_m", [(NavState.HOLD, 25.0 / 6.0), (NavState.LOITER, 25.0 / 6.0),
                                          (NavState.POSHOLD, 25.0 / 6.0), (NavState.BRAKE, 25.0 / 15.0)])
def test_the_holds_brake_in_flight_brake_hardest_and_stay_where_they_stop(mode, stop_m):
    # GIVEN a vehicle cruising north on a 100 m reposition at 5 m/s
    flight = airborne(3.0)
    assert flight.commander.reposition(flight.now_us, (100.0, 0.0, -3.0)).accepted
    flight.run(8.0)
    north_m = flight.state.position_ned_m[0]
    # WHEN a hold is selected
    assert flight.commander.set_nav_mode(mode, flight.now_us).accepted
    flight.run(10.0)
    # THEN it stops within v^2 / (2 a): MPC_ACC_HOR 3 m/s^2, ArduCopter's BRAKE 7.5 m/s^2, and holds
    assert flight.state.position_ned_m[0] - north_m == pytest.approx(stop_m, abs=0.3)
    assert flight.state.velocity_ned_mps == pytest.approx((0.0, 0.0, 0.0), abs=0.01)
    assert flight.commander.nav_state is mode


def test_hold_in_flight_brakes_and_stays_where_it_stops():
    # GIVEN a vehicle cruising north on a 100 m reposition at 5 m/s
    flight = airborne(3.0)
    assert flight.commander.reposition(flight.now_us, (100.0, 0.0, -3.0)).accepted
    flight.run(8.0)
    north_m = flight.state.position_ned_m[0]
    # WHEN HOLD is selected
    assert flight.commander.set_nav_mode(NavState.HOLD, flight.now_us).accepted
    flight.run(10.0)
    # THEN it stops within the braking distance v^2 / (2 MPC_ACC_HOR) = 25 / 6 m and holds there
    assert flight.state.position_ned_m[0] - north_m == pytest.approx(25.0 / 6.0, abs=0.3)
    assert flight.state.velocity_ned_mps == pytest.approx((0.0, 0.0, 0.0), abs=0.01)


def test_change_speed_sets_the_cruise_of_the_legs_and_is_reset_by_disarming():
    flight = airborne(3.0)
    assert flight.commander.change_speed(flight.now_us, 2.0).accepted
    assert flight.commander.reposition(flight.now_us, (30.0, 0.0, -3.0)).accepted
    start_s = flight.t_s
    flight.run(8.0)
    cruise = [s.velocity_ned_mps[0] for t, s, _ in flight.trace if start_s + 3.0 < t < start_s + 6.0]
    assert min(cruise) == pytest.approx(2.0, abs=0.01) and max(cruise) == pytest.approx(2.0, abs=0.01)
    result = flight.commander.change_speed(flight.now_us, 0.0)
    assert not result.accepted and "speed" in result.reason
    assert flight.commander.disarm(flight.now_us, force=True).accepted
    assert flight.commander.speeds.horizontal_mps == 5.0


def test_a_cruise_parameter_change_applies_unless_a_speed_change_overrode_it():
    commander = Commander(params(), HOME, MissionStore())
    commander.set_params(params(MPC_XY_CRUISE=3.0))
    assert commander.speeds.horizontal_mps == 3.0
    assert commander.change_speed(0, 1.0).accepted
    commander.set_params(params(MPC_XY_CRUISE=4.0))
    assert commander.speeds.horizontal_mps == 1.0


def test_mission_without_a_mission_may_be_selected_on_the_ground_but_not_armed_in_or_flown():
    # disarmed, any mode may be selected (PX4); arming in it needs a plan
    flight = Flight()
    flight.run(0.2)
    assert flight.commander.set_nav_mode(NavState.MISSION, flight.now_us).accepted
    result = flight.arm()
    assert not result.accepted and "mission" in result.reason
    assert not flight.commander.mission_start(flight.now_us).accepted
    # armed (in HOLD), MISSION without a plan is refused
    assert flight.commander.set_nav_mode(NavState.HOLD, flight.now_us).accepted
    assert flight.arm().accepted
    result = flight.commander.set_nav_mode(NavState.MISSION, flight.now_us)
    assert not result.accepted and "no mission" in result.reason
    assert flight.commander.nav_state is NavState.HOLD


@pytest.mark.parametrize("mode", [NavState.LAND, NavState.RTL, NavState.BRAKE])
def test_land_rtl_and_brake_are_mode_changes_on_the_ground_that_arming_refuses(mode):
    flight = Flight()
    flight.run(0.2)
    assert flight.commander.set_nav_mode(mode, flight.now_us).accepted
    assert flight.commander.nav_state is mode
    result = flight.arm()
    assert not result.accepted and "mode not suitable for arming" in result.reason
    assert not flight.commander.armed and flight.commander.nav_state is mode
    assert flight.commander.set_nav_mode(NavState.HOLD, flight.now_us).accepted
    assert flight.arm().accepted


def test_disarming_returns_takeoff_land_and_rtl_to_hold_and_keeps_a_hold():
    flight = airborne(3.0)
    assert flight.commander.land(flight.now_us).accepted
    assert flight.run(30.0, until=Flight.disarmed)
    assert flight.commander.nav_state is NavState.HOLD
    assert flight.commander.set_nav_mode(NavState.LOITER, flight.now_us).accepted
    assert flight.arm().accepted
    assert flight.commander.disarm(flight.now_us).accepted
    assert flight.commander.nav_state is NavState.LOITER


def test_armed_without_a_position_estimate_only_land_may_be_selected():
    # GIVEN a vehicle armed by force with no position estimate
    flight = Flight()
    flight.run(0.2)
    no_position = dataclasses.replace(VALID, position_valid=False)
    assert flight.commander.arm(flight.now_us, flight.state, no_position, force=True).accepted
    # THEN the position modes say why they cannot be entered, and LAND can
    for mode in (NavState.LOITER, NavState.BRAKE, NavState.TAKEOFF, NavState.RTL):
        assert flight.commander.set_nav_mode(mode, flight.now_us) == (False, REQUIRES_POSITION)
    assert flight.commander.reposition(flight.now_us) == (False, REQUIRES_POSITION)
    assert flight.commander.set_nav_mode(NavState.LAND, flight.now_us).accepted
    # AND the estimate coming back lifts that
    flight.commander.note_estimate(flight.now_us, flight.state, VALID)
    assert flight.commander.set_nav_mode(NavState.LOITER, flight.now_us).accepted


def test_mission_status_reports_the_mode_for_mission_current():
    flight = Flight(store=store_with(waypoint(0, 1.0, 0.0, 2.0)))
    flight.run(0.2)
    assert flight.commander.mission_status() == (MissionState.NOT_STARTED, False)
    assert flight.commander.set_nav_mode(NavState.MISSION, flight.now_us).accepted
    assert flight.arm().accepted
    flight.run(0.5)
    assert flight.commander.mission_status() == (MissionState.ACTIVE, True)
    assert flight.commander.set_nav_mode(NavState.HOLD, flight.now_us).accepted
    assert flight.commander.mission_status() == (MissionState.PAUSED, False)


# ---------------------------------------------------------------------- land detector


def state(velocity=(0.0, 0.0, 0.0)) -> VehicleState:
    return VehicleState(0, (0.0, 0.0, 0.0), velocity, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0.0)


def test_the_land_detector_needs_low_thrust_and_no_motion_for_the_trigger_time():
    # low thrust: below min + 0.3 (hover - min), min = m (g - 6) = 0.388 hover -> 0.572 hover
    detector = LandDetector(params())
    assert detector.update(0, state(), True, 0.0, HOVER_N)  # armed on the ground: still landed
    detector.update(10_000, state(), True, HOVER_N, HOVER_N)  # hover thrust: flying
    assert not detector.landed
    t_us = 20_000
    for t_us in range(20_000, 1_020_000, 10_000):
        assert not detector.update(t_us, state(), True, 0.55 * HOVER_N, HOVER_N)
    assert detector.update(t_us + 10_000, state(), True, 0.55 * HOVER_N, HOVER_N)  # 1 s: landed
    # and airborne at once when the thrust rises
    assert not detector.update(t_us + 20_000, state(), True, 0.6 * HOVER_N, HOVER_N)


@pytest.mark.parametrize("velocity", [(0.0, 0.0, 0.6), (1.6, 0.0, 0.0)])
def test_a_moving_vehicle_is_never_landed_whatever_its_thrust(velocity):
    detector = LandDetector(params())
    detector.update(0, state(), True, HOVER_N, HOVER_N)
    assert not any(detector.update(t_us, state(velocity), True, 0.4 * HOVER_N, HOVER_N)
                   for t_us in range(0, 3_000_000, 10_000))


def test_a_disarmed_vehicle_is_landed():
    detector = LandDetector(params())
    detector.update(0, state(), True, HOVER_N, HOVER_N)
    assert detector.update(10_000, state((0.0, 0.0, 3.0)), False, 0.0, HOVER_N)


def test_landed_state_is_the_verdict_and_in_the_air_the_phase():
    assert landed_state_of(True, FlightPhase.LANDING) is LandedState.ON_GROUND
    assert landed_state_of(False, FlightPhase.TAKEOFF) is LandedState.TAKEOFF
    assert landed_state_of(False, FlightPhase.LANDING) is LandedState.LANDING
    assert landed_state_of(False, FlightPhase.CRUISE) is LandedState.IN_AIR


# ---------------------------------------------------------------------- closed loop on the runtime


def test_closed_loop_the_papers_mission_with_a_landing_on_the_full_sitl_runtime():
    # GIVEN the SITL runtime (whose firmware runs the commander and the land detector) flying on
    #       truth, with the paper's waypoints then a landing as its plan
    from firmware_sim.runtime.scheduler import Task
    from firmware_sim.sitl import Sitl, SitlConfig
    from slidequad_fc.trajectories import PAPER_WAYPOINTS_M
    from tests.fc.toy_flight import global_item

    items = [waypoint(seq, north, east, up) for seq, (north, east, up) in enumerate(PAPER_WAYPOINTS_M)]
    items.append(global_item(4, mavlink.MAV_CMD_NAV_LAND, 2.0, 3.0, 0.0))
    with Sitl(SitlConfig(timing="lockstep", params={"SIM_TRUTH_EST": 1.0})) as sitl:
        firmware = sitl.firmware
        events, errors = [], []

        def trace(now_us):
            truth = firmware.bus.latest("vehicle_state_groundtruth")
            setpoint = firmware.bus.latest("trajectory_setpoint")
            if firmware.armed and setpoint is not None and truth.position_ned_m[2] < -0.2:  # in the air
                errors.append(math.dist(truth.position_ned_m, setpoint.position_ned_m))

        sitl.add_task(Task("trace", trace, 50, 500, 90))
        firmware.event_listeners.append(events.append)
        firmware.missions.replace(mavlink.MAV_MISSION_TYPE_MISSION, items)
        sitl.run_for(3.0)  # the estimator aligns on the ground
        assert firmware.commander.set_nav_mode(NavState.MISSION, sitl.now_us()).accepted
        assert firmware.arm(sitl.now_us()).accepted
        # WHEN it flies for 25 s
        sitl.run_for(25.0)
        truth = firmware.bus.latest("vehicle_state_groundtruth")
        # THEN every item was reached in order, it landed at the last point and disarmed itself,
        assert [e.seq for e in events if isinstance(e, MissionItemReached)] == [0, 1, 2, 3, 4]
        assert Disarmed("auto: landed") in events and not firmware.armed
        assert sitl.plant.on_ground and truth.position_ned_m[:2] == pytest.approx((2.0, 3.0), abs=0.1)
        # and the real position loop tracked the moving setpoint closely all the way (no saturating steps)
        assert errors and max(errors) < 0.5
