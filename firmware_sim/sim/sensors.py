"""Simulated sensor hardware: IMU, GPS, barometer, magnetometer and arm encoders, fed from truth.

Each model turns the truth it needs (a `VehicleState` of the body reference point O, the specific
force, the arm state) into the message the real driver would publish, with seeded noise. The
caller decides the rates (the firmware's task table, `firmware_sim.runtime.firmware`). Every noise
level is a SIM_ parameter; the specific force the IMU model is given, ground impulses included, is
`firmware_sim.sim.imu_truth`'s.

Noise comes from one `NormalStream` per sensor, seeded from (suite seed, sensor), so a sensor's
noise does not depend on how often another one is sampled. `random.Random.gauss` costs about
0.9 us per draw in CPython, and the IMU, the most frequent sensor, needs twelve per sample (six
noises, six bias steps); a block of numpy normals handed out as Python floats costs about 0.03 us
each.

Faults (SIM_*_FAIL, SIM_*_GLITCH*; ArduPilot SITL's idea), read again whenever the parameters
change, so PARAM_SET injects and clears them in flight. Each failure is what that part does when
it breaks on a real board:
- gyro, accelerometer (SIM_GYRO_FAIL, SIM_ACC_FAIL): the device stops answering on its bus and
  the driver gets no new sample; the IMU message needs both, so either failure stops it (the EKF
  then stops integrating). `ImuModel.gyro_data_us` / `accel_data_us` say when each device last
  delivered, what the driver's health check sees.
- barometer, magnetometer, arm encoders (SIM_BARO_FAIL, SIM_MAG_FAIL, SIM_ENC_FAIL): no new
  samples (a sensor lost on I2C/SPI).
- GPS (SIM_GPS_FAIL): the receiver keeps talking at its rate but has no fix (fix type 1, no
  satellites, no position): a dead antenna or a jammed band, not a dead serial link.
- SIM_GPS_GLITCH_N/_E: the fixes jump by that many metres (a multipath glitch); SIM_BARO_GLITCH:
  the barometer reads that many metres too high (a drift).
While a sensor is failed its noise stream still advances, so a seed's noise does not depend on
when a fault was injected.

Injected failures (each model's `injected`; the IMU's `gyro_injected`, `accel_injected`), set by
`firmware_sim.sim.fault_injection` for MAV_CMD_INJECT_FAILURE, are a second, separate state of
each model, as PX4 keeps its injected failures apart from its SIM_ parameters: a parameter read
back says what the parameter is, and clearing an injection (OK) leaves a parameter's fault in
place. What each does, as PX4 SITL's simulated sensors do it:
- OFF: the device delivers nothing (for the GPS too: no message at all, not a fix-less one).
- STUCK: the device keeps delivering its last reading, newly stamped.
- WRONG (GPS): plausible but false fixes, 1 deg north and east, 100 m higher, and a
  velocity off by (5, -8, 2) m/s NED.
- gyro and accelerometer, as PX4's failure injection breaks an IMU, with its SYS_FAIL_G_* /
  SYS_FAIL_A_* magnitudes: GARBAGE adds white noise (SYS_FAIL_*_NOISE, 1-sigma, from a noise
  stream of its own), WRONG a bias on every axis (SYS_FAIL_*_BIAS), DRIFT a bias on every axis
  that grows from zero at the injection (SYS_FAIL_*_DRIFT per second). The magnitudes are the
  failure injection's parameters (`firmware_sim.sim.fault_injection` sets `ImuModel.gyro_fault`).

Known simplifications: the accelerometer reads the specific force at the current CoG (what the
plant gives), not at a fixed point of the frame; GPS noise is white, where a real receiver's
position error wanders slowly; the barometer has no offset or drift.
"""

from __future__ import annotations

import dataclasses
import math
from enum import Enum

import numpy as np

