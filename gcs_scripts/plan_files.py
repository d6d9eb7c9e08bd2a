"""Mission plans in the two files ground stations exchange: QGroundControl's JSON `.plan` and the
`QGC WPL 110` text format (read and written by QGC, MAVProxy and Mission Planner).

Both formats as their reference readers take them (QGC MissionController / SimpleMissionItem /
MissionItem; pymavlink's mavwp, which MAVProxy uses):
- `.plan`: mission version 2; each SimpleItem carries `params` = [param1..param4, lat/x, lon/y,
  alt/z] with NaN as null, and `doJumpId` = its sequence number counted from 1 (home is 0);
  `plannedHomePosition` is [lat, lon, alt AMSL], all null when unknown. `Altitude`/`AltitudeMode`
  are QGC's editor state, written for global frames but not read: `frame` and params[6] are what
  QGC uploads.
- `.plan` geoFence (version 2): `polygons` [{inclusion, polygon: [[lat, lon], ...], version 1}],
  `circles` [{inclusion, circle: {center: [lat, lon], radius}, version 1}], optional
  `breachReturn` [lat, lon, alt]; rallyPoints (version 2): `points` [[lat, lon, alt], ...]. They
  are kept as the mission items QGC uploads for them (GeoFenceManager, RallyPointManager): each
  polygon vertex a NAV_FENCE_POLYGON_VERTEX_INCLUSION/EXCLUSION in MAV_FRAME_GLOBAL with param1
  the vertex count, polygons first, then each circle (param1 the radius), then the return point
  (MAV_FRAME_GLOBAL_RELATIVE_ALT); each rally point a NAV_RALLY_POINT in GLOBAL_RELATIVE_ALT;
  autocontinue off. A fence downloaded from a vehicle is written back only if it reads as QGC's
  shapes (whole polygons of one kind, then circles).
- WPL: a header line, then `seq current frame command param1-4 x y z autocontinue`, tab
  separated (QGC splits on tabs only; spaces are accepted on reading, as mavwp does). Line seq 0
  is the home (frame GLOBAL, command NAV_WAYPOINT, all zeros when unknown, which QGC reads as no
  home); mission items are seq 1..N.
WPL holds the mission only: writing a plan with a fence or rally points to it is an error.
Both number DO_JUMP targets the same way (first mission item = 1), so targets pass through as
they are. Floats are written with repr (the shortest text that reads back exactly), so a round
trip through either format gives an equal Plan. What a format cannot hold is an error, or a
warning when writing, never silently lost.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink  # the dialect only: mavutil picks MAVLink 1/2 at import

WPL_HEADER = "QGC WPL 110"
WPL_FIELDS = ("seq", "current", "frame", "command", "param1", "param2", "param3", "param4", "x", "y", "z",
              "autocontinue")
QGC_PLAN_VERSION, QGC_MISSION_VERSION, QGC_FENCE_RALLY_VERSION = 1, 2, 2

_FRAMES = frozenset(value for value, entry in mavlink.enums["MAV_FRAME"].items()
                    if not entry.name.endswith("_ENUM_END") and "_RESERVED_" not in entry.name)
_MAX_COMMAND = 0xFFFF  # MAV_CMD is a uint16 on the wire
# QGC's AltitudeMode (QGroundControlQmlGlobal::AltMode: 1 relative, 2 absolute, 4 terrain frame)
_ALTITUDE_MODE = {mavlink.MAV_FRAME_GLOBAL: 2, mavlink.MAV_FRAME_GLOBAL_INT: 2,
                  mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: 1,
                  mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT: 4, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: 4}
GLOBAL_FRAMES = frozenset(_ALTITUDE_MODE)
_JSON_FIELD = {"command": "command", "frame": "frame", "autocontinue": "autoContinue", "param1": "params[0]",
               "param2": "params[1]", "param3": "params[2]", "param4": "params[3]", "x": "params[4]",
               "y": "params[5]", "z": "params[6]"}


def _float(value) -> float:
    """float(value), with every NaN as the one `math.nan` object: tuple and dataclass equality try
    identity first, so plans holding NaN params compare equal."""
    number = float(value)
    return math.nan if math.isnan(number) else number


@dataclass(frozen=True)
class PlanItem:
    """One mission item as a GCS plans it.

    A DO_JUMP's param1 counts mission items from 1 (home is 0), as both file formats and QGC
    number them; an uploader to a vehicle whose first mission item is seq 0 (PX4) subtracts 1.
    """

    command: int                                  # MAV_CMD
    frame: int                                    # MAV_FRAME
    params: tuple[float, float, float, float]     # param1..param4, NaN allowed
    x: float                                      # latitude [deg] in global frames, else local x [m]
    y: float                                      # longitude [deg], else local y [m]
    z: float                                      # altitude [m] in the frame's reference
    autocontinue: bool = True

    def __post_init__(self):
        params = tuple(_float(p) for p in self.params)
        if len(params) != 4:
            raise ValueError(f"PlanItem needs 4 params (param1..param4), got {len(params)}")
        object.__setattr__(self, "params", params)
        for name in ("x", "y", "z"):
            object.__setattr__(self, name, _float(getattr(self, name)))


@dataclass(frozen=True)
class Plan:
    """A mission as a GCS saves it: the items, and the planning context around them."""

    items: tuple[PlanItem, ...]                       # mission items only (never the home line)
    home: tuple[float, float, float] | None = None    # planned home lat_deg, lon_deg, alt_m (AMSL)
    cruise_speed_mps: float | None = None
    hover_speed_mps: float | None = None
    fence: tuple[PlanItem, ...] = ()                  # the geofence as QGC uploads it (module notes)
    rally: tuple[PlanItem, ...] = ()                  # the rally points as QGC uploads them

    def __post_init__(self):
        object.__setattr__(self, "items", tuple(self.items))
        object.__setattr__(self, "fence", tuple(self.fence))
        object.__setattr__(self, "rally", tuple(self.rally))
        if self.home is not None:
            home = tuple(_float(v) for v in self.home)
            if len(home) != 3:
                raise ValueError(f"Plan home is (lat_deg, lon_deg, alt_m), got {len(home)} values")
            object.__setattr__(self, "home", home)
        for name in ("cruise_speed_mps", "hover_speed_mps"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _float(getattr(self, name)))


class PlanFileError(ValueError):
    """A plan file (or a plan to be written) that the format cannot hold; the message names the
    file, the line (WPL) or JSON path (.plan) and the field, and what was wrong."""


class _Bad(Exception):
    """A field-level problem, located by the caller (line number or JSON path)."""

    def __init__(self, field: str, what: str):
        super().__init__(what)
        self.field, self.what = field, what


# --- checks shared by readers and writers (nothing is written that would not read back) --------

def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _check_item(item: PlanItem, item_count: int) -> None:
    if not (_is_int(item.command) and 0 <= item.command <= _MAX_COMMAND):
        raise _Bad("command", f"{item.command!r} is not a MAV_CMD (an integer 0-{_MAX_COMMAND})")
    if not (_is_int(item.frame) and item.frame in _FRAMES):
        raise _Bad("frame", f"{item.frame!r} is not a MAV_FRAME")
    numbers = dict(zip(("param1", "param2", "param3", "param4"), item.params)) | {"x": item.x, "y": item.y, "z": item.z}
    for field, value in numbers.items():
        if math.isinf(value):
            raise _Bad(field, f"{value} is not a number (NaN is allowed, infinity is not)")
    if item.frame in GLOBAL_FRAMES:
        _check_lat_lon(item.x, item.y, "x", "y")
    if item.command == mavlink.MAV_CMD_DO_JUMP:
        target = item.params[0]
        if not (math.isfinite(target) and target == int(target) and 1 <= target <= item_count):
            raise _Bad("param1", f"DO_JUMP target {target} is not a mission item (1-{item_count})")


def _check_lat_lon(lat_deg: float, lon_deg: float, lat_field: str, lon_field: str) -> None:
    if not -90.0 <= lat_deg <= 90.0 and not math.isnan(lat_deg):
        raise _Bad(lat_field, f"latitude {lat_deg!r} outside [-90, 90] deg")
    if not -180.0 <= lon_deg <= 180.0 and not math.isnan(lon_deg):
        raise _Bad(lon_field, f"longitude {lon_deg!r} outside [-180, 180] deg")


def _check_plan_for_writing(path, plan: Plan) -> None:
    for name, items in (("items", plan.items), ("fence", plan.fence), ("rally", plan.rally)):
        for index, item in enumerate(items):
            try:
                _check_item(item, len(items))
            except _Bad as bad:
                raise PlanFileError(f"{path}: {name}[{index}]: field '{bad.field}': {bad.what}") from None
    if plan.home is not None:
        try:
            _check_lat_lon(plan.home[0], plan.home[1], "lat_deg", "lon_deg")
            if not all(math.isfinite(v) for v in plan.home):
                raise _Bad("home", f"{plan.home} is not a position (NaN or infinite)")
        except _Bad as bad:
            raise PlanFileError(f"{path}: home: field '{bad.field}': {bad.what}") from None
    for name in ("cruise_speed_mps", "hover_speed_mps"):
        speed = getattr(plan, name)
        if speed is not None and not (math.isfinite(speed) and speed > 0):
            raise PlanFileError(f"{path}: {name}: {speed!r} is not a positive speed")


# --- either format --------------------------------------------------------------------------

def read_plan(path) -> Plan:
    """A plan from a QGC `.plan` (JSON) or `QGC WPL 110` file, told apart by content."""
    text = _read_text(path)
    if text.lstrip().startswith("{"):
        return _parse_qgc_plan(text, path)
    first_line = text.split("\n", 1)[0].strip()
    if first_line.startswith("QGC WPL"):
        return _parse_wpl(text, path)
    raise PlanFileError(f"{path}: line 1: neither a QGC .plan (JSON) nor a {WPL_HEADER} file "
                        f"(starts {first_line[:40]!r})")


def write_plan(path, plan: Plan) -> None:
    """Write `plan` in the format the extension names: .plan -> QGC JSON, .waypoints/.txt -> WPL."""
    suffix = Path(path).suffix.lower()
    if suffix == ".plan":
        write_qgc_plan(path, plan)
    elif suffix in (".waypoints", ".txt"):
        write_wpl(path, plan)
    else:
        raise PlanFileError(f"{path}: unknown plan extension {suffix!r} (use .plan, .waypoints or .txt)")


def _read_text(path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as error:
        raise PlanFileError(f"{path}: not UTF-8 text ({error.reason} at byte {error.start})") from None


# --- QGroundControl .plan ---------------------------------------------------------------------

def read_qgc_plan(path) -> Plan:
    """A plan from a QGC `.plan`: simple mission items, the geofence and the rally points."""
    return _parse_qgc_plan(_read_text(path), path)


def write_qgc_plan(path, plan: Plan) -> None:
    """`plan` as QGC saves one (keys sorted, 4-space indent), so QGC opens it and diffs stay small."""
    _check_plan_for_writing(path, plan)
    mission = {"version": QGC_MISSION_VERSION, "firmwareType": mavlink.MAV_AUTOPILOT_PX4,
               "vehicleType": mavlink.MAV_TYPE_QUADROTOR,
               "plannedHomePosition": list(plan.home) if plan.home is not None else [None, None, None],
               "items": [_json_item(item, seq) for seq, item in enumerate(plan.items, start=1)]}
    if plan.cruise_speed_mps is not None:
        mission["cruiseSpeed"] = _json_number(plan.cruise_speed_mps)
    if plan.hover_speed_mps is not None:
        mission["hoverSpeed"] = _json_number(plan.hover_speed_mps)
    document = {"fileType": "Plan", "version": QGC_PLAN_VERSION, "groundStation": "QGroundControl",
                "mission": mission, "geoFence": _json_fence(path, plan.fence),
                "rallyPoints": {"points": [[_json_number(v) for v in (p.x, p.y, p.z)] for p in plan.rally],
                                "version": QGC_FENCE_RALLY_VERSION}}
    text = json.dumps(document, indent=4, sort_keys=True, allow_nan=False) + "\n"  # QGC's own layout
    Path(path).write_text(text, encoding="utf-8")


def _json_item(item: PlanItem, seq: int) -> dict:
    params = [_json_number(v) for v in (*item.params, item.x, item.y, item.z)]
    saved = {"type": "SimpleItem", "autoContinue": bool(item.autocontinue), "command": item.command,
             "doJumpId": seq, "frame": item.frame, "params": params}
    if item.frame in _ALTITUDE_MODE:
        saved.update({"AltitudeMode": _ALTITUDE_MODE[item.frame], "Altitude": params[6], "AMSLAltAboveTerrain": None})
    return saved


def _json_number(value: float):
    """NaN as null (as QGC writes it); whole numbers without a fraction, as QGC writes them."""
    if math.isnan(value):
        return None
    return int(value) if value == int(value) and abs(value) < 2 ** 53 else value


def _no_json_constants(name: str):
    raise ValueError(f"{name} is not JSON (a .plan writes NaN as null)")


def _parse_qgc_plan(text: str, path) -> Plan:
    try:
        document = json.loads(text, parse_constant=_no_json_constants)
    except json.JSONDecodeError as error:
        raise PlanFileError(f"{path}: line {error.lineno} column {error.colno}: not valid JSON ({error.msg})") from None
    except ValueError as error:
        raise PlanFileError(f"{path}: {error}") from None
    reader = _JsonReader(path)
    reader.object(document, "(top level)")
    file_type = reader.member(document, "fileType", "", str)
    if file_type != "Plan":
        raise reader.error("fileType", f"{file_type!r}, a QGC plan file has 'Plan'")
    reader.member(document, "groundStation", "", str)  # QGC refuses a file without it
    reader.version(document, "", QGC_PLAN_VERSION)
    fence = _read_fence(reader, document)
    rally = _read_rally(reader, document)

    mission = reader.member(document, "mission", "", dict)
    reader.version(mission, "mission", QGC_MISSION_VERSION)
    reader.member(mission, "firmwareType", "mission", int)
    if "vehicleType" in mission:
        reader.member(mission, "vehicleType", "mission", int)
    speeds = [reader.speed(mission, key) for key in ("cruiseSpeed", "hoverSpeed")]
    home = reader.home(reader.member(mission, "plannedHomePosition", "mission", list))
    raw_items = reader.member(mission, "items", "mission", list)
    parsed = [reader.item(raw, f"mission.items[{index}]") for index, raw in enumerate(raw_items)]
    items = _resolve_jumps(reader, parsed)
    for index, item in enumerate(items):
        try:
            _check_item(item, len(items))
        except _Bad as bad:
            raise reader.error(f"mission.items[{index}].{_JSON_FIELD[bad.field]}", bad.what) from None
    return Plan(tuple(items), home, *speeds, fence=fence, rally=rally)


_POLYGON_COMMANDS = {True: mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                     False: mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
_CIRCLE_COMMANDS = {True: mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, False: mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}


def fence_polygon(vertices, inclusion: bool = True) -> list[PlanItem]:
    """A polygon's vertex items as QGC uploads them; `vertices` [(lat_deg, lon_deg), ...]."""
    vertices = list(vertices)
    return [PlanItem(_POLYGON_COMMANDS[inclusion], mavlink.MAV_FRAME_GLOBAL, (float(len(vertices)), 0.0, 0.0, 0.0),
                     lat, lon, 0.0, autocontinue=False) for lat, lon in vertices]


