"""Optional numba backend of the EKF (`slidequad_fc.estimator`): `CompiledEstimator` and its kernels.

Why: at the firmware's rates (IMU and state 250 Hz, baro and mag 50 Hz, GPS 10 Hz) the filter is
many small steps, and in Python each costs microseconds of interpreter and numpy-call overhead
whatever it computes: the strapdown's tuple juggling, the history deque, numpy calls on 13 x 13
matrices, the messages' arithmetic. `CompiledEstimator` keeps the nominal state, the history of
past states and the covariance in preallocated arrays (two: numba's call overhead grows with each
array passed), and handles each message with one compiled call: `integrate` (strapdown, history, covariance prediction when due), `fuse_gps`, `fuse_baro`,
`fuse_heading` (past-state lookup, test ratios, gates, resets, Kalman update, injection). Each leaves the
published state (position, velocity, q, rate, Euler angles) ready in the buffer, so `state` on the
IMU tick, as the firmware asks for it, only reads it; `carry` serves other times. What stays in
Python is the message unpacking, the geodesy and atmosphere conversions, the alignment (once) and
the reset-timeout bookkeeping.

The reference is `Estimator` itself (backend "python"): each kernel follows its formulas in the
same order, except the matrix arithmetic (loops here, BLAS there: the sums run in another order),
so the backends agree to rounding, not to the last bit; tests/fc/test_estimator_backends.py replays
recorded flights through both.

The layouts below (the error state, F's sparsity) repeat `slidequad_fc.estimator`'s (a test pins
them equal): numba freezes globals into the compiled code and its cache only notices changes to
this file. Constants that are the reference's to change (gravity, the prediction period, the
history length, the process noise) are copied into the buffer instead.

numba is optional (extra "fast"): without it this module still imports, `NUMBA_AVAILABLE` is
False, and `Estimator` runs the reference.
"""

from __future__ import annotations

import math

import numpy as np

from slidequad_fc.atmosphere import altitude_from_pressure_m
from slidequad_fc.estimator import (HISTORY_US, MAX_EXTRAPOLATION_US, PREDICT_PERIOD_US, Estimator,
                                    EstimatorParams)
from slidequad_fc.frames import GRAVITY_MPS2
from slidequad_fc.geodesy import GeodeticPoint
from slidequad_fc.messages import SensorBaro, SensorGps, SensorImu, SensorMag, VehicleState

try:  # numba is an optional dependency (extras "fast" and "test")
    import numba as _numba
except ImportError:  # pragma: no cover - exercised only where numba is absent
    _numba = None

NUMBA_AVAILABLE = _numba is not None


def _jit(fn):
    if NUMBA_AVAILABLE:
        return _numba.njit(cache=True)(fn)
    return fn


# error-state layout and F's non-identity entries: as in slidequad_fc.estimator
ATT, VEL, POS, GYRO_BIAS, ACCEL_BIAS_Z = 0, 3, 6, 9, 12
N_STATES = 13
HEADING_STATES = np.array((ATT + 2, GYRO_BIAS + 2))
F_ROWS, F_COLS = np.array((
    *((ATT + i, GYRO_BIAS + j) for i in range(3) for j in range(3)),
    (VEL, ATT + 1), (VEL, ATT + 2), (VEL + 1, ATT), (VEL + 1, ATT + 2), (VEL + 2, ATT), (VEL + 2, ATT + 1),
    (VEL, ACCEL_BIAS_Z), (VEL + 1, ACCEL_BIAS_Z), (VEL + 2, ACCEL_BIAS_Z),
    (POS, VEL), (POS + 1, VEL + 1), (POS + 2, VEL + 2),
    (POS, ATT + 1), (POS, ATT + 2), (POS + 1, ATT), (POS + 1, ATT + 2), (POS + 2, ATT), (POS + 2, ATT + 1),
    (POS, ACCEL_BIAS_Z), (POS + 1, ACCEL_BIAS_Z), (POS + 2, ACCEL_BIAS_Z))).T.copy()

