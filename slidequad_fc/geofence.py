"""The geofence: the uploaded shapes in the local frame, and PX4's and ArduPilot's breach checks.

Geometry (pure, local north-east metres): a point in a polygon by the crossing rule (PX4's
geofence.cpp and ArduPilot's polygon test use the same even-odd rule), its distance to the
polygon's edges, and a circle's. `FenceShapes.breach_distance_m` is how far past the fence a point
is (> 0: breached; <= 0: inside, by that much): the worst over every shape, an inclusion shape
breached outside it, an exclusion shape inside it. Both autopilots demand all inclusion shapes
at once and no exclusion shape.

PX4 (`Px4Geofence`, the navigator's geofence_breach_check): every 200 ms, judged on the estimate,
three flags: beyond GF_MAX_HOR_DIST from home, above GF_MAX_VER_DIST (the failsafe judges that
one, slidequad_fc/failsafe.py), outside the uploaded fence. GF_PREDICT 1 judges the point the
vehicle would stop at instead of where it is (PX4's multicopter braking distance, here
v^2 / (2 MPC_ACC_HOR) along the velocity), so the action comes before the fence. Nothing is judged
with GF_ACTION 0. The failsafe flies GF_ACTION (failsafe.py); the texts are the health check's
("Geofence violation: exceeding maximum distance to Home", "... approaching or outside geofence"),
once per breach, armed. A mission with an item outside the fence is not flown ("Geofence
violation for waypoint N"). A reposition (Go to) outside the fence is not flown ("Reposition is
outside geofence"; the vehicle holds where it is), unless GF_ACTION is none or a warning.

ArduPilot (`ArduFence`, AC_Fence and Copter's fence_check at 25 Hz): with FENCE_ENABLE, FENCE_TYPE
says which fences count (bit 1 the maximum altitude FENCE_ALT_MAX above home, bit 2 the circle of
FENCE_RADIUS around home, bit 4 the uploaded polygons and circles). A new breach is announced
(AC_Fence's "Polygon fence breached", "Max Alt and Circle fences breached") and flown as FENCE_ACTION says: 0 report only, 1 RTL (Land
without home), 2 Land, 3 SmartRTL or RTL (no SmartRTL here: RTL), 4 Brake, 5 SmartRTL or Land
(Land); on the ground the vehicle disarms instead, and more than 100 m past the fence it lands
(AC_FENCE_GIVE_UP_DISTANCE). A breach still standing 20 m further out (AC_Fence's backup
distance, the altitude and circle fences only) is a new breach again, so a vehicle flown on
outwards is acted on again; back inside, "Polygon fence breach cleared". The action is a mode change, which the pilot may change again (ArduPilot's
manual recovery). FENCE_MARGIN keeps the return below the altitude fence: RTL's return altitude is
at most FENCE_ALT_MAX - FENCE_MARGIN (Copter's ModeRTL with get_safe_alt_max). FENCE_STATUS
reports the state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum, IntFlag
from typing import Sequence

from slidequad_fc.events import Severity, StatusText
from slidequad_fc.geodesy import LocalProjection
from slidequad_fc.mission_items import MissionStore
from slidequad_fc.mission_protocol import MissionType
from slidequad_fc.params import ParamDef, ParamKind
from slidequad_fc.plan_checks import ARDUPILOT_RULES, PX4_RULES, FencePlan, fence_plan

PARAMS = (
    ParamDef("GF_MAX_HOR_DIST", 0.0, 0.0, 10000.0, "m", "Maximum horizontal distance from home (0: no limit)"),
    ParamDef("GF_PREDICT", 0, 0, 1, "", "Judge the geofence at the point the vehicle would stop at", kind=ParamKind.INT32),
    ParamDef("FENCE_ENABLE", 0, 0, 1, "", "ArduPilot fence: 1 enabled", kind=ParamKind.INT32),
    ParamDef("FENCE_TYPE", 7, 0, 7, "", "Fences that count: 1 max altitude, 2 circle around home, 4 polygons/circles",
             kind=ParamKind.INT32),
    ParamDef("FENCE_ACTION", 1, 0, 5, "",
             "Breach action: 0 report, 1 RTL or Land, 2 Land, 3 SmartRTL or RTL, 4 Brake, 5 SmartRTL or Land",
             kind=ParamKind.INT32),
    ParamDef("FENCE_RADIUS", 300.0, 30.0, 10000.0, "m", "Circle fence radius around home"),
    ParamDef("FENCE_ALT_MAX", 100.0, 10.0, 1000.0, "m", "Maximum altitude above home"),
    ParamDef("FENCE_MARGIN", 2.0, 1.0, 10.0, "m", "Distance kept from the fence: RTL stays this far below FENCE_ALT_MAX"),
)

PX4_CHECK_INTERVAL_US = 200_000  # PX4 GEOFENCE_CHECK_INTERVAL_US
GIVE_UP_DISTANCE_M = 100.0       # ArduPilot AC_FENCE_GIVE_UP_DISTANCE: beyond it, land
BACKUP_DISTANCE_M = 20.0         # ArduPilot AC_FENCE_*_BACKUP_DISTANCE: breached again this much further out
MAX_DISTANCE_TEXT = "Geofence violation: exceeding maximum distance to Home"
OUTSIDE_FENCE_TEXT = "Geofence violation: approaching or outside geofence"
Point = tuple[float, float]  # (north, east) [m]


def point_in_polygon(point: Point, vertices: Sequence[Point]) -> bool:
    """Even-odd rule: a ray from the point crosses the boundary an odd number of times."""
    north, east = point
    inside = False
    previous = vertices[-1]
    for vertex in vertices:
        (n1, e1), (n2, e2) = previous, vertex
        if (e1 > east) != (e2 > east) and north < (n2 - n1) * (east - e1) / (e2 - e1) + n1:
            inside = not inside
        previous = vertex
    return inside


def distance_to_segment(point: Point, a: Point, b: Point) -> float:
    dn, de = b[0] - a[0], b[1] - a[1]
    length2 = dn * dn + de * de
    t = 0.0 if length2 == 0.0 else max(0.0, min(1.0, ((point[0] - a[0]) * dn + (point[1] - a[1]) * de) / length2))
    return math.hypot(point[0] - (a[0] + t * dn), point[1] - (a[1] + t * de))


def distance_to_edges(point: Point, vertices: Sequence[Point]) -> float:
    return min(distance_to_segment(point, vertices[i - 1], vertices[i]) for i in range(len(vertices)))


def segments_intersect(a: Point, b: Point, c: Point, d: Point) -> bool:
    """Whether segment ab crosses segment cd (touching counts)."""
    def orient(p, q, r):
        value = (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
        return 0 if abs(value) < 1e-12 else (1 if value > 0 else -1)

    def on_segment(p, q, r):
        return min(p[0], r[0]) - 1e-9 <= q[0] <= max(p[0], r[0]) + 1e-9 and \
            min(p[1], r[1]) - 1e-9 <= q[1] <= max(p[1], r[1]) + 1e-9
    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if o1 != o2 and o3 != o4:
        return True
    return ((o1 == 0 and on_segment(a, c, b)) or (o2 == 0 and on_segment(a, d, b))
            or (o3 == 0 and on_segment(c, a, d)) or (o4 == 0 and on_segment(c, b, d)))


@dataclass(frozen=True)
class LocalPolygon:
    inclusion: bool
    vertices: tuple[Point, ...]


@dataclass(frozen=True)
class LocalCircle:
    inclusion: bool
    center: Point
    radius_m: float


@dataclass(frozen=True)
class FenceShapes:
    """A fence plan in the local frame."""

    polygons: tuple[LocalPolygon, ...] = ()
    circles: tuple[LocalCircle, ...] = ()

    @classmethod
    def from_plan(cls, plan: FencePlan, projection: LocalProjection) -> "FenceShapes":
        def local(lat_lon):
            north, east, _ = projection.to_ned(lat_lon[0], lat_lon[1], projection.origin.alt_m)
            return north, east
        return cls(tuple(LocalPolygon(p.inclusion, tuple(local(v) for v in p.vertices_deg)) for p in plan.polygons),
                   tuple(LocalCircle(c.inclusion, local(c.center_deg), c.radius_m) for c in plan.circles))

    @property
    def empty(self) -> bool:
        return not self.polygons and not self.circles

    def breach_distance_m(self, point: Point) -> float:
        """How far past the fence `point` is (> 0 breached), -inf without a fence."""
        worst = -math.inf
        for polygon in self.polygons:
            edge = distance_to_edges(point, polygon.vertices)
            outside = point_in_polygon(point, polygon.vertices) != polygon.inclusion
            worst = max(worst, edge if outside else -edge)
        for circle in self.circles:
            distance = math.hypot(point[0] - circle.center[0], point[1] - circle.center[1]) - circle.radius_m
            worst = max(worst, distance if circle.inclusion else -distance)
        return worst

    def breached(self, point: Point) -> bool:
        return self.breach_distance_m(point) > 0.0


def stopping_point(position: Point, velocity: Point, acceleration_mps2: float) -> Point:
    """Where braking at `acceleration_mps2` along the velocity ends."""
    speed = math.hypot(*velocity)
    if speed < 1e-6:
        return position
    distance = speed * speed / (2.0 * acceleration_mps2)
    return position[0] + velocity[0] / speed * distance, position[1] + velocity[1] / speed * distance


@dataclass(frozen=True)
class Px4Breach:
    """PX4's geofence_result: which horizontal checks are triggered (the altitude one is the failsafe's)."""

    max_distance: bool = False
    outside_fence: bool = False

    @property
    def any(self) -> bool:
        return self.max_distance or self.outside_fence


class Px4Geofence:
    """PX4's navigator geofence check (module notes); `update` each commander cycle."""

    def __init__(self, params: dict[str, float]):
        self.shapes = FenceShapes()
        self.breach = Px4Breach()
        self._last_check_us: int | None = None
        self._texts: list[StatusText] = []
        self.set_params(params)

    def set_params(self, v: dict[str, float]) -> None:
        self.action = int(v["GF_ACTION"])
        self._max_horizontal_m = v["GF_MAX_HOR_DIST"]
        self._predict = bool(v["GF_PREDICT"])
        self._braking_mps2 = v["MPC_ACC_HOR"]

    def pop_texts(self) -> list[StatusText]:
        texts, self._texts = self._texts, []
        return texts

    def test_point(self, position: Point, velocity: Point) -> Point:
        return stopping_point(position, velocity, self._braking_mps2) if self._predict else position

    def inside(self, point: Point, home: Point | None) -> bool:
        """Whether a point is inside every horizontal fence."""
        far = self._max_horizontal_m > 0.0 and home is not None and \
            math.hypot(point[0] - home[0], point[1] - home[1]) >= self._max_horizontal_m
        return not far and not self.shapes.breached(point)

    def allows(self, point: Point, home: Point | None) -> bool:
        """PX4's geofence_allows_position: a reposition target must be inside, unless GF_ACTION is
        none or a warning."""
        return self.action in (0, 1) or self.inside(point, home)

    def update(self, now_us: int, position: Point | None, velocity: Point, home: Point | None,
               armed: bool) -> Px4Breach:
        if self.action == 0 or position is None:
            self.breach = Px4Breach()
            return self.breach
        if self._last_check_us is not None and now_us - self._last_check_us < PX4_CHECK_INTERVAL_US:
            return self.breach
        self._last_check_us = now_us
        point = self.test_point(position, velocity)
        far = self._max_horizontal_m > 0.0 and home is not None and \
            math.hypot(point[0] - home[0], point[1] - home[1]) >= self._max_horizontal_m
        breach = Px4Breach(far, self.shapes.breached(point))
        if armed:
            if breach.max_distance and not self.breach.max_distance:
                self._texts.append(StatusText(Severity.CRITICAL, MAX_DISTANCE_TEXT))
            if breach.outside_fence and not self.breach.outside_fence:
                self._texts.append(StatusText(Severity.CRITICAL, OUTSIDE_FENCE_TEXT))
        self.breach = breach
        return breach


