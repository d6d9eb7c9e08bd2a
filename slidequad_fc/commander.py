"""Commander: arming, home, mode selection and failsafe arbitration (PX4's commander).

The modes themselves are objects in `slidequad_fc.modes`, one module each (hold, takeoff,
mission, land, rtl, ...): the commander selects one, starts it, runs it every position cycle
and lets it hand over (a finished takeoff to HOLD, a mission to RTL), and asks it what it needs
(position, home, a plan) and whether one may arm in it.

Any mode may be selected while disarmed (PX4 and ArduCopter both skip their checks then): the
mode is taken and acts on arming, nothing moves before. So QGC's PX4 takeoff (NAV_TAKEOFF, then
arm once it is accepted) climbs on arming, and MISSION selected on the ground starts on arming.
A disarm returns TAKEOFF, LAND, RTL and MISSION to HOLD (PX4 does not keep takeoff, landing or
return as the mode after disarming), so a re-arm never resumes a landing or a return by itself;
the holds stay selected.

Rules (commands answer CommandResult(accepted, reason); a refused mode gives a short reason,
REQUIRES_POSITION, NO_MISSION or NO_HOME, that the link words as its autopilot does, other
refusals a sentence for STATUSTEXT; the link sends them, so they are not also queued as events):
- Armed, every mode but LAND needs a valid position estimate ("requires position"), MISSION a
  plan, RTL and MISSION a home.
- Arming needs a valid attitude, velocity and position estimate (position: also for home), the
  vehicle landed, and a mode that allows it (`FlightMode.arming_refusal`: not LAND, RTL, BRAKE,
  PX4's and ArduCopter's "prevent arming" modes; not MISSION without a plan); `force` skips those
  checks (21196).
- Disarming in the air needs `force`.

Landed, as the land detector reports it, drives three things: a landed vehicle whose mode does not
ask to climb rests on the ground (`PathFollower.rest_on_ground`); takeoff and touchdown are noted
(events, and a StatusText); and an armed vehicle landed for COM_DISARM_LAND after a flight, or for
COM_DISARM_PRFLT after arming without one, is disarmed (PX4's auto-disarm, in any mode).

Home: taken from the estimate when it first becomes valid (`note_estimate`) and again at every
arming (PX4), unless set by `set_home` (DO_SET_HOME), which sticks. Speeds set by
`change_speed` (or a mission's DO_CHANGE_SPEED) hold until changed again or the vehicle disarms.

Failsafes (slidequad_fc.failsafe, PX4's framework and parameters): `check_failsafes`, once per
commander cycle, judges the data link (`note_data_link`, told by the link), the battery
(`note_battery`), the position estimate (`note_estimate`) and the altitude above home, and flies
the action it selects in the mode for it (Hold, Return, Land; Terminate disarms) without changing
the mode the user chose. When the failsafe ends by itself (an estimate back) the vehicle returns to
that mode; a mode the user selects meanwhile takes over (PX4's user takeover).

Events (slidequad_fc.events), drained with `pop_events()` in the order they happened:
    MissionCurrentChanged(seq)       the current mission item changed
    MissionItemReached(seq)          the mission reached an item
    StatusText(severity, text)       a line for the operator
    HomeChanged(home)                home was set
    Landed()                         touchdown after a flight
    Disarmed(reason)                 the commander disarmed (the runtime stops the motors)
"""

from __future__ import annotations

import math
from typing import NamedTuple

from slidequad_fc.events import Disarmed, Event, HomeChanged, Landed, Severity, StatusText
from slidequad_fc.failsafe import (GCS_LOST_TEXT, GCS_REGAINED_TEXT, Action, Conditions, Failsafe, ModeNeeds,
                                   PositionCheck)
from slidequad_fc.geodesy import GeodeticPoint, LocalProjection
from slidequad_fc.fence_route import FenceRoute
from slidequad_fc.geofence import ArduFence, FenceResponse, Geofence
from slidequad_fc.land_detector import LandedState, landed_state_of
from slidequad_fc.messages import EstimatorStatus, HomePosition, VehicleState
from slidequad_fc.mission_executor import MissionExecutor, MissionState, item_position_ned
from slidequad_fc.mission_items import GLOBAL_FRAMES, LOCAL_FRAMES, MissionStore
from slidequad_fc.mission_protocol import MissionCommand, MissionType, SpeedType
from slidequad_fc.plan_checks import rally_points
from slidequad_fc.modes import FlightMode, Navigation, NavState, NO_HOME, REQUIRES_POSITION
from slidequad_fc.modes.base import ModeSetpoint
from slidequad_fc.modes.follow import FollowTarget
from slidequad_fc.modes.guided import Guided
from slidequad_fc.modes.hold import Brake, Hold, PilotHold
from slidequad_fc.modes.land import Land
from slidequad_fc.modes.arducopter_pilot import AcAltHold, AcStabilize
from slidequad_fc.modes.manual import Acro, Altitude, Position, Stabilized
from slidequad_fc.modes.mission import Mission
from slidequad_fc.modes.offboard import Offboard
from slidequad_fc.modes.orbit import Orbit, OrbitStatus
from slidequad_fc.modes.roi import YAWS_TO_ROI
from slidequad_fc.modes.targets import TargetFlyer
from slidequad_fc.modes.rtl import Rtl
from slidequad_fc.modes.takeoff import Takeoff
from slidequad_fc.navigation import MotionLimits, PathFollower, SpeedLimits, apply_speed_change
from slidequad_fc.params import ParamDef
from slidequad_fc.region_of_interest import RegionOfInterest
from slidequad_fc.manual_input import InputSource, ManualInputMonitor
from slidequad_fc.setpoints import AttitudeTarget, ManualInput, PositionTarget, TargetReport

