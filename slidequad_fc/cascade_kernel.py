"""Optional numba-compiled fast path of the controller cascade (`slidequad_fc.cascade`).

Why: the cascade's loops are a few dozen float operations each, spread over small Python objects
(PIDs, mixer, mass model), so nearly all of their time was interpreter overhead: ~10 us per call,
four calls per 4 ms cycle. Compiled, the arithmetic is nearly free and what remains is the call
itself and the output message.

The classes of position_control, attitude_control, mixer, pid and airframe.QuadraticMassModel are
the reference. These kernels repeat their expressions in the same floating-point order (no
fastmath, the same libm), so both backends give the same bits: tests/fc/test_control_law.py flies
them side by side in all three control modes. One function needed more than a transcription: the
tilt limit's math.hypot, whose CPython algorithm rounds differently from the C library's hypot
that numba calls, is written out as CPython computes it (`_hypot`).

All state lives in one float64 array per Cascade (`new_buffer`), at the offsets below: each PID's
gains and integral, the allocation constants, the mass model's coefficients, and the latest of
what the loops pass on: the inertia (written by `mass_properties`), the attitude setpoint (by
`position`), the rotor speeds (by `attitude`, read by `arms`) and the arm command (by `arms`).
`load` fills in the constants from the reference objects, so both backends use the same numbers.

numba is optional (extra "fast"): without it this module still imports, `NUMBA_AVAILABLE` is
False, and the Cascade runs the reference objects.
"""

from __future__ import annotations

import math

import numpy as np

from slidequad_fc.frames import GRAVITY_MPS2

try:  # numba is an optional dependency (extras "fast" and "test")
    import numba as _numba
except ImportError:  # pragma: no cover - exercised only where numba is absent
    _numba = None

NUMBA_AVAILABLE = _numba is not None

# one PID: kp, ki, kd, integral limit, output limit, integration zone, then the integral
PID_KP, PID_KI, PID_KD, PID_I_MAX, PID_OUT_MAX, PID_ZONE, PID_INTEGRAL = range(7)
PID_SIZE = 7
POS_N, POS_E, POS_D = 0, 7, 14          # position loop, NED axes
ROLL, PITCH, YAW = 21, 28, 35           # rotor attitude loop
ARM_ROLL, ARM_PITCH = 42, 49            # arm loop (its output limit comes from the arm authority)
PIDS = (POS_N, POS_E, POS_D, ROLL, PITCH, YAW, ARM_ROLL, ARM_PITCH)
MODE = 56                               # ControlMode value
ACC_MAX = 57                            # MC_ACC_MAX [rad/s^2]
W_MIN, W_MAX, STROKE = 58, 59, 60       # actuator limits
KF, FOUR_KF, EIGHT_KM, ARM_LENGTH = 61, 62, 63, 64  # k_f, 4 k_f, 8 k_m, l
KX, KY = 65, 66                         # arm mass fractions
ROTOR = 67                              # 4 x (x, y, z, on arm X) thrust points at dX = dY = 0
COEF = 83                               # 9 x 6 mass-model coefficients, QuadraticMassModel.NAMES order
INERTIA = 137                           # latest (xx, yy, zz, xy, xz, yz) about the CoG
SPEEDS = 143                            # latest rotor speed command
SETPOINT = 147                          # latest attitude setpoint: roll, pitch, yaw [rad], w_h [rad/s]
ACC_Z_MAX, TAN_TILT_MAX, POS_FOUR_KF, GRAVITY = 151, 152, 153, 154  # position loop constants
ARMS = 155                              # latest arm displacement command dX, dY [m]
BALANCE = 157                           # 1.0: the mixer balances the arms' CoG offset (Mixer.rotor_speeds)
LEVER_SUM = 158                         # latest sums of the rotor lever arms' x and y [m]
SIZE = 160

CONVENTIONAL, ARM_ONLY = 0.0, 1.0       # ControlMode values as stored at MODE
DBL_MIN = 2.2250738585072014e-308       # the smallest normal float


def _jit(fn):
    if NUMBA_AVAILABLE:
        return _numba.njit(cache=True)(fn)
    return fn


def new_buffer() -> np.ndarray:
    return np.zeros(SIZE)