class FenceKind(IntFlag):
    """AC_Fence's fence types (FENCE_TYPE bits)."""

    NONE = 0
    ALT_MAX = 1
    CIRCLE = 2
    POLYGON = 4


FENCE_NAMES = {FenceKind.ALT_MAX: "Max Alt", FenceKind.CIRCLE: "Circle", FenceKind.POLYGON: "Polygon"}
_BACKED_UP = FenceKind.ALT_MAX | FenceKind.CIRCLE  # AC_Fence keeps a backup fence for these two only


def fence_names(kinds: FenceKind) -> str:
    """AC_Fence's get_fence_names: "Polygon fence", "Max Alt and Circle fences"."""
    names = [FENCE_NAMES[k] for k in FENCE_NAMES if kinds & k]
    joined = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
    return joined + (" fences" if len(names) > 1 else " fence")


class FenceResponse(IntEnum):
    """What ArduCopter's fence_check asks the commander to do."""

    NONE = 0
    RTL = 1
    LAND = 2
    BRAKE = 3
    DISARM = 4


_RESPONSES = {1: FenceResponse.RTL, 2: FenceResponse.LAND, 3: FenceResponse.RTL, 4: FenceResponse.BRAKE,
              5: FenceResponse.LAND}


class ArduFence:
    """AC_Fence with Copter's fence_check (module notes); `update` each commander cycle (25 Hz, as Copter)."""

    def __init__(self, params: dict[str, float]):
        self.shapes = FenceShapes()
        self.breaches = FenceKind.NONE
        self.breach_count = 0
        self.breach_time_us = 0
        self.breach_kind = FenceKind.NONE  # the last breach's fences, for FENCE_STATUS
        self._backup: dict[FenceKind, float] = {}
        self._texts: list[StatusText] = []
        self.set_params(params)

    def set_params(self, v: dict[str, float]) -> None:
        self.enabled = bool(v["FENCE_ENABLE"])
        self._types = FenceKind(int(v["FENCE_TYPE"]))
        self._action = int(v["FENCE_ACTION"])
        self._radius_m = v["FENCE_RADIUS"]
        self._alt_max_m = v["FENCE_ALT_MAX"]
        self._margin_m = v["FENCE_MARGIN"]

    def pop_texts(self) -> list[StatusText]:
        texts, self._texts = self._texts, []
        return texts

    @property
    def present(self) -> bool:
        """AC_Fence's present(): a circle or altitude fence configured, or a polygon one with a
        fence uploaded (SYS_STATUS's GEOFENCE bit, as ArduPilot's GCS reports it)."""
        return bool(self._types & (FenceKind.ALT_MAX | FenceKind.CIRCLE)) or \
            bool(self._types & FenceKind.POLYGON and not self.shapes.empty)

    @property
    def reports_enabled(self) -> bool:
        """SYS_STATUS's GEOFENCE enabled bit: present, enabled, and an action other than report-only."""
        return self.present and self.enabled and self._action != 0

    @property
    def safe_alt_max_m(self) -> float:
        """The highest a return may fly above home (inf: no altitude fence in force)."""
        if not self.enabled or not self._types & FenceKind.ALT_MAX:
            return math.inf
        return self._alt_max_m - self._margin_m

    def _distances(self, position: Point, altitude_m: float, home: Point) -> dict[FenceKind, float]:
        """How far past each enabled fence the vehicle is (> 0: breached)."""
        distances = {}
        if self._types & FenceKind.ALT_MAX:
            distances[FenceKind.ALT_MAX] = altitude_m - self._alt_max_m
        if self._types & FenceKind.CIRCLE:
            distances[FenceKind.CIRCLE] = math.hypot(position[0] - home[0], position[1] - home[1]) - self._radius_m
        if self._types & FenceKind.POLYGON and not self.shapes.empty:
            distances[FenceKind.POLYGON] = self.shapes.breach_distance_m(position)
        return distances

    def outside(self, position: Point, altitude_m: float, home: Point | None) -> FenceKind:
        """The enabled fences a point is outside of (for the arming check and rally points)."""
        if not self.enabled or home is None:
            return FenceKind.NONE
        kinds = FenceKind.NONE
        for kind, distance in self._distances(position, altitude_m, home).items():
            if distance >= 0.0:
                kinds |= kind
        return kinds

    def update(self, now_us: int, position: Point | None, altitude_m: float, home: Point | None,
               armed: bool, landed: bool) -> FenceResponse:
        """Judge the fences; the response to a new breach (NONE otherwise)."""
        if not self.enabled or position is None or home is None or not armed:
            if self.breaches:
                self.breaches = FenceKind.NONE
                self._backup.clear()
            return FenceResponse.NONE
        distances = self._distances(position, altitude_m, home)
        new = cleared = FenceKind.NONE
        worst_new_m = 0.0
        for kind, distance in distances.items():
            if distance >= 0.0:
                if not self.breaches & kind or distance >= self._backup.get(kind, math.inf):
                    new |= kind
                    worst_new_m = max(worst_new_m, distance)
                    if kind & _BACKED_UP:
                        self._backup[kind] = distance + BACKUP_DISTANCE_M
                self.breaches |= kind
            elif self.breaches & kind:
                cleared |= kind
        if cleared:
            self.breaches &= ~cleared
            for kind in FENCE_NAMES:
                if cleared & kind:
                    self._backup.pop(kind, None)
            if not self.breaches and not landed:
                self._texts.append(StatusText(Severity.NOTICE, f"{fence_names(cleared)} breach cleared"))
        if not new:
            return FenceResponse.NONE
        self.breach_count += 1
        self.breach_time_us = now_us
        self.breach_kind = new
        if not landed:
            self._texts.append(StatusText(Severity.NOTICE, f"{fence_names(new)} breached"))
        if self._action == 0:
            return FenceResponse.NONE
        if landed:
            return FenceResponse.DISARM
        if worst_new_m > GIVE_UP_DISTANCE_M:
            return FenceResponse.LAND
        return _RESPONSES.get(self._action, FenceResponse.RTL)


