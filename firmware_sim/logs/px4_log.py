"""What the px4 profile's onboard log holds: PX4's uORB topics, as its logger writes them, from the bus.

The topics Flight Review and PlotJuggler plot, with PX4's topic and field names and units
(vehicle_local_position, vehicle_global_position, vehicle_attitude, vehicle_attitude_setpoint,
vehicle_local_position_setpoint, vehicle_angular_velocity, actuator_outputs, vehicle_status,
battery_status, sensor_combined, sensor_gps), a subset of each message's fields, plus this
airframe's own: `slidequad_arm_state` (the measured arm displacements and speeds),
`slidequad_actuator_command` (the rotor speeds and arm displacements commanded, and the mixer's
roll/pitch/yaw rotor-speed deltas) and `slidequad_mass_properties` (the live CoG, inertia, rotor
lever arms). Each sample is built from
what the bus and the flight code already hold; a topic with a publisher of its own (battery, GPS,
mass properties) is written when it has published anew, the rest at the logger's rate or a
fraction of it (vehicle_status at 5 Hz, as PX4's default logger profile does).
"""

from __future__ import annotations

import math

from firmware_sim.logs.ulog import Format, UlogWriter
from firmware_sim.runtime.outputs import OUTPUT_COUNT
from slidequad_fc.frames import quat_from_euler
from slidequad_fc.geodesy import LocalProjection
from slidequad_fc.modes import NavState

ACTUATOR_OUTPUTS = 16  # actuator_outputs.output[] has 16 slots
STATUS_EVERY = 10      # runs of the logger between vehicle_status samples (5 Hz at 50 Hz)
ARMING_STATE_STANDBY, ARMING_STATE_ARMED = 1, 2  # vehicle_status.arming_state
VEHICLE_TYPE_ROTARY_WING, MAV_TYPE_QUADROTOR = 1, 2
# vehicle_status.nav_state: PX4's NAVIGATION_STATE_* numbers (not the MAVLink custom_mode)
PX4_NAV_STATES = {NavState.ALTCTL: 1, NavState.POSCTL: 2, NavState.MISSION: 3, NavState.HOLD: 4, NavState.RTL: 5,
                  NavState.ACRO: 10, NavState.OFFBOARD: 14, NavState.STABILIZED: 15, NavState.TAKEOFF: 17,
                  NavState.LAND: 18, NavState.FOLLOW_TARGET: 19, NavState.ORBIT: 21,
                  # ArduCopter's holds, flown under the px4 profile only through a mission or the tests
                  NavState.LOITER: 4, NavState.POSHOLD: 2, NavState.BRAKE: 4, NavState.STABILIZE: 15,
                  NavState.ALT_HOLD: 1}


def _f(kind: str, *names: str) -> tuple[tuple[str, str], ...]:
    return tuple((kind, name) for name in names)