def load(buf: np.ndarray, position, attitude, mixer, mass_model, balance_arm_offset: bool) -> None:
    """Copy the constants of the reference objects (gains, limits, mode, mass model) and the
    mixer's `balance_arm_offset` into `buf`; the integrals and what the loops pass on are left as
    they are."""
    pids = position.pids + attitude.pids
    for offset, pid in zip(PIDS, pids):
        buf[offset:offset + PID_INTEGRAL] = (pid.kp, pid.ki, pid.kd, pid.integral_limit, pid.output_limit,
                                             pid.integration_zone)
    buf[ACC_Z_MAX], buf[TAN_TILT_MAX] = position.gains.acc_z_max_mps2, math.tan(position.gains.tilt_max_rad)
    buf[POS_FOUR_KF], buf[GRAVITY] = 4.0 * position.kf, GRAVITY_MPS2
    buf[MODE] = int(attitude.mode)
    buf[BALANCE] = 1.0 if balance_arm_offset else 0.0
    buf[ACC_MAX] = attitude.gains.acc_max_radps2
    lim = mixer.limits
    buf[W_MIN:STROKE + 1] = (lim.rotor_speed_min_radps, lim.rotor_speed_max_radps, lim.arm_stroke_m)
    buf[KF:ARM_LENGTH + 1] = (mixer.kf, 4.0 * mixer.kf, 8.0 * mixer.km, mixer.arm_length_m)
    buf[KX:KY + 1] = mass_model.arm_mass_fraction
    for i, (x, y, z, on_arm_x) in enumerate(mass_model.rotors):
        buf[ROTOR + 4 * i:ROTOR + 4 * i + 4] = (x, y, z, 1.0 if on_arm_x else 0.0)
    for i, name in enumerate(mass_model.NAMES):
        buf[COEF + 6 * i:COEF + 6 * i + 6] = mass_model.coefficients[name]


def reset_integrals(buf: np.ndarray, offsets=PIDS) -> None:
    for offset in offsets:
        buf[offset + PID_INTEGRAL] = 0.0


@_jit
def _pid(buf, k, error, error_rate, dt_s, limit):
    """`Pid.update` for the PID at buf[k:k + PID_SIZE], saturating at `limit`. Callers pass offsets
    as np.int64: a bare constant is a literal to numba, which compiles the helper anew for each."""
    unsaturated = buf[k + PID_KP] * error + buf[k + PID_INTEGRAL] + buf[k + PID_KD] * error_rate
    out = limit if unsaturated > limit else -limit if unsaturated < -limit else unsaturated
    zone = buf[k + PID_ZONE]
    if (out == unsaturated or error * unsaturated < 0.0) and -zone <= error <= zone:
        i = buf[k + PID_INTEGRAL] + buf[k + PID_KI] * error * dt_s
        il = buf[k + PID_I_MAX]
        buf[k + PID_INTEGRAL] = il if i > il else -il if i < -il else i
    return out


@_jit
def _clamp(value, limit):
    """`mixer._clamp`: `value` limited to +-limit (a negative limit counts as zero)."""
    if limit < 0.0:
        limit = 0.0
    return limit if value > limit else -limit if value < -limit else value


@_jit
def _same_bits(x, y):
    """x and y are the same float (0.0 is not -0.0, NaN is nothing)."""
    return x == y and math.copysign(1.0, x) == math.copysign(1.0, y)


@_jit
def _poly(buf, i, dx_m, dy_m, dxx, dyy, dxy):
    c = COEF + 6 * i
    return (buf[c] + buf[c + 1] * dx_m + buf[c + 2] * dy_m + buf[c + 3] * dxx + buf[c + 4] * dyy
            + buf[c + 5] * dxy)


@_jit
def _lever_arm(buf, i, dx_m, dy_m, cx, cy, cz):
    r = ROTOR + 4 * i
    if buf[r + 3] != 0.0:
        return buf[r] + dx_m - cx, buf[r + 1] - cy, buf[r + 2] - cz
    return buf[r] - cx, buf[r + 1] + dy_m - cy, buf[r + 2] - cz


