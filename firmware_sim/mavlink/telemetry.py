"""Telemetry messages built from the firmware's topics (one builder per message id).

Units are converted here and only here: the bus carries SI units and integer microseconds;
MAVLink wants milliseconds since boot, degE7, millimetres, centimetres per second, centidegrees.
"""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.setpoint_targets import attitude_target, position_target_global_int, position_target_local_ned
from firmware_sim.mavlink.streams import NAMED_VALUES_ID
from slidequad_fc.atmosphere import altitude_from_pressure_m
from slidequad_fc.frames import GRAVITY_MPS2, rotate_body_to_ned
from slidequad_fc.geodesy import LocalProjection
from slidequad_fc.geofence import FenceKind
from slidequad_fc.land_detector import LandedState
from slidequad_fc.messages import HealthComponent, VehicleState
from slidequad_fc.setpoints import AttitudeTarget, PositionTarget

UINT16_MAX = 0xFFFF
UINT32_MAX = 0xFFFFFFFF
UINT8_MAX = 0xFF
GPS_SILENT_US = 1_000_000  # PX4: GPS_RAW_INT says "no GPS" once no fix has come for a second
MILLI_G_PER_MPS2 = 1000.0 / GRAVITY_MPS2
# HIGHRES_IMU.fields_updated: accelerometer and gyro (bits 0-5), magnetometer (6-8), baro absolute
# pressure, pressure altitude and temperature (9, 11, 12); no differential pressure (10)
HIGHRES_IMU_ACCEL_GYRO, HIGHRES_IMU_MAG, HIGHRES_IMU_BARO = 0x3F, 0x1C0, 0x1A00
# SYS_STATUS bits of each health component, as PX4 maps its health report (the arm encoders have none)
HEALTH_BITS = {
    HealthComponent.GYRO: mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO,
    HealthComponent.ACCEL: mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
    HealthComponent.MAG: mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG,
    HealthComponent.BARO: mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
    HealthComponent.GPS: mavlink.MAV_SYS_STATUS_SENSOR_GPS,
    HealthComponent.ATTITUDE_ESTIMATE: (mavlink.MAV_SYS_STATUS_AHRS
                                        | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION),
    HealthComponent.POSITION_ESTIMATE: mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL,
}
# the loops that run only armed: present always, enabled while armed (ArduPilot's sense of enabled)
ARMED_LOOPS = (mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
               | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
BATTERY = mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
MAV_LANDED_STATE = {LandedState.ON_GROUND: mavlink.MAV_LANDED_STATE_ON_GROUND,
                    LandedState.IN_AIR: mavlink.MAV_LANDED_STATE_IN_AIR,
                    LandedState.TAKEOFF: mavlink.MAV_LANDED_STATE_TAKEOFF,
                    LandedState.LANDING: mavlink.MAV_LANDED_STATE_LANDING}

# NAMED_VALUE_FLOAT names (<= 10 chars): this airframe's shape, for any GCS that plots named values,
# and the measured rotor speeds [rad/s]
NAMED_VALUES = ("ARM_DX", "ARM_DY", "COG_X", "COG_Y", "COG_Z", "J_XX", "J_YY", "J_ZZ", "J_XY", "W1", "W2", "W3", "W4")
_NAMED_VALUE_IDS = tuple(name.encode() for name in NAMED_VALUES)
ACTUATOR_SLOTS = 32  # ACTUATOR_OUTPUT_STATUS.actuator


def time_boot_ms(now_us: int) -> int:
    return (now_us // 1000) & 0xFFFFFFFF


def deg_e7(value_deg: float) -> int:
    return int(round(value_deg * 1e7))


def cdeg_heading(yaw_rad: float) -> int:
    return int(round(math.degrees(yaw_rad) % 360.0 * 100.0)) % 36000


def _clamp_int16(value: float) -> int:
    return max(-32768, min(32767, int(round(value))))


def _int16(value: float) -> int:
    """A float as PX4 stores it into an int16 field (truncated towards zero), kept in range."""
    return max(-32768, min(32767, int(value)))


def _uint32_mm(value_m: float) -> int:
    return max(0, min(UINT32_MAX, int(round(value_m * 1000.0))))


def estimator_flags(status) -> int:
    """ESTIMATOR_STATUS_FLAGS from the EKF's status, PX4's mapping (get_ekf_soln_status): the
    velocity and relative horizontal position flags are the local position's validity, the
    vertical ones height aiding, the predicted ones GPS position aiding whatever the attitude;
    CONST_POS_MODE (the spec's: not using external measurements) a valid attitude with no
    horizontal aiding; GPS_GLITCH a component of the last fix beyond its gate."""
    flags = 0
    if status.attitude_valid:
        flags |= mavlink.ESTIMATOR_ATTITUDE
        if not (status.position_valid or status.velocity_valid):
            flags |= mavlink.ESTIMATOR_CONST_POS_MODE
    if status.velocity_valid:
        flags |= mavlink.ESTIMATOR_VELOCITY_HORIZ
    if status.position_valid:
        flags |= mavlink.ESTIMATOR_POS_HORIZ_REL | mavlink.ESTIMATOR_POS_HORIZ_ABS
    if status.height_aided:
        flags |= mavlink.ESTIMATOR_VELOCITY_VERT | mavlink.ESTIMATOR_POS_VERT_ABS
    if status.gps_fused:
        flags |= mavlink.ESTIMATOR_PRED_POS_HORIZ_REL | mavlink.ESTIMATOR_PRED_POS_HORIZ_ABS
    if status.gps_glitch:
        flags |= mavlink.ESTIMATOR_GPS_GLITCH
    return flags


def _nan_max(a: float, b: float) -> float:
    """The larger of two ratios, ignoring a NaN (not measured) one; NaN when both are."""
    return b if math.isnan(a) else a if math.isnan(b) else max(a, b)


class TelemetryBuilder:
    """Builds each streamed message from the latest firmware state; None when it has nothing yet."""

    def __init__(self, firmware, mission_server, profile, origin_projection: LocalProjection):
        self.firmware = firmware
        self.mission_server = mission_server
        self.profile = profile
        self.projection = origin_projection
        self._unix_offset_us = int(time.time() * 1e6)  # SYSTEM_TIME: wall clock at boot + time since boot
        self.builders = {
            mavlink.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            mavlink.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            mavlink.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: self.gps_global_origin,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            mavlink.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            mavlink.MAVLINK_MSG_ID_ESTIMATOR_STATUS: self.estimator_status,
            mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: self.actuator_output_status,
            NAMED_VALUES_ID: self.named_value,
            mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self.position_target_local_ned,
            mavlink.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: self.position_target_global_int,
            mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET: self.attitude_target,
            mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION: self.hil_state_quaternion,
            mavlink.MAVLINK_MSG_ID_SCALED_IMU: self.scaled_imu,
            mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: self.highres_imu,
            mavlink.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS: self.orbit_execution_status,
            mavlink.MAVLINK_MSG_ID_AUTOPILOT_STATE_FOR_GIMBAL_DEVICE: self.autopilot_state_for_gimbal_device,
            mavlink.MAVLINK_MSG_ID_FENCE_STATUS: self.fence_status,
        }
        # the magnetometer and barometer samples the last HIGHRES_IMU carried (its fields_updated)
        self._highres_mag_us = self._highres_baro_us = None

    def build(self, msg_id: int, now_us: int):
        """The message (or list of messages) for `msg_id`, or None."""
        builder = self.builders.get(msg_id)
        return builder(now_us) if builder is not None else None

    # ------------------------------------------------------------------ helpers
    def _state(self) -> VehicleState | None:
        return self.firmware.bus.latest("vehicle_state")

    def base_mode(self) -> int:
        mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED \
            | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        if self.firmware.commander.armed:
            mode |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return mode

    def prearm_ok(self) -> bool:
        """No health check blocks arming and the commander has the estimate it arms on."""
        bus = self.firmware.bus
        status, report = bus.latest("estimator_status"), bus.latest("health_report")
        return bool(report and not report.arming_failures and status and status.attitude_valid
                    and status.velocity_valid and status.position_valid)

    # ------------------------------------------------------------------ builders
    def heartbeat(self, now_us: int):
        commander = self.firmware.commander
        system_status = mavlink.MAV_STATE_ACTIVE if commander.armed else mavlink.MAV_STATE_STANDBY
        if commander.failsafe_active:  # PX4: CRITICAL while a failsafe flies the vehicle
            system_status = mavlink.MAV_STATE_CRITICAL
        return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, self.profile.autopilot, self.base_mode(),
                                                 self.profile.custom_mode(commander.nav_state), system_status, 3)

    def sys_status(self, now_us: int):
        """Present / enabled / health from the health report as PX4 fills them (enabled = present
        or failing: a required sensor that is missing shows enabled and unhealthy); the loops that
        fly only armed are enabled while armed, healthy when their sensor and estimate are (motor
        outputs: unless an arm servo has failed); PREARM_CHECK in the health field only, when arming would pass (PX4)."""
        bus = self.firmware.bus
        report, status = bus.latest("health_report"), bus.latest("estimator_status")
        present = failing = 0
        if report is not None:
            for component, bits in HEALTH_BITS.items():
                if report.present >> component & 1:
                    present |= bits
                if report.failing >> component & 1:
                    failing |= bits
        enabled = present | failing
        healthy = enabled & ~failing
        present |= ARMED_LOOPS | BATTERY
        enabled |= BATTERY | (ARMED_LOOPS if self.firmware.commander.armed else 0)
        healthy |= BATTERY
        if report is None or not report.failing >> HealthComponent.ARM_SERVOS & 1:  # a failed arm servo: unhealthy
            healthy |= mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        if report is not None and not report.failing >> HealthComponent.GYRO & 1:
            healthy |= mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        if status is not None and status.attitude_valid:
            healthy |= mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
        if status is not None and status.height_aided:
            healthy |= mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        if self.prearm_ok():
            healthy |= PREARM
        fence = self.firmware.commander.ardupilot_fence
        if fence is not None:  # ArduPilot: healthy unless breached, present and enabled as AC_Fence says
            present |= mavlink.MAV_SYS_STATUS_GEOFENCE if fence.present else 0
            enabled |= mavlink.MAV_SYS_STATUS_GEOFENCE if fence.reports_enabled else 0
            healthy |= mavlink.MAV_SYS_STATUS_GEOFENCE if not (fence.present and fence.breaches) else 0
        battery = bus.latest("battery")
        volts_mv = int(battery.voltage_v * 1000) if battery else UINT16_MAX
        current_ca = int(battery.current_a * 100) if battery else -1
        remaining = int(round(battery.remaining_fraction * 100)) if battery else -1
        return mavlink.MAVLink_sys_status_message(present, enabled, healthy, self.firmware.cpu_load_permille(),
                                                  volts_mv, current_ca, remaining, 0, 0, 0, 0, 0, 0)

    def attitude(self, now_us: int):
        s = self._state()
        if s is None:
            return None
        return mavlink.MAVLink_attitude_message(time_boot_ms(now_us), s.roll_rad, s.pitch_rad, s.yaw_rad,
                                                *s.rate_frd_radps)

    def attitude_quaternion(self, now_us: int):
        s = self._state()
        if s is None:
            return None
        return mavlink.MAVLink_attitude_quaternion_message(time_boot_ms(now_us), *s.q, *s.rate_frd_radps,
                                                           [0.0, 0.0, 0.0, 0.0])

    def local_position_ned(self, now_us: int):
        s = self._state()
        if s is None:
            return None
        return mavlink.MAVLink_local_position_ned_message(time_boot_ms(now_us), *s.position_ned_m,
                                                          *s.velocity_ned_mps)

    def global_position_int(self, now_us: int):
        s = self._state()
        if s is None:
            return None
        point = self.projection.to_geodetic(*s.position_ned_m)
        home = self.firmware.commander.home
        relative_m = point.alt_m - (home.alt_amsl_m if home else self.projection.origin.alt_m)
        vn, ve, vd = s.velocity_ned_mps
        return mavlink.MAVLink_global_position_int_message(
            time_boot_ms(now_us), deg_e7(point.lat_deg), deg_e7(point.lon_deg), int(round(point.alt_m * 1000)),
            int(round(relative_m * 1000)), _clamp_int16(vn * 100), _clamp_int16(ve * 100), _clamp_int16(vd * 100),
            cdeg_heading(s.yaw_rad))

    def gps_raw_int(self, now_us: int):
        """The GPS driver's last fix; once the receiver has been silent for GPS_SILENT_US, PX4's
        "no GPS" report instead (fix type NO_GPS, accuracies, speed and course unknown)."""
        gps = self.firmware.bus.latest("sensor_gps")
        if gps is None:
            return None
        if now_us - gps.timestamp_us > GPS_SILENT_US:
            return mavlink.MAVLink_gps_raw_int_message(0, mavlink.GPS_FIX_TYPE_NO_GPS, 0, 0, 0, UINT16_MAX, UINT16_MAX,
                                                       UINT16_MAX, UINT16_MAX, UINT8_MAX)
        vn, ve, _ = gps.velocity_ned_mps
        ground_speed = math.hypot(vn, ve)
        cog = cdeg_heading(math.atan2(ve, vn)) if ground_speed > 0.2 else UINT16_MAX
        alt_mm = int(round(gps.alt_amsl_m * 1000))
        # the extensions as PX4 fills them from its sensor_gps: the ellipsoid altitude is the AMSL one
        # (no geoid model, as in PX4 SITL), the accuracies in mm and mm/s; no heading from this
        # receiver, so yaw 0 ("not provided") and hdg_acc 0
        return mavlink.MAVLink_gps_raw_int_message(
            gps.timestamp_us, gps.fix_type, deg_e7(gps.lat_deg), deg_e7(gps.lon_deg), alt_mm,
            min(UINT16_MAX - 1, int(gps.eph_m * 100)), min(UINT16_MAX - 1, int(gps.epv_m * 100)),
            int(round(ground_speed * 100)), cog, gps.satellites_visible, alt_ellipsoid=alt_mm,
            h_acc=_uint32_mm(gps.eph_m), v_acc=_uint32_mm(gps.epv_m), vel_acc=_uint32_mm(gps.speed_accuracy_mps),
            hdg_acc=0, yaw=0)

    def gps_global_origin(self, now_us: int):
        origin = self.projection.origin
        return mavlink.MAVLink_gps_global_origin_message(deg_e7(origin.lat_deg), deg_e7(origin.lon_deg),
                                                         int(round(origin.alt_m * 1000)), now_us)

    def home_position(self, now_us: int):
        home = self.firmware.commander.home
        if home is None:
            return None
        half = 0.5 * home.yaw_rad
        return mavlink.MAVLink_home_position_message(
            deg_e7(home.lat_deg), deg_e7(home.lon_deg), int(round(home.alt_amsl_m * 1000)), *home.position_ned_m,
            [math.cos(half), 0.0, 0.0, math.sin(half)], 0.0, 0.0, 0.0, now_us)

    def extended_sys_state(self, now_us: int):
        return mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_UNDEFINED,
                                                          MAV_LANDED_STATE[self.firmware.commander.landed_state])

    def vfr_hud(self, now_us: int):
        s = self._state()
        if s is None:
            return None
        vn, ve, vd = s.velocity_ned_mps
        speed = math.hypot(vn, ve)
        alt_m = self.projection.origin.alt_m - s.position_ned_m[2]  # AMSL, as in GLOBAL_POSITION_INT
        return mavlink.MAVLink_vfr_hud_message(speed, speed, int(round(math.degrees(s.yaw_rad))) % 360,
                                               self.firmware.throttle_percent(), alt_m, -vd)

    def battery_status(self, now_us: int):
        battery = self.firmware.bus.latest("battery")
        if battery is None:
            return None
        cells = self.firmware.battery.cells
        cell_mv = int(battery.voltage_v * 1000 / cells)
        voltages = [cell_mv] * cells + [UINT16_MAX] * (10 - cells)
        return mavlink.MAVLink_battery_status_message(
            0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 32767, voltages[:10],
            int(battery.current_a * 100), int(battery.consumed_mah), -1,
            int(round(battery.remaining_fraction * 100)))

    def autopilot_state_for_gimbal_device(self, now_us: int):
        """What a gimbal device stabilises with, as PX4's gimbal link streams it (to every gimbal:
        targets 0): the attitude, the NED velocity, the estimator's flags, on the ground or in the
        air (taking off and landing count as in the air). No yaw-rate feed-forward or NED yaw rate
        is published: NaN, the spec's "ignore" / "unknown"."""
        s = self._state()
        if s is None:
            return None
        status = self.firmware.bus.latest("estimator_status")
        landed = self.firmware.commander.landed_state == LandedState.ON_GROUND
        return mavlink.MAVLink_autopilot_state_for_gimbal_device_message(
            0, 0, now_us, s.q, 0, *s.velocity_ned_mps, 0, math.nan, estimator_flags(status) if status else 0,
            mavlink.MAV_LANDED_STATE_ON_GROUND if landed else mavlink.MAV_LANDED_STATE_IN_AIR, math.nan)

    def system_time(self, now_us: int):
        return mavlink.MAVLink_system_time_message(self._unix_offset_us + now_us, time_boot_ms(now_us))

    def mission_current(self, now_us: int):
        return self.mission_server.current_message()

    def estimator_status(self, now_us: int):
        """The EKF's test ratios, accuracies and solution flags, as PX4 sends them. No range finder
        and no airspeed sensor: hagl_ratio and tas_ratio are NaN (no such source)."""
        status = self.firmware.bus.latest("estimator_status")
        if status is None:
            return None
        return mavlink.MAVLink_estimator_status_message(
            status.timestamp_us, estimator_flags(status), _nan_max(status.vel_horiz_ratio, status.vel_vert_ratio),
            status.pos_horiz_ratio, status.pos_vert_ratio, status.mag_ratio, math.nan, math.nan,
            status.pos_horiz_accuracy_m, status.pos_vert_accuracy_m)

    def actuator_output_status(self, now_us: int):
        """PX4: each output's pulse width [us] (`Firmware.output_pulse_widths_us`), `active` the
        number of outputs. The other profiles: rotor speeds [rad/s] in actuator 0-3 and arm
        displacements [m] in 4-5 (measured), `active` a mask of the six."""
        if self.profile.autopilot == mavlink.MAV_AUTOPILOT_PX4:
            pulses = self.firmware.output_pulse_widths_us()
            if pulses is None:
                return None
            return mavlink.MAVLink_actuator_output_status_message(
                now_us, len(pulses), [*pulses, *[0.0] * (ACTUATOR_SLOTS - len(pulses))])
        truth = self.firmware.latest_truth
        if truth is None:
            return None
        values = [*truth.rotor_speed_radps, *truth.arm.displacement_m]
        active = (1 << len(values)) - 1
        values += [0.0] * (ACTUATOR_SLOTS - len(values))
        return mavlink.MAVLink_actuator_output_status_message(now_us, active, values)

    def hil_state_quaternion(self, now_us: int):
        """The plant's ground truth (`vehicle_state_groundtruth`), as PX4 SITL streams it for
        MAVSDK's `ground_truth()`: attitude, body rates, position (degE7, mm AMSL from the
        firmware's origin), velocity NED [cm/s]; the airspeeds are the ground speed (the simulated
        air is still); the acceleration is the NED one [mG], from the accelerometer's view of the
        same sample (PX4 puts its estimate's m/s^2 there unconverted; the spec's unit is mG)."""
        s = self.firmware.bus.latest("vehicle_state_groundtruth")
        truth = self.firmware.latest_truth
        if s is None or truth is None:
            return None
        point = self.projection.to_geodetic(*s.position_ned_m)
        vn, ve, vd = s.velocity_ned_mps
        speed_cm = min(UINT16_MAX, int(round(math.sqrt(vn * vn + ve * ve + vd * vd) * 100)))
        an, ae, ad = rotate_body_to_ned(*s.q, *truth.specific_force_frd_mps2)
        ad += GRAVITY_MPS2
        return mavlink.MAVLink_hil_state_quaternion_message(
            s.timestamp_us, list(s.q), *s.rate_frd_radps, deg_e7(point.lat_deg), deg_e7(point.lon_deg),
            int(round(point.alt_m * 1000)), _clamp_int16(vn * 100), _clamp_int16(ve * 100), _clamp_int16(vd * 100),
            speed_cm, speed_cm, _clamp_int16(an * MILLI_G_PER_MPS2), _clamp_int16(ae * MILLI_G_PER_MPS2),
            _clamp_int16(ad * MILLI_G_PER_MPS2))

    def scaled_imu(self, now_us: int):
        """The IMU driver's last sample (`sensor_imu`, not truth) in mG and mrad/s and the
        magnetometer's in mGauss, truncated as PX4 stores them; the IMU has no temperature sensor
        (0, the spec's "not provided")."""
        bus = self.firmware.bus
        imu, mag = bus.latest("sensor_imu"), bus.latest("sensor_mag")
        if imu is None and mag is None:
            return None
        acc = [_int16(a * MILLI_G_PER_MPS2) for a in imu.accel_frd_mps2] if imu else [0, 0, 0]
        gyro = [_int16(w * 1000.0) for w in imu.gyro_frd_radps] if imu else [0, 0, 0]
        field = [_int16(b * 1000.0) for b in mag.field_frd_gauss] if mag else [0, 0, 0]
        boot_ms = time_boot_ms(imu.timestamp_us if imu else mag.timestamp_us)
        return mavlink.MAVLink_scaled_imu_message(boot_ms, *acc, *gyro, *field, 0)

    def highres_imu(self, now_us: int):
        """The IMU, magnetometer and barometer drivers' last samples in SI units (pressure in hPa,
        the barometric altitude from the ISA); fields_updated marks the magnetometer and the
        barometer when they have a sample the previous HIGHRES_IMU did not carry. PX4 takes the
        estimator's bias estimates off the IMU; this one sends the driver's data as measured."""
        bus = self.firmware.bus
        imu = bus.latest("sensor_imu")
        if imu is None:
            return None
        mag, baro = bus.latest("sensor_mag"), bus.latest("sensor_baro")
        updated = HIGHRES_IMU_ACCEL_GYRO
        field = mag.field_frd_gauss if mag else (0.0, 0.0, 0.0)
        if mag is not None and mag.timestamp_us != self._highres_mag_us:
            updated |= HIGHRES_IMU_MAG
            self._highres_mag_us = mag.timestamp_us
        pressure_hpa = pressure_alt_m = temperature = 0.0
        if baro is not None:
            pressure_hpa, temperature = baro.pressure_pa * 0.01, baro.temperature_degc
            pressure_alt_m = altitude_from_pressure_m(baro.pressure_pa)
            if baro.timestamp_us != self._highres_baro_us:
                updated |= HIGHRES_IMU_BARO
                self._highres_baro_us = baro.timestamp_us
        return mavlink.MAVLink_highres_imu_message(imu.timestamp_us, *imu.accel_frd_mps2, *imu.gyro_frd_radps,
                                                   *field, pressure_hpa, 0.0, pressure_alt_m, temperature, updated)

    def named_value(self, now_us: int):
        """All of NAMED_VALUES at once: the arm encoders, the live mass properties, the rotor speeds."""
        bus = self.firmware.bus
        arm, mass, truth = bus.latest("arm_state"), bus.latest("mass_properties"), self.firmware.latest_truth
        if arm is None or mass is None or truth is None:
            return None
        values = (*arm.displacement_m, *mass.cog_m, *mass.inertia_kg_m2[:4], *truth.rotor_speed_radps)
        boot_ms = time_boot_ms(now_us)
        message = mavlink.MAVLink_named_value_float_message
        return [message(boot_ms, name, value) for name, value in zip(_NAMED_VALUE_IDS, values)]

    # ------------------------------------------------------------------ what the vehicle flies
    def _position_target(self) -> PositionTarget | None:
        """The external target flown now, else the mode's own trajectory setpoint (PX4 reports its
        position setpoint whatever the mode)."""
        commander = self.firmware.commander
        target = commander.target
        if isinstance(target, PositionTarget) or not commander.armed:
            return target if commander.armed else None
        setpoint = self.firmware.bus.latest("trajectory_setpoint")
        if setpoint is None or isinstance(target, AttitudeTarget):
            return None
        return PositionTarget(setpoint.timestamp_us, setpoint.position_ned_m, setpoint.velocity_ned_mps,
                              setpoint.acceleration_ned_mps2, setpoint.yaw_rad)

    def position_target_local_ned(self, now_us: int):
        return position_target_local_ned(self._position_target(), now_us, self.profile)

    def position_target_global_int(self, now_us: int):
        return position_target_global_int(self._position_target(), self.projection, now_us, self.profile)

    def attitude_target(self, now_us: int):
        target = self.firmware.commander.target
        return attitude_target(target if isinstance(target, AttitudeTarget) else None, now_us, self.profile)

    def fence_status(self, now_us: int):
        """ArduPilot's FENCE_STATUS, while its fence is enabled (PX4 sends none): breached now or not,
        the breaches so far, the last one's kind (MAXALT for the altitude fence, else BOUNDARY) and
        time; no breach mitigation flies here (NONE)."""
        fence = self.firmware.commander.ardupilot_fence
        if fence is None or not fence.enabled:
            return None
        kind = mavlink.FENCE_BREACH_NONE
        if fence.breach_kind:
            kind = mavlink.FENCE_BREACH_MAXALT if fence.breach_kind == FenceKind.ALT_MAX else mavlink.FENCE_BREACH_BOUNDARY
        return mavlink.MAVLink_fence_status_message(int(bool(fence.breaches)), fence.breach_count & 0xFFFF, kind,
                                                    (fence.breach_time_us // 1000) & 0xFFFFFFFF,
                                                    mavlink.FENCE_MITIGATE_NONE)

    def orbit_execution_status(self, now_us: int):
        """While orbiting (else nothing, as PX4 publishes its orbit status only from the Orbit task):
        the signed radius (negative counter-clockwise) and the centre in MAV_FRAME_GLOBAL, x/y degE7
        and z the centre's altitude AMSL."""
        status = self.firmware.commander.orbit_status
        if status is None:
            return None
        center = self.projection.to_geodetic(*status.center_ned_m)
        return mavlink.MAVLink_orbit_execution_status_message(now_us, status.radius_m, mavlink.MAV_FRAME_GLOBAL,
                                                              deg_e7(center.lat_deg), deg_e7(center.lon_deg),
                                                              center.alt_m)
