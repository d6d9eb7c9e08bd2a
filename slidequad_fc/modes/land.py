"""Land: brake, then descend at MPC_LAND_SPEED at the current horizontal position until the land
detector reports touchdown (the commander's auto-disarm ends it)."""

from __future__ import annotations

from slidequad_fc.land_detector import FlightPhase
from slidequad_fc.modes.base import FlightMode
from slidequad_fc.modes.nav_state import NavState


class Land(FlightMode):
    state = NavState.LAND
    needs_position = False  # a landing is what a vehicle without a position estimate does
    prevents_arming = True
    is_landing = True

    def activate(self, now_us: int) -> None:
        self.nav.follower.descend(self.nav.limits.land_speed_mps)

    def flight_phase(self) -> FlightPhase:
        return FlightPhase.LANDING