PARAMS = (
    ParamDef("COM_DISARM_LAND", 2.0, -1.0, 20.0, "s", "Disarm this long after landing (<= 0: never)"),
    ParamDef("COM_DISARM_PRFLT", 10.0, -1.0, 60.0, "s", "Disarm if no takeoff this long after arming (<= 0: never)"),
)

# the mode a failsafe action is flown in (TERMINATE disarms)
FAILSAFE_MODES = {Action.HOLD: NavState.HOLD, Action.RTL: NavState.RTL, Action.LAND: NavState.LAND,
                  Action.FALLBACK_POSCTL: NavState.POSCTL, Action.FALLBACK_ALTCTL: NavState.ALTCTL,
                  Action.FALLBACK_STABILIZED: NavState.STABILIZED}


# the items PX4's feasibility check holds to the fence (MissionBlock::item_contains_position), and
# the frames a position is read in
FENCED_COMMANDS = frozenset({MissionCommand.NAV_WAYPOINT, MissionCommand.NAV_TAKEOFF, MissionCommand.NAV_LAND,
                             MissionCommand.NAV_LOITER_TIME, MissionCommand.NAV_LOITER_UNLIM})
POSITION_FRAMES = GLOBAL_FRAMES | LOCAL_FRAMES


class CommandResult(NamedTuple):
    accepted: bool
    reason: str = ""


ACCEPTED = CommandResult(True)


