"""A mission flight with the real MAVSDK client (mavsdk >= 4: the C++ library through `mavsdk.asyncio`).

Only MAVLink crosses this boundary: nothing here imports the emulator (the paper's waypoints are
the ground station's, from `gcs_scripts.fly_mission`). Every wait is bounded (`asyncio.wait_for`,
wall-clock seconds; the vehicle may run faster than real time) and raises `FlightError` saying
what was expected and what was seen last, never hangs. `fly()` returns a `FlightReport`; the test
decides what it must contain.

The flight takes off with `action.takeoff()` before the mission, as a MAVSDK app does: against
PX4 MAVSDK sends NAV_TAKEOFF with every parameter NaN (no altitude), so the vehicle climbs to
MIS_TAKEOFF_ALT (the altitude `get_takeoff_altitude()` reads) and holds there (HOLD) until the
mission starts.

What MAVSDK's mission plugin puts on the wire for a `MissionItem` (MAVSDK
src/mavsdk/plugins/mission/mission_impl.cpp, `convert_to_int_items`; sniffed from 4.1.0): a
NAV_WAYPOINT in frame 3, MAV_FRAME_GLOBAL_RELATIVE_ALT (the source names the deprecated _INT
frame, 6; 4.1.0 sends 3, the frame MISSION_ITEM_INT now uses), param1 = 0.5 s hold (0 when
fly-through), param2 = acceptance radius, param3 = 0, param4 = yaw (NaN: keep); then, when the
item has a speed, a DO_CHANGE_SPEED in MAV_FRAME_MISSION (1 ground speed, m/s, -1 no throttle
change, 0 absolute; x = y = 0, z = NaN). `expected_wire_items` builds that list so a raw
download can be compared with it field by field, NaN included.
"""

from __future__ import annotations

import asyncio
import math
import struct
import time
from collections import deque
from dataclasses import dataclass, field

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, MavsdkError
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.logging import log_subscribe, log_unsubscribe
from mavsdk.plugins.telemetry import FlightMode, LandedState
from pymavlink import mavextra

from gcs_scripts.fly_mission import PAPER_WAYPOINTS_NEU_M

MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_DO_CHANGE_SPEED = 178
HOLD_TIME_NOT_FLY_THROUGH_S = 0.5  # MAVSDK's hold_time() for is_fly_through=False


class FlightError(AssertionError):
    """A step of the flight did not happen as MAVSDK and the vehicle should make it happen."""


@dataclass
class Timeouts:
    """Wall-clock seconds for each wait."""

    discover_s: float = 30.0
    health_s: float = 60.0
    transfer_s: float = 30.0
    command_s: float = 15.0
    takeoff_s: float = 60.0
    mission_s: float = 120.0
    land_s: float = 60.0
    whole_flight_s: float = 210.0


@dataclass
class FlightReport:
    home: tuple[float, float, float] = (math.nan, math.nan, math.nan)  # lat, lon, AMSL alt
    health: dict = field(default_factory=dict)
    uploaded_items: int = 0
    wire_items: int = 0
    plan_mismatches: list[str] = field(default_factory=list)
    wire_mismatches: list[str] = field(default_factory=list)
    progress: list[tuple[int, int]] = field(default_factory=list)   # (current, total) as reported
    mission_finished: bool = False
    flight_modes: list[str] = field(default_factory=list)           # distinct, in order
    closest_approach_m: dict[int, tuple[float, float, float]] = field(default_factory=dict)  # (3-D, horiz, vert)
    arm_attempts: list[str] = field(default_factory=list)            # the outcome of each arm request
    takeoff_altitude_m: float = math.nan                             # get_takeoff_altitude() (MIS_TAKEOFF_ALT)
    hover_relative_m: float = math.nan                               # above home, holding after takeoff()
    landed_states: list[str] = field(default_factory=list)           # distinct, in order
    landed: bool = False
    disarmed: bool = False
    status_texts: list[str] = field(default_factory=list)
    durations_s: dict[str, float] = field(default_factory=dict)      # step -> wall seconds


# ----------------------------------------------------------------------------------- the plan
def plan_items(home_lat: float, home_lon: float, points_neu_m=PAPER_WAYPOINTS_NEU_M, speed_m_s: float = 1.5,
               acceptance_m: float = 0.3) -> list[MissionItem]:
    """Stop-at waypoints at (north, east, up) metres from home, altitudes relative to home."""
    items = []
    for north, east, up in points_neu_m:
        lat, lon = mavextra.gps_offset(home_lat, home_lon, east, north)
        items.append(MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=up, speed_m_s=speed_m_s,
                                 is_fly_through=False, acceptance_radius_m=acceptance_m,
                                 camera_action=MissionItem.CameraAction.NONE,
                                 vehicle_action=MissionItem.VehicleAction.NONE))
    return items


