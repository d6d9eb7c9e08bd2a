"""Mission items exactly as a ground station uploaded them, the stored plans, and the acceptance rules.

Pure data and pure functions: no I/O, no clock, no threads. The vocabulary is MAVLink's own
(MAV_CMD, MAV_FRAME, MAV_MISSION_RESULT numbers, written out in slidequad_fc.mission_protocol)
because a mission item *is* a MAVLink command: translating it into a private numbering would only
add a place where the two could disagree.

Coordinates. `x` and `y` are int32, as MISSION_ITEM_INT carries them (common.xml, MISSION_ITEM_INT):
- global frames (GLOBAL, GLOBAL_RELATIVE_ALT and their _INT variants): degrees * 1e7. A
  MISSION_ITEM_INT in a non-INT global frame is read the same way: the devguide ("Frames &
  Positional Information") notes that in practice flight stacks assume the value is encoded, and
  QGC sends ArduPilot's home item so;
- local frames (LOCAL_NED): metres * 1e4 (the MISSION_ITEM_INT field definition);
- MAV_FRAME_MISSION: param5 / param6 unscaled (devguide: integers, sent as-is), except
  DO_SET_ACTUATOR's, actuator values in 1e-7 units with INT32_MAX unset (PX4's scale).
A legacy float MISSION_ITEM is converted to the same integers by `coordinates_from_float` (the
message type, not the frame, says whether the value is scaled: that is how PX4 reads it too) and
back by `coordinate_to_float`. Local positions therefore keep 0.1 mm, global ones 1e-7 deg (about
1 cm, finer than a float32 latitude, so a legacy round trip is exact in float32).
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

from slidequad_fc.mission_protocol import MissionCommand, MissionFrame, MissionResult, MissionType, SpeedType

MAX_MISSION_ITEMS = 10_000  # the store's capacity; a larger MISSION_COUNT gets MAV_MISSION_NO_SPACE
SUPPORTED_MISSION_TYPES = frozenset(MissionType)  # flight plan, geofence, rally points (plan_checks.py)

GLOBAL_FRAMES = frozenset({MissionFrame.GLOBAL, MissionFrame.GLOBAL_RELATIVE_ALT,
                           MissionFrame.GLOBAL_INT, MissionFrame.GLOBAL_RELATIVE_ALT_INT})
LOCAL_FRAMES = frozenset({MissionFrame.LOCAL_NED})
SUPPORTED_FRAMES = GLOBAL_FRAMES | LOCAL_FRAMES | {MissionFrame.MISSION}

DEG_E7_PER_DEG = 10_000_000
LOCAL_UNITS_PER_M = 10_000
_INT32_MIN, _INT32_MAX = -(1 << 31), (1 << 31) - 1
ACTUATOR_SET_INT_SCALE = 1e7  # DO_SET_ACTUATOR's x, y: actuator values in 1e-7 (PX4)
_LAT_LIMIT_DEG_E7 = 90 * DEG_E7_PER_DEG
_LON_LIMIT_DEG_E7 = 180 * DEG_E7_PER_DEG


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One mission item as received: every field of MISSION_ITEM_INT except the addressing.

    params are the float32 values off the wire (NaN included, meaning "use the default" where
    the command's definition says so); `current` is kept as sent, although a download reports
    the vehicle's current item instead.
    """

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MissionType.MISSION


@dataclass(frozen=True, slots=True)
class Mission:
    """One plan of one mission type, never modified: a new upload makes a new Mission.

    `opaque_id` is the plan id MAVLink 2 carries in MISSION_ACK, MISSION_COUNT and
    MISSION_CURRENT (0: no plan), from `plan_id`.
    """

    mission_type: int
    items: tuple[MissionItem, ...] = ()
    opaque_id: int = 0


@dataclass(frozen=True, slots=True)
class Check:
    """The verdict on an item or a count: a MAV_MISSION_RESULT and, when rejected, why (for STATUSTEXT)."""

    result: int
    reason: str = ""

    @property
    def accepted(self) -> bool:
        return self.result == MissionResult.ACCEPTED


ACCEPTED = Check(MissionResult.ACCEPTED)


