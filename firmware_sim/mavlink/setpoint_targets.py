"""External setpoints in, and what the vehicle reports it is flying: SET_POSITION_TARGET_LOCAL_NED
(84), SET_POSITION_TARGET_GLOBAL_INT (86) and SET_ATTITUDE_TARGET (82) decoded into the typed targets
of slidequad_fc/setpoints.py exactly as the profile's autopilot decodes them, and POSITION_TARGET_LOCAL_NED
(85), POSITION_TARGET_GLOBAL_INT (87) and ATTITUDE_TARGET (83) built as it streams them.

The server decodes, nothing more; whether the current mode flies a target is the sink's business.
Contract with the sink (the commander):
- `position_target(now_us, PositionTarget)` / `attitude_target(now_us, AttitudeTarget)`: a decoded
  target, in local NED about the vehicle's origin (every body, offset and global frame resolved here),
  stamped `now_us`. Under PX4's rules every well-formed setpoint arrives, whatever the mode: PX4 keeps
  the latest one (and counts it as the offboard signal) so that OFFBOARD can be entered; it flies it
  only in OFFBOARD. Under ArduCopter's rules only while `accepts_targets()` is true, and an input
  ArduCopter cannot use arrives as `stop_target(now_us)`: what ArduCopter's "input is not valid so
  stop" does (its guided mode re-initialised in velocity control with zero velocity and acceleration,
  which brakes and holds where it stops).
- `accepts_targets() -> bool`: ArduCopter's "in a guided mode" (GUIDED, or a mission's guided
  item), asked before a message is looked at, as ArduCopter asks; outside them a setpoint is dropped
  unread. Never asked under PX4's rules.
The autopilot is the profile's: ArduCopter's rules for MAV_AUTOPILOT_ARDUPILOTMEGA, PX4's otherwise
(the generic profile speaks the spec, which PX4's reading follows most closely). Addressing as both
do: target_system 0 or ours, target_component 0 or ours (PX4's check; ArduPilot's routing the same).
Bad input never raises: it gets the autopilot's answer, an ignored message or (ArduCopter) a stop.

PX4 (its MAVLink receiver, v1.15, and the OFFBOARD mode's documentation on main, 2025):
- LOCAL_NED: each ignore bit makes that component NaN (not controlled); yaw and yaw rate likewise.
  BODY_NED: only velocity and acceleration, rotated from the heading frame into NED by the current
  yaw (x forward, y right, z down along gravity; v1.15 still turned the acceleration by the whole
  attitude, the documentation on main by the heading); position is NaN in this frame whatever the mask,
  and a component ignored while another of its vector is used counts as 0 before the rotation.
  Yaw stays absolute. Every other frame (LOCAL_OFFSET_NED, BODY_OFFSET_NED, ...) is refused with a
  critical STATUSTEXT "SET_POSITION_TARGET_LOCAL_NED coordinate frame N unsupported".
- GLOBAL_INT: position only when none of X/Y/Z is ignored, in GLOBAL_INT (AMSL), GLOBAL_RELATIVE_ALT_INT
  (above home; dropped silently without a home) or GLOBAL_TERRAIN_ALT_INT (dropped silently: there is no
  terrain estimate); any other frame with a position: "SET_POSITION_TARGET_GLOBAL_INT invalid coordinate
  frame N". Velocity and acceleration are NED as sent. (PX4 projects the latitude as it comes; one
  beyond +-90 deg, or a longitude beyond +-180, is no place and dropped here.)
- FORCE_SET with an acceleration used: refused, "... force not supported". Nothing controlled at all:
  dropped ("SET_POSITION_TARGET_LOCAL_NED invalid"; silently for GLOBAL_INT).
- NaN in a used field passes through as "not controlled" (PX4's position controller reads every
  non-finite component so); an infinity is made NaN for that reason.
- SET_ATTITUDE_TARGET: attitude unless ATTITUDE_IGNORE, else body rates when neither the roll nor
  the pitch rate is ignored (yaw rate NaN when ignored), else dropped. With an attitude the body yaw
  rate is only a yaw feed-forward (roll and pitch rates NaN). The quaternion is normalised (PX4's
  attitude controller does); zero or non-finite (norm below 0.001) drops the message. Thrust 0..1 of
  full thrust: `thrust`, or -thrust_body[2] with THRUST_BODY_SET, or 0 when THROTTLE_IGNORE (PX4 flies
  its zero-initialised collective then), clamped to 0..1; a non-finite collective drops the message.
ArduCopter (GCS_Mavlink.cpp and mode_guided.cpp, master as of 2025):
- A vector is used only if none of its three ignore bits is set. Accepted: position, velocity,
  velocity + acceleration, acceleration, position + velocity (+ acceleration); anything else stops.
  What the message did not give is NaN here (ArduCopter zeroes those feed-forwards).
- LOCAL_NED about the origin; LOCAL_OFFSET_NED an offset from the current position; BODY_NED and
  BODY_OFFSET_NED both offsets whose x/y are rotated by the current yaw (z not), velocity and
  acceleration rotated the same way; yaw in a body frame relative to the current heading (its yaw
  rate then unused). Any other frame stops; so does an offset without a position estimate.
- GLOBAL/GLOBAL_INT (AMSL), GLOBAL_RELATIVE_ALT(_INT) (above home), GLOBAL_TERRAIN_ALT(_INT): a
  position without home, or above terrain (none here), is dropped if alone and stops with a
  velocity; another frame with a position, or a latitude/longitude out of range, stops. Position +
  velocity drops the acceleration (ArduCopter's posvel call takes none).
- FORCE_SET with an acceleration used stops. A velocity that is NaN or beyond 1000 m/s stops
  (ArduCopter's sanity check); the same answer is given here to any other non-finite value it would
  use, which it would hand on to its controllers.
- SET_ATTITUDE_TARGET: THROTTLE_IGNORE stops; an attitude quaternion not of unit length within 1e-3
  (|q|^2) stops; body rates all three or none (then zero), a mix stops; both together are attitude
  with rate feed-forward. Thrust is a climb-rate demand (GUID_OPTIONS' thrust bit clear): constrained
  to 0..1, 0.5 holds altitude, a NaN constrained to 0.5 (ArduPilot's constrain of NaN).
"""