def fence_circle(lat_deg: float, lon_deg: float, radius_m: float, inclusion: bool = True) -> PlanItem:
    return PlanItem(_CIRCLE_COMMANDS[inclusion], mavlink.MAV_FRAME_GLOBAL, (radius_m, 0.0, 0.0, 0.0),
                    lat_deg, lon_deg, 0.0, autocontinue=False)


def fence_return_point(lat_deg: float, lon_deg: float, alt_m: float) -> PlanItem:
    return PlanItem(mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                    (0.0, 0.0, 0.0, 0.0), lat_deg, lon_deg, alt_m, autocontinue=False)


def rally_point(lat_deg: float, lon_deg: float, alt_m: float) -> PlanItem:
    return PlanItem(mavlink.MAV_CMD_NAV_RALLY_POINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, 0.0),
                    lat_deg, lon_deg, alt_m, autocontinue=False)


def _read_fence(reader: "_JsonReader", document: dict) -> tuple[PlanItem, ...]:
    if "geoFence" not in document:
        return ()
    fence = reader.member(document, "geoFence", "", dict)
    reader.version(fence, "geoFence", QGC_FENCE_RALLY_VERSION)
    items: list[PlanItem] = []
    for index, raw in enumerate(reader.member(fence, "polygons", "geoFence", list) if "polygons" in fence else []):
        where = f"geoFence.polygons[{index}]"
        reader.object(raw, where)
        inclusion = reader.member(raw, "inclusion", where, bool)
        vertices = [reader.lat_lon(v, f"{where}.polygon[{i}]")
                    for i, v in enumerate(reader.member(raw, "polygon", where, list))]
        if len(vertices) < 3:
            raise reader.error(f"{where}.polygon", f"{len(vertices)} vertices; a polygon needs 3 or more")
        items += fence_polygon(vertices, inclusion)
    for index, raw in enumerate(reader.member(fence, "circles", "geoFence", list) if "circles" in fence else []):
        where = f"geoFence.circles[{index}]"
        reader.object(raw, where)
        inclusion = reader.member(raw, "inclusion", where, bool)
        circle = reader.member(raw, "circle", where, dict)
        lat, lon = reader.lat_lon(reader.member(circle, "center", f"{where}.circle", list), f"{where}.circle.center")
        if "radius" not in circle:
            raise reader.error(f"{where}.circle.radius", "missing")
        radius = reader.number(circle["radius"], f"{where}.circle.radius")
        if not (math.isfinite(radius) and radius > 0):
            raise reader.error(f"{where}.circle.radius", f"{radius!r} is not a positive radius [m]")
        items.append(fence_circle(lat, lon, radius, inclusion))
    if fence.get("breachReturn") is not None:
        point = reader.member(fence, "breachReturn", "geoFence", list)
        if len(point) != 3:
            raise reader.error("geoFence.breachReturn", f"expected [lat, lon, alt], got {len(point)} values")
        lat, lon = reader.lat_lon(point[:2], "geoFence.breachReturn")
        items.append(fence_return_point(lat, lon, reader.number(point[2], "geoFence.breachReturn[2]")))
    return tuple(items)


