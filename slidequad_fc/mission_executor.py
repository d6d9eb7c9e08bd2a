"""AUTO mission: flies the stored plan item by item through the shared PathFollower.

The commander runs it while in MISSION mode (`start` / `stop`, `update` every cycle); the plan and
its current item live in the MissionStore, which the mission server writes too, so the current
item a GCS reads (MISSION_CURRENT) and the one being flown are the same number.

Items (MAVLink's definitions in common.xml; the choices where they leave room):
- NAV_TAKEOFF: climb vertically at the current position to the item's altitude; x, y are not
  used (PX4 multicopter). Already higher: done at once (a takeoff never descends).
- NAV_WAYPOINT: fly a straight leg to the point. Reached when the setpoint has stopped on it and
  the vehicle is within param2 horizontally (0 or NaN: NAV_ACC_RAD) and NAV_MC_ALT_RAD
  vertically; MissionItemReached then, and the next item after param1 s of hold (NaN: 0).
  param4 yaw in degrees; NaN keeps the yaw held (not "face the direction of travel": the
  sliding-arm study compares attitudes, and a heading that follows the path would change them).
  A waypoint without hold time is passed, not stopped on, when the next item flown is a point
  (PX4 multicopter: navigator gives the trajectory the next point, FlightTaskAuto limits the
  speed there by the turn): the PathFollower rounds it on an arc inside its acceptance radius
  at the corner speed (navigation's notes), and it is reached when the vehicle is within that
  radius (PX4's test) or the setpoint has gone round it. Items done at once in between (speed
  changes, camera, actuator) do not stop it; a hold time, a loiter, the last item, and a
  takeoff, delay, jump or return next do: the path is the plan's polyline except inside the
  acceptance radius of the waypoints passed.
- NAV_LOITER_TIME: like a waypoint with param1 s of loiter at it (param4 yaw as above).
- NAV_LOITER_UNLIM: like a waypoint, then loiter at it for good: the mission goes on only when
  the operator moves it on (set current, another mode), as in PX4.
- NAV_DELAY: hold where the vehicle is for param1 s (PX4), then reached. The time-of-day form
  (param1 -1) is refused at upload.
- NAV_LAND: fly to its horizontal position at the current altitude, descend at MPC_LAND_SPEED;
  reached on touchdown. A landing ends the mission (the commander disarms after COM_DISARM_LAND).
- NAV_RETURN_TO_LAUNCH: reached at once; the mission ends and the commander switches to RTL (PX4).
- DO_CHANGE_SPEED: param1 speed type, param2 m/s (-1 no change, -2 default), from the next leg
  on (or the current one, slowing at the deceleration limit). Invalid values: a StatusText, ignored.
- Camera and gimbal items (mission_items.PAYLOAD_COMMANDS): done at once, there being neither.
- DO_SET_ROI_LOCATION / DO_SET_ROI_NONE: set or clear the region of interest the mission points
  its yaw at (slidequad_fc/region_of_interest.py, shared with the commands), done at once.
- DO_SET_ACTUATOR: done at once: an ActuatorSet event with param1-4 and x, y (actuators 5 and 6,
  scaled by 1e7 as PX4 reads them: INT32_MAX is unset, NaN) for the set index z; the board hands
  them to the outputs whose function is "Peripheral via Actuator Set n".
- COMPONENT_ARM_DISARM: done at once, as the command: 0 disarms (landed; 21196 in param2 forces),
  1 arms (the vehicle flying the plan is armed already: nothing).
- DO_JUMP: to param1, param2 times; the jump is counted, so the items between fly param2 + 1
  times. Counters restart with a new plan, a mission start, a restart after completion, or a
  set-current that asks for it (DO_SET_MISSION_CURRENT param2).
DO items execute at once, in the same cycle as the item before them completes. Every item the
mission completes gets a MissionItemReached with its own seq, DO items included (PX4 marks each
item reached as it completes it, so DO_CHANGE_SPEED is reported too); DO_JUMP does not, since it
is not an item flown but a change of which item comes next (neither PX4 nor ArduPilot reports
it). DO items get no MissionCurrentChanged: the mission never rests on them.
`autocontinue` is not honoured (PX4 and ArduPilot ignore it for these items too).

Frames: GLOBAL_RELATIVE_ALT(_INT) altitude above home; GLOBAL(_INT) AMSL; LOCAL_NED x, y in
metres * 1e4 north and east of the local frame's origin (the estimator origin, as PX4: not home),
z down in metres. Positions are converted when an item begins, with the home of that moment.

On the ground (armed, landed), an item that needs the air starts with a vertical climb at
MPC_TKO_SPEED to its own altitude at the current position, then flies its leg. Not to MIS_TAKEOFF_ALT (or the higher of
the two, as PX4): a plan's altitudes are the operator's, and a low research plan (the paper's
waypoints at 1-2 m) would otherwise climb and dive back down before its first leg.

At the end the vehicle holds at the last point (unless the mission landed or went home), and the
mission is COMPLETE; entering MISSION again on the ground restarts it from the first item.

A new plan while flying (MissionStore.plan_generation_of changes): the item with the same number
is flown from the start (PX4 keeps the index, so an edit in flight does not send the vehicle back
to item 0); a plan too short for that number ends the mission (hold); an empty plan stops it (NO_MISSION, the
commander holds). Not flying one (not in MISSION, or the old plan completed): the new plan's
own current item is taken, and flown at once in MISSION. A current item changed by the mission
server (MISSION_SET_CURRENT) is flown from the next cycle.

Items edited in place (a partial write, MissionStore.edit: ArduPilot's AP_Mission.replace_cmd) are
not a new plan: the current item and the jump counts stay, and the item under way goes on as it
began (ArduPilot flies its copy of the active command: "replacing the current active command will
have no effect until the command is restarted"); an edited item takes effect when it next begins.
"""

