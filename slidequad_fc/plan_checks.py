"""The acceptance rules of the geofence and rally-point plans, and what the flight code reads from them.

The flight plan's rules are in mission_items (`check_item`); this module adds the two other
MAV_MISSION_TYPEs and dispatches on the type, so the mission server and the state file judge every
plan the same way. Items are kept exactly as uploaded (a download returns them number for number);
the shapes and points below are what the geofence and the return mode read from them.

Fence items (common.xml): NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION (param1 the polygon's
vertex count, repeated on each of its vertices, which follow one another), NAV_FENCE_CIRCLE_INCLUSION /
_EXCLUSION (param1 the radius [m]), NAV_FENCE_RETURN_POINT; x, y degrees * 1e7 in a global frame.
Rally items: NAV_RALLY_POINT, x, y degrees * 1e7, z the altitude in the item's frame.

Where the autopilots differ (`PlanRules`, one per profile):
- An item, when it arrives (both): a frame that is not global is UNSUPPORTED_FRAME (ArduPilot's
  check; PX4 refuses local frames the same way), a command of another plan type (a waypoint or a
  rally point in the fence) UNSUPPORTED, a param1 that is not finite INVALID_PARAM1 (ArduPilot;
  PX4 main too), latitude / longitude out of range INVALID_PARAM5_X / 6_Y.
- The vertex count: PX4 rounds param1 to the nearest whole number (2.5 reads 3) and refuses fewer
  than 3 at the item (INVALID_PARAM1 as PX4 main answers; older PX4 said MAV_MISSION_ERROR);
  ArduPilot truncates it, refuses it outside 0..255 at the item (INVALID_PARAM1) and judges the
  rest when the upload is complete (AC_PolyFence_loader's validation: MAV_MISSION_ERROR).
- The whole plan, when the last item has arrived: each polygon is a run of exactly `vertex count`
  items of one kind, at least 3; a circle's radius is above 0; at most one return point. PX4
  answers INVALID_PARAM1, ArduPilot MAV_MISSION_ERROR, each with a STATUSTEXT naming the item.
- Capacity: PX4 keeps 64 fence points and 8 rally points (its dataman sizes), ArduPilot as many
  as its storage holds (ours: 84 fence items, 10 rally points, the SITL figures); a larger
  MISSION_COUNT is MAV_MISSION_NO_SPACE.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from slidequad_fc.mission_items import (ACCEPTED, GLOBAL_FRAMES, MAX_MISSION_ITEMS, Check, MissionItem,
                                        check_item)
from slidequad_fc.mission_protocol import MissionCommand, MissionResult, MissionType

POLYGON_COMMANDS = frozenset({MissionCommand.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                              MissionCommand.NAV_FENCE_POLYGON_VERTEX_EXCLUSION})
CIRCLE_COMMANDS = frozenset({MissionCommand.NAV_FENCE_CIRCLE_INCLUSION, MissionCommand.NAV_FENCE_CIRCLE_EXCLUSION})
INCLUSION_COMMANDS = frozenset({MissionCommand.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                MissionCommand.NAV_FENCE_CIRCLE_INCLUSION})
FENCE_COMMANDS = POLYGON_COMMANDS | CIRCLE_COMMANDS | {MissionCommand.NAV_FENCE_RETURN_POINT}
RALLY_COMMANDS = frozenset({MissionCommand.NAV_RALLY_POINT})
DEG_E7 = 1e-7
_LAT_LIMIT, _LON_LIMIT = 900_000_000, 1_800_000_000


@dataclass(frozen=True)
class PlanRules:
    """How one autopilot judges fence and rally plans (module notes)."""

    fence_capacity: int
    rally_capacity: int
    plan_error: int             # the MAV_MISSION_RESULT of a plan refused as a whole
    rounds_vertex_count: bool   # PX4: nearest whole number; ArduPilot: truncated
    max_vertex_count: int       # beyond it param1 is refused at the item
    vertex_count_at_item: bool  # PX4: fewer than 3 vertices refused at the item

    def capacity(self, mission_type: int) -> int:
        return {MissionType.FENCE: self.fence_capacity, MissionType.RALLY: self.rally_capacity}.get(
            mission_type, MAX_MISSION_ITEMS)


PX4_RULES = PlanRules(64, 8, MissionResult.INVALID_PARAM1, True, 0xFFFF, True)
ARDUPILOT_RULES = PlanRules(84, 10, MissionResult.ERROR, False, 255, False)


# --- what the plans mean ---------------------------------------------------------------------------

@dataclass(frozen=True)
class FencePolygon:
    inclusion: bool
    vertices_deg: tuple[tuple[float, float], ...]  # (latitude, longitude)


@dataclass(frozen=True)
class FenceCircle:
    inclusion: bool
    center_deg: tuple[float, float]
    radius_m: float


@dataclass(frozen=True)
class FencePlan:
    """The shapes of an accepted fence plan (none: no fence uploaded). The return point is not
    among them: neither autopilot's multicopter flies to it."""

    polygons: tuple[FencePolygon, ...] = ()
    circles: tuple[FenceCircle, ...] = ()


@dataclass(frozen=True)
class RallyPoint:
    """Where a rally point is; the return lands there on the ground (modes/rtl.py), so its
    altitude is not read."""

    latitude_deg: float
    longitude_deg: float


def vertex_count(item: MissionItem, rules: PlanRules) -> int:
    """A polygon vertex's param1 as the autopilot reads it (-1 when it is no whole count at all)."""
    value = item.param1
    if not math.isfinite(value):
        return -1
    count = math.floor(value + 0.5) if rules.rounds_vertex_count else math.trunc(value)
    return count if 0 <= count <= rules.max_vertex_count else -1


