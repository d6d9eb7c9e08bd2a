"""Follow Me (PX4's Follow Target, AUTO sub mode FOLLOW_TARGET): keep FLW_TGT_DST from a moving
target, at FLW_TGT_FA from its course, FLW_TGT_HT above home, facing it.

The target reports itself (FOLLOW_TARGET from QGC or MAVSDK's FollowMe, decoded into
`TargetReport`s); reports are taken only while the mode flies, as PX4 starts its target estimator
with the mode (target_estimator.py). PX4's flight task, per position cycle:
- The estimate is smoothed by a second-order reference model (1 rad/s, damping 0.7071), reset to
  the estimate when it first becomes valid or after 1.5 s without a valid one.
- The target's course is the direction of its smoothed velocity, updated only while both the
  smoothed and the raw speed are at least 1 m/s (so it holds when the target stops); it starts at
  0 (north) when the mode is entered.
- The orbit angle (where the vehicle stands as seen from the target, 0 north, clockwise) moves
  towards course + FLW_TGT_FA at most FLW_TGT_MAX_VEL / distance rad/s, accelerating at
  2 m/s^2 / distance, braking to arrive (PX4's trajectory on the angle; jerk is not limited here).
  So a change of the follow angle, or a turn of the target, flies round the target.
- The vehicle's point is the target + FLW_TGT_DST (cos, sin) of the orbit angle, at FLW_TGT_HT
  above home (FLW_TGT_ALT_M 0, and 1: without a range sensor the terrain is home's) or above the
  target (2), flown with the target's velocity plus the orbit's tangential velocity and its
  centripetal and tangential accelerations as feed-forward. More than 3 m off that height, only
  the height is flown first.
- Yaw faces the target while it is more than 1 m away.
- Below 1 m above home the vehicle climbs slowly (0.5 m/s) first.
- No valid estimate (no report with a position yet): hold where the vehicle is. A target whose
  reports stop is stale after 3 s: its last position is kept with zero velocity, so the vehicle
  holds its place behind it (PX4 has no failsafe for a lost target).
The pilot's sticks (when present) adjust what is flown, as PX4's do, each only while the vehicle
is within half a second of adjustment of its setpoint (so the setting never runs away from it):
throttle the height at 1.5 m/s (1..100 m), pitch forward the distance at 2 m/s (1..100 m), roll
right the follow angle clockwise at 1.5 rad/s or FLW_TGT_MAX_VEL / distance if lower, through
PX4's stick shaping (MPC_HOLD_DZ, MPC_XY_MAN_EXPO, MPC_Z_MAN_EXPO). A change of FLW_TGT_HT,
FLW_TGT_DST or FLW_TGT_FA sets that setting again; entering the mode starts from the parameters.
"""

from __future__ import annotations

import math

from slidequad_fc.frames import wrap_pi
from slidequad_fc.messages import TrajectorySetpoint, VehicleState
from slidequad_fc.modes.base import FlightMode, ModeSetpoint
from slidequad_fc.modes.nav_state import NavState
from slidequad_fc.modes.target_estimator import TargetEstimator
from slidequad_fc.params import ParamDef, ParamKind
from slidequad_fc.setpoints import TargetReport
from slidequad_fc.stick_shaping import px4_shaped, stick_params

PARAMS = (
    ParamDef("FLW_TGT_RS", 0.1, 0.0, 1.0, "", "Follow target estimator responsiveness (lower: smoother, slower)"),
    ParamDef("FLW_TGT_HT", 8.0, 8.0, 1000.0, "m", "Follow target height above home (or the target)"),
    ParamDef("FLW_TGT_DST", 8.0, 1.0, 1000.0, "m", "Follow target horizontal distance"),
    ParamDef("FLW_TGT_FA", 180.0, -180.0, 180.0, "deg", "Follow angle from the target's course (0 front, clockwise)"),
    ParamDef("FLW_TGT_ALT_M", 0, 0, 2, "", "Follow altitude: 0 above home, 1 above terrain, 2 above the target",
             kind=ParamKind.INT32),
    ParamDef("FLW_TGT_MAX_VEL", 5.0, 0.0, 20.0, "m/s", "Largest tangential speed flying round the target"),
)

TRACK_TARGET_ALTITUDE = 2
FILTER_OMEGA_RADPS = 1.0
FILTER_DAMPING = 0.7071
FILTER_TIMEOUT_US = 1_500_000
COURSE_SPEED_MPS = 1.0
ORBIT_ACC_MPS2 = 2.0
ALT_ACCEPTANCE_M = 3.0
YAW_MIN_DISTANCE_M = 1.0
SAFETY_ALTITUDE_M = 1.0
EMERGENCY_ASCENT_MPS = 0.5
HEIGHT_ADJUST_MPS, DISTANCE_ADJUST_MPS, ANGLE_ADJUST_RADPS = 1.5, 2.0, 1.5  # at full stick
ADJUST_WINDOW_S = 0.5
ADJUST_LIMITS_M = (1.0, 100.0)