from __future__ import annotations

import dataclasses
import math
from enum import Enum, IntEnum

from slidequad_fc.events import ActuatorSet, Event, MissionCurrentChanged, MissionItemReached, Severity, StatusText
from slidequad_fc.geodesy import LocalProjection
from slidequad_fc.land_detector import FlightPhase
from slidequad_fc.messages import VehicleState
from slidequad_fc.mission_items import (ACTUATOR_SET_INT_SCALE, DEG_E7_PER_DEG, LOCAL_UNITS_PER_M, PAYLOAD_COMMANDS,
                                       MissionItem, MissionStore)
from slidequad_fc.mission_protocol import MissionCommand, MissionFrame, MissionType
from slidequad_fc.params import INT32_MAX
from slidequad_fc.navigation import NavLimits, PathFollower, SpeedLimits, apply_speed_change, within
from slidequad_fc.region_of_interest import RegionOfInterest

_RELATIVE_FRAMES = frozenset({MissionFrame.GLOBAL_RELATIVE_ALT, MissionFrame.GLOBAL_RELATIVE_ALT_INT})
_AMSL_FRAMES = frozenset({MissionFrame.GLOBAL, MissionFrame.GLOBAL_INT})

Vector = tuple[float, float, float]


def item_position_ned(item: MissionItem, projection: LocalProjection, home_ned_m: Vector) -> Vector:
    """The item's position in the local NED frame of `projection` (see the module notes on frames)."""
    if item.frame in _RELATIVE_FRAMES or item.frame in _AMSL_FRAMES:
        north, east, down = projection.to_ned(item.x / DEG_E7_PER_DEG, item.y / DEG_E7_PER_DEG, item.z)
        if item.frame in _RELATIVE_FRAMES:
            down = home_ned_m[2] - item.z
        return north, east, down
    if item.frame == MissionFrame.LOCAL_NED:
        return item.x / LOCAL_UNITS_PER_M, item.y / LOCAL_UNITS_PER_M, float(item.z)
    raise ValueError(f"item {item.seq}: frame {item.frame} carries no position")


def actuator_set(item: MissionItem) -> ActuatorSet:
    """A DO_SET_ACTUATOR item's values: param1-4 as they are, x and y (actuators 5, 6) in 1e-7 units
    with INT32_MAX unset (PX4's mission reads them so since the int fields carry them)."""
    fifth, sixth = (math.nan if v == INT32_MAX else v / ACTUATOR_SET_INT_SCALE for v in (item.x, item.y))
    index = int(item.z + 0.5) if math.isfinite(item.z) else 0
    return ActuatorSet((item.param1, item.param2, item.param3, item.param4, fifth, sixth), index)