from slidequad_fc.atmosphere import pressure_from_altitude_pa, temperature_at_altitude_degc
from slidequad_fc.frames import rotate_ned_to_body
from slidequad_fc.geodesy import GeodeticPoint, LocalProjection
from slidequad_fc.messages import ArmState, SensorBaro, SensorGps, SensorImu, SensorMag, VehicleState
from slidequad_fc.params import ParamDef, ParamKind

PARAMS = (
    ParamDef("SIM_GYRO_NOISE", 0.003, 0.0, 1.0, "rad/s", "Gyro white noise, 1-sigma per sample"),
    ParamDef("SIM_GYRO_BIAS_RW", 1e-4, 0.0, 0.1, "rad/s/sqrt(s)", "Gyro bias random walk"),
    ParamDef("SIM_GYRO_BIAS0", 0.01, 0.0, 1.0, "rad/s", "Turn-on gyro bias, 1-sigma per axis",
             reboot_required=True),  # drawn once, at turn-on
    ParamDef("SIM_ACC_NOISE", 0.1, 0.0, 10.0, "m/s^2",
             "Accelerometer white noise, 1-sigma per sample (PX4 SIH's in flight)"),
    ParamDef("SIM_ACC_BIAS_RW", 2e-4, 0.0, 1.0, "m/s^2/sqrt(s)", "Accelerometer bias random walk"),
    ParamDef("SIM_ACC_BIAS0", 0.02, 0.0, 2.0, "m/s^2", "Turn-on accelerometer bias, 1-sigma per axis",
             reboot_required=True),
    ParamDef("SIM_GPS_XY_NOISE", 0.3, 0.0, 100.0, "m", "GPS horizontal position noise, 1-sigma per axis"),
    ParamDef("SIM_GPS_Z_NOISE", 0.5, 0.0, 100.0, "m", "GPS altitude noise, 1-sigma"),
    ParamDef("SIM_GPS_V_NOISE", 0.05, 0.0, 10.0, "m/s", "GPS velocity noise, 1-sigma per axis"),
    ParamDef("SIM_GPS_LAG_MS", 100.0, 0.0, 500.0, "ms", "GPS latency: a fix describes the truth this long ago"),
    ParamDef("SIM_BARO_NOISE", 0.1, 0.0, 10.0, "m", "Baro noise as altitude at home, 1-sigma"),
    ParamDef("SIM_MAG_NOISE", 0.003, 0.0, 1.0, "gauss", "Magnetometer noise, 1-sigma per axis"),
    ParamDef("SIM_ENC_NOISE", 2e-4, 0.0, 0.01, "m", "Arm encoder displacement noise, 1-sigma"),
    ParamDef("SIM_ENC_V_NOISE", 2e-3, 0.0, 1.0, "m/s", "Arm encoder velocity noise, 1-sigma"),
    ParamDef("SIM_GYRO_FAIL", 0, 0, 1, "bool", "1: the gyro delivers no data", kind=ParamKind.INT32),
    ParamDef("SIM_ACC_FAIL", 0, 0, 1, "bool", "1: the accelerometer delivers no data", kind=ParamKind.INT32),
    ParamDef("SIM_GPS_FAIL", 0, 0, 1, "bool", "1: the GPS receiver reports no fix", kind=ParamKind.INT32),
    ParamDef("SIM_BARO_FAIL", 0, 0, 1, "bool", "1: the barometer delivers no data", kind=ParamKind.INT32),
    ParamDef("SIM_MAG_FAIL", 0, 0, 1, "bool", "1: the magnetometer delivers no data", kind=ParamKind.INT32),
    ParamDef("SIM_ENC_FAIL", 0, 0, 1, "bool", "1: the arm encoders deliver no data", kind=ParamKind.INT32),
    ParamDef("SIM_GPS_GLITCH_N", 0.0, -1000.0, 1000.0, "m", "GPS position error north (a glitch)"),
    ParamDef("SIM_GPS_GLITCH_E", 0.0, -1000.0, 1000.0, "m", "GPS position error east (a glitch)"),
    ParamDef("SIM_BARO_GLITCH", 0.0, -1000.0, 1000.0, "m", "Baro altitude error (a drift)"),
)

