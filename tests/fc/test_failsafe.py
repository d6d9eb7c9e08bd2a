"""The failsafe state machine alone, on hand-made conditions, against PX4's rules worked out by hand."""

from __future__ import annotations

import math

from slidequad_fc import failsafe
from slidequad_fc.failsafe import (Action, BatteryWarning, Conditions, Failsafe, ModeNeeds, PositionCheck,
                                   battery_warning)
from slidequad_fc.params import ParamStore

CYCLE_US = 40_000  # the commander's 25 Hz
HOLDING = ModeNeeds(position=True, home=False)
LANDING = ModeNeeds(position=False, home=False, landing=True)
RETURNING = ModeNeeds(position=True, home=True, returning=True)


def make(**overrides) -> Failsafe:
    store = ParamStore(failsafe.PARAMS)
    for name, value in overrides.items():
        store.set(name, value)
    return Failsafe(store.values())


class Clock:
    def __init__(self):
        self.now_us = 0

    def run(self, fs: Failsafe, seconds: float, user_mode_updated: bool = False, **conditions) -> Action:
        """Update every cycle for `seconds` (at least once); the user's mode change on the first."""
        c = Conditions(**{"armed": True, "mode": HOLDING, **conditions})
        action = fs.update(self.now_us, c, user_mode_updated)
        for _ in range(round(seconds * 1e6 / CYCLE_US) - 1):
            self.now_us += CYCLE_US
            action = fs.update(self.now_us, c, False)
        self.now_us += CYCLE_US
        return action


def texts(fs: Failsafe) -> list[str]:
    return [t.text for t in fs.pop_texts()]


def test_battery_levels_are_pxs_thresholds():
    assert [battery_warning(r, 0.15, 0.07, 0.05) for r in (1.0, 0.15, 0.149, 0.07, 0.069, 0.05, 0.049, math.nan)] == [
        BatteryWarning.NONE, BatteryWarning.NONE, BatteryWarning.LOW, BatteryWarning.LOW, BatteryWarning.CRITICAL,
        BatteryWarning.CRITICAL, BatteryWarning.EMERGENCY, BatteryWarning.NONE]


def test_a_good_position_turns_bad_only_past_two_and_a_half_times_the_threshold():
    check = PositionCheck()
    assert not check.update(True, 6.0, 5.0)      # never good: judged against 5 m
    assert check.update(True, 4.9, 5.0)
    assert check.update(True, 12.4, 5.0)          # good: judged against 12.5 m
    assert not check.update(True, 12.5, 5.0)
    assert not check.update(True, 6.0, 5.0)       # bad again: back to 5 m
    assert not check.update(False, 1.0, 5.0)      # an invalid estimate is bad whatever its error
    assert check.update(True, 100.0, -1.0)        # -1: the error check is off
    assert check.update(True, math.nan, 5.0)      # no accuracy reported: validity says


def test_a_lost_link_holds_for_com_fail_act_t_then_returns():
    fs, clock = make(NAV_DLL_ACT=2), Clock()
    assert clock.run(fs, 1.0) is Action.NONE
    # the first cycle of the loss: Hold, with the delay said in whole seconds
    assert clock.run(fs, 0.04, gcs_lost=True) is Action.HOLD
    assert texts(fs) == ["GCS connection loss: switching to Return in 5 seconds",
                         "Failsafe activated: entering Hold for 5 seconds"]
    # 5 s of hold (125 cycles, the one that began it included), then Return
    assert clock.run(fs, 4.96, gcs_lost=True) is Action.HOLD
    assert clock.run(fs, 0.04, gcs_lost=True) is Action.RTL
    assert texts(fs) == ["GCS connection loss: switching to Return", "Failsafe activated"]
    assert fs.active


def test_a_regained_link_keeps_the_action_until_the_user_changes_mode():
    fs, clock = make(NAV_DLL_ACT=3, COM_FAIL_ACT_T=0), Clock()
    assert clock.run(fs, 0.04, gcs_lost=True) is Action.LAND
    assert texts(fs) == ["GCS connection loss: switching to Land", "Failsafe activated"]
    assert clock.run(fs, 2.0, gcs_lost=False) is Action.LAND      # PX4 does not go back by itself
    assert clock.run(fs, 0.04, user_mode_updated=True) is Action.NONE  # the user's mode ends it
    assert not fs.active


def test_the_link_is_not_judged_disabled_disarmed_or_landing():
    for fs, conditions in ((make(), {}), (make(NAV_DLL_ACT=2), {"armed": False}),
                           (make(NAV_DLL_ACT=2), {"mode": LANDING})):
        assert Clock().run(fs, 10.0, gcs_lost=True, **conditions) is Action.NONE
        assert texts(fs) == []


