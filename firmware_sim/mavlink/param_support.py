"""Which params of each MAV_CMD PX4 reads: a set unsupported param refuses the command or the item.

PX4 checks this at the MAVLink boundary, before the command or the item means anything: a param
the flight stack does not use must be left unset, NaN or 0 (the usual GCS default), or the
command gets MAV_RESULT_DENIED and a mission item MAV_MISSION_INVALID_PARAMn, n its first such
param. The rule is that the param might mean something tomorrow (common.xml's "Empty" and
"reserved" fields), so a plan that sets it today is refused rather than flown differently later.

The table is PX4's (the commands of its mission and command handlers, multicopter flavour: its
NAV_TAKEOFF also takes param1, the pitch QGC sends as -1). A command not in it is not checked
(PX4 only warns that the table lacks it). Unset, by field:
- param1..4 and float param5..7: NaN or +-0;
- a mission item's x, y, z: in MAV_FRAME_MISSION plain params (0, NaN, INT32_MAX and INT32_MIN
  unset); in a position frame they are the item's position and not judged (PX4's own validation
  script uploads a NAV_RETURN_TO_LAUNCH in GLOBAL_INT with a position and expects it ACCEPTED);
- a COMMAND_INT's x, y: 0 too, besides INT32_MAX and INT32_MIN (the GCS default of an unused
  int field, the float 0 of a COMMAND_LONG).
ArduPilot reads what it knows and ignores the rest, so only the px4 profile applies this
(`Profile.rejects_reserved_params`).
"""

from __future__ import annotations

import math

from slidequad_fc.mission_protocol import MissionFrame

_INT32_MIN, _INT32_MAX = -(1 << 31), (1 << 31) - 1
_POSITION = (5, 6, 7)


def _params(*numbers: int) -> frozenset[int]:
    return frozenset(numbers)


# MAV_CMD -> (params a mission item may set, params a command may set), PX4's table
SUPPORTED_PARAMS: dict[int, tuple[frozenset[int], frozenset[int]]] = {
    16: (_params(1, 2, 4, *_POSITION),) * 2,        # NAV_WAYPOINT: hold, acceptance radius, yaw
    17: (_params(3, 4, *_POSITION),) * 2,           # NAV_LOITER_UNLIM: radius, yaw
    19: (_params(1, 2, 3, 4, *_POSITION),) * 2,     # NAV_LOITER_TIME
    20: (_params(),) * 2,                           # NAV_RETURN_TO_LAUNCH: none
    21: (_params(1, 2, 4, *_POSITION),) * 2,        # NAV_LAND: abort altitude, precision, yaw
    22: (_params(1, 4, *_POSITION),) * 2,           # NAV_TAKEOFF: (pitch, accepted on MC), yaw
    31: (_params(1, 2, 4, *_POSITION),) * 2,        # NAV_LOITER_TO_ALT
    80: (_params(1, 2, 3, *_POSITION),) * 2,        # NAV_ROI
    84: (_params(4, *_POSITION), _params(1, 2, 4, *_POSITION)),     # NAV_VTOL_TAKEOFF
    85: (_params(3, 4, *_POSITION), _params(1, 2, 3, 4, *_POSITION)),  # NAV_VTOL_LAND
    93: (_params(1, 2, 3, 4),) * 2,                 # NAV_DELAY: delay, hour, minute, second
    112: (_params(1),) * 2,                         # CONDITION_DELAY
    114: (_params(1),) * 2,                         # CONDITION_DISTANCE
    176: (_params(1, 2, 3),) * 2,                   # DO_SET_MODE
    177: (_params(1, 2),) * 2,                      # DO_JUMP: target, repeats
    178: (_params(1, 2, 3),) * 2,                   # DO_CHANGE_SPEED: type, speed, throttle
    179: (_params(1, 2, 3, 4, *_POSITION),) * 2,    # DO_SET_HOME
    189: (_params(*_POSITION),) * 2,                # DO_LAND_START
    195: (_params(*_POSITION), _params(1, *_POSITION)),  # DO_SET_ROI_LOCATION
    196: (_params(1, *_POSITION),) * 2,             # DO_SET_ROI_WPNEXT_OFFSET
    197: (_params(1),) * 2,                         # DO_SET_ROI_NONE
    200: (_params(1, 2, 3, 4),) * 2,                # DO_CONTROL_VIDEO
    201: (_params(1, 2, 3),) * 2,                   # DO_SET_ROI
    203: (_params(1, 2, 3, 4, *_POSITION),) * 2,    # DO_DIGICAM_CONTROL
    206: (_params(1, 2, 3, 4),) * 2,                # DO_SET_CAM_TRIGG_DIST
    211: (_params(1, 2),) * 2,                      # DO_GRIPPER
    212: (_params(1, 2),) * 2,                      # DO_AUTOTUNE_ENABLE
    214: (_params(1, 2, 3),) * 2,                   # DO_SET_CAM_TRIGG_INTERVAL
    224: (_params(), _params(1, 2)),                # DO_SET_MISSION_CURRENT: seq, reset jumps
    260: (_params(1, 2, 3, 4, 5, 6),) * 2,          # OBLIQUE_SURVEY
    400: (_params(1, 2),) * 2,                      # COMPONENT_ARM_DISARM: arm, force
    420: (_params(1, 2, 3, 4),) * 2,                # INJECT_FAILURE: unit, type, instance, mask
    530: (_params(1, 2),) * 2,                      # SET_CAMERA_MODE
    531: (_params(1, 2, 3),) * 2,                   # SET_CAMERA_ZOOM
    532: (_params(1, 2, 3),) * 2,                   # SET_CAMERA_FOCUS
    534: (_params(1, 2, 3),) * 2,                   # SET_CAMERA_SOURCE
    611: (_params(), _params(*_POSITION)),          # DO_SET_GLOBAL_ORIGIN
    2000: (_params(1, 2, 3, 4),) * 2,               # IMAGE_START_CAPTURE
    2001: (_params(1),) * 2,                        # IMAGE_STOP_CAPTURE
    2003: (_params(1, 2, 3, 4),) * 2,               # DO_TRIGGER_CONTROL
    2500: (_params(1, 2, 3),) * 2,                  # VIDEO_START_CAPTURE
    2501: (_params(1, 2),) * 2,                     # VIDEO_STOP_CAPTURE
    3000: (_params(1, 2),) * 2,                     # DO_VTOL_TRANSITION
    4501: (_params(1, 2, *_POSITION), _params()),   # CONDITION_GATE
    42600: (_params(1, 2, 3, 4),) * 2,              # DO_WINCH
}


