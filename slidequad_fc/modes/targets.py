"""Turning an external target into what the position loop flies, axis by axis.

Why per axis: a companion computer may control some axes by position and others by velocity
(MAVSDK's position-velocity setpoints, PX4's trajectory_setpoint with NaN fields). The position
loop is a PID on the position error with velocity and acceleration feed-forward; an axis is
flown by what its target gives, and what it leaves out is filled from the vehicle's own state so
that term of the loop is zero:
- position given: flown to it, velocity feed-forward the target's (0 if none), acceleration too;
- velocity given, no position: the position error is zero (the vehicle's own position), the
  velocity error drives the axis;
- acceleration only: position and velocity errors zero, the acceleration is fed forward.
An axis with nothing holds where it was when the target arrived.

Yaw: a yaw is flown as given; a yaw rate turns the held yaw at that rate; neither keeps the yaw.

Attitude targets bypass the position loop: roll, pitch and yaw from the quaternion (or body rates
integrated onto the attitude the vehicle had), and the collective from the normalised thrust
(fraction of the rotors' full thrust, PX4). ArduCopter's climb-rate thrust is flown as a tilt with
a vertical speed (`tilt_setpoint`): the thrust's 0..1 maps to full descent .. full climb.
"""

from __future__ import annotations

import math

from slidequad_fc.frames import GRAVITY_MPS2, euler_from_quat, wrap_pi
from slidequad_fc.messages import AttitudeSetpoint, TrajectorySetpoint, VehicleState
from slidequad_fc.setpoints import AttitudeTarget, PositionTarget

Vector = tuple[float, float, float]


