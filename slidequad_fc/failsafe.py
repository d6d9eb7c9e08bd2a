"""Failsafes: which action the vehicle takes when something goes wrong, as PX4's commander decides it.

Why a module of its own: the decision (which condition wins, when it clears, when the user may
take over, the delay before acting) is PX4's failsafe framework, and it must be testable without a
flight. `Failsafe.update` is given the conditions of this cycle and returns the action to fly;
the commander turns the action into one of its modes (Hold, Return, Land) and queues the texts.

The conditions and their actions (PX4's parameters, values and defaults):
- Ground station lost (`gcs_lost`: no GCS heartbeat for COM_DL_LOSS_T, judged by the link):
  NAV_DLL_ACT 0 Disabled (default), 1 Hold, 2 Return, 3 Land. Not while landing (PX4 ignores
  the loss in Land) or disarmed. Clears on a mode change or disarm after the link is back: a
  regained link does not return to the previous mode.
- Battery (`battery_remaining`, 0..1): below BAT_LOW_THR a warning, below BAT_CRIT_THR
  critical, below BAT_EMERGEN_THR emergency. COM_LOW_BAT_ACT 0 Warning (default), 1 Return,
  2 Land, 3 Return at critical and Land at emergency. A level already reached at arming only warns.
- Geofence: the altitude limit (GF_MAX_VER_DIST above home, 0 = off), judged here, and the
  horizontal ones (GF_MAX_HOR_DIST, the uploaded fence: `geofence_breached`, judged by
  slidequad_fc/geofence.py): GF_ACTION 0 None, 1 Warning, 2 Hold (default), 3 Return,
  4 Terminate, 5 Land.
- Estimator: a mode that needs a position estimate (all but Land) without one (`position_ok`,
  see `PositionCheck`, COM_POS_FS_EPH), or Return / Mission without home: Return, and without a
  position Land (PX4's mode fallback; PX4 descends where Land cannot run, ours can). Clears when
  the estimate is back, and the vehicle returns to the mode the user had.

The framework's rules, as PX4 applies them:
- The worst active action is taken (None < Warn < Hold < Return < Land < Terminate); one that
  cannot run falls back (Hold -> Return -> Land: both need a position, Return a home).
- Before Return or Land the vehicle holds COM_FAIL_ACT_T seconds ("Failsafe activated: entering
  Hold for 5 seconds"), so the user can react; not when Hold cannot run.
- User takeover: selecting a mode while a failsafe action flies ends it (the action becomes a
  warning) until another condition triggers; the geofence's Hold and the estimator's fallback
  allow it too, Terminate never. Already in Land, Return becomes a warning; already in Return,
  Return is not restarted.
- Nothing acts while disarmed; Terminate never clears.

Texts: PX4 sends two kinds, a STATUSTEXT ("Failsafe activated", "Failsafe activated: entering
Hold for N seconds") and an event, which QGroundControl shows ("GCS connection loss: switching to
Return", "Low battery level, return advised"). This vehicle speaks no events protocol, so both
go out as status texts, the event's first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum, IntEnum
from typing import NamedTuple

from slidequad_fc.events import Severity, StatusText
from slidequad_fc.params import ParamDef, ParamKind

PARAMS = (
    ParamDef("NAV_DLL_ACT", 0, 0, 3, "", "GCS connection loss action: 0 off, 1 Hold, 2 Return, 3 Land",
             kind=ParamKind.INT32),
    ParamDef("COM_DL_LOSS_T", 10, 5, 300, "s", "No GCS heartbeat this long: the GCS connection is lost",
             kind=ParamKind.INT32),
    ParamDef("COM_LOW_BAT_ACT", 0, 0, 3, "",
             "Battery action: 0 warn, 1 Return, 2 Land, 3 Return at critical and Land at emergency",
             kind=ParamKind.INT32),
    ParamDef("BAT_LOW_THR", 0.15, 0.12, 0.5, "", "Low battery: remaining charge below this fraction"),
    ParamDef("BAT_CRIT_THR", 0.07, 0.05, 0.25, "", "Critical battery: remaining charge below this fraction"),
    ParamDef("BAT_EMERGEN_THR", 0.05, 0.03, 0.1, "", "Emergency battery: remaining charge below this fraction"),
    ParamDef("COM_FAIL_ACT_T", 5.0, 0.0, 25.0, "s", "Hold this long before a failsafe's Return or Land (0: act at once)"),
    ParamDef("COM_POS_FS_EPH", 5.0, -1.0, 400.0, "m",
             "Position estimate invalid past 2.5x this horizontal error, valid again below it (-1: off)"),
    ParamDef("GF_ACTION", 2, 0, 5, "",
             "Geofence action: 0 none, 1 warn, 2 Hold, 3 Return, 4 Terminate, 5 Land", kind=ParamKind.INT32),
    ParamDef("GF_MAX_VER_DIST", 0.0, 0.0, 10000.0, "m", "Maximum altitude above home (0: no limit)"),
    ParamDef("COM_OBL_RC_ACT", 0, 0, 7, "",
             "Offboard loss action: 0 Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land, 5 Hold, "
             "6 Terminate, 7 Disarm", kind=ParamKind.INT32),
    ParamDef("NAV_RCL_ACT", 2, 0, 6, "enum",
             "Manual control loss action: 0 off, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm",
             kind=ParamKind.INT32),
)

INVALIDATION_FACTOR = 2.5  # PX4: a valid position becomes invalid past 2.5x COM_POS_FS_EPH
GEOFENCE_ALTITUDE_TEXT = "Geofence: exceeding maximum altitude above Home"
GCS_LOST_TEXT = "Connection to ground station lost"
GCS_REGAINED_TEXT = "GCS connection regained"


class Action(IntEnum):
    """What a failsafe does, in PX4's order of severity (the fallbacks: a pilot mode flown instead)."""

    NONE = 0
    WARN = 1
    FALLBACK_POSCTL = 2
    FALLBACK_ALTCTL = 3
    FALLBACK_STABILIZED = 4
    HOLD = 5
    RTL = 6
    LAND = 7
    DISARM = 8
    TERMINATE = 9


