"""Ground-station side of the MAVLink microservices, over a pymavlink connection, with bounded waits.

Only MAVLink crosses this boundary: nothing here imports the emulator. MAVLink 2 is used (set
before pymavlink is imported). Every wait has a timeout measured on the ground station's clock
(`gcs_clock.now_s`: this machine's, as the vehicle may run faster than real time; the vehicle's
simulated time on a stepped connection) and raises `GcsError` with what was expected, never hangs.

One connection may carry several vehicles (a udpin port that every vehicle sends to): the
functions talk to `master.target_system` and only accept answers from it; `targeting` switches
the vehicle for a block.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from contextlib import contextmanager

os.environ.setdefault("MAVLINK20", "1")  # pymavlink speaks MAVLink 1 unless told otherwise

from pymavlink import mavextra, mavutil  # noqa: E402  (after choosing the protocol version)

from gcs_scripts.plan_files import Plan, PlanItem  # noqa: E402
from gcs_scripts.stepped_link import SteppedConnection  # noqa: E402
from gcs_scripts.gcs_clock import now_s

mavlink = mavutil.mavlink

PX4_MAIN_AUTO, PX4_SUB_MISSION, PX4_SUB_LOITER = 4, 4, 3
ARDUCOPTER_AUTO = 3
AUTOPILOT_COMPONENT = mavlink.MAV_COMP_ID_AUTOPILOT1
INT32_MAX = 2**31 - 1
MISSION, FENCE, RALLY = (mavlink.MAV_MISSION_TYPE_MISSION, mavlink.MAV_MISSION_TYPE_FENCE,
                         mavlink.MAV_MISSION_TYPE_RALLY)
PLAN_NAMES = {MISSION: "mission", FENCE: "geofence", RALLY: "rally points"}

# MISSION_ITEM_INT x/y: degrees * 1e7 in global frames, metres * 1e4 in local ones, as-is otherwise
_GLOBAL_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                            mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                            mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})
_LOCAL_FRAMES = frozenset({mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_ENU,
                           mavlink.MAV_FRAME_LOCAL_OFFSET_NED})


class GcsError(RuntimeError):
    """A request the vehicle did not answer as the protocol says it must."""


def signing_key(passphrase: str) -> bytes:
    """The MAVLink 2 signing key of a passphrase, as MAVProxy's `signing setup` derives it (SHA-256).
    ValueError for an empty one (most likely an unset shell variable)."""
    if not passphrase.strip():
        raise ValueError("a signing passphrase may not be empty")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def connect(url: str, timeout_s: float = 15.0, sysid: int | None = None, source_system: int = 255,
            source_component: int = 190, key: bytes | None = None, stepper=None):
    """Open `url` (any pymavlink connection string) and wait for an autopilot's heartbeat
    (from `sysid` if given); the connection then targets that vehicle. With `key` (32 bytes)
    everything sent is signed and only correctly signed messages are accepted (MAVLink 2 signing).
    With `stepper` (a stepped vehicle's `StepClient`) the connection is a `SteppedConnection`: its
    waits, this one's included, run the vehicle's simulated time."""
    master = mavutil.mavlink_connection(url, source_system=source_system, source_component=source_component)
    if key is not None:
        master.setup_signing(key, sign_outgoing=True)
    if stepper is not None:
        master = SteppedConnection(master, stepper)
    deadline = now_s(master) + timeout_s
    while now_s(master) < deadline:
        master.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        msg = master.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if msg is not None and msg.get_srcComponent() == AUTOPILOT_COMPONENT \
                and sysid in (None, msg.get_srcSystem()):
            master.target_system, master.target_component = msg.get_srcSystem(), msg.get_srcComponent()
            return master
    master.close()
    which = f"vehicle {sysid}" if sysid is not None else "vehicle"
    signed = " signed with this key" if key is not None else ""
    raise GcsError(f"no {which} heartbeat{signed} on {url} within {timeout_s:g} s")


def wait_vehicles(master, count: int, timeout_s: float = 15.0) -> list[int]:
    """The system ids of the first `count` autopilots heard on this connection, sorted."""
    heard: set[int] = {master.target_system} if master.target_system else set()
    deadline = now_s(master) + timeout_s
    while len(heard) < count:
        if now_s(master) > deadline:
            raise GcsError(f"heard {len(heard)} vehicles ({sorted(heard)}), expected {count}, in {timeout_s:g} s")
        master.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        msg = master.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if msg is not None and msg.get_srcComponent() == AUTOPILOT_COMPONENT:
            heard.add(msg.get_srcSystem())
    return sorted(heard)


@contextmanager
def targeting(master, sysid: int):
    """Talk to vehicle `sysid` inside the block (several vehicles on one connection)."""
    previous = master.target_system, master.target_component
    master.target_system, master.target_component = sysid, AUTOPILOT_COMPONENT
    try:
        yield master
    finally:
        master.target_system, master.target_component = previous


def from_target(master, msg) -> bool:
    """True for a message from the vehicle this connection targets (any, if none yet)."""
    return not master.target_system or msg.get_srcSystem() == master.target_system


def recv(master, types, timeout_s: float, condition=None):
    """The next message of `types` from the targeted vehicle (matching `condition`) within
    `timeout_s`, else GcsError."""
    deadline = now_s(master) + timeout_s
    while True:
        remaining = deadline - now_s(master)
        if remaining <= 0:
            raise GcsError(f"no {types} within {timeout_s:g} s")
        msg = master.recv_match(type=types, blocking=True, timeout=min(remaining, 0.5))
        if msg is not None and from_target(master, msg) and (condition is None or condition(msg)):
            return msg


def relative_waypoints(home_lat: float, home_lon: float, points_neu_m, acceptance_m: float = 0.5,
                       hold_s: float = 0.0) -> list[PlanItem]:
    """NAV_WAYPOINTs at (north, east, up) metres from home, in GLOBAL_RELATIVE_ALT_INT."""
    items = []
    for north, east, up in points_neu_m:
        lat, lon = mavextra.gps_offset(home_lat, home_lon, east, north)
        items.append(PlanItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                              (hold_s, acceptance_m, 0.0, math.nan), lat, lon, up))
    return items


def _coordinate_scale(frame: int) -> float:
    if frame in _GLOBAL_FRAMES:
        return 1e7
    if frame in _LOCAL_FRAMES:
        return 1e4
    return 1.0


def _scaled(value: float, scale: float) -> int:
    """A coordinate as MISSION_ITEM_INT carries it; NaN ("not set", e.g. land where you are) is INT32_MAX."""
    return INT32_MAX if value != value else int(round(value * scale))


def _unscaled(value: int, scale: float) -> float:
    return math.nan if value == INT32_MAX else value / scale


def item_message(master, seq: int, item: PlanItem, mission_type: int = MISSION):
    """The MISSION_ITEM_INT that carries `item` as entry `seq` of plan type `mission_type` to the targeted vehicle."""
    scale = _coordinate_scale(item.frame)
    return mavlink.MAVLink_mission_item_int_message(
        master.target_system, master.target_component, seq, item.frame, item.command, 0, int(item.autocontinue),
        *item.params, _scaled(item.x, scale), _scaled(item.y, scale), item.z, mission_type)


def item_from_message(msg) -> PlanItem:
    """A downloaded MISSION_ITEM_INT as a plan item (coordinates back in degrees or metres)."""
    scale = _coordinate_scale(msg.frame)
    return PlanItem(msg.command, msg.frame, (msg.param1, msg.param2, msg.param3, msg.param4),
                    _unscaled(msg.x, scale), _unscaled(msg.y, scale), float(msg.z), bool(msg.autocontinue))


def _renumber_jumps(items: list[PlanItem], offset: int) -> list[PlanItem]:
    """DO_JUMP targets moved by `offset`: files number items from 1 (0 is home), a vehicle without
    a home item from 0 (QGC renumbers the same way when it uploads to PX4)."""
    return [dataclasses.replace(item, params=(item.params[0] + offset, *item.params[1:]))
            if item.command == mavlink.MAV_CMD_DO_JUMP else item for item in items]


RETRY_S = 1.5  # QGC's PlanManager: wait this long for the vehicle's next message before re-sending
MAX_RETRIES = 5


def upload_mission(master, items: list[PlanItem], timeout_s: float = 10.0, mission_type: int = MISSION) -> None:
    """MISSION_COUNT, answer each request, until MISSION_ACK; raises on a NACK or silence.

    As QGC does on a lossy link: when the vehicle says nothing for RETRY_S, the last message sent
    (MISSION_COUNT, or the last item, whose ACK may have been lost: the vehicle ACKs a repeated last
    item again) is sent again, up to MAX_RETRIES times in a row. INVALID_SEQUENCE is not the end of
    a transfer (ArduPilot sends it for an item that crossed a re-request, then asks again).
    `timeout_s` bounds the wait for progress, not the transfer: it restarts whenever the vehicle
    asks for an item it has not asked for before (QGC has no overall limit either; a 150-item
    mission through a link losing a fifth each way takes about 25 s). `mission_type`: the flight plan,
    the geofence or the rally points, each its own transaction (QGC's Plan view sends all three)."""
    last_sent = mavlink.MAVLink_mission_count_message(master.target_system, master.target_component, len(items),
                                                      mission_type)
    master.mav.send(last_sent)
    deadline = now_s(master) + timeout_s
    retries, next_new_seq = 0, 0
    while True:
        msg = _recv_or_resend(master, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], last_sent,
                              deadline, retries)
        if msg is None:
            retries += 1
            continue
        if msg.target_system not in (0, master.source_system) or msg.mission_type != mission_type:
            continue  # another GCS's transfer, or a late answer about another plan type
        if msg.get_type() == "MISSION_ACK":
            if msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                continue
            if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                raise GcsError(f"{PLAN_NAMES[mission_type]} upload refused: "
                               f"{mavlink.enums['MAV_MISSION_RESULT'][msg.type].name}")
            return
        if 0 <= msg.seq < len(items):
            if msg.seq >= next_new_seq:
                next_new_seq, deadline = msg.seq + 1, now_s(master) + timeout_s
            last_sent, retries = item_message(master, msg.seq, items[msg.seq], mission_type), 0
            master.mav.send(last_sent)


def _recv_or_resend(master, types, last_sent, deadline: float, retries: int):
    """The next message of `types`, or None after re-sending `last_sent` when RETRY_S passed without
    one; GcsError once the deadline has passed or MAX_RETRIES re-sends in a row went unanswered."""
    try:
        return recv(master, types, max(0.0, min(RETRY_S, deadline - now_s(master))))
    except GcsError:
        if now_s(master) >= deadline or retries >= MAX_RETRIES:
            raise
        master.mav.send(last_sent)
        return None


def download_mission(master, timeout_s: float = 10.0, mission_type: int = MISSION) -> list:
    """MISSION_REQUEST_LIST (re-sent after RETRY_S of silence), then each MISSION_REQUEST_INT;
    returns the MISSION_ITEM_INT messages. A vehicle that answers the list with a MISSION_ACK has
    no such plan type (MAV_MISSION_UNSUPPORTED): GcsError."""
    request = mavlink.MAVLink_mission_request_list_message(master.target_system, master.target_component,
                                                           mission_type)
    master.mav.send(request)
    deadline = now_s(master) + timeout_s
    retries = 0
    while True:
        answer = _recv_or_resend(master, ["MISSION_COUNT", "MISSION_ACK"], request, deadline, retries)
        if answer is None:
            retries += 1
        elif answer.mission_type == mission_type and answer.get_type() == "MISSION_ACK":
            raise GcsError(f"{PLAN_NAMES[mission_type]} download refused: "
                           f"{mavlink.enums['MAV_MISSION_RESULT'][answer.type].name}")
        elif answer.mission_type == mission_type:
            break
    count = answer.count
    items = []
    for seq in range(count):
        for attempt in range(5):
            master.mav.mission_request_int_send(master.target_system, master.target_component, seq, mission_type)
            try:
                items.append(recv(master, "MISSION_ITEM_INT", 1.0,
                                  lambda m, seq=seq: m.seq == seq and m.mission_type == mission_type))
                break
            except GcsError:
                if attempt == 4:
                    raise
    master.mav.mission_ack_send(master.target_system, master.target_component, mavlink.MAV_MISSION_ACCEPTED,
                                mission_type)
    return items


def clear_mission(master, timeout_s: float = 5.0, mission_type: int = MISSION) -> None:
    """MISSION_CLEAR_ALL until MISSION_ACK ACCEPTED (retried: the request or the ACK may be lost);
    `mission_type` MAV_MISSION_TYPE_ALL clears every plan type."""
    for _ in range(3):
        master.mav.mission_clear_all_send(master.target_system, master.target_component, mission_type)
        try:
            ack = recv(master, "MISSION_ACK", timeout_s / 3)
        except GcsError:
            continue
        if ack.type != mavlink.MAV_MISSION_ACCEPTED:
            raise GcsError(f"mission clear refused: {mavlink.enums['MAV_MISSION_RESULT'][ack.type].name}")
        return
    raise GcsError("no MISSION_ACK for MISSION_CLEAR_ALL")


def autopilot_type(master, timeout_s: float = 5.0) -> int:
    """MAV_AUTOPILOT of the targeted vehicle, from its heartbeat."""
    return recv(master, "HEARTBEAT", timeout_s, lambda m: m.get_srcComponent() == AUTOPILOT_COMPONENT).autopilot


def item_zero_is_home(master) -> bool:
    """ArduPilot keeps the home position as mission item 0; PX4 does not (devguide, Mission Protocol)."""
    return autopilot_type(master) == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA


def home_position(master, timeout_s: float = 5.0) -> tuple[float, float, float]:
    """The vehicle's home (lat_deg, lon_deg, alt_m AMSL), asked for with REQUEST_MESSAGE."""
    return _requested(master, mavlink.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION", timeout_s)


def local_origin(master, timeout_s: float = 5.0) -> tuple[float, float, float]:
    """Where LOCAL_POSITION_NED is zero (lat_deg, lon_deg, alt_m AMSL): GPS_GLOBAL_ORIGIN."""
    return _requested(master, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, "GPS_GLOBAL_ORIGIN", timeout_s)


def _requested(master, msg_id: int, name: str, timeout_s: float) -> tuple[float, float, float]:
    """REQUEST_MESSAGE, MAX_RETRIES times within `timeout_s` (on a link losing a fifth each way, three
    tries all fail one time in twenty; five, one in two hundred)."""
    for _ in range(MAX_RETRIES):
        master.mav.command_long_send(master.target_system, master.target_component,
                                     mavlink.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, 0, 0, 0, 0, 0, 0)
        try:
            msg = recv(master, name, timeout_s / MAX_RETRIES)
        except GcsError:
            continue
        return msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0
    raise GcsError(f"no {name} within {timeout_s:g} s")


def capabilities(master, timeout_s: float = 5.0) -> int:
    """AUTOPILOT_VERSION.capabilities of the targeted vehicle (MAV_PROTOCOL_CAPABILITY bits)."""
    for _ in range(MAX_RETRIES):
        master.mav.command_long_send(master.target_system, master.target_component, mavlink.MAV_CMD_REQUEST_MESSAGE,
                                     0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        try:
            return recv(master, "AUTOPILOT_VERSION", timeout_s / MAX_RETRIES).capabilities
        except GcsError:
            continue
    raise GcsError(f"no AUTOPILOT_VERSION within {timeout_s:g} s")


def _fence_and_rally_types(master) -> list[int]:
    """The plan types besides the mission the vehicle keeps (QGC's GeoFenceManager / RallyPointManager
    `supported`: the capability bit)."""
    bits = capabilities(master)
    return [t for t, bit in ((FENCE, mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE),
                             (RALLY, mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)) if bits & bit]


def upload_plan(master, plan: Plan, timeout_s: float = 10.0) -> None:
    """Upload `plan` as QGC's Plan view does: the mission (to a vehicle that keeps home as item 0,
    with the home item first), then the geofence, then the rally points, each its own transaction,
    an empty one clearing what the vehicle held. A vehicle without fence or rally support gets only
    the mission, and a plan that has a fence or rally points for it is refused (GcsError)."""
    if item_zero_is_home(master):
        lat, lon, alt = plan.home if plan.home is not None else home_position(master)
        items = [PlanItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, (0.0, 0.0, 0.0, 0.0), lat, lon, alt),
                 *plan.items]
    else:
        items = _renumber_jumps(list(plan.items), -1)
    supported = _fence_and_rally_types(master)
    for mission_type, extra in ((FENCE, plan.fence), (RALLY, plan.rally)):
        if extra and mission_type not in supported:
            raise GcsError(f"the vehicle keeps no {PLAN_NAMES[mission_type]} (no capability bit), the plan has one")
    upload_mission(master, items, timeout_s)
    for mission_type, extra in ((FENCE, plan.fence), (RALLY, plan.rally)):
        if mission_type in supported:
            upload_mission(master, list(extra), timeout_s, mission_type)


def download_plan(master, timeout_s: float = 10.0) -> Plan:
    """The vehicle's mission with its home position (ArduPilot's item 0 becomes the home), its
    geofence and its rally points (when the vehicle keeps them)."""
    items = [item_from_message(msg) for msg in download_mission(master, timeout_s)]
    extras = {t: tuple(item_from_message(msg) for msg in download_mission(master, timeout_s, t))
              for t in _fence_and_rally_types(master)}
    fence, rally = extras.get(FENCE, ()), extras.get(RALLY, ())
    if item_zero_is_home(master) and items:
        home_item = items.pop(0)
        return Plan(tuple(items), (home_item.x, home_item.y, home_item.z), fence=fence, rally=rally)
    return Plan(tuple(_renumber_jumps(items, +1)), home_position(master), fence=fence, rally=rally)


def command(master, command_id: int, *params: float, timeout_s: float = 3.0) -> int:
    """COMMAND_LONG with up to 7 params; returns the MAV_RESULT of its COMMAND_ACK."""
    p = list(params) + [0.0] * (7 - len(params))
    for _ in range(3):  # the spec's retransmission on a lost ACK
        master.mav.command_long_send(master.target_system, master.target_component, command_id, 0, *p)
        try:
            return recv(master, "COMMAND_ACK", timeout_s / 3, lambda m: m.command == command_id).result
        except GcsError:
            continue
    raise GcsError(f"no COMMAND_ACK for command {command_id}")


def set_message_rates(master, rates_hz: dict[str, float]) -> None:
    """SET_MESSAGE_INTERVAL for each named message, as a GCS asks for what its views need;
    raises if the vehicle refuses one."""
    for name, hz in rates_hz.items():
        msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
        result = command(master, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise GcsError(f"{name} at {hz:g} Hz refused: {result_name(result)}")


def result_name(result: int) -> str:
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else str(result)


def wait_armable(master, timeout_s: float = 30.0) -> None:
    """Until SYS_STATUS reports the pre-arm check healthy (the estimate has converged)."""
    recv(master, "SYS_STATUS", timeout_s,
         lambda m: m.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK)


def arm(master, timeout_s: float = 5.0) -> None:
    result = command(master, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    if result != mavlink.MAV_RESULT_ACCEPTED:
        raise GcsError(f"arming refused: {result_name(result)}")
    recv(master, "HEARTBEAT", timeout_s, lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def start_mission(master) -> None:
    """Switch to the mission mode the vehicle's autopilot type understands (DO_SET_MODE)."""
    autopilot = autopilot_type(master)
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        result = command(master, mavlink.MAV_CMD_DO_SET_MODE, flags, PX4_MAIN_AUTO, PX4_SUB_MISSION)
    elif autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        result = command(master, mavlink.MAV_CMD_DO_SET_MODE, flags, ARDUCOPTER_AUTO)
    else:
        result = command(master, mavlink.MAV_CMD_MISSION_START, 0, 0)
    if result != mavlink.MAV_RESULT_ACCEPTED:
        raise GcsError(f"mission start refused: {result_name(result)}")


def land(master) -> None:
    result = command(master, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    if result != mavlink.MAV_RESULT_ACCEPTED:
        raise GcsError(f"land refused: {result_name(result)}")