def plan_id(mission_type: int, items: Iterable[MissionItem]) -> int:
    """A nonzero CRC-32 over the plan's content, 0 for an empty plan.

    A checksum rather than a counter or a random number (PX4 does the same): the spec only asks
    that the id change when the plan changes, and a counter restarting at every boot would let a
    GCS that cached id 1 yesterday believe it holds today's, different, plan 1. Identical content
    gives an identical id, which is the truth. `current` is left out: it is execution state.
    The packing below is checksum input only, not a wire format.
    """
    items = tuple(items)
    if not items:
        return 0
    crc = zlib.crc32(bytes([mission_type]))
    for item in items:
        crc = zlib.crc32(struct.pack("<BHB4fiif", item.frame, item.command, item.autocontinue, item.param1,
                                     item.param2, item.param3, item.param4, item.x, item.y, item.z), crc)
    return crc or 1


class MissionStore:
    """The vehicle's current plan of each supported type, its current item and a change counter.

    Used from the scheduler thread only. Every change swaps in a complete, immutable Mission, so a
    reader (the mission executor) never sees half an upload. `generation` increments whenever a
    plan's content changes (replace, clear or edit), `generation_of(type)` when that type's does, so
    the executor can tell "a new mission" from "the same mission, next item" without comparing
    items, and a fence upload is not a new mission to it. `plan_generation_of(type)` increments
    only when a whole plan replaces the old one (replace, clear), not when items are edited in place
    (`edit`, a partial write): the executor restarts its item on the one and carries on over the other.
    """

    def __init__(self, supported_types: frozenset[int] = SUPPORTED_MISSION_TYPES):
        self._missions = {t: Mission(t) for t in supported_types}
        self._current_seq = 0
        self._generation = 0
        self._generations = dict.fromkeys(self._missions, 0)
        self._plan_generations = dict.fromkeys(self._missions, 0)

    def supports(self, mission_type: int) -> bool:
        return mission_type in self._missions

    @property
    def supported_types(self) -> tuple[int, ...]:
        return tuple(self._missions)

    def mission(self, mission_type: int = MissionType.MISSION) -> Mission:
        return self._missions[mission_type]

    @property
    def generation(self) -> int:
        return self._generation

    def generation_of(self, mission_type: int) -> int:
        return self._generations[mission_type]

    def plan_generation_of(self, mission_type: int) -> int:
        return self._plan_generations[mission_type]

    @property
    def current_seq(self) -> int:
        """The flight plan's current item (the one to fly to or execute next)."""
        return self._current_seq

    def replace(self, mission_type: int, items: Iterable[MissionItem], current_seq: int = 0) -> Mission:
        """Make `items` the plan of `mission_type` in one step; they must be numbered 0..n-1."""
        items = tuple(items)
        for index, item in enumerate(items):
            if item.seq != index or item.mission_type != mission_type:
                raise ValueError(f"item {index} has seq {item.seq}, mission type {item.mission_type}")
        current_valid = 0 <= current_seq < len(items) if items else current_seq == 0
        if not current_valid:
            raise ValueError(f"current item {current_seq} outside a {len(items)}-item plan")
        if mission_type == MissionType.MISSION:
            self._current_seq = current_seq
        self._plan_generations[mission_type] += 1
        return self._store(mission_type, items)

    def clear(self, mission_type: int) -> None:
        self.replace(mission_type, ())

    def edit(self, mission_type: int, items: Iterable[MissionItem]) -> Mission:
        """Put `items` in place of the stored items with their numbers, in one step; an item numbered
        the plan's length is appended. The rest of the plan and the current item stay.

        A partial write (MISSION_WRITE_PARTIAL_LIST) as ArduPilot stores it: a misnumbered item (a gap
        after the end, another mission type) is refused with ValueError and nothing changes.
        """
        items = tuple(items)
        for item in items:
            if item.mission_type != mission_type:
                raise ValueError(f"item {item.seq} has mission type {item.mission_type}, not {mission_type}")
        return self._store(mission_type, edited_items(self._missions[mission_type].items, items))

    def _store(self, mission_type: int, items: tuple[MissionItem, ...]) -> Mission:
        mission = Mission(mission_type, items, plan_id(mission_type, items))
        self._missions[mission_type] = mission
        self._generation += 1
        self._generations[mission_type] += 1
        return mission

    def set_current(self, seq: int) -> bool:
        """Make flight-plan item `seq` current; False (and no change) if there is no such item."""
        if not 0 <= seq < len(self._missions[MissionType.MISSION].items):
            return False
        self._current_seq = seq
        return True