def _f32(value: float) -> float:
    """`value` as a float32 field carries it (NaN stays NaN)."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def _deg_e7(value: float) -> int:
    return int(round(value * 1e7))


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


# MissionItem fields and how they travel: lat/lon as int32 degE7, the float fields as float32
_PLAN_FIELDS = {
    "latitude_deg": lambda v: _deg_e7(v) / 1e7, "longitude_deg": lambda v: _deg_e7(v) / 1e7,
    "relative_altitude_m": _f32, "speed_m_s": _f32, "is_fly_through": bool, "gimbal_pitch_deg": _f32,
    "gimbal_yaw_deg": _f32, "camera_action": int, "loiter_time_s": _f32, "camera_photo_interval_s": float,
    "acceptance_radius_m": _f32, "yaw_deg": _f32, "camera_photo_distance_m": _f32, "vehicle_action": int,
}


def plan_differences(sent: list[MissionItem], got: list[MissionItem]) -> list[str]:
    """Differences between the plan uploaded and the plan downloaded, after the wire's rounding."""
    if len(sent) != len(got):
        return [f"{len(got)} mission items came back, {len(sent)} were uploaded"]
    problems = []
    for index, (a, b) in enumerate(zip(sent, got)):
        for name, on_wire in _PLAN_FIELDS.items():
            want, have = on_wire(getattr(a, name)), on_wire(getattr(b, name))
            if name in ("latitude_deg", "longitude_deg"):
                equal = _deg_e7(want) == _deg_e7(have)
            else:
                equal = _same(want, have)
            if not equal:
                problems.append(f"item {index}: {name} {getattr(b, name)!r} != {getattr(a, name)!r}")
    return problems


def expected_wire_items(items: list[MissionItem]) -> list[dict]:
    """The MISSION_ITEM_INTs MAVSDK's mission plugin uploads for `items` (see the module notes)."""
    wire = []
    for item in items:
        wire.append(dict(frame=MAV_FRAME_GLOBAL_RELATIVE_ALT, command=MAV_CMD_NAV_WAYPOINT, autocontinue=1,
                         param1=0.0 if item.is_fly_through else HOLD_TIME_NOT_FLY_THROUGH_S,
                         param2=_f32(item.acceptance_radius_m), param3=0.0, param4=_f32(item.yaw_deg),
                         x=_deg_e7(item.latitude_deg), y=_deg_e7(item.longitude_deg),
                         z=_f32(item.relative_altitude_m), mission_type=0))
        if math.isfinite(item.speed_m_s):
            wire.append(dict(frame=MAV_FRAME_MISSION, command=MAV_CMD_DO_CHANGE_SPEED, autocontinue=1,
                             param1=1.0, param2=_f32(item.speed_m_s), param3=-1.0, param4=0.0,
                             x=0, y=0, z=math.nan, mission_type=0))
    for seq, entry in enumerate(wire):
        entry["seq"] = seq
    return wire


def wire_differences(expected: list[dict], got) -> list[str]:
    """Field-by-field differences of a mission_raw download from `expected` (NaN equals NaN)."""
    if len(expected) != len(got):
        return [f"{len(got)} MISSION_ITEM_INTs came back, {len(expected)} were uploaded"]
    problems = []
    for want, item in zip(expected, got):
        for name, value in want.items():
            have = getattr(item, name)
            if isinstance(value, float):
                have = _f32(float(have))
            if not _same(value, have):
                problems.append(f"seq {want['seq']}: {name} {have!r} != {value!r}")
    return problems


# ----------------------------------------------------------------------------------- waits
async def _bounded(awaitable, timeout_s: float, what: str):
    try:
        return await asyncio.wait_for(awaitable, timeout_s)
    except asyncio.TimeoutError:
        raise FlightError(f"{what}: not within {timeout_s:g} s") from None


async def _poll(read, done, timeout_s: float, what: str, describe=repr, interval_s: float = 0.2):
    """Call `read()` until `done(value)`; the last value goes into the error."""
    deadline = time.monotonic() + timeout_s
    value = None
    while True:
        value = await read()
        if done(value):
            return value
        if time.monotonic() >= deadline:
            raise FlightError(f"{what}: not within {timeout_s:g} s; last {describe(value)}")
        await asyncio.sleep(interval_s)


def _health_flags(health) -> dict:
    return {name: bool(getattr(health, name)) for name in (
        "is_gyrometer_calibration_ok", "is_accelerometer_calibration_ok", "is_magnetometer_calibration_ok",
        "is_local_position_ok", "is_global_position_ok", "is_home_position_ok", "is_armable")}


def _append_distinct(seen: list, value) -> None:
    if not seen or seen[-1] != value:
        seen.append(value)


