"""Return: climb to RTL_RETURN_ALT above home if lower, fly to the return destination at that
altitude, land there.

The destination is home or a rally point (`return_destination`), chosen when the return starts:
- PX4, RTL_TYPE (navigator rtl.cpp's values; a rally point within 10 m of home counts as home,
  and one is taken over home only when 2 m nearer): 0 the closest of home and the rally points, 1 the
  closest rally point (home when there is none), 3 as 0 (no mission landing patterns here), 5 the
  closest rally point only (home when there is none), 6 home if the battery allows, else the
  closest rally point; without a battery time estimate (this vehicle keeps none) PX4 takes the
  closest of home and the rally points, and so do we. 2 and 4 follow the mission path in PX4
  and do not consider rally points: here they return to home directly.
- ArduPilot (AP_Rally's calc_best_rally_or_home_location): the nearest rally point that is
  inside the enabled fence; home instead when there is none, when RALLY_LIMIT_KM is set and the
  nearest is farther than that, or when RALLY_INCL_HOME is 1 and home is nearer. With the altitude
  fence enabled the return flies at most FENCE_MARGIN below FENCE_ALT_MAX (Copter's ModeRTL).
Distances are horizontal, from where the vehicle is when the return starts. Rally points stand on
the ground at home's level (the world is flat): their altitude field does not change the landing.

PX4 with a fence uploaded plans the way there around it (its RTL_DIRECT avoidance planner,
slidequad_fc/fence_route.py, whatever GF_ACTION): the return flies to each corner of the path at
the return altitude, stopping there, then to the destination ("RTL: avoiding geofence"); without a
path it flies straight.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import Callable, Sequence

from slidequad_fc.events import Severity
from slidequad_fc.land_detector import FlightPhase
from slidequad_fc.messages import VehicleState
from slidequad_fc.modes.base import FlightMode
from slidequad_fc.modes.nav_state import NavState
from slidequad_fc.params import ParamDef, ParamKind

PARAMS = (
    ParamDef("RTL_RETURN_ALT", 10.0, 0.0, 150.0, "m", "RTL climbs to at least this height above home"),
    ParamDef("RTL_TYPE", 0, 0, 6, "",
             "Return destination: 0 closest of home and rally points, 1/5 closest rally point, 2/4 home, "
             "3/6 as 0", kind=ParamKind.INT32),
    ParamDef("RALLY_INCL_HOME", 1, 0, 1, "", "ArduPilot: home counts as a rally point for RTL", kind=ParamKind.INT32),
    ParamDef("RALLY_LIMIT_KM", 0.3, 0.0, 100.0, "km",
             "ArduPilot: nearest rally point farther than this and home nearer: return home (0: no limit)"),
)

Point = tuple[float, float, float]  # NED [m]


def _horizontal_m(a: Sequence[float], b: Sequence[float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


PX4_SAME_AS_HOME_M = 10.0  # PX4: a rally point this close to home is home (MAX_DIST_FROM_HOME_FOR_LAND_APPROACHES)
PX4_CLOSER_BY_M = 2.0      # PX4: a rally point must be this much nearer than home (MIN_DIST_THRESHOLD)


def px4_destination(here: Point, home: Point, rally: Sequence[Point], rtl_type: int) -> Point:
    """PX4's return destination for RTL_TYPE (module notes). As PX4's findRtlDestination: a rally
    point within 10 m of home counts as home (except for 5), and one is taken over home only when
    2 m nearer; 1 and 5 take the nearest rally point, home only without one."""
    if rtl_type in (2, 4):
        return home
    if rtl_type != 5:
        rally = [p for p in rally if _horizontal_m(p, home) > PX4_SAME_AS_HOME_M]
    if not rally:
        return home
    nearest = min(rally, key=lambda p: _horizontal_m(here, p))
    if rtl_type in (1, 5):
        return nearest
    return nearest if _horizontal_m(here, nearest) + PX4_CLOSER_BY_M < _horizontal_m(here, home) else home


def ardupilot_destination(here: Point, home: Point, rally: Sequence[Point], include_home: bool,
                          limit_m: float, valid: Callable[[Point], bool]) -> Point:
    """AP_Rally's best rally point or home (module notes); `limit_m` 0: no limit."""
    candidates = [p for p in rally if valid(p)]
    if not candidates:
        return home
    nearest = min(candidates, key=lambda p: _horizontal_m(here, p))
    distance_m = _horizontal_m(here, nearest)
    if limit_m > 0.0 and distance_m > limit_m:
        return home
    if not include_home or distance_m < _horizontal_m(here, home):
        return nearest
    return home