def edited_items(items: Sequence[MissionItem], edits: Iterable[MissionItem]) -> tuple[MissionItem, ...]:
    """`items` with each edit, in turn, in place of the item with its number, or appended when
    numbered one past the end; ValueError for a number beyond that."""
    result = list(items)
    for item in edits:
        if not 0 <= item.seq <= len(result):
            raise ValueError(f"item {item.seq} is beyond a {len(result)}-item plan")
        result[item.seq:item.seq + 1] = [item]
    return tuple(result)


def check_count(count: int, capacity: int = MAX_MISSION_ITEMS) -> Check:
    """Whether a plan of `count` items fits (MISSION_COUNT); the spec's answer otherwise is NO_SPACE."""
    if count > capacity:
        return Check(MissionResult.NO_SPACE, f"Only {capacity} items of this plan type fit")
    return ACCEPTED


# --- per-command rules ---------------------------------------------------------------------------
# Values are checked against the command's definition in common.xml (minValue, enums, meaning);
# parameters the definition calls "Empty" or "reserved" are not checked: ground stations send 0
# or NaN there. NaN is accepted wherever the definition gives it a meaning ("use the default").

def _nan_or_finite(value: float) -> bool:
    return not math.isinf(value)


def _nan_or_nonnegative(value: float) -> bool:
    return math.isnan(value) or (math.isfinite(value) and value >= 0)


def _nonnegative(value: float) -> bool:
    return math.isfinite(value) and value >= 0


def _is_integer(value: float) -> bool:
    return math.isfinite(value) and value == int(value)


def _speed_or_sentinel(value: float) -> bool:
    """DO_CHANGE_SPEED speed / throttle: >= 0, or -1 (no change) or -2 (back to the default)."""
    return math.isfinite(value) and (value >= 0 or value in (-1.0, -2.0))


_SPEED_TYPES = frozenset(SpeedType)
_ParamRule = tuple[str, Callable[[float], bool], str]  # (field, predicate, what it must be)

_WAYPOINT_RULES: tuple[_ParamRule, ...] = (
    ("param1", _nan_or_nonnegative, "hold time must be >= 0 s"),
    ("param2", _nan_or_nonnegative, "acceptance radius must be >= 0 m"),
    ("param3", _nan_or_finite, "pass radius must be finite"),
    ("param4", _nan_or_finite, "yaw must be finite or NaN"))
_PARAM_RULES: dict[int, tuple[_ParamRule, ...]] = {
    MissionCommand.NAV_WAYPOINT: _WAYPOINT_RULES,
    MissionCommand.NAV_TAKEOFF: (("param1", _nan_or_finite, "pitch must be finite or NaN"),
                                  ("param4", _nan_or_finite, "yaw must be finite or NaN")),
    MissionCommand.NAV_LAND: (("param1", _nan_or_finite, "abort altitude must be finite or NaN"),
                               ("param4", _nan_or_finite, "yaw must be finite or NaN")),
    MissionCommand.NAV_LOITER_TIME: (("param1", _nonnegative, "loiter time must be >= 0 s"),
                                      ("param3", _nan_or_finite, "radius must be finite or NaN"),
                                      ("param4", _nan_or_finite, "yaw must be finite or NaN")),
    MissionCommand.NAV_LOITER_UNLIM: (("param3", _nan_or_finite, "radius must be finite or NaN"),
                                       ("param4", _nan_or_finite, "yaw must be finite or NaN")),
    # param1 -1 means "until the time of day in param2..4", which needs a UTC clock we do not keep
    MissionCommand.NAV_DELAY: (("param1", _nonnegative, "delay must be >= 0 s (no time-of-day delay)"),),
    MissionCommand.NAV_RETURN_TO_LAUNCH: (),
    MissionCommand.DO_CHANGE_SPEED: (
        ("param1", lambda v: _is_integer(v) and int(v) in _SPEED_TYPES, "speed type must be a SPEED_TYPE"),
        ("param2", _speed_or_sentinel, "speed must be >= 0, -1 or -2"),
        ("param3", _speed_or_sentinel, "throttle must be >= 0, -1 or -2")),
    MissionCommand.DO_JUMP: (("param2", lambda v: _is_integer(v) and v >= 0,
                               "repeat count must be an integer >= 0"),),
    # param1 the gimbal device (none here: any)
    MissionCommand.DO_SET_ROI_LOCATION: (),
    MissionCommand.DO_SET_ROI_NONE: (),
}
# Camera and gimbal items (the ones MAVSDK's mission plugin and QGC's survey generate): accepted
# with whatever settings they carry and done at once, as PX4 does them with no camera or gimbal
# attached; this airframe has neither.
PAYLOAD_COMMANDS = frozenset({
    MissionCommand.DO_DIGICAM_CONTROL, MissionCommand.DO_MOUNT_CONTROL, MissionCommand.DO_SET_CAM_TRIGG_DIST,
    MissionCommand.DO_GIMBAL_MANAGER_PITCHYAW, MissionCommand.IMAGE_START_CAPTURE, MissionCommand.IMAGE_STOP_CAPTURE,
    MissionCommand.VIDEO_START_CAPTURE, MissionCommand.VIDEO_STOP_CAPTURE})