class MissionRequest(Enum):
    """What the executor asks of the commander after an update."""

    NONE = 0
    RTL = 1          # a NAV_RETURN_TO_LAUNCH ended the mission
    NO_MISSION = 2   # the plan was cleared while flying it
    DISARM = 3       # a COMPONENT_ARM_DISARM item asks to disarm (refused in the air unless forced)
    FORCE_DISARM = 4


class MissionState(Enum):
    """How far the plan has been flown, as reported to the operator."""

    NO_MISSION = "no mission"
    NOT_STARTED = "not started"
    ACTIVE = "active"
    PAUSED = "paused"
    COMPLETE = "complete"


class _Phase(IntEnum):
    CLIMB_FIRST = 0  # vertical climb off the ground before the item's own leg
    FLY = 1          # the leg to the item
    DWELL = 2        # hold or loiter time at a reached item
    DESCEND = 3      # a landing's descent


_NAV_POINTS = frozenset({MissionCommand.NAV_WAYPOINT, MissionCommand.NAV_LOITER_TIME,
                         MissionCommand.NAV_LOITER_UNLIM})
_FOREVER_US = 1 << 62  # a dwell no clock ends (NAV_LOITER_UNLIM)
_DONE_AT_ONCE = PAYLOAD_COMMANDS | {MissionCommand.DO_CHANGE_SPEED, MissionCommand.DO_SET_ACTUATOR,
                                    MissionCommand.DO_SET_ROI_LOCATION, MissionCommand.DO_SET_ROI_NONE}


