"""Follow one or several vehicles flying their missions on one connection, as a GCS's fly view does.

Everything is driven by what the vehicles send: MISSION_ITEM_REACHED and MISSION_CURRENT for
progress, LOCAL_POSITION_NED for the flown track, NAMED_VALUE_FLOAT ARM_DX / ARM_DY for the arm
displacements (or ACTUATOR_OUTPUT_STATUS actuator 4-5 where it carries them: the emulator's
non-PX4 profiles, `active` 0b111111; on PX4 it carries pulse widths), EXTENDED_SYS_STATE and HEARTBEAT for landing and disarming. Times are the
vehicle's own (time_boot_ms), counted from the mission start, so a vehicle running faster than
real time reports the times it flew. Requests made during the flight (land, parameter changes)
are sent without blocking and retried, so no vehicle's progress message is missed while waiting
for another's answer.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from gcs_scripts import mission_client as mc
from gcs_scripts import param_client
from gcs_scripts.gcs_clock import now_s
from gcs_scripts.plan_files import PlanItem
from gcs_scripts.plan_geometry import item_ned_m
from gcs_scripts.track_plots import cross_track_m

mavlink = mc.mavlink

# What the track and its figures are sampled from (PX4's GCS link sends LOCAL_POSITION_NED at 1 Hz)
TRACK_RATES_HZ = {"LOCAL_POSITION_NED": 25.0, "ACTUATOR_OUTPUT_STATUS": 10.0, "NAMED_VALUE_FLOAT": 10.0}
# ACTUATOR_OUTPUT_STATUS.active of the emulator's physical layout (rotor speeds, arm displacements)
PHYSICAL_OUTPUTS_ACTIVE = 0b111111
RETRY_INTERVAL_S = 0.5
MAX_ATTEMPTS = 5
_ENDS_ON_GROUND = frozenset({mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH})
@dataclass
class ParamChange:
    """Set `params` once the mission's current item reaches `at_item` or `after_s` have passed."""

    params: dict[str, float]
    at_item: int | None = None
    after_s: float | None = None
    applied_s: float | None = None
    results: dict[str, float | None] = field(default_factory=dict)  # name -> value the vehicle holds


@dataclass
class _Request:
    """A message sent until its answer arrives (or MAX_ATTEMPTS are spent)."""

    message: object
    answered: object  # msg -> bool
    change: ParamChange | None = None  # the in-flight change a PARAM_SET belongs to
    name: str = ""
    sent_at: float = -math.inf
    attempts: int = 0
    answer: object = None


