"""Optional numba-compiled copy of the truth model (`firmware_sim.sim.plant`): steps, ground and outputs.

The pure-Python code of `Plant` (the closure of `_make_derivative`, `_step_reference`,
`_ground_contact`, `_settle_on_ground`, `_outputs_reference`) is the reference; this module repeats
the same equations, in the same floating-point operation order, as functions of float64 numpy
arrays and scalars so numba can compile them (`@njit(cache=True)`, no fastmath: the results match
the reference to the last bit on this machine, see tests/sim/test_plant_backends.py).

numba is optional. Without it this module still imports, `NUMBA_AVAILABLE` is False, and the
functions below are the plain-Python versions (correct, but slower than the reference closure).

Everything crosses the call in one flat float64 array `buf` (each argument costs the numba
dispatcher time, ~0.1-0.2 us, against ~0.3 us for a whole RK4 step), built once per Plant by
`make_buffer`. Between calls it holds the plant's state: `advance` runs any number of steps with
the ground inside, and `outputs` reads everything a truth sample needs in one call.
    buf[0:17]     state (the layout of `Plant.state`)
    buf[17:21]    rotor speeds
    buf[21:25]    rotor speed command (already clamped)
    buf[25:27]    arm displacement command (clamped)
    buf[27:30]    velocity change imposed by the ground, summed since boot (NED)
    buf[P_*]      the plant's constants (indices below), including the moving-mass and ground flags,
                  and the actuator faults (`Plant.set_faults` writes them between calls)
    buf[P_WORK:]  scratch: k1..k4 and the stage state
Mass-model coefficients: buf[P_COG + 3 i + j] for cog_x, cog_y, cog_z (i) and (c_1, c_dx, c_dy) (j);
buf[P_J + 6 i + j] for j_xx, j_yy, j_zz, j_xy, j_xz, j_yz (i) and (c_1, c_dx, c_dy, c_dx2, c_dy2,
c_dxdy) (j), as in `QuadraticMassModel.coefficients`.
"""

from __future__ import annotations

import math

import numpy as np

try:  # numba is an optional dependency (extras "fast" and "test")
    import numba as _numba
except ImportError:  # pragma: no cover - exercised only where numba is absent
    _numba = None

NUMBA_AVAILABLE = _numba is not None

STATE_SIZE = 17

# buf[] layout
IO_STATE, IO_ROTORS, IO_ROTOR_CMD, IO_ARM_CMD, IO_CONTACT_DV = 0, 17, 21, 25, 27
P_KF, P_KM, P_G, P_INV_MASS = 30, 31, 32, 33
P_WN2, P_TWO_ZETA_WN, P_VMAX, P_STROKE = 34, 35, 36, 37
P_STEP_S, P_DECAY_HALF, P_DECAY_FULL = 38, 39, 40
P_MOVING_MASS = 41  # 1.0: the -J'w and sliding-mass momentum terms are on
P_MXA, P_MYA = 42, 43  # mass carried by arm X, arm Y
P_GX = 44     # 3 values: mean position of the arm X group (arms centred)
P_GY = 47     # 3 values: same for arm Y
P_ROTOR = 50  # 8 values: p1x p1y p2x p2y p3x p3y p4x p4y
P_COG = 58    # 9 values
P_J = 67      # 36 values
P_MASS = 103
P_GROUND = 104  # 1.0: the ground plane is on
P_ARM_STUCK = 105  # 2 values: 1.0 when the arm X, arm Y servo is stuck
P_ROTOR_GAIN = 107  # 4 values: each rotor's thrust and drag gain (1 - SIM_MOT_LOSS on the failed one)
P_WORK = 111  # 5 x 17 values: k1, k2, k3, k4, the stage state
BUF_SIZE = P_WORK + 5 * STATE_SIZE
# `outputs` returns this many floats (the layout of `Plant._outputs_reference`)
OUTPUT_SIZE = 28


def _jit(fn):
    if NUMBA_AVAILABLE:
        return _numba.njit(cache=True)(fn)
    return fn


@_jit
def _affine(buf, i, ax, ay):
    """c_1 + c_dx dX + c_dy dY with the coefficients at buf[i:i + 3]. Callers pass a bare offset
    as np.int64: a constant is a literal to numba, which compiles the helper anew for each."""
    return buf[i] + buf[i + 1] * ax + buf[i + 2] * ay