# the buffer `x` (float64). The nominal state: attitude q (body FRD -> NED), velocity and position
# NED, gyro bias, accelerometer z bias; the last bias-corrected rate and NED acceleration; what the
# next covariance prediction integrates (dt, sum dt^2, specific-force delta-v NED); the running sum
# of the position and velocity corrections; the previous IMU sample (gyro, accelerometer). Then the
# published state (`VehicleState`'s position, velocity, q, rate, roll, pitch, yaw) of the nominal
# state; the clock: the time of the nominal state, of the last prediction and of the previous IMU
# sample [us] and the valid rows [start, end) of the history (whole numbers, exact in a float64);
# the constants: gravity, the prediction period and history length [us]; the signed innovation
# test ratios of the last measurement of each component (the reference's ratio slots: GPS
# velocity N E D, position N E, altitude, baro, heading), which Python filters, and their
# innovations (Python moves a height sensor's bias by its innovation); the process noise
# per dt^2 and per dt of each error state; last the covariance P, row-major.
X_Q, X_VEL, X_POS, X_GYRO_BIAS, X_ACCEL_BIAS_Z = 0, 4, 7, 10, 13
X_RATE, X_ACCEL_NED, X_PENDING, X_CORR, X_PREV_GYRO, X_PREV_ACCEL = 14, 17, 20, 25, 31, 34
X_OUT = 37
N_OUT = 16
X_T_US, X_LAST_PREDICT_US, X_PREV_IMU_US, X_HISTORY_START, X_HISTORY_END = range(X_OUT + N_OUT, X_OUT + N_OUT + 5)
X_GRAVITY, X_PREDICT_PERIOD_US, X_HISTORY_US = X_HISTORY_END + 1, X_HISTORY_END + 2, X_HISTORY_END + 3
RATIO_GPS_VELOCITY, RATIO_GPS_HORIZONTAL, RATIO_GPS_VERTICAL, RATIO_BARO, RATIO_MAG = 0, 3, 5, 6, 7
N_RATIOS = 8
X_RATIO = X_HISTORY_US + 1
X_INNOV = X_RATIO + N_RATIOS
X_Q_PER_DT2 = X_INNOV + N_RATIOS
X_Q_PER_DT = X_Q_PER_DT2 + N_STATES
X_P = X_Q_PER_DT + N_STATES
N_X = X_P + N_STATES * N_STATES
# one history row per IMU sample: time [us], position and velocity NED, the correction sum then
H_T, H_POS, H_VEL, H_CORR = 0, 1, 4, 7
N_H = 13
HISTORY_ROWS = 1024  # initial capacity: 0.5 s up to 2 kHz IMU; grown if a faster IMU needs more

# `integrate` results
SAMPLE_IGNORED, SAMPLE_INTEGRATED, HISTORY_FULL = 0, 1, 2
# how a measurement group is taken: through its gate; through its gate, else reset (it has been
# rejected for longer than EKF_RESET_S); reset without a gate (the first fix); not at all, only its
# innovation measured (the first fix's altitude when the baro is the height reference)
GATE_ONLY, RESET_IF_REJECTED, RESET, MEASURE_ONLY = 0, 1, 2, 3
# `fuse_heading` results (`fuse_gps` and `fuse_baro` return a bit mask of the groups taken: bit g
# for group g fused or reset, and bit RESET_BIT + g too when it was reset)
RESET_BIT = 4
NO_PAST_STATE = -1
HEADING_NO_FIELD, HEADING_REJECTED, HEADING_FUSED, HEADING_RESET = -1, 0, 1, 2


# ----------------------------------------------------------------------------- matrix arithmetic
@_jit
def predict_covariance(P, rows, cols, f, q_diag, work):
    """P <- F P F' + diag(q_diag), then (P + P') / 2, in place (`work`: an n x n scratch array).

    F is the identity except F[rows[k], cols[k]] = f[k] (off the diagonal), so F P is P with f[k]
    times row cols[k] added to row rows[k] for each k, and (F P) F' the same on columns: about
    800 multiply-adds instead of two dense 13 x 13 products."""
    n = P.shape[0]
    for i in range(n):
        for j in range(n):
            work[i, j] = P[i, j]
    for k in range(rows.size):
        r, c = rows[k], cols[k]
        v = f[k]
        for j in range(n):
            work[r, j] += v * P[c, j]
    for i in range(n):
        for j in range(n):
            P[i, j] = work[i, j]
    for k in range(rows.size):
        r, c = rows[k], cols[k]
        v = f[k]
        for i in range(n):
            P[i, r] += v * work[i, c]
    for i in range(n):
        P[i, i] += q_diag[i]
        for j in range(i):
            mean = (P[i, j] + P[j, i]) * 0.5
            P[i, j] = mean
            P[j, i] = mean


@_jit
def update_direct(P, indices, innovations, variances, dx):
    """Kalman update, in place, for direct measurements of the states `indices` (measurement k is
    state indices[k] plus noise of variance variances[k]); writes the correction K innovations
    into `dx`.

    One measurement: the reference's scalar formula, K = P[:, i] / (P[i, i] + r). Several: with
    U = P H' (the measured columns of P), S = H P H' + R is symmetric positive definite, so the
    gain K = U S^-1 comes from its Cholesky factor; then P <- P - K U'."""
    n, m = P.shape[0], indices.size
    if m == 1:
        i = indices[0]
        column = P[:, i].copy()
        denominator = column[i] + variances[0]
        for a in range(n):
            gain = column[a] / denominator
            for b in range(n):
                P[a, b] -= gain * column[b]
            dx[a] = gain * innovations[0]
        return
    u = np.empty((n, m))
    for a in range(n):
        for k in range(m):
            u[a, k] = P[a, indices[k]]
    chol = np.zeros((m, m))  # S = L L'
    for k in range(m):
        for l in range(k + 1):
            s = u[indices[k], l]
            if k == l:
                s += variances[k]
            for j in range(l):
                s -= chol[k, j] * chol[l, j]
            chol[k, l] = math.sqrt(s) if k == l else s / chol[l, l]
    gain = np.empty((n, m))
    for a in range(n):  # row a of K solves S K[a]' = U[a]': forward, then back substitution
        for k in range(m):
            s = u[a, k]
            for j in range(k):
                s -= chol[k, j] * gain[a, j]
            gain[a, k] = s / chol[k, k]
        for k in range(m - 1, -1, -1):
            s = gain[a, k]
            for j in range(k + 1, m):
                s -= chol[j, k] * gain[a, j]
            gain[a, k] = s / chol[k, k]
    for a in range(n):
        for b in range(n):
            s = 0.0
            for k in range(m):
                s += gain[a, k] * u[b, k]
            P[a, b] -= s
        s = 0.0
        for k in range(m):
            s += gain[a, k] * innovations[k]
        dx[a] = s