@_jit
def mass_properties(buf, displacement_m):
    """`QuadraticMassModel.mass_properties` at the arm displacements (dX, dY): (cog, inertia, rotor
    lever arms); keeps the inertia and the lever arms' sums."""
    dx_m, dy_m = displacement_m
    dxx, dyy, dxy = dx_m * dx_m, dy_m * dy_m, dx_m * dy_m
    cx = _poly(buf, np.int64(0), dx_m, dy_m, dxx, dyy, dxy)
    cy = _poly(buf, np.int64(1), dx_m, dy_m, dxx, dyy, dxy)
    cz = _poly(buf, np.int64(2), dx_m, dy_m, dxx, dyy, dxy)
    for k in range(6):
        buf[INERTIA + k] = _poly(buf, 3 + k, dx_m, dy_m, dxx, dyy, dxy)
    j = INERTIA
    r1 = _lever_arm(buf, np.int64(0), dx_m, dy_m, cx, cy, cz)
    r2 = _lever_arm(buf, np.int64(1), dx_m, dy_m, cx, cy, cz)
    r3 = _lever_arm(buf, np.int64(2), dx_m, dy_m, cx, cy, cz)
    r4 = _lever_arm(buf, np.int64(3), dx_m, dy_m, cx, cy, cz)
    buf[LEVER_SUM] = r1[0] + r2[0] + r3[0] + r4[0]
    buf[LEVER_SUM + 1] = r1[1] + r2[1] + r3[1] + r4[1]
    return ((cx, cy, cz), (buf[j], buf[j + 1], buf[j + 2], buf[j + 3], buf[j + 4], buf[j + 5]), (r1, r2, r3, r4))


@_jit
def _two_product(x, y):
    """(x * y rounded, its rounding error), both exact: Dekker's product, no fma needed."""
    p = x * y
    t = 134217729.0 * x  # Veltkamp's split at 2**27 + 1
    xh = t - (t - x)
    xl = x - xh
    t = 134217729.0 * y
    yh = t - (t - y)
    yl = y - yh
    return p, ((xh * yh - p) + xh * yl + xl * yh) + xl * yl


@_jit
def _hypot(x, y):
    """CPython's math.hypot of two floats, to the last bit for normal floats (C's hypot rounds
    differently): scaled to [0.5, 1), squared and summed without loss, one differential correction
    of the sqrt. (CPython versions differ below the normal range, where the tilt limit never acts.)"""
    x, y = abs(x), abs(y)
    top = x if x > y else y
    if math.isinf(x) or math.isinf(y):
        return math.inf
    if math.isnan(x) or math.isnan(y):
        return math.nan
    if top == 0.0:
        return top
    exponent = math.frexp(top)[1]
    unscale = 1.0
    if exponent < -1023:  # deep in the subnormals: first into the normal range, as CPython does
        x, y, unscale = x / DBL_MIN, y / DBL_MIN, DBL_MIN
        exponent = math.frexp(top / DBL_MIN)[1]
    scale = math.ldexp(1.0, -exponent)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (x * scale, y * scale):
        hi, lo = _two_product(v, v)
        total = csum + hi
        frac2 += (csum - total) + hi
        csum = total
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_product(-h, h)
    total = csum + hi
    frac2 += (csum - total) + hi
    csum = total
    frac1 += lo
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return unscale * (h / scale)


@_jit
def position(buf, position_sp_m, position_m, velocity_sp_mps, velocity_mps, acceleration_ff_mps2, yaw_rad,
             mass_kg, dt_s):
    """`PositionControl.update` (vectors NED, as in the messages): (roll, pitch [rad], thrust [N],
    w_h [rad/s]); keeps the setpoint."""
    a_n = _pid(buf, np.int64(POS_N), position_sp_m[0] - position_m[0], velocity_sp_mps[0] - velocity_mps[0], dt_s,
               buf[POS_N + PID_OUT_MAX]) + acceleration_ff_mps2[0]
    a_e = _pid(buf, np.int64(POS_E), position_sp_m[1] - position_m[1], velocity_sp_mps[1] - velocity_mps[1], dt_s,
               buf[POS_E + PID_OUT_MAX]) + acceleration_ff_mps2[1]
    a_d = _pid(buf, np.int64(POS_D), position_sp_m[2] - position_m[2], velocity_sp_mps[2] - velocity_mps[2], dt_s,
               buf[POS_D + PID_OUT_MAX]) + acceleration_ff_mps2[2]
    # PositionControl.attitude_from_acceleration
    g = buf[GRAVITY]
    a_z_max = buf[ACC_Z_MAX]
    a_d = a_d if a_d < a_z_max else a_z_max
    a_d = a_d if a_d > -a_z_max else -a_z_max
    acc_xy_max = (g - a_d) * buf[TAN_TILT_MAX]
    norm_xy = _hypot(a_n, a_e)
    if norm_xy > acc_xy_max:
        a_n, a_e = a_n * acc_xy_max / norm_xy, a_e * acc_xy_max / norm_xy
    if math.isinf(yaw_rad):
        raise ValueError("math domain error")  # what math.cos says
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    f_x = c * a_n + s * a_e
    f_y = -s * a_n + c * a_e
    f_z = a_d - g
    f_norm = math.sqrt(f_x * f_x + f_y * f_y + f_z * f_z)
    sin_roll = f_y / f_norm
    sin_roll = sin_roll if sin_roll < 1.0 else 1.0
    roll = math.asin(sin_roll if sin_roll > -1.0 else -1.0)
    pitch = math.atan2(-f_x, -f_z)
    thrust_n = mass_kg * f_norm
    hover_speed_radps = math.sqrt(thrust_n / buf[POS_FOUR_KF])
    buf[SETPOINT], buf[SETPOINT + 1], buf[SETPOINT + 2], buf[SETPOINT + 3] = roll, pitch, yaw_rad, hover_speed_radps
    return roll, pitch, thrust_n, hover_speed_radps