async def _watch(generator, on_value) -> None:
    """Feed every value of a MAVSDK subscription to `on_value` until cancelled."""
    try:
        async for value in generator:
            on_value(value)
    finally:
        await generator.aclose()


async def _arm(action, telemetry, timeouts: Timeouts, report: FlightReport, stable_s: float = 1.0) -> None:
    """Arm; if refused (ActionError; the vehicle says why in a STATUSTEXT), wait until the health has
    been armable again for `stable_s` and ask again, as a user at a ground station would, within
    `timeouts.health_s`. Every attempt is in `report.arm_attempts`."""
    deadline = time.monotonic() + timeouts.health_s
    while True:
        try:
            await _bounded(action.arm(), timeouts.command_s, "arm")
            report.arm_attempts.append("accepted")
            return
        except ActionError as error:
            await asyncio.sleep(0.2)  # the STATUSTEXT with the reason follows the ACK
            report.arm_attempts.append(f"{error.result.name}: {report.status_texts[-1:]}")
        armable_since = None
        while armable_since is None or time.monotonic() - armable_since < stable_s:
            if time.monotonic() > deadline:
                raise FlightError(f"arming refused, {len(report.arm_attempts)} attempts within "
                                  f"{timeouts.health_s:g} s: {report.arm_attempts}")
            if (await telemetry.health()).is_armable:
                armable_since = armable_since or time.monotonic()
            else:
                armable_since = None
            await asyncio.sleep(0.1)


# ----------------------------------------------------------------------------------- the flight
async def fly(url: str, timeouts: Timeouts = Timeouts(), points_neu_m=PAPER_WAYPOINTS_NEU_M,
              speed_m_s: float = 1.5, acceptance_m: float = 0.3, log_lines: deque | None = None) -> FlightReport:
    """Connect MAVSDK on `url`, plan, upload, check, arm, fly, land; everything closed on return."""
    report = FlightReport()
    mavsdk_log = log_lines if log_lines is not None else deque(maxlen=400)

    def on_log(level, message, file, line):
        mavsdk_log.append(f"[{level.name}] {message}")
        return True  # keep MAVSDK's own console output quiet; the lines go into the report on failure

    log_subscribe(on_log)
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    plugins, watchers = [], []
    try:
        await _bounded(_fly(mavsdk, url, timeouts, points_neu_m, speed_m_s, acceptance_m, report, plugins, watchers),
                       timeouts.whole_flight_s, "the whole flight")
    except (FlightError, MavsdkError) as error:  # MavsdkError: a request MAVSDK reports as failed
        tail = "\n".join(list(mavsdk_log)[-60:])
        raise FlightError(f"{type(error).__name__}: {error}\n--- flight so far: {report}\n"
                          f"--- MAVSDK log (tail):\n{tail}") from None
    finally:
        for task in watchers:
            task.cancel()
        await asyncio.gather(*watchers, return_exceptions=True)
        for plugin in plugins:
            plugin.destroy()
        mavsdk.destroy()
        log_unsubscribe()
    return report