def _float_unset(value: float) -> bool:
    return math.isnan(value) or value == 0.0


def _first_set(allowed: frozenset[int], values: dict[int, bool]) -> int | None:
    """The first param (1..7) that is set (`values[n]` True) but not `allowed`."""
    return next((n for n in sorted(values) if values[n] and n not in allowed), None)


def unsupported_command_param(command: int, params: list[float], is_int: bool) -> int | None:
    """The first param of a COMMAND_LONG / COMMAND_INT that PX4 would refuse (1..7), None if none."""
    entry = SUPPORTED_PARAMS.get(command)
    if entry is None:
        return None
    set_ = {n: not _float_unset(v) for n, v in enumerate(params[:4], 1)}
    if is_int:
        set_.update({n: int(v) not in (0, _INT32_MAX, _INT32_MIN) for n, v in ((5, params[4]), (6, params[5]))})
    else:
        set_.update({5: not _float_unset(params[4]), 6: not _float_unset(params[5])})
    set_[7] = not _float_unset(params[6])
    return _first_set(entry[1], set_)


def unsupported_item_param(msg) -> int | None:
    """The first param of a MISSION_ITEM(_INT) that PX4 would refuse (1..7), None if none.

    Judged on the message as sent: a legacy MISSION_ITEM's x, y are floats (NaN or 0 unset)."""
    entry = SUPPORTED_PARAMS.get(msg.command)
    if entry is None:
        return None
    set_ = {n: not _float_unset(v) for n, v in enumerate((msg.param1, msg.param2, msg.param3, msg.param4), 1)}
    if msg.frame == MissionFrame.MISSION:  # x, y, z are plain params there
        if msg.get_type() == "MISSION_ITEM":
            set_.update({5: not _float_unset(msg.x), 6: not _float_unset(msg.y)})
        else:
            set_.update({5: msg.x not in (0, _INT32_MAX, _INT32_MIN), 6: msg.y not in (0, _INT32_MAX, _INT32_MIN)})
        set_[7] = not _float_unset(msg.z)
    return _first_set(entry[0], set_)