@_jit
def project(P, h, ph):
    """ph <- P h; returns h' P h (the prior variance of the measurement h' x)."""
    n = P.shape[0]
    total = 0.0
    for a in range(n):
        s = 0.0
        for b in range(n):
            s += P[a, b] * h[b]
        ph[a] = s
        total += h[a] * s
    return total


@_jit
def update_restricted(P, ph, s, states, innovation, dx):
    """Joseph-form update for one measurement whose gain is restricted to `states`, in place:
    K = ph / s on those states and 0 elsewhere, P <- P - K ph' - ph K' + s K K' (valid for any
    gain), dx <- K innovation. `ph` = P h and `s` = h' P h + R from `project`."""
    n = P.shape[0]
    gain = np.zeros(n)
    for i in states:
        gain[i] = ph[i] / s
    for a in range(n):
        for b in range(n):
            P[a, b] = P[a, b] - gain[a] * ph[b] - ph[a] * gain[b] + s * (gain[a] * gain[b])
        dx[a] = gain[a] * innovation


# ----------------------------------------------------------------------------- the filter's steps
@_jit
def _covariance(x):
    """P: a view of the buffer."""
    return x[X_P:X_P + N_STATES * N_STATES].reshape((N_STATES, N_STATES))


@_jit
def _inject(x, dx):
    """`Estimator._inject`: the error-state correction into the nominal state, q <- Exp(d_theta) q."""
    ex, ey, ez = dx[ATT], dx[ATT + 1], dx[ATT + 2]
    qw, qx, qy, qz = x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3]
    angle = math.sqrt(ex * ex + ey * ey + ez * ez)
    if angle > 0.0:
        s = math.sin(0.5 * angle) / angle
        cw, cx, cy, cz = math.cos(0.5 * angle), ex * s, ey * s, ez * s
        qw, qx, qy, qz = (cw * qw - cx * qx - cy * qy - cz * qz, cw * qx + cx * qw + cy * qz - cz * qy,
                          cw * qy - cx * qz + cy * qw + cz * qx, cw * qz + cx * qy - cy * qx + cz * qw)
        k = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw * k, qx * k, qy * k, qz * k
    x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3] = qw, qx, qy, qz
    for k in range(3):
        x[X_VEL + k] += dx[VEL + k]
        x[X_POS + k] += dx[POS + k]
        x[X_GYRO_BIAS + k] += dx[GYRO_BIAS + k]
    x[X_ACCEL_BIAS_Z] += dx[ACCEL_BIAS_Z]
    for k in range(3):
        x[X_CORR + k] += dx[POS + k]
        x[X_CORR + 3 + k] += dx[VEL + k]


@_jit
def _reset_states(x, P, indices, innovations, variance):
    """`Estimator._reset_states`: the states moved to the measurement, their correlations forgotten."""
    dx = np.zeros(N_STATES)
    for k in range(indices.size):
        dx[indices[k]] = innovations[k]
    _inject(x, dx)
    n = P.shape[0]
    for i in indices:
        for j in range(n):
            P[i, j] = 0.0
            P[j, i] = 0.0
        P[i, i] = variance


@_jit
def _predict(x, P):
    """`Estimator._predict_covariance` over the pending interval, which it then clears."""
    dt, dt2 = x[X_PENDING], x[X_PENDING + 1]
    dvn, dve, dvd = x[X_PENDING + 2], x[X_PENDING + 3], x[X_PENDING + 4]
    for k in range(5):
        x[X_PENDING + k] = 0.0
    qw, qx, qy, qz = x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3]
    r00, r01, r02 = 1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy)
    r10, r11, r12 = 2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx)
    r20, r21, r22 = 2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)
    h = 0.5 * dt
    hh = -0.5 * dt * dt
    f = np.array((
        -r00 * dt, -r01 * dt, -r02 * dt, -r10 * dt, -r11 * dt, -r12 * dt, -r20 * dt, -r21 * dt, -r22 * dt,
        dvd, -dve, -dvd, dvn, dve, -dvn, -r02 * dt, -r12 * dt, -r22 * dt,
        dt, dt, dt, dvd * h, -dve * h, -dvd * h, dvn * h, dve * h, -dvn * h, r02 * hh, r12 * hh, r22 * hh))
    q_diag = np.empty(N_STATES)
    for i in range(N_STATES):
        q_diag[i] = x[X_Q_PER_DT2 + i] * dt2 + x[X_Q_PER_DT + i] * dt
    predict_covariance(P, F_ROWS, F_COLS, f, q_diag, np.empty((N_STATES, N_STATES)))