# The simulated earth field in NED [gauss]: 0.21 north, no declination, 63 deg inclination
EARTH_FIELD_NED_GAUSS = (0.21, 0.0, 0.42)
GPS_SATELLITES = 12
GPS_NO_FIX = 1             # MAVLink GPS_FIX_TYPE_NO_FIX: the receiver is there, without a solution
NO_FIX_ACCURACY_M = 999.0  # eph and epv of a receiver without a fix
NO_FIX_SPEED_ACCURACY_MPS = 999.0
# a GPS injected WRONG: its fixes moved by this much (PX4 SITL's simulated receiver's offsets)
WRONG_GPS_OFFSET_DEG = 1.0
WRONG_GPS_OFFSET_ALT_M = 100.0
WRONG_GPS_OFFSET_VEL_NED_MPS = (5.0, -8.0, 2.0)
_BLOCK_ROWS = 1024
# the noise stream of the IMU's injected GARBAGE, after the five sensors' (0-4): a stream of its own
IMU_FAULT_STREAM = 5


class Injected(Enum):
    """What an injected failure makes a sensor do (OK: nothing injected)."""

    OK = "ok"
    OFF = "off"
    STUCK = "stuck"
    GARBAGE = "garbage"
    WRONG = "wrong"
    DRIFT = "drift"


class NormalStream:
    """Rows of `width` independent standard normal floats from a generator seeded by the
    (non-negative) suite seed and the sensor's index, drawn in blocks."""

    def __init__(self, seed: int, sensor_index: int, width: int):
        self._rng = np.random.default_rng([seed, sensor_index])
        self._width = width
        self._rows = iter(())  # the current block's rows not yet handed out

    def row(self) -> list[float]:
        try:
            return next(self._rows)  # an iterator: the cheapest hand-out, the IMU takes one per sample
        except StopIteration:
            self._rows = iter(self._rng.standard_normal((_BLOCK_ROWS, self._width)).tolist())
            return next(self._rows)


