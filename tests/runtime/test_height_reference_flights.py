"""EKF2_HGT_REF in real lockstep flights: what PX4's failsafe tests (MAVSDK, test_multicopter_failsafe)
ask of the height reference, with the failures injected as MAV_CMD_INJECT_FAILURE injects them.

With the GPS as reference a stuck or lost baro must not matter: the vehicle flies its climbs and
descents on the GPS altitude and lands. With the baro as reference a lost GPS lands it (no
position: PX4's Land fallback), on the baro's height.
"""

from __future__ import annotations

import math

import pytest

from firmware_sim.sim.fault_injection import Outcome, Unit
from firmware_sim.sim.sensors import Injected
from slidequad_fc.modes import NavState

from tests.runtime.failsafe_flight import Flight

NAN = math.nan


def _true_altitude_m(flight: Flight) -> float:
    """Of the vehicle over home (the truth, not the estimate)."""
    return -flight.firmware.latest_truth.state.position_ned_m[2] + flight.commander.home_ned_m[2]


def _landed_and_disarmed(flight: Flight) -> bool:
    """Disarmed within 40 s, with the commander's events of it told."""
    return flight.run_until_disarmed(40.0) and flight.ended_landed_and_disarmed()


def _climb_and_descend(flight: Flight) -> list[float]:
    """Reposition 4 m up, then 3 m down; the true altitudes over home reached after each."""
    reached = []
    home_down_m = flight.commander.home_ned_m[2]
    start_m = _true_altitude_m(flight)
    for above_home_m in (start_m + 4.0, start_m + 1.0):
        assert flight.commander.reposition(flight.sitl.now_us(), (NAN, NAN, home_down_m - above_home_m)).accepted
        flight.sitl.run_for(12.0)
        reached.append(_true_altitude_m(flight) - above_home_m)
    return reached


@pytest.mark.parametrize("reference", [1, 0], ids=["gps_height", "baro_height"])
@pytest.mark.parametrize("failure", [Injected.STUCK, Injected.OFF], ids=["stuck", "off"])
def test_a_failed_baro_does_not_disturb_climbs_descents_or_the_landing(reference, failure):
    # GIVEN EKF2_HGT_REF 1 (GPS) or 0 (baro), holding after the takeoff; the baro as it reads, not
    # calibrated onto the GNSS altitude after boot (SENS_BAR_AUTOCAL 0), which would start it, and
    # the height, with the 2 s mean of the GNSS error (0.14 m with this seed) on top of the errors
    # measured here
    with Flight(EKF2_HGT_REF=reference, SENS_BAR_AUTOCAL=0) as flight:
        flight.take_off()
        # WHEN the baro sticks (or goes off), injected
        assert flight.firmware.inject_failure(Unit.BARO, failure, 0) is Outcome.ACCEPTED
        # THEN it climbs 4 m and descends 3 m to within 0.3 m of the targets, on the GPS altitude:
        # the GPS is or becomes the height reference (PX4's fallback from a stopped or rejected baro)
        assert all(abs(error) < 0.3 for error in _climb_and_descend(flight))
        assert flight.firmware.estimator.height_reference == "gps_vertical"
        # AND lands and disarms
        assert flight.commander.land(flight.sitl.now_us()).accepted
        assert _landed_and_disarmed(flight)


def test_with_baro_height_a_lost_gps_lands_on_the_baro():
    # GIVEN EKF2_HGT_REF 0 (baro), holding after the takeoff
    with Flight(EKF2_HGT_REF=0) as flight:
        flight.take_off()
        flight.events.clear()
        # WHEN the GPS goes off, injected
        assert flight.firmware.inject_failure(Unit.GPS, Injected.OFF, 0) is Outcome.ACCEPTED
        # THEN without a position it lands (PX4's fallback from Hold), descending on the baro
        assert flight.run_until(lambda: flight.commander.nav_state is NavState.LAND, 5.0)
        assert flight.texts()[:1] == ["Failsafe activated: switching to Land"]
        assert flight.firmware.estimator.height_reference == "baro"
        # AND ends on the ground, disarmed
        assert _landed_and_disarmed(flight)


def test_a_parameter_set_in_flight_reaches_the_estimator():
    # GIVEN PX4's default EKF2_HGT_REF 1 in flight
    with Flight() as flight:
        flight.take_off()
        assert flight.firmware.estimator.height_reference == "gps_vertical"
        # WHEN EKF2_HGT_REF is set to 0 (a PARAM_SET, MAVSDK's set_param_int)
        flight.firmware.store.set("EKF2_HGT_REF", 0)
        flight.sitl.run_for(0.1)
        # THEN the estimator takes it at the commander's next cycle
        assert flight.firmware.estimator.height_reference == "baro"