@_jit
def integrate(x, history, t_us, gx, gy, gz, ax, ay, az):
    """`Estimator.update_imu` once aligned: the strapdown over the interval since the previous
    sample, a history row, and the covariance prediction when due. Returns SAMPLE_IGNORED (a
    repeated or out-of-order sample), SAMPLE_INTEGRATED, or HISTORY_FULL (nothing done: the
    caller grows `history` and calls again)."""
    tp = x[X_PREV_IMU_US]
    if t_us <= tp:
        return SAMPLE_IGNORED
    # drop the rows older than the history keeps, and make room for this one
    start, end = int(x[X_HISTORY_START]), int(x[X_HISTORY_END])
    oldest_us = t_us - x[X_HISTORY_US]
    while start < end and history[start, H_T] < oldest_us:
        start += 1
    if end == history.shape[0]:
        if start == 0:
            return HISTORY_FULL
        for row in range(end - start):  # forward: the rows only move down
            for j in range(N_H):
                history[row, j] = history[start + row, j]
        start, end = 0, end - start
    x[X_HISTORY_START] = start

    pgx, pgy, pgz = x[X_PREV_GYRO], x[X_PREV_GYRO + 1], x[X_PREV_GYRO + 2]
    pax, pay, paz = x[X_PREV_ACCEL], x[X_PREV_ACCEL + 1], x[X_PREV_ACCEL + 2]
    x[X_PREV_GYRO], x[X_PREV_GYRO + 1], x[X_PREV_GYRO + 2] = gx, gy, gz
    x[X_PREV_ACCEL], x[X_PREV_ACCEL + 1], x[X_PREV_ACCEL + 2] = ax, ay, az
    x[X_PREV_IMU_US] = t_us
    dt = (t_us - tp) * 1e-6
    bgx, bgy, bgz, baz = x[X_GYRO_BIAS], x[X_GYRO_BIAS + 1], x[X_GYRO_BIAS + 2], x[X_ACCEL_BIAS_Z]
    x[X_RATE], x[X_RATE + 1], x[X_RATE + 2] = gx - bgx, gy - bgy, gz - bgz
    tx = (0.5 * (gx + pgx) - bgx) * dt
    ty = (0.5 * (gy + pgy) - bgy) * dt
    tz = (0.5 * (gz + pgz) - bgz) * dt
    dvx = 0.5 * (ax + pax) * dt
    dvy = 0.5 * (ay + pay) * dt
    dvz = (0.5 * (az + paz) - baz) * dt
    # the specific force rotated at the mid-interval attitude: dv + (d_theta / 2) x dv
    ux = dvx + 0.5 * (ty * dvz - tz * dvy)
    uy = dvy + 0.5 * (tz * dvx - tx * dvz)
    uz = dvz + 0.5 * (tx * dvy - ty * dvx)
    qw, qx, qy, qz = x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3]
    vn, ve, vd = x[X_VEL], x[X_VEL + 1], x[X_VEL + 2]
    pn, pe, pd = x[X_POS], x[X_POS + 1], x[X_POS + 2]
    cx = 2.0 * (qy * uz - qz * uy)
    cy = 2.0 * (qz * ux - qx * uz)
    cz = 2.0 * (qx * uy - qy * ux)
    dn = ux + qw * cx + (qy * cz - qz * cy)
    de = uy + qw * cy + (qz * cx - qx * cz)
    dd = uz + qw * cz + (qx * cy - qy * cx)
    gravity = x[X_GRAVITY]
    vn1, ve1, vd1 = vn + dn, ve + de, vd + dd + gravity * dt
    pn += 0.5 * (vn + vn1) * dt
    pe += 0.5 * (ve + ve1) * dt
    pd += 0.5 * (vd + vd1) * dt
    # q <- q * dq, dq = (1 - |d_theta|^2 / 8, d_theta / 2), renormalised
    hx, hy, hz = 0.5 * tx, 0.5 * ty, 0.5 * tz
    hw = 1.0 - 0.5 * (hx * hx + hy * hy + hz * hz)
    nw = qw * hw - qx * hx - qy * hy - qz * hz
    nx = qw * hx + qx * hw + qy * hz - qz * hy
    ny = qw * hy - qx * hz + qy * hw + qz * hx
    nz = qw * hz + qx * hy - qy * hx + qz * hw
    k = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3] = nw * k, nx * k, ny * k, nz * k
    x[X_VEL], x[X_VEL + 1], x[X_VEL + 2] = vn1, ve1, vd1
    x[X_POS], x[X_POS + 1], x[X_POS + 2] = pn, pe, pd
    inv_dt = 1.0 / dt
    x[X_ACCEL_NED], x[X_ACCEL_NED + 1], x[X_ACCEL_NED + 2] = dn * inv_dt, de * inv_dt, dd * inv_dt + gravity
    x[X_T_US] = t_us
    x[X_PENDING] += dt
    x[X_PENDING + 1] += dt * dt
    x[X_PENDING + 2] += dn
    x[X_PENDING + 3] += de
    x[X_PENDING + 4] += dd
    history[end, H_T] = t_us
    history[end, H_POS], history[end, H_POS + 1], history[end, H_POS + 2] = pn, pe, pd
    history[end, H_VEL], history[end, H_VEL + 1], history[end, H_VEL + 2] = vn1, ve1, vd1
    for k in range(6):
        history[end, H_CORR + k] = x[X_CORR + k]
    x[X_HISTORY_END] = end + 1
    if t_us - x[X_LAST_PREDICT_US] >= x[X_PREDICT_PERIOD_US]:
        x[X_LAST_PREDICT_US] = t_us
        _predict(x, _covariance(x))
    _publish(x)
    return SAMPLE_INTEGRATED