class ImuModel:
    """Gyro = true rate + bias + noise; accel = specific force + bias + noise; biases random-walk.

    The turn-on biases are drawn once; each sample then steps them by `rw * sqrt(dt)` normals,
    dt from the timestamps, so the bias spread grows as sqrt(t) whatever the sampling rate.

    Injected GARBAGE, WRONG and DRIFT add to a device's reading, with the magnitudes of
    `gyro_fault` / `accel_fault` (`ImuFault`, SYS_FAIL_*): GARBAGE white noise from `fault_noise`,
    a stream of its own drawn only while some device is garbage (so the sensor noise, and a
    healthy flight, are what they were); WRONG a constant bias on every axis; DRIFT a bias on
    every axis growing linearly from the first sample after the injection (zero there).
    """

    def __init__(self, noise: NormalStream, gyro_noise_radps: float, gyro_bias_rw: float,
                 gyro_bias0_radps: float, accel_noise_mps2: float, accel_bias_rw: float,
                 accel_bias0_mps2: float, fault_noise: NormalStream | None = None):
        self._noise = noise
        self._fault_noise = fault_noise
        self.gyro_fault = self.accel_fault = ImuFault(0.0, 0.0, 0.0)
        self._gyro_drift_from_us: int | None = None  # the first sample of an injected DRIFT
        self._accel_drift_from_us: int | None = None
        self.set_noise(gyro_noise_radps, gyro_bias_rw, accel_noise_mps2, accel_bias_rw)
        first = noise.row()
        self.gyro_bias_radps = [gyro_bias0_radps * n for n in first[:3]]
        self.accel_bias_mps2 = [accel_bias0_mps2 * n for n in first[3:6]]
        self._last_us: int | None = None
        self.gyro_failed = self.accel_failed = False
        self._gyro_injected = self._accel_injected = Injected.OK
        self._last_gyro = self._last_accel = None  # the last reading each device delivered
        # when each device last delivered a reading (None: never), for the driver's health checks
        self.gyro_data_us: int | None = None
        self.accel_data_us: int | None = None

    def set_noise(self, gyro_noise_radps: float, gyro_bias_rw: float, accel_noise_mps2: float,
                  accel_bias_rw: float) -> None:
        self._gyro_sd, self._gyro_rw = gyro_noise_radps, gyro_bias_rw
        self._acc_sd, self._acc_rw = accel_noise_mps2, accel_bias_rw
        self._dt_us = 0  # the random-walk steps are worked out again at the next sample
        self._gyro_step = self._acc_step = 0.0

    @property
    def gyro_injected(self) -> Injected:
        return self._gyro_injected

    @gyro_injected.setter
    def gyro_injected(self, failure: Injected) -> None:
        self._gyro_injected, self._gyro_drift_from_us = failure, None  # a new drift starts from zero

    @property
    def accel_injected(self) -> Injected:
        return self._accel_injected

    @accel_injected.setter
    def accel_injected(self, failure: Injected) -> None:
        self._accel_injected, self._accel_drift_from_us = failure, None

    def sample(self, truth: VehicleState, specific_force_frd_mps2, timestamp_us: int) -> SensorImu | None:
        """One reading at `timestamp_us` (at the firmware's IMU rate: the row is unpacked into locals,
        as indexing it twelve times costs more than the arithmetic); None while a device has failed."""
        n0, n1, n2, n3, n4, n5, n6, n7, n8, n9, n10, n11 = self._noise.row()
        bg, ba = self.gyro_bias_radps, self.accel_bias_mps2
        if self._last_us is not None:
            dt_us = timestamp_us - self._last_us
            if dt_us != self._dt_us:  # sqrt only when the period changes
                self._dt_us = dt_us
                root_dt = math.sqrt(max(dt_us, 0) * 1e-6)
                self._gyro_step, self._acc_step = self._gyro_rw * root_dt, self._acc_rw * root_dt
            gs, as_ = self._gyro_step, self._acc_step
            bg[0] += gs * n6
            bg[1] += gs * n7
            bg[2] += gs * n8
            ba[0] += as_ * n9
            ba[1] += as_ * n10
            ba[2] += as_ * n11
        self._last_us = timestamp_us
        gyro_injected, accel_injected = self._gyro_injected, self._accel_injected
        gyro_off = self.gyro_failed or gyro_injected is Injected.OFF
        accel_off = self.accel_failed or accel_injected is Injected.OFF
        if not gyro_off:
            self.gyro_data_us = timestamp_us
        if not accel_off:
            self.accel_data_us = timestamp_us
        if gyro_off or accel_off:
            return None
        wx, wy, wz = truth.rate_frd_radps
        fx, fy, fz = specific_force_frd_mps2
        sg, sa = self._gyro_sd, self._acc_sd
        gyro = (wx + bg[0] + sg * n0, wy + bg[1] + sg * n1, wz + bg[2] + sg * n2)
        accel = (fx + ba[0] + sa * n3, fy + ba[1] + sa * n4, fz + ba[2] + sa * n5)
        if gyro_injected is not Injected.OK or accel_injected is not Injected.OK:
            garbage = (self._fault_noise.row() if Injected.GARBAGE in (gyro_injected, accel_injected)
                       else None)
            if gyro_injected is Injected.DRIFT and self._gyro_drift_from_us is None:
                self._gyro_drift_from_us = timestamp_us
            if accel_injected is Injected.DRIFT and self._accel_drift_from_us is None:
                self._accel_drift_from_us = timestamp_us
            gyro = _injected_reading(gyro_injected, gyro, self._last_gyro, self.gyro_fault, garbage, 0,
                                     self._gyro_drift_from_us, timestamp_us)
            accel = _injected_reading(accel_injected, accel, self._last_accel, self.accel_fault, garbage, 3,
                                      self._accel_drift_from_us, timestamp_us)
        self._last_gyro, self._last_accel = gyro, accel
        return SensorImu(timestamp_us, gyro, accel)


