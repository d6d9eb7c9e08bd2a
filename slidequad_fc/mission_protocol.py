"""The mission-item numbering the flight code shares with the protocol: commands, frames, results.

Mission items are stored and executed in the protocol's own command and frame numbering
(MAVLink common.xml: MAV_CMD, MAV_FRAME, MAV_MISSION_RESULT, MAV_MISSION_TYPE, SPEED_TYPE), so a
plan a ground station uploads and downloads again comes back number for number: a round trip
through a GCS is lossless, and there is no translation table that could disagree with the wire.
The numbers are written out here, in the one place the flight code touches the protocol, so the
flight code does not depend on a MAVLink library; tests/fc/test_mission_protocol.py checks each
one by name against the common dialect of the library the link uses.

Only what the flight code needs is here. Vehicle status (landed state, mission state, message
severity) is not mission-item numbering: the flight code has its own enums for it, which the
link maps to MAVLink's when it sends them.
"""

from __future__ import annotations

from enum import IntEnum


class MissionCommand(IntEnum):
    """MAV_CMD: the commands a stored plan may hold."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    NAV_DELAY = 93
    DO_JUMP = 177
    DO_CHANGE_SPEED = 178
    DO_SET_ACTUATOR = 187
    DO_SET_ROI_LOCATION = 195
    DO_SET_ROI_NONE = 197
    DO_DIGICAM_CONTROL = 203
    DO_MOUNT_CONTROL = 205
    DO_SET_CAM_TRIGG_DIST = 206
    DO_GIMBAL_MANAGER_PITCHYAW = 1000
    IMAGE_START_CAPTURE = 2000
    IMAGE_STOP_CAPTURE = 2001
    VIDEO_START_CAPTURE = 2500
    VIDEO_STOP_CAPTURE = 2501
    COMPONENT_ARM_DISARM = 400
    NAV_FENCE_RETURN_POINT = 5000
    NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    NAV_FENCE_CIRCLE_INCLUSION = 5003
    NAV_FENCE_CIRCLE_EXCLUSION = 5004
    NAV_RALLY_POINT = 5100


class MissionFrame(IntEnum):
    """MAV_FRAME: the coordinate frames of a stored item."""

    GLOBAL = 0
    LOCAL_NED = 1
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6


class MissionResult(IntEnum):
    """MAV_MISSION_RESULT: the verdicts of the acceptance rules on an item or a count."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12


class MissionType(IntEnum):
    """MAV_MISSION_TYPE: the kinds of plan the store holds, each independent of the others."""

    MISSION = 0
    FENCE = 1
    RALLY = 2


class SpeedType(IntEnum):
    """SPEED_TYPE: which speed DO_CHANGE_SPEED sets (its param1)."""

    AIRSPEED = 0
    GROUNDSPEED = 1
    CLIMB_SPEED = 2
    DESCENT_SPEED = 3