def fence_plan(items: Sequence[MissionItem], rules: PlanRules = PX4_RULES) -> FencePlan:
    """The shapes an accepted fence plan describes."""
    polygons, circles = [], []
    index = 0
    while index < len(items):
        item = items[index]
        point = (item.x * DEG_E7, item.y * DEG_E7)
        if item.command in POLYGON_COMMANDS:
            count = vertex_count(item, rules)
            run = items[index:index + count]
            polygons.append(FencePolygon(item.command in INCLUSION_COMMANDS,
                                         tuple((v.x * DEG_E7, v.y * DEG_E7) for v in run)))
            index += max(count, 1)
            continue
        if item.command in CIRCLE_COMMANDS:
            circles.append(FenceCircle(item.command in INCLUSION_COMMANDS, point, float(item.param1)))
        index += 1
    return FencePlan(tuple(polygons), tuple(circles))


def rally_points(items: Sequence[MissionItem]) -> tuple[RallyPoint, ...]:
    return tuple(RallyPoint(item.x * DEG_E7, item.y * DEG_E7) for item in items)


# --- the rules -------------------------------------------------------------------------------------

def check_plan_item(item: MissionItem, count: int, first_item_seq: int, rules: PlanRules) -> Check:
    """An item's verdict as it arrives, by its plan type (the flight plan's: mission_items.check_item)."""
    if item.mission_type == MissionType.FENCE:
        return _check_fence_item(item, rules)
    if item.mission_type == MissionType.RALLY:
        return _check_located(item, RALLY_COMMANDS, "rally")
    return check_item(item, count, first_item_seq)


def check_plan(mission_type: int, items: Sequence[MissionItem], rules: PlanRules) -> Check:
    """The whole plan's verdict once every item has arrived (only fences have one beyond their items)."""
    if mission_type != MissionType.FENCE:
        return ACCEPTED
    return_points = 0
    index = 0
    while index < len(items):
        item = items[index]
        if item.command in POLYGON_COMMANDS:
            count = vertex_count(item, rules)
            if count < 3:
                return Check(rules.plan_error, f"Fence item {item.seq}: a polygon needs 3 or more vertices")
            run = items[index:index + count]
            if len(run) < count or any(v.command != item.command or vertex_count(v, rules) != count for v in run):
                return Check(rules.plan_error, f"Fence item {item.seq}: polygon of {count} vertices does not "
                                               f"have {count} vertex items of its kind")
            index += count
            continue
        if item.command in CIRCLE_COMMANDS and not item.param1 > 0.0:
            return Check(rules.plan_error, f"Fence item {item.seq}: circle radius must be above 0 m")
        if item.command == MissionCommand.NAV_FENCE_RETURN_POINT:
            return_points += 1
            if return_points > 1:
                return Check(rules.plan_error, f"Fence item {item.seq}: more than one return point")
        index += 1
    return ACCEPTED


def check_stored_plan(mission_type: int, items: Sequence[MissionItem], rules: PlanRules = PX4_RULES) -> Check:
    """A saved plan judged as its upload was: every item, then the whole."""
    for item in items:
        verdict = check_plan_item(item, len(items), 0, rules)
        if not verdict.accepted:
            return verdict
    return check_plan(mission_type, items, rules)


def _check_fence_item(item: MissionItem, rules: PlanRules) -> Check:
    verdict = _check_located(item, FENCE_COMMANDS, "fence")
    if not verdict.accepted or item.command == MissionCommand.NAV_FENCE_RETURN_POINT:
        return verdict
    if not math.isfinite(item.param1):
        return Check(MissionResult.INVALID_PARAM1, f"Fence item {item.seq}: param1 must be finite")
    if item.command in POLYGON_COMMANDS:
        count = vertex_count(item, rules)
        if count < 0 or (rules.vertex_count_at_item and count < 3):
            return Check(MissionResult.INVALID_PARAM1,
                         f"Fence item {item.seq}: vertex count {item.param1:g} is not 3..{rules.max_vertex_count}")
    elif rules.vertex_count_at_item and not item.param1 > 0.0:  # PX4 refuses a circle's radius at once
        return Check(MissionResult.INVALID_PARAM1, f"Fence item {item.seq}: circle radius must be above 0 m")
    return ACCEPTED


def _check_located(item: MissionItem, commands: frozenset[int], kind: str) -> Check:
    if item.frame not in GLOBAL_FRAMES:
        return Check(MissionResult.UNSUPPORTED_FRAME, f"{kind.title()} item {item.seq}: frame {item.frame} "
                                                      "is not a global frame")
    if item.command not in commands:
        return Check(MissionResult.UNSUPPORTED, f"{kind.title()} item {item.seq}: command {item.command} "
                                                f"is not a {kind} item")
    if not -_LAT_LIMIT <= item.x <= _LAT_LIMIT:
        return Check(MissionResult.INVALID_PARAM5_X, f"{kind.title()} item {item.seq}: latitude out of range")
    if not -_LON_LIMIT <= item.y <= _LON_LIMIT:
        return Check(MissionResult.INVALID_PARAM6_Y, f"{kind.title()} item {item.seq}: longitude out of range")
    if kind == "rally" and not math.isfinite(item.z):
        return Check(MissionResult.INVALID_PARAM7, f"Rally item {item.seq}: altitude must be finite")
    return ACCEPTED