def _read_rally(reader: "_JsonReader", document: dict) -> tuple[PlanItem, ...]:
    if "rallyPoints" not in document:
        return ()
    rally = reader.member(document, "rallyPoints", "", dict)
    reader.version(rally, "rallyPoints", QGC_FENCE_RALLY_VERSION)
    items = []
    for index, raw in enumerate(reader.member(rally, "points", "rallyPoints", list)):
        where = f"rallyPoints.points[{index}]"
        if not isinstance(raw, list) or len(raw) != 3:
            raise reader.error(where, "expected [lat, lon, alt]")
        lat, lon = reader.lat_lon(raw[:2], where)
        alt = reader.number(raw[2], f"{where}[2]")
        if not math.isfinite(alt):
            raise reader.error(f"{where}[2]", "null altitude")
        items.append(rally_point(lat, lon, alt))
    return tuple(items)


def _json_fence(path, fence: tuple[PlanItem, ...]) -> dict:
    """The fence items back as QGC's shapes (its GeoFenceManager's reading); PlanFileError if they are not."""
    polygons, circles, breach_return = [], [], None
    index = 0
    while index < len(fence):
        item = fence[index]
        where = f"{path}: fence[{index}]"
        if item.command in _POLYGON_COMMANDS.values():
            count = int(item.params[0]) if math.isfinite(item.params[0]) else 0
            run = fence[index:index + count]
            if count < 3 or len(run) < count or any(v.command != item.command or v.params[0] != item.params[0]
                                                    for v in run):
                raise PlanFileError(f"{where}: not a whole polygon of {item.params[0]:g} vertices of one kind")
            if circles or breach_return is not None:
                raise PlanFileError(f"{where}: a polygon after a circle or return point does not fit a .plan")
            polygons.append({"inclusion": item.command == _POLYGON_COMMANDS[True],
                             "polygon": [[v.x, v.y] for v in run], "version": 1})
            index += count
            continue
        if item.command in _CIRCLE_COMMANDS.values():
            if breach_return is not None:
                raise PlanFileError(f"{where}: a circle after the return point does not fit a .plan")
            circles.append({"circle": {"center": [item.x, item.y], "radius": _json_number(item.params[0])},
                            "inclusion": item.command == _CIRCLE_COMMANDS[True], "version": 1})
        elif item.command == mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT and breach_return is None:
            breach_return = [item.x, item.y, _json_number(item.z)]
        else:
            raise PlanFileError(f"{where}: command {item.command} is not a fence item a .plan holds")
        index += 1
    document = {"circles": circles, "polygons": polygons, "version": QGC_FENCE_RALLY_VERSION}
    if breach_return is not None:
        document["breachReturn"] = breach_return
    return document