_PARAM_RULES.update({command: () for command in PAYLOAD_COMMANDS})
# DO_SET_ACTUATOR: the values of "Peripheral via Actuator Set" outputs, taken whatever they are (PX4
# checks none); x, y are actuators 5 and 6 in 1e-7 units (INT32_MAX unset)
_PARAM_RULES[MissionCommand.DO_SET_ACTUATOR] = ()
# COMPONENT_ARM_DISARM (PX4 flies it as the command: param1 1 arm, 0 disarm; param2 21196 forces)
_PARAM_RULES[MissionCommand.COMPONENT_ARM_DISARM] = (
    ("param1", lambda v: v in (0.0, 1.0), "param1 must be 0 (disarm) or 1 (arm)"),)
# Commands whose x, y, z are a position in the item's frame. MAV_CMD_DO_SET_MISSION_CURRENT is
# deliberately absent: common.xml defines it as a command that moves the vehicle's current item
# and emits MISSION_CURRENT (the command protocol's job); inside a plan DO_JUMP does that.
POSITIONAL_COMMANDS = frozenset({MissionCommand.NAV_WAYPOINT, MissionCommand.NAV_TAKEOFF,
                                 MissionCommand.NAV_LAND, MissionCommand.NAV_LOITER_TIME,
                                 MissionCommand.NAV_LOITER_UNLIM, MissionCommand.DO_SET_ROI_LOCATION})
SUPPORTED_COMMANDS = frozenset(_PARAM_RULES)
# fence vertices, circles, return points and rally points: x, y are a position too (plan_checks.py)
LOCATED_PLAN_COMMANDS = frozenset({
    MissionCommand.NAV_FENCE_RETURN_POINT, MissionCommand.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MissionCommand.NAV_FENCE_POLYGON_VERTEX_EXCLUSION, MissionCommand.NAV_FENCE_CIRCLE_INCLUSION,
    MissionCommand.NAV_FENCE_CIRCLE_EXCLUSION, MissionCommand.NAV_RALLY_POINT})

_INVALID_PARAM = {"param1": MissionResult.INVALID_PARAM1, "param2": MissionResult.INVALID_PARAM2,
                  "param3": MissionResult.INVALID_PARAM3, "param4": MissionResult.INVALID_PARAM4}


def check_item(item: MissionItem, count: int, first_item_seq: int = 0) -> Check:
    """Whether `item` can be part of a `count`-item plan whose first flyable item is `first_item_seq`.

    `first_item_seq` is 1 when item 0 holds home (ArduPilot convention): a DO_JUMP must not land
    there. Frame first, then command, then values, each with the most specific MAV_MISSION_RESULT.
    """
    if item.frame not in SUPPORTED_FRAMES:
        return Check(MissionResult.UNSUPPORTED_FRAME, f"Item {item.seq}: frame {item.frame} unsupported")
    if item.command not in SUPPORTED_COMMANDS:
        return Check(MissionResult.UNSUPPORTED, f"Item {item.seq}: command {item.command} unsupported")
    if item.command in POSITIONAL_COMMANDS:
        position = _check_position(item)
        if not position.accepted:
            return position
    for field, valid, requirement in _PARAM_RULES[item.command]:
        if not valid(getattr(item, field)):
            return Check(_INVALID_PARAM[field], f"Item {item.seq}: {requirement}")
    if item.command == MissionCommand.DO_JUMP:
        target = item.param1
        if not _is_integer(target) or not first_item_seq <= target < count or target == item.seq:
            return Check(MissionResult.INVALID_PARAM1, f"Item {item.seq}: no jump target {target:g}")
    return ACCEPTED


