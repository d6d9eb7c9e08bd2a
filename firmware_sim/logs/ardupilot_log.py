"""What the ardupilot profile's onboard log holds: ArduCopter's DataFlash messages, from the bus.

ArduCopter's names, columns and units for what MAVExplorer and UAV Log Viewer graph: ATT (desired
and actual attitude, degrees), POS (the estimate's position), XKF1 (the EKF's attitude, NED
velocity and position; its gyro biases and origin height are not modelled and read 0), EV (armed
10, disarmed 11), GPS (with its week and milliseconds,
from which DFReader dates the log), IMU, RCOU (output pulse widths), BAT, MODE (ArduCopter's mode
numbers), MSG (the firmware line, the frame, and every status text), PARM (every parameter at the
start, and each change); and this airframe's own: SQA (measured and commanded arm displacements)
SQR (the rotor speeds commanded, rad/s, and the mixer's roll/pitch/yaw deltas) and SQM (the live
mass, CoG, inertia and arm mass fractions). ATT, XKF1, IMU, RCOU, SQA, SQR and SQM are written at
the logger's rate, POS at a fifth of it, BAT and GPS when they publish. The simulation
has no dilution of precision: GPS.HDop carries the fix's horizontal accuracy in metres instead.
"""

from __future__ import annotations

import math
from typing import Callable

from firmware_sim.logs.dataflash import DataflashWriter, MessageType
from slidequad_fc.geodesy import LocalProjection
from slidequad_fc.modes import NavState

POS_EVERY = 5
RCOU_CHANNELS = 14
GPS_EPOCH_UNIX_S = 315_964_800  # 1980-01-06
GPS_LEAP_S = 18                 # GPS time runs ahead of UTC by the leap seconds since 1980
GPS_FIX_3D = 3
WEEK_S = 604_800

PARM = MessageType(64, "PARM", "QNff", ("TimeUS", "Name", "Value", "Default"))
GPS = MessageType(65, "GPS", "QBBIHBcLLeffffB", ("TimeUS", "I", "Status", "GMS", "GWk", "NSats", "HDop", "Lat",
                                                 "Lng", "Alt", "Spd", "GCrs", "VZ", "Yaw", "U"))
IMU = MessageType(66, "IMU", "QBffffff", ("TimeUS", "I", "GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ"))
MSG = MessageType(91, "MSG", "QZ", ("TimeUS", "Message"))
RCOU = MessageType(92, "RCOU", "Q" + "H" * RCOU_CHANNELS, ("TimeUS", *(f"C{n}" for n in range(1, RCOU_CHANNELS + 1))))
ATT = MessageType(93, "ATT", "QffffffB", ("TimeUS", "DesRoll", "Roll", "DesPitch", "Pitch", "DesYaw", "Yaw", "AEKF"))
MODE = MessageType(94, "MODE", "QMBB", ("TimeUS", "Mode", "ModeNum", "Rsn"))
BAT = MessageType(95, "BAT", "QBfffffcfBBB", ("TimeUS", "Inst", "Volt", "VoltR", "Curr", "CurrTot", "EnrgTot",
                                             "Temp", "Res", "RemPct", "H", "SH"))
POS = MessageType(96, "POS", "QLLfff", ("TimeUS", "Lat", "Lng", "Alt", "RelHomeAlt", "RelOriginAlt"))
SQA = MessageType(200, "SQA", "Qffffff", ("TimeUS", "ArmX", "ArmY", "VelX", "VelY", "CmdX", "CmdY"))
SQR = MessageType(202, "SQR", "Qfffffff", ("TimeUS", "W1", "W2", "W3", "W4", "DRoll", "DPitch", "DYaw"))
XKF1 = MessageType(97, "XKF1", "QBccCfffffffccce", ("TimeUS", "C", "Roll", "Pitch", "Yaw", "VN", "VE", "VD", "dPD",
                                                    "PN", "PE", "PD", "GX", "GY", "GZ", "OH"))
EV = MessageType(98, "EV", "QB", ("TimeUS", "Id"))
EV_ARMED, EV_DISARMED = 10, 11  # ArduPilot's LogEvent ids
SQM = MessageType(201, "SQM", "Qffffffffffff", ("TimeUS", "Mass", "CoGX", "CoGY", "CoGZ", "Jxx", "Jyy", "Jzz",
                                                "Jxy", "Jxz", "Jyz", "FrX", "FrY"))
TYPES = (PARM, GPS, IMU, MSG, RCOU, ATT, MODE, BAT, POS, XKF1, EV, SQA, SQR, SQM)
EKF_ATTITUDE = 3  # ATT.AEKF: which EKF the attitude is from (EKF3)


