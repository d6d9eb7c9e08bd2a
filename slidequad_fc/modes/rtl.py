"""Return: climb to RTL_RETURN_ALT above home if lower, fly home at that altitude, land there."""

from __future__ import annotations

from enum import IntEnum

from slidequad_fc.events import Severity
from slidequad_fc.land_detector import FlightPhase
from slidequad_fc.messages import VehicleState
from slidequad_fc.modes.base import FlightMode
from slidequad_fc.modes.nav_state import NavState
from slidequad_fc.params import ParamDef

PARAMS = (
    ParamDef("RTL_RETURN_ALT", 10.0, 0.0, 150.0, "m", "RTL climbs to at least this height above home"),
)


class _Phase(IntEnum):
    CLIMB = 0
    RETURN = 1
    LAND = 2


class Rtl(FlightMode):
    state = NavState.RTL
    needs_home = True
    prevents_arming = True
    is_returning = True

    def __init__(self, nav):
        super().__init__(nav)
        self._phase = _Phase.CLIMB

    def set_params(self, v: dict[str, float]) -> None:
        self._return_height_m = v["RTL_RETURN_ALT"]
        self._land_speed_mps = v["MPC_LAND_SPEED"]

    def activate(self, now_us: int) -> None:
        follower = self.nav.follower
        here = follower.stopping_point_ned_m
        self._phase = _Phase.CLIMB
        follower.go_to((here[0], here[1], min(here[2], self.nav.home.position_ned_m[2] - self._return_height_m)))

    def update(self, now_us: int, state: VehicleState) -> NavState | None:
        nav = self.nav
        follower = nav.follower
        if nav.landed or self._phase is _Phase.LAND or not follower.arrived:
            return None  # landed: nothing to return from, it rests
        if not nav.at(follower.position_ned_m, state, nav.acceptance_m):
            return None
        if self._phase is _Phase.CLIMB:
            self._phase = _Phase.RETURN
            north, east, _ = nav.home.position_ned_m
            follower.go_to((north, east, follower.position_ned_m[2]))
        else:
            self._phase = _Phase.LAND
            follower.descend(self._land_speed_mps)
            nav.status(Severity.INFO, "RTL: landing")
        return None

    def flight_phase(self) -> FlightPhase:
        return FlightPhase.LANDING if self._phase is _Phase.LAND else FlightPhase.CRUISE