def tilt_acceleration_ned(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Vector:
    """The horizontal acceleration whose thrust vector the position loop inverts to exactly this
    roll and pitch about `yaw_rad` (at zero vertical acceleration)."""
    forward = -GRAVITY_MPS2 * math.tan(pitch_rad)
    right = GRAVITY_MPS2 * math.tan(roll_rad) / math.cos(pitch_rad)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return (c * forward - s * right, s * forward + c * right, 0.0)


def tilt_setpoint(now_us: int, state: VehicleState, roll_rad: float, pitch_rad: float, yaw_rad: float,
                  climb_rate_mps: float) -> TrajectorySetpoint:
    """Fly a tilt with a vertical speed (ALTCTL, ArduCopter's climb-rate attitude targets): the
    horizontal axes get only the tilt's acceleration, the vertical one a velocity."""
    p, v = state.position_ned_m, state.velocity_ned_mps
    a_n, a_e, _ = tilt_acceleration_ned(roll_rad, pitch_rad, yaw_rad)
    return TrajectorySetpoint(now_us, p, (v[0], v[1], -climb_rate_mps), (a_n, a_e, 0.0), yaw_rad)


def _left_out(target: PositionTarget, axis: int) -> bool:
    return all(math.isnan(v[axis]) for v in (target.position_ned_m, target.velocity_ned_mps,
                                              target.acceleration_ned_mps2))


class TargetFlyer:
    """Holds the target in force and makes a setpoint of it every position cycle."""

    def __init__(self, params: dict[str, float]):
        self.set_params(params)
        self.target: PositionTarget | AttitudeTarget | None = None
        self._hold_position: Vector | None = None
        self._yaw_rad = math.nan
        self._attitude: tuple[float, float, float] | None = None
        self._last_us: int | None = None

    def set_params(self, v: dict[str, float]) -> None:
        """The allocation's k_f and full thrust turn a normalised thrust into the collective; the
        vertical speed limits scale a climb-rate thrust."""
        self.kf = v["CA_KF"]
        self.max_thrust_n = 4.0 * v["CA_KF"] * v["CA_W_MAX"] ** 2
        self.max_climb_mps, self.max_descent_mps = v["MPC_Z_VEL_MAX_UP"], v["MPC_Z_VEL_MAX_DN"]

    def start(self, state: VehicleState) -> None:
        """Take over from where the vehicle is: what no target gives is held here."""
        self._hold_position = state.position_ned_m
        self._yaw_rad = state.yaw_rad
        self._attitude = (state.roll_rad, state.pitch_rad, state.yaw_rad)
        self._last_us = None

    def set_target(self, target: PositionTarget | AttitudeTarget, state: VehicleState | None) -> None:
        previous = self.target
        self.target = target
        if state is None:
            return
        if self._hold_position is None or type(previous) is not type(target):
            self.start(state)
        elif isinstance(target, PositionTarget):  # an axis this target newly leaves out holds here
            self._hold_position = tuple(
                here if _left_out(target, axis) and not _left_out(previous, axis) else held
                for axis, (here, held) in enumerate(zip(state.position_ned_m, self._hold_position)))

    def fly(self, nav, now_us: int, state: VehicleState, wants_flight: bool) -> TrajectorySetpoint | AttitudeSetpoint:
        """What a mode flying the target flies now: rest on the ground while the target does not lift
        the vehicle or presses it onto the ground (ground contact), else the target; the shared
        follower stands where the vehicle is, so a mode after this one starts from here."""
        if nav.landed and not wants_flight:
            return nav.follower.rest_on_ground(now_us, state)
        nav.follower.reset(state.position_ned_m, state.yaw_rad)
        setpoint = self.setpoint(now_us, state)
        if nav.pressing_on_ground(now_us, state, setpoint):
            return nav.follower.rest_on_ground(now_us, state)
        return setpoint

    def setpoint(self, now_us: int, state: VehicleState) -> TrajectorySetpoint | AttitudeSetpoint:
        if self._hold_position is None:
            self.start(state)
        dt_s = 0.0 if self._last_us is None else max(0.0, (now_us - self._last_us) * 1e-6)
        self._last_us = now_us
        target = self.target
        if isinstance(target, AttitudeTarget):
            return self._attitude_setpoint(now_us, state, target, dt_s)
        if target is None:
            return TrajectorySetpoint(now_us, self._hold_position, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self._yaw_rad)
        return self._trajectory(now_us, state, target, dt_s)

    def asks_to_climb(self, state: VehicleState) -> bool:
        """Whether the target would lift a vehicle resting on the ground."""
        target = self.target
        if isinstance(target, AttitudeTarget):
            if target.thrust_is_climb_rate:
                return target.thrust > 0.5
            return target.thrust * self.max_thrust_n > 0.0 and target.thrust > 0.1
        if target is None:
            return False
        down = state.position_ned_m[2]
        return (target.position_ned_m[2] < down - 0.1 or target.velocity_ned_mps[2] < -0.05
                or target.acceleration_ned_mps2[2] < -0.05)

    def _trajectory(self, now_us: int, state: VehicleState, t: PositionTarget, dt_s: float) -> TrajectorySetpoint:
        position, velocity, acceleration = [], [], []
        for axis in range(3):
            p, v, a = t.position_ned_m[axis], t.velocity_ned_mps[axis], t.acceleration_ned_mps2[axis]
            ff_a = 0.0 if math.isnan(a) else a
            if not math.isnan(p):
                position.append(p)
                velocity.append(0.0 if math.isnan(v) else v)
            elif not math.isnan(v):
                position.append(state.position_ned_m[axis])
                velocity.append(v)
            elif not math.isnan(a):
                position.append(state.position_ned_m[axis])
                velocity.append(state.velocity_ned_mps[axis])
            else:
                position.append(self._hold_position[axis])
                velocity.append(0.0)
            acceleration.append(ff_a)
        if not math.isnan(t.yaw_rad):
            self._yaw_rad = wrap_pi(t.yaw_rad)
        elif not math.isnan(t.yaw_rate_radps):
            self._yaw_rad = wrap_pi(self._yaw_rad + t.yaw_rate_radps * dt_s)
        return TrajectorySetpoint(now_us, tuple(position), tuple(velocity), tuple(acceleration), self._yaw_rad)

    def _attitude_setpoint(self, now_us: int, state: VehicleState, t: AttitudeTarget,
                           dt_s: float) -> TrajectorySetpoint | AttitudeSetpoint:
        if t.attitude_wxyz is not None:
            roll, pitch, yaw = euler_from_quat(*t.attitude_wxyz)
        else:
            roll, pitch, yaw = self._attitude
            p, q, r = (0.0 if math.isnan(x) else x for x in t.body_rates_frd_radps)
            roll, pitch, yaw = roll + p * dt_s, pitch + q * dt_s, wrap_pi(yaw + r * dt_s)
        self._attitude = (roll, pitch, yaw)
        self._yaw_rad = yaw
        thrust = 0.0 if math.isnan(t.thrust) else min(1.0, max(0.0, t.thrust))
        if t.thrust_is_climb_rate:
            climb = (thrust - 0.5) * 2.0 * (self.max_climb_mps if thrust > 0.5 else self.max_descent_mps)
            return tilt_setpoint(now_us, state, roll, pitch, yaw, climb)
        thrust_n = thrust * self.max_thrust_n
        return AttitudeSetpoint(now_us, roll, pitch, yaw, thrust_n, math.sqrt(thrust_n / (4.0 * self.kf)))
