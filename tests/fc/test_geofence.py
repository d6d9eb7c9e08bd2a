"""The geofence and the return to rally points: geometry against analytic answers, breach flights
per profile and action, and returns that land at the closest rally point.

The flights are the commander and the real land detector on the toy vehicle (toy_flight.py) on
fake time, with the commander's 25 Hz cycle (failsafes, fence) between position cycles, as the
firmware runs them. Each breach flight flies straight out of a 40 m square inclusion fence around
home at the cruise speed and measures how far past the fence the vehicle got and how long after
crossing it the action began; the bounds are the autopilot's own timing (PX4 judges every 200 ms,
ArduPilot at the commander's 25 Hz) plus the braking distance at the speed flown.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.fc.toy_flight import HOME, VALID, Flight, params

from slidequad_fc.commander import Commander
from slidequad_fc.events import StatusText
from slidequad_fc.fence_route import FenceRoute, offset_polygon
from slidequad_fc.geodesy import LocalProjection
from slidequad_fc.geofence import (ArduFence, FenceKind, FenceResponse, FenceShapes, LocalCircle, LocalPolygon,
                                   distance_to_edges, fence_names, point_in_polygon, segments_intersect,
                                   stopping_point)
from slidequad_fc.mission_items import MissionItem, MissionStore
from slidequad_fc.modes import NavState
from slidequad_fc.modes.rtl import ardupilot_destination, px4_destination
from slidequad_fc.plan_checks import fence_plan

FENCE = mavlink.MAV_MISSION_TYPE_FENCE
SQUARE = ((-20.0, -20.0), (20.0, -20.0), (20.0, 20.0), (-20.0, 20.0))
COMMANDER_PERIOD_US = 40_000  # 25 Hz


# --- geometry ------------------------------------------------------------------------------------

def test_point_in_polygon_follows_the_even_odd_rule_on_a_concave_polygon():
    notch = ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (5.0, 5.0), (0.0, 10.0))  # a V cut into the top
    assert point_in_polygon((2.0, 2.0), notch)
    assert not point_in_polygon((5.0, 8.0), notch)  # in the notch
    assert not point_in_polygon((11.0, 2.0), notch)
    assert point_in_polygon((9.0, 8.0), notch)


def test_distances_to_edges_and_circles_are_the_analytic_ones():
    assert distance_to_edges((0.0, 0.0), SQUARE) == pytest.approx(20.0)
    assert distance_to_edges((30.0, 0.0), SQUARE) == pytest.approx(10.0)
    assert distance_to_edges((30.0, 30.0), SQUARE) == pytest.approx(math.hypot(10.0, 10.0))
    shapes = FenceShapes((LocalPolygon(True, SQUARE),), (LocalCircle(False, (10.0, 0.0), 3.0),))
    assert shapes.breach_distance_m((0.0, 0.0)) == pytest.approx(-7.0)  # the exclusion circle is nearest
    assert shapes.breach_distance_m((10.0, 1.0)) == pytest.approx(2.0)  # inside the exclusion circle
    assert shapes.breach_distance_m((25.0, 0.0)) == pytest.approx(5.0)
    assert FenceShapes().breach_distance_m((0.0, 0.0)) == -math.inf


def test_segments_cross_or_not():
    assert segments_intersect((0, 0), (10, 10), (0, 10), (10, 0))
    assert not segments_intersect((0, 0), (10, 0), (0, 1), (10, 1))
    assert segments_intersect((0, 0), (10, 0), (10, 0), (10, 5))  # touching counts


def test_the_stopping_point_is_the_braking_distance_along_the_velocity():
    assert stopping_point((0.0, 0.0), (3.0, 4.0), 2.5) == pytest.approx((3.0, 4.0))  # 25 / 5 = 5 m
    assert stopping_point((1.0, 2.0), (0.0, 0.0), 2.5) == (1.0, 2.0)


def test_ardupilot_fence_names_are_ac_fences():
    assert fence_names(FenceKind.POLYGON) == "Polygon fence"
    assert fence_names(FenceKind.ALT_MAX | FenceKind.CIRCLE) == "Max Alt and Circle fences"
    assert fence_names(FenceKind.ALT_MAX | FenceKind.CIRCLE | FenceKind.POLYGON) == "Max Alt, Circle and Polygon fences"


def test_ardupilot_breaches_again_20_m_further_out_and_clears_inside():
    fence = ArduFence(params(FENCE_ENABLE=1, FENCE_TYPE=2, FENCE_RADIUS=50.0, FENCE_ACTION=1))
    home = (0.0, 0.0)
    assert fence.update(0, (49.0, 0.0), 5.0, home, True, False) is FenceResponse.NONE
    assert fence.update(1, (50.5, 0.0), 5.0, home, True, False) is FenceResponse.RTL
    assert fence.update(2, (69.0, 0.0), 5.0, home, True, False) is FenceResponse.NONE  # the same breach
    assert fence.update(3, (71.0, 0.0), 5.0, home, True, False) is FenceResponse.RTL   # past the backup fence
    assert fence.breach_count == 2
    assert fence.update(4, (40.0, 0.0), 5.0, home, True, False) is FenceResponse.NONE
    assert [t.text for t in fence.pop_texts()] == ["Circle fence breached", "Circle fence breached",
                                                   "Circle fence breach cleared"]
    # more than 100 m out at the first breach: land
    assert fence.update(5, (160.0, 0.0), 5.0, home, True, False) is FenceResponse.LAND
    # on the ground: disarm
    fence.update(6, (0.0, 0.0), 0.0, home, True, True)
    assert fence.update(7, (60.0, 0.0), 0.0, home, True, True) is FenceResponse.DISARM


# --- breach flights ------------------------------------------------------------------------------

_PROJECTION = LocalProjection(HOME)


def fence_items(vertices=SQUARE, command=mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION) -> list[MissionItem]:
    items = []
    for seq, (north, east) in enumerate(vertices):
        point = _PROJECTION.to_geodetic(north, east, 0.0)
        items.append(MissionItem(seq, mavlink.MAV_FRAME_GLOBAL_INT, command, 0, 0, float(len(vertices)), 0.0, 0.0,
                                 0.0, round(point.lat_deg * 1e7), round(point.lon_deg * 1e7), 0.0, FENCE))
    return items


class FenceFlight(Flight):
    """The toy flight with the commander's 25 Hz cycle, for the profile's commander."""

    def __init__(self, arducopter: bool = False, fence: list[MissionItem] | None = None, **overrides):
        store = MissionStore()
        if fence:
            store.replace(FENCE, fence)
        super().__init__(store, **overrides)
        self.commander = Commander(self.values, HOME, self.store, 1 if arducopter else 0, arducopter)
        self.shapes = FenceShapes.from_plan(fence_plan(self.store.mission(FENCE).items), _PROJECTION)
        self.modes: list[tuple[float, NavState]] = []

    def step(self) -> None:
        if self.now_us % COMMANDER_PERIOD_US == 0:
            self.commander.note_estimate(self.now_us, self.state, VALID)
            self.commander.check_failsafes(self.now_us)
            mode = self.commander.nav_state
            if not self.modes or self.modes[-1][1] is not mode:
                self.modes.append((self.t_s, mode))
        super().step()

    def go_to(self, target: tuple[float, float, float]) -> None:
        """A reposition past the fence: PX4 flies none outside it unless GF_ACTION only warns, so the
        Go to is given with GF_ACTION 1 and the action set back at once (as an operator would)."""
        self.commander.set_params({**self.values, "GF_ACTION": 1})
        assert self.commander.reposition(self.now_us, target).accepted
        self.commander.set_params(self.values)

    def take_off(self) -> None:
        self.run(1.0)
        assert self.commander.takeoff(self.now_us, 5.0).accepted
        assert self.arm().accepted
        assert self.run(20.0, until=lambda f: f.commander.nav_state is NavState.HOLD
                        and abs(f.state.position_ned_m[2] + 5.0) < 0.2 and f.t_s > 5.0)

    def fly_out(self, north_m: float = 60.0):
        """Reposition north past the fence; (crossing time, time the action began after it: a mode
        change, or the failsafe's Hold over the reposition's)."""
        self.modes.clear()
        self.go_to((north_m, 0.0, -5.0))
        start = self.commander.nav_state
        crossed_s = None
        while self.t_s < 120.0:
            self.step()
            if crossed_s is None and self.shapes.breached(self.state.position_ned_m[:2]):
                crossed_s = self.t_s
            if crossed_s is not None and (self.commander.nav_state is not start or self.commander.failsafe_active):
                return crossed_s, self.t_s
        raise AssertionError(f"no action; modes {self.modes}")

    def overshoot_m(self, seconds: float) -> float:
        """The farthest past the fence over the next `seconds`."""
        worst = -math.inf
        end_us = self.now_us + int(seconds * 1e6)
        while self.now_us < end_us:
            self.step()
            worst = max(worst, self.shapes.breach_distance_m(self.state.position_ned_m[:2]))
        return worst

    def texts(self) -> list[str]:
        return [e.text for e in self.kinds(StatusText)]


CRUISE_MPS, BRAKE_MPS2 = 5.0, 3.0  # MPC_XY_CRUISE, MPC_ACC_HOR defaults
BRAKING_M = CRUISE_MPS ** 2 / (2 * BRAKE_MPS2)  # 4.2 m


@pytest.mark.parametrize("action, mode", [(2, NavState.HOLD), (3, NavState.RTL), (5, NavState.LAND)])
def test_px4_breach_flies_gf_action_within_one_check_interval(action, mode):
    flight = FenceFlight(fence=fence_items(), GF_ACTION=action, COM_FAIL_ACT_T=0.0)
    flight.take_off()
    crossed_s, acted_s = flight.fly_out()
    overshoot_m = flight.overshoot_m(6.0)
    # THEN the mode is GF_ACTION's, within PX4's 200 ms check plus one commander cycle
    assert flight.commander.nav_state is mode or (mode is NavState.LAND and flight.commander.landed)
    assert 0.0 <= acted_s - crossed_s <= 0.2 + 0.04 + 0.02
    # AND it stopped within the braking distance of the speed flown plus that latency's travel
    assert 0.0 < overshoot_m <= BRAKING_M + CRUISE_MPS * 0.26 + 1.0
    assert "Geofence violation: approaching or outside geofence" in flight.texts()


def test_px4_prediction_acts_before_the_fence():
    flight = FenceFlight(fence=fence_items(), GF_ACTION=2, GF_PREDICT=1)
    flight.take_off()
    flight.modes.clear()
    flight.go_to((60.0, 0.0, -5.0))
    assert flight.run(30.0, until=lambda f: f.commander.failsafe_active)
    # THEN Hold was taken while still inside (the stopping point was outside)
    assert not flight.shapes.breached(flight.state.position_ned_m[:2])
    overshoot_m = flight.overshoot_m(6.0)
    assert overshoot_m < BRAKING_M  # less than stopping from cruise at the fence would give


def test_px4_warning_only_says_so_and_flies_on():
    flight = FenceFlight(fence=fence_items(), GF_ACTION=1)
    flight.take_off()
    flight.commander.reposition(flight.now_us, (40.0, 0.0, -5.0))
    flight.run(20.0)
    assert flight.commander.nav_state is NavState.HOLD and not flight.commander.failsafe_active
    assert flight.state.position_ned_m[0] == pytest.approx(40.0, abs=0.5)
    assert flight.texts().count("Geofence violation: approaching or outside geofence") == 1


def test_px4_max_horizontal_distance_is_a_circle_around_home():
    flight = FenceFlight(GF_ACTION=2, GF_MAX_HOR_DIST=15.0)
    flight.take_off()
    flight.go_to((40.0, 0.0, -5.0))
    assert flight.run(20.0, until=lambda f: f.commander.failsafe_active)
    assert 15.0 <= flight.state.position_ned_m[0] <= 15.0 + CRUISE_MPS * 0.26 + 0.5
    assert "Geofence violation: exceeding maximum distance to Home" in flight.texts()


def test_px4_flies_no_reposition_outside_the_fence():
    flight = FenceFlight(fence=fence_items(), GF_ACTION=2)
    flight.take_off()
    assert flight.commander.reposition(flight.now_us, (40.0, 0.0, -5.0)).accepted  # ACKed by the commander
    flight.run(10.0)
    assert math.hypot(*flight.state.position_ned_m[:2]) < 0.5  # held where it was
    assert "Reposition is outside geofence" in flight.texts()
    assert flight.commander.reposition(flight.now_us, (10.0, 0.0, -5.0)).accepted  # inside: flown
    flight.run(10.0)
    assert flight.state.position_ned_m[0] == pytest.approx(10.0, abs=0.3)


def test_px4_refuses_to_arm_outside_the_fence():
    outside = tuple((n + 100.0, e) for n, e in SQUARE)
    flight = FenceFlight(fence=fence_items(outside), GF_ACTION=2)
    flight.run(1.0)
    refused = flight.arm()
    assert not refused.accepted and refused.reason == "Arming denied: Geofence violation: approaching or outside geofence"


@pytest.mark.parametrize("action, mode", [(1, NavState.RTL), (2, NavState.LAND), (4, NavState.BRAKE)])
def test_ardupilot_breach_flies_fence_action_at_once(action, mode):
    flight = FenceFlight(True, fence_items(), FENCE_ENABLE=1, FENCE_TYPE=4, FENCE_ACTION=action)
    flight.take_off()
    crossed_s, acted_s = flight.fly_out()
    overshoot_m = flight.overshoot_m(6.0)
    assert flight.commander.nav_state is mode or (mode is NavState.LAND and flight.commander.landed)
    assert 0.0 <= acted_s - crossed_s <= 0.04 + 0.02  # Copter's fence check: every commander cycle
    assert 0.0 < overshoot_m <= BRAKING_M + CRUISE_MPS * 0.06 + 1.0
    assert "Polygon fence breached" in flight.texts()


def test_ardupilot_report_only_and_the_altitude_fence():
    flight = FenceFlight(True, FENCE_ENABLE=1, FENCE_TYPE=1, FENCE_ALT_MAX=10.0, FENCE_ACTION=0)
    flight.take_off()
    flight.commander.reposition(flight.now_us, (0.0, 0.0, -12.0))
    flight.run(10.0)
    assert flight.commander.nav_state is NavState.HOLD
    assert "Max Alt fence breached" in flight.texts()


def test_ardupilot_refuses_to_arm_outside_the_fence():
    outside = tuple((n + 100.0, e) for n, e in SQUARE)
    flight = FenceFlight(True, fence_items(outside), FENCE_ENABLE=1, FENCE_TYPE=4)
    flight.run(1.0)
    refused = flight.arm()
    assert not refused.accepted and refused.reason == "Arming denied: Vehicle breaching Polygon fence"


def test_a_disabled_ardupilot_fence_does_nothing():
    flight = FenceFlight(True, fence_items(), FENCE_ENABLE=0)
    flight.take_off()
    flight.commander.reposition(flight.now_us, (40.0, 0.0, -5.0))
    flight.run(20.0)
    assert flight.commander.nav_state is NavState.HOLD
    assert flight.state.position_ned_m[0] == pytest.approx(40.0, abs=0.5)


# --- return to the closest rally point ----------------------------------------------------------

RALLY = mavlink.MAV_MISSION_TYPE_RALLY


def rally_items(*points) -> list[MissionItem]:
    items = []
    for seq, (north, east) in enumerate(points):
        point = _PROJECTION.to_geodetic(north, east, 0.0)
        items.append(MissionItem(seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_CMD_NAV_RALLY_POINT,
                                 int(seq == 0), 0, 0.0, 0.0, 0.0, 0.0, round(point.lat_deg * 1e7),
                                 round(point.lon_deg * 1e7), 0.0, RALLY))
    return items


HOME_NED = (0.0, 0.0, 0.0)


@pytest.mark.parametrize("rtl_type, expected", [(0, (30.0, 0.0, 0.0)), (1, (30.0, 0.0, 0.0)), (2, HOME_NED),
                                                (3, (30.0, 0.0, 0.0)), (4, HOME_NED), (5, (30.0, 0.0, 0.0)),
                                                (6, (30.0, 0.0, 0.0))])
def test_px4_rtl_type_picks_the_destination(rtl_type, expected):
    here = (40.0, 0.0, -10.0)
    rally = [(30.0, 0.0, 0.0), (-50.0, 0.0, 0.0)]
    assert px4_destination(here, HOME_NED, rally, rtl_type) == expected
    # home nearer than every rally point: 0, 3, 6 take home; 1 and 5 still take the nearest rally point
    near_home = (5.0, 0.0, -10.0)
    chosen = px4_destination(near_home, HOME_NED, rally, rtl_type)
    assert chosen == (HOME_NED if rtl_type in (0, 2, 3, 4, 6) else (30.0, 0.0, 0.0))
    assert px4_destination(here, HOME_NED, [], rtl_type) == HOME_NED


def test_px4_takes_a_rally_point_near_home_as_home_and_wants_it_2_m_nearer():
    here = (40.0, 0.0, -10.0)
    assert px4_destination(here, HOME_NED, [(8.0, 0.0, 0.0)], 0) == HOME_NED  # within 10 m of home
    assert px4_destination(here, HOME_NED, [(8.0, 0.0, 0.0)], 5) == (8.0, 0.0, 0.0)  # 5 takes it anyway
    one_nearer = (4.0, 15.0, 0.0)  # 39.0 m from `here`, home 40 m: not 2 m nearer
    assert px4_destination(here, HOME_NED, [one_nearer], 0) == HOME_NED
    assert px4_destination(here, HOME_NED, [(20.0, 30.0, 0.0)], 0) == (20.0, 30.0, 0.0)  # 36.1 m


def test_ardupilot_rally_choice_follows_incl_home_limit_and_the_fence():
    here = (400.0, 0.0, -10.0)
    rally = [(300.0, 0.0, 0.0)]
    assert ardupilot_destination(here, HOME_NED, rally, True, 0.0, lambda p: True) == rally[0]
    assert ardupilot_destination(here, HOME_NED, rally, True, 50.0, lambda p: True) == HOME_NED  # beyond 50 m
    near_home = (20.0, 0.0, -10.0)
    assert ardupilot_destination(near_home, HOME_NED, rally, True, 0.0, lambda p: True) == HOME_NED
    assert ardupilot_destination(near_home, HOME_NED, rally, False, 0.0, lambda p: True) == rally[0]
    assert ardupilot_destination(here, HOME_NED, rally, False, 0.0, lambda p: False) == HOME_NED  # outside the fence


@pytest.mark.parametrize("arducopter, overrides", [(False, dict(RTL_TYPE=0)), (True, dict(RALLY_LIMIT_KM=0.0))])
def test_the_return_lands_at_the_closest_rally_point(arducopter, overrides):
    flight = FenceFlight(arducopter, RTL_RETURN_ALT=10.0, **overrides)
    flight.store.replace(RALLY, rally_items((60.0, 10.0), (-80.0, 0.0)))
    flight.take_off()
    assert flight.commander.reposition(flight.now_us, (80.0, 0.0, -5.0)).accepted
    assert flight.run(40.0, until=lambda f: f.state.position_ned_m[0] > 79.5 and abs(f.state.velocity_ned_mps[0]) < 0.1)
    assert flight.commander.rtl(flight.now_us).accepted
    assert flight.run(90.0, until=lambda f: f.disarmed())
    north, east, _ = flight.state.position_ned_m
    assert math.hypot(north - 60.0, east - 10.0) < 0.5  # the rally point 22 m away, not home 80 m away
    assert "RTL: return to rally point" in flight.texts()


def test_ardupilot_return_stays_fence_margin_below_the_altitude_fence():
    flight = FenceFlight(True, RTL_RETURN_ALT=30.0, FENCE_ENABLE=1, FENCE_TYPE=1, FENCE_ALT_MAX=20.0,
                         FENCE_MARGIN=3.0)
    flight.take_off()
    flight.commander.reposition(flight.now_us, (20.0, 0.0, -5.0))
    flight.run(15.0)
    assert flight.commander.rtl(flight.now_us).accepted
    highest = 0.0
    while not flight.disarmed() and flight.t_s < 120.0:
        flight.step()
        highest = max(highest, -flight.state.position_ned_m[2])
    assert 16.5 < highest <= 17.0 + 0.3  # FENCE_ALT_MAX - FENCE_MARGIN, not RTL_RETURN_ALT


# --- PX4's return around the fence --------------------------------------------------------------


def test_offset_polygon_moves_every_corner_along_its_mitre():
    def flat(points):
        return [c for point in points for c in point]
    grown = [(-22.0, -22.0), (22.0, -22.0), (22.0, 22.0), (-22.0, 22.0)]
    assert flat(offset_polygon(SQUARE, 2.0)) == pytest.approx(flat(grown))
    reversed_square = SQUARE[::-1]  # the other winding grows it the same way
    assert flat(sorted(offset_polygon(reversed_square, 2.0))) == pytest.approx(flat(sorted(grown)))
    assert offset_polygon(SQUARE, -2.0)[0] == pytest.approx((-18.0, -18.0))


def test_the_route_goes_round_an_exclusion_zone_by_the_shorter_side_and_keeps_out():
    wall = ((-5.0, -10.0), (5.0, -10.0), (5.0, 30.0), (-5.0, 30.0))  # a slab across the way, longer eastwards
    shapes = FenceShapes((LocalPolygon(False, wall),))
    route = FenceRoute(shapes, 2.0)
    path = route.path((-20.0, 0.0), (20.0, 0.0))
    assert path[-1] == (20.0, 0.0) and len(path) == 3
    assert all(east < -10.0 for _, east in path[:-1])  # round the west end, 2 m off its corners
    assert path[0] == pytest.approx((-7.0, -12.0)) and path[1] == pytest.approx((7.0, -12.0))
    legs = [(-20.0, 0.0), *path]
    for a, b in zip(legs, legs[1:]):
        for k in range(101):
            point = (a[0] + (b[0] - a[0]) * k / 100, a[1] + (b[1] - a[1]) * k / 100)
            assert not shapes.breached(point)
    # a clear line is flown straight; no way through at all is None
    assert route.path((-20.0, 0.0), (-20.0, 50.0)) == [(-20.0, 50.0)]
    boxed = FenceShapes((LocalPolygon(False, ((10.0, -10.0), (30.0, -10.0), (30.0, 10.0), (10.0, 10.0))),
                         LocalPolygon(True, ((-40.0, -40.0), (15.0, -40.0), (15.0, 40.0), (-40.0, 40.0)))))
    assert FenceRoute(boxed, 2.0).path((0.0, 0.0), (20.0, 0.0)) is None


def test_the_route_keeps_out_of_an_exclusion_circle():
    shapes = FenceShapes((), (LocalCircle(False, (0.0, 0.0), 10.0),))
    path = FenceRoute(shapes, 1.0).path((-30.0, 0.0), (30.0, 0.0))
    legs = [(-30.0, 0.0), *path]
    assert len(path) > 1
    for a, b in zip(legs, legs[1:]):
        assert distance_to_edges((0.0, 0.0), (a, b)) >= 10.0


def test_px4_returns_home_round_an_exclusion_zone_without_breaching_it():
    wall = ((30.0, -10.0), (40.0, -10.0), (40.0, 30.0), (30.0, 30.0))
    items = fence_items(wall, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
    flight = FenceFlight(fence=items, GF_ACTION=1, NAV_ACC_RAD=1.0)
    flight.take_off()
    assert flight.commander.reposition(flight.now_us, (60.0, 0.0, -5.0)).accepted is True
    # (Warning only: the flight out crosses the zone; the return must not)
    assert flight.run(40.0, until=lambda f: f.state.position_ned_m[0] > 59.5 and abs(f.state.velocity_ned_mps[0]) < 0.05)
    assert flight.commander.rtl(flight.now_us).accepted
    start = len(flight.trace)
    assert flight.run(150.0, until=lambda f: f.disarmed())
    worst = max(flight.shapes.breach_distance_m(state.position_ned_m[:2]) for _, state, _ in flight.trace[start:])
    assert worst < -1.0  # kept more than a metre off the zone (the margin is 2 NAV_ACC_RAD = 2 m)
    assert math.hypot(*flight.state.position_ned_m[:2]) < 0.5
    assert "RTL: avoiding geofence" in flight.texts()


def test_px4_flies_no_mission_with_a_waypoint_outside_the_fence():
    from tests.fc.toy_flight import waypoint
    flight = FenceFlight(fence=fence_items(), GF_ACTION=2)
    flight.store.replace(mavlink.MAV_MISSION_TYPE_MISSION, [waypoint(0, 10.0, 0.0, 5.0), waypoint(1, 30.0, 0.0, 5.0)])
    flight.take_off()
    refused = flight.commander.mission_start(flight.now_us)
    assert not refused.accepted and refused.reason == "Geofence violation for waypoint 2"
    flight.store.replace(mavlink.MAV_MISSION_TYPE_MISSION, [waypoint(0, 10.0, 0.0, 5.0), waypoint(1, 15.0, 5.0, 5.0)])
    assert flight.commander.mission_start(flight.now_us).accepted