@_jit
def _past_state(x, history, t_us, past):
    """`Estimator._past_state` into `past` (pn, pe, pd, vn, ve, vd); False before the history."""
    start, end = int(x[X_HISTORY_START]), int(x[X_HISTORY_END])
    if start == end or t_us < history[start, H_T]:
        return False
    last = end - 1
    if t_us >= history[last, H_T]:
        for k in range(6):
            past[k] = history[last, H_POS + k] + x[X_CORR + k] - history[last, H_CORR + k]
        return True
    lo, hi = start, last  # bisect_right: the first row later than t_us, in (start, last]
    while lo < hi:
        mid = (lo + hi) // 2
        if t_us < history[mid, H_T]:
            hi = mid
        else:
            lo = mid + 1
    a, b = lo - 1, lo
    w = (t_us - history[a, H_T]) / (history[b, H_T] - history[a, H_T])
    for k in range(6):
        ca, cb = history[a, H_CORR + k], history[b, H_CORR + k]
        past[k] = (history[a, H_POS + k] + w * (history[b, H_POS + k] - history[a, H_POS + k])
                   + x[X_CORR + k] - (ca + w * (cb - ca)))
    return True


@_jit
def _fuse_groups(x, P, indices, innovations, variances, gates, bounds, modes, slot):
    """`Estimator._fuse_groups`: group g is the measurements bounds[g]:bounds[g + 1] (one variance
    and gate per group) and modes[g] says how it is taken; measurement k's signed test ratio and
    innovation go to ratio slot `slot` + k (an int64, not a literal: one compilation for every
    caller). Returns the bit mask of the groups fused or reset."""
    chosen = np.empty(indices.size, np.int64)
    m = 0
    taken = 0
    for g in range(bounds.size - 1):
        lo, hi = bounds[g], bounds[g + 1]
        limit = gates[lo] * gates[lo]
        for k in range(lo, hi):
            v, i = innovations[k], indices[k]
            ratio = v * v / (limit * (P[i, i] + variances[k]))
            x[X_RATIO + slot + k] = ratio if v >= 0.0 else -ratio
            x[X_INNOV + slot + k] = v
        accepted = modes[g] == GATE_ONLY or modes[g] == RESET_IF_REJECTED
        if accepted:
            for k in range(lo, hi):
                v, i = innovations[k], indices[k]
                if not v * v <= limit * (P[i, i] + variances[k]):
                    accepted = False
                    break
        if accepted:
            for k in range(lo, hi):
                chosen[m] = k
                m += 1
            taken |= 1 << g
        elif modes[g] == RESET_IF_REJECTED or modes[g] == RESET:
            _reset_states(x, P, indices[lo:hi], innovations[lo:hi], variances[lo])
            taken |= 1 << g | 1 << (RESET_BIT + g)
    if m == indices.size:  # every group accepted
        dx = np.empty(N_STATES)
        update_direct(P, indices, innovations, variances, dx)
        _inject(x, dx)
    elif m:
        dx = np.empty(N_STATES)
        taken_indices, taken_innovations, taken_variances = np.empty(m, np.int64), np.empty(m), np.empty(m)
        for j in range(m):  # element by element: numba compiles fancy indexing for seconds
            k = chosen[j]
            taken_indices[j], taken_innovations[j], taken_variances[j] = indices[k], innovations[k], variances[k]
        update_direct(P, taken_indices, taken_innovations, taken_variances, dx)
        _inject(x, dx)
    if taken:
        _publish(x)
    return taken


@_jit
def fuse_gps(x, history, t_us, pn, pe, pd, vn, ve, vd, var_h, var_v, var_vel, gate_position,
             gate_velocity, mode_velocity, mode_horizontal, mode_vertical):
    """`Estimator.fuse_gps` from the fix's NED position (the down one less the GPS height bias) and
    velocity: the groups velocity (bit 0), horizontal position (bit 1) and altitude (bit 2) against
    the state at `t_us`; returns the bit mask of the groups fused or reset, or NO_PAST_STATE."""
    past = np.empty(6)
    if not _past_state(x, history, t_us, past):
        return NO_PAST_STATE
    indices = np.array((VEL, VEL + 1, VEL + 2, POS, POS + 1, POS + 2))
    innovations = np.array((vn - past[3], ve - past[4], vd - past[5], pn - past[0], pe - past[1], pd - past[2]))
    variances = np.array((var_vel, var_vel, var_vel, var_h, var_h, var_v))
    gates = np.array((gate_velocity, gate_velocity, gate_velocity, gate_position, gate_position, gate_position))
    return _fuse_groups(x, _covariance(x), indices, innovations, variances, gates, np.array((0, 3, 5, 6)),
                        np.array((mode_velocity, mode_horizontal, mode_vertical)), np.int64(RATIO_GPS_VELOCITY))


@_jit
def fuse_baro(x, history, t_us, down_m, variance, gate, mode):
    """`Estimator.fuse_baro` from the baro's down position (less its bias): bit 0 if fused or reset
    (and bit RESET_BIT if reset), 0 if rejected, NO_PAST_STATE."""
    past = np.empty(6)
    if not _past_state(x, history, t_us, past):
        return NO_PAST_STATE
    return _fuse_groups(x, _covariance(x), np.array((POS + 2,)), np.array((down_m - past[2],)),
                        np.array((variance,)), np.array((gate,)), np.array((0, 1)), np.array((mode,)), np.int64(RATIO_BARO))