ACTION_NAMES = {Action.FALLBACK_POSCTL: "Position", Action.FALLBACK_ALTCTL: "Altitude",
                Action.FALLBACK_STABILIZED: "Stabilized", Action.HOLD: "Hold", Action.RTL: "Return",
                Action.LAND: "Land", Action.DISARM: "Disarm", Action.TERMINATE: "Terminate"}
FALLBACKS = (Action.FALLBACK_POSCTL, Action.FALLBACK_ALTCTL, Action.FALLBACK_STABILIZED)
# COM_OBL_RC_ACT's actions; a pilot mode without sticks cannot run, and Return is flown instead
# (PX4's last mode check)
_OFFBOARD_LOSS_ACTIONS = {0: Action.FALLBACK_POSCTL, 1: Action.FALLBACK_ALTCTL, 2: Action.FALLBACK_STABILIZED,
                          3: Action.RTL, 4: Action.LAND, 5: Action.HOLD, 6: Action.TERMINATE, 7: Action.DISARM}


class Cause(Enum):
    """Why, as PX4's events name it (GENERIC: the mode or the estimate)."""

    GENERIC = ""
    GCS_LOSS = "GCS connection loss"
    MANUAL_CONTROL_LOSS = "manual control loss"
    BATTERY_LOW = "low battery level"
    BATTERY_CRITICAL = "critical battery level"
    BATTERY_EMERGENCY = "emergency battery level"


class BatteryWarning(IntEnum):
    NONE = 0
    LOW = 1
    CRITICAL = 2
    EMERGENCY = 3


class _Clear(Enum):
    """When an action goes away (PX4's ClearCondition)."""

    WHEN_CONDITION_CLEARS = 0
    ON_MODE_CHANGE_OR_DISARM = 1  # the condition cleared, and then a mode change or a disarm
    NEVER = 2