class Commander:
    """The vehicle's modes and arming. `origin`: the estimator's local-frame origin (NED <-> geodetic);
    `arducopter`: ArduCopter's rules: the hold is its Guided, which flies external targets (else they
    are PX4's, flown in Offboard), and a lost radio is its radio failsafe (`note_radio_failsafe`,
    FS_THR_ENABLE) instead of PX4's manual control loss (NAV_RCL_ACT)."""

    def __init__(self, params: dict[str, float], origin: GeodeticPoint, store: MissionStore,
                 first_item_seq: int = 0, arducopter: bool = False):
        self._projection = LocalProjection(origin)
        self._events: list[Event] = []
        speeds = SpeedLimits.from_params(params)
        self._follower = PathFollower(MotionLimits.from_params(params), speeds, (0.0, 0.0, 0.0), 0.0)
        self._roi = RegionOfInterest()
        self._executor = MissionExecutor(store, self._follower, self._projection, first_item_seq, self._roi)
        self._nav = Navigation(self._follower, self._executor, self._events, params)
        nav = self._nav
        self._takeoff = Takeoff(nav)
        self._arducopter = arducopter
        self._store = store
        self._rtl = Rtl(nav, arducopter)
        self._rally_cache: tuple[int, tuple | None, tuple] = (-1, None, ())
        self._hold = Guided(nav, TargetFlyer(params)) if arducopter else Hold(nav)
        self._offboard = Offboard(nav, TargetFlyer(params))
        self._follow, self._orbit = FollowTarget(nav, params), Orbit(nav, params)
        self._modes: dict[NavState, FlightMode] = {mode.state: mode for mode in (
            self._hold, self._takeoff, Mission(nav), Land(nav), self._rtl,
            PilotHold(nav, NavState.LOITER), PilotHold(nav, NavState.POSHOLD), Brake(nav), self._offboard,
            Position(nav), Altitude(nav), Stabilized(nav), Acro(nav), AcStabilize(nav), AcAltHold(nav),
            self._follow, self._orbit)}
        self._manual = ManualInputMonitor(params)
        self._mode: FlightMode = self._hold
        self._failsafe = Failsafe(params)
        self._geofence = Geofence(params, store, self._projection, arducopter)
        self._rtl.rally_points = self._rally_points_ned
        if arducopter:
            self._rtl.rally_point_valid = self._inside_fence
            self._rtl.ceiling_m = lambda: self._geofence.ardu.safe_alt_max_m
        else:
            self._rtl.route = self._route_around_fence
        self._fence_route: tuple[tuple, FenceRoute | None] = ((), None)
        self.set_params(params)
        self._armed = False
        self._position_valid = False
        self._airborne_since_arming = False
        self._landed_since_us = 0
        # failsafe inputs, and what it flies: `_imposed` the action in force (NONE: the user's mode
        # is flown), `_user_mode` the mode the user had when it took over
        self._position_check = PositionCheck()
        self._estimate: VehicleState | None = None
        self._gcs_lost = False
        self._battery_remaining = math.nan
        self._user_mode_updated = False
        self._imposed = Action.NONE
        self._user_mode = NavState.HOLD

    def set_params(self, v: dict[str, float]) -> None:
        """Re-read the tunables; a cruise speed not overridden by a speed change follows its parameter."""
        self._disarm_land_s = v["COM_DISARM_LAND"]
        self._disarm_preflight_s = v["COM_DISARM_PRFLT"]
        self._radio_failsafe_action = int(v["FS_THR_ENABLE"])
        self._follower.limits = MotionLimits.from_params(v)
        cruise = self._nav.limits.cruise
        self._nav.set_params(v)
        if self._follower.speeds == cruise:
            self._follower.set_speeds(self._nav.limits.cruise)
        for mode in self._modes.values():
            mode.set_params(v)
        self._position_fs_eph_m = v["COM_POS_FS_EPH"]
        self._failsafe.set_params(v)
        self._geofence.set_params(v)
        self._manual.set_params(v)

    # ------------------------------------------------------------------ state
    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def nav_state(self) -> NavState:
        return self._mode.state

    @property
    def landed(self) -> bool:
        """The land detector's verdict, as last given to `update`."""
        return self._nav.landed

    @property
    def home(self) -> HomePosition | None:
        return self._nav.home

    @property
    def home_geodetic(self) -> GeodeticPoint | None:
        home = self._nav.home
        return None if home is None else GeodeticPoint(home.lat_deg, home.lon_deg, home.alt_amsl_m)

    @property
    def home_ned_m(self) -> tuple[float, float, float] | None:
        home = self._nav.home
        return None if home is None else home.position_ned_m

    @property
    def speeds(self) -> SpeedLimits:
        """The cruise limits in force (after any speed change)."""
        return self._follower.speeds

    @property
    def landed_state(self) -> LandedState:
        """Where the vehicle is with respect to the ground (EXTENDED_SYS_STATE on the link)."""
        return landed_state_of(self._nav.landed, self._mode.flight_phase())

    @property
    def ardupilot_fence(self) -> ArduFence | None:
        """ArduPilot's fence state, for FENCE_STATUS (None under PX4's rules)."""
        return self._geofence.ardu if self._arducopter else None

    @property
    def failsafe_active(self) -> bool:
        """A failsafe action (more than a warning) is in force."""
        return self._failsafe.active

    def mission_status(self) -> tuple[MissionState, bool]:
        """How far the plan has been flown, and whether the vehicle is in MISSION (else it is suspended)."""
        return self._executor.mission_state, self._mode.state is NavState.MISSION

    @property
    def target(self) -> PositionTarget | AttitudeTarget | None:
        """The external target the vehicle flies now (None: it flies a mode of its own)."""
        mode = self._mode
        return mode.flyer.target if mode is self._offboard or isinstance(mode, Guided) else None

    def accepts_targets(self) -> bool:
        """Whether an external target is taken now: always for PX4 (kept for Offboard), only in
        Guided for ArduCopter (its targets outside a guided mode are dropped)."""
        return not isinstance(self._hold, Guided) or self._mode is self._hold

    def pop_events(self) -> list[Event]:
        self._drain_executor()
        events, self._events[:] = list(self._events), []
        return events

    # ------------------------------------------------------------------ arming
    def arm(self, now_us: int, state: VehicleState, estimator_status: EstimatorStatus,
            force: bool = False) -> CommandResult:
        if self._armed:
            return CommandResult(False, "Arming denied: already armed")
        if not force:
            reason = self._prearm_failure(now_us, estimator_status)
            if reason:
                return CommandResult(False, reason)
        self._armed = True
        self._position_valid = estimator_status.position_valid
        self._airborne_since_arming = False
        self._landed_since_us = now_us
        self._nav.state = state
        self._follower.reset(state.position_ned_m, state.yaw_rad)
        home = self._nav.home
        if estimator_status.position_valid and not (home is not None and home.manual):
            self._set_home(now_us, state.position_ned_m, state.yaw_rad, manual=False)
        handover = self._mode.on_arming(now_us)
        self._drain_executor()
        if handover is not None:
            self._select(handover)
        return ACCEPTED

    def disarm(self, now_us: int, force: bool = False) -> CommandResult:
        if not self._armed:
            return CommandResult(False, "Disarm denied: already disarmed")
        if not self._nav.landed and not force:
            return CommandResult(False, "Disarm denied: vehicle in air")
        self._disarm("commanded" if self._nav.landed else "forced in air")
        return ACCEPTED

    def _prearm_failure(self, now_us: int, status: EstimatorStatus) -> str:
        if not status.attitude_valid:
            return "Arming denied: attitude estimate not valid"
        if not status.velocity_valid:
            return "Arming denied: velocity estimate not valid"
        if not status.position_valid:
            return "Arming denied: position estimate not valid, no home"
        if not self._nav.landed:
            return "Arming denied: vehicle not landed"
        estimate, home = self._estimate, self._nav.home
        if self._mode.state is NavState.MISSION:
            outside = self._mission_outside_fence()
            if outside:
                return outside
        if estimate is not None:
            altitude_m = 0.0 if home is None else home.position_ned_m[2] - estimate.position_ned_m[2]
            refusal = self._geofence.arming_refusal(estimate.position_ned_m[:2], altitude_m,
                                                    None if home is None else home.position_ned_m[:2])
            if refusal:
                return refusal
        return self._mode.arming_refusal(now_us)

    def _disarm(self, reason: str) -> None:
        self._armed = False
        self._mode.deactivate()
        if self._imposed is not Action.NONE:  # the user's mode is what stays selected
            self._imposed = Action.NONE
            self._mode = self._modes[self._user_mode]
        if not self._mode.is_hold:
            self._mode = self._hold
        self._follower.set_speeds(self._nav.limits.cruise)
        self._events.append(Disarmed(reason))

    # ------------------------------------------------------------------ modes and commands
    def set_nav_mode(self, mode: NavState, now_us: int) -> CommandResult:
        """Switch to `mode` (TAKEOFF: to MIS_TAKEOFF_ALT); disarmed, the mode acts on arming.

        The same mode again changes nothing, except a hold, which stops a reposition in progress.
        """
        if mode is NavState.TAKEOFF:
            return self.takeoff(now_us)
        refusal = self._refusal(mode, now_us)
        if refusal:
            return CommandResult(False, refusal)
        self._user_selected()
        if mode is self._mode.state and not self._mode.is_hold:
            return ACCEPTED
        self._enter(mode, now_us)
        return ACCEPTED

    def _user_selected(self) -> None:
        """The user chose a mode: it is flown from now on, and the failsafe hears of it (takeover)."""
        self._user_mode_updated = True
        self._imposed = Action.NONE

    def _select(self, mode: NavState) -> FlightMode:
        """Make `mode` the current one without starting it (the previous one is left)."""
        self._mode.deactivate()
        self._mode = self._modes[mode]
        return self._mode

    def _enter(self, mode: NavState, now_us: int) -> None:
        """Fly `mode` from here (armed) or select it (disarmed)."""
        selected = self._select(mode)
        if self._armed:
            selected.activate(now_us)
            self._drain_executor()

    def takeoff(self, now_us: int, altitude_m: float = math.nan, in_hold: bool = False) -> CommandResult:
        """TAKEOFF: climb vertically to `altitude_m` above home (NaN: MIS_TAKEOFF_ALT above where
        the climb starts), then HOLD (slidequad_fc.modes.takeoff). `in_hold`: climb without leaving
        LOITER or POSHOLD (ArduCopter's user takeoff there; armed only).
        """
        refusal = self._refusal(NavState.TAKEOFF, now_us)
        if refusal:
            return CommandResult(False, refusal)
        pilot_hold = self._mode if isinstance(self._mode, PilotHold) else None
        if in_hold and not (self._armed and pilot_hold is not None):
            return CommandResult(False, "not armed in LOITER or POSHOLD")
        home = self._nav.home
        reference_down_m = home.position_ned_m[2] if home is not None else 0.0
        self._takeoff.target_down_m = math.nan if math.isnan(altitude_m) else reference_down_m - altitude_m
        self._user_selected()
        if in_hold:
            pilot_hold.climb(self._takeoff)
        else:
            self._enter(NavState.TAKEOFF, now_us)
        return ACCEPTED

    def land(self, now_us: int) -> CommandResult:
        return self.set_nav_mode(NavState.LAND, now_us)

    def rtl(self, now_us: int) -> CommandResult:
        return self.set_nav_mode(NavState.RTL, now_us)

    def reposition(self, now_us: int, target_ned_m: tuple[float, float, float] | None = None,
                   yaw_rad: float = math.nan) -> CommandResult:
        """HOLD, flying to `target_ned_m` first; None, or NaN components, keep where the vehicle stops.

        So DO_REPOSITION covers QGC's "Go to" (a point), "Pause" (all NaN) and "Change altitude"
        (only the altitude given). `yaw_rad` NaN keeps the yaw. A vehicle that is not flying only
        changes mode (PX4's navigator keeps no reposition point while disarmed, and ArduCopter's
        GUIDED does not take off for one).
        """
        refusal = self._refusal(NavState.HOLD, now_us)
        if refusal:
            return CommandResult(False, refusal)
        self._user_selected()
        self._select(NavState.HOLD)
        if self._armed and not self._nav.landed:
            if self._reposition_outside_fence(target_ned_m):
                self._status(Severity.CRITICAL, "Reposition is outside geofence")
                self._hold.reposition(None, yaw_rad)
            else:
                self._hold.reposition(target_ned_m, yaw_rad)
        return ACCEPTED

    def _reposition_outside_fence(self, target_ned_m: tuple[float, float, float] | None) -> bool:
        """PX4's navigator drops a reposition outside its fence (geofence.py)."""
        if self._arducopter or target_ned_m is None or not all(math.isfinite(v) for v in target_ned_m[:2]):
            return False
        self._geofence.refresh()
        home = None if self._nav.home is None else self._nav.home.position_ned_m[:2]
        return not self._geofence.px4.allows(target_ned_m[:2], home)

    def position_target(self, now_us: int, target: PositionTarget) -> None:
        """A trajectory target from outside (SET_POSITION_TARGET_*): PX4 flies it in OFFBOARD and
        keeps it for the switch to it in any other mode; ArduCopter flies it in GUIDED only."""
        self._take_target(now_us, target)

    def attitude_target(self, now_us: int, target: AttitudeTarget) -> None:
        """An attitude target from outside (SET_ATTITUDE_TARGET), as `position_target`."""
        self._take_target(now_us, target)

    def _take_target(self, now_us: int, target: PositionTarget | AttitudeTarget) -> None:
        if isinstance(self._hold, Guided):
            if self._mode is self._hold:
                self._hold.take(now_us, target)
        else:
            self._offboard.take(now_us, target, active=self._mode is self._offboard)

    def manual_input(self, now_us: int, sample: ManualInput, source: InputSource) -> None:
        """A pilot's sticks (MANUAL_CONTROL, RC): the monitor picks the source COM_RC_IN_MODE allows,
        and the pilot modes fly the chosen one."""
        if self._manual.note_input(now_us, source, sample):
            self._note_sticks(now_us)

    def _note_sticks(self, now_us: int) -> None:
        nav = self._nav
        nav.sticks_present = self._manual.present(now_us)
        nav.sticks = self._manual.latest if nav.sticks_present else None

    def note_radio_failsafe(self, now_us: int, failing: bool) -> None:
        """ArduCopter's radio failsafe began (or ended: nothing to do, the pilot takes over by
        selecting a mode). Landed, it disarms; in the air FS_THR_ENABLE says what it flies: 1 RTL,
        2 RTL unless in AUTO, 3 LAND, 4-6 RTL (this vehicle has no SmartRTL or landing sequence),
        7 BRAKE; RTL without a home lands (Copter::set_mode_RTL_or_land_with_pause)."""
        if not failing or not self._armed:
            return
        if self._nav.landed:
            self._disarm("radio failsafe")
            return
        action = self._radio_failsafe_action
        if action == 2 and self._mode.state is NavState.MISSION:
            return
        state = {3: NavState.LAND, 7: NavState.BRAKE}.get(action, NavState.RTL)
        if self._refusal(state, now_us):
            state = NavState.LAND
        if self._mode.state is not state:
            self._user_selected()
            self._enter(state, now_us)

    def change_speed(self, now_us: int, speed_mps: float,
                     speed_type: int = SpeedType.GROUNDSPEED) -> CommandResult:
        """DO_CHANGE_SPEED: ground/air speed sets the cruise, climb/descent the vertical speeds."""
        try:
            limits = self._nav.limits
            speeds = apply_speed_change(self._follower.speeds, limits.cruise, speed_type, speed_mps,
                                        limits.horizontal_max_mps)
        except ValueError as error:
            return CommandResult(False, f"Speed change denied: {error}")
        self._follower.set_speeds(speeds)
        return ACCEPTED

    def mission_start(self, now_us: int, first_seq: int | None = None) -> CommandResult:
        """MISSION_START: fly the plan from `first_seq` (None: its first item), jump counters reset."""
        refusal = self._modes[NavState.MISSION].refusal(now_us) or self._refusal(NavState.MISSION, now_us)
        if refusal:
            return CommandResult(False, refusal)
        seq = self._executor.first_item_seq if first_seq is None else first_seq
        accepted = self._executor.set_current(seq, reset_jumps=True)
        self._drain_executor()
        if not accepted:
            return CommandResult(False, f"Mission start denied: no item {seq}")
        return self.set_nav_mode(NavState.MISSION, now_us)

    def set_mission_current(self, now_us: int, seq: int, reset_jumps: bool = False) -> CommandResult:
        """DO_SET_MISSION_CURRENT: `seq` becomes current (and is flown now, in MISSION)."""
        accepted = self._executor.set_current(seq, reset_jumps)
        self._drain_executor()
        return ACCEPTED if accepted else CommandResult(False, f"No mission item {seq}")

    def set_home(self, now_us: int, point: GeodeticPoint | None = None) -> CommandResult:
        """DO_SET_HOME: home at `point`, or (None) where the estimate says the vehicle is; it sticks."""
        if point is None:
            if self._nav.state is None:
                return CommandResult(False, "Set home denied: no position yet")
            self._set_home(now_us, self._nav.state.position_ned_m, self._nav.state.yaw_rad, manual=True)
        else:
            home = self._nav.home
            yaw = 0.0 if home is None else home.yaw_rad
            ned = self._projection.to_ned(point.lat_deg, point.lon_deg, point.alt_m)
            self._publish_home(HomePosition(now_us, point.lat_deg, point.lon_deg, point.alt_m, ned, yaw, True))
        return ACCEPTED

    def _refusal(self, state: NavState, now_us: int) -> str:
        """Why `state` cannot be entered now ("" if it can); disarmed, every mode can."""
        if not self._armed:
            return ""
        mode = self._modes[state]
        if mode.needs_position and not self._position_valid:
            return REQUIRES_POSITION
        refusal = mode.refusal(now_us)
        if refusal:
            return refusal
        if mode.needs_home and self._nav.home is None:
            return NO_HOME
        if state is NavState.MISSION:
            return self._mission_outside_fence()
        return ""

    def _mission_outside_fence(self) -> str:
        """PX4's mission feasibility check: every item with a position inside the fence (with a fence
        action set and a home to place relative altitudes), else "Geofence violation for waypoint N"
        (N counted from 1) and the mission is not flown."""
        fence = self._geofence
        home = self._nav.home
        if self._arducopter or home is None or fence.px4.action == 0:
            return ""
        fence.refresh()
        for item in self._store.mission(MissionType.MISSION).items:
            if item.command in FENCED_COMMANDS and item.frame in POSITION_FRAMES:
                north, east, _ = item_position_ned(item, self._projection, home.position_ned_m)
                if not fence.px4.inside((north, east), home.position_ned_m[:2]):
                    return f"Geofence violation for waypoint {item.seq + 1}"
        return ""

    def _drain_executor(self) -> None:
        """Take the executor's events now, so the queue keeps the order things happened in."""
        self._events.extend(self._executor.pop_events())

    def note_horizontal_aiding(self, aided: bool) -> None:
        """Whether the horizontal velocity estimate may be flown on (slidequad_fc.horizontal_aiding):
        while it may not, ground contact and the setpoint's lead judge the vertical alone."""
        self._nav.velocity_xy_valid = aided
        self._follower.horizontal_aided = aided

    def note_estimate(self, now_us: int, state: VehicleState, estimator_status: EstimatorStatus) -> None:
        """Take a first home as soon as the position estimate is valid on the ground (PX4 does):
        ground stations (MAVSDK's health check, QGC's takeoff) want one before arming. The estimate's
        validity, with the horizontal error check of COM_POS_FS_EPH, is kept for the armed mode
        checks and the failsafes."""
        self._estimate = state
        self._position_valid = self._position_check.update(estimator_status.position_valid,
                                                           estimator_status.pos_horiz_accuracy_m,
                                                           self._position_fs_eph_m)
        if self._nav.home is None and not self._armed and estimator_status.position_valid:
            self._set_home(now_us, state.position_ned_m, state.yaw_rad, manual=False)

    def _set_home(self, now_us: int, ned: tuple[float, float, float], yaw_rad: float, manual: bool) -> None:
        point = self._projection.to_geodetic(*ned)
        self._publish_home(HomePosition(now_us, point.lat_deg, point.lon_deg, point.alt_m, tuple(ned), yaw_rad,
                                        manual))

    def _publish_home(self, home: HomePosition) -> None:
        self._nav.home = home
        self._events.append(HomeChanged(home))

    # ------------------------------------------------------------------ follow me, orbit, ROI
    def follow_target(self, now_us: int, report: TargetReport) -> None:
        """FOLLOW_TARGET: where the followed target is; heard only while FOLLOW_TARGET flies (modes/follow.py)."""
        self._follow.take(now_us, report)

    def orbit(self, now_us: int, radius_m: float, speed_mps: float, yaw_behaviour: float,
              center_ned_m: tuple[float, float, float]) -> CommandResult:
        """DO_ORBIT: enter ORBIT as any mode change, then circle as asked (NaN: keep; modes/orbit.py). A
        radius out of range is said and held in, not refused (PX4's flight task, after the mode change)."""
        outcome = self.set_nav_mode(NavState.ORBIT, now_us)
        if outcome.accepted and self._armed:
            refusal = self._orbit.command(radius_m, speed_mps, yaw_behaviour, center_ned_m)
            if refusal:
                self._status(Severity.CRITICAL, refusal)
        return outcome

    @property
    def orbit_status(self) -> OrbitStatus | None:
        """The circle flown while armed in ORBIT, else None."""
        return self._orbit.status if self._armed and self._mode is self._orbit else None

    def set_roi(self, now_us: int, roi_ned_m: tuple[float, float, float] | None) -> CommandResult:
        """DO_SET_ROI_LOCATION (a point) and DO_SET_ROI_NONE (None) (slidequad_fc/region_of_interest.py)."""
        self._roi.point_ned_m = roi_ned_m
        return ACCEPTED

    @property
    def roi_ned_m(self) -> tuple[float, float, float] | None:
        """The ROI in force (by command or mission item), None: none."""
        return self._roi.point_ned_m

    # ------------------------------------------------------------------ failsafes
    def note_data_link(self, lost: bool) -> None:
        """The link's verdict on the ground station (no GCS heartbeat for COM_DL_LOSS_T: lost)."""
        if lost != self._gcs_lost:
            self._gcs_lost = lost
            self._status(Severity.INFO, GCS_LOST_TEXT if lost else GCS_REGAINED_TEXT)

    def note_battery(self, remaining_fraction: float) -> None:
        """The power module's remaining charge, 0..1 (NaN: unknown)."""
        self._battery_remaining = remaining_fraction

    def check_failsafes(self, now_us: int) -> None:
        """One failsafe cycle: judge the conditions, fly the action selected (PX4's commander rate)."""
        self._manual.update(now_us)
        self._events.extend(self._manual.pop_texts())
        self._note_sticks(now_us)
        mode = self._modes[self._user_mode] if self._imposed is not Action.NONE else self._mode
        home, estimate = self._nav.home, self._estimate
        altitude_m = math.nan if home is None or estimate is None \
            else home.position_ned_m[2] - estimate.position_ned_m[2]
        fence_breached, fence_response = self._check_geofence(now_us, estimate, altitude_m)
        conditions = Conditions(
            armed=self._armed,
            mode=ModeNeeds(position=mode.needs_position, home=mode.needs_home,
                           landing=mode.is_landing, returning=mode.is_returning,
                           offboard_signal=mode.needs_offboard_signal),
            gcs_lost=self._gcs_lost, battery_remaining=self._battery_remaining,
            position_ok=self._position_valid, home_ok=home is not None, altitude_above_home_m=altitude_m,
            offboard_ok=self._offboard.signal_ok(now_us), manual_ok=self._nav.sticks_present,
            manual_lost=self._manual.lost and not self._arducopter,
            manual_loss_excepted=mode.rc_loss_exception is not None and self._manual.loss_excepted(
                mode.rc_loss_exception), geofence_breached=fence_breached)
        action = self._failsafe.update(now_us, conditions, self._user_mode_updated)
        self._user_mode_updated = False
        self._events.extend(self._failsafe.pop_texts())
        self._fly_failsafe(action, now_us)
        self._fly_fence_response(fence_response, now_us)

    def _check_geofence(self, now_us: int, estimate: VehicleState | None,
                        altitude_m: float) -> tuple[bool, FenceResponse]:
        """PX4's horizontal geofence (for the failsafe) or ArduPilot's fence (a response to fly)."""
        fence = self._geofence
        fence.refresh()
        home = None if self._nav.home is None else self._nav.home.position_ned_m[:2]
        position = None if estimate is None or not self._position_valid else estimate.position_ned_m[:2]
        breached, response = False, FenceResponse.NONE
        if self._arducopter:
            response = fence.ardu.update(now_us, position, altitude_m, home, self._armed, self._nav.landed)
        else:
            velocity = (0.0, 0.0) if estimate is None else estimate.velocity_ned_mps[:2]
            breached = fence.px4.update(now_us, position, velocity, home, self._armed).any
        self._events.extend(fence.pop_texts())
        return breached, response

    def _rally_points_ned(self) -> tuple[tuple[float, float, float], ...]:
        """The stored rally points in the local frame, on the ground at home's level (modes/rtl.py)."""
        home = self._nav.home
        key = (self._store.generation_of(MissionType.RALLY), None if home is None else home.position_ned_m)
        if self._rally_cache[:2] != key:
            ground_m = 0.0 if home is None else home.position_ned_m[2]
            points = tuple((*self._projection.to_ned(p.latitude_deg, p.longitude_deg, 0.0)[:2], ground_m)
                           for p in rally_points(self._store.mission(MissionType.RALLY).items))
            self._rally_cache = (*key, points)
        return self._rally_cache[2]

    def _route_around_fence(self, start: tuple[float, float], end: tuple[float, float]) -> list | None:
        """PX4's RTL_DIRECT path around the uploaded fence (slidequad_fc/fence_route.py), its margin
        twice NAV_ACC_RAD; None without a fence (straight there)."""
        fence = self._geofence
        fence.refresh()
        if fence.px4.shapes.empty:
            return None
        key = (fence.px4.shapes, 2.0 * self._nav.limits.acceptance_m)
        if self._fence_route[0] != key:
            self._fence_route = (key, FenceRoute(*key))
        return self._fence_route[1].path(start, end)

    def _inside_fence(self, point: tuple[float, float, float]) -> bool:
        """ArduPilot's rally point check: not outside an enabled fence."""
        home = self._nav.home
        self._geofence.refresh()
        return not self._geofence.ardu.outside(point[:2], 0.0, None if home is None else home.position_ned_m[:2])

    def _fly_fence_response(self, response: FenceResponse, now_us: int) -> None:
        """ArduCopter's fence action: a mode change (RTL falls back to Land), or a disarm on the ground."""
        if response is FenceResponse.NONE or not self._armed:
            return
        if response is FenceResponse.DISARM:
            self._disarm("fence breach")
            return
        mode = {FenceResponse.RTL: NavState.RTL, FenceResponse.LAND: NavState.LAND,
                FenceResponse.BRAKE: NavState.BRAKE}[response]
        if self._refusal(mode, now_us):
            mode = NavState.LAND
        self._user_selected()
        if self._mode.state is not mode:
            self._enter(mode, now_us)

    def _fly_failsafe(self, action: Action, now_us: int) -> None:
        if action in (Action.TERMINATE, Action.DISARM):
            if self._armed:
                self._disarm("failsafe: flight termination" if action is Action.TERMINATE else "failsafe: disarm")
            return
        mode = FAILSAFE_MODES.get(action)
        if mode is None:
            if self._imposed is not Action.NONE:  # over by itself: back to the user's mode
                self._imposed = Action.NONE
                self._enter(self._user_mode, now_us)
            return
        if self._imposed is Action.NONE:
            self._user_mode = self._mode.state
        if self._imposed is not action or self._mode.state is not mode:
            self._imposed = action
            self._enter(mode, now_us)

    # ------------------------------------------------------------------ the cycle
    def update(self, now_us: int, state: VehicleState, landed: bool) -> ModeSetpoint | None:
        """One cycle: landing bookkeeping, the mode's progress, and the setpoint (None: disarmed).

        Cheap and rate-agnostic: call it at the position-loop rate for a smooth setpoint.
        """
        self._nav.state = state
        self._note_landing(now_us, landed)
        if not self._armed:
            return None
        handover = self._mode.update(now_us, state)
        self._drain_executor()
        if handover is not None:
            self._enter(handover, now_us)
        force, self._nav.disarm_request = self._nav.disarm_request, None
        if force is not None:  # a mission's COMPONENT_ARM_DISARM, flown as the command
            refused = self.disarm(now_us, force)
            if not refused.accepted:
                self._status(Severity.CRITICAL, refused.reason)
            if not self._armed:
                return None
        if self._mode.state in YAWS_TO_ROI:
            self._roi.aim(self._follower, self._nav.limits.acceptance_m, state)
        return self._mode.setpoint(now_us, state)

    def _note_landing(self, now_us: int, landed: bool) -> None:
        nav = self._nav
        if landed != nav.landed:
            nav.landed = landed
            if self._armed and landed:
                self._landed_since_us = now_us
                if self._airborne_since_arming:
                    self._events.append(Landed())
                    self._status(Severity.INFO, "Landing detected")
            elif self._armed:
                self._airborne_since_arming = True
                self._status(Severity.INFO, "Takeoff detected")
        if self._armed and nav.landed:
            timeout_s = self._disarm_land_s if self._airborne_since_arming else self._disarm_preflight_s
            if timeout_s > 0.0 and now_us - self._landed_since_us >= timeout_s * 1e6:
                # PX4's words: "Disarmed by " and the arm_disarm_reason
                if self._airborne_since_arming:
                    reason, text = "auto: landed", "Disarmed by landing"
                else:
                    reason, text = "auto: no takeoff", "Disarmed by auto preflight disarming"
                self._status(Severity.INFO, text)
                self._disarm(reason)

    def _status(self, severity: Severity, text: str) -> None:
        self._events.append(StatusText(severity, text))