@_jit
def fuse_heading(x, mx, my, mz, declination_rad, noise_gauss, gate, mode):
    """`Estimator.fuse_mag` once aligned: the magnetic heading, gain restricted to the heading
    states. Returns HEADING_NO_FIELD, HEADING_REJECTED, HEADING_FUSED or HEADING_RESET."""
    qw, qx, qy, qz = x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3]
    tx = 2.0 * (qy * mz - qz * my)  # the field rotated into NED (frames.rotate_body_to_ned)
    ty = 2.0 * (qz * mx - qx * mz)
    tz = 2.0 * (qx * my - qy * mx)
    bn = mx + qw * tx + (qy * tz - qz * ty)
    be = my + qw * ty + (qz * tx - qx * tz)
    bd = mz + qw * tz + (qx * ty - qy * tx)
    horizontal = math.hypot(bn, be)
    if horizontal <= 0.0:
        return HEADING_NO_FIELD
    innovation = (declination_rad - math.atan2(be, bn) + math.pi) % (2.0 * math.pi) - math.pi
    var = (noise_gauss / horizontal) ** 2
    tan_incl = bd / horizontal
    h = np.zeros(N_STATES)
    h[ATT] = -tan_incl * math.cos(declination_rad)
    h[ATT + 1] = -tan_incl * math.sin(declination_rad)
    h[ATT + 2] = 1.0
    P = _covariance(x)
    ph = np.empty(N_STATES)
    s = project(P, h, ph) + var
    ratio = innovation * innovation / (gate * gate * s)
    x[X_RATIO + RATIO_MAG] = ratio if innovation >= 0.0 else -ratio
    if innovation * innovation > gate ** 2 * s:
        if mode == GATE_ONLY:
            return HEADING_REJECTED
        _reset_states(x, P, np.array((ATT + 2,)), np.array((innovation,)), var)
        _publish(x)
        return HEADING_RESET
    dx = np.empty(N_STATES)
    update_restricted(P, ph, s, HEADING_STATES, innovation, dx)
    _inject(x, dx)
    _publish(x)
    return HEADING_FUSED


@_jit
def _euler(qw, qx, qy, qz, out):
    """frames.euler_from_quat into out[0:3]."""
    out[0] = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    sin_pitch = 2.0 * (qw * qy - qz * qx)
    out[1] = math.asin(1.0 if sin_pitch > 1.0 else -1.0 if sin_pitch < -1.0 else sin_pitch)
    out[2] = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


@_jit
def _publish(x):
    """The published state of the nominal state (`Estimator.state` at its own time)."""
    o = X_OUT
    for k in range(3):  # element by element: a slice assignment takes numba seconds to compile
        x[o + k] = x[X_POS + k]
        x[o + 3 + k] = x[X_VEL + k]
        x[o + 10 + k] = x[X_RATE + k]
    for k in range(4):
        x[o + 6 + k] = x[X_Q + k]
    _euler(x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3], x[o + 13:o + 16])


@_jit
def publish(x):
    """`_publish` for Python (after the alignment)."""
    _publish(x)


@_jit
def carry(x, t_us, out):
    """`Estimator.state` at another time than the nominal state's, into `out` (laid out as the
    published state): carried from the last IMU sample at the last rate and acceleration, by at
    most MAX_EXTRAPOLATION_US either way."""
    qw, qx, qy, qz = x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3]
    vn, ve, vd = x[X_VEL], x[X_VEL + 1], x[X_VEL + 2]
    pn, pe, pd = x[X_POS], x[X_POS + 1], x[X_POS + 2]
    wx, wy, wz = x[X_RATE], x[X_RATE + 1], x[X_RATE + 2]
    gap_us = t_us - x[X_T_US]
    gap_us = gap_us if gap_us < MAX_EXTRAPOLATION_US else float(MAX_EXTRAPOLATION_US)
    dt = (gap_us if gap_us > -MAX_EXTRAPOLATION_US else -float(MAX_EXTRAPOLATION_US)) * 1e-6
    if dt:
        an, ae, ad = x[X_ACCEL_NED], x[X_ACCEL_NED + 1], x[X_ACCEL_NED + 2]
        pn += (vn + 0.5 * an * dt) * dt
        pe += (ve + 0.5 * ae * dt) * dt
        pd += (vd + 0.5 * ad * dt) * dt
        vn, ve, vd = vn + an * dt, ve + ae * dt, vd + ad * dt
        hx, hy, hz = 0.5 * wx * dt, 0.5 * wy * dt, 0.5 * wz * dt
        qw, qx, qy, qz = (qw - qx * hx - qy * hy - qz * hz, qx + qw * hx + qy * hz - qz * hy,
                          qy + qw * hy - qx * hz + qz * hx, qz + qw * hz + qx * hy - qy * hx)
        k = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw * k, qx * k, qy * k, qz * k
    out[0], out[1], out[2], out[3], out[4], out[5] = pn, pe, pd, vn, ve, vd
    out[6], out[7], out[8], out[9], out[10], out[11], out[12] = qw, qx, qy, qz, wx, wy, wz
    _euler(qw, qx, qy, qz, out[13:16])