T = (("uint64_t", "timestamp"),)
FORMATS = (
    Format("vehicle_attitude", T + _f("uint64_t", "timestamp_sample") + _f("float[4]", "q")),
    Format("vehicle_attitude_setpoint", T + _f("float", "yaw_sp_move_rate") + _f("float[4]", "q_d")
           + _f("float[3]", "thrust_body")),
    Format("vehicle_local_position", T + _f("uint64_t", "timestamp_sample")
           + _f("bool", "xy_valid", "z_valid", "v_xy_valid", "v_z_valid")
           + _f("float", "x", "y", "z", "vx", "vy", "vz", "heading")
           + _f("bool", "xy_global", "z_global") + _f("double", "ref_lat", "ref_lon") + _f("float", "ref_alt")
           + _f("float", "eph", "epv")),
    Format("vehicle_local_position_setpoint", T + _f("float", "x", "y", "z", "yaw", "yawspeed", "vx", "vy", "vz")
           + _f("float[3]", "acceleration")),
    Format("vehicle_global_position", T + _f("uint64_t", "timestamp_sample") + _f("double", "lat", "lon")
           + _f("float", "alt", "eph", "epv")),
    Format("vehicle_angular_velocity", T + _f("uint64_t", "timestamp_sample") + _f("float[3]", "xyz")),
    Format("actuator_outputs", T + _f("uint32_t", "noutputs") + _f(f"float[{ACTUATOR_OUTPUTS}]", "output")),
    Format("vehicle_status", T + _f("uint64_t", "armed_time") + _f("uint8_t", "arming_state", "nav_state")
           + _f("uint64_t", "nav_state_timestamp") + _f("uint8_t", "vehicle_type", "system_type", "system_id")),
    Format("battery_status", T + _f("bool", "connected")
           + _f("float", "voltage_v", "current_a", "discharged_mah", "remaining")),
    Format("sensor_combined", T + _f("float[3]", "gyro_rad") + _f("uint32_t", "gyro_integral_dt")
           + _f("int32_t", "accelerometer_timestamp_relative") + _f("float[3]", "accelerometer_m_s2")
           + _f("uint32_t", "accelerometer_integral_dt")),
    Format("sensor_gps", T + _f("uint64_t", "time_utc_usec") + _f("double", "latitude_deg", "longitude_deg",
                                                                    "altitude_msl_m")
           + _f("float", "eph", "epv", "vel_n_m_s", "vel_e_m_s", "vel_d_m_s", "vel_m_s")
           + _f("uint8_t", "fix_type", "satellites_used")),
    Format("slidequad_arm_state", T + _f("float[2]", "displacement_m", "velocity_m_s")),
    Format("slidequad_actuator_command", T + _f("float[4]", "rotor_speed_radps") + _f("float[2]", "arm_displacement_m")
           + _f("float[3]", "rotor_delta_radps")),
    Format("slidequad_mass_properties", T + _f("float", "mass_kg") + _f("float[3]", "cog_m")
           + _f("float[6]", "inertia_kg_m2") + _f("float[12]", "rotor_arm_m") + _f("float[2]", "arm_mass_fraction")),
)
TOPIC_NAMES = tuple(f.name for f in FORMATS)
(ATTITUDE, ATTITUDE_SP, LOCAL_POSITION, LOCAL_POSITION_SP, GLOBAL_POSITION, ANGULAR_VELOCITY, ACTUATOR_OUT,
 STATUS, BATTERY, SENSOR_COMBINED, SENSOR_GPS, ARM_STATE, ACTUATOR_COMMAND, MASS_PROPERTIES) = range(len(FORMATS))
IMU_INTERVAL_US = 4000  # the IMU driver's sample interval (sensors_imu at 250 Hz)