Vector = tuple[float, float, float]


class _ReferenceModel:
    """A second-order low-pass on a position, fed its velocity too (PX4's reference model)."""

    def __init__(self):
        self.position: Vector | None = None
        self.velocity: Vector = (0.0, 0.0, 0.0)

    def reset(self, position: Vector, velocity: Vector) -> None:
        self.position, self.velocity = position, velocity

    def update(self, dt_s: float, position: Vector, velocity: Vector) -> None:
        k, d = FILTER_OMEGA_RADPS ** 2, 2.0 * FILTER_DAMPING * FILTER_OMEGA_RADPS
        acc = [k * (position[i] - self.position[i]) + d * (velocity[i] - self.velocity[i]) for i in range(3)]
        self.velocity = tuple(self.velocity[i] + acc[i] * dt_s for i in range(3))
        self.position = tuple(self.position[i] + self.velocity[i] * dt_s for i in range(3))


class FollowTarget(FlightMode):
    state = NavState.FOLLOW_TARGET
    needs_home = True
    prevents_arming = True

    def __init__(self, nav, params: dict[str, float]):
        super().__init__(nav)
        self.estimator = TargetEstimator(params["FLW_TGT_RS"])
        self._filter = _ReferenceModel()
        self._active = False
        self._settings = (None, None, None)
        self.set_params(params)
        self._reset()

    def set_params(self, v: dict[str, float]) -> None:
        self.estimator.set_responsiveness(v["FLW_TGT_RS"])
        settings = (v["FLW_TGT_HT"], v["FLW_TGT_DST"], v["FLW_TGT_FA"])
        previous, self._settings = self._settings, settings
        if settings[0] != previous[0]:
            self.height_m = settings[0]
        if settings[1] != previous[1]:
            self.distance_m = settings[1]
        if settings[2] != previous[2]:
            self.follow_angle_rad = wrap_pi(math.radians(settings[2]))
        self.track_target_altitude = int(v["FLW_TGT_ALT_M"]) == TRACK_TARGET_ALTITUDE
        self.max_tangential_mps = v["FLW_TGT_MAX_VEL"]
        self._stick_params = stick_params(v)

    def _reset(self) -> None:
        self.estimator.reset()
        self._filter = _ReferenceModel()
        self._last_valid_us: int | None = None
        self.course_rad = 0.0
        self.orbit_angle_rad = 0.0
        self._orbit_rate_radps = 0.0
        self._hold: Vector | None = None
        self._yaw_rad = math.nan
        self._last_us: int | None = None
        self._setpoint_down_m = math.nan

    def take(self, now_us: int, report: TargetReport) -> None:
        """A report of the target; heard only while the mode flies."""
        if self._active:
            self.estimator.predict(now_us)
            self.estimator.fuse(report)

    def activate(self, now_us: int) -> None:
        self._reset()
        self.height_m, self.distance_m = self._settings[0], self._settings[1]
        self.follow_angle_rad = wrap_pi(math.radians(self._settings[2]))
        self._active = True
        state = self.nav.state
        self._yaw_rad = state.yaw_rad if state is not None else 0.0

    def on_arming(self, now_us: int) -> NavState | None:
        self.activate(now_us)
        return None

    def deactivate(self) -> None:
        self._active = False
        self._reset()

    def wants_flight(self) -> bool:
        return self._active

    def setpoint(self, now_us: int, state: VehicleState) -> ModeSetpoint:
        if self.nav.landed and not self.wants_flight():
            return self.nav.follower.rest_on_ground(now_us, state)
        dt_s = 0.0 if self._last_us is None else max(0.0, (now_us - self._last_us) * 1e-6)
        self._last_us = now_us
        self.nav.follower.reset(state.position_ned_m, state.yaw_rad)  # a later mode starts from here
        estimator = self.estimator
        estimator.predict(now_us)
        if not estimator.valid:
            if self._hold is None:
                self._hold = state.position_ned_m
            return TrajectorySetpoint(now_us, self._hold, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self._yaw_rad)
        self._hold = None
        return self._follow(now_us, state, dt_s)

    def _follow(self, now_us: int, state: VehicleState, dt_s: float) -> TrajectorySetpoint:
        estimator, model = self.estimator, self._filter
        timed_out = self._last_valid_us is None or now_us - self._last_valid_us > FILTER_TIMEOUT_US
        self._last_valid_us = now_us
        if model.position is None or timed_out:
            model.reset(estimator.position_ned_m, estimator.velocity_ned_mps)
        else:
            model.update(dt_s, estimator.position_ned_m, estimator.velocity_ned_mps)
        target_p, target_v = model.position, model.velocity
        if self.nav.sticks is not None:
            self._adjust_by_sticks(state, target_p, dt_s)
        if (math.hypot(target_v[0], target_v[1]) >= COURSE_SPEED_MPS
                and math.hypot(*estimator.velocity_ned_mps[:2]) >= COURSE_SPEED_MPS):
            self.course_rad = math.atan2(target_v[1], target_v[0])
        tangential_acc = self._advance_orbit(dt_s)
        d, angle, rate = self.distance_m, self.orbit_angle_rad, self._orbit_rate_radps
        radial = (math.cos(angle), math.sin(angle))
        tangent = (-radial[1], radial[0])
        home_down = self.nav.home.position_ned_m[2]
        down = (target_p[2] if self.track_target_altitude else home_down) - self.height_m
        desired = (target_p[0] + d * radial[0], target_p[1] + d * radial[1], down)
        p = state.position_ned_m
        if abs(desired[2] - p[2]) < ALT_ACCEPTANCE_M:
            speed = rate * d
            position = desired
            velocity = (tangent[0] * speed + target_v[0], tangent[1] * speed + target_v[1], 0.0)
            acc = tuple(-radial[i] * speed * speed / d + tangent[i] * tangential_acc * d for i in range(2))
            acceleration = (acc[0], acc[1], 0.0)
        else:
            position, velocity, acceleration = (p[0], p[1], desired[2]), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        to_target = (target_p[0] - p[0], target_p[1] - p[1])
        if math.hypot(*to_target) > YAW_MIN_DISTANCE_M:
            self._yaw_rad = math.atan2(to_target[1], to_target[0])
        if home_down - p[2] < SAFETY_ALTITUDE_M:
            position, velocity, acceleration = (p[0], p[1], p[2]), (0.0, 0.0, -EMERGENCY_ASCENT_MPS), (0.0, 0.0, 0.0)
        self._setpoint_down_m = position[2]
        return TrajectorySetpoint(now_us, position, velocity, acceleration, self._yaw_rad)

    def _adjust_by_sticks(self, state: VehicleState, target_p: Vector, dt_s: float) -> None:
        """PX4's stick adjustments of height, distance and follow angle (module notes)."""
        shaped = px4_shaped(self.nav.sticks, self._stick_params)
        p = state.position_ned_m
        low, high = ADJUST_LIMITS_M
        if abs(self._setpoint_down_m - p[2]) < HEIGHT_ADJUST_MPS * ADJUST_WINDOW_S:
            self.height_m = min(high, max(low, self.height_m - HEIGHT_ADJUST_MPS * shaped.down * dt_s))
        to_target = (target_p[0] - p[0], target_p[1] - p[1])
        if abs(math.hypot(*to_target) - self.distance_m) < DISTANCE_ADJUST_MPS * ADJUST_WINDOW_S:
            self.distance_m = min(high, max(low, self.distance_m + DISTANCE_ADJUST_MPS * shaped.forward * dt_s))
        measured = math.atan2(-to_target[1], -to_target[0])  # from the target to the vehicle
        if abs(wrap_pi(measured - self.orbit_angle_rad)) < ANGLE_ADJUST_RADPS * ADJUST_WINDOW_S:
            rate = min(ANGLE_ADJUST_RADPS, self.max_tangential_mps / self.distance_m)
            self.follow_angle_rad = wrap_pi(self.follow_angle_rad + rate * shaped.right * dt_s)

    def _advance_orbit(self, dt_s: float) -> float:
        """Move the orbit angle towards course + follow angle; returns its angular acceleration."""
        d = self.distance_m
        rate_max, acc_max = self.max_tangential_mps / d, ORBIT_ACC_MPS2 / d
        remaining = wrap_pi(self.course_rad + self.follow_angle_rad - self.orbit_angle_rad)
        wanted = math.copysign(min(rate_max, math.sqrt(2.0 * acc_max * abs(remaining))), remaining)
        step = acc_max * dt_s
        rate0 = self._orbit_rate_radps
        rate = min(rate0 + step, max(rate0 - step, wanted))
        self._orbit_rate_radps = rate
        self.orbit_angle_rad = wrap_pi(self.orbit_angle_rad + 0.5 * (rate0 + rate) * dt_s)
        return (rate - rate0) / dt_s if dt_s > 0.0 else 0.0