def _resolve_jumps(reader: "_JsonReader", parsed: list[tuple[PlanItem, int | None]]) -> list[PlanItem]:
    """DO_JUMP param1 names a doJumpId; QGC loads it as that item's sequence number (1-based)."""
    seq_of_jump_id = {jump_id: seq for seq, (_, jump_id) in enumerate(parsed, start=1) if jump_id is not None}
    items = []
    for index, (item, _) in enumerate(parsed):
        if item.command == mavlink.MAV_CMD_DO_JUMP and math.isfinite(item.params[0]):
            target = seq_of_jump_id.get(item.params[0])
            if target is None:
                raise reader.error(f"mission.items[{index}].params[0]",
                                   f"DO_JUMP to doJumpId {item.params[0]:g}, which no item has")
            item = PlanItem(item.command, item.frame, (float(target), *item.params[1:]), item.x, item.y, item.z,
                            item.autocontinue)
        items.append(item)
    return items


class _JsonReader:
    """Typed access into a parsed .plan; every error names the JSON path."""

    _KIND_NAMES = {str: "a string", int: "an integer", dict: "an object", list: "an array", bool: "true or false"}

    def __init__(self, path):
        self.path = path

    def error(self, where: str, what: str) -> PlanFileError:
        return PlanFileError(f"{self.path}: {where}: {what}")

    @staticmethod
    def _join(parent: str, key: str) -> str:
        return f"{parent}.{key}" if parent else key

    def object(self, value, where: str) -> dict:
        if not isinstance(value, dict):
            raise self.error(where, f"expected an object, got {_json_kind(value)}")
        return value

    def member(self, obj: dict, key: str, parent: str, kind):
        where = self._join(parent, key)
        if key not in obj:
            raise self.error(where, "missing")
        value = obj[key]
        wrong_bool = isinstance(value, bool) and kind is not bool
        if wrong_bool or not isinstance(value, kind):
            raise self.error(where, f"expected {self._KIND_NAMES[kind]}, got {_json_kind(value)}")
        return value

    def version(self, obj: dict, parent: str, supported: int) -> None:
        version = self.member(obj, "version", parent, int)
        if version != supported:
            raise self.error(self._join(parent, "version"), f"version {version} not supported (only {supported})")

    def number(self, value, where: str) -> float:
        """A JSON number, or null for NaN."""
        if value is None:
            return math.nan
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(where, f"expected a number or null, got {_json_kind(value)}")
        return float(value)

    def speed(self, mission: dict, key: str) -> float | None:
        if key not in mission:
            return None
        speed = self.number(mission[key], f"mission.{key}")
        if not (math.isfinite(speed) and speed > 0):
            raise self.error(f"mission.{key}", f"{mission[key]!r} is not a positive speed [m/s]")
        return speed

    def home(self, position: list) -> tuple[float, float, float] | None:
        where = "mission.plannedHomePosition"
        if len(position) != 3:
            raise self.error(where, f"expected [lat, lon, alt], got {len(position)} values")
        lat, lon, alt = (self.number(v, f"{where}[{i}]") for i, v in enumerate(position))
        if all(math.isnan(v) for v in (lat, lon, alt)):
            return None  # QGC saves an unknown home as nulls
        for index, value in enumerate((lat, lon, alt)):
            if math.isnan(value):
                raise self.error(f"{where}[{index}]", "null in a home position that is otherwise set")
        try:
            _check_lat_lon(lat, lon, "[0]", "[1]")
        except _Bad as bad:
            raise self.error(f"{where}{bad.field}", bad.what) from None
        return lat, lon, alt

    def lat_lon(self, value, where: str) -> tuple[float, float]:
        """[lat, lon] in degrees, both numbers."""
        if not isinstance(value, list) or len(value) != 2:
            raise self.error(where, "expected [lat, lon]")
        lat, lon = (self.number(v, f"{where}[{i}]") for i, v in enumerate(value))
        if not (math.isfinite(lat) and math.isfinite(lon)):
            raise self.error(where, "null coordinate")
        try:
            _check_lat_lon(lat, lon, "[0]", "[1]")
        except _Bad as bad:
            raise self.error(f"{where}{bad.field}", bad.what) from None
        return lat, lon

    def item(self, raw, where: str) -> tuple[PlanItem, int | None]:
        """The item and its doJumpId (None when absent)."""
        self.object(raw, where)
        item_type = self.member(raw, "type", where, str)
        if item_type == "ComplexItem":
            kind = raw.get("complexItemType", "?")
            raise self.error(where, f"complex item {kind!r} not supported by this tool (only SimpleItem); "
                                    "replace it with simple waypoints")
        if item_type != "SimpleItem":
            raise self.error(f"{where}.type", f"unknown item type {item_type!r}")
        command = self.member(raw, "command", where, int)
        frame = self.member(raw, "frame", where, int)
        autocontinue = self.member(raw, "autoContinue", where, bool)
        jump_id = self.member(raw, "doJumpId", where, int) if "doJumpId" in raw else None
        params = self.member(raw, "params", where, list)
        if len(params) != 7:
            raise self.error(f"{where}.params", f"expected 7 values (param1-4, lat/x, lon/y, alt/z), got {len(params)}")
        values = [self.number(v, f"{where}.params[{i}]") for i, v in enumerate(params)]
        return PlanItem(command, frame, tuple(values[:4]), *values[4:], autocontinue=autocontinue), jump_id