class Px4Samples:
    """Builds each topic's samples from the firmware: `due(now_us)` yields (msg id, flat values)."""

    def __init__(self, firmware, system_id: int, boot_unix_us: int, max_thrust_n: float):
        self._fw = firmware
        self._bus = firmware.bus
        self._projection = LocalProjection(firmware.origin)
        self._system_id, self._boot_unix_us = system_id, boot_unix_us
        self._max_thrust_n = max_thrust_n
        self._battery = firmware.bus.subscribe("battery")
        self._gps = firmware.bus.subscribe("sensor_gps")
        self._mass = firmware.bus.subscribe("mass_properties")
        self._runs = 0
        self._armed_us = 0
        self._nav_state, self._nav_state_us = None, 0

    def due(self, now_us: int):
        bus = self._bus
        self._runs += 1
        state, status = bus.latest("vehicle_state"), bus.latest("estimator_status")
        if state is not None:
            yield ATTITUDE, (now_us, state.timestamp_us, *state.q)
            yield ANGULAR_VELOCITY, (now_us, state.timestamp_us, *state.rate_frd_radps)
            yield LOCAL_POSITION, self._local_position(now_us, state, status)
            point = self._projection.to_geodetic(*state.position_ned_m)
            eph, epv = self._accuracy(status)
            yield GLOBAL_POSITION, (now_us, state.timestamp_us, point.lat_deg, point.lon_deg, point.alt_m, eph, epv)
        armed = self._fw.armed
        if armed:
            setpoint = bus.latest("attitude_setpoint")
            if setpoint is not None:
                thrust = setpoint.thrust_n / self._max_thrust_n
                yield ATTITUDE_SP, (now_us, 0.0, *quat_from_euler(setpoint.roll_rad, setpoint.pitch_rad,
                                                                  setpoint.yaw_rad), 0.0, 0.0, -thrust)
            target = bus.latest("trajectory_setpoint")
            if target is not None:
                yield LOCAL_POSITION_SP, (now_us, *target.position_ned_m, target.yaw_rad, 0.0,
                                          *target.velocity_ned_mps, *target.acceleration_ned_mps2)
        pulses = self._fw.output_pulse_widths_us()
        if pulses is not None:
            yield ACTUATOR_OUT, (now_us, OUTPUT_COUNT, *pulses, *(0.0,) * (ACTUATOR_OUTPUTS - len(pulses)))
        imu = bus.latest("sensor_imu")
        if imu is not None:
            yield SENSOR_COMBINED, (now_us, *imu.gyro_frd_radps, IMU_INTERVAL_US, imu.timestamp_us - now_us,
                                    *imu.accel_frd_mps2, IMU_INTERVAL_US)
        arm, command = bus.latest("arm_state"), bus.latest("actuator_command")
        if arm is not None:
            yield ARM_STATE, (now_us, *arm.displacement_m, *arm.velocity_mps)
        if command is not None:
            yield ACTUATOR_COMMAND, (now_us, *command.rotor_speed_radps, *command.arm_displacement_m,
                                     *command.rotor_delta_radps)
        if (mass := self._mass.update()) is not None:
            yield MASS_PROPERTIES, (now_us, mass.mass_kg, *mass.cog_m, *mass.inertia_kg_m2,
                                    *(c for arm_m in mass.rotor_arm_m for c in arm_m), *mass.arm_mass_fraction)
        if (battery := self._battery.update()) is not None:
            yield BATTERY, (now_us, True, battery.voltage_v, battery.current_a, battery.consumed_mah,
                            battery.remaining_fraction)
        if (gps := self._gps.update()) is not None:
            vn, ve, vd = gps.velocity_ned_mps
            yield SENSOR_GPS, (now_us, self._boot_unix_us + gps.timestamp_us, gps.lat_deg, gps.lon_deg,
                               gps.alt_amsl_m, gps.eph_m, gps.epv_m, vn, ve, vd, math.hypot(vn, ve), gps.fix_type,
                               gps.satellites_visible)
        nav_state = PX4_NAV_STATES.get(self._fw.commander.nav_state, 0)
        if armed and self._armed_us == 0:
            self._armed_us = now_us
        elif not armed:
            self._armed_us = 0
        if nav_state != self._nav_state:
            self._nav_state, self._nav_state_us = nav_state, now_us
            self._runs = 0  # a mode change is logged at once
        if self._runs % STATUS_EVERY == 0:
            yield STATUS, (now_us, self._armed_us, ARMING_STATE_ARMED if armed else ARMING_STATE_STANDBY, nav_state,
                           self._nav_state_us, VEHICLE_TYPE_ROTARY_WING, MAV_TYPE_QUADROTOR, self._system_id)

    @staticmethod
    def _accuracy(status) -> tuple[float, float]:
        if status is None:
            return math.nan, math.nan
        return status.pos_horiz_accuracy_m, status.pos_vert_accuracy_m

    def _local_position(self, now_us: int, state, status) -> tuple:
        origin = self._projection.origin
        position_ok = bool(status and status.position_valid)
        velocity_ok = bool(status and status.velocity_valid)
        height_ok = bool(status and status.height_aided)
        eph, epv = self._accuracy(status)
        return (now_us, state.timestamp_us, position_ok, height_ok, velocity_ok, velocity_ok,
                *state.position_ned_m, *state.velocity_ned_mps, state.yaw_rad, True, True,
                origin.lat_deg, origin.lon_deg, origin.alt_m, eph, epv)


class UlogSession:
    """One ULog file from start to close: the definitions with every parameter, then the samples,
    the logged texts and the parameter changes as they come."""

    def __init__(self, writer: UlogWriter, samples: Px4Samples):
        self._writer, self._samples = writer, samples

    def sample(self, now_us: int) -> None:
        write = self._writer.write
        for msg_id, values in self._samples.due(now_us):
            write(msg_id, values)

    def text(self, now_us: int, level: int, text: str) -> None:
        self._writer.log(level, now_us, text)

    def param(self, now_us: int, name: str, value: float, is_int: bool) -> None:
        self._writer.param(name, value, is_int)

    def close(self) -> None:
        self._writer.close()


def open_ulog(path, now_us: int, firmware, params: list[tuple[str, float, bool]], *, system_id: int,
              boot_unix_us: int, max_thrust_n: float, software_version: str) -> UlogSession:
    info = {"sys_name": "PX4", "ver_hw": "SLIDEQUAD_SITL", "ver_sw": software_version, "sys_os_name": "Linux",
            "time_ref_utc": 0}
    writer = UlogWriter(path, now_us, FORMATS, info, params)
    return UlogSession(writer, Px4Samples(firmware, system_id, boot_unix_us, max_thrust_n))