KERNELS = (integrate, fuse_gps, fuse_baro, fuse_heading, publish, carry)  # what `CompiledEstimator` calls


# ----------------------------------------------------------------------------- the estimator on them
GPS_GROUPS = ("gps_velocity", "gps_horizontal", "gps_vertical")  # bits 0, 1, 2 of `fuse_gps`


class CompiledEstimator(Estimator):
    """`Estimator` with its nominal state, history and covariance in arrays, each message handled
    by one kernel call. `Estimator(..., backend="numba")` (or "auto" with numba) builds this.

    Before alignment it is the reference (`Estimator.update_imu` and `fuse_mag` align it); the
    reference's own nominal-state attributes are then left unused. The gates' reset timeouts, the
    test ratios' filter (on the raw ratios the kernels leave in the buffer) and `status` stay the
    reference's."""

    def __init__(self, params: EstimatorParams | dict[str, float], origin: GeodeticPoint,
                 initial_attitude: tuple[float, float, float, float] | None = None,
                 initial_attitude_sd_rad: float | None = None, backend: str = "numba"):
        super().__init__(params, origin, initial_attitude, initial_attitude_sd_rad, backend)
        warm_up()
        self._x = x = np.zeros(N_X)
        x[X_Q] = 1.0
        x[X_GRAVITY], x[X_PREDICT_PERIOD_US], x[X_HISTORY_US] = GRAVITY_MPS2, PREDICT_PERIOD_US, HISTORY_US
        x[X_Q_PER_DT2:X_Q_PER_DT2 + N_STATES] = self._q_per_dt2
        x[X_Q_PER_DT:X_Q_PER_DT + N_STATES] = self._q_per_dt
        publish(x)
        self._published = x[X_OUT:X_OUT + N_OUT]  # views: `state` reads the one, the reference P the other
        self._P = x[X_P:].reshape(N_STATES, N_STATES)
        # zeroed, not np.empty: rows not yet written hold nothing, so two runs of a seed are equal in memory too
        self._carried = np.zeros(N_OUT)
        self._history = np.zeros((HISTORY_ROWS, N_H))

    @property
    def backend(self) -> str:
        return "numba"

    def update_imu(self, imu: SensorImu) -> None:
        if not self._aligned:
            super().update_imu(imu)
            return
        t = imu.timestamp_us
        gx, gy, gz = imu.gyro_frd_radps
        ax, ay, az = imu.accel_frd_mps2
        done = integrate(self._x, self._history, t, gx, gy, gz, ax, ay, az)
        if done == SAMPLE_INTEGRATED:
            self._t_us = t  # the time of the published state
        elif done == HISTORY_FULL:
            self._grow_history()
            self.update_imu(imu)

    def _grow_history(self) -> None:
        """Twice the rows: the IMU samples faster than HISTORY_ROWS per HISTORY_US."""
        history = np.zeros((2 * self._history.shape[0], N_H))
        start, end = int(self._x[X_HISTORY_START]), int(self._x[X_HISTORY_END])
        history[:end - start] = self._history[start:end]
        self._x[X_HISTORY_START], self._x[X_HISTORY_END] = 0, end - start
        self._history = history

    def _align(self, q, attitude_sd_rad: float, t_us: int) -> None:
        P = self._P
        super()._align(q, attitude_sd_rad, t_us)  # the covariance (a new array), the flags and times
        P[:, :] = self._P
        self._P = P
        x = self._x
        t_prev, *sample = self._prev_imu  # the sample the strapdown starts from
        x[X_Q:X_Q + 4] = q
        x[X_PREV_GYRO:X_PREV_GYRO + 6] = sample
        x[X_T_US] = x[X_LAST_PREDICT_US] = t_us
        x[X_PREV_IMU_US] = t_prev
        publish(x)

    def fuse_gps(self, gps: SensorGps) -> None:
        if not self._aligned or gps.fix_type < 3:
            return
        t = gps.timestamp_us
        p = self.params
        started = self._gps_started
        height_failing = reset_height = False
        if started:
            modes = [RESET_IF_REJECTED if self._rejected_too_long(name, t) else GATE_ONLY for name in GPS_GROUPS]
            height_failing = modes[2] == RESET_IF_REJECTED
            reset_height = height_failing and self._height_reset_due("gps_vertical", t)
            modes[2] = RESET_IF_REJECTED if reset_height else GATE_ONLY
        else:  # the first fix sets position and velocity, and the height if it is the reference
            modes = (RESET, RESET, RESET if self._height_ref == "gps_vertical" else MEASURE_ONLY)
        bias = self._height_bias["gps_vertical"]
        reading_var = max(p.gps_vertical_noise_m, gps.epv_m) ** 2
        pn, pe, pd = self._projection.to_ned(gps.lat_deg, gps.lon_deg, gps.alt_amsl_m)
        taken = fuse_gps(self._x, self._history, t, pn, pe, pd - bias.value, *gps.velocity_ned_mps,
                         max(p.gps_horizontal_noise_m, gps.eph_m) ** 2, reading_var + bias.variance,
                         p.gps_velocity_noise_mps ** 2, p.gps_position_gate, p.gps_velocity_gate, *modes)
        if taken == NO_PAST_STATE:
            return
        if started:
            self._note_ratios(t, RATIO_GPS_VELOCITY, self._x[X_RATIO:X_RATIO + RATIO_BARO].tolist())
        self._gps_started = True
        for bit, name in enumerate(GPS_GROUPS):
            if taken >> bit & 1:
                self._accepted_us[name] = t
        innovation = float(self._x[X_INNOV + RATIO_GPS_VERTICAL])
        if height_failing and (not taken & 4 or taken >> (RESET_BIT + 2) & 1):
            self._height_sensor_failed("gps_vertical", innovation, reset_height)
            self._accepted_us["gps_vertical"] = t
        elif modes[2] == MEASURE_ONLY:  # not the reference: it starts relative to the height (PX4)
            bias.shift(innovation)
            self._accepted_us["gps_vertical"] = t
        elif started:
            self._learn_height_bias("gps_vertical", t, innovation, reading_var)

    def fuse_baro(self, baro: SensorBaro) -> None:
        if not self._aligned:
            return
        t = baro.timestamp_us
        p = self.params
        bias = self._height_bias["baro"]
        down_m = self.origin.alt_m - altitude_from_pressure_m(baro.pressure_pa) - bias.value
        failing = self._rejected_too_long("baro", t)
        reset = failing and self._height_reset_due("baro", t)
        mode = RESET_IF_REJECTED if reset else GATE_ONLY
        taken = fuse_baro(self._x, self._history, t, down_m, p.baro_noise_m ** 2 + bias.variance, p.baro_gate, mode)
        if taken == NO_PAST_STATE:
            return
        self._note_ratios(t, RATIO_BARO, (float(self._x[X_RATIO + RATIO_BARO]),))
        if taken & 1:
            self._accepted_us["baro"] = t
        innovation = float(self._x[X_INNOV + RATIO_BARO])
        if failing and (not taken & 1 or taken >> RESET_BIT & 1):
            self._height_sensor_failed("baro", innovation, reset)
            self._accepted_us["baro"] = t
        else:
            self._learn_height_bias("baro", t, innovation, p.baro_noise_m ** 2)

    def set_params(self, values: dict[str, float]) -> None:
        super().set_params(values)
        self._x[X_Q_PER_DT2:X_Q_PER_DT2 + N_STATES] = self._q_per_dt2
        self._x[X_Q_PER_DT:X_Q_PER_DT + N_STATES] = self._q_per_dt

    def fuse_mag(self, mag: SensorMag) -> None:
        if not self._aligned:
            super().fuse_mag(mag)
            return
        t = mag.timestamp_us
        p = self.params
        mode = RESET_IF_REJECTED if self._rejected_too_long("mag", t) else GATE_ONLY
        taken = fuse_heading(self._x, *mag.field_frd_gauss, p.mag_declination_rad, p.mag_noise_gauss, p.mag_gate,
                             mode)
        if taken == HEADING_NO_FIELD:
            return
        self._note_ratios(t, RATIO_MAG, (float(self._x[X_RATIO + RATIO_MAG]),))
        if taken > HEADING_REJECTED:
            self._accepted_us["mag"] = t

    def state(self, timestamp_us: int) -> VehicleState:
        if timestamp_us == self._t_us or not self._aligned:
            published = self._published
        else:
            published = self._carried
            carry(self._x, timestamp_us, published)
        pn, pe, pd, vn, ve, vd, qw, qx, qy, qz, wx, wy, wz, roll, pitch, yaw = published.tolist()
        return VehicleState(timestamp_us, (pn, pe, pd), (vn, ve, vd), (qw, qx, qy, qz), (wx, wy, wz),
                            roll, pitch, yaw)

    def bias_estimates(self) -> tuple[tuple[float, float, float], float]:
        bx, by, bz, baz = self._x[X_GYRO_BIAS:X_GYRO_BIAS + 4].tolist()
        return (bx, by, bz), baz


