"""The holds: PX4's Hold (and Go to, a hold with a point to fly to first), ArduCopter's Loiter and
PosHold without a pilot, and its Brake.

Entered in flight, each brakes on the setpoint's line and holds where it stops; Brake stops at
ArduCopter's BRAKE_MODE_DECEL_RATE. Loiter and PosHold can climb without being left (ArduCopter's
user takeoff there, `climb_to`).
"""

from __future__ import annotations

import math

from slidequad_fc.land_detector import FlightPhase
from slidequad_fc.messages import VehicleState
from slidequad_fc.manual_input import RcLossException
from slidequad_fc.modes.base import FlightMode
from slidequad_fc.modes.nav_state import NavState
from slidequad_fc.modes.takeoff import Takeoff
from slidequad_fc.navigation import Vector

# ArduCopter's Brake deceleration (BRAKE_MODE_DECEL_RATE, 750 cm/s^2: a constant, not a parameter)
BRAKE_DECEL_MPS2 = 7.5


class Hold(FlightMode):
    """PX4 Hold: stop and hold; `reposition` flies to a point first (DO_REPOSITION)."""
    rc_loss_exception = RcLossException.AUTO

    state = NavState.HOLD
    is_hold = True

    def activate(self, now_us: int) -> None:
        self.nav.follower.brake()

    def reposition(self, target_ned_m: Vector | None, yaw_rad: float) -> None:
        """Fly to `target_ned_m` (None or NaN components: where the vehicle stops), turning to
        `yaw_rad` (NaN keeps the yaw)."""
        follower = self.nav.follower
        stop = follower.stopping_point_ned_m
        wanted = target_ned_m if target_ned_m is not None else (math.nan,) * 3
        follower.go_to(tuple(s if math.isnan(t) else float(t) for s, t in zip(stop, wanted)))
        follower.set_yaw(yaw_rad)


class PilotHold(Hold):
    """ArduCopter's Loiter and PosHold: with no pilot, a hold that can also climb in place."""

    def __init__(self, nav, state: NavState):
        super().__init__(nav)
        self.state = state
        self._climbing = False

    def activate(self, now_us: int) -> None:
        self._climbing = False
        super().activate(now_us)

    def deactivate(self) -> None:
        self._climbing = False

    def climb(self, takeoff: Takeoff) -> None:
        """Fly `takeoff`'s climb without leaving the mode."""
        self._climbing = True
        takeoff.start_climb()

    def update(self, now_us: int, state: VehicleState) -> NavState | None:
        if self._climbing:
            self._climbing = not self.nav.follower.arrived
        return None

    def wants_flight(self) -> bool:
        return self._climbing

    def flight_phase(self) -> FlightPhase:
        return FlightPhase.TAKEOFF if self._climbing else FlightPhase.CRUISE


class Brake(Hold):
    """ArduCopter's Brake: stop hard, then hold; not a mode to arm in."""

    state = NavState.BRAKE
    prevents_arming = True

    def activate(self, now_us: int) -> None:
        self.nav.follower.brake(BRAKE_DECEL_MPS2)