@_jit
def _quadratic(buf, i, ax, ay, axx, ayy, axy):
    """The quadratic mass-model term with the coefficients at buf[i:i + 6]."""
    return buf[i] + buf[i + 1] * ax + buf[i + 2] * ay + buf[i + 3] * axx + buf[i + 4] * ayy + buf[i + 5] * axy


@_jit
def _quadratic_rate(buf, i, ax, ay, avx, avy):
    """Its time derivative with the arms moving at (avx, avy)."""
    return ((buf[i + 1] + 2.0 * buf[i + 3] * ax + buf[i + 5] * ay) * avx
            + (buf[i + 2] + 2.0 * buf[i + 4] * ay + buf[i + 5] * ax) * avy)


@_jit
def derivative(s, r1, r2, r3, r4, arm_cmd_x, arm_cmd_y, buf, moving_mass, out):
    """Write the 17 derivatives of the state s[0:17] into out[0:17]: the equations of
    `Plant._make_derivative`, with the rotor speeds r1..r4 at the stage time, the arm commands, the
    constants from `buf` (a `make_buffer` array) and the moving-mass branch chosen by the flag."""
    kf = buf[P_KF]
    km = buf[P_KM]
    g = buf[P_G]
    inv_mass = buf[P_INV_MASS]
    wn2 = buf[P_WN2]
    two_zeta_wn = buf[P_TWO_ZETA_WN]
    vmax = buf[P_VMAX]
    p1x = buf[P_ROTOR]
    p1y = buf[P_ROTOR + 1]
    p2x = buf[P_ROTOR + 2]
    p2y = buf[P_ROTOR + 3]
    p3x = buf[P_ROTOR + 4]
    p3y = buf[P_ROTOR + 5]
    p4x = buf[P_ROTOR + 6]
    p4y = buf[P_ROTOR + 7]

    vn = s[3]
    ve = s[4]
    vd = s[5]
    qw = s[6]
    qx = s[7]
    qy = s[8]
    qz = s[9]
    wx = s[10]
    wy = s[11]
    wz = s[12]
    ax = s[13]
    avx = s[14]
    ay = s[15]
    avy = s[16]

    g1 = buf[P_ROTOR_GAIN]
    g2 = buf[P_ROTOR_GAIN + 1]
    g3 = buf[P_ROTOR_GAIN + 2]
    g4 = buf[P_ROTOR_GAIN + 3]
    f1 = kf * g1 * r1 * r1
    f2 = kf * g2 * r2 * r2
    f3 = kf * g3 * r3 * r3
    f4 = kf * g4 * r4 * r4
    cx = _affine(buf, np.int64(P_COG), ax, ay)
    cy = _affine(buf, P_COG + 3, ax, ay)
    cz = _affine(buf, P_COG + 6, ax, ay)
    thrust = f1 + f2 + f3 + f4
    # tau = sum rho_i x (0, 0, -F_i) = (-rho_y F, rho_x F, 0), rho = r_i(dX, dY) - CoG
    bx = cy * thrust - (p1y * f1 + p2y * f2 + p3y * f3 + p4y * f4) - ay * (f2 + f4)
    by = (p1x * f1 + p2x * f2 + p3x * f3 + p4x * f4) + ax * (f1 + f3) - cx * thrust
    bz = km * (-g1 * r1 * r1 + g2 * r2 * r2 - g3 * r3 * r3 + g4 * r4 * r4)
    axx = ax * ax
    ayy = ay * ay
    axy = ax * ay
    jxx = _quadratic(buf, np.int64(P_J), ax, ay, axx, ayy, axy)
    jyy = _quadratic(buf, P_J + 6, ax, ay, axx, ayy, axy)
    jzz = _quadratic(buf, P_J + 12, ax, ay, axx, ayy, axy)
    jxy = _quadratic(buf, P_J + 18, ax, ay, axx, ayy, axy)
    jxz = _quadratic(buf, P_J + 24, ax, ay, axx, ayy, axy)
    jyz = _quadratic(buf, P_J + 30, ax, ay, axx, ayy, axy)
    hx = jxx * wx + jxy * wy + jxz * wz
    hy = jxy * wx + jyy * wy + jyz * wz
    hz = jxz * wx + jyz * wy + jzz * wz

    aax = wn2 * (arm_cmd_x - ax) - two_zeta_wn * avx
    aay = wn2 * (arm_cmd_y - ay) - two_zeta_wn * avy
    if (avx >= vmax and aax > 0.0) or (avx <= -vmax and aax < 0.0):
        aax = 0.0
    if (avy >= vmax and aay > 0.0) or (avy <= -vmax and aay < 0.0):
        aay = 0.0
    if buf[P_ARM_STUCK] != 0.0:  # its rate was zeroed when it stuck: the arm stays where it is
        aax = 0.0
    if buf[P_ARM_STUCK + 1] != 0.0:
        aay = 0.0

    if moving_mass:
        # J' w, from the analytic derivative of the quadratic model
        dj0 = _quadratic_rate(buf, P_J + 0, ax, ay, avx, avy)
        dj1 = _quadratic_rate(buf, P_J + 6, ax, ay, avx, avy)
        dj2 = _quadratic_rate(buf, P_J + 12, ax, ay, avx, avy)
        dj3 = _quadratic_rate(buf, P_J + 18, ax, ay, avx, avy)
        dj4 = _quadratic_rate(buf, P_J + 24, ax, ay, avx, avy)
        dj5 = _quadratic_rate(buf, P_J + 30, ax, ay, avx, avy)
        bx -= dj0 * wx + dj3 * wy + dj4 * wz
        by -= dj3 * wx + dj1 * wy + dj5 * wz
        bz -= dj4 * wx + dj5 * wy + dj2 * wz
        # sliding-mass momentum h = m_X rho_X x (vx, 0, 0) + m_Y rho_Y x (0, vy, 0), and h'
        mxa = buf[P_MXA]
        mya = buf[P_MYA]
        rxy = buf[P_GX + 1] - cy
        rxz = buf[P_GX + 2] - cz
        ryx = buf[P_GY] - cx
        ryz = buf[P_GY + 2] - cz
        hx -= mya * ryz * avy
        hy += mxa * rxz * avx
        hz += mya * ryx * avy - mxa * rxy * avx
        bx += mya * ryz * aay
        by -= mxa * rxz * aax
        bz -= mya * ryx * aay - mxa * rxy * aax
    # gyroscopic term w x H
    bx -= wy * hz - wz * hy
    by -= wz * hx - wx * hz
    bz -= wx * hy - wy * hx
    # J w' = b, solved with the adjugate of the symmetric tensor
    i00 = jyy * jzz - jyz * jyz
    i01 = jxz * jyz - jxy * jzz
    i02 = jxy * jyz - jxz * jyy
    i11 = jxx * jzz - jxz * jxz
    i12 = jxy * jxz - jxx * jyz
    i22 = jxx * jyy - jxy * jxy
    inv_det = 1.0 / (jxx * i00 + jxy * i01 + jxz * i02)
    # translational: R (0, 0, -T) / m + g
    a_scale = -thrust * inv_mass
    out[0] = vn
    out[1] = ve
    out[2] = vd
    out[3] = a_scale * 2.0 * (qx * qz + qw * qy)
    out[4] = a_scale * 2.0 * (qy * qz - qw * qx)
    out[5] = a_scale * (1.0 - 2.0 * (qx * qx + qy * qy)) + g
    out[6] = -0.5 * (qx * wx + qy * wy + qz * wz)
    out[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    out[8] = 0.5 * (qw * wy + qz * wx - qx * wz)
    out[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    out[10] = (i00 * bx + i01 * by + i02 * bz) * inv_det
    out[11] = (i01 * bx + i11 * by + i12 * bz) * inv_det
    out[12] = (i02 * bx + i12 * by + i22 * bz) * inv_det
    out[13] = avx
    out[14] = aax
    out[15] = avy
    out[16] = aay


@_jit
def apply_arm_limits(s, stroke, vmax):
    """`Plant._apply_arm_limits` in place (min/max written out with Python's tie and NaN rules)."""
    for k in (13, 15):
        if s[k] > stroke:
            v = s[k + 1]
            if 0.0 < v:  # min(v, 0.0)
                v = 0.0
            s[k] = stroke
            s[k + 1] = v
        elif s[k] < -stroke:
            v = s[k + 1]
            if 0.0 > v:  # max(v, 0.0)
                v = 0.0
            s[k] = -stroke
            s[k + 1] = v
        if s[k + 1] > vmax:
            s[k + 1] = vmax
        elif s[k + 1] < -vmax:
            s[k + 1] = -vmax


@_jit
def step(buf):
    """One `Plant._step_reference` without the ground: exact motor lag at the RK4 stage times, RK4
    over the 17 states, quaternion renormalisation and the arm stroke/rate limits. Updates buf[0:21]
    in place."""
    h = buf[P_STEP_S]
    h2 = 0.5 * h
    dh = buf[P_DECAY_HALF]
    df = buf[P_DECAY_FULL]
    moving_mass = buf[P_MOVING_MASS] != 0.0
    r1 = buf[IO_ROTORS]
    r2 = buf[IO_ROTORS + 1]
    r3 = buf[IO_ROTORS + 2]
    r4 = buf[IO_ROTORS + 3]
    c1 = buf[IO_ROTOR_CMD]
    c2 = buf[IO_ROTOR_CMD + 1]
    c3 = buf[IO_ROTOR_CMD + 2]
    c4 = buf[IO_ROTOR_CMD + 3]
    ux = buf[IO_ARM_CMD]
    uy = buf[IO_ARM_CMD + 1]
    n = STATE_SIZE
    s = buf[IO_STATE:IO_STATE + n]
    k1 = buf[P_WORK:P_WORK + n]
    k2 = buf[P_WORK + n:P_WORK + 2 * n]
    k3 = buf[P_WORK + 2 * n:P_WORK + 3 * n]
    k4 = buf[P_WORK + 3 * n:P_WORK + 4 * n]
    st = buf[P_WORK + 4 * n:P_WORK + 5 * n]

    derivative(s, r1, r2, r3, r4, ux, uy, buf, moving_mass, k1)
    m1 = c1 + (r1 - c1) * dh
    m2 = c2 + (r2 - c2) * dh
    m3 = c3 + (r3 - c3) * dh
    m4 = c4 + (r4 - c4) * dh
    for i in range(n):
        st[i] = s[i] + h2 * k1[i]
    derivative(st, m1, m2, m3, m4, ux, uy, buf, moving_mass, k2)
    for i in range(n):
        st[i] = s[i] + h2 * k2[i]
    derivative(st, m1, m2, m3, m4, ux, uy, buf, moving_mass, k3)
    e1 = c1 + (r1 - c1) * df
    e2 = c2 + (r2 - c2) * df
    e3 = c3 + (r3 - c3) * df
    e4 = c4 + (r4 - c4) * df
    for i in range(n):
        st[i] = s[i] + h * k3[i]
    derivative(st, e1, e2, e3, e4, ux, uy, buf, moving_mass, k4)
    h6 = h / 6.0
    for i in range(n):
        s[i] = s[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    qn = 1.0 / math.sqrt(s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9])
    s[6] *= qn
    s[7] *= qn
    s[8] *= qn
    s[9] *= qn
    apply_arm_limits(s, buf[P_STROKE], buf[P_VMAX])
    buf[IO_ROTORS] = e1
    buf[IO_ROTORS + 1] = e2
    buf[IO_ROTORS + 2] = e3
    buf[IO_ROTORS + 3] = e4


@_jit
def _rotate_body_to_ned(qw, qx, qy, qz, vx, vy, vz):
    """`slidequad_fc.frames.rotate_body_to_ned`."""
    tx = 2.0 * (qy * vz - qz * vy)
    ty = 2.0 * (qz * vx - qx * vz)
    tz = 2.0 * (qx * vy - qy * vx)
    return (vx + qw * tx + (qy * tz - qz * ty),
            vy + qw * ty + (qz * tx - qx * tz),
            vz + qw * tz + (qx * ty - qy * tx))


@_jit
def _euler_from_quat(qw, qx, qy, qz):
    """`slidequad_fc.frames.euler_from_quat`."""
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    sin_pitch = 2.0 * (qw * qy - qz * qx)
    pitch = math.asin(1.0 if sin_pitch > 1.0 else -1.0 if sin_pitch < -1.0 else sin_pitch)
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return roll, pitch, yaw


@_jit
def _quat_from_euler(roll, pitch, yaw):
    """`slidequad_fc.frames.quat_from_euler`."""
    cr = math.cos(0.5 * roll)
    sr = math.sin(0.5 * roll)
    cp = math.cos(0.5 * pitch)
    sp = math.sin(0.5 * pitch)
    cy = math.cos(0.5 * yaw)
    sy = math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


@_jit
def _cog_offset_ned(buf):
    """`Plant._cog_offset_ned` of the state in buf: the CoG relative to O, in NED."""
    ax = buf[13]
    ay = buf[15]
    return _rotate_body_to_ned(buf[6], buf[7], buf[8], buf[9], _affine(buf, np.int64(P_COG), ax, ay),
                               _affine(buf, P_COG + 3, ax, ay), _affine(buf, P_COG + 6, ax, ay))


@_jit
def settle_on_ground(buf):
    """`Plant._settle_on_ground` on buf: at rest and level on the ground, heading kept."""
    yaw = _euler_from_quat(buf[6], buf[7], buf[8], buf[9])[2]
    q = _quat_from_euler(0.0, 0.0, yaw)
    buf[6] = q[0]
    buf[7] = q[1]
    buf[8] = q[2]
    buf[9] = q[3]
    buf[3] = 0.0
    buf[4] = 0.0
    buf[5] = 0.0
    buf[10] = 0.0
    buf[11] = 0.0
    buf[12] = 0.0
    buf[2] = _cog_offset_ned(buf)[2]


@_jit
def ground_contact(buf):
    """`Plant._ground_contact` on buf; returns whether the vehicle is on the ground."""
    if buf[2] < -1.0:  # CoG more than a metre up: O cannot touch the ground
        return False
    depth = buf[2] - _cog_offset_ned(buf)[2]  # NED down of O; the ground is at 0
    if depth < 0.0:
        return False
    buf[2] -= depth
    before_n = buf[3]
    before_e = buf[4]
    before_d = buf[5]
    if buf[5] > 0.0:
        buf[5] = 0.0
    qx = buf[7]
    qy = buf[8]
    r1 = buf[IO_ROTORS]
    r2 = buf[IO_ROTORS + 1]
    r3 = buf[IO_ROTORS + 2]
    r4 = buf[IO_ROTORS + 3]
    g = P_ROTOR_GAIN
    thrust_up = buf[P_KF] * (buf[g] * r1 * r1 + buf[g + 1] * r2 * r2 + buf[g + 2] * r3 * r3 + buf[g + 3] * r4 * r4) \
        * (1.0 - 2.0 * (qx * qx + qy * qy))
    if thrust_up < buf[P_MASS] * buf[P_G]:
        settle_on_ground(buf)
        on_ground = True
    else:
        on_ground = False
    buf[IO_CONTACT_DV] += buf[3] - before_n
    buf[IO_CONTACT_DV + 1] += buf[4] - before_e
    buf[IO_CONTACT_DV + 2] += buf[5] - before_d
    return on_ground


@_jit
def advance(buf, steps):
    """`steps` of `Plant.advance` (each `step`, then the ground when it is on) in one call; returns
    whether the vehicle is on the ground after the last (False when the ground is off)."""
    ground = buf[P_GROUND] != 0.0
    on_ground = False
    for _ in range(steps):
        step(buf)
        if ground:
            on_ground = ground_contact(buf)
    return on_ground


@_jit
def outputs(buf):
    """`Plant._outputs_reference` of the state in buf, as one tuple of OUTPUT_SIZE floats."""
    pn = buf[0]
    pe = buf[1]
    pd = buf[2]
    vn = buf[3]
    ve = buf[4]
    vd = buf[5]
    qw = buf[6]
    qx = buf[7]
    qy = buf[8]
    qz = buf[9]
    wx = buf[10]
    wy = buf[11]
    wz = buf[12]
    ax = buf[13]
    avx = buf[14]
    ay = buf[15]
    avy = buf[16]
    cxx = buf[P_COG + 1]
    cxy = buf[P_COG + 2]
    cyx = buf[P_COG + 4]
    cyy = buf[P_COG + 5]
    czx = buf[P_COG + 7]
    czy = buf[P_COG + 8]
    cx = _affine(buf, np.int64(P_COG), ax, ay)
    cy = _affine(buf, P_COG + 3, ax, ay)
    cz = _affine(buf, P_COG + 6, ax, ay)
    on, oe, od = _rotate_body_to_ned(qw, qx, qy, qz, cx, cy, cz)
    rn, re, rd = _rotate_body_to_ned(qw, qx, qy, qz,
                                     wy * cz - wz * cy + (cxx * avx + cxy * avy),
                                     wz * cx - wx * cz + (cyx * avx + cyy * avy),
                                     wx * cy - wy * cx + (czx * avx + czy * avy))
    roll, pitch, yaw = _euler_from_quat(qw, qx, qy, qz)
    r1 = buf[IO_ROTORS]
    r2 = buf[IO_ROTORS + 1]
    r3 = buf[IO_ROTORS + 2]
    r4 = buf[IO_ROTORS + 3]
    g = P_ROTOR_GAIN
    specific_force_z = -buf[P_KF] * (buf[g] * r1 * r1 + buf[g + 1] * r2 * r2 + buf[g + 2] * r3 * r3
                                     + buf[g + 3] * r4 * r4) * buf[P_INV_MASS]
    return (pn - on, pe - oe, pd - od, vn - rn, ve - re, vd - rd, qw, qx, qy, qz, wx, wy, wz,
            roll, pitch, yaw, specific_force_z, ax, avx, ay, avy, r1, r2, r3, r4,
            buf[IO_CONTACT_DV], buf[IO_CONTACT_DV + 1], buf[IO_CONTACT_DV + 2])


def make_buffer(kf, km, gravity, mass, inv_mass, servo_wn, servo_zeta, arm_rate_max, arm_stroke, step_s,
                motor_decay, moving_mass, arm_mass, group_mean, rotor_points, cog_coefficients,
                j_coefficients, ground_enabled):
    """The `buf` array of one plant (state and inputs zero), its constants derived exactly as the
    reference derives them (wn^2 and 2 zeta wn in the same order)."""
    buf = np.zeros(BUF_SIZE)
    buf[P_KF] = kf
    buf[P_KM] = km
    buf[P_G] = gravity
    buf[P_MASS] = mass
    buf[P_INV_MASS] = inv_mass
    buf[P_WN2] = servo_wn ** 2
    buf[P_TWO_ZETA_WN] = 2.0 * servo_zeta * servo_wn
    buf[P_VMAX] = arm_rate_max
    buf[P_STROKE] = arm_stroke
    buf[P_STEP_S] = step_s
    buf[P_DECAY_HALF], buf[P_DECAY_FULL] = motor_decay
    buf[P_MOVING_MASS] = 1.0 if moving_mass else 0.0
    buf[P_GROUND] = 1.0 if ground_enabled else 0.0
    buf[P_ROTOR_GAIN:P_ROTOR_GAIN + 4] = 1.0  # healthy rotors, no stuck servo
    buf[P_MXA], buf[P_MYA] = arm_mass
    buf[P_GX:P_GX + 3] = group_mean[0]
    buf[P_GY:P_GY + 3] = group_mean[1]
    for i, p in enumerate(rotor_points):
        buf[P_ROTOR + 2 * i] = p[0]
        buf[P_ROTOR + 2 * i + 1] = p[1]
    for i, c in enumerate(cog_coefficients):
        buf[P_COG + 3 * i:P_COG + 3 * i + 3] = c[:3]
    for i, c in enumerate(j_coefficients):
        buf[P_J + 6 * i:P_J + 6 * i + 6] = c[:6]
    return buf


_warm = False


def warm_up_calls() -> dict:
    """(entry points) -> a call that compiles them (or loads them from numba's cache): one unit
    for `firmware_sim.kernels`."""
    def compile_all():
        buf = np.zeros(BUF_SIZE)
        buf[IO_STATE + 6] = 1.0
        buf[P_INV_MASS] = 1.0
        buf[P_GROUND] = 1.0
        buf[P_J] = buf[P_J + 6] = buf[P_J + 12] = 1.0  # a unit tensor keeps the dummy step finite
        advance(buf, 1)
        outputs(buf)
    return {("advance", "outputs"): compile_all}


def warm_up() -> float:
    """Compile (or load from numba's cache) the two entry points a plant calls, `advance` and
    `outputs`, once per process; return the seconds it took (0.0 when already done or without numba)."""
    global _warm
    if _warm or not NUMBA_AVAILABLE:
        return 0.0
    import time
    start = time.perf_counter()
    for call in warm_up_calls().values():
        call()
    _warm = True
    return time.perf_counter() - start