async def _fly(mavsdk, url, timeouts: Timeouts, points_neu_m, speed_m_s, acceptance_m, report: FlightReport,
               plugins: list, watchers: list) -> None:
    step_start = time.monotonic()

    def step_done(name: str) -> None:
        nonlocal step_start
        now = time.monotonic()
        report.durations_s[name] = round(now - step_start, 2)
        step_start = now

    # connected
    await mavsdk.add_any_connection(url)
    system = await mavsdk.first_autopilot(timeout_s=timeouts.discover_s)
    if system is None:
        raise FlightError(f"no autopilot discovered on {url} within {timeouts.discover_s:g} s")
    await _poll(system.is_connected, bool, timeouts.discover_s, "system connected")
    step_done("connect")

    telemetry, action = TelemetryAsync(system), ActionAsync(system)
    mission, mission_raw = MissionAsync(system), MissionRawAsync(system)
    plugins.extend([mission_raw, mission, action, telemetry])
    watchers.append(asyncio.create_task(_watch(telemetry.subscribe_status_text(),
                                               lambda s: report.status_texts.append(f"{s.type.name}: {s.text}"))))
    watchers.append(asyncio.create_task(_watch(telemetry.subscribe_flight_mode(),
                                               lambda m: _append_distinct(report.flight_modes, m.name))))
    watchers.append(asyncio.create_task(_watch(telemetry.subscribe_landed_state(),
                                               lambda s: _append_distinct(report.landed_states, s.name))))

    # healthy: position, home and the pre-arm checks (the EKF converges a few simulated seconds after boot)
    health = await _poll(telemetry.health,
                         lambda h: h.is_global_position_ok and h.is_home_position_ok and h.is_armable,
                         timeouts.health_s, "health ok (global position, home position, armable)",
                         describe=lambda h: f"health {_health_flags(h)}")
    report.health = _health_flags(health)
    home = await telemetry.home()
    if not (math.isfinite(home.latitude_deg) and math.isfinite(home.longitude_deg)):
        raise FlightError(f"health says home is ok but telemetry.home() has no position: {vars(home)}")
    report.home = (home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
    step_done("health")

    # GLOBAL_POSITION_INT at 10 Hz for the closest approaches (SET_MESSAGE_INTERVAL)
    await _bounded(telemetry.set_rate_position(10.0), timeouts.command_s, "set_rate_position(10 Hz)")
    items = plan_items(home.latitude_deg, home.longitude_deg, points_neu_m, speed_m_s, acceptance_m)
    closest = {index: (math.inf, math.inf, math.inf) for index in range(len(items))}
    report.closest_approach_m = closest

    def on_position(position) -> None:
        for index, item in enumerate(items):
            horizontal = mavextra.distance_lat_lon(position.latitude_deg, position.longitude_deg,
                                                   item.latitude_deg, item.longitude_deg)
            vertical = abs(position.relative_altitude_m - item.relative_altitude_m)
            distance = math.hypot(horizontal, vertical)
            if distance < closest[index][0]:
                closest[index] = (distance, horizontal, vertical)

    watchers.append(asyncio.create_task(_watch(telemetry.subscribe_position(), on_position)))

    # upload, then download twice: the plan (mission plugin) and the wire items (mission_raw)
    await mission.set_return_to_launch_after_mission(False)
    await _bounded(mission.upload_mission(MissionPlan(items)), timeouts.transfer_s, "mission upload")
    report.uploaded_items = len(items)
    step_done("upload")
    downloaded = await _bounded(mission.download_mission(), timeouts.transfer_s, "mission download")
    report.plan_mismatches = plan_differences(items, downloaded.mission_items)
    raw = await _bounded(mission_raw.download_mission(), timeouts.transfer_s, "mission_raw download")
    report.wire_items = len(raw)
    report.wire_mismatches = wire_differences(expected_wire_items(items), raw)
    step_done("download")
    if report.plan_mismatches or report.wire_mismatches:
        raise FlightError("the mission did not come back as uploaded: "
                          + "; ".join(report.plan_mismatches + report.wire_mismatches))

    # arm, take off (the vehicle's own takeoff altitude), start, follow the progress to the end
    progress_done = asyncio.Event()

    def on_progress(progress) -> None:
        report.progress.append((progress.current, progress.total))
        if progress.total > 0 and progress.current == progress.total:
            progress_done.set()

    watchers.append(asyncio.create_task(_watch(mission.subscribe_mission_progress(), on_progress)))
    await _arm(action, telemetry, timeouts, report)
    await _poll(telemetry.armed, bool, timeouts.command_s, "telemetry armed")
    step_done("arm")
    report.takeoff_altitude_m = await _bounded(action.get_takeoff_altitude(), timeouts.command_s,
                                               "get_takeoff_altitude")
    await _bounded(action.takeoff(), timeouts.command_s, "takeoff")
    await _poll(telemetry.flight_mode, lambda m: m == FlightMode.HOLD and "TAKEOFF" in report.flight_modes,
                timeouts.takeoff_s, "flight mode HOLD after TAKEOFF", describe=lambda m: f"flight mode {m.name}")
    await _poll(telemetry.velocity_ned, lambda v: abs(v.down_m_s) < 0.1, timeouts.takeoff_s,
                "climb ended after the takeoff", describe=lambda v: f"down {v.down_m_s:.2f} m/s")
    report.hover_relative_m = (await telemetry.position()).relative_altitude_m
    step_done("takeoff")
    await _bounded(mission.start_mission(), timeouts.command_s, "start mission")
    await _poll(telemetry.flight_mode, lambda m: m == FlightMode.MISSION, timeouts.command_s,
                "flight mode MISSION", describe=lambda m: f"flight mode {m.name}")
    await _bounded(progress_done.wait(), timeouts.mission_s,
                   f"mission progress current == total (seen {report.progress})")
    report.mission_finished = await _poll(mission.is_mission_finished, bool, timeouts.command_s,
                                          "is_mission_finished")
    step_done("mission")

    # land and wait for the disarm (the vehicle disarms itself after touchdown)
    await _bounded(action.land(), timeouts.command_s, "land")
    await _poll(telemetry.landed_state, lambda s: s == LandedState.ON_GROUND, timeouts.land_s,
                "landed state ON_GROUND", describe=lambda s: f"landed state {s.name}")
    report.landed = True
    await _poll(telemetry.armed, lambda armed: not armed, timeouts.land_s, "disarmed",
                describe=lambda armed: f"armed={armed}")
    report.disarmed = True
    step_done("land")