@_jit
def _wrap_pi(angle_rad):
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@_jit
def attitude(buf, roll, pitch, yaw, rate_frd_radps, dt_s):
    """`AttitudeControl.update_rotor` then `Mixer.rotor_speeds` on the latest setpoint: (rotor
    speeds, applied deltas); keeps the rotor speeds for `arms`."""
    p, q, r = rate_frd_radps
    sp = SETPOINT
    sp_roll, sp_pitch, sp_yaw, hover_speed_radps = buf[sp], buf[sp + 1], buf[sp + 2], buf[sp + 3]
    acc_max = buf[ACC_MAX]
    ay = _pid(buf, np.int64(YAW), _wrap_pi(sp_yaw - yaw), -r, dt_s, acc_max)
    steer_roll_pitch = buf[MODE] != ARM_ONLY
    if steer_roll_pitch:
        ar = _pid(buf, np.int64(ROLL), sp_roll - roll, -p, dt_s, acc_max)
        ap = _pid(buf, np.int64(PITCH), sp_pitch - pitch, -q, dt_s, acc_max)
    else:
        ar = ap = 0.0
    w_min, w_max = buf[W_MIN], buf[W_MAX]
    w_h = w_min if w_min > hover_speed_radps else hover_speed_radps
    w_h = w_max if w_max < w_h else w_h
    j = INERTIA
    jxx, jyy, jzz, jxy, jxz, jyz = buf[j], buf[j + 1], buf[j + 2], buf[j + 3], buf[j + 4], buf[j + 5]
    w_ref = 1.0 if 1.0 > w_h else w_h
    d_yaw = (jxz * ar + jyz * ap + jzz * ay) / (buf[EIGHT_KM] * w_ref)
    up, down = w_max - w_h, w_h - w_min
    headroom = down if down < up else up
    if steer_roll_pitch:
        offset_x = offset_y = 0.0
        if buf[BALANCE] != 0.0:
            share = buf[KF] * w_h * w_h
            offset_x = -share * buf[LEVER_SUM + 1]
            offset_y = share * buf[LEVER_SUM]
        scale = buf[FOUR_KF] * w_ref * buf[ARM_LENGTH]
        d_roll = _clamp((jxx * ar + jxy * ap + jxz * ay - offset_x) / scale, headroom)
        d_pitch = _clamp((jxy * ar + jyy * ap + jyz * ay - offset_y) / scale, headroom)
    else:
        d_roll = d_pitch = 0.0
    roll_used, pitch_used = abs(d_roll), abs(d_pitch)
    d_yaw = _clamp(d_yaw, headroom - (pitch_used if pitch_used > roll_used else roll_used))
    w1, w2, w3, w4 = w_h + d_pitch - d_yaw, w_h - d_roll + d_yaw, w_h - d_pitch - d_yaw, w_h + d_roll + d_yaw
    s = SPEEDS
    buf[s], buf[s + 1], buf[s + 2], buf[s + 3] = w1, w2, w3, w4
    return (w1, w2, w3, w4), (d_roll, d_pitch, d_yaw)