@dataclasses.dataclass(frozen=True)
class ImuFault:
    """The magnitudes of one IMU device's injected failures (SYS_FAIL_G_* or SYS_FAIL_A_*), in its
    unit (rad/s, m/s^2): GARBAGE's noise 1-sigma, WRONG's bias, DRIFT's growth per second."""

    noise: float
    bias: float
    drift_per_s: float


def _injected_reading(failure: Injected, reading, last, fault: ImuFault, garbage, first: int,
                      drift_from_us: int | None, timestamp_us: int):
    """One device's reading under `failure`: STUCK repeats `last` (once there is one), DRIFT grows
    from `drift_from_us`, the rest as `_corrupted` makes them."""
    if failure is Injected.STUCK and last is not None:
        return last
    drift_us = timestamp_us - drift_from_us if failure is Injected.DRIFT else 0
    return _corrupted(failure, reading, fault, garbage, first, drift_us)


def _corrupted(failure: Injected, reading, fault: ImuFault, garbage, first: int, drift_us: int):
    """`reading` as a device with `failure` (GARBAGE, WRONG or DRIFT; anything else: untouched)
    delivers it: `garbage[first:first + 3]` the normals of a GARBAGE, `drift_us` how long a DRIFT has run."""
    x, y, z = reading
    if failure is Injected.GARBAGE:
        sd = fault.noise
        return x + sd * garbage[first], y + sd * garbage[first + 1], z + sd * garbage[first + 2]
    if failure is Injected.WRONG:
        offset = fault.bias
    elif failure is Injected.DRIFT:
        offset = fault.drift_per_s * drift_us * 1e-6
    else:
        return reading
    return x + offset, y + offset, z + offset


class GpsModel:
    """A receiver with latency: each call stores the truth it is given and returns the newest
    stored fix at least `lag_us` old (None while there is none), stamped with the time it was true.

    The delivered age equals the lag exactly when the lag is a whole number of call periods (the
    default 100 ms at 10 Hz); otherwise it rounds up to the next call. Noise is added in metres,
    then the NED position of O becomes lat/lon/alt through `LocalProjection(home)`.
    """

    def __init__(self, noise: NormalStream, home: GeodeticPoint, lag_us: int, horizontal_noise_m: float,
                 vertical_noise_m: float, velocity_noise_mps: float):
        self._noise = noise
        self._projection = LocalProjection(home)
        self.lag_us = lag_us  # live: a longer lag holds the stored truths longer, a shorter one releases them
        self.set_noise(horizontal_noise_m, vertical_noise_m, velocity_noise_mps)
        self._pending: list[tuple[int, VehicleState]] = []  # (sample time, truth), oldest first
        self.failed = False
        self.injected = Injected.OK
        self._last_fix: SensorGps | None = None  # the last fix delivered
        self.glitch_ne_m = (0.0, 0.0)

    def set_noise(self, horizontal_noise_m: float, vertical_noise_m: float, velocity_noise_mps: float) -> None:
        self._sd_h, self._sd_v, self._sd_vel = horizontal_noise_m, vertical_noise_m, velocity_noise_mps

    def sample(self, truth: VehicleState, timestamp_us: int) -> SensorGps | None:
        pending = self._pending
        pending.append((timestamp_us, truth))
        due_us = timestamp_us - self.lag_us
        ready = 0
        while ready < len(pending) and pending[ready][0] <= due_us:
            ready += 1
        if ready == 0:
            return None
        fix_us, fix = pending[ready - 1]
        del pending[:ready]
        n = self._noise.row()
        injected = self.injected
        if injected is Injected.OFF:
            return None
        if injected is Injected.STUCK and self._last_fix is not None:
            self._last_fix = dataclasses.replace(self._last_fix, timestamp_us=fix_us)
            return self._last_fix
        if self.failed:
            self._last_fix = SensorGps(fix_us, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), GPS_NO_FIX, NO_FIX_ACCURACY_M,
                                       NO_FIX_ACCURACY_M, 0, NO_FIX_SPEED_ACCURACY_MPS)
            return self._last_fix
        north, east, down = fix.position_ned_m
        glitch_n, glitch_e = self.glitch_ne_m
        point = self._projection.to_geodetic(north + glitch_n + self._sd_h * n[0], east + glitch_e + self._sd_h * n[1],
                                             down + self._sd_v * n[2])
        vn, ve, vd = fix.velocity_ned_mps
        sv = self._sd_vel
        lat, lon, alt = point.lat_deg, point.lon_deg, point.alt_m
        velocity = (vn + sv * n[3], ve + sv * n[4], vd + sv * n[5])
        if injected is Injected.WRONG:
            lat, lon, alt = lat + WRONG_GPS_OFFSET_DEG, lon + WRONG_GPS_OFFSET_DEG, alt + WRONG_GPS_OFFSET_ALT_M
            velocity = tuple(v + dv for v, dv in zip(velocity, WRONG_GPS_OFFSET_VEL_NED_MPS))
        self._last_fix = SensorGps(fix_us, lat, lon, alt, velocity, 3, self._sd_h, self._sd_v, GPS_SATELLITES, sv)
        return self._last_fix


