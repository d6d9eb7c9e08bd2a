"""Takeoff: climb vertically at the current position to a target altitude, then hold.

The target is an altitude above home (none given: MIS_TAKEOFF_ALT above where the climb starts),
never below the vehicle (PX4: "Already higher than takeoff altitude", so in the air this just
holds). Selected disarmed (QGC's PX4 takeoff), the climb starts on arming.
"""

from __future__ import annotations

import dataclasses
import math

from slidequad_fc.events import Severity
from slidequad_fc.land_detector import FlightPhase
from slidequad_fc.messages import VehicleState
from slidequad_fc.manual_input import RcLossException
from slidequad_fc.modes.base import FlightMode
from slidequad_fc.modes.nav_state import NavState
from slidequad_fc.params import ParamDef

PARAMS = (
    ParamDef("MIS_TAKEOFF_ALT", 2.5, 0.1, 100.0, "m", "Takeoff altitude above home when none is given"),
)


class Takeoff(FlightMode):
    rc_loss_exception = RcLossException.AUTO
    state = NavState.TAKEOFF

    def __init__(self, nav):
        super().__init__(nav)
        self.target_down_m = math.nan  # local down of the target; NaN: MIS_TAKEOFF_ALT above the start

    def set_params(self, v: dict[str, float]) -> None:
        self._default_height_m = v["MIS_TAKEOFF_ALT"]

    def activate(self, now_us: int) -> None:
        self.start_climb()

    def on_arming(self, now_us: int) -> NavState | None:
        self.start_climb()
        return None

    def start_climb(self) -> None:
        """A vertical leg from where the setpoint stops to the target, at the takeoff speed."""
        nav = self.nav
        follower = nav.follower
        here = follower.stopping_point_ned_m
        target_down_m = self.target_down_m
        if math.isnan(target_down_m):
            target_down_m = here[2] - self._default_height_m
            nav.status(Severity.INFO, f"Using default takeoff altitude: {self._default_height_m:.1f} m")
        if target_down_m > here[2]:
            target_down_m = here[2]
            nav.status(Severity.CRITICAL, "Already higher than takeoff altitude")
        follower.go_to((here[0], here[1], target_down_m),
                       dataclasses.replace(follower.speeds, up_mps=nav.limits.takeoff_speed_mps))

    def update(self, now_us: int, state: VehicleState) -> NavState | None:
        follower = self.nav.follower
        if follower.arrived and self.nav.at(follower.position_ned_m, state, math.inf):
            self.nav.status(Severity.INFO, "Takeoff complete, holding")
            return NavState.HOLD
        return None

    def wants_flight(self) -> bool:
        return True

    def flight_phase(self) -> FlightPhase:
        return FlightPhase.TAKEOFF