class Geofence:
    """The profile's fence on the stored fence plan: PX4's check or ArduPilot's, the shapes kept in
    step with the store (a new upload or a clear takes effect at the next cycle)."""

    def __init__(self, params: dict[str, float], store: MissionStore, projection: LocalProjection,
                 arducopter: bool):
        self.arducopter = arducopter
        self.px4 = Px4Geofence(params)
        self.ardu = ArduFence(params)
        self._store = store
        self._projection = projection
        self._rules = ARDUPILOT_RULES if arducopter else PX4_RULES
        self._generation = -1

    def set_params(self, v: dict[str, float]) -> None:
        self.px4.set_params(v)
        self.ardu.set_params(v)

    def refresh(self) -> None:
        generation = self._store.generation_of(MissionType.FENCE)
        if generation != self._generation:
            self._generation = generation
            plan = fence_plan(self._store.mission(MissionType.FENCE).items, self._rules)
            self.px4.shapes = self.ardu.shapes = FenceShapes.from_plan(plan, self._projection)

    def pop_texts(self) -> list[StatusText]:
        return self.ardu.pop_texts() if self.arducopter else self.px4.pop_texts()

    def arming_refusal(self, position: Point, altitude_m: float, home: Point | None) -> str:
        """Both autopilots refuse to arm outside their fence ("" when inside or without one)."""
        self.refresh()
        if self.arducopter:
            outside = self.ardu.outside(position, altitude_m, home)
            return f"Arming denied: Vehicle breaching {fence_names(outside)}" if outside else ""
        if self.px4.action == 0 or self.px4.inside(position, home):
            return ""
        text = OUTSIDE_FENCE_TEXT if self.px4.shapes.breached(position) else MAX_DISTANCE_TEXT
        return f"Arming denied: {text}"