class _Takeover(IntEnum):
    """Whether selecting a mode ends the action (PX4's UserTakeoverAllowed; no sticks here)."""

    ALWAYS = 0
    MODE_SWITCH_ONLY = 1
    AUTO = 2  # ALWAYS, after the COM_FAIL_ACT_T hold when that is set
    NEVER = 3


@dataclass(slots=True)
class _Entry:
    action: Action
    clear: _Clear = _Clear.WHEN_CONDITION_CLEARS
    cause: Cause = Cause.GENERIC
    takeover: _Takeover = _Takeover.AUTO
    failing: bool = True
    seen: bool = True


class ModeNeeds(NamedTuple):
    """What the mode the user selected needs, and what it is (the failsafe knows no modes)."""

    position: bool
    home: bool
    landing: bool = False
    returning: bool = False
    offboard_signal: bool = False  # the mode flies an offboard stream (PX4's mode_req_offboard_signal)


@dataclass(frozen=True, slots=True)
class Conditions:
    """One cycle's inputs. `battery_remaining`: fraction 0..1, NaN when unknown;
    `altitude_above_home_m`: NaN when unknown."""

    armed: bool
    mode: ModeNeeds
    gcs_lost: bool = False
    battery_remaining: float = math.nan
    position_ok: bool = True
    home_ok: bool = True
    altitude_above_home_m: float = math.nan
    offboard_ok: bool = True  # an offboard target arrived within COM_OF_LOSS_T
    manual_ok: bool = False  # a pilot's sticks are present (COM_RC_LOSS_T)
    manual_lost: bool = False  # PX4's manual control loss flag (never set with COM_RC_IN_MODE 4)
    manual_loss_excepted: bool = False  # COM_RCL_EXCEPT exempts the mode flown
    geofence_breached: bool = False  # beyond GF_MAX_HOR_DIST or outside the uploaded fence (geofence.py)


def battery_warning(remaining: float, low: float, critical: float, emergency: float) -> BatteryWarning:
    """PX4's battery warning level of a remaining charge (NaN: no battery, no warning)."""
    if not remaining < low:
        return BatteryWarning.NONE
    if remaining < emergency:
        return BatteryWarning.EMERGENCY
    return BatteryWarning.CRITICAL if remaining < critical else BatteryWarning.LOW


class PositionCheck:
    """Whether the position estimate is good enough to fly on: valid, and its horizontal error
    (1-sigma) below COM_POS_FS_EPH, with PX4's hysteresis (a good estimate turns bad only past
    2.5 times the threshold). An estimate that reports no accuracy is judged by its validity."""

    def __init__(self):
        self.ok = False

    def update(self, valid: bool, eph_m: float, threshold_m: float) -> bool:
        limit = threshold_m * (INVALIDATION_FACTOR if self.ok else 1.0)
        self.ok = valid and (threshold_m < 0.0 or not eph_m >= limit)  # no accuracy (NaN): validity says
        return self.ok


def _link_loss_option(value: int, cause: Cause) -> _Entry | None:
    """NAV_DLL_ACT's and NAV_RCL_ACT's actions: 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm."""
    if value in (5, 6):
        return _Entry(Action.TERMINATE if value == 5 else Action.DISARM, _Clear.NEVER, cause,
                      takeover=_Takeover.NEVER)
    action = {1: Action.HOLD, 2: Action.RTL, 3: Action.LAND}.get(value)
    if action is None:
        return None
    return _Entry(action, _Clear.ON_MODE_CHANGE_OR_DISARM, cause)


def _geofence_option(value: int) -> _Entry:
    if value == 1:
        return _Entry(Action.WARN)
    if value == 2:
        return _Entry(Action.HOLD, _Clear.ON_MODE_CHANGE_OR_DISARM, takeover=_Takeover.MODE_SWITCH_ONLY)
    if value == 4:
        return _Entry(Action.TERMINATE, _Clear.NEVER, takeover=_Takeover.NEVER)
    return _Entry(Action.RTL if value == 3 else Action.LAND, _Clear.ON_MODE_CHANGE_OR_DISARM)