def _json_kind(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return f"string {value[:30]!r}"
    return {dict: "an object", list: "an array"}.get(type(value), f"number {value!r}")


# --- QGC WPL 110 --------------------------------------------------------------------------------

def read_wpl(path) -> Plan:
    """A plan from a `QGC WPL 110` file; line seq 0 is the home."""
    return _parse_wpl(_read_text(path), path)


def write_wpl(path, plan: Plan) -> None:
    """`plan` as `QGC WPL 110`, tab separated, home as line 0; planning speeds do not fit (warning)."""
    _check_plan_for_writing(path, plan)
    if plan.fence or plan.rally:
        raise PlanFileError(f"{path}: {WPL_HEADER} holds the mission only; write the geofence and rally points "
                            "to a .plan")
    if plan.home is not None and plan.home[0] == 0 and plan.home[1] == 0:
        raise PlanFileError(f"{path}: home: a home at 0 deg, 0 deg reads back as 'no home' in {WPL_HEADER}")
    dropped = [name for name in ("cruise_speed_mps", "hover_speed_mps") if getattr(plan, name) is not None]
    if dropped:
        warnings.warn(f"{path}: {WPL_HEADER} has no place for {' or '.join(dropped)}; not written", stacklevel=2)
    home = plan.home if plan.home is not None else (0.0, 0.0, 0.0)
    rows = [(0, 1, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0, 0.0, *home, 1)]
    rows += [(seq, 0, item.frame, item.command, *item.params, item.x, item.y, item.z, int(bool(item.autocontinue)))
             for seq, item in enumerate(plan.items, start=1)]
    lines = [WPL_HEADER] + ["\t".join(_wpl_text(v) for v in row) for row in rows]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def _wpl_text(value) -> str:
    return str(value) if isinstance(value, int) else repr(float(value))  # repr: shortest exact; NaN as 'nan'


def _parse_wpl(text: str, path) -> Plan:
    lines = text.splitlines()
    header = lines[0].strip() if lines else ""
    if header != WPL_HEADER:
        raise PlanFileError(f"{path}: line 1: header {header!r} not supported (only {WPL_HEADER!r})")
    home: tuple[float, float, float] | None = None
    items: list[PlanItem] = []
    item_lines: list[int] = []
    seen_home = False
    for number, line in enumerate(lines[1:], start=2):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):  # mavwp writes '#' comment lines
            continue
        try:
            row = _wpl_row(stripped, expected_seq=len(items) + seen_home)
        except _Bad as bad:
            raise PlanFileError(f"{path}: line {number}: field '{bad.field}': {bad.what}") from None
        except ValueError as error:
            raise PlanFileError(f"{path}: line {number}: {error}") from None
        if not seen_home:
            home = _wpl_home(row, path, number)
            seen_home = True
        else:
            items.append(row[1])
            item_lines.append(number)
    if not seen_home:
        raise PlanFileError(f"{path}: line {len(lines) + 1}: no home line (seq 0)")
    for number, item in zip(item_lines, items):
        try:
            _check_item(item, len(items))
        except _Bad as bad:
            raise PlanFileError(f"{path}: line {number}: field '{bad.field}': {bad.what}") from None
    return Plan(tuple(items), home)