class MissionTracker:
    """What one vehicle did while flying `items` (uploaded from seq `first_seq` on)."""

    def __init__(self, master, sysid: int, items: list[PlanItem], origin: tuple[float, float, float],
                 home_alt_m: float, first_seq: int = 0, land_at_end: bool = True,
                 changes: list[ParamChange] | None = None, param_types: dict[str, int] | None = None):
        """`param_types`: the MAV_PARAM_TYPE the vehicle reports for each parameter a change sets
        (read before the flight; REAL32 when missing), which its PARAM_SET must carry."""
        self.master, self.sysid, self.items, self.first_seq = master, sysid, items, first_seq
        self.param_types = dict(param_types or {})
        self.origin = origin
        self.planned = [item_ned_m(item, origin, home_alt_m) for item in items]
        self.positional = [i for i, p in enumerate(self.planned) if p is not None]
        if not self.positional:
            raise mc.GcsError("the mission has no item with a position to fly to")
        self.ends_on_ground = any(item.command in _ENDS_ON_GROUND for item in items)
        self.land_at_end = land_at_end and not self.ends_on_ground
        self.changes = list(changes or ())
        self.reached_s: dict[int, float] = {}
        self.closest_m = [math.inf] * len(items)
        self.current = 0
        self.samples: list[tuple[float, ...]] = []
        self.arm_m = (math.nan, math.nan)
        self._named_arms = False  # ARM_DX / ARM_DY heard: they, not ACTUATOR_OUTPUT_STATUS, give the arms
        self.boot_s: float | None = None
        self.start_boot_s: float | None = None
        self.started = False
        self.armed = True
        self.landed = False
        self.disarmed = False
        self.aborted = False
        self.start_wall = now_s(master)
        self.wall_s: float | None = None
        self._requests: list[_Request] = []
        self.errors: list[str] = []

    # ---- progress -------------------------------------------------------------------------------
    @property
    def mission_s(self) -> float:
        if self.boot_s is None or self.start_boot_s is None:
            return 0.0
        return self.boot_s - self.start_boot_s

    @property
    def finished(self) -> bool:
        """The last item with a position has been reached."""
        return self.positional[-1] in self.reached_s

    @property
    def done(self) -> bool:
        if self.aborted:
            return True
        if self.land_at_end or self.ends_on_ground:
            return self.disarmed
        return self.finished

    def mark_started(self) -> None:
        """The mission has just been started: times count from here, progress is watched from now."""
        self.start_boot_s = self.boot_s
        self.start_wall = now_s(self.master)
        self.started = True

    # ---- input ----------------------------------------------------------------------------------
    def handle(self, msg) -> None:
        kind = msg.get_type()
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            self.boot_s = boot_ms / 1000.0
            if self.start_boot_s is None and self.started:
                self.start_boot_s = self.boot_s
        if not self.started:
            return
        if kind == "LOCAL_POSITION_NED":
            self._position(np.array([msg.x, msg.y, msg.z]))
        elif kind == "HOME_POSITION":  # set again at arming: the items' heights are above this home
            self.planned = [item_ned_m(item, self.origin, msg.altitude / 1000.0) for item in self.items]
        elif kind == "MISSION_ITEM_REACHED":
            index = msg.seq - self.first_seq
            if 0 <= index < len(self.items) and index not in self.reached_s:
                self.reached_s[index] = self.mission_s
                if self.finished and self.land_at_end:
                    self._land()
        elif kind == "MISSION_CURRENT":
            self.current = max(0, msg.seq - self.first_seq)
        elif kind == "NAMED_VALUE_FLOAT" and msg.name in ("ARM_DX", "ARM_DY"):
            self._named_arms = True
            dx, dy = self.arm_m
            self.arm_m = (msg.value, dy) if msg.name == "ARM_DX" else (dx, msg.value)
        elif (kind == "ACTUATOR_OUTPUT_STATUS" and msg.active == PHYSICAL_OUTPUTS_ACTIVE
              and not self._named_arms):
            self.arm_m = (msg.actuator[4], msg.actuator[5])
        elif kind == "EXTENDED_SYS_STATE":
            self.landed = self.finished and msg.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == mc.AUTOPILOT_COMPONENT:
            self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.disarmed = self.finished and not self.armed
            if not self.armed and not self.finished and not self.aborted:
                self.aborted = True
                self.errors.append(f"vehicle {self.sysid}: disarmed before the mission finished")
            if self.done and self.wall_s is None:
                self.wall_s = now_s(self.master) - self.start_wall
        for request in self._requests:
            if request.answer is None and request.answered(msg):
                request.answer = msg

    def _position(self, ned: np.ndarray) -> None:
        for i, planned in enumerate(self.planned):
            if planned is not None:
                self.closest_m[i] = min(self.closest_m[i], float(np.linalg.norm(ned - planned)))
        self.samples.append((self.mission_s, *ned, float(self.current), *self.arm_m))

    # ---- requests -------------------------------------------------------------------------------
    def _land(self) -> None:
        message = self.master.mav.command_long_encode(self.sysid, mc.AUTOPILOT_COMPONENT, mavlink.MAV_CMD_NAV_LAND,
                                                      0, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
        self._requests.append(_Request(message, lambda m: m.get_type() == "COMMAND_ACK"
                                       and m.command == mavlink.MAV_CMD_NAV_LAND))

    def _apply(self, change: ParamChange) -> None:
        change.applied_s = self.mission_s
        encoding = param_client.param_encoding(self.master, self.sysid)
        for name, value in change.params.items():
            param_type = self.param_types.get(name, mavlink.MAV_PARAM_TYPE_REAL32)
            try:
                wire = param_client.encode_value(value, param_type, encoding)
            except ValueError as error:
                self.errors.append(f"vehicle {self.sysid}: cannot set {name}: {error}")
                continue
            message = self.master.mav.param_set_encode(self.sysid, mc.AUTOPILOT_COMPONENT, name.encode(),
                                                       wire, param_type)
            self._requests.append(_Request(message, lambda m, name=name: m.get_type() == "PARAM_VALUE"
                                           and m.param_id == name, change, name))

    def service(self, now_wall: float) -> None:
        """Trigger due parameter changes; (re)send unanswered requests; note the answers."""
        for change in self.changes:
            due = (change.at_item is not None and self.current >= change.at_item) or \
                  (change.after_s is not None and self.mission_s >= change.after_s)
            if change.applied_s is None and due and self.start_boot_s is not None:
                self._apply(change)
        for request in self._requests:
            if request.answer is not None:
                self._note_answer(request)
            elif request.attempts < MAX_ATTEMPTS and now_wall - request.sent_at >= RETRY_INTERVAL_S:
                self.master.mav.send(request.message)
                request.sent_at, request.attempts = now_wall, request.attempts + 1
            elif request.attempts >= MAX_ATTEMPTS and now_wall - request.sent_at >= RETRY_INTERVAL_S:
                self.errors.append(f"vehicle {self.sysid}: no answer to {request.message.get_type()}")
                request.answer = False
        self._requests = [r for r in self._requests if r.answer is None]

    def _note_answer(self, request: _Request) -> None:
        answer = request.answer
        if answer is False:
            return
        if answer.get_type() == "COMMAND_ACK" and answer.result != mavlink.MAV_RESULT_ACCEPTED:
            self.errors.append(f"vehicle {self.sysid}: land refused ({mc.result_name(answer.result)})")
        elif answer.get_type() == "PARAM_VALUE":
            request.change.results[request.name] = param_client.decode_value(
                answer.param_value, answer.param_type, param_client.param_encoding(self.master, self.sysid))

    # ---- results --------------------------------------------------------------------------------
    def trace(self) -> dict[str, np.ndarray]:
        """The flown track as columns (mission time, NED, current item, arms, errors)."""
        table = np.array(self.samples, dtype=float).reshape(-1, 7)
        points = table[:, 1:4]
        path = np.array([self.planned[i] for i in self.positional])
        current = table[:, 4].astype(int)
        targets = np.array([self._target_of(int(seq)) for seq in current]).reshape(-1, 3)
        return {"time_s": table[:, 0], "north_m": table[:, 1], "east_m": table[:, 2], "down_m": table[:, 3],
                "current_seq": table[:, 4], "arm_x_m": table[:, 5], "arm_y_m": table[:, 6],
                "cross_track_m": cross_track_m(points, path) if len(points) else np.zeros(0),
                "target_distance_m": np.linalg.norm(points - targets, axis=1) if len(points) else np.zeros(0)}

    def _target_of(self, index: int) -> np.ndarray:
        later = [i for i in self.positional if i >= index]
        return self.planned[later[0] if later else self.positional[-1]]

    def planned_ned_m(self) -> np.ndarray:
        return np.array([self.planned[i] for i in self.positional])

    def report(self) -> dict:
        """What a user wants to know after the flight, JSON-ready."""
        trace = self.trace()
        first, last = self.reached_s.get(self.positional[0]), self.reached_s.get(self.positional[-1])
        window = np.zeros(len(trace["time_s"]), dtype=bool)
        if first is not None:
            window = (trace["time_s"] >= first) & (trace["time_s"] <= (last if last is not None else math.inf))
        along = trace["cross_track_m"][window]
        items = []
        for i, item in enumerate(self.items):
            entry = mavlink.enums["MAV_CMD"].get(item.command)
            items.append({"seq": i, "command": entry.name if entry else item.command,
                          "reached_s": _rounded(self.reached_s.get(i)),
                          "closest_approach_m": _rounded(self.closest_m[i]) if self.planned[i] is not None else None})
        return {"sysid": self.sysid, "items": items,
                "reached": sorted(self.reached_s), "all_reached": all(i in self.reached_s for i in self.positional),
                "in_order": _in_order(self.reached_s),
                "mission_time_s": _rounded(last), "wall_time_s": _rounded(self.wall_s),
                "max_cross_track_m": _rounded(float(along.max())) if along.size else None,
                "rms_cross_track_m": _rounded(float(np.sqrt(np.mean(along ** 2)))) if along.size else None,
                "max_arm_displacement_m": _max_abs(trace["arm_x_m"], trace["arm_y_m"]),
                "param_changes": [{"at_s": _rounded(c.applied_s), "set": c.params, "holds": c.results}
                                  for c in self.changes],
                "landed": self.landed, "disarmed": self.disarmed, "errors": list(self.errors)}


def _rounded(value: float | None, digits: int = 3):
    return None if value is None or not math.isfinite(value) else round(value, digits)


def _in_order(reached_s: dict[int, float]) -> bool:
    times = [reached_s[i] for i in sorted(reached_s)]
    return times == sorted(times)


def _max_abs(*columns: np.ndarray) -> float | None:
    values = np.abs(np.concatenate(columns))
    values = values[np.isfinite(values)]
    return _rounded(float(values.max()), 4) if values.size else None


@contextmanager
def tracking(master, trackers: list[MissionTracker]):
    """Inside the block every message the connection receives reaches its vehicle's tracker, whoever
    reads it (arming one vehicle must not hide another's MISSION_ITEM_REACHED)."""
    by_sysid = {t.sysid: t for t in trackers}

    def hook(_master, msg) -> None:
        tracker = by_sysid.get(msg.get_srcSystem())
        if tracker is not None and msg.get_type() != "BAD_DATA":
            tracker.handle(msg)
    master.message_hooks.append(hook)
    try:
        yield
    finally:
        master.message_hooks.remove(hook)


def arm_and_start(master, trackers: list[MissionTracker]) -> None:
    """Arm each vehicle and start its mission, one after another (inside `tracking`)."""
    for tracker in trackers:
        with mc.targeting(master, tracker.sysid):
            mc.arm(master)
            mc.start_mission(master)
        tracker.mark_started()


def fly(master, trackers: list[MissionTracker], timeout_s: float, progress: bool = True) -> None:
    """Read the connection (inside `tracking`) until every tracker is done, or raise GcsError after
    `timeout_s` seconds of the ground station's clock (gcs_clock.now_s: wall, or simulated when stepped)."""
    bar = _progress_bar(trackers, progress)
    shown = 0
    deadline = now_s(master) + timeout_s
    try:
        while not all(t.done for t in trackers):
            now = now_s(master)
            if now > deadline:
                raise mc.GcsError("mission not finished in {:g} s: {}".format(timeout_s, "; ".join(
                    f"vehicle {t.sysid} reached {sorted(t.reached_s)} of {len(t.items)}"
                    f"{', landed' if t.landed else ''}" for t in trackers)))
            master.recv_match(blocking=True, timeout=0.1)
            for tracker in trackers:
                tracker.service(now)
            reached = sum(len(t.reached_s) for t in trackers)
            if bar is not None and reached != shown:
                bar.update(reached - shown)
                bar.set_postfix_str(" ".join(f"v{t.sysid}:{t.current}" for t in trackers))
                shown = reached
    finally:
        if bar is not None:
            bar.close()


def _progress_bar(trackers: list[MissionTracker], enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=sum(len(t.positional) for t in trackers), unit="item", desc="mission", leave=True)
