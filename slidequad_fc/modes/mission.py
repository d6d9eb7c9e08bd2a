"""Mission: the mission executor flies the stored plan; it may ask for a return, or lose its plan."""

from __future__ import annotations

from slidequad_fc.events import Severity
from slidequad_fc.land_detector import FlightPhase
from slidequad_fc.messages import VehicleState
from slidequad_fc.mission_executor import MissionRequest
from slidequad_fc.manual_input import RcLossException
from slidequad_fc.modes.base import FlightMode
from slidequad_fc.modes.nav_state import NO_MISSION, NavState


class Mission(FlightMode):
    rc_loss_exception = RcLossException.MISSION
    state = NavState.MISSION
    needs_home = True

    def refusal(self, now_us: int) -> str:
        return "" if self.nav.executor.has_mission else NO_MISSION

    def arming_refusal(self, now_us: int) -> str:
        if not self.nav.executor.has_mission:
            return "Arming denied: MISSION selected without a mission"
        return ""

    def activate(self, now_us: int) -> None:
        self.nav.executor.start(self.nav.landed)

    def on_arming(self, now_us: int) -> NavState | None:
        if self.nav.home is None:  # armed by force without a position: nothing to measure altitudes from
            self.nav.status(Severity.WARNING, "Mission not started: no home position")
            return NavState.HOLD
        self.activate(now_us)
        return None

    def deactivate(self) -> None:
        self.nav.executor.stop()

    def update(self, now_us: int, state: VehicleState) -> NavState | None:
        request = self.nav.executor.update(now_us, state, self.nav.landed, self.nav.home.position_ned_m)
        if request is MissionRequest.RTL:
            return NavState.RTL
        if request is MissionRequest.NO_MISSION:
            return NavState.HOLD
        if request in (MissionRequest.DISARM, MissionRequest.FORCE_DISARM):
            self.nav.disarm_request = request is MissionRequest.FORCE_DISARM
        return None

    def wants_flight(self) -> bool:
        return self.nav.executor.wants_flight

    def flight_phase(self) -> FlightPhase:
        return self.nav.executor.flight_phase