@_jit
def arms(buf, roll, pitch, rate_frd_radps, dt_s):
    """`Mixer.arm_acc_limits`, `AttitudeControl.update_arm` and `Mixer.arm_displacements` on the
    latest setpoint and rotor speeds: the arm displacement commands (dX, dY), or None when they are
    the latest command's to the last bit (a command not worth rebuilding: arms held centred in
    conventional mode, or both at their end stops)."""
    p, q = rate_frd_radps[0], rate_frd_radps[1]
    sp_roll, sp_pitch = buf[SETPOINT], buf[SETPOINT + 1]
    kf, s = buf[KF], SPEEDS
    w1, w2, w3, w4 = buf[s], buf[s + 1], buf[s + 2], buf[s + 3]
    f1, f2, f3, f4 = kf * w1 * w1, kf * w2 * w2, kf * w3 * w3, kf * w4 * w4
    total = f1 + f2 + f3 + f4
    auth_x, auth_y = (f1 + f3) - buf[KX] * total, (f2 + f4) - buf[KY] * total
    j = INERTIA
    jxx, jyy, jxy = buf[j], buf[j + 1], buf[j + 3]
    stroke = buf[STROKE]
    if buf[MODE] != CONVENTIONAL:
        acc_max = buf[ACC_MAX]
        roll_limit, pitch_limit = abs(auth_y) * stroke / jxx, abs(auth_x) * stroke / jyy
        ar = _pid(buf, np.int64(ARM_ROLL), sp_roll - roll, -p, dt_s, roll_limit if roll_limit < acc_max else acc_max)
        ap = _pid(buf, np.int64(ARM_PITCH), sp_pitch - pitch, -q, dt_s, pitch_limit if pitch_limit < acc_max else acc_max)
    else:
        ar = ap = 0.0
    tau_x = jxx * ar + jxy * ap
    tau_y = jxy * ar + jyy * ap
    dx = _clamp(tau_y / auth_x, stroke) if auth_x > 1e-6 else 0.0
    dy = _clamp(-tau_x / auth_y, stroke) if auth_y > 1e-6 else 0.0
    if _same_bits(dx, buf[ARMS]) and _same_bits(dy, buf[ARMS + 1]):
        return None
    buf[ARMS], buf[ARMS + 1] = dx, dy
    return dx, dy


def entry_points() -> tuple:
    """(mass_properties, position, attitude, arms), compiled, as the machine-code entries for the
    buffer, floats and tuples of floats (the messages' fields): called directly they skip the
    dispatcher's per-call matching of argument types, a third of a call's cost at 750 calls per
    simulated second (ints and bools are taken as floats, as the reference does; anything but a
    tuple of the right length is a TypeError or ValueError). Where numba does not expose an
    entry, that kernel's dispatcher."""
    warm_up()
    array, f, v2, v3 = (_numba.typeof(new_buffer()), _numba.types.float64, _numba.types.UniTuple(_numba.types.float64, 2),
                        _numba.types.UniTuple(_numba.types.float64, 3))
    entries = []
    for kernel, signature in ((mass_properties, (array, v2)), (position, (array, v3, v3, v3, v3, v3, f, f, f)),
                              (attitude, (array, f, f, f, v3, f)), (arms, (array, f, f, v3, f))):
        overload = getattr(kernel, "overloads", {}).get(signature)
        entries.append(getattr(overload, "entry_point", kernel))
    return tuple(entries)


def warm_up_calls() -> dict:
    """(entry points) -> a call that compiles them (or loads them from numba's cache) with the
    argument types `Cascade` passes: one unit for `firmware_sim.kernels`."""
    def compile_all():
        buf = new_buffer()
        buf[KF:ARM_LENGTH + 1] = 1.0
        buf[INERTIA:INERTIA + 3] = 1.0
        mass_properties(buf, (0.0, 0.0))
        buf[POS_FOUR_KF], buf[GRAVITY] = 1.0, GRAVITY_MPS2
        zero = (0.0, 0.0, 0.0)
        position(buf, zero, zero, zero, zero, zero, 0.0, 1.0, 0.01)
        attitude(buf, 0.0, 0.0, 0.0, zero, 0.004)
        arms(buf, 0.0, 0.0, zero, 0.004)
    return {("mass_properties", "position", "attitude", "arms"): compile_all}


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel now, not in the first control cycle."""
    if NUMBA_AVAILABLE:
        for call in warm_up_calls().values():
            call()
