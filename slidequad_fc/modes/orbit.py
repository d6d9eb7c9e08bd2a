"""Orbit (PX4's NAVIGATION_STATE_ORBIT, shown as POSCTL sub mode ORBIT): circle a centre at a
radius and tangential speed, yawing as asked (MAV_CMD_DO_ORBIT, QGC's fly-view "Orbit").

PX4's flight task (FlightTaskOrbit):
- Entering the mode: a 1 m circle at 1 m/s clockwise round where the vehicle is, at its altitude;
  the yaw behaviour is MC_ORBIT_YAW_MOD's.
- A command (`command`): the radius's sign is the direction (positive clockwise seen from above),
  its magnitude the radius, which must be 1 m .. MC_ORBIT_RAD_MAX (else "Orbit radius limit
  exceeded" and PX4's failsafe task holds the vehicle where it stops, until a command it can
  fly); NaN keeps the radius and direction. The speed (NaN: keep) is limited to MPC_XY_VEL_MAX and
  then to what 2 m/s^2 of centripetal acceleration allows, v^2 < a r (the speed gives way, a
  small radius is the safer one). The yaw behaviour (ORBIT_YAW_BEHAVIOUR, NaN: keep), the centre's latitude/longitude and
  altitude (NaN: keep) follow. The heading at the command is kept for HOLD_INITIAL_HEADING.
- Off the circle (more than 2 m from the radius, or off the centre's altitude by NAV_MC_ALT_RAD),
  the vehicle first flies straight to the nearest point of the circle at the centre's altitude,
  facing the centre; on it, it circles: the setpoint is the nearest point of the circle, with
  the tangential velocity and the centripetal acceleration v^2 / r as feed-forward.
- Yaw: 0 front to the centre, 1 the initial heading, 2 uncontrolled (held), 3 front tangent to
  the circle, 4 the pilot's yaw stick (held here: no yaw stick is flown), at MPC_YAWRAUTO_MAX.
`status` is what ORBIT_EXECUTION_STATUS reports: the signed radius and the centre.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from slidequad_fc.frames import wrap_pi
from slidequad_fc.messages import TrajectorySetpoint, VehicleState
from slidequad_fc.modes.base import FlightMode, ModeSetpoint
from slidequad_fc.modes.nav_state import NavState
from slidequad_fc.navigation import Vector
from slidequad_fc.params import ParamDef, ParamKind

PARAMS = (
    ParamDef("MC_ORBIT_RAD_MAX", 1000.0, 1.0, 10000.0, "m", "Largest orbit radius"),
    ParamDef("MC_ORBIT_YAW_MOD", 0, 0, 4, "", "Orbit yaw: 0 to the centre, 1 initial heading, 2 uncontrolled, "
             "3 tangent, 4 yaw stick", kind=ParamKind.INT32),
)

RADIUS_MIN_M = 1.0
ACCELERATION_MAX_MPS2 = 2.0
ON_CIRCLE_M = 2.0
RADIUS_REFUSED = "Orbit radius limit exceeded"
FRONT_TO_CENTER, HOLD_INITIAL_HEADING, UNCONTROLLED, FRONT_TANGENT, RC_CONTROLLED = range(5)


class OrbitStatus(NamedTuple):
    """The circle flown: radius [m], negative counter-clockwise, and its centre in local NED."""

    radius_m: float
    center_ned_m: Vector


class Orbit(FlightMode):
    state = NavState.ORBIT
    prevents_arming = True

    def __init__(self, nav, params: dict[str, float]):
        super().__init__(nav)
        self.set_params(params)
        self._velocity_mps = 1.0
        self._radius_m = RADIUS_MIN_M
        self._center: Vector = (0.0, 0.0, 0.0)
        self._yaw_behaviour = FRONT_TO_CENTER
        self._initial_heading_rad = 0.0
        self._approaching = True
        self._approach_point: Vector | None = None
        self._failed = False
        self._yaw_rad = 0.0
        self._last_us: int | None = None

    def set_params(self, v: dict[str, float]) -> None:
        self._radius_max_m = v["MC_ORBIT_RAD_MAX"]
        self._yaw_mode = int(v["MC_ORBIT_YAW_MOD"])

    @property
    def status(self) -> OrbitStatus:
        return OrbitStatus(math.copysign(self._radius_m, self._velocity_mps), self._center)

    def activate(self, now_us: int) -> None:
        state = self.nav.state
        self._radius_m, self._velocity_mps = self._sanitized(RADIUS_MIN_M, 1.0)
        self._center = state.position_ned_m
        self._initial_heading_rad = state.yaw_rad
        self._yaw_behaviour = self._yaw_mode
        self._approaching, self._approach_point, self._failed = True, None, False

    def command(self, radius_m: float, speed_mps: float, yaw_behaviour: float, center_ned_m: Vector) -> str:
        """DO_ORBIT's parameters (NaN: keep), flying armed; a refusal ("" if taken), after which the
        vehicle holds."""
        clockwise, radius, speed = self._velocity_mps > 0.0, self._radius_m, abs(self._velocity_mps)
        if math.isfinite(radius_m):
            clockwise, radius = radius_m > 0.0, abs(radius_m)
        if math.isfinite(speed_mps):
            speed = speed_mps
        refusal = ""
        if RADIUS_MIN_M <= radius <= self._radius_max_m:
            self._radius_m, self._velocity_mps = self._sanitized(radius, speed if clockwise else -speed)
        else:
            refusal = RADIUS_REFUSED
        if math.isfinite(yaw_behaviour):
            self._yaw_behaviour = int(yaw_behaviour)
        state = self.nav.state
        self._initial_heading_rad = state.yaw_rad
        self._center = tuple(c if math.isnan(n) else n for c, n in zip(self._center, center_ned_m))
        if refusal:
            self._failed = True
            self.nav.follower.reset(state.position_ned_m, state.yaw_rad)
            self.nav.follower.brake()
            return refusal
        if self._failed or not self._on_circle(state):  # a good command after a refused one flies again
            self._failed = False
            self._approaching, self._approach_point = True, None
        return refusal

    def _sanitized(self, radius_m: float, velocity_mps: float) -> tuple[float, float]:
        radius = min(self._radius_max_m, max(RADIUS_MIN_M, radius_m))
        speed_max_mps = self.nav.limits.horizontal_max_mps
        velocity = max(-speed_max_mps, min(speed_max_mps, velocity_mps))
        if velocity * velocity >= ACCELERATION_MAX_MPS2 * radius:
            velocity = math.copysign(math.sqrt(ACCELERATION_MAX_MPS2 * radius), velocity)
        return radius, velocity

    def _on_circle(self, state: VehicleState) -> bool:
        p, c = state.position_ned_m, self._center
        return (abs(math.hypot(p[0] - c[0], p[1] - c[1]) - self._radius_m) < ON_CIRCLE_M
                and abs(p[2] - c[2]) < self.nav.limits.altitude_acceptance_m)

    def wants_flight(self) -> bool:
        return True

    def setpoint(self, now_us: int, state: VehicleState) -> ModeSetpoint:
        follower = self.nav.follower
        if self._failed:
            return follower.update(now_us, state)
        if self._approaching and self._on_circle(state):
            self._approaching = False
            self._approach_point = None
            self._yaw_rad, self._last_us = follower.update(now_us, state).yaw_rad, now_us
        if self._approaching:
            return self._approach(now_us, state)
        setpoint = self._circle(now_us, state)
        follower.reset(state.position_ned_m, setpoint.yaw_rad)  # a later mode starts from here
        return setpoint

    def _approach(self, now_us: int, state: VehicleState) -> TrajectorySetpoint:
        """Straight to the nearest point of the circle (taken when the approach starts), facing the centre."""
        p, c = state.position_ned_m, self._center
        follower = self.nav.follower
        if self._approach_point is None:
            unit = self._unit_from_center(p)
            self._approach_point = (c[0] + unit[0] * self._radius_m, c[1] + unit[1] * self._radius_m, c[2])
            follower.go_to(self._approach_point)
        if math.hypot(c[0] - p[0], c[1] - p[1]) > 1e-6:
            follower.set_yaw(math.atan2(c[1] - p[1], c[0] - p[0]))
        return follower.update(now_us, state)

    def _unit_from_center(self, position: Vector) -> tuple[float, float]:
        dn, de = position[0] - self._center[0], position[1] - self._center[1]
        distance = math.hypot(dn, de)
        return (dn / distance, de / distance) if distance > 1e-6 else (1.0, 0.0)

    def _circle(self, now_us: int, state: VehicleState) -> TrajectorySetpoint:
        c, r, v = self._center, self._radius_m, self._velocity_mps
        unit = self._unit_from_center(state.position_ned_m)
        position = (c[0] + unit[0] * r, c[1] + unit[1] * r, c[2])
        velocity = (-unit[1] * v, unit[0] * v, 0.0)
        acceleration = (-unit[0] * v * v / r, -unit[1] * v * v / r, 0.0)
        dt_s = 0.0 if self._last_us is None else max(0.0, (now_us - self._last_us) * 1e-6)
        self._last_us = now_us
        wanted = self._yaw_target(state)
        if not math.isnan(wanted):
            step = self.nav.follower.limits.yaw_rate_radps * dt_s
            self._yaw_rad = wrap_pi(self._yaw_rad + max(-step, min(step, wrap_pi(wanted - self._yaw_rad))))
        return TrajectorySetpoint(now_us, position, velocity, acceleration, self._yaw_rad)

    def _yaw_target(self, state: VehicleState) -> float:
        c, p = self._center, state.position_ned_m
        dn, de = p[0] - c[0], p[1] - c[1]
        behaviour = self._yaw_behaviour
        if behaviour == HOLD_INITIAL_HEADING:
            return self._initial_heading_rad
        if behaviour in (UNCONTROLLED, RC_CONTROLLED):
            return math.nan
        if behaviour == FRONT_TANGENT:
            sign = 1.0 if self._velocity_mps > 0.0 else -1.0
            return math.atan2(sign * dn, -sign * de)
        return wrap_pi(math.atan2(-de, -dn))