def _wpl_row(line: str, expected_seq: int) -> tuple[dict, PlanItem]:
    """The raw integer fields and the item of one line (mavwp splits on any whitespace too)."""
    fields = line.split()
    if len(fields) != len(WPL_FIELDS):
        raise ValueError(f"expected {len(WPL_FIELDS)} fields ({' '.join(WPL_FIELDS)}), got {len(fields)}")
    named = dict(zip(WPL_FIELDS, fields))
    ints = {name: _wpl_int(named[name], name) for name in ("seq", "current", "frame", "command", "autocontinue")}
    if ints["seq"] != expected_seq:
        raise _Bad("seq", f"expected {expected_seq} (lines are numbered consecutively from 0), got {ints['seq']}")
    for flag in ("current", "autocontinue"):
        if ints[flag] not in (0, 1):
            raise _Bad(flag, f"expected 0 or 1, got {ints[flag]}")
    floats = {name: _wpl_float(named[name], name) for name in WPL_FIELDS[4:11]}
    item = PlanItem(ints["command"], ints["frame"], tuple(floats[f"param{i}"] for i in range(1, 5)),
                    floats["x"], floats["y"], floats["z"], autocontinue=bool(ints["autocontinue"]))
    return ints, item


def _wpl_home(row: tuple[dict, PlanItem], path, number: int) -> tuple[float, float, float] | None:
    ints, item = row
    try:
        if ints["frame"] != mavlink.MAV_FRAME_GLOBAL:
            raise _Bad("frame", f"the home line (seq 0) is in MAV_FRAME_GLOBAL (0), got {ints['frame']}")
        if ints["command"] not in (mavlink.MAV_CMD_NAV_WAYPOINT, 0):  # Mission Planner writes 0 (mavwp reads it)
            raise _Bad("command", f"the home line (seq 0) is NAV_WAYPOINT (16), got {ints['command']}")
        if item.x == 0 and item.y == 0:
            return None  # ArduPilot's and QGC's "no home"
        _check_lat_lon(item.x, item.y, "x", "y")
        for field in ("x", "y", "z"):
            if not math.isfinite(getattr(item, field)):
                raise _Bad(field, f"home {field} must be a number, got {getattr(item, field)}")
    except _Bad as bad:
        raise PlanFileError(f"{path}: line {number}: field '{bad.field}': {bad.what}") from None
    return item.x, item.y, item.z


def _wpl_int(text: str, name: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise _Bad(name, f"expected an integer, got {text!r}") from None


def _wpl_float(text: str, name: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise _Bad(name, f"expected a number (or nan), got {text!r}") from None