def gps_week_ms(unix_us: int) -> tuple[int, int]:
    """GPS week and milliseconds of the week of a Unix time."""
    gps_ms = (unix_us // 1000) - (GPS_EPOCH_UNIX_S - GPS_LEAP_S) * 1000
    return gps_ms // (WEEK_S * 1000), gps_ms % (WEEK_S * 1000)


def _deg(angle_rad: float) -> float:
    return math.degrees(angle_rad)


def _deg360(angle_rad: float) -> float:
    return math.degrees(angle_rad) % 360.0


def _centi(degrees: float) -> int:
    return int(round(100 * degrees))


def _e7(degrees: float) -> int:
    return int(round(degrees * 1e7))


class DataflashSession:
    """One .BIN file: FMT, the firmware line and frame, every parameter, then the samples."""

    def __init__(self, writer: DataflashWriter, firmware, mode_number: Callable[[NavState], int], boot_unix_us: int,
                 defaults: dict[str, float]):
        self._w, self._fw, self._mode_number = writer, firmware, mode_number
        self._bus = firmware.bus
        self._boot_unix_us, self._defaults = boot_unix_us, defaults
        self._projection = LocalProjection(firmware.origin)
        self._battery = firmware.bus.subscribe("battery")
        self._gps = firmware.bus.subscribe("sensor_gps")
        self._mode = None
        self._armed = None
        self._runs = 0
        self._energy_wh = 0.0
        self._battery_us = None

    def start(self, now_us: int, software_version: str, params: list[tuple[str, float, bool]]) -> None:
        self.text(now_us, 6, f"ArduCopter (slidequad {software_version})")
        self.text(now_us, 6, "Frame: QUAD/PLUS")
        for name, value, is_int in params:
            self.param(now_us, name, value, is_int)

    def text(self, now_us: int, level: int, text: str) -> None:
        self._w.write(MSG.type_id, now_us, text.encode()[:64])

    def param(self, now_us: int, name: str, value: float, is_int: bool) -> None:
        self._w.write(PARM.type_id, now_us, name.encode()[:16], value, self._defaults.get(name, math.nan))

    def sample(self, now_us: int) -> None:
        write, bus = self._w.write, self._bus
        self._runs += 1
        armed = self._fw.armed
        if armed != self._armed:
            self._armed = armed
            write(EV.type_id, now_us, EV_ARMED if armed else EV_DISARMED)
        mode = self._mode_number(self._fw.commander.nav_state)
        if mode != self._mode:
            self._mode = mode
            write(MODE.type_id, now_us, mode, mode, 0)
        state = bus.latest("vehicle_state")
        if state is not None:
            setpoint = bus.latest("attitude_setpoint") if armed else None
            want = (setpoint.roll_rad, setpoint.pitch_rad, setpoint.yaw_rad) if setpoint else \
                (state.roll_rad, state.pitch_rad, state.yaw_rad)
            write(ATT.type_id, now_us, _deg(want[0]), _deg(state.roll_rad), _deg(want[1]), _deg(state.pitch_rad),
                  _deg360(want[2]), _deg360(state.yaw_rad), EKF_ATTITUDE)
            write(XKF1.type_id, now_us, 0, _centi(_deg(state.roll_rad)), _centi(_deg(state.pitch_rad)),
                  _centi(_deg360(state.yaw_rad)) % 36000, *state.velocity_ned_mps, state.velocity_ned_mps[2],
                  *state.position_ned_m, 0, 0, 0, 0)
            if self._runs % POS_EVERY == 1:
                point = self._projection.to_geodetic(*state.position_ned_m)
                home = self._fw.commander.home_ned_m
                rel_home = (home[2] if home else 0.0) - state.position_ned_m[2]
                write(POS.type_id, now_us, _e7(point.lat_deg), _e7(point.lon_deg), point.alt_m, rel_home,
                      -state.position_ned_m[2])
        imu = bus.latest("sensor_imu")
        if imu is not None:
            write(IMU.type_id, now_us, 0, *imu.gyro_frd_radps, *imu.accel_frd_mps2)
        pulses = self._fw.output_pulse_widths_us()
        if pulses is not None:
            channels = [int(round(p)) for p in pulses] + [0] * (RCOU_CHANNELS - len(pulses))
            write(RCOU.type_id, now_us, *channels)
        arm, command = bus.latest("arm_state"), bus.latest("actuator_command")
        if arm is not None and command is not None:
            write(SQA.type_id, now_us, *arm.displacement_m, *arm.velocity_mps, *command.arm_displacement_m)
        if command is not None:
            write(SQR.type_id, now_us, *command.rotor_speed_radps, *command.rotor_delta_radps)
        mass = bus.latest("mass_properties")
        if mass is not None:
            write(SQM.type_id, now_us, mass.mass_kg, *mass.cog_m, *mass.inertia_kg_m2, *mass.arm_mass_fraction)
        if (battery := self._battery.update()) is not None:
            if self._battery_us is not None:
                dt_h = (battery.timestamp_us - self._battery_us) / 3.6e9
                self._energy_wh += battery.voltage_v * battery.current_a * dt_h
            self._battery_us = battery.timestamp_us
            write(BAT.type_id, now_us, 0, battery.voltage_v, battery.voltage_v, battery.current_a,
                  battery.consumed_mah, self._energy_wh, 0, 0.0, int(round(100 * battery.remaining_fraction)), 1, 100)
        if (gps := self._gps.update()) is not None:
            week, week_ms = gps_week_ms(self._boot_unix_us + gps.timestamp_us)
            vn, ve, vd = gps.velocity_ned_mps
            # stamped with the fix's own time, as ArduPilot stamps the GPS message with the fix's arrival
            write(GPS.type_id, gps.timestamp_us, 0, gps.fix_type, week_ms, week, gps.satellites_visible,
                  int(round(100 * gps.eph_m)), _e7(gps.lat_deg), _e7(gps.lon_deg), int(round(100 * gps.alt_amsl_m)),
                  math.hypot(vn, ve), math.degrees(math.atan2(ve, vn)) % 360.0, vd, 0.0, 1)

    def close(self) -> None:
        self._w.close()


def open_dataflash(path, now_us: int, firmware, params: list[tuple[str, float, bool]], *,
                   mode_number: Callable[[NavState], int], boot_unix_us: int, software_version: str,
                   defaults: dict[str, float]) -> DataflashSession:
    session = DataflashSession(DataflashWriter(path, TYPES), firmware, mode_number, boot_unix_us, defaults)
    session.start(now_us, software_version, params)
    return session