class _Phase(IntEnum):
    CLIMB = 0
    RETURN = 1
    LAND = 2


class Rtl(FlightMode):
    """Return to the destination; `arducopter`: ArduPilot's choice of rally point and fence ceiling.

    The commander keeps `rally_points` (the stored rally plan in NED), `rally_point_valid` (ArduPilot:
    inside the fence) and `ceiling_m` (ArduPilot: the highest a return may fly above home) current."""

    state = NavState.RTL
    needs_home = True
    prevents_arming = True
    is_returning = True

    def __init__(self, nav, arducopter: bool = False):
        super().__init__(nav)
        self._phase = _Phase.CLIMB
        self._arducopter = arducopter
        self.rally_points: Callable[[], Sequence[Point]] = lambda: ()
        self.rally_point_valid: Callable[[Point], bool] = lambda point: True
        self.ceiling_m: Callable[[], float] = lambda: math.inf
        # PX4: the corners to fly through from a point to the destination (None: straight there)
        self.route: Callable[[tuple[float, float], tuple[float, float]], list | None] = lambda start, end: None
        self.destination_ned_m: Point | None = None
        self._legs: list[tuple[float, float]] = []

    def set_params(self, v: dict[str, float]) -> None:
        self._return_height_m = v["RTL_RETURN_ALT"]
        self._rtl_type = int(v["RTL_TYPE"])
        self._include_home = bool(v["RALLY_INCL_HOME"])
        self._rally_limit_m = v["RALLY_LIMIT_KM"] * 1000.0

    def activate(self, now_us: int) -> None:
        follower = self.nav.follower
        here = follower.stopping_point_ned_m
        home = self.nav.home.position_ned_m
        rally = self.rally_points()
        if self._arducopter:
            self.destination_ned_m = ardupilot_destination(here, home, rally, self._include_home,
                                                           self._rally_limit_m, self.rally_point_valid)
        else:
            self.destination_ned_m = px4_destination(here, home, rally, self._rtl_type)
        if self.destination_ned_m is not home:
            self.nav.status(Severity.INFO, "RTL: return to rally point")
        self._phase = _Phase.CLIMB
        return_down_m = min(here[2], home[2] - self._return_height_m)
        return_down_m = max(return_down_m, home[2] - self.ceiling_m())
        follower.go_to((here[0], here[1], return_down_m))

    def update(self, now_us: int, state: VehicleState) -> NavState | None:
        nav = self.nav
        follower = nav.follower
        if nav.landed or self._phase is _Phase.LAND or not follower.arrived:
            return None  # landed: nothing to return from, it rests
        if not nav.at(follower.position_ned_m, state, nav.limits.acceptance_m):
            return None
        if self._phase is _Phase.CLIMB:
            self._phase = _Phase.RETURN
            here, there = follower.position_ned_m[:2], self.destination_ned_m[:2]
            self._legs = list(self.route(here, there) or [there])
            if len(self._legs) > 1:
                nav.status(Severity.INFO, "RTL: avoiding geofence")
        if self._phase is _Phase.RETURN and self._legs:
            north, east = self._legs.pop(0)
            follower.go_to((north, east, follower.position_ned_m[2]))
        elif self._phase is _Phase.RETURN:
            self._phase = _Phase.LAND
            follower.descend(nav.limits.land_speed_mps)
            nav.status(Severity.INFO, "RTL: landing")
        return None

    def flight_phase(self) -> FlightPhase:
        return FlightPhase.LANDING if self._phase is _Phase.LAND else FlightPhase.CRUISE