class BaroModel:
    """Static pressure of the ISA at O's altitude (home altitude - down), plus noise.

    The noise is specified as altitude at home and applied in pascals (a sensor's noise is a
    pressure); the scale is the local slope dp/dh of the atmosphere at the home altitude.
    """

    def __init__(self, noise: NormalStream, home: GeodeticPoint, noise_m: float):
        self._noise = noise
        self._home_alt_m = home.alt_m
        self._slope_pa_per_m = pressure_from_altitude_pa(home.alt_m - 0.5) - pressure_from_altitude_pa(home.alt_m + 0.5)
        self.set_noise(noise_m)
        self.failed = False
        self.injected = Injected.OK
        self._last: SensorBaro | None = None  # the last reading delivered
        self.glitch_m = 0.0

    def set_noise(self, noise_m: float) -> None:
        self.noise_pa = noise_m * self._slope_pa_per_m

    def sample(self, truth: VehicleState, timestamp_us: int) -> SensorBaro | None:
        noise = self._noise.row()[0]
        if self.failed or self.injected is Injected.OFF:
            return None
        if self.injected is Injected.STUCK and self._last is not None:
            self._last = SensorBaro(timestamp_us, self._last.pressure_pa, self._last.temperature_degc)
            return self._last
        alt_m = self._home_alt_m - truth.position_ned_m[2]
        self._last = SensorBaro(timestamp_us, pressure_from_altitude_pa(alt_m + self.glitch_m) + self.noise_pa * noise,
                                temperature_at_altitude_degc(alt_m))
        return self._last


class MagModel:
    """A constant earth field in NED, rotated into body FRD by the true attitude, plus noise."""

    def __init__(self, noise: NormalStream, noise_gauss: float, field_ned_gauss=EARTH_FIELD_NED_GAUSS):
        self._noise = noise
        self.set_noise(noise_gauss)
        self.field_ned_gauss = tuple(field_ned_gauss)
        self.failed = False
        self.injected = Injected.OK
        self._last: SensorMag | None = None  # the last reading delivered

    def set_noise(self, noise_gauss: float) -> None:
        self._sd = noise_gauss

    def sample(self, truth: VehicleState, timestamp_us: int) -> SensorMag | None:
        n, sd = self._noise.row(), self._sd
        if self.failed or self.injected is Injected.OFF:
            return None
        if self.injected is Injected.STUCK and self._last is not None:
            self._last = SensorMag(timestamp_us, self._last.field_frd_gauss)
            return self._last
        bx, by, bz = rotate_ned_to_body(*truth.q, *self.field_ned_gauss)
        self._last = SensorMag(timestamp_us, (bx + sd * n[0], by + sd * n[1], bz + sd * n[2]))
        return self._last