def _battery_option(value: int, level: BatteryWarning) -> _Entry:
    cause = (Cause.BATTERY_LOW, Cause.BATTERY_CRITICAL, Cause.BATTERY_EMERGENCY)[level - 1]
    action = Action.WARN
    if level is BatteryWarning.CRITICAL and value in (1, 3):
        action = Action.RTL
    elif level is BatteryWarning.CRITICAL and value == 2:
        action = Action.LAND
    elif level is BatteryWarning.EMERGENCY and value != 0:
        action = Action.RTL if value == 1 else Action.LAND
    return _Entry(action, cause=cause)


_BATTERY_WARN_TEXTS = {
    Cause.BATTERY_LOW: (Severity.WARNING, "Low battery level, return advised"),
    Cause.BATTERY_CRITICAL: (Severity.CRITICAL, "Critical battery level, land now"),
    Cause.BATTERY_EMERGENCY: (Severity.CRITICAL, "Emergency battery level, land immediately"),
}


class Failsafe:
    """PX4's failsafe state machine; `update` once per commander cycle, `pop_texts` after it."""

    def __init__(self, params: dict[str, float]):
        self._entries: dict[str, _Entry] = {}
        self._failing: dict[str, bool] = {}
        self._selected = Action.NONE
        self._takeover_active = False
        self._last_armed = False
        self._last_us: int | None = None
        self._delay_us = 0
        self._pending_cause: Cause | None = None
        self._battery_at_arming = BatteryWarning.NONE
        self._geofence_breached = False
        self._manual_lost_at_arming = False
        self._texts: list[StatusText] = []
        self.set_params(params)
        self._start_delay_us = self._fail_delay_us

    def set_params(self, v: dict[str, float]) -> None:
        self._dll_action = int(v["NAV_DLL_ACT"])
        self._rcl_action = int(v["NAV_RCL_ACT"])
        self._battery_action = int(v["COM_LOW_BAT_ACT"])
        self._thresholds = (v["BAT_LOW_THR"], v["BAT_CRIT_THR"], v["BAT_EMERGEN_THR"])
        self._fail_delay_us = int(round(v["COM_FAIL_ACT_T"] * 1e6))
        self._start_delay_us = self._fail_delay_us
        self._geofence_action = int(v["GF_ACTION"])
        self._max_altitude_m = v["GF_MAX_VER_DIST"]
        self._offboard_loss_action = _OFFBOARD_LOSS_ACTIONS.get(int(v["COM_OBL_RC_ACT"]), Action.RTL)

    @property
    def action(self) -> Action:
        """The action selected by the last update."""
        return self._selected

    @property
    def active(self) -> bool:
        """A failsafe flies the vehicle (more than a warning): PX4's vehicle_status.failsafe."""
        return self._selected > Action.WARN

    def pop_texts(self) -> list[StatusText]:
        texts, self._texts = self._texts, []
        return texts

    # ------------------------------------------------------------------ the cycle
    def update(self, now_us: int, c: Conditions, user_mode_updated: bool) -> Action:
        """The action to fly now. `user_mode_updated`: the user selected a mode since the last update."""
        dt_us = 0 if self._last_us is None else max(0, now_us - self._last_us)
        if c.armed != self._last_armed:
            self._remove_cleared(_Clear.ON_MODE_CHANGE_OR_DISARM)
            self._takeover_active = False
            if c.armed:
                self._battery_at_arming = battery_warning(c.battery_remaining, *self._thresholds)
        if user_mode_updated or self._takeover_active:
            self._remove_cleared(_Clear.ON_MODE_CHANGE_OR_DISARM)
        self._delay_us = max(0, self._delay_us - dt_us)
        self._check_conditions(c)
        for key, entry in list(self._entries.items()):  # a check not made this cycle counts as cleared
            if not entry.seen:
                self._condition_cleared(key)
            entry.seen = False
        if self._selected > Action.HOLD or not c.position_ok or self._takeover_active:
            self._delay_us = 0
        action, delayed, cause, takeover = self._select(c, user_mode_updated)
        self._update_start_delay(dt_us, delayed is not Action.NONE)
        if action > self._selected:
            self._notify(action, delayed, cause)
        elif self._pending_cause is not None:
            self._notify(Action.WARN, Action.NONE, self._pending_cause)
        self._pending_cause = None
        self._takeover_active = takeover
        self._selected = action
        self._last_us = now_us
        self._last_armed = c.armed
        return action

    def _check_conditions(self, c: Conditions) -> None:
        dll = _link_loss_option(self._dll_action, Cause.GCS_LOSS)
        if dll is not None and c.armed and not c.mode.landing:
            self._check("gcs", c.gcs_lost, dll)
        # sticks missing when arming stay optional until they are back (PX4's updateArmingState)
        if not c.armed or not self._last_armed:
            self._manual_lost_at_arming = c.manual_lost
        if not c.manual_lost:
            self._manual_lost_at_arming = False
        rcl = _link_loss_option(self._rcl_action, Cause.MANUAL_CONTROL_LOSS)
        if rcl is not None and c.armed and not c.manual_loss_excepted and not self._manual_lost_at_arming:
            self._check("manual", c.manual_lost, rcl)
        too_high = (self._geofence_action != 0 and self._max_altitude_m > 0.0 and c.home_ok
                    and c.altitude_above_home_m >= self._max_altitude_m)
        if too_high and not self._geofence_breached and c.armed:
            self._texts.append(StatusText(Severity.CRITICAL, GEOFENCE_ALTITUDE_TEXT))
        self._geofence_breached = too_high and c.armed
        breached = too_high or c.geofence_breached
        if self._geofence_action != 0:
            self._check("geofence", breached, _geofence_option(self._geofence_action))
        level = battery_warning(c.battery_remaining, *self._thresholds)
        if level is not BatteryWarning.NONE:
            value = self._battery_action if level > self._battery_at_arming else 0
            self._check(f"battery{int(level)}", True, _battery_option(value, level))
        fallback = self._mode_fallback(c, c.mode)
        self._check("mode", fallback is not Action.NONE, _Entry(fallback, takeover=_Takeover.ALWAYS))

    def _check(self, key: str, failing: bool, option: _Entry) -> None:
        """PX4's checkFailsafe: add the action when its condition fails, flag it when it clears."""
        was_failing = self._failing.get(key, False)
        self._failing[key] = failing
        entry = self._entries.get(key)
        if failing:
            if entry is not None:
                entry.failing, entry.seen, entry.action = True, True, option.action
                return
            if option.takeover is _Takeover.AUTO:
                if self._fail_delay_us > 0:
                    if option.action is not Action.WARN and self._delay_us == 0:
                        self._delay_us = self._start_delay_us
                    option.takeover = _Takeover.ALWAYS
                else:
                    option.takeover = _Takeover.MODE_SWITCH_ONLY
            self._entries[key] = option
            if option.action is not Action.NONE:
                self._pending_cause = option.cause
            if option.action >= Action.HOLD:
                self._takeover_active = False
        elif was_failing and entry is not None:
            self._condition_cleared(key)

    def _condition_cleared(self, key: str) -> None:
        entry = self._entries[key]
        if entry.clear is _Clear.WHEN_CONDITION_CLEARS:
            del self._entries[key]
        else:
            entry.failing = False

    def _remove_cleared(self, clear: _Clear) -> None:
        for key, entry in list(self._entries.items()):
            if not entry.failing and entry.clear is clear:
                del self._entries[key]

    @staticmethod
    def _can_run(c: Conditions, action: Action) -> bool:
        if action in FALLBACKS:
            return c.manual_ok and (c.position_ok or action is not Action.FALLBACK_POSCTL)
        if action is Action.HOLD:
            return c.position_ok
        if action is Action.RTL:
            return c.position_ok and c.home_ok
        return True

    def _mode_fallback(self, c: Conditions, mode: ModeNeeds) -> Action:
        """PX4: a mode that cannot run (its estimate or home missing) is replaced by Return, and
        Offboard without its stream by COM_OBL_RC_ACT's action."""
        if not c.armed:
            return Action.NONE
        if mode.offboard_signal and not c.offboard_ok:
            return self._offboard_loss_action
        if (mode.position and not c.position_ok) or (mode.home and not c.home_ok):
            return Action.RTL
        return Action.NONE

    def _select(self, c: Conditions, user_mode_updated: bool):
        """(action, delayed action, cause, takeover) from the active entries (PX4's getSelectedAction)."""
        if self._selected is Action.TERMINATE:
            return Action.TERMINATE, Action.NONE, Cause.GENERIC, False
        if not c.armed:
            return Action.NONE, Action.NONE, Cause.GENERIC, False
        action, delayed, cause, allowed = Action.NONE, Action.NONE, Cause.GENERIC, _Takeover.ALWAYS
        for entry in self._entries.values():
            if entry.action is Action.NONE:
                continue
            allowed = max(allowed, entry.takeover)
            if entry.action > action:
                action, cause = entry.action, entry.cause
        if (self._delay_us > 0 and not self._takeover_active and allowed <= _Takeover.MODE_SWITCH_ONLY
                and action in (Action.RTL, Action.LAND)):
            delayed, action, allowed = action, Action.HOLD, _Takeover.MODE_SWITCH_ONLY
        takeover = False
        wants = user_mode_updated and self._selected > Action.WARN
        if (action in (Action.HOLD, Action.RTL, Action.LAND) and allowed <= _Takeover.MODE_SWITCH_ONLY
                and (self._takeover_active or wants)):
            action, delayed, takeover = Action.WARN, Action.NONE, True
            action = max(action, self._mode_fallback(c, c.mode))
        if action in FALLBACKS and not self._can_run(c, action):
            action, cause = Action.RTL, Cause.GENERIC
        if action is Action.HOLD and not self._can_run(c, Action.HOLD):
            action, cause = Action.RTL, Cause.GENERIC
        if action is Action.RTL and not self._can_run(c, Action.RTL):
            action, cause = Action.LAND, Cause.GENERIC
        if c.mode.landing and Action.RTL in (action, delayed):
            action, delayed = Action.WARN, Action.NONE
        if c.mode.returning and Action.RTL in (action, delayed):
            action, delayed = Action.WARN, Action.NONE
        return action, delayed, cause, takeover

    def _update_start_delay(self, dt_us: int, delaying: bool) -> None:
        """PX4: the hold shortens while it is used and recovers four times slower, so a condition
        that toggles still gets its action in the end."""
        if delaying:
            self._start_delay_us = max(0, self._start_delay_us - dt_us)
        else:
            self._start_delay_us = min(self._fail_delay_us, self._start_delay_us + dt_us // 4)

    # ------------------------------------------------------------------ the texts
    def _notify(self, action: Action, delayed: Action, cause: Cause) -> None:
        delay_s = (self._delay_us + 500_000) // 1_000_000
        texts = self._texts
        if action is Action.HOLD and delayed is not Action.NONE:
            lead = "Failsafe activated" if cause is Cause.GENERIC else cause.value
            texts.append(StatusText(Severity.CRITICAL,
                                    f"{lead}: switching to {ACTION_NAMES[delayed]} in {delay_s} seconds"))
            texts.append(StatusText(Severity.CRITICAL, f"Failsafe activated: entering Hold for {delay_s} seconds"))
            return
        if action is Action.WARN:
            if cause in _BATTERY_WARN_TEXTS:
                texts.append(StatusText(*_BATTERY_WARN_TEXTS[cause]))
            elif cause is not Cause.GENERIC:
                texts.append(StatusText(Severity.WARNING, f"Failsafe warning: {cause.value}"))
            return
        lead = "Failsafe activated" if cause is Cause.GENERIC else cause.value
        texts.append(StatusText(Severity.CRITICAL, f"{lead}: switching to {ACTION_NAMES[action]}"))
        texts.append(StatusText(Severity.CRITICAL, "Failsafe activated"))
