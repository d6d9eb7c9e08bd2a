"""Who the vehicle says it is: AUTOPILOT_VERSION (software version, UID, protocol capabilities)
and PROTOCOL_VERSION (MAVLink 2).

Asked for by REQUEST_MESSAGE / REQUEST_AUTOPILOT_CAPABILITIES: ground stations decide from the
capabilities which protocols to speak (MISSION_INT, COMMAND_INT, FTP, the parameter encoding) and key
their caches on the UID, so the answer must be the same every time for the same vehicle.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.extensions import ProtocolVersion
from firmware_sim.mavlink.profiles import Profile

FLIGHT_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255  # 0.1.0, FIRMWARE_VERSION_TYPE_OFFICIAL
FIRMWARE_VERSION = ".".join(str((FLIGHT_SW_VERSION >> shift) & 0xFF) for shift in (24, 16, 8))  # "0.1.0"
VEHICLE_UID = 0x51_1D_E0_AD  # non-zero: QGC keys its parameter cache on it (plus the system id: one per vehicle)
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                | mavlink.MAV_PROTOCOL_CAPABILITY_FTP)  # and the profile's parameter encoding


def autopilot_version(profile: Profile, system_id: int) -> mavlink.MAVLink_autopilot_version_message:
    return mavlink.MAVLink_autopilot_version_message(CAPABILITIES | profile.param_encoding_capability,
                                                     FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
                                                     VEHICLE_UID + system_id)


def protocol_version() -> ProtocolVersion:
    """MAVLink 2.0, and 1.0 as the lowest understood (the link answers a MAVLink 1 peer in MAVLink 1)."""
    return ProtocolVersion(200, 100, 200, [0] * 8, [0] * 8)
