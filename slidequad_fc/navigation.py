"""Setpoint generation shared by the flight modes: straight legs at a cruise speed, holding, yaw.

Why the setpoint moves. The position loop (position_control) is a PID on the position error with
velocity and acceleration feed-forward. A far step setpoint would saturate the tilt and fly at
whatever speed the saturation gives; instead the setpoint itself travels each leg at a speed the
loop can track, its velocity and acceleration are fed forward, and the error the PID sees stays
small. Every mode (hold, takeoff, land, RTL, reposition, mission) drives one `PathFollower`, so
the setpoint is continuous in position and velocity across mode changes.

Speed along a leg of length L, s the distance travelled, per update of dt:
    v <- min(v + a_start dt, v_cruise, sqrt(2 a_stop (L - s)))
an acceleration-limited start, the cruise speed, and a deceleration ramp that stops exactly on
the target (the ramp is solved for the distance left after the step, so the discrete profile
brakes at exactly a_stop). The limits along the leg come from the per-axis ones (horizontal, up, down): the
largest speed or acceleration along the leg's direction that keeps every axis within its own
limit. `a_stop` is the acceleration opposite to the leg (braking a climb accelerates downwards).
A speed lowered mid-leg (DO_CHANGE_SPEED) is reached at a_stop, not by a step.

A brake stops the setpoint on its line at a_stop, or at a harder deceleration given with it
(ArduCopter's BRAKE mode), then holds there.

A new target while the setpoint moves: the setpoint first stops on its current line (braking at
a_stop), then starts the new leg from rest, so there is no velocity step and the path stays a
polyline. A target further along the same line (beyond the stopping point) continues the leg.

Passing a point (PX4's multicopter mission waypoints without hold time; `go_to(target, then=next)`):
the setpoint does not stop on `target` but turns onto the leg to `then` on a circular arc tangent
to both legs at the corner radius R from `target` (the waypoint's acceptance radius), at the
speed PX4's trajectory allows at a waypoint (TrajMath's computeMaxSpeedInWaypoint):
    v_corner = sqrt(a_turn R tan(alpha / 2)),  a_turn = MPC_ACC_HOR * MPC_XY_TRAJ_P
alpha the angle between the two legs at `target` (pi: straight on, no limit; 0: back, a stop),
which is exactly the speed of that arc (radius R tan(alpha / 2)) at a centripetal acceleration of
a_turn. It is further bounded by the cruise speed of both legs and, as PX4 plans only one point
ahead, by stopping at `then`. The leg before is flown with a ramp that ends at v_corner where the
arc begins; after the arc the setpoint heads for `then` and stops there unless told to pass it
too (a `go_to(then, then=...)` before it gets there only extends the plan). Legs shorter than R
are not passed (PX4: the waypoints overlap) and `target` is stopped on.

Bounded lead: the setpoint's clock slows when the vehicle falls behind and stops at a lead of
MPC_XY_ERR_MAX (PX4's "time stretch"; here on the 3-D error, since takeoff and landing legs are
vertical; on the vertical error alone while the horizontal estimate is unaided), full speed up to half that lead, so the setpoint never runs away from a vehicle that
cannot follow (a long leg at full tilt, a landing that has touched down).

Yaw: a commanded yaw (rad, NaN = keep the one held) is approached at MPC_YAWRAUTO_MAX, so a
180 deg turn does not arrive as a step in the attitude loop.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from slidequad_fc.frames import GRAVITY_MPS2
from slidequad_fc.messages import TrajectorySetpoint, VehicleState
from slidequad_fc.mission_protocol import SpeedType
from slidequad_fc.params import ParamDef

PARAMS = (
    ParamDef("MPC_XY_CRUISE", 5.0, 0.5, 20.0, "m/s", "Horizontal speed of legs in auto modes"),
    ParamDef("MPC_XY_VEL_MAX", 12.0, 0.5, 20.0, "m/s", "Largest horizontal speed a speed change may set"),
    ParamDef("MPC_Z_VEL_MAX_UP", 3.0, 0.2, 8.0, "m/s", "Climb speed of legs (a speed change may only lower it)"),
    ParamDef("MPC_Z_VEL_MAX_DN", 1.5, 0.2, 4.0, "m/s", "Descent speed of legs (a speed change may only lower it)"),
    ParamDef("MPC_ACC_HOR", 3.0, 0.2, 10.0, "m/s^2", "Horizontal acceleration of the setpoint"),
    ParamDef("MPC_ACC_UP_MAX", 4.0, 0.2, 9.0, "m/s^2", "Upward acceleration of the setpoint"),
    ParamDef("MPC_ACC_DOWN_MAX", 3.0, 0.2, 9.0, "m/s^2", "Downward acceleration of the setpoint"),
    ParamDef("MPC_XY_ERR_MAX", 2.0, 0.1, 20.0, "m", "Largest lead of the setpoint over the vehicle (3-D)"),
    ParamDef("MPC_YAWRAUTO_MAX", 45.0, 5.0, 360.0, "deg/s", "Yaw rate of the yaw setpoint in auto modes"),
    ParamDef("MPC_TKO_SPEED", 1.5, 0.1, 5.0, "m/s", "Climb speed of takeoffs"),
    ParamDef("MPC_LAND_SPEED", 0.7, 0.1, 3.0, "m/s", "Descent speed of landings"),
    ParamDef("NAV_ACC_RAD", 0.5, 0.05, 50.0, "m", "Horizontal acceptance radius of a point"),
    ParamDef("NAV_MC_ALT_RAD", 0.5, 0.05, 10.0, "m", "Vertical acceptance radius of a point"),
    ParamDef("MPC_XY_TRAJ_P", 0.5, 0.1, 1.0, "", "Share of MPC_ACC_HOR a passed waypoint's turn may use"),
)

_EPS = 1e-9
_ARRIVAL_M = 1e-6
_DOWN = (0.0, 0.0, 1.0)

Vector = tuple[float, float, float]


def _along(direction: Vector, horizontal: float, up: float, down: float) -> float:
    """The largest magnitude along unit `direction` whose horizontal, up and down parts stay within limits."""
    north, east, d = direction
    h = math.hypot(north, east)
    limit = horizontal / h if h > _EPS else math.inf
    if d < -_EPS:
        limit = min(limit, up / -d)
    elif d > _EPS:
        limit = min(limit, down / d)
    return limit


@dataclass(frozen=True, slots=True)
class SpeedLimits:
    """Speeds of a leg [m/s]: horizontal cruise, climb and descent."""

    horizontal_mps: float
    up_mps: float
    down_mps: float

    @classmethod
    def from_params(cls, v: dict[str, float]) -> "SpeedLimits":
        return cls(v["MPC_XY_CRUISE"], v["MPC_Z_VEL_MAX_UP"], v["MPC_Z_VEL_MAX_DN"])

    def along(self, direction: Vector) -> float:
        return _along(direction, self.horizontal_mps, self.up_mps, self.down_mps)


@dataclass(frozen=True, slots=True)
class MotionLimits:
    """How the setpoint may accelerate, lead the vehicle and turn."""

    acc_horizontal_mps2: float
    acc_up_mps2: float
    acc_down_mps2: float
    max_lead_m: float
    yaw_rate_radps: float
    turn_acc_mps2: float = 0.0  # centripetal acceleration of a passed point's arc (0: points are stopped on)

    @classmethod
    def from_params(cls, v: dict[str, float]) -> "MotionLimits":
        return cls(v["MPC_ACC_HOR"], v["MPC_ACC_UP_MAX"], v["MPC_ACC_DOWN_MAX"], v["MPC_XY_ERR_MAX"],
                   math.radians(v["MPC_YAWRAUTO_MAX"]), v["MPC_ACC_HOR"] * v["MPC_XY_TRAJ_P"])

    def acceleration_along(self, direction: Vector) -> float:
        return _along(direction, self.acc_horizontal_mps2, self.acc_up_mps2, self.acc_down_mps2)


@dataclass(frozen=True, slots=True)
class NavLimits:
    """The navigation tunables the modes and the mission executor share, read in one place
    (`Navigation.set_params`) and handed to both, so each parameter has one reader."""

    acceptance_m: float           # NAV_ACC_RAD: a point is reached within this horizontally
    altitude_acceptance_m: float  # NAV_MC_ALT_RAD: ... and this vertically
    takeoff_speed_mps: float      # MPC_TKO_SPEED
    land_speed_mps: float         # MPC_LAND_SPEED
    horizontal_max_mps: float     # MPC_XY_VEL_MAX: the cap of any speed change
    cruise: SpeedLimits           # the leg speeds before any speed change

    @classmethod
    def from_params(cls, v: dict[str, float]) -> "NavLimits":
        return cls(v["NAV_ACC_RAD"], v["NAV_MC_ALT_RAD"], v["MPC_TKO_SPEED"], v["MPC_LAND_SPEED"],
                   v["MPC_XY_VEL_MAX"], SpeedLimits.from_params(v))


def apply_speed_change(current: SpeedLimits, defaults: SpeedLimits, speed_type: int, speed_mps: float,
                       horizontal_max_mps: float) -> SpeedLimits:
    """MAV_CMD_DO_CHANGE_SPEED on `current`: ValueError (saying why) when it means nothing.

    Air and ground speed set the horizontal cruise (there is no wind model to tell them apart),
    climb and descent speed the vertical ones. -1: no change, -2: back to the default (common.xml).
    Horizontal speeds are capped at MPC_XY_VEL_MAX; vertical ones at their defaults, which are the
    MPC_Z_VEL_MAX_* limits themselves.
    """
    fields = {SpeedType.AIRSPEED: "horizontal_mps", SpeedType.GROUNDSPEED: "horizontal_mps",
              SpeedType.CLIMB_SPEED: "up_mps", SpeedType.DESCENT_SPEED: "down_mps"}
    field = fields.get(speed_type)
    if field is None:
        raise ValueError(f"speed type {speed_type} unknown")
    if speed_mps == -1.0:
        return current
    if speed_mps == -2.0:
        value = getattr(defaults, field)
    elif math.isfinite(speed_mps) and speed_mps > 0.0:
        cap = horizontal_max_mps if field == "horizontal_mps" else getattr(defaults, field)
        value = min(speed_mps, cap)
    else:
        raise ValueError(f"speed {speed_mps:g} m/s must be > 0, -1 or -2")
    values = {"horizontal_mps": current.horizontal_mps, "up_mps": current.up_mps, "down_mps": current.down_mps}
    values[field] = value
    return SpeedLimits(**values)


def within(point_ned_m: Vector, position_ned_m: Vector, horizontal_m: float, vertical_m: float) -> bool:
    """Whether `position_ned_m` is inside the acceptance cylinder around `point_ned_m`."""
    return (math.hypot(point_ned_m[0] - position_ned_m[0], point_ned_m[1] - position_ned_m[1]) <= horizontal_m
            and abs(point_ned_m[2] - position_ned_m[2]) <= vertical_m)


def _ramp_speed(v0_mps: float, remaining_m: float, a_stop_mps2: float, dt_s: float, final_mps: float = 0.0) -> float:
    """The speed after a step that leaves the setpoint on the braking curve v^2 = v_f^2 + 2 a d.

    Solved for the distance left *after* the step (travelled at the mean of v0 and v1), so the
    discrete profile brakes at exactly a_stop and ends at `final_mps` (rest, unless a point is
    passed) on the target, instead of lagging the curve by one step.
    """
    if math.isinf(remaining_m):
        return math.inf
    a_dt = a_stop_mps2 * dt_s
    discriminant = a_dt * a_dt + 8.0 * a_stop_mps2 * remaining_m - 4.0 * a_dt * v0_mps + 4.0 * final_mps * final_mps
    return max(0.0, 0.5 * (math.sqrt(discriminant) - a_dt)) if discriminant > 0.0 else 0.0


def _unit(vector: Vector) -> Vector | None:
    """`vector` scaled to length 1, None when it is (nearly) zero."""
    length = math.sqrt(sum(c * c for c in vector))
    return None if length < _ARRIVAL_M else tuple(c / length for c in vector)


def _wrap_pi(angle_rad: float) -> float:
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, slots=True)
class _Corner:
    """How a leg passes its target: the arc onto the leg to `then` (see the module notes)."""

    then: Vector                 # where the leg after the corner goes
    after: Vector | None         # the point after `then`, if `then` is to be passed too
    radius_m: float              # the corner radius R (tangent distance from the vertex)
    speed_mps: float             # v_corner, the speed on the arc
    exit_direction: Vector       # the direction of the leg after the corner
    center: Vector | None        # None: straight on (no arc)
    arc_radius_m: float
    normal: Vector               # from the arc's start towards its center
    angle_rad: float             # the turn, pi - alpha


@dataclass(frozen=True, slots=True)
class _Leg:
    """A straight leg: to `target`, or down without end when `target` is None (a landing)."""

    target: Vector | None
    direction: Vector
    speeds: SpeedLimits | None  # None: the follower's current cruise limits
    deceleration_mps2: float | None = None  # None: the motion limits' a_stop
    corner: _Corner | None = None  # None: the leg stops on its target
    then_radius_m: float = 0.0  # the corner radius at the corner's `then`, once that is to be passed too


@dataclass(slots=True)
class _Arc:
    """The setpoint on a corner's arc: the leg it left and how far round it is [rad]."""

    leg: _Leg
    start: Vector
    angle_rad: float = 0.0


