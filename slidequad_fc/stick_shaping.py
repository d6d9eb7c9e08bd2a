"""From a pilot's sticks to what each manual mode flies: PX4's and ArduCopter's stick curves.

Why a module of its own: the curves (dead zones, expo, which parameter full deflection means) are
the autopilots' and are checked against their formulas, apart from the modes that fly them. Inputs
are `ManualInput` (roll, pitch, yaw -1..1, right / forward (nose down) / nose right positive,
throttle 0..1); outputs are NED / FRD in SI units.

PX4 (flight_mode_manager's Sticks, StickAccelerationXY, StickTiltXY, StickYaw; mc_att_control;
mc_rate_control):
- Shaped sticks (`px4_shaped`): each axis through MPC_HOLD_DZ's dead zone, rescaled to reach 1
  at full deflection, then expo (MPC_XY_MAN_EXPO, MPC_Z_MAN_EXPO, MPC_YAW_EXPO): y = (1-e) x + e x^3.
  Inside the dead zone an axis is 0, which the modes read as "hold" (position, altitude, heading).
- Yaw rate (Position, Altitude): the shaped yaw times MPC_MAN_Y_MAX.
- Vertical velocity (Position, Altitude): the shaped throttle (down positive) times
  MPC_Z_VEL_MAX_DN below mid stick, MPC_Z_VEL_MAX_UP above.
- POSCTL (`StickAccelerationXY`, PX4's default acceleration-based mode): the shaped pitch / roll,
  limited to unit length and rotated by the heading into NE, demand up to 2 MPC_ACC_HOR, slewed by
  MPC_JERK_MAX; a drag of 2 MPC_ACC_HOR / MPC_VEL_MANUAL per sqrt-linear m/s (boosted to
  max(2, sqrt(MPC_VEL_MANUAL)) with centred sticks, 0.8 s filter) caps the speed at MPC_VEL_MANUAL
  and brakes; tilt limited to MPC_TILTMAX_DEG; the velocity is the integrated acceleration.
- ALTCTL (`altctl_acceleration_ne`): the linear pitch / roll, unit length, rotated by the heading,
  times g tan(MPC_MAN_TILT_MAX): a horizontal acceleration (the tilt the position controller makes).
- STABILIZED (`stabilized`): tilt vector (roll, -pitch) MPC_MAN_TILT_MAX at full stick, its length
  limited to that, about the yaw setpoint; yaw rate = yaw stick x MPC_MAN_Y_MAX (no dead zone);
  thrust from MPC_THR_CURVE: 0 through MPC_MANTHR_MIN, MPC_THR_HOVER (mid stick), MPC_THR_MAX;
  1 linear from MPC_MANTHR_MIN to MPC_THR_MAX.
- ACRO (`acro`): body rates superexpo(stick, MC_ACRO_EXPO(_Y), MC_ACRO_SUPEXPO(Y)) x MC_ACRO_R/P/Y_MAX,
  thrust the throttle stick 0..1.
Left out where they change nothing here: PX4's stick input filters (MC_MAN_TILT_TAU,
MPC_MAN_Y_TAU, 0 and 0.08 s), and the other MPC_POS_MODE variants.

ArduCopter (Mode::get_pilot_desired_*, rc_input_to_roll_pitch, AC_Loiter): its sticks reach the
mode as RC channel control values, dead zones applied (the link's channel layer: see `AC_RC_*`),
so `ManualInput` for ArduCopter is control_in / 4500 (roll, pitch, sign: forward positive) and
throttle control_in / 1000.
- Lean angles (STABILIZE, ALT_HOLD, POSHOLD): horizontal thrust (tan(a pitch), tan(a roll)) with
  a = ANGLE_MAX, its length limited to tan(limit), then Euler angles (`ac_lean_angles`).
- Yaw rate: PILOT_Y_RATE x input_expo(yaw, PILOT_Y_EXPO).
- Climb rate (ALT_HOLD, LOITER, POSHOLD): 0 within THR_DZ of mid throttle, PILOT_SPEED_UP above,
  PILOT_SPEED_DN (0: PILOT_SPEED_UP) below, linear to the ends.
- Throttle (STABILIZE): mid stick is MOT_THST_HOVER through an expo (get_pilot_desired_throttle).
- LOITER: lean angles up to LOIT_ANG_MAX (0: 2/3 of ANGLE_MAX) as an NE acceleration at the
  current heading, at speeds up to LOIT_SPEED.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from slidequad_fc.params import ParamDef, ParamKind
from slidequad_fc.setpoints import ManualInput

G_MPS2 = 9.80665

PARAMS = (
    ParamDef("MPC_HOLD_DZ", 0.1, 0.0, 1.0, "", "Stick dead zone of position, altitude and heading hold"),
    ParamDef("MPC_XY_MAN_EXPO", 0.6, 0.0, 1.0, "", "Expo of the roll and pitch sticks (Position mode)"),
    ParamDef("MPC_Z_MAN_EXPO", 0.6, 0.0, 1.0, "", "Expo of the throttle stick (Position, Altitude)"),
    ParamDef("MPC_YAW_EXPO", 0.6, 0.0, 1.0, "", "Expo of the yaw stick (Position, Altitude)"),
    ParamDef("MPC_VEL_MANUAL", 10.0, 1.0, 20.0, "m/s", "Largest horizontal speed in Position mode"),
    ParamDef("MPC_JERK_MAX", 8.0, 0.5, 500.0, "m/s^3", "Jerk limit of the Position mode stick acceleration"),
    ParamDef("MPC_MAN_TILT_MAX", 35.0, 1.0, 90.0, "deg", "Tilt at full stick (Altitude, Stabilized)"),
    ParamDef("MPC_MAN_Y_MAX", 150.0, 0.0, 400.0, "deg/s", "Yaw rate at full stick"),
    ParamDef("MPC_MANTHR_MIN", 0.08, 0.0, 1.0, "", "Stabilized: thrust at zero throttle"),
    ParamDef("MPC_THR_HOVER", 0.25, 0.1, 0.8, "", "Stabilized: thrust at mid throttle (MPC_THR_CURVE 0); this airframe hovers at 0.25"),
    ParamDef("MPC_THR_MAX", 1.0, 0.0, 1.0, "", "Stabilized: thrust at full throttle"),
    ParamDef("MPC_THR_CURVE", 0, 0, 1, "enum", "Stabilized throttle: 0 mid stick is hover, 1 linear",
             kind=ParamKind.INT32),
    ParamDef("MC_ACRO_R_MAX", 720.0, 0.0, 1800.0, "deg/s", "Acro: roll rate at full stick"),
    ParamDef("MC_ACRO_P_MAX", 720.0, 0.0, 1800.0, "deg/s", "Acro: pitch rate at full stick"),
    ParamDef("MC_ACRO_Y_MAX", 540.0, 0.0, 1800.0, "deg/s", "Acro: yaw rate at full stick"),
    ParamDef("MC_ACRO_EXPO", 0.69, 0.0, 1.0, "", "Acro: roll and pitch expo"),
    ParamDef("MC_ACRO_EXPO_Y", 0.69, 0.0, 1.0, "", "Acro: yaw expo"),
    ParamDef("MC_ACRO_SUPEXPO", 0.7, 0.0, 0.95, "", "Acro: roll and pitch super-expo"),
    ParamDef("MC_ACRO_SUPEXPOY", 0.7, 0.0, 0.95, "", "Acro: yaw super-expo"),
    ParamDef("ANGLE_MAX", 3000, 1000, 8000, "cdeg", "ArduCopter: lean angle at full stick", kind=ParamKind.INT32),
    ParamDef("PILOT_SPEED_UP", 250, 50, 500, "cm/s", "ArduCopter: climb rate at full throttle", kind=ParamKind.INT32),
    ParamDef("PILOT_SPEED_DN", 0, 0, 500, "cm/s", "ArduCopter: descent rate at zero throttle (0: SPEED_UP)",
             kind=ParamKind.INT32),
    ParamDef("PILOT_Y_RATE", 202.5, 1.0, 500.0, "deg/s", "ArduCopter: yaw rate at full stick"),
    ParamDef("PILOT_Y_EXPO", 0.0, -0.5, 1.0, "", "ArduCopter: yaw stick expo"),
    ParamDef("THR_DZ", 100, 0, 300, "", "ArduCopter: throttle dead band about mid stick (of 0-1000)",
             kind=ParamKind.INT32),
    ParamDef("MOT_THST_HOVER", 0.25, 0.125, 0.6875, "",
             "ArduCopter: hover throttle (STABILIZE mid stick); this airframe hovers at 0.25 of full thrust"),
    ParamDef("LOIT_SPEED", 1250.0, 20.0, 3500.0, "cm/s", "ArduCopter: largest horizontal speed in LOITER"),
    ParamDef("LOIT_ANG_MAX", 0.0, 0.0, 45.0, "deg", "ArduCopter: LOITER lean angle (0: 2/3 of ANGLE_MAX)"),
)

# what the functions below read: the parameters above and the limits they share with position control
STICK_READS = tuple(d.name for d in PARAMS) + ("MPC_ACC_HOR", "MPC_TILTMAX_DEG", "MPC_Z_VEL_MAX_DN", "MPC_Z_VEL_MAX_UP")


def stick_params(v: dict[str, float], *also: str) -> dict[str, float]:
    """The values the stick functions read (and `also`'s), out of the whole table: what a mode keeps
    of a parameter update, so it holds its own parameters and not a copy of every one."""
    return {name: v[name] for name in (*STICK_READS, *also)}

# ArduCopter's RC channel calibration defaults (RCn_MIN, RCn_MAX, RCn_TRIM) and the dead zones
# Copter::default_dead_zones gives roll, pitch, throttle, yaw
AC_RC_MIN_PWM, AC_RC_MAX_PWM, AC_RC_TRIM_PWM = 1100, 1900, 1500
AC_DZ_ROLL_PITCH_PWM, AC_DZ_THROTTLE_PWM, AC_DZ_YAW_PWM = 20, 30, 20
# the throttle channel's mid stick in control units (RC_Channel::get_control_mid, 0..1000)
AC_THROTTLE_MID = (1000 * ((AC_RC_MIN_PWM + AC_RC_MAX_PWM) // 2 - AC_RC_MIN_PWM - AC_DZ_THROTTLE_PWM)
                   // (AC_RC_MAX_PWM - AC_RC_MIN_PWM - AC_DZ_THROTTLE_PWM))


def _clamp(x: float, low: float, high: float) -> float:
    return low if x < low else high if x > high else x


def _finite(x: float) -> float:
    return x if math.isfinite(x) else 0.0


# ------------------------------------------------------------------ PX4's curves (matrix/math)
def deadzone(x: float, dz: float) -> float:
    """PX4 math::deadzone: 0 inside +-dz, then linear to +-1 at full deflection."""
    x = _clamp(_finite(x), -1.0, 1.0)
    dz = _clamp(dz, 0.0, 0.99)
    if abs(x) <= dz:
        return 0.0
    return (x - math.copysign(dz, x)) / (1.0 - dz)


def expo(x: float, e: float) -> float:
    """PX4 math::expo: (1 - e) x + e x^3 on the clamped stick."""
    x = _clamp(_finite(x), -1.0, 1.0)
    e = _clamp(e, 0.0, 1.0)
    return (1.0 - e) * x + e * x * x * x


def expo_deadzone(x: float, e: float, dz: float) -> float:
    return expo(deadzone(x, dz), e)


def superexpo(x: float, e: float, g: float) -> float:
    """PX4 math::superexpo: expo(x, e) (1 - g) / (1 - |x| g), g clamped to 0..0.99."""
    x = _clamp(_finite(x), -1.0, 1.0)
    g = _clamp(g, 0.0, 0.99)
    return expo(x, e) * (1.0 - g) / (1.0 - abs(x) * g)


def sqrt_linear(x: float) -> float:
    """PX4 math::sqrt_linear: sqrt below 1, linear above."""
    return x if x < 0.0 or x >= 1.0 else math.sqrt(x)


class ShapedSticks(NamedTuple):
    """PX4's positions_expo: forward (pitch), right (roll), down (throttle), yaw; each -1..1."""

    forward: float
    right: float
    down: float
    yaw: float


def px4_shaped(sample: ManualInput, p: dict[str, float]) -> ShapedSticks:
    dz = p["MPC_HOLD_DZ"]
    return ShapedSticks(expo_deadzone(sample.pitch, p["MPC_XY_MAN_EXPO"], dz),
                        expo_deadzone(sample.roll, p["MPC_XY_MAN_EXPO"], dz),
                        expo_deadzone(1.0 - 2.0 * _finite(sample.throttle), p["MPC_Z_MAN_EXPO"], dz),
                        expo_deadzone(sample.yaw, p["MPC_YAW_EXPO"], dz))


def yaw_rate_demand(sample: ManualInput, p: dict[str, float]) -> float:
    """Position and Altitude: the yaw rate [rad/s]; 0 (inside the dead zone) holds the heading."""
    return px4_shaped(sample, p).yaw * math.radians(p["MPC_MAN_Y_MAX"])


def vertical_velocity_demand(sample: ManualInput, p: dict[str, float]) -> float:
    """Position and Altitude: the down velocity [m/s]; 0 (inside the dead zone) holds the altitude."""
    down = px4_shaped(sample, p).down
    return down * (p["MPC_Z_VEL_MAX_DN"] if down > 0.0 else p["MPC_Z_VEL_MAX_UP"])


def _unit_limited(x: float, y: float) -> tuple[float, float]:
    norm = math.hypot(x, y)
    return (x / norm, y / norm) if norm > 1.0 else (x, y)


def _heading_to_ne(forward: float, right: float, yaw_rad: float) -> tuple[float, float]:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return c * forward - s * right, s * forward + c * right


def altctl_acceleration_ne(sample: ManualInput, yaw_rad: float, p: dict[str, float]) -> tuple[float, float]:
    """Altitude mode: the horizontal acceleration [m/s^2, N, E] the sticks tilt for (StickTiltXY)."""
    forward, right = _unit_limited(_clamp(_finite(sample.pitch), -1.0, 1.0), _clamp(_finite(sample.roll), -1.0, 1.0))
    scale = math.tan(math.radians(p["MPC_MAN_TILT_MAX"])) * G_MPS2
    north, east = _heading_to_ne(forward, right, yaw_rad)
    return north * scale, east * scale


class _SlewRate:
    def __init__(self):
        self.value = 0.0

    def update(self, target: float, rate: float, dt: float) -> float:
        step = rate * dt
        self.value += _clamp(target - self.value, -step, step)
        return self.value


class StickAccelerationXY:
    """PX4's Position mode horizontal sticks (acceleration based, see the module notes); the velocity
    and acceleration setpoints it integrates. Zero velocity with centred sticks: hold position."""

    BRAKE_BOOST_TAU_S = 0.8

    def __init__(self, p: dict[str, float]):
        self.set_params(p)
        self.reset((0.0, 0.0), (0.0, 0.0))

    def set_params(self, p: dict[str, float]) -> None:
        self._acc_scale = 2.0 * p["MPC_ACC_HOR"]  # drag halves the mean acceleration
        self._vel_max = p["MPC_VEL_MANUAL"]
        self._jerk_max = p["MPC_JERK_MAX"]
        self._acc_tilt_max = math.tan(math.radians(p["MPC_TILTMAX_DEG"])) * G_MPS2
        self._p = stick_params(p)

    def reset(self, velocity_ne_mps: tuple[float, float], acceleration_ne_mps2: tuple[float, float]) -> None:
        """Start from the vehicle's motion (on entering the mode)."""
        self.velocity_ne_mps = tuple(velocity_ne_mps)
        self.acceleration_ne_mps2 = tuple(acceleration_ne_mps2)
        self._slew = (_SlewRate(), _SlewRate())
        self._slew[0].value, self._slew[1].value = acceleration_ne_mps2
        self._brake_boost = 1.0

    @property
    def holding(self) -> bool:
        return self.velocity_ne_mps == (0.0, 0.0)

    def update(self, sample: ManualInput, yaw_rad: float, dt_s: float) -> tuple[float, float]:
        """Advance by `dt_s` on these sticks; returns the velocity setpoint [m/s, N, E]."""
        shaped = px4_shaped(sample, self._p)
        stick = _heading_to_ne(*_unit_limited(shaped.forward, shaped.right), yaw_rad)
        demand = (stick[0] * self._acc_scale, stick[1] * self._acc_scale)
        previous = self.acceleration_ne_mps2
        dx, dy = demand[0] - previous[0], demand[1] - previous[1]
        norm = math.hypot(dx, dy)
        ux, uy = (dx / norm, dy / norm) if norm > 0.0 else (0.0, 0.0)
        acc = [self._slew[0].update(demand[0], abs(ux) * self._jerk_max, dt_s),
               self._slew[1].update(demand[1], abs(uy) * self._jerk_max, dt_s)]
        # drag: limits the speed and brakes; boosted while the sticks are centred
        boost_target = max(2.0, math.sqrt(self._vel_max)) if stick == (0.0, 0.0) else 1.0
        self._brake_boost += dt_s / (dt_s + self.BRAKE_BOOST_TAU_S) * (boost_target - self._brake_boost)
        vx, vy = self.velocity_ne_mps
        speed = math.hypot(vx, vy)
        coefficient = self._acc_scale / self._vel_max * self._brake_boost
        drag = ((coefficient * vx / speed * sqrt_linear(speed), coefficient * vy / speed * sqrt_linear(speed))
                if speed > 0.0 else (0.0, 0.0))
        if acc[0] ** 2 + acc[1] ** 2 < 1e-12 and speed ** 2 < (drag[0] ** 2 + drag[1] ** 2) * dt_s * dt_s:
            drag, vx, vy = (0.0, 0.0), 0.0, 0.0  # stopped: no drag flipping the velocity's sign
        acc = [acc[0] - drag[0], acc[1] - drag[1]]
        magnitude = math.hypot(*acc)
        if magnitude > self._acc_tilt_max:
            acc = [a * self._acc_tilt_max / magnitude for a in acc]
        self.acceleration_ne_mps2 = (acc[0], acc[1])
        self.velocity_ne_mps = (vx + acc[0] * dt_s, vy + acc[1] * dt_s)
        return self.velocity_ne_mps


class StabilizedDemand(NamedTuple):
    attitude_wxyz: tuple[float, float, float, float]  # body FRD -> NED, about the yaw setpoint
    yaw_rate_radps: float  # the yaw setpoint moves at this rate
    thrust: float  # collective, 0..1 of full thrust


def throttle_curve(sample: ManualInput, p: dict[str, float]) -> float:
    """Stabilized: the collective thrust 0..1 for the throttle stick (MPC_THR_CURVE)."""
    stick = _clamp(2.0 * _finite(sample.throttle) - 1.0, -1.0, 1.0)
    low, top = p["MPC_MANTHR_MIN"], p["MPC_THR_MAX"]
    if int(p["MPC_THR_CURVE"]) == 1:
        return low + (top - low) * (stick + 1.0) / 2.0
    hover = p["MPC_THR_HOVER"]
    return low + (hover - low) * (stick + 1.0) if stick < 0.0 else hover + (top - hover) * stick


def stabilized(sample: ManualInput, yaw_setpoint_rad: float, p: dict[str, float]) -> StabilizedDemand:
    """Stabilized: tilt from the sticks about the yaw setpoint, yaw rate and thrust (mc_att_control)."""
    tilt_max = math.radians(p["MPC_MAN_TILT_MAX"])
    vx = _clamp(_finite(sample.roll), -1.0, 1.0) * tilt_max
    vy = -_clamp(_finite(sample.pitch), -1.0, 1.0) * tilt_max
    angle = math.hypot(vx, vy)
    if angle > tilt_max:
        vx, vy, angle = vx * tilt_max / angle, vy * tilt_max / angle, tilt_max
    if angle > 0.0:
        s = math.sin(angle / 2.0) / angle
        tilt = (math.cos(angle / 2.0), vx * s, vy * s, 0.0)
    else:
        tilt = (1.0, 0.0, 0.0, 0.0)
    yaw = (math.cos(yaw_setpoint_rad / 2.0), 0.0, 0.0, math.sin(yaw_setpoint_rad / 2.0))
    yaw_rate = _clamp(_finite(sample.yaw), -1.0, 1.0) * math.radians(p["MPC_MAN_Y_MAX"])
    return StabilizedDemand(quaternion_product(yaw, tilt), yaw_rate, throttle_curve(sample, p))


def quaternion_product(a, b) -> tuple[float, float, float, float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


class AcroDemand(NamedTuple):
    body_rates_frd_radps: tuple[float, float, float]
    thrust: float


def acro(sample: ManualInput, p: dict[str, float]) -> AcroDemand:
    """Acro: body rates from the sticks (super-expo) and the throttle as thrust (mc_rate_control)."""
    e, g = p["MC_ACRO_EXPO"], p["MC_ACRO_SUPEXPO"]
    rates = (superexpo(sample.roll, e, g) * math.radians(p["MC_ACRO_R_MAX"]),
             superexpo(-_finite(sample.pitch), e, g) * math.radians(p["MC_ACRO_P_MAX"]),
             superexpo(sample.yaw, p["MC_ACRO_EXPO_Y"], p["MC_ACRO_SUPEXPOY"]) * math.radians(p["MC_ACRO_Y_MAX"]))
    return AcroDemand(rates, _clamp(_finite(sample.throttle), 0.0, 1.0))


# ------------------------------------------------------------------ ArduCopter
def ac_lean_angles(sample: ManualInput, angle_max_deg: float, angle_limit_deg: float) -> tuple[float, float]:
    """rc_input_to_roll_pitch: (roll, pitch) [rad, FRD: pitch positive nose up]."""
    angle_max = math.radians(min(angle_max_deg, 85.0))
    roll_in = _clamp(_finite(sample.roll), -1.0, 1.0)
    pitch_in = -_clamp(_finite(sample.pitch), -1.0, 1.0)  # ArduPilot's pitch input: nose up positive
    thrust_x, thrust_y = -math.tan(angle_max * pitch_in), math.tan(angle_max * roll_in)
    limit = math.tan(math.radians(_clamp(angle_limit_deg, 10.0, math.degrees(angle_max))))
    norm = math.hypot(thrust_x, thrust_y)
    if norm > limit:
        thrust_x, thrust_y = thrust_x * limit / norm, thrust_y * limit / norm
    pitch = -math.atan(thrust_x)
    return math.atan(math.cos(pitch) * thrust_y), pitch


def ac_stick_lean_angles(sample: ManualInput, p: dict[str, float]) -> tuple[float, float]:
    """STABILIZE, ALT_HOLD, POSHOLD: lean angles up to ANGLE_MAX."""
    angle_max_deg = p["ANGLE_MAX"] / 100.0
    return ac_lean_angles(sample, angle_max_deg, angle_max_deg)


def ac_input_expo(x: float, e: float) -> float:
    """ArduPilot's input_expo: (1 - e) x / (1 - e |x|), none at e >= 0.95."""
    x = _clamp(_finite(x), -1.0, 1.0)
    return (1.0 - e) * x / (1.0 - e * abs(x)) if e < 0.95 else x


def ac_yaw_rate(sample: ManualInput, p: dict[str, float]) -> float:
    """The pilot's yaw rate [rad/s]: PILOT_Y_RATE at full stick."""
    return math.radians(p["PILOT_Y_RATE"]) * ac_input_expo(sample.yaw, p["PILOT_Y_EXPO"])


def ac_climb_rate(sample: ManualInput, p: dict[str, float]) -> float:
    """get_pilot_desired_climb_rate: the climb rate [m/s, up positive]; 0 inside THR_DZ of mid stick."""
    throttle = _clamp(_finite(sample.throttle) * 1000.0, 0.0, 1000.0)
    dead_band = _clamp(p["THR_DZ"], 0.0, 400.0)
    top, bottom = AC_THROTTLE_MID + dead_band, AC_THROTTLE_MID - dead_band
    down_cmps = p["PILOT_SPEED_DN"] or p["PILOT_SPEED_UP"]
    if throttle < bottom:
        return down_cmps * (throttle - bottom) / bottom / 100.0
    if throttle > top:
        return p["PILOT_SPEED_UP"] * (throttle - top) / (1000.0 - top) / 100.0
    return 0.0


def ac_pilot_throttle(sample: ManualInput, p: dict[str, float]) -> float:
    """get_pilot_desired_throttle (STABILIZE): throttle 0..1, mid stick MOT_THST_HOVER."""
    hover = _clamp(p["MOT_THST_HOVER"], 0.1, 0.9)
    throttle = _clamp(_finite(sample.throttle) * 1000.0, 0.0, 1000.0)
    mid = AC_THROTTLE_MID
    throttle_in = (throttle * 0.5 / mid if throttle < mid
                   else 0.5 + (throttle - mid) * 0.5 / (1000.0 - mid))
    e = _clamp(-(hover - 0.5) / 0.375, -0.5, 1.0)
    return throttle_in * (1.0 - e) + e * throttle_in ** 3


def ac_loiter_acceleration_ne(sample: ManualInput, yaw_rad: float, p: dict[str, float]) -> tuple[float, float]:
    """LOITER: the pilot's NE acceleration [m/s^2] (AC_Loiter's lean angles at the heading)."""
    angle_max_deg = p["ANGLE_MAX"] / 100.0
    loiter_deg = p["LOIT_ANG_MAX"] or angle_max_deg * 2.0 / 3.0
    roll, pitch = ac_lean_angles(sample, loiter_deg, angle_max_deg)
    sr, cr, sp, cp = math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch)
    sy, cy = math.sin(yaw_rad), math.cos(yaw_rad)
    level = max(cr * cp, 0.1)
    return (G_MPS2 * (-cy * sp * cr - sy * sr) / level, G_MPS2 * (-sy * sp * cr + cy * sr) / level)


def ac_loiter_speed_mps(p: dict[str, float]) -> float:
    return p["LOIT_SPEED"] / 100.0