class ArmEncoderModel:
    """The two arm encoders: true displacement and rate, plus noise."""

    def __init__(self, noise: NormalStream, displacement_noise_m: float, velocity_noise_mps: float):
        self._noise = noise
        self.set_noise(displacement_noise_m, velocity_noise_mps)
        self.failed = False

    def set_noise(self, displacement_noise_m: float, velocity_noise_mps: float) -> None:
        self._sd_x, self._sd_v = displacement_noise_m, velocity_noise_mps

    def sample(self, truth: ArmState, timestamp_us: int) -> ArmState | None:
        n, sx, sv = self._noise.row(), self._sd_x, self._sd_v
        if self.failed:
            return None
        (dx, dy), (vx, vy) = truth.displacement_m, truth.velocity_mps
        return ArmState(timestamp_us, (dx + sx * n[0], dy + sx * n[1]), (vx + sv * n[2], vy + sv * n[3]))


class SensorSuite:
    """Every sensor of the board, built from the SIM_ parameters, a home point and one seed."""

    def __init__(self, values: dict[str, float], home: GeodeticPoint, seed: int):
        self.imu = ImuModel(NormalStream(seed, 0, 12), values["SIM_GYRO_NOISE"], values["SIM_GYRO_BIAS_RW"],
                            values["SIM_GYRO_BIAS0"], values["SIM_ACC_NOISE"], values["SIM_ACC_BIAS_RW"],
                            values["SIM_ACC_BIAS0"], fault_noise=NormalStream(seed, IMU_FAULT_STREAM, 6))
        self.gps = GpsModel(NormalStream(seed, 1, 6), home, round(values["SIM_GPS_LAG_MS"] * 1000.0),
                            values["SIM_GPS_XY_NOISE"], values["SIM_GPS_Z_NOISE"], values["SIM_GPS_V_NOISE"])
        self.baro = BaroModel(NormalStream(seed, 2, 1), home, values["SIM_BARO_NOISE"])
        self.mag = MagModel(NormalStream(seed, 3, 3), values["SIM_MAG_NOISE"])
        self.encoders = ArmEncoderModel(NormalStream(seed, 4, 4), values["SIM_ENC_NOISE"], values["SIM_ENC_V_NOISE"])
        self.set_params(values)

    def set_params(self, values: dict[str, float]) -> None:
        """Re-read the noise levels, the GPS lag and the faults (live: each noise scales the same
        stream of normals, so a seed's draws stay the seed's; the turn-on biases are drawn at boot)."""
        self.imu.set_noise(values["SIM_GYRO_NOISE"], values["SIM_GYRO_BIAS_RW"], values["SIM_ACC_NOISE"],
                           values["SIM_ACC_BIAS_RW"])
        self.gps.lag_us = round(values["SIM_GPS_LAG_MS"] * 1000.0)
        self.gps.set_noise(values["SIM_GPS_XY_NOISE"], values["SIM_GPS_Z_NOISE"], values["SIM_GPS_V_NOISE"])
        self.baro.set_noise(values["SIM_BARO_NOISE"])
        self.mag.set_noise(values["SIM_MAG_NOISE"])
        self.encoders.set_noise(values["SIM_ENC_NOISE"], values["SIM_ENC_V_NOISE"])
        self.imu.gyro_failed = values["SIM_GYRO_FAIL"] >= 0.5
        self.imu.accel_failed = values["SIM_ACC_FAIL"] >= 0.5
        self.gps.failed = values["SIM_GPS_FAIL"] >= 0.5
        self.gps.glitch_ne_m = (values["SIM_GPS_GLITCH_N"], values["SIM_GPS_GLITCH_E"])
        self.baro.failed = values["SIM_BARO_FAIL"] >= 0.5
        self.baro.glitch_m = values["SIM_BARO_GLITCH"]
        self.mag.failed = values["SIM_MAG_FAIL"] >= 0.5
        self.encoders.failed = values["SIM_ENC_FAIL"] >= 0.5