class PathFollower:
    """Moves a position setpoint along straight legs and holds it at points (see the module notes).

    Time arrives in `update(now_us, ...)`; commands (`go_to`, `descend`, `brake`, `set_yaw`,
    `set_speeds`) take effect at the next update, so it can be updated at any rate.
    """

    def __init__(self, limits: MotionLimits, speeds: SpeedLimits, position_ned_m: Vector, yaw_rad: float):
        self.limits = limits
        self.speeds = speeds  # the cruise limits of legs that bring none of their own
        # whether the horizontal estimate may be flown on (slidequad_fc.horizontal_aiding): while it
        # may not, the vehicle is not steered horizontally, so only the vertical lead bounds the setpoint
        self.horizontal_aided = True
        self.reset(position_ned_m, yaw_rad)

    # ------------------------------------------------------------------ commands
    def reset(self, position_ned_m: Vector, yaw_rad: float) -> None:
        """Stand still at `position_ned_m` facing `yaw_rad`, forgetting any leg (arming, resting)."""
        self._position = (float(position_ned_m[0]), float(position_ned_m[1]), float(position_ned_m[2]))
        self._speed_mps = 0.0
        self._leg: _Leg | None = None
        self._arc: _Arc | None = None
        self._pending: tuple | None = None  # the _request (target, speeds, then, radius) to start after braking
        self._passed: Vector | None = None  # the last point passed without stopping
        self._yaw_rad = self._yaw_target_rad = yaw_rad
        self._last_us: int | None = None

    def go_to(self, target_ned_m: Vector, speeds: SpeedLimits | None = None, then: Vector | None = None,
              corner_radius_m: float = 0.0) -> None:
        """Fly a straight leg to `target_ned_m` and hold there; `speeds` None: the cruise limits.

        With `then`, pass `target_ned_m` on an arc of corner radius `corner_radius_m` and head for
        `then` instead of stopping (see the module notes on passing a point).
        """
        target = (float(target_ned_m[0]), float(target_ned_m[1]), float(target_ned_m[2]))
        after = None if then is None else (float(then[0]), float(then[1]), float(then[2]))
        if self._extends_plan(target, after, corner_radius_m):
            return
        self._request(target, speeds, after, corner_radius_m)

    def descend(self, speed_mps: float) -> None:
        """Go straight down at `speed_mps` until told otherwise: a landing, which ends on the ground."""
        self._request(None, SpeedLimits(math.inf, math.inf, speed_mps))

    def brake(self, deceleration_mps2: float | None = None) -> None:
        """Stop as soon as the acceleration limits (or `deceleration_mps2`, if given) allow and hold there."""
        self._pending = None
        self._leave_arc()
        leg = self._leg
        if leg is None or self._speed_mps == 0.0:
            self._leg = None
            return
        deceleration = self._a_stop(leg) if deceleration_mps2 is None else deceleration_mps2
        self._leg = _Leg(self._stopping_point(leg, deceleration), leg.direction, leg.speeds, deceleration)

    def set_yaw(self, yaw_rad: float) -> None:
        """Turn towards `yaw_rad` at the yaw rate limit; NaN keeps the yaw held."""
        if not math.isnan(yaw_rad):
            self._yaw_target_rad = _wrap_pi(yaw_rad)

    def set_speeds(self, speeds: SpeedLimits) -> None:
        """New cruise limits, for the leg being flown (if it uses them) and the ones after."""
        self.speeds = speeds

    # ------------------------------------------------------------------ queries
    @property
    def position_ned_m(self) -> Vector:
        return self._position

    @property
    def setpoint_yaw_rad(self) -> float:
        """The yaw the setpoint holds now (turning towards its target)."""
        return self._yaw_rad

    @property
    def arrived(self) -> bool:
        """The setpoint stands still on its last target (or where it was told to stop)."""
        return self._leg is None and self._pending is None and self._arc is None

    def passed(self, point_ned_m: Vector) -> bool:
        """Whether the setpoint has gone round `point_ned_m` without stopping (its arc is behind it)."""
        return self._passed is not None and math.dist(self._passed, point_ned_m) < _ARRIVAL_M

    @property
    def stopping_point_ned_m(self) -> Vector:
        """Where the setpoint would come to rest if told to brake now."""
        leg = self._straight_leg()
        if leg is None or self._speed_mps == 0.0:
            return self._position
        return self._stopping_point(leg, self._a_stop(leg))

    # ------------------------------------------------------------------ the setpoint
    def update(self, now_us: int, state: VehicleState) -> TrajectorySetpoint:
        """Advance the setpoint to `now_us` and return it (position, velocity and acceleration)."""
        dt_s = 0.0 if self._last_us is None else max(0.0, (now_us - self._last_us) * 1e-6)
        self._last_us = now_us
        self._turn(dt_s)
        if self._leg is None and self._pending is not None and self._arc is None:
            pending, self._pending = self._pending, None
            self._start(*pending)
        if self._arc is not None:
            return self._fly_arc(now_us, dt_s, self._time_stretch(state.position_ned_m))
        leg = self._leg
        if leg is None:
            return TrajectorySetpoint(now_us, self._position, yaw_rad=self._yaw_rad)
        stretch = self._time_stretch(state.position_ned_m)
        dt_leg_s = dt_s * stretch
        u = leg.direction
        a_start = self.limits.acceleration_along(u)
        a_stop = self._a_stop(leg)
        corner = leg.corner
        remaining_m = math.inf if leg.target is None else math.dist(self._position, leg.target)
        if corner is not None:  # the leg ends where its arc begins, at the corner's speed
            remaining_m = max(0.0, remaining_m - corner.radius_m)
        v0 = self._speed_mps
        v_ramp = _ramp_speed(v0, remaining_m, a_stop, dt_leg_s, 0.0 if corner is None else corner.speed_mps)
        v_goal = min((leg.speeds or self.speeds).along(u), v_ramp)
        v1 = min(max(v_goal, v0 - a_stop * dt_leg_s), v0 + a_start * dt_leg_s, v_ramp)
        step_m = 0.5 * (v0 + v1) * dt_leg_s
        if step_m >= remaining_m - _ARRIVAL_M:
            if corner is not None:  # at the arc: at the corner's speed, or slower if the leg was
                return self._enter_corner(now_us, leg, max(v0, v1))
            self._arrive(leg.target)
            return TrajectorySetpoint(now_us, self._position, yaw_rad=self._yaw_rad)
        self._position = tuple(p + step_m * c for p, c in zip(self._position, u))
        self._speed_mps = max(0.0, v1)
        # d/dt of the stretched profile: dv/dtau * stretch^2 (the stretch's own rate is left out)
        acc = (v1 - v0) / dt_leg_s * stretch * stretch if dt_leg_s > 0.0 else 0.0
        speed = self._speed_mps * stretch
        return TrajectorySetpoint(now_us, self._position, tuple(speed * c for c in u), tuple(acc * c for c in u),
                                  self._yaw_rad)

    def rest_on_ground(self, now_us: int, state: VehicleState) -> TrajectorySetpoint:
        """Idle on the ground: hold where the vehicle sits and ask for no thrust.

        The acceleration feed-forward of +g (down) asks for zero thrust; the position loop clamps
        it to its lowest collective, m (g - MPC_ACC_Z_MAX), which keeps the rotors turning and the
        attitude loop alive while the vehicle presses on the ground (PX4's "spooled up, landed").
        The follower stands at the vehicle's position, so a takeoff starts from where it sits.
        """
        self.reset(state.position_ned_m, self._yaw_target_rad)
        self._last_us = now_us
        return TrajectorySetpoint(now_us, self._position, (0.0, 0.0, 0.0), (0.0, 0.0, GRAVITY_MPS2), self._yaw_rad)

    # ------------------------------------------------------------------ internals
    def _request(self, target: Vector | None, speeds: SpeedLimits | None, then: Vector | None = None,
                 corner_radius_m: float = 0.0) -> None:
        """Start the leg now if that keeps the velocity continuous, else brake first and start it after."""
        self._leave_arc()
        current = self._leg
        if current is None or self._speed_mps == 0.0:
            self._pending = None
            self._start(target, speeds, then, corner_radius_m)
            return
        direction = _DOWN if target is None else _unit(tuple(t - p for t, p in zip(target, self._position)))
        same_line = direction is not None and sum(a * b for a, b in zip(direction, current.direction)) > 1.0 - 1e-9
        if same_line and (target is None or math.dist(self._position, target)
                          >= math.dist(self._position, self.stopping_point_ned_m)):
            self._leg, self._pending = _Leg(target, current.direction, speeds), None
            if then is not None:
                self._leg = self._with_corner(self._leg, then, corner_radius_m)
            return
        self.brake()
        self._pending = (target, speeds, then, corner_radius_m)

    def _extends_plan(self, target: Vector, then: Vector | None, corner_radius_m: float) -> bool:
        """A `go_to` of the point the setpoint is already heading for after its corner: only what
        follows that point changes (so a mission moving on to its next item never brakes)."""
        leg = self._arc.leg if self._arc is not None else self._leg
        if leg is None or leg.corner is None or self._pending is not None:
            return False
        corner = leg.corner
        if math.dist(corner.then, target) >= _ARRIVAL_M:
            return False
        if (corner.after is None) == (then is None) and (then is None or math.dist(corner.after, then) < _ARRIVAL_M):
            return True
        extended = dataclasses.replace(leg, corner=dataclasses.replace(corner, after=then),
                                       then_radius_m=0.0 if then is None else corner_radius_m)
        if self._arc is not None:
            self._arc.leg = extended
        else:
            self._leg = extended
        return True

    def _with_corner(self, leg: _Leg, then: Vector, radius_m: float) -> _Leg:
        """`leg` passing its target towards `then` (unchanged if that cannot be flown: see the notes)."""
        corner = self._plan_corner(self._position, leg, then, radius_m)
        return leg if corner is None else dataclasses.replace(leg, corner=corner)

    def _plan_corner(self, start: Vector, leg: _Leg, then: Vector, radius_m: float) -> _Corner | None:
        """The corner of `leg` (from `start`) onto the leg to `then`; None where it is to be stopped on."""
        vertex = leg.target
        exit_vector = tuple(t - v for t, v in zip(then, vertex))
        exit_length_m = math.sqrt(sum(c * c for c in exit_vector))
        if (radius_m <= 0.0 or self.limits.turn_acc_mps2 <= 0.0 or exit_length_m <= radius_m
                or math.dist(start, vertex) <= radius_m):
            return None
        u_in = leg.direction
        u_out = tuple(c / exit_length_m for c in exit_vector)
        cos_turn = max(-1.0, min(1.0, sum(a * b for a, b in zip(u_in, u_out))))
        turn_rad = math.acos(cos_turn)  # pi - alpha
        speeds = leg.speeds or self.speeds
        a_stop_out = self.limits.acceleration_along(tuple(-c for c in u_out))
        speed = min(speeds.along(u_in), speeds.along(u_out), math.sqrt(2.0 * a_stop_out * (exit_length_m - radius_m)))
        if turn_rad < 1e-6:  # straight on
            return _Corner(then, None, 0.0, speed, u_out, None, math.inf, u_in, 0.0)
        half_alpha = 0.5 * (math.pi - turn_rad)
        speed = min(speed, math.sqrt(self.limits.turn_acc_mps2 * radius_m * math.tan(half_alpha)))
        if speed <= 0.0:
            return None
        arc_radius_m = radius_m * math.tan(half_alpha)
        normal = _unit(tuple(o - cos_turn * i for o, i in zip(u_out, u_in)))
        start_point = tuple(v - radius_m * i for v, i in zip(vertex, u_in))
        center = tuple(p + arc_radius_m * n for p, n in zip(start_point, normal))
        return _Corner(then, None, radius_m, speed, u_out, center, arc_radius_m, normal, turn_rad)

    def _enter_corner(self, now_us: int, leg: _Leg, speed_mps: float) -> TrajectorySetpoint:
        corner = leg.corner
        self._speed_mps = min(max(0.0, speed_mps), corner.speed_mps)
        start = tuple(v - corner.radius_m * i for v, i in zip(leg.target, leg.direction))
        self._position = start
        if corner.center is None:
            self._leave_corner(leg)
        else:
            self._arc = _Arc(leg, start)
        u = leg.direction if self._arc is not None else self._leg.direction
        speed = self._speed_mps
        return TrajectorySetpoint(now_us, self._position, tuple(speed * c for c in u), (0.0, 0.0, 0.0), self._yaw_rad)

    def _fly_arc(self, now_us: int, dt_s: float, stretch: float) -> TrajectorySetpoint:
        """Round the arc at the corner's speed (on the stretched clock, as a leg)."""
        arc = self._arc
        corner = arc.leg.corner
        arc.angle_rad += self._speed_mps * dt_s * stretch / corner.arc_radius_m
        speed = self._speed_mps * stretch
        if arc.angle_rad >= corner.angle_rad:
            self._leave_corner(arc.leg)
            return TrajectorySetpoint(now_us, self._position, tuple(speed * c for c in corner.exit_direction),
                                      (0.0, 0.0, 0.0), self._yaw_rad)
        self._position, tangent = self._on_arc(arc)
        centripetal = speed * speed / corner.arc_radius_m
        to_center = tuple((c - p) / corner.arc_radius_m for c, p in zip(corner.center, self._position))
        return TrajectorySetpoint(now_us, self._position, tuple(speed * c for c in tangent),
                                  tuple(centripetal * c for c in to_center), self._yaw_rad)

    @staticmethod
    def _on_arc(arc: _Arc) -> tuple[Vector, Vector]:
        """The point `arc.angle_rad` round the arc and the direction of travel there."""
        corner, u_in = arc.leg.corner, arc.leg.direction
        c, s = math.cos(arc.angle_rad), math.sin(arc.angle_rad)
        r = corner.arc_radius_m
        position = tuple(m - r * (n * c - i * s) for m, n, i in zip(corner.center, corner.normal, u_in))
        tangent = tuple(n * s + i * c for n, i in zip(corner.normal, u_in))
        return position, tangent

    def _leave_corner(self, leg: _Leg) -> None:
        """Round the corner: the setpoint is on the leg to `then`, at the corner's speed."""
        corner = leg.corner
        self._arc = None
        self._passed = leg.target
        self._position = tuple(v + corner.radius_m * o for v, o in zip(leg.target, corner.exit_direction))
        nxt = _Leg(corner.then, corner.exit_direction, leg.speeds)
        if corner.after is not None:
            nxt = self._with_corner(nxt, corner.after, leg.then_radius_m)
        self._leg = nxt

    def _leave_arc(self) -> None:
        """Stop following the arc where the setpoint is: a straight leg along its direction of travel,
        which the caller (a brake, a new leg) replaces at once."""
        arc = self._arc
        if arc is None:
            return
        self._arc = None
        self._position, tangent = self._on_arc(arc)
        corner = arc.leg.corner
        self._leg = _Leg(corner.then, tangent, arc.leg.speeds)

    def _straight_leg(self) -> _Leg | None:
        """The leg being flown, as a straight one (on an arc: along the direction of travel)."""
        if self._arc is None:
            return self._leg
        _, tangent = self._on_arc(self._arc)
        return _Leg(None, tangent, self._arc.leg.speeds)

    def _a_stop(self, leg: _Leg) -> float:
        """The deceleration that ends `leg`: its own (a brake's), else the limit opposite to it."""
        if leg.deceleration_mps2 is not None:
            return leg.deceleration_mps2
        return self.limits.acceleration_along(tuple(-c for c in leg.direction))

    def _stopping_point(self, leg: _Leg, deceleration_mps2: float) -> Vector:
        distance = self._speed_mps ** 2 / (2.0 * deceleration_mps2)
        if leg.target is not None:
            distance = min(distance, math.dist(self._position, leg.target))
        return tuple(p + distance * u for p, u in zip(self._position, leg.direction))

    def _start(self, target: Vector | None, speeds: SpeedLimits | None, then: Vector | None = None,
               corner_radius_m: float = 0.0) -> None:
        """Begin a leg from the setpoint's position, from rest (callers brake first)."""
        if target is None:
            self._leg = _Leg(None, _DOWN, speeds)
            return
        direction = _unit(tuple(t - p for t, p in zip(target, self._position)))
        if direction is None:  # there already
            self._arrive(target)
            return
        self._leg = _Leg(target, direction, speeds)
        if then is not None:
            self._leg = self._with_corner(self._leg, then, corner_radius_m)

    def _arrive(self, target: Vector) -> None:
        self._position = target
        self._speed_mps = 0.0
        self._leg = None

    def _time_stretch(self, vehicle_ned_m: Vector) -> float:
        if self.horizontal_aided:
            lead_m = math.dist(self._position, vehicle_ned_m)
        else:  # a drifting dead-reckoned position must not hold up a blind descent
            lead_m = abs(self._position[2] - vehicle_ned_m[2])
        return min(1.0, max(0.0, 2.0 * (1.0 - lead_m / self.limits.max_lead_m)))

    def _turn(self, dt_s: float) -> None:
        error = _wrap_pi(self._yaw_target_rad - self._yaw_rad)
        step = self.limits.yaw_rate_radps * dt_s
        self._yaw_rad = _wrap_pi(self._yaw_rad + max(-step, min(step, error)))
