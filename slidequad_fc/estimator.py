"""The state estimator: an error-state (multiplicative) EKF aided by GPS, baro and magnetometer.

Why this design. The plant has no aerodynamic drag, so in flight the accelerometer reads only
thrust / m along -z body, whatever the tilt: a complementary filter that levels on the accelerometer
would call any steadily tilted, accelerating vehicle level. Tilt is observable only through the
navigation solution: a tilt error of d rad makes the rotated specific force (about g) leak g * d
into the horizontal acceleration, which GPS velocity and position see within a fraction of a second.
That is what PX4 EKF2 and ArduPilot EKF do, and this filter follows them:

- nominal state, propagated at the IMU rate by scalar strapdown (trapezoidal rate and specific
  force over each sample interval, specific force rotated at the mid-interval attitude):
  q (body FRD -> NED), velocity and position of the body reference point O (NED), gyro bias
  (FRD), accelerometer z bias;
- error state (13): attitude error as a rotation vector in NED (q_true = Exp(d_theta) * q_est,
  so its z component is the heading error and its x, y components are the tilt), velocity,
  position, gyro bias, accelerometer z bias. Only the z accelerometer bias is estimated, as in
  ArduPilot EKF2: without yaw manoeuvres the horizontal biases are indistinguishable from tilt
  (a bias b reads like a tilt of b / g), so their states would be unobservable and the covariance
  badly conditioned; their effect remains as a tilt error of about b / g;
- covariance prediction once 10 ms of IMU samples have accumulated (every third 4 ms sample, about
  83 Hz), over the accumulated interval (13 x 13);
- fusions as Kalman updates with innovation gates: GPS position and velocity, baro height, and
  the magnetometer as a heading: the declination of the body field rotated into NED by the
  estimate. Its model includes how a tilt error moves that heading (tan(inclination) times the
  tilt about magnetic north: 2x for the simulated 63 deg field), but its gain is restricted to
  yaw and the z gyro bias (Joseph-form update, valid for any gain), so a disturbed magnetometer
  turns the heading and never roll or pitch; tilt comes from GPS alone.

GPS latency. A fix is stamped with the time it was true (about 100 ms before it arrives). It is
compared with the nominal state at that time, kept in a 0.5 s ring buffer of past states (one
entry per IMU sample, interpolated), and the correction is applied to the current state with the
current covariance: the "stored states" method of ArduPilot's first EKF. Past entries stay
consistent with later corrections through a running sum of the position and velocity corrections.
The approximation is that the error does not change over the latency; ignoring the latency instead
costs a velocity error of acceleration x lag and a position error of speed x lag.

Innovation test ratios (what ESTIMATOR_STATUS reports, as PX4 EKF2 does): each measured component's
innovation^2 / (gate^2 * innovation variance), so 1 is the gate's edge, kept signed (the innovation's
sign) and low-passed with a 0.5 s time constant; `status` reports per group the square root of the
largest filtered magnitude among the components measured within FUSION_TIMEOUT_US (NaN when none
was), the raw ratios of the last fix for the GPS glitch flag, and the position's 1-sigma accuracy.

Robustness: a measurement group rejected by its gate for longer than EKF_RESET_S resets its states
to the measurement (position, velocity, height, or yaw), as PX4 does after a GPS glitch that lasts.

Tuning, PX4's way: the measurement noises are the sensors' (the estimate stays as precise as they
allow), but the process noise is above them (gyro noise, and bias random walks several times the
simulated sensor's), and the GPS velocity gate is as wide in m/s as PX4's (EKF2_GPS_V_GATE 5 SD of
its 0.3 m/s: here 30 SD of 0.05 m/s). So a bias that appears in flight (an injected WRONG or DRIFT:
0.1 rad/s, 0.5 m/s^2) is learned by the bias states while its innovations grow, instead of being
gated out within seconds, after which the tilt or the height runs away uncorrected.

Height reference (EKF2_HGT_REF, PX4's height fusion control): both height sensors, the baro and the
GPS altitude, are fused into the down position, each less its bias (`slidequad_fc.height_bias`).
The reference's bias stays as it is (zero from the start); the other's learns the offset its
innovations show, and a sensor that is not the reference starts with the offset it shows (the
first fix, with the baro as reference). A height sensor rejected for EKF_RESET_S while the other
one is still fused does not reset the height: it is re-biased by its innovation, and if it was
the reference the other one becomes it (PX4 stops it and falls back). Only when neither has been
fused that long is the height reset, to the one that asks, which becomes the reference. A
reference that has not been fused for FUSION_TIMEOUT_US (no data) also hands the reference to the
other sensor. EKF2_HGT_REF applies live (`set_params`): its sensor becomes the reference, with the
bias it has, so the height does not jump. With EKF2_HGT_REF 1 (PX4's default) a flight on healthy
sensors is, to the last bit, the flight before there was a height reference: both biases stay
exactly zero until a sensor shows an offset or is rejected for EKF_RESET_S.

Alignment: from the mean accelerometer reading (gravity: on the ground, or in steady hover) and
the first magnetometer sample, or from an attitude given to the constructor.

This module is the reference implementation (backend "python": plain floats, a deque, numpy);
`slidequad_fc.estimator_kernel` runs the same filter compiled when numba is installed (see
`Estimator`).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections import deque
from dataclasses import dataclass
from operator import itemgetter

import numpy as np

from slidequad_fc.atmosphere import altitude_from_pressure_m
from slidequad_fc.backends import load_kernel
from slidequad_fc.frames import GRAVITY_MPS2, euler_from_quat, quat_from_euler, rotate_body_to_ned, wrap_pi
from slidequad_fc.geodesy import GeodeticPoint, LocalProjection
from slidequad_fc.height_bias import HeightBias
from slidequad_fc.messages import EstimatorStatus, SensorBaro, SensorGps, SensorImu, SensorMag, VehicleState
from slidequad_fc.params import ParamDef, ParamKind

PARAMS = (
    ParamDef("EKF_GYR_NOISE", 0.015, 1e-5, 1.0, "rad/s", "Gyro white noise, 1-sigma per IMU sample"),
    ParamDef("EKF_ACC_NOISE", 0.1, 1e-4, 10.0, "m/s^2", "Accelerometer white noise, 1-sigma per IMU sample"),
    ParamDef("EKF_GB_RW", 3e-4, 0.0, 0.1, "rad/s/sqrt(s)", "Gyro bias random walk"),
    ParamDef("EKF_AB_RW", 3e-3, 0.0, 1.0, "m/s^2/sqrt(s)", "Accelerometer z bias random walk"),
    # the covariance the filter starts from, when it aligns after boot: read then only
    ParamDef("EKF_GB_INIT", 0.01, 1e-5, 1.0, "rad/s", "Initial gyro bias uncertainty, 1-sigma",
             reboot_required=True),
    ParamDef("EKF_AB_INIT", 0.02, 1e-5, 2.0, "m/s^2", "Initial accelerometer z bias uncertainty, 1-sigma",
             reboot_required=True),
    ParamDef("EKF_ATT_INIT", 0.05, 1e-4, 3.0, "rad", "Attitude uncertainty after alignment, 1-sigma",
             reboot_required=True),
    ParamDef("EKF_GPS_XY_NOISE", 0.3, 0.01, 100.0, "m", "GPS horizontal position noise (floor of eph)"),
    ParamDef("EKF_GPS_Z_NOISE", 0.5, 0.01, 100.0, "m", "GPS altitude noise (floor of epv)"),
    ParamDef("EKF_GPS_V_NOISE", 0.05, 0.001, 10.0, "m/s", "GPS velocity noise, 1-sigma per axis"),
    ParamDef("EKF_BARO_NOISE", 0.1, 0.001, 10.0, "m", "Baro height noise, 1-sigma"),
    ParamDef("EKF_MAG_NOISE", 0.003, 1e-5, 1.0, "gauss", "Magnetometer noise, 1-sigma per axis"),
    ParamDef("EKF_MAG_DECL", 0.0, -math.pi, math.pi, "rad", "Magnetic declination (east positive)"),
    ParamDef("EKF_GPS_P_GATE", 5.0, 1.0, 100.0, "SD", "GPS position innovation gate"),
    ParamDef("EKF_GPS_V_GATE", 30.0, 1.0, 100.0, "SD", "GPS velocity innovation gate"),
    ParamDef("EKF_BARO_GATE", 5.0, 1.0, 100.0, "SD", "Baro height innovation gate"),
    ParamDef("EKF_MAG_GATE", 5.0, 1.0, 100.0, "SD", "Magnetometer heading innovation gate"),
    ParamDef("EKF_RESET_S", 5.0, 0.5, 60.0, "s", "Reset states to a sensor rejected this long"),
    ParamDef("EKF2_HGT_REF", 1, 0, 3, "",
             "Height reference: 0 baro, 1 GPS, 2 range finder, 3 vision (2 and 3: none on this vehicle, "
             "the baro is used, PX4's fallback order); the other height sensor is fused relative to it "
             "through a bias. Default 1, PX4's: while the sensors agree the height is what it was without "
             "a reference (both biases stay zero)",
             kind=ParamKind.INT32),
)

# error-state layout
ATT, VEL, POS, GYRO_BIAS, ACCEL_BIAS_Z = 0, 3, 6, 9, 12
N_STATES = 13
HEADING_STATES = [ATT + 2, GYRO_BIAS + 2]  # all the magnetometer may correct
# (row, column) of F's non-identity entries, in the order `_predict_covariance` writes them
_F_ROWS, _F_COLS = np.array((
    *((ATT + i, GYRO_BIAS + j) for i in range(3) for j in range(3)),
    (VEL, ATT + 1), (VEL, ATT + 2), (VEL + 1, ATT), (VEL + 1, ATT + 2), (VEL + 2, ATT), (VEL + 2, ATT + 1),
    (VEL, ACCEL_BIAS_Z), (VEL + 1, ACCEL_BIAS_Z), (VEL + 2, ACCEL_BIAS_Z),
    (POS, VEL), (POS + 1, VEL + 1), (POS + 2, VEL + 2),
    (POS, ATT + 1), (POS, ATT + 2), (POS + 1, ATT), (POS + 1, ATT + 2), (POS + 2, ATT), (POS + 2, ATT + 1),
    (POS, ACCEL_BIAS_Z), (POS + 1, ACCEL_BIAS_Z), (POS + 2, ACCEL_BIAS_Z))).T.copy()
_F_INDEX = _F_ROWS * N_STATES + _F_COLS  # flat (row-major) indices of the same entries

PREDICT_PERIOD_US = 10_000    # least IMU interval between covariance predictions; the strapdown runs every sample
HISTORY_US = 500_000          # past states kept for delayed measurements (covers the largest GPS lag)
ALIGN_MIN_SAMPLES = 10        # accelerometer samples averaged before levelling
FUSION_TIMEOUT_US = 1_000_000  # a sensor counts as fused if accepted this recently
ATTITUDE_VALID_SD_RAD = 0.1
INITIAL_VELOCITY_SD_MPS = 0.5  # until the first GPS fix sets velocity and position
INITIAL_POSITION_SD_M = 10.0
POSITION_PROCESS_NOISE_M2 = 1e-9  # keeps the position block well conditioned between fixes
# `state` carries the estimate from the last IMU sample to the time asked for by at most this: a
# sample period (250 Hz), the gap between an IMU sample and the tick that reads it. A longer gap
# means the sample is held (no newer one exists: in free-running real time, a plant that has
# fallen behind the firmware's clock), and carrying it on at the last rate and acceleration is a
# guess that grows as the gap squared: with the plant 29 s behind after a slow boot it put the
# published estimate 10-80 m away, where the commander took its home.
MAX_EXTRAPOLATION_US = 4_000
# innovation test ratio slots: the GPS components in the order a fix is fused (velocity N, E, D,
# position N, E, altitude), then the baro height and the magnetic heading
RATIO_GPS_VELOCITY, RATIO_GPS_HORIZONTAL, RATIO_GPS_VERTICAL, RATIO_BARO, RATIO_MAG = 0, 3, 5, 6, 7
N_RATIOS = 8
RATIO_TAU_S = 0.5  # PX4's low-pass of the test ratios
HEIGHT_SENSORS = ("baro", "gps_vertical")  # the measurement groups that measure the height
HGT_REF_GPS = 1  # EKF2_HGT_REF's GNSS; every other value makes the baro the reference here


@dataclass(frozen=True)
class EstimatorParams:
    """The EKF_ parameters as plain floats."""

    gyro_noise_radps: float
    accel_noise_mps2: float
    gyro_bias_rw: float
    accel_bias_rw: float
    gyro_bias_init_radps: float
    accel_bias_init_mps2: float
    attitude_init_rad: float
    gps_horizontal_noise_m: float
    gps_vertical_noise_m: float
    gps_velocity_noise_mps: float
    baro_noise_m: float
    mag_noise_gauss: float
    mag_declination_rad: float
    gps_position_gate: float
    gps_velocity_gate: float
    baro_gate: float
    mag_gate: float
    reset_timeout_s: float
    height_ref: int = HGT_REF_GPS

    @classmethod
    def from_values(cls, values: dict[str, float]) -> "EstimatorParams":
        return cls(values["EKF_GYR_NOISE"], values["EKF_ACC_NOISE"], values["EKF_GB_RW"], values["EKF_AB_RW"],
                   values["EKF_GB_INIT"], values["EKF_AB_INIT"], values["EKF_ATT_INIT"],
                   values["EKF_GPS_XY_NOISE"], values["EKF_GPS_Z_NOISE"], values["EKF_GPS_V_NOISE"],
                   values["EKF_BARO_NOISE"], values["EKF_MAG_NOISE"], values["EKF_MAG_DECL"],
                   values["EKF_GPS_P_GATE"], values["EKF_GPS_V_GATE"], values["EKF_BARO_GATE"],
                   values["EKF_MAG_GATE"], values["EKF_RESET_S"], round(values["EKF2_HGT_REF"]))

    def height_reference(self) -> str:
        """The height sensor EKF2_HGT_REF selects: the GPS for 1; for 0 the baro, and for 2 (range
        finder) and 3 (vision), which this vehicle does not have, the first fitted sensor of PX4's
        fallback order for them (range, vision, baro, GNSS): the baro."""
        return "gps_vertical" if self.height_ref == HGT_REF_GPS else "baro"


def _tilt_compensated_heading(roll_rad: float, pitch_rad: float, mx: float, my: float,
                              mz: float) -> tuple[float, float]:
    """(magnetic heading [rad], horizontal field strength) of a body-frame field at this tilt."""
    lx, ly, _ = rotate_body_to_ned(*quat_from_euler(roll_rad, pitch_rad, 0.0), mx, my, mz)
    return math.atan2(-ly, lx), math.hypot(lx, ly)


class Estimator:
    """The EKF. Call `update_imu` for every IMU sample, the `fuse_*` methods as samples arrive,
    then read `state` and `status`. Plain class: no I/O, no clock; time comes from the messages.

    `initial_attitude` (a quaternion) skips the accelerometer/magnetometer alignment and starts
    from that attitude with 1-sigma `initial_attitude_sd_rad` (default EKF_ATT_INIT): an attitude
    from elsewhere, or a deliberately wrong one to test convergence.

    `backend`: "python" runs the code below, the reference; "numba" builds its compiled twin
    (`slidequad_fc.estimator_kernel.CompiledEstimator`: arrays and one compiled call per message,
    a fifth or less of the reference's cost per simulated second at the firmware's rates,
    bench/bench_estimator.py; equal to the reference to rounding; an error if numba is missing);
    "auto" is numba when installed.
    """

    def __new__(cls, params=None, origin=None, initial_attitude=None, initial_attitude_sd_rad=None,
                backend: str = "auto"):
        """`Estimator(...)` is the compiled subclass when `backend` selects numba."""
        if cls is Estimator and params is not None:  # (not when copy or pickle recreate an instance)
            kernel = load_kernel("Estimator", backend, "slidequad_fc.estimator_kernel")
            if kernel is not None:
                cls = kernel.CompiledEstimator
        return super().__new__(cls)

    def __init__(self, params: EstimatorParams | dict[str, float], origin: GeodeticPoint,
                 initial_attitude: tuple[float, float, float, float] | None = None,
                 initial_attitude_sd_rad: float | None = None, backend: str = "auto"):
        self.params = p = params if isinstance(params, EstimatorParams) else EstimatorParams.from_values(params)
        self.origin = origin
        self._projection = LocalProjection(origin)
        self._initial_attitude = initial_attitude
        self._attitude_sd_given = initial_attitude_sd_rad
        # nominal state: (qw, qx, qy, qz, vn, ve, vd, pn, pe, pd) and (bgx, bgy, bgz, baz)
        self._nav = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._bias = (0.0, 0.0, 0.0, 0.0)
        self._rate = (0.0, 0.0, 0.0)
        self._accel_ned = (0.0, 0.0, 0.0)
        self._aligned = False
        self._align_sum = [0.0, 0.0, 0.0, 0]
        self._prev_imu: tuple | None = None  # (t_us, gyro xyz, accel xyz) of the last sample
        self._t_us = 0                        # time of the nominal state
        self._last_predict_us = 0
        self._pending = [0.0, 0.0, 0.0, 0.0, 0.0]  # dt, sum dt^2, specific-force delta-v NED since predict
        # past states (t_us, pn, pe, pd, vn, ve, vd, correction sum when stored); see module docstring
        self._history: deque = deque()
        self._corr = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._P = np.zeros((N_STATES, N_STATES))
        self._F = np.eye(N_STATES)
        self._q_diag = np.zeros(N_STATES)
        self._take_params(p)
        self._gps_started = False
        # the height sensor fused as the height (EKF2_HGT_REF, or the one left when it failed), and
        # each height sensor's offset [m, down] from the estimate, subtracted before it is fused
        self._height_ref = p.height_reference()
        self._height_bias = {name: HeightBias() for name in HEIGHT_SENSORS}
        # time of the last accepted measurement of each group (None: never)
        self._accepted_us: dict[str, int | None] = dict.fromkeys(
            ("gps_horizontal", "gps_vertical", "gps_velocity", "baro", "mag"))
        self._aligned_at_us = 0
        # per ratio slot: the filtered signed test ratio, the last raw one and when it was measured
        self._ratio_filtered = [0.0] * N_RATIOS
        self._ratio_raw = [0.0] * N_RATIOS
        self._ratio_us: list[int | None] = [None] * N_RATIOS

    def _take_params(self, p: EstimatorParams) -> None:
        """What the filter derives from its parameters."""
        self.params = p
        self._initial_attitude_sd_rad = p.attitude_init_rad if self._attitude_sd_given is None \
            else self._attitude_sd_given
        self._reset_us = round(p.reset_timeout_s * 1e6)
        self._q_key = (math.nan, math.nan)  # the next prediction rebuilds its process noise
        self._q_per_dt2 = np.zeros(N_STATES)
        self._q_per_dt2[ATT:ATT + 3] = p.gyro_noise_radps ** 2
        self._q_per_dt2[VEL:VEL + 3] = p.accel_noise_mps2 ** 2
        self._q_per_dt = np.zeros(N_STATES)
        self._q_per_dt[POS:POS + 3] = POSITION_PROCESS_NOISE_M2
        self._q_per_dt[GYRO_BIAS:GYRO_BIAS + 3] = p.gyro_bias_rw ** 2
        self._q_per_dt[ACCEL_BIAS_Z] = p.accel_bias_rw ** 2

    def set_params(self, values: dict[str, float]) -> None:
        """Take new parameter values in flight (PX4's EKF2 reads its parameters live). A new
        EKF2_HGT_REF makes its sensor the reference at once, keeping the biases, so the height does
        not jump: the switch PX4 makes when it falls back to another reference (PX4 itself applies
        EKF2_HGT_REF at the next boot)."""
        p = EstimatorParams.from_values(values)
        if p == self.params:
            return
        if p.height_ref != self.params.height_ref:
            self._height_ref = p.height_reference()
        self._take_params(p)

    @property
    def height_reference(self) -> str:
        """The measurement group fused as the height now: "baro" or "gps_vertical"."""
        return self._height_ref

    def height_bias_m(self, sensor: str) -> float:
        """The offset [m, down] subtracted from a height sensor ("baro", "gps_vertical")."""
        return self._height_bias[sensor].value

    # ------------------------------------------------------------------ IMU: strapdown (hot path)
    def update_imu(self, imu: SensorImu) -> None:
        """Integrate one IMU sample over the interval since the previous one (scalar code: it runs
        at the IMU rate)."""
        t = imu.timestamp_us
        gx, gy, gz = imu.gyro_frd_radps
        ax, ay, az = imu.accel_frd_mps2
        prev = self._prev_imu
        if prev is not None and t <= prev[0]:
            return  # a repeated or out-of-order sample
        self._prev_imu = (t, gx, gy, gz, ax, ay, az)
        if not self._aligned:
            if self._initial_attitude is not None:
                self._align(self._initial_attitude, self._initial_attitude_sd_rad, t)
            else:
                s = self._align_sum
                s[0] += ax
                s[1] += ay
                s[2] += az
                s[3] += 1
            return
        tp, pgx, pgy, pgz, pax, pay, paz = prev
        dt = (t - tp) * 1e-6
        bgx, bgy, bgz, baz = self._bias
        self._rate = (gx - bgx, gy - bgy, gz - bgz)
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
        qw, qx, qy, qz, vn, ve, vd, pn, pe, pd = self._nav
        cx = 2.0 * (qy * uz - qz * uy)
        cy = 2.0 * (qz * ux - qx * uz)
        cz = 2.0 * (qx * uy - qy * ux)
        dn = ux + qw * cx + (qy * cz - qz * cy)
        de = uy + qw * cy + (qz * cx - qx * cz)
        dd = uz + qw * cz + (qx * cy - qy * cx)
        vn1, ve1, vd1 = vn + dn, ve + de, vd + dd + GRAVITY_MPS2 * dt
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
        self._nav = (nw * k, nx * k, ny * k, nz * k, vn1, ve1, vd1, pn, pe, pd)
        inv_dt = 1.0 / dt
        self._accel_ned = (dn * inv_dt, de * inv_dt, dd * inv_dt + GRAVITY_MPS2)
        self._t_us = t
        pending = self._pending
        pending[0] += dt
        pending[1] += dt * dt
        pending[2] += dn
        pending[3] += de
        pending[4] += dd
        history = self._history
        history.append((t, pn, pe, pd, vn1, ve1, vd1, self._corr))
        while history[0][0] < t - HISTORY_US:
            history.popleft()
        if t - self._last_predict_us >= PREDICT_PERIOD_US:
            self._predict_covariance()

    @property
    def backend(self) -> str:
        """The implementation actually in use: "python" (this reference) or "numba"."""
        return "python"

    def _predict_covariance(self) -> None:
        """P <- F P F' + Q over the IMU interval accumulated since the last prediction.

        F = I except the 30 entries of `_F_INDEX`, written in one assignment (numpy calls on
        13 x 13 matrices cost microseconds each, whatever they compute)."""
        dt, dt2, dvn, dve, dvd = self._pending
        self._pending = [0.0, 0.0, 0.0, 0.0, 0.0]
        self._last_predict_us = self._t_us
        qw, qx, qy, qz = self._nav[:4]
        r00, r01, r02 = 1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy)
        r10, r11, r12 = 2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx)
        r20, r21, r22 = 2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)
        h = 0.5 * dt
        hh = -0.5 * dt * dt
        F = self._F
        F.flat[_F_INDEX] = (
            # attitude <- gyro bias: -R dt
            -r00 * dt, -r01 * dt, -r02 * dt, -r10 * dt, -r11 * dt, -r12 * dt, -r20 * dt, -r21 * dt, -r22 * dt,
            # velocity <- attitude: -[dV x], dV the specific-force delta-v in NED; <- accel z bias: -R e3 dt
            dvd, -dve, -dvd, dvn, dve, -dvn, -r02 * dt, -r12 * dt, -r22 * dt,
            # position <- velocity dt, <- attitude -[dV x] dt / 2, <- accel z bias -R e3 dt^2 / 2
            dt, dt, dt, dvd * h, -dve * h, -dvd * h, dvn * h, dve * h, -dvn * h, r02 * hh, r12 * hh, r22 * hh)
        if (dt, dt2) != self._q_key:
            self._q_key = (dt, dt2)
            self._q_diag = self._q_per_dt2 * dt2 + self._q_per_dt * dt
        P = F @ self._P @ F.T
        P.flat[::N_STATES + 1] += self._q_diag
        P += P.T
        P *= 0.5
        self._P = P

    # ------------------------------------------------------------------ alignment
    def _align(self, q, attitude_sd_rad: float, t_us: int) -> None:
        p = self.params
        self._nav = (*q, *self._nav[4:])
        self._P = np.diag([attitude_sd_rad ** 2] * 3 + [INITIAL_VELOCITY_SD_MPS ** 2] * 3
                          + [INITIAL_POSITION_SD_M ** 2] * 3 + [p.gyro_bias_init_radps ** 2] * 3
                          + [p.accel_bias_init_mps2 ** 2])
        self._aligned = True
        self._aligned_at_us = self._t_us = self._last_predict_us = t_us

    # ------------------------------------------------------------------ fusions
    def fuse_gps(self, gps: SensorGps) -> None:
        """Fuse a 3-D fix against the state at the fix's own (earlier) timestamp."""
        if not self._aligned or gps.fix_type < 3:
            return
        t = gps.timestamp_us
        past = self._past_state(t)
        if past is None:
            return  # older than the history, or before the first integrated sample
        p = self.params
        bias = self._height_bias["gps_vertical"]
        pn, pe, pd = self._projection.to_ned(gps.lat_deg, gps.lon_deg, gps.alt_amsl_m)
        z = (pn, pe, pd - bias.value, *gps.velocity_ned_mps)
        innovation = [z[k] - past[k] for k in range(6)]
        var_h = max(p.gps_horizontal_noise_m, gps.eph_m) ** 2
        reading_var = max(p.gps_vertical_noise_m, gps.epv_m) ** 2
        var_v = reading_var + bias.variance
        var_vel = p.gps_velocity_noise_mps ** 2
        # in state order, so that a fully accepted fix is one contiguous block of P (VEL..POS + 2)
        groups = (("gps_velocity", (VEL, VEL + 1, VEL + 2), innovation[3:6], var_vel, p.gps_velocity_gate,
                   RATIO_GPS_VELOCITY),
                  ("gps_horizontal", (POS, POS + 1), innovation[0:2], var_h, p.gps_position_gate,
                   RATIO_GPS_HORIZONTAL),
                  ("gps_vertical", (POS + 2,), innovation[2:3], var_v, p.gps_position_gate, RATIO_GPS_VERTICAL))
        if not self._gps_started:  # the first fix sets position, velocity and the reference height
            self._gps_started = True
            for name, indices, innov, var, *_ in groups:
                if name == self._height_ref or name != "gps_vertical":
                    self._reset_states(indices, innov, var)
                else:  # a height sensor that is not the reference starts relative to the height (PX4)
                    bias.shift(innov[0])
                self._accepted_us[name] = t
            return
        if self._fuse_groups(t, groups) != "gps_vertical":
            self._learn_height_bias("gps_vertical", t, innovation[2], reading_var)

    def fuse_baro(self, baro: SensorBaro) -> None:
        """Fuse the ISA height of a pressure sample as the down position (relative to the origin,
        less the baro's bias)."""
        if not self._aligned:
            return
        t = baro.timestamp_us
        past = self._past_state(t)
        if past is None:
            return
        bias = self._height_bias["baro"]
        down_m = self.origin.alt_m - altitude_from_pressure_m(baro.pressure_pa) - bias.value
        p = self.params
        innovation = down_m - past[2]
        if self._fuse_groups(t, (("baro", (POS + 2,), [innovation], p.baro_noise_m ** 2 + bias.variance, p.baro_gate,
                                  RATIO_BARO),)) != "baro":
            self._learn_height_bias("baro", t, innovation, p.baro_noise_m ** 2)

    def _learn_height_bias(self, name: str, t_us: int, innovation: float, reading_var: float) -> None:
        """After a height sensor's fusion: its bias learns from it unless it is the reference; if
        the reference has not been fused for FUSION_TIMEOUT_US (no data, or rejected), this one
        becomes the reference instead (PX4's fallback when the reference stops), so that the
        height keeps an anchor. Not before the reference was ever fused (the first fix)."""
        if name == self._height_ref:
            return
        last = self._accepted_us[self._height_ref]
        if last is not None and t_us - last > FUSION_TIMEOUT_US:
            self._height_ref = name
            return
        self._height_bias[name].update(t_us, innovation, reading_var, float(self._P[POS + 2, POS + 2]))

    def fuse_mag(self, mag: SensorMag) -> None:
        """Fuse the tilt-compensated magnetic heading: yaw only, never roll or pitch.

        Before alignment, the first sample (with enough accelerometer samples) aligns the filter.
        """
        mx, my, mz = mag.field_frd_gauss
        p = self.params
        if not self._aligned:
            ax, ay, az, count = self._align_sum
            if count >= ALIGN_MIN_SAMPLES:
                roll = math.atan2(-ay, -az)
                pitch = math.atan2(ax, math.hypot(ay, az))
                heading, _ = _tilt_compensated_heading(roll, pitch, mx, my, mz)
                q = quat_from_euler(roll, pitch, heading + p.mag_declination_rad)
                self._align(q, self._initial_attitude_sd_rad, self._prev_imu[0])
            return
        # the field rotated into NED by the estimate: its declination should be EKF_MAG_DECL
        bn, be, bd = rotate_body_to_ned(*self._nav[:4], mx, my, mz)
        horizontal = math.hypot(bn, be)
        if horizontal <= 0.0:
            return
        innovation = wrap_pi(p.mag_declination_rad - math.atan2(be, bn))
        var = (p.mag_noise_gauss / horizontal) ** 2
        # innovation = heading error - tan(inclination) * tilt error about magnetic north: the
        # estimated tilt projects the steep field into the horizontal, so tilt errors move it
        tan_incl = bd / horizontal
        h = np.zeros(N_STATES)
        h[ATT:ATT + 3] = (-tan_incl * math.cos(p.mag_declination_rad),
                          -tan_incl * math.sin(p.mag_declination_rad), 1.0)
        P = self._P
        ph = P @ h
        s = float(h @ ph) + var
        t = mag.timestamp_us
        ratio = innovation * innovation / (p.mag_gate * p.mag_gate * s)
        self._note_ratios(t, RATIO_MAG, (ratio if innovation >= 0.0 else -ratio,))
        if innovation * innovation > p.mag_gate ** 2 * s:
            if self._rejected_too_long("mag", t):
                self._reset_states((ATT + 2,), (innovation,), var)
                self._accepted_us["mag"] = t
            return
        self._accepted_us["mag"] = t
        # Joseph form for a gain restricted to the heading states: P - K u' - u K' + s K K', u = P h
        gain = np.zeros(N_STATES)
        gain[HEADING_STATES] = ph[HEADING_STATES] / s
        cross = gain[:, None] * ph
        P = P - cross
        P -= cross.T
        P += s * (gain[:, None] * gain)
        self._P = P
        self._inject(gain * innovation)

    def _fuse_groups(self, t_us: int, groups) -> str | None:
        """Gate each group of direct state measurements (name, state indices, innovations, variance,
        gate, first ratio slot), then fuse the accepted ones in one batch update; reset a group's
        states when it has been rejected for longer than the reset timeout (a height sensor: see
        `_height_reset_due`). Returns the height sensor that was rejected too long, if one was."""
        P = self._P
        accepted = []
        failed = None
        for name, indices, innov, var, gate, slot in groups:
            limit = gate * gate
            ratios = [float(v * v / (limit * (P[i, i] + var))) for i, v in zip(indices, innov)]
            self._note_ratios(t_us, slot, [r if v >= 0.0 else -r for r, v in zip(ratios, innov)])
            if all(v * v <= limit * (P[i, i] + var) for i, v in zip(indices, innov)):
                accepted.extend((i, v, var) for i, v in zip(indices, innov))
                self._accepted_us[name] = t_us
            elif self._rejected_too_long(name, t_us):
                if name in HEIGHT_SENSORS:
                    failed = name
                    reset = self._height_reset_due(name, t_us)
                    self._height_sensor_failed(name, innov[0], reset)
                    if reset:
                        self._reset_states(indices, innov, var)
                else:
                    self._reset_states(indices, innov, var)
                self._accepted_us[name] = t_us
        if accepted:
            self._update(*zip(*accepted))
        return failed

    def _height_reset_due(self, name: str, t_us: int) -> bool:
        """Whether a height sensor rejected too long resets the height: only when the other one
        has not been fused within the reset timeout either (PX4: all height sources failing)."""
        return self._rejected_too_long(HEIGHT_SENSORS[name == "baro"], t_us)

    def _height_sensor_failed(self, name: str, innovation: float, reset: bool) -> None:
        """A height sensor rejected too long, as PX4 handles it: when it resets the height it is
        the reference from then on; otherwise the height stays with the sensor still fused, which
        becomes the reference if this one was (PX4's fallback), and this one is taken relative to
        the height again, its bias moved by its innovation (PX4 stops it and restarts it with the
        bias it shows)."""
        if reset:
            self._height_ref = name
            return
        self._height_bias[name].shift(innovation)
        if self._height_ref == name:
            self._height_ref = HEIGHT_SENSORS[name == "baro"]

    def _update(self, indices, innovations, variances) -> None:
        """Kalman update for direct measurements of the error states `indices` (one batch)."""
        P = self._P
        if len(indices) == 1:
            i = indices[0]
            column = P[:, i].copy()
            gain = column / (column[i] + variances[0])
            P -= gain[:, None] * column
            self._inject(gain * innovations[0])
            return
        n = len(indices)
        # a slice when the states are contiguous: fancy indexing costs microseconds
        idx = slice(indices[0], indices[0] + n) if indices[-1] - indices[0] == n - 1 else list(indices)
        ph = P[:, idx]  # a view of P for a slice: read only until the last line
        s = ph[idx, :].copy()
        s.flat[::n + 1] += variances
        gain = np.linalg.solve(s, ph.T).T
        P -= gain @ ph.T
        self._inject(gain @ np.array(innovations))

    def _note_ratios(self, t_us: int, slot: int, signed_ratios) -> None:
        """Low-pass the signed test ratios of the components from `slot` on, measured at `t_us`
        (PX4's aid-source status: alpha = dt / (dt + tau), dt clamped to 1 ms..1 s; the first
        measurement, or one not newer than the last, starts the filter at its own value)."""
        filtered, raw, times = self._ratio_filtered, self._ratio_raw, self._ratio_us
        for k, ratio in enumerate(signed_ratios, slot):
            last = times[k]
            if last is None or t_us <= last:
                filtered[k] = ratio
            else:
                dt = min(max((t_us - last) * 1e-6, 0.001), 1.0)
                filtered[k] += dt / (dt + RATIO_TAU_S) * (ratio - filtered[k])
            raw[k] = abs(ratio)
            times[k] = t_us

    def _rejected_too_long(self, name: str, t_us: int) -> bool:
        last = self._accepted_us[name]
        return t_us - (self._aligned_at_us if last is None else last) > self._reset_us

    def _reset_states(self, indices, innovations, variance: float) -> None:
        """Move the states to the measurement and forget their correlations."""
        dx = np.zeros(N_STATES)
        dx[list(indices)] = innovations
        self._inject(dx)
        P = self._P
        for i in indices:
            P[i, :] = 0.0
            P[:, i] = 0.0
            P[i, i] = variance

    def _inject(self, dx: np.ndarray) -> None:
        """Apply an error-state correction to the nominal state (attitude: q <- Exp(d_theta) * q)."""
        ex, ey, ez, dvn, dve, dvd, dpn, dpe, dpd, dbx, dby, dbz, dbaz = dx.tolist()
        qw, qx, qy, qz, vn, ve, vd, pn, pe, pd = self._nav
        angle = math.sqrt(ex * ex + ey * ey + ez * ez)
        if angle > 0.0:
            s = math.sin(0.5 * angle) / angle
            cw, cx, cy, cz = math.cos(0.5 * angle), ex * s, ey * s, ez * s
            qw, qx, qy, qz = (cw * qw - cx * qx - cy * qy - cz * qz, cw * qx + cx * qw + cy * qz - cz * qy,
                              cw * qy - cx * qz + cy * qw + cz * qx, cw * qz + cx * qy - cy * qx + cz * qw)
            k = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            qw, qx, qy, qz = qw * k, qx * k, qy * k, qz * k
        self._nav = (qw, qx, qy, qz, vn + dvn, ve + dve, vd + dvd, pn + dpn, pe + dpe, pd + dpd)
        bx, by, bz, baz = self._bias
        self._bias = (bx + dbx, by + dby, bz + dbz, baz + dbaz)
        c = self._corr
        self._corr = (c[0] + dpn, c[1] + dpe, c[2] + dpd, c[3] + dvn, c[4] + dve, c[5] + dvd)

    def _past_state(self, t_us: int) -> tuple[float, ...] | None:
        """(pn, pe, pd, vn, ve, vd) at `t_us` from the history, with the corrections made since;
        the newest state for times at or after it; None before the history starts."""
        history = self._history
        if not history or t_us < history[0][0]:
            return None
        corr = self._corr
        if t_us >= history[-1][0]:  # every baro sample (written out: 50 Hz)
            _, pn, pe, pd, vn, ve, vd, stored = history[-1]
            return (pn + corr[0] - stored[0], pe + corr[1] - stored[1], pd + corr[2] - stored[2],
                    vn + corr[3] - stored[3], ve + corr[4] - stored[4], vd + corr[5] - stored[5])
        i = bisect_right(history, t_us, key=itemgetter(0))
        a, b = history[i - 1], history[i]
        w = (t_us - a[0]) / (b[0] - a[0])
        ca, cb = a[7], b[7]
        return tuple(a[k + 1] + w * (b[k + 1] - a[k + 1]) + corr[k] - (ca[k] + w * (cb[k] - ca[k]))
                     for k in range(6))

    # ------------------------------------------------------------------ outputs
    def state(self, timestamp_us: int) -> VehicleState:
        """The estimate at the body reference point, carried from the last IMU sample to
        `timestamp_us` at the last rate and acceleration (zero gap when called on the IMU tick),
        by at most MAX_EXTRAPOLATION_US either way: beyond that the estimate is the last sample's."""
        qw, qx, qy, qz, vn, ve, vd, pn, pe, pd = self._nav
        wx, wy, wz = self._rate
        gap_us = timestamp_us - self._t_us if self._aligned else 0
        gap_us = gap_us if gap_us < MAX_EXTRAPOLATION_US else MAX_EXTRAPOLATION_US
        dt = (gap_us if gap_us > -MAX_EXTRAPOLATION_US else -MAX_EXTRAPOLATION_US) * 1e-6
        if dt:
            an, ae, ad = self._accel_ned
            pn += (vn + 0.5 * an * dt) * dt
            pe += (ve + 0.5 * ae * dt) * dt
            pd += (vd + 0.5 * ad * dt) * dt
            vn, ve, vd = vn + an * dt, ve + ae * dt, vd + ad * dt
            hx, hy, hz = 0.5 * wx * dt, 0.5 * wy * dt, 0.5 * wz * dt
            qw, qx, qy, qz = (qw - qx * hx - qy * hy - qz * hz, qx + qw * hx + qy * hz - qz * hy,
                              qy + qw * hy - qx * hz + qz * hx, qz + qw * hz + qx * hy - qy * hx)
            k = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            qw, qx, qy, qz = qw * k, qx * k, qy * k, qz * k
        roll, pitch, yaw = euler_from_quat(qw, qx, qy, qz)
        return VehicleState(timestamp_us, (pn, pe, pd), (vn, ve, vd), (qw, qx, qy, qz), (wx, wy, wz),
                            roll, pitch, yaw)

    def status(self, timestamp_us: int) -> EstimatorStatus:
        """Validity, aiding, test ratios and accuracy at `timestamp_us`. The attitude is valid
        while aligned, converged and integrating IMU samples (none for FUSION_TIMEOUT_US: invalid)."""
        def recent(name: str) -> bool:
            last = accepted_us[name]
            return last is not None and timestamp_us - last <= FUSION_TIMEOUT_US

        def measured(k: int) -> bool:
            last = ratio_us[k]
            return last is not None and timestamp_us - last <= FUSION_TIMEOUT_US

        def reported(slots) -> float:
            values = [abs(filtered[k]) for k in slots if measured(k)]
            return math.sqrt(max(values)) if values else math.nan

        accepted_us, aligned = self._accepted_us, self._aligned
        filtered, ratio_us = self._ratio_filtered, self._ratio_us
        P, limit = self._P, ATTITUDE_VALID_SD_RAD ** 2
        attitude_valid = aligned and timestamp_us - self._t_us <= FUSION_TIMEOUT_US and bool(
            P[ATT, ATT] < limit and P[ATT + 1, ATT + 1] < limit and P[ATT + 2, ATT + 2] < limit)
        gps_slots = range(RATIO_GPS_VELOCITY, RATIO_BARO)
        if aligned:
            horizontal_accuracy_m = math.sqrt(max(float(P[POS, POS] + P[POS + 1, POS + 1]), 0.0))
            vertical_accuracy_m = math.sqrt(max(float(P[POS + 2, POS + 2]), 0.0))
        else:
            horizontal_accuracy_m = vertical_accuracy_m = math.nan
        return EstimatorStatus(
            timestamp_us, attitude_valid,
            attitude_valid and recent("gps_velocity"),
            attitude_valid and recent("gps_horizontal"),
            recent("gps_horizontal") or recent("gps_vertical") or recent("gps_velocity"),
            aligned and recent("baro"), aligned and recent("mag"),
            height_aided=aligned and (recent("baro") or recent("gps_vertical")),
            gps_glitch=any(self._ratio_raw[k] > 1.0 for k in gps_slots if measured(k)),
            vel_horiz_ratio=reported((RATIO_GPS_VELOCITY, RATIO_GPS_VELOCITY + 1)),
            vel_vert_ratio=reported((RATIO_GPS_VELOCITY + 2,)),
            pos_horiz_ratio=reported((RATIO_GPS_HORIZONTAL, RATIO_GPS_HORIZONTAL + 1)),
            pos_vert_ratio=reported((RATIO_GPS_VERTICAL, RATIO_BARO)),
            mag_ratio=reported((RATIO_MAG,)),
            pos_horiz_accuracy_m=horizontal_accuracy_m, pos_vert_accuracy_m=vertical_accuracy_m)

    def attitude_sd_rad(self) -> tuple[float, float, float]:
        """1-sigma of the attitude error about north, east and down (tilt, tilt, heading)."""
        d = np.diag(self._P)
        return tuple(math.sqrt(max(v, 0.0)) for v in d[ATT:ATT + 3].tolist())

    def bias_estimates(self) -> tuple[tuple[float, float, float], float]:
        """(gyro bias FRD [rad/s], accelerometer z bias [m/s^2])."""
        bx, by, bz, baz = self._bias
        return (bx, by, bz), baz