class MissionExecutor:
    """Runs the plan in `store` by commanding `follower`; events are drained with `pop_events`.

    `first_item_seq` is 1 when item 0 holds home (ArduPilot convention): it is never flown.
    """

    def __init__(self, store: MissionStore, follower: PathFollower, projection: LocalProjection,
                 first_item_seq: int = 0, roi: RegionOfInterest | None = None):
        self._store = store
        self._roi = roi if roi is not None else RegionOfInterest()
        self._follower = follower
        self._projection = projection
        self.first_item_seq = first_item_seq
        self.limits: NavLimits | None = None  # the navigation's, given before the first update (Navigation)
        self._plan_generation = store.plan_generation_of(MissionType.MISSION)
        self._seq = store.current_seq
        self._jumps_done: dict[int, int] = {}
        self._active = False      # in MISSION mode: flying the plan
        self._started = False     # flown since this plan arrived or restarted (PAUSED, not NOT_STARTED)
        self._finished = False
        self._phase: _Phase | None = None  # None: the current item has not begun
        self._begun: MissionItem | None = None  # the current item as it began (module notes, items edited)
        self._target: Vector = (0.0, 0.0, 0.0)
        self._passing = False     # the current waypoint is passed without stopping
        self._dwell_until_us = 0
        self._request = MissionRequest.NONE
        self._reported_seq = self._seq
        self._events: list[Event] = []

    # ------------------------------------------------------------------ state
    @property
    def has_mission(self) -> bool:
        return len(self._items()) > self.first_item_seq

    @property
    def mission_state(self) -> MissionState:
        if not self.has_mission:
            return MissionState.NO_MISSION
        if self._finished:
            return MissionState.COMPLETE
        if not self._started:
            return MissionState.NOT_STARTED
        return MissionState.ACTIVE if self._active else MissionState.PAUSED

    @property
    def wants_flight(self) -> bool:
        """Whether the current item needs the vehicle off the ground (else a landed vehicle rests)."""
        return self._active and not self._finished and self._phase is not _Phase.DESCEND

    @property
    def flight_phase(self) -> FlightPhase:
        if not self._active or self._finished:
            return FlightPhase.CRUISE
        if self._phase is _Phase.DESCEND:
            return FlightPhase.LANDING
        if self._phase is _Phase.CLIMB_FIRST or (
                self._phase is _Phase.FLY and self._item_in_hand().command == MissionCommand.NAV_TAKEOFF):
            return FlightPhase.TAKEOFF
        return FlightPhase.CRUISE

    def pop_events(self) -> list[Event]:
        events, self._events = self._events, []
        return events

    # ------------------------------------------------------------------ control
    def start(self, landed: bool) -> None:
        """Fly the plan from its current item (again from the first, if it was completed on the ground)."""
        self._sync_with_store()
        if (self._finished and landed) or self._seq < self.first_item_seq:
            self._jumps_done.clear()
            self._go_to_item(self.first_item_seq)
            self._finished = False
        if self._finished:  # completed in the air: hold (stopping whatever leg the last mode flew)
            self._follower.brake()
        self._active = self._started = True
        self._phase = None
        self._report_current()

    def stop(self) -> None:
        """Leave the plan (another mode took over); `start` flies the current item again from its start."""
        self._active = False
        self._phase = None

    def set_current(self, seq: int, reset_jumps: bool = False) -> bool:
        """Make `seq` the current item (flown from its start if active); False if there is no such item."""
        if not self.first_item_seq <= seq < len(self._items()):
            return False
        self._sync_with_store()
        if reset_jumps:
            self._jumps_done.clear()
        self._finished = False
        self._go_to_item(seq)
        self._report_current()
        return True

    def update(self, now_us: int, state: VehicleState, landed: bool, home_ned_m: Vector) -> MissionRequest:
        """Progress the plan; what the commander should do about it."""
        if self._sync_with_store():
            return MissionRequest.NO_MISSION
        if not self._active or self._finished:
            return MissionRequest.NONE
        items = self._items()
        for _ in range(len(items)):  # items completing at once chain; bounded so DO_JUMP loops cannot spin
            item = self._item_in_hand()
            next_seq = self._step(item, now_us, state, landed, home_ned_m)
            self._begun = item
            if next_seq is None:
                break
            if next_seq >= len(items):
                self._finish(item)
                break
            self._go_to_item(next_seq)
        self._report_current()
        request, self._request = self._request, MissionRequest.NONE
        return request

    # ------------------------------------------------------------------ items
    def _step(self, item: MissionItem, now_us: int, state: VehicleState, landed: bool,
              home_ned_m: Vector) -> int | None:
        """Progress `item`: the item to continue with once it is complete, None while it is not."""
        command = item.command
        if command in _NAV_POINTS:
            return self._fly_to_point(item, now_us, state, landed, home_ned_m)
        if command == MissionCommand.NAV_TAKEOFF:
            return self._take_off(item, state, home_ned_m)
        if command == MissionCommand.NAV_LAND:
            return self._land(item, state, landed, home_ned_m)
        if command == MissionCommand.NAV_RETURN_TO_LAUNCH:
            self._reached(item)
            self._request = MissionRequest.RTL
            return len(self._items())
        if command == MissionCommand.NAV_DELAY:
            return self._delay(item, now_us)
        if command == MissionCommand.DO_CHANGE_SPEED:
            self._change_speed(item)
            self._reached(item)
            return item.seq + 1
        if command == MissionCommand.COMPONENT_ARM_DISARM:  # arming an armed vehicle changes nothing
            self._reached(item)
            if item.param1 == 0.0:
                self._request = MissionRequest.FORCE_DISARM if item.param2 == 21196 else MissionRequest.DISARM
            return item.seq + 1
        if command == MissionCommand.DO_SET_ACTUATOR:
            self._events.append(actuator_set(item))
            self._reached(item)
            return item.seq + 1
        if command in PAYLOAD_COMMANDS:
            self._reached(item)
            return item.seq + 1
        if command in (MissionCommand.DO_SET_ROI_LOCATION, MissionCommand.DO_SET_ROI_NONE):
            self._roi.point_ned_m = (item_position_ned(item, self._projection, home_ned_m)
                                     if command == MissionCommand.DO_SET_ROI_LOCATION else None)
            self._reached(item)
            return item.seq + 1
        if command == MissionCommand.DO_JUMP:
            done = self._jumps_done.get(item.seq, 0)
            if done < int(item.param2):
                self._jumps_done[item.seq] = done + 1
                return int(item.param1)
            return item.seq + 1
        self._status(Severity.WARNING, f"Item {item.seq}: command {command} skipped")
        return item.seq + 1

    def _fly_to_point(self, item: MissionItem, now_us: int, state: VehicleState, landed: bool,
                      home_ned_m: Vector) -> int | None:
        follower = self._follower
        if self._phase is None:
            self._target = item_position_ned(item, self._projection, home_ned_m)
            here = follower.position_ned_m
            if landed and self._target[2] < here[2]:
                self._phase = _Phase.CLIMB_FIRST
                follower.go_to((here[0], here[1], self._target[2]), self._takeoff_speeds())
            else:
                self._start_leg(item, home_ned_m)
        if self._phase is _Phase.CLIMB_FIRST:
            if not (follower.arrived and self._at(follower.position_ned_m, state, math.inf)):
                return None
            self._start_leg(item, home_ned_m)
        if self._phase is _Phase.FLY:
            if self._passing:  # PX4: within the acceptance radius; or the setpoint has turned past it
                if not (self._at(self._target, state, self._radius(item)) or follower.passed(self._target)):
                    return None
            elif not (follower.arrived and self._at(self._target, state, self._radius(item))):
                return None
            self._reached(item)
            self._phase = _Phase.DWELL
            if item.command == MissionCommand.NAV_LOITER_UNLIM:
                self._dwell_until_us = _FOREVER_US
            else:
                hold_s = 0.0 if math.isnan(item.param1) else item.param1
                self._dwell_until_us = now_us + int(round(hold_s * 1e6))
        return item.seq + 1 if now_us >= self._dwell_until_us else None

    def _delay(self, item: MissionItem, now_us: int) -> int | None:
        if self._phase is None:
            self._follower.brake()
            self._phase = _Phase.DWELL
            self._dwell_until_us = now_us + int(round(item.param1 * 1e6))
        if now_us < self._dwell_until_us:
            return None
        self._reached(item)
        return item.seq + 1

    def _take_off(self, item: MissionItem, state: VehicleState, home_ned_m: Vector) -> int | None:
        follower = self._follower
        if self._phase is None:
            here = follower.stopping_point_ned_m
            down_m = item_position_ned(item, self._projection, home_ned_m)[2]
            self._target = (here[0], here[1], min(down_m, here[2]))
            follower.go_to(self._target, self._takeoff_speeds())
            follower.set_yaw(self._yaw_rad(item))
            self._phase = _Phase.FLY
        if not (follower.arrived and self._at(self._target, state, math.inf)):
            return None
        self._reached(item)
        return item.seq + 1

    def _land(self, item: MissionItem, state: VehicleState, landed: bool, home_ned_m: Vector) -> int | None:
        follower = self._follower
        if self._phase is None:
            if landed:
                self._reached(item)
                return item.seq + 1
            north, east, _ = item_position_ned(item, self._projection, home_ned_m)
            self._target = (north, east, follower.stopping_point_ned_m[2])
            follower.go_to(self._target)
            follower.set_yaw(self._yaw_rad(item))
            self._phase = _Phase.FLY
        if self._phase is _Phase.FLY:
            if not (follower.arrived and self._at(self._target, state, self.limits.acceptance_m)):
                return None
            follower.descend(self.limits.land_speed_mps)
            self._phase = _Phase.DESCEND
        if not landed:
            return None
        self._reached(item)
        return item.seq + 1  # PX4 goes on with the plan after a landing (a disarm item, a new takeoff)

    def _change_speed(self, item: MissionItem) -> None:
        follower = self._follower
        try:
            follower.set_speeds(apply_speed_change(follower.speeds, self.limits.cruise, int(item.param1),
                                                   item.param2, self.limits.horizontal_max_mps))
        except ValueError as error:
            self._status(Severity.WARNING, f"Item {item.seq}: {error}, speed unchanged")

    # ------------------------------------------------------------------ helpers
    def _start_leg(self, item: MissionItem, home_ned_m: Vector) -> None:
        then = self._pass_towards(item, home_ned_m)
        self._passing = then is not None
        self._follower.go_to(self._target, then=then, corner_radius_m=self._radius(item))
        self._follower.set_yaw(self._yaw_rad(item))
        self._phase = _Phase.FLY

    def _pass_towards(self, item: MissionItem, home_ned_m: Vector) -> Vector | None:
        """Where the vehicle heads after passing `item` without stopping, None if it stops on it.

        PX4 (navigator's next position setpoint, FlightTaskAuto): a waypoint with no hold time is
        passed when the next item flown is a point (waypoint, loiter, a landing's approach at this
        waypoint's altitude); items done at once in between (speed, camera, actuator, region of
        interest) do not stop it, anything else does
        (a takeoff, a delay, a jump, the end of the plan).
        """
        if item.command != MissionCommand.NAV_WAYPOINT or (math.isfinite(item.param1) and item.param1 > 0.0):
            return None
        for following in self._items()[item.seq + 1:]:
            if following.command in _DONE_AT_ONCE:
                continue
            if following.command in _NAV_POINTS:
                return item_position_ned(following, self._projection, home_ned_m)
            if following.command == MissionCommand.NAV_LAND:
                north, east, _ = item_position_ned(following, self._projection, home_ned_m)
                return north, east, self._target[2]
            return None
        return None

    def _reached(self, item: MissionItem) -> None:
        self._events.append(MissionItemReached(item.seq))

    def _finish(self, last: MissionItem) -> None:
        self._finished = True
        self._phase = None
        if last.command not in (MissionCommand.NAV_LAND, MissionCommand.NAV_RETURN_TO_LAUNCH):
            self._status(Severity.INFO, "Mission finished, holding")

    def _go_to_item(self, seq: int) -> None:
        self._seq = seq
        self._phase = None
        self._store.set_current(seq)

    def _at(self, point: Vector, state: VehicleState, horizontal_m: float) -> bool:
        return within(point, state.position_ned_m, horizontal_m, self.limits.altitude_acceptance_m)

    def _radius(self, item: MissionItem) -> float:
        radius = item.param2 if item.command == MissionCommand.NAV_WAYPOINT else math.nan
        return self.limits.acceptance_m if math.isnan(radius) or radius <= 0.0 else radius

    def _takeoff_speeds(self) -> SpeedLimits:
        return dataclasses.replace(self._follower.speeds, up_mps=self.limits.takeoff_speed_mps)

    @staticmethod
    def _yaw_rad(item: MissionItem) -> float:
        return math.radians(item.param4)  # NaN stays NaN: keep the yaw held

    def _items(self) -> tuple[MissionItem, ...]:
        return self._store.mission().items

    def _item_in_hand(self) -> MissionItem:
        """The current item as it began while it is under way, else as stored (module notes, items edited)."""
        begun = self._begun
        if self._phase is not None and begun is not None and begun.seq == self._seq:
            return begun
        return self._items()[self._seq]

    def _status(self, severity: Severity, text: str) -> None:
        self._events.append(StatusText(severity, text))

    def _sync_with_store(self) -> bool:
        """Follow a new plan or a current item set from outside (items edited in place change neither,
        module notes); True if the plan flown was cleared."""
        store = self._store
        if store.plan_generation_of(MissionType.MISSION) != self._plan_generation:
            self._plan_generation = store.plan_generation_of(MissionType.MISSION)
            self._jumps_done.clear()
            self._phase = None
            flying = self._active and not self._finished
            if not self.has_mission:
                self._seq, self._finished, self._started = store.current_seq, False, False
                if self._active:
                    self._active = False
                    self._status(Severity.WARNING, "Mission cleared, holding")
                    return True
                return False
            if flying and self._seq < len(self._items()):
                store.set_current(self._seq)
                self._status(Severity.INFO, f"Mission changed, continuing at item {self._seq}")
            elif flying:
                self._finished = True
                self._follower.brake()
                self._status(Severity.WARNING, f"Mission changed: no item {self._seq}, holding")
            else:
                self._seq, self._finished, self._started = store.current_seq, False, self._active
            return False
        if store.current_seq != self._seq:
            self._seq, self._finished, self._phase = store.current_seq, False, None
        return False

    def _report_current(self) -> None:
        """A MissionCurrentChanged event when the item the mission rests on changes (not for DO items passed)."""
        if self._seq != self._reported_seq:
            self._reported_seq = self._seq
            self._events.append(MissionCurrentChanged(self._seq))