from __future__ import annotations

import math
from typing import Callable, Protocol

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.command_position import CommandPositions
from firmware_sim.mavlink.profiles import Profile
from firmware_sim.mavlink.service import ProtocolServer
from slidequad_fc.frames import wrap_pi
from slidequad_fc.geodesy import LocalProjection
from slidequad_fc.messages import VehicleState
from slidequad_fc.setpoints import NAN3, AttitudeTarget, PositionTarget

NAN = math.nan
POS_BITS = (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE, mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE,
            mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE)
VEL_BITS = (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE, mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE,
            mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
ACC_BITS = (mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE, mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE,
            mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
FORCE_SET = mavlink.POSITION_TARGET_TYPEMASK_FORCE_SET
YAW_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
YAW_RATE_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
ROLL_RATE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
PITCH_RATE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
BODY_YAW_RATE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
THROTTLE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
ATTITUDE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
# common.xml ATTITUDE_TARGET_TYPEMASK 32 and SET_ATTITUDE_TARGET.thrust_body: pymavlink 2.4.50's
# dialect predates both, and a MAVLink 2 decoder reads an extension it lacks as zeros
THRUST_BODY_SET = getattr(mavlink, "ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET", 32)

LOCAL_NED, LOCAL_OFFSET_NED = mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_OFFSET_NED
BODY_NED, BODY_OFFSET_NED = mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED
GLOBAL, GLOBAL_INT = mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT
RELATIVE_FRAMES = {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
TERRAIN_FRAMES = {mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
PX4_GLOBAL_FRAMES = {GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
ARDUCOPTER_GLOBAL_FRAMES = {GLOBAL, GLOBAL_INT} | RELATIVE_FRAMES | TERRAIN_FRAMES
ARDUCOPTER_LOCAL_FRAMES = {LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED}
ARDUCOPTER_MAX_VEL_MPS = 1000.0  # its sanity limit on a velocity component
PX4_MIN_QUAT_NORM = 0.001
ARDUCOPTER_UNIT_QUAT_TOL = 1e-3  # on |q|^2 - 1

Estimate = Callable[[], "VehicleState | None"]
StatusText = Callable[[int, str], None]  # (MAV_SEVERITY, text), to every peer


class SetpointSink(Protocol):
    """What the server hands decoded targets to (see the module notes)."""

    def accepts_targets(self) -> bool: ...

    def position_target(self, now_us: int, target: PositionTarget) -> None: ...

    def attitude_target(self, now_us: int, target: AttitudeTarget) -> None: ...


def stop_target(now_us: int) -> PositionTarget:
    """ArduCopter's stop: zero velocity and acceleration, heading held (yaw rate 0)."""
    return PositionTarget(now_us, velocity_ned_mps=(0.0, 0.0, 0.0), acceleration_ned_mps2=(0.0, 0.0, 0.0),
                          yaw_rate_radps=0.0)


def _vector(msg, names: tuple[str, str, str]) -> tuple[float, float, float]:
    return tuple(float(getattr(msg, name)) for name in names)


def _masked(values, mask: int, bits) -> tuple[float, ...]:
    return tuple(NAN if mask & bit else value for value, bit in zip(values, bits))


def _not_controlled_if_infinite(values) -> tuple[float, ...]:
    return tuple(value if math.isfinite(value) else NAN for value in values)


def _yawed(yaw_rad: float, vector) -> tuple[float, float, float]:
    """A vector in the heading frame (x forward, y right, z down) rotated into NED."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    x, y, z = vector
    return c * x - s * y, s * x + c * y, z


def _all_nan(values) -> bool:
    return all(math.isnan(value) for value in values)


class Px4Rules:
    """PX4's reading of the three messages (module notes)."""

    def __init__(self, estimate: Estimate, positions: CommandPositions, status_text: StatusText):
        self._estimate, self._positions, self._status_text = estimate, positions, status_text

    def _refuse(self, text: str) -> None:
        self._status_text(mavlink.MAV_SEVERITY_CRITICAL, text)

    def local_ned(self, msg, now_us: int) -> PositionTarget | None:
        mask, frame = msg.type_mask, msg.coordinate_frame
        velocity, acceleration = _vector(msg, ("vx", "vy", "vz")), _vector(msg, ("afx", "afy", "afz"))
        if frame == LOCAL_NED:
            position = _masked(_vector(msg, ("x", "y", "z")), mask, POS_BITS)
            velocity, acceleration = _masked(velocity, mask, VEL_BITS), _masked(acceleration, mask, ACC_BITS)
        elif frame == BODY_NED:
            state = self._estimate()
            if state is None:  # no heading to rotate with
                return None
            position = NAN3
            velocity = self._body(velocity, mask, VEL_BITS, state.yaw_rad)
            acceleration = self._body(acceleration, mask, ACC_BITS, state.yaw_rad)
        else:
            self._refuse(f"SET_POSITION_TARGET_LOCAL_NED coordinate frame {frame} unsupported")
            return None
        return self._target("SET_POSITION_TARGET_LOCAL_NED", msg, now_us, position, velocity, acceleration,
                            report_empty=True)

    @staticmethod
    def _body(vector, mask: int, bits, yaw_rad: float) -> tuple[float, ...]:
        if all(mask & bit for bit in bits):
            return NAN3
        return _yawed(yaw_rad, tuple(0.0 if mask & bit else value for value, bit in zip(vector, bits)))

    def global_int(self, msg, now_us: int) -> PositionTarget | None:
        mask, frame = msg.type_mask, msg.coordinate_frame
        position = NAN3
        if not any(mask & bit for bit in POS_BITS):
            if frame not in PX4_GLOBAL_FRAMES:
                self._refuse(f"SET_POSITION_TARGET_GLOBAL_INT invalid coordinate frame {frame}")
                return None
            if frame in TERRAIN_FRAMES or (frame in RELATIVE_FRAMES and not self._positions.has_home):
                return None  # needs a terrain estimate / a home altitude: dropped without a word
            position = self._positions.ned_of(msg.lat_int, msg.lon_int, msg.alt, True, frame)
            if position is None:
                return None
        velocity = _masked(_vector(msg, ("vx", "vy", "vz")), mask, VEL_BITS)
        acceleration = _masked(_vector(msg, ("afx", "afy", "afz")), mask, ACC_BITS)
        return self._target("SET_POSITION_TARGET_GLOBAL_INT", msg, now_us, position, velocity, acceleration,
                            report_empty=False)

    def _target(self, name: str, msg, now_us: int, position, velocity, acceleration,
                report_empty: bool) -> PositionTarget | None:
        mask = msg.type_mask
        position, velocity, acceleration = (_not_controlled_if_infinite(v) for v in (position, velocity, acceleration))
        if not _all_nan(acceleration) and mask & FORCE_SET:
            self._refuse(f"{name} force not supported")
            return None
        if _all_nan(position) and _all_nan(velocity) and _all_nan(acceleration):
            if report_empty:
                self._refuse(f"{name} invalid")
            return None
        yaw, yaw_rate = _not_controlled_if_infinite(_masked((msg.yaw, msg.yaw_rate), mask,
                                                            (YAW_IGNORE, YAW_RATE_IGNORE)))
        return PositionTarget(now_us, position, velocity, acceleration, yaw, yaw_rate)

    def attitude(self, msg, now_us: int) -> AttitudeTarget | None:
        mask = msg.type_mask
        attitude = not mask & ATTITUDE_IGNORE
        rates = not mask & ROLL_RATE_IGNORE and not mask & PITCH_RATE_IGNORE
        if not (attitude or rates):
            return None
        if mask & THRUST_BODY_SET:
            thrust = -float(getattr(msg, "thrust_body", (0.0, 0.0, 0.0))[2])  # a multicopter's collective is -z
        elif not mask & THROTTLE_IGNORE:
            thrust = float(msg.thrust)
        else:
            thrust = 0.0
        if not math.isfinite(thrust):
            return None
        thrust = min(1.0, max(0.0, thrust))
        yaw_rate = NAN if mask & BODY_YAW_RATE_IGNORE else float(msg.body_yaw_rate)
        if attitude:
            q = tuple(float(c) for c in msg.q)
            norm = math.sqrt(sum(c * c for c in q))
            if not norm >= PX4_MIN_QUAT_NORM or not math.isfinite(norm):
                return None
            rates_frd = _not_controlled_if_infinite((NAN, NAN, yaw_rate))
            return AttitudeTarget(now_us, tuple(c / norm for c in q), rates_frd, thrust)
        rates_frd = _not_controlled_if_infinite((float(msg.body_roll_rate), float(msg.body_pitch_rate), yaw_rate))
        return AttitudeTarget(now_us, None, rates_frd, thrust)


class ArduCopterRules:
    """ArduCopter's reading of the three messages (module notes); `None`: dropped, keep flying."""

    def __init__(self, estimate: Estimate, positions: CommandPositions):
        self._estimate, self._positions = estimate, positions

    def local_ned(self, msg, now_us: int) -> PositionTarget | None:
        frame, mask = msg.coordinate_frame, msg.type_mask
        if frame not in ARDUCOPTER_LOCAL_FRAMES or (mask & FORCE_SET and not _ignored(mask, ACC_BITS)):
            return stop_target(now_us)
        body = frame in (BODY_NED, BODY_OFFSET_NED)
        state = self._estimate()
        if state is None and (body or frame == LOCAL_OFFSET_NED):
            return stop_target(now_us)  # needs the position (and heading) the offset is from
        turn = (lambda v: _yawed(state.yaw_rad, v)) if body else (lambda v: v)
        position = velocity = acceleration = None
        if not _ignored(mask, POS_BITS):
            position = turn(_vector(msg, ("x", "y", "z")))
            if frame != LOCAL_NED:
                position = tuple(p + c for p, c in zip(position, state.position_ned_m))
        if not _ignored(mask, VEL_BITS):
            velocity = turn(_vector(msg, ("vx", "vy", "vz")))
        if not _ignored(mask, ACC_BITS):
            acceleration = turn(_vector(msg, ("afx", "afy", "afz")))
        return _combination(now_us, position, velocity, acceleration, self._yaw(msg, state if body else None))

    @staticmethod
    def _yaw(msg, relative_to: VehicleState | None) -> tuple[float, float] | None:
        """(yaw, yaw rate), NaN where ignored; None: a used one is not finite."""
        used = [not msg.type_mask & YAW_IGNORE, not msg.type_mask & YAW_RATE_IGNORE]
        yaw, yaw_rate = (float(v) if use else NAN for v, use in zip((msg.yaw, msg.yaw_rate), used))
        if not all(math.isfinite(v) for v, use in zip((yaw, yaw_rate), used) if use):
            return None
        if relative_to is not None and used[0]:
            return wrap_pi(relative_to.yaw_rad + yaw), NAN  # a relative heading is held, its rate unused
        return yaw, yaw_rate

    def global_int(self, msg, now_us: int) -> PositionTarget | None:
        frame, mask = msg.coordinate_frame, msg.type_mask
        if mask & FORCE_SET and not _ignored(mask, ACC_BITS):
            return stop_target(now_us)
        velocity = None if _ignored(mask, VEL_BITS) else _vector(msg, ("vx", "vy", "vz"))
        acceleration = None if _ignored(mask, ACC_BITS) else _vector(msg, ("afx", "afy", "afz"))
        position, unresolved = None, False
        if not _ignored(mask, POS_BITS):
            if frame not in ARDUCOPTER_GLOBAL_FRAMES:
                return stop_target(now_us)
            position = self._positions.ned_of(msg.lat_int, msg.lon_int, msg.alt, True, frame)
            if position is None:  # latitude or longitude out of range
                return stop_target(now_us)
            unresolved = frame in TERRAIN_FRAMES or (frame in RELATIVE_FRAMES and not self._positions.has_home)
            if velocity is not None:
                acceleration = None
        decoded = _combination(now_us, position, velocity, acceleration, self._yaw(msg, None))
        if unresolved and decoded.controls_position:
            # no terrain data / no home to convert with: a destination alone is not set (the
            # vehicle flies on), the position-velocity controller stops
            return None if velocity is None else stop_target(now_us)
        return decoded

    def attitude(self, msg, now_us: int) -> AttitudeTarget | PositionTarget:
        mask = msg.type_mask
        if mask & THROTTLE_IGNORE:
            return stop_target(now_us)
        attitude = None
        if not mask & ATTITUDE_IGNORE:
            q = tuple(float(c) for c in msg.q)
            norm_sq = sum(c * c for c in q)
            if not abs(norm_sq - 1.0) < ARDUCOPTER_UNIT_QUAT_TOL:
                return stop_target(now_us)
            attitude = tuple(c / math.sqrt(norm_sq) for c in q)
        ignored = [bool(mask & bit) for bit in (ROLL_RATE_IGNORE, PITCH_RATE_IGNORE, BODY_YAW_RATE_IGNORE)]
        if all(ignored):
            rates = (0.0, 0.0, 0.0)
        elif not any(ignored):
            rates = (float(msg.body_roll_rate), float(msg.body_pitch_rate), float(msg.body_yaw_rate))
            if not all(math.isfinite(r) for r in rates):
                return stop_target(now_us)
        else:
            return stop_target(now_us)
        thrust = float(msg.thrust)
        thrust = 0.5 if math.isnan(thrust) else min(1.0, max(0.0, thrust))
        return AttitudeTarget(now_us, attitude, rates, thrust, thrust_is_climb_rate=True)


def _ignored(mask: int, bits) -> bool:
    """ArduCopter ignores a whole vector when any of its three bits is set."""
    return any(mask & bit for bit in bits)


def _combination(now_us: int, position, velocity, acceleration, heading: tuple[float, float] | None) -> PositionTarget:
    """ArduCopter's accepted combinations of vectors (None: not given), or its stop; a non-finite value
    it would use stops (its velocity check, applied to every field; `heading` None: a yaw or yaw
    rate that is not finite)."""
    accepted = ((position is not None and velocity is not None)
                or (position is None and velocity is not None)
                or (position is None and velocity is None and acceleration is not None)
                or (position is not None and velocity is None and acceleration is None))
    used = [v for vector in (position, velocity, acceleration) if vector is not None for v in vector]
    sane = (heading is not None and all(math.isfinite(v) for v in used)
            and all(abs(v) <= ARDUCOPTER_MAX_VEL_MPS for v in velocity or ()))
    if not (accepted and sane):
        return stop_target(now_us)
    return PositionTarget(now_us, position or NAN3, velocity or NAN3, acceleration or NAN3, *heading)


class SetpointTargets(ProtocolServer):
    """Decodes the three setpoint messages with the profile's autopilot's rules and hands the targets
    to `sink` (module notes). `estimate()`: the latest VehicleState (None before there is one), for the
    body and offset frames; `positions`: the global frames' conversion (origin and home);
    `status_text(severity, text)`: PX4's refusal texts, to every peer."""

    MESSAGE_TYPES = ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "SET_ATTITUDE_TARGET")

    def __init__(self, system_id: int, component_id: int, *, profile: Profile, sink: SetpointSink,
                 estimate: Estimate, positions: CommandPositions, status_text: StatusText):
        self.system_id, self.component_id = system_id, component_id
        self._sink = sink
        self._asks_mode = profile.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        self._rules = (ArduCopterRules(estimate, positions) if self._asks_mode
                       else Px4Rules(estimate, positions, status_text))

    def _decode(self, msg, partner, target, now_us: int) -> None:
        if self._asks_mode and not self._sink.accepts_targets():
            return
        kind = msg.get_type()
        if kind == "SET_ATTITUDE_TARGET":
            decoded = self._rules.attitude(msg, now_us)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            decoded = self._rules.local_ned(msg, now_us)
        else:
            decoded = self._rules.global_int(msg, now_us)
        if isinstance(decoded, AttitudeTarget):
            self._sink.attitude_target(now_us, decoded)
        elif decoded is not None:
            self._sink.position_target(now_us, decoded)

    _HANDLERS = dict.fromkeys(MESSAGE_TYPES, _decode)


# ---------------------------------------------------------------------------------------- feedback
# What each autopilot reports. PX4 streams these at 1.5 Hz (POSITION_TARGET_LOCAL_NED), 1 Hz
# (POSITION_TARGET_GLOBAL_INT) and 2 Hz (ATTITUDE_TARGET) on a NORMAL (ground station) link and at
# 10 Hz each on an ONBOARD one (mavlink_main.cpp); ArduCopter sends POSITION_TARGET_GLOBAL_INT in its
# EXTENDED_STATUS stream group and the other two only when asked (SET_MESSAGE_INTERVAL, REQUEST_MESSAGE).

def _boot_ms(now_us: int) -> int:
    return (now_us // 1000) & 0xFFFFFFFF


def _is_ardupilot(profile: Profile) -> bool:
    return profile.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA


def _finite_or_zero(values) -> tuple[float, ...]:
    return tuple(v if math.isfinite(v) else 0.0 for v in values)


# ArduCopter's type_mask of POSITION_TARGET_LOCAL_NED per guided submode: what it controls, yaw never
_ARDU_POS_ONLY = sum(VEL_BITS + ACC_BITS) | YAW_IGNORE | YAW_RATE_IGNORE
_ARDU_POS_VEL_ACC = YAW_IGNORE | YAW_RATE_IGNORE
_ARDU_VEL_ACC = sum(POS_BITS) | YAW_IGNORE | YAW_RATE_IGNORE
_ARDU_ACC_ONLY = sum(POS_BITS + VEL_BITS) | YAW_IGNORE | YAW_RATE_IGNORE
# ArduCopter's POSITION_TARGET_GLOBAL_INT: velocity, acceleration, yaw and yaw rate ignored and the top
# four bits set (0xFDF8; the force bit clear)
_ARDU_GLOBAL_MASK = sum(VEL_BITS + ACC_BITS) | YAW_IGNORE | YAW_RATE_IGNORE | 0xF000


def position_target_local_ned(target: PositionTarget | None, now_us: int,
                              profile: Profile) -> mavlink.MAVLink_position_target_local_ned_message | None:
    """POSITION_TARGET_LOCAL_NED of the target the vehicle flies now (None: nothing to report).
    PX4: frame LOCAL_NED, each non-finite component's ignore bit set and its NaN sent. ArduCopter
    (in guided, never in its attitude submode): the type_mask of its submode (position; position,
    velocity and acceleration; velocity and acceleration; acceleration), what it does not control 0,
    yaw and yaw rate always ignored and 0."""
    if target is None:
        return None
    position, velocity, acceleration = target.position_ned_m, target.velocity_ned_mps, target.acceleration_ned_mps2
    if _is_ardupilot(profile):
        if target.controls_position:
            mask = _ARDU_POS_VEL_ACC if target.controls_velocity else _ARDU_POS_ONLY
        elif target.controls_velocity:
            mask = _ARDU_VEL_ACC
        elif target.controls_acceleration:
            mask = _ARDU_ACC_ONLY
        else:
            return None
        values = (*position, *velocity, *acceleration)
        values = tuple(0.0 if mask & bit else v for v, bit in zip(values, POS_BITS + VEL_BITS + ACC_BITS))
        return mavlink.MAVLink_position_target_local_ned_message(
            _boot_ms(now_us), LOCAL_NED, mask, *_finite_or_zero(values), 0.0, 0.0)
    values = (*position, *velocity, *acceleration, target.yaw_rad, target.yaw_rate_radps)
    bits = POS_BITS + VEL_BITS + ACC_BITS + (YAW_IGNORE, YAW_RATE_IGNORE)
    mask = sum(bit for v, bit in zip(values, bits) if not math.isfinite(v))
    return mavlink.MAVLink_position_target_local_ned_message(_boot_ms(now_us), LOCAL_NED, mask, *values)


def position_target_global_int(target: PositionTarget | None, projection: LocalProjection, now_us: int,
                               profile: Profile) -> mavlink.MAVLink_position_target_global_int_message | None:
    """POSITION_TARGET_GLOBAL_INT of the destination the vehicle flies to (PX4: its current position
    setpoint item; ArduCopter: the mode's waypoint), sent only when it has a horizontal position.
    Both report frame MAV_FRAME_GLOBAL with the altitude AMSL. PX4: type_mask 0, velocity,
    acceleration, yaw and yaw rate as they are (NaN where not controlled). ArduCopter: only the
    position, type_mask 0xFDF8 (velocity, acceleration and yaw ignored and 0, the top four bits
    set)."""
    if target is None or not all(math.isfinite(c) for c in target.position_ned_m[:2]):
        return None
    point = projection.to_geodetic(*target.position_ned_m)
    lat_e7, lon_e7 = int(round(point.lat_deg * 1e7)), int(round(point.lon_deg * 1e7))
    if _is_ardupilot(profile):
        if not math.isfinite(point.alt_m):
            return None
        return mavlink.MAVLink_position_target_global_int_message(
            _boot_ms(now_us), GLOBAL, _ARDU_GLOBAL_MASK, lat_e7, lon_e7, point.alt_m, *(0.0,) * 8)
    return mavlink.MAVLink_position_target_global_int_message(
        _boot_ms(now_us), GLOBAL, 0, lat_e7, lon_e7, point.alt_m, *target.velocity_ned_mps,
        *target.acceleration_ned_mps2, target.yaw_rad, target.yaw_rate_radps)


def attitude_target(target: AttitudeTarget | None, now_us: int,
                    profile: Profile) -> mavlink.MAVLink_attitude_target_message | None:
    """ATTITUDE_TARGET of the attitude target in force. Both autopilots send type_mask 0 and every
    field whatever the setpoint's mask: the attitude quaternion (zeros when there is none, PX4's
    empty attitude setpoint), the body rates and the collective. PX4 sends a rate it does not
    control as NaN; ArduCopter has every rate target and sends 0 for one not given here."""
    if target is None:
        return None
    q = target.attitude_wxyz or (0.0, 0.0, 0.0, 0.0)
    rates = target.body_rates_frd_radps
    if _is_ardupilot(profile):
        rates = _finite_or_zero(rates)
    return mavlink.MAVLink_attitude_target_message(_boot_ms(now_us), 0, q, *rates, target.thrust)
