"""The holds: PX4's Hold (and Go to, a hold with a point to fly to first), ArduCopter's Loiter and
PosHold, and its Brake.

Entered in flight, each brakes on the setpoint's line and holds where it stops; Brake stops at
ArduCopter's BRAKE_MODE_DECEL_RATE. Loiter and PosHold can climb without being left (ArduCopter's
user takeoff there, `climb`). With a pilot's sticks out of their dead bands they fly the sticks
(ArduCopter's curves, stick_shaping's ac_*): Loiter a velocity up to LOIT_SPEED in the heading's
frame, PosHold the sticks' lean angles; both the climb rate and the yaw rate; released, each holds
where the vehicle stops.
"""

from __future__ import annotations

import math

from slidequad_fc.land_detector import FlightPhase
from slidequad_fc.messages import TrajectorySetpoint, VehicleState
from slidequad_fc.manual_input import RcLossException
from slidequad_fc.frames import wrap_pi
from slidequad_fc.modes.base import FlightMode, ModeSetpoint
from slidequad_fc.modes.nav_state import NavState
from slidequad_fc.modes.takeoff import Takeoff
from slidequad_fc.modes.targets import tilt_acceleration_ned
from slidequad_fc.stick_shaping import ac_climb_rate, ac_loiter_speed_mps, ac_stick_lean_angles, ac_yaw_rate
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
        self._piloted = False  # the sticks fly it (out of their dead bands)
        self._yaw_rad = 0.0
        self._last_us: int | None = None

    def set_params(self, v: dict[str, float]) -> None:
        self._params = v

    def activate(self, now_us: int) -> None:
        self._climbing = self._piloted = False
        super().activate(now_us)

    def deactivate(self) -> None:
        self._climbing = self._piloted = False

    def setpoint(self, now_us: int, state: VehicleState) -> ModeSetpoint:
        sticks, p = self.nav.sticks, self._params
        dt_s = 0.0 if self._last_us is None else max(0.0, (now_us - self._last_us) * 1e-6)
        self._last_us = now_us
        if sticks is None or self._climbing:
            return super().setpoint(now_us, state)
        climb = ac_climb_rate(sticks, p)
        roll, pitch = ac_stick_lean_angles(sticks, p)
        yaw_rate = ac_yaw_rate(sticks, p)
        follower = self.nav.follower
        if climb == 0.0 and roll == 0.0 and pitch == 0.0 and yaw_rate == 0.0:
            if self._piloted:  # released: hold where the vehicle comes to rest
                self._piloted = False
                follower.reset(state.position_ned_m, self._yaw_rad)
            return super().setpoint(now_us, state)
        if self.nav.landed and climb <= 0.0:
            return super().setpoint(now_us, state)
        if not self._piloted:
            self._piloted, self._yaw_rad = True, follower.setpoint_yaw_rad
        self._yaw_rad = wrap_pi(self._yaw_rad + yaw_rate * dt_s)
        p_ned, v_ned = state.position_ned_m, state.velocity_ned_mps
        down = p_ned[2] if climb != 0.0 else follower.position_ned_m[2]
        if self.state is NavState.LOITER:  # a velocity in the heading's frame
            speed = ac_loiter_speed_mps(p)
            forward, right = max(-1.0, min(1.0, sticks.pitch)), max(-1.0, min(1.0, sticks.roll))
            norm = math.hypot(forward, right)
            if norm > 1.0:
                forward, right = forward / norm, right / norm
            c, s = math.cos(self._yaw_rad), math.sin(self._yaw_rad)
            velocity = (speed * (c * forward - s * right), speed * (s * forward + c * right), -climb)
            acceleration = (0.0, 0.0, 0.0)
        else:  # PosHold: the lean angles
            velocity = (v_ned[0], v_ned[1], -climb)
            acceleration = tilt_acceleration_ned(roll, pitch, self._yaw_rad)
        follower.reset((p_ned[0], p_ned[1], down), self._yaw_rad)
        return TrajectorySetpoint(now_us, (p_ned[0], p_ned[1], down), velocity, acceleration, self._yaw_rad)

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