def test_the_user_takes_over_a_failsafe_and_a_new_condition_triggers_again():
    fs, clock = make(NAV_DLL_ACT=2, COM_LOW_BAT_ACT=2), Clock()
    clock.run(fs, 0.04, gcs_lost=True, battery_remaining=0.5)
    assert clock.run(fs, 0.04, user_mode_updated=True, gcs_lost=True, battery_remaining=0.5) is Action.WARN
    # the link stays lost: the takeover holds
    assert clock.run(fs, 10.0, gcs_lost=True, battery_remaining=0.5) is Action.WARN
    texts(fs)
    # the battery turns critical: a new action, which ends the takeover (Land after the hold)
    assert clock.run(fs, 0.04, gcs_lost=True, battery_remaining=0.06) is Action.HOLD
    assert texts(fs) == ["critical battery level: switching to Land in 5 seconds",
                         "Failsafe activated: entering Hold for 5 seconds"]
    assert clock.run(fs, 5.0, gcs_lost=True, battery_remaining=0.06) is Action.LAND


def test_battery_return_at_critical_land_at_emergency():
    fs, clock = make(COM_LOW_BAT_ACT=3, COM_FAIL_ACT_T=0), Clock()
    assert clock.run(fs, 0.04, battery_remaining=0.10) is Action.WARN
    assert texts(fs) == ["Low battery level, return advised"]
    assert clock.run(fs, 0.04, battery_remaining=0.06) is Action.RTL
    assert texts(fs) == ["critical battery level: switching to Return", "Failsafe activated"]
    assert clock.run(fs, 0.04, battery_remaining=0.04, mode=RETURNING) is Action.LAND
    assert texts(fs) == ["emergency battery level: switching to Land", "Failsafe activated"]


def test_battery_warnings_only_by_default_and_already_in_return_no_new_return():
    fs, clock = make(), Clock()
    for remaining, text in ((0.10, "Low battery level, return advised"), (0.06, "Critical battery level, land now"),
                            (0.04, "Emergency battery level, land immediately")):
        assert clock.run(fs, 0.04, battery_remaining=remaining) is Action.WARN
        assert texts(fs) == [text]
    fs = make(COM_LOW_BAT_ACT=1, COM_FAIL_ACT_T=0)
    assert Clock().run(fs, 0.04, battery_remaining=0.06, mode=RETURNING) is Action.WARN


def test_a_level_reached_before_arming_only_warns():
    fs, clock = make(COM_LOW_BAT_ACT=2, COM_FAIL_ACT_T=0), Clock()
    clock.run(fs, 0.04, armed=False, battery_remaining=0.06)
    assert clock.run(fs, 1.0, battery_remaining=0.06) is Action.WARN      # critical at arming: a warning
    assert clock.run(fs, 0.04, battery_remaining=0.04) is Action.LAND     # worse than at arming: acts


def test_the_altitude_limit_and_its_actions():
    breach = {"altitude_above_home_m": 10.0}
    assert Clock().run(make(), 1.0, **breach) is Action.NONE                         # GF_MAX_VER_DIST 0: off
    assert Clock().run(make(GF_MAX_VER_DIST=9, GF_ACTION=0), 1.0, **breach) is Action.NONE
    assert Clock().run(make(GF_MAX_VER_DIST=9, GF_ACTION=1), 1.0, **breach) is Action.WARN
    assert Clock().run(make(GF_MAX_VER_DIST=10), 0.04, **breach) is Action.HOLD    # default: Hold
    assert Clock().run(make(GF_MAX_VER_DIST=10.1), 1.0, **breach) is Action.NONE
    assert Clock().run(make(GF_MAX_VER_DIST=9), 1.0, home_ok=False, **breach) is Action.NONE  # no home, no limit
    fs, clock = make(GF_MAX_VER_DIST=9, GF_ACTION=4), Clock()
    assert clock.run(fs, 0.04, **breach) is Action.TERMINATE
    assert texts(fs)[0] == "Geofence: exceeding maximum altitude above Home"
    assert clock.run(fs, 1.0, user_mode_updated=True) is Action.TERMINATE          # never clears


def test_the_geofence_hold_lets_the_user_switch_mode():
    fs, clock = make(GF_MAX_VER_DIST=9), Clock()
    assert clock.run(fs, 1.0, altitude_above_home_m=10.0) is Action.HOLD
    assert clock.run(fs, 0.04, user_mode_updated=True, altitude_above_home_m=10.0) is Action.WARN


def test_no_position_in_a_position_mode_lands_at_once_and_clears_with_the_estimate():
    fs, clock = make(), Clock()
    assert clock.run(fs, 0.04, position_ok=False) is Action.LAND   # Hold, then Return, cannot run
    assert texts(fs) == ["Failsafe activated: switching to Land", "Failsafe activated"]
    assert clock.run(fs, 0.04, position_ok=False, mode=LANDING) is Action.NONE
    assert clock.run(fs, 0.04, position_ok=True, mode=HOLDING) is Action.NONE
    # a mode that needs home without one returns... where Return cannot run either: lands
    assert Clock().run(make(), 0.04, home_ok=False, mode=RETURNING) is Action.LAND
    # disarmed, nothing
    assert Clock().run(make(), 1.0, armed=False, position_ok=False) is Action.NONE