def _check_position(item: MissionItem) -> Check:
    if item.frame == MissionFrame.MISSION:  # devguide: MISSION frame is for non-positional items
        return Check(MissionResult.UNSUPPORTED_FRAME, f"Item {item.seq}: position needs a real frame")
    if item.frame in GLOBAL_FRAMES:
        if not -_LAT_LIMIT_DEG_E7 <= item.x <= _LAT_LIMIT_DEG_E7:
            return Check(MissionResult.INVALID_PARAM5_X, f"Item {item.seq}: latitude out of range")
        if not -_LON_LIMIT_DEG_E7 <= item.y <= _LON_LIMIT_DEG_E7:
            return Check(MissionResult.INVALID_PARAM6_Y, f"Item {item.seq}: longitude out of range")
    if not math.isfinite(item.z):
        return Check(MissionResult.INVALID_PARAM7, f"Item {item.seq}: altitude must be finite")
    return ACCEPTED


def _coordinate_scale(frame: int) -> int:
    if frame in GLOBAL_FRAMES:
        return DEG_E7_PER_DEG
    if frame in LOCAL_FRAMES:
        return LOCAL_UNITS_PER_M
    return 1


def coordinates_from_float(frame: int, command: int, x: float, y: float) -> tuple[int, int] | Check:
    """A legacy MISSION_ITEM's float x, y as MISSION_ITEM_INT would carry them, or why they cannot be.

    Only a position must be representable: for a command whose x, y are not a position in a
    supported frame (they are "Empty" for every non-positional command we accept) a NaN becomes 0,
    so an old GCS that fills unused fields with NaN is not refused; the item's frame and command
    are judged afterwards by `check_item`. DO_SET_ACTUATOR's actuator values are scaled by 1e7, a
    NaN (unset) becoming INT32_MAX.
    """
    if command == MissionCommand.DO_SET_ACTUATOR:
        return tuple(round(_clamp_actuator(v) * ACTUATOR_SET_INT_SCALE) if math.isfinite(v) else _INT32_MAX
                     for v in (x, y))
    positional = (command in POSITIONAL_COMMANDS | LOCATED_PLAN_COMMANDS and frame in SUPPORTED_FRAMES
                  and frame != MissionFrame.MISSION)
    scale = _coordinate_scale(frame)
    converted = []
    for value, invalid in ((x, MissionResult.INVALID_PARAM5_X), (y, MissionResult.INVALID_PARAM6_Y)):
        scaled = round(value * scale) if math.isfinite(value) else None
        if scaled is None or not _INT32_MIN <= scaled <= _INT32_MAX:
            if positional:
                return Check(invalid, f"Coordinate {value!r} cannot be stored")
            scaled = 0
        converted.append(scaled)
    return converted[0], converted[1]


def _clamp_actuator(value: float) -> float:
    """An actuator value within what 1e-7 units in an int32 hold (beyond +-1 it saturates anyway)."""
    return max(-200.0, min(200.0, value))


def coordinate_to_float(frame: int, command: int, value: int) -> float:
    """The float a legacy MISSION_ITEM carries for a stored x or y (degrees, metres or as-is; a
    DO_SET_ACTUATOR value unscaled, NaN when unset)."""
    if command == MissionCommand.DO_SET_ACTUATOR:
        return math.nan if value == _INT32_MAX else value / ACTUATOR_SET_INT_SCALE
    return value / _coordinate_scale(frame)


_UNSCALED_FRAME = {MissionFrame.GLOBAL_INT: MissionFrame.GLOBAL,
                   MissionFrame.GLOBAL_RELATIVE_ALT_INT: MissionFrame.GLOBAL_RELATIVE_ALT}


def legacy_frame(frame: int) -> int:
    """The frame a float MISSION_ITEM reports: the _INT suffix means "latitude and longitude
    scaled by 1e7" (common.xml MAV_FRAME), which a float message is not, so the plain variant is
    named instead."""
    return _UNSCALED_FRAME.get(frame, frame)
