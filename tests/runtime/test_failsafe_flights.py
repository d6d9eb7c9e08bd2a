"""Failsafes in real lockstep flights: each fault is made with the SIM_ parameters (or the PX4 limit
itself), the vehicle takes the action PX4 would, with PX4's texts, and ends landed and disarmed.

No link: the commander's events are what the link would turn into STATUSTEXT, and the HEARTBEAT
builder is called directly for the system status. The data-link failsafe, which needs a ground
station, is in tests/mavlink/test_failsafe_data_link.py.
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink

from slidequad_fc.modes import NavState
from tests.runtime.failsafe_flight import FAST_RETURN, Flight



def altitude_m(flight: Flight) -> float:
    return -flight.firmware.bus.latest("vehicle_state").position_ned_m[2]


def test_a_critical_battery_returns_and_lands_and_an_emergency_one_would_land():
    # GIVEN a 100 mAh pack (about a minute of hover) with PX4's battery levels raised to fit it, and
    # COM_LOW_BAT_ACT 3: return at critical, land at emergency; no hold first
    params = dict(SIM_BAT_CAP_MAH=100.0, BAT_LOW_THR=0.5, BAT_CRIT_THR=0.25, BAT_EMERGEN_THR=0.1,
                  COM_LOW_BAT_ACT=3, COM_FAIL_ACT_T=0.0, **FAST_RETURN)
    with Flight(**params) as flight:
        flight.take_off()
        # WHEN it hovers until the pack is critical
        assert flight.run_until(lambda: flight.commander.nav_state is not NavState.HOLD, 80.0)
        remaining = flight.firmware.bus.latest("battery").remaining_fraction
        # THEN it returns, at the critical level, having warned at the low one, in PX4's words
        assert flight.commander.nav_state is NavState.RTL and 0.2 < remaining < 0.25
        assert flight.texts()[-3:] == ["Low battery level, return advised",
                                       "critical battery level: switching to Return", "Failsafe activated"]
        assert flight.commander.failsafe_active
        # AND lands there and disarms
        assert flight.run_until_disarmed(40.0)
        assert flight.ended_landed_and_disarmed() and flight.critical_heartbeat
        assert abs(altitude_m(flight)) < 0.3
        # AND a disarmed vehicle is no longer in a failsafe (HEARTBEAT back to STANDBY)
        flight.sitl.run_for(0.2)
        assert flight.telemetry.heartbeat(flight.sitl.now_us()).system_status == mavlink.MAV_STATE_STANDBY


@pytest.mark.slow
def test_the_default_battery_action_only_warns():
    # GIVEN PX4's default COM_LOW_BAT_ACT 0 (warning) and the same small pack
    params = dict(SIM_BAT_CAP_MAH=100.0, BAT_LOW_THR=0.5, BAT_CRIT_THR=0.25, BAT_EMERGEN_THR=0.1)
    with Flight(**params) as flight:
        flight.take_off()
        # WHEN it hovers past the critical level
        assert flight.run_until(lambda: flight.firmware.bus.latest("battery").remaining_fraction < 0.22, 80.0)
        # THEN it says so and keeps holding: the user decides
        assert "Critical battery level, land now" in flight.texts()
        assert flight.modes == [NavState.HOLD] and not flight.commander.failsafe_active and not flight.critical_heartbeat


def test_a_lost_position_estimate_lands_at_once():
    # GIVEN a vehicle holding on GPS
    with Flight() as flight:
        flight.take_off()
        flight.events.clear()
        # WHEN the receiver loses its fix (SIM_GPS_FAIL, as PARAM_SET would set it)
        flight.firmware.store.set("SIM_GPS_FAIL", 1.0)
        assert flight.run_until(lambda: flight.commander.nav_state is not NavState.HOLD, 5.0)
        # THEN Hold cannot run without a position: it lands (PX4's mode fallback), with no hold first
        assert flight.commander.nav_state is NavState.LAND
        assert flight.texts()[:2] == ["Failsafe activated: switching to Land", "Failsafe activated"]
        # AND ends on the ground, disarmed
        assert flight.run_until_disarmed(30.0)
        assert flight.ended_landed_and_disarmed() and flight.critical_heartbeat


def test_the_altitude_limit_holds_first_then_lands():
    # GIVEN GF_MAX_VER_DIST 4 m with GF_ACTION 5 (Land) and PX4's 5 s hold before acting
    with Flight(GF_MAX_VER_DIST=4.0, GF_ACTION=5) as flight:
        flight.take_off()
        flight.events.clear()
        # WHEN a reposition takes it up to 6 m above home
        home_down_m = flight.commander.home_ned_m[2]
        assert flight.commander.reposition(flight.sitl.now_us(), (float("nan"), float("nan"), home_down_m - 6.0)).accepted
        assert flight.run_until(lambda: flight.commander.nav_state is NavState.LAND, 20.0)
        # THEN it was told at the breach, held, and lands
        assert flight.texts()[:3] == ["Geofence: exceeding maximum altitude above Home",
                                      "Failsafe activated: switching to Land in 5 seconds",
                                      "Failsafe activated: entering Hold for 5 seconds"]
        assert flight.texts()[3:5] == ["Failsafe activated: switching to Land", "Failsafe activated"]
        assert altitude_m(flight) > 4.0
        assert flight.run_until_disarmed(40.0)
        assert flight.ended_landed_and_disarmed()


def test_selecting_a_mode_takes_over_from_the_altitude_limits_hold():
    # GIVEN the default GF_ACTION (Hold) and a breach of the 4 m limit
    with Flight(GF_MAX_VER_DIST=4.0) as flight:
        flight.take_off()
        home_down_m = flight.commander.home_ned_m[2]
        assert flight.commander.reposition(flight.sitl.now_us(), (float("nan"), float("nan"), home_down_m - 6.0)).accepted
        assert flight.run_until(lambda: flight.commander.failsafe_active, 20.0)
        # WHEN the user selects Land
        assert flight.commander.land(flight.sitl.now_us()).accepted
        # THEN the failsafe lets go (no longer active) and the vehicle lands as asked
        assert flight.run_until_disarmed(40.0)
        assert flight.modes[-1] is NavState.HOLD and NavState.LAND in flight.modes
        assert flight.ended_landed_and_disarmed()