_warm = False


def warm_up_calls() -> dict:
    """(entry points) -> a call that compiles them (or loads them from numba's cache) with the
    argument types `CompiledEstimator` passes: the units `firmware_sim.kernels` may compile in
    processes of their own, grouped by the helpers they share, the longest first."""
    x, history = np.zeros(N_X), np.zeros((4, N_H))
    x[X_Q], x[X_PREDICT_PERIOD_US], x[X_HISTORY_US] = 1.0, 1.0, 1e6
    x[X_P:X_P + N_STATES * N_STATES:N_STATES + 1] = 1.0

    def fuse():
        fuse_gps(x, history, 1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 5.0, 5.0, GATE_ONLY, RESET, RESET)
        fuse_baro(x, history, 1, 0.0, 1.0, 5.0, GATE_ONLY)
        fuse_heading(x, 1.0, 0.0, 0.0, 0.0, 1.0, 5.0, GATE_ONLY)

    def propagate():
        for t_us in (1, 2):
            integrate(x, history, t_us, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        publish(x)
        carry(x, 3, np.empty(N_OUT))
    return {("fuse_gps", "fuse_baro", "fuse_heading"): fuse, ("integrate", "publish", "carry"): propagate}


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel once per process, so that none compiles
    inside the control loop."""
    global _warm
    if _warm or not NUMBA_AVAILABLE:
        return
    for call in warm_up_calls().values():
        call()
    _warm = True
