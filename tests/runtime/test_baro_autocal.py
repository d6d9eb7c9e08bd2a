"""SENS_BAR_AUTOCAL on the whole vehicle (lockstep, in process): the baro task calibrates the baro
against the GNSS altitude after boot as PX4's sensors module does, the estimator and the telemetry
get the corrected baro, the offset is a parameter that persists; switched off, none of it happens.

The barometer reads 30 m high from boot (SIM_BARO_GLITCH set at boot: as a baro off by the day's
weather, or PX4's Gazebo baro that knows no world elevation).
"""

from __future__ import annotations

import pytest

from firmware_sim.runtime.pacing import LOCKSTEP
from firmware_sim.sitl import Sitl, SitlConfig
from slidequad_fc.atmosphere import altitude_from_pressure_m, pressure_from_altitude_pa

BARO_HIGH_M = 30.0


def _sitl(tmp_path=None, **params) -> Sitl:
    return Sitl(SitlConfig(timing=LOCKSTEP, seed=2, state_dir=tmp_path, params=params))


def _baro_error_m(sitl: Sitl) -> float:
    """The altitude of the baro on the bus (what the estimator fuses) less the true altitude."""
    firmware = sitl.firmware
    true_alt_m = firmware.origin.alt_m - firmware.latest_truth.state.position_ned_m[2]
    return altitude_from_pressure_m(firmware.bus.latest("sensor_baro").pressure_pa) - true_alt_m


def test_a_baro_reading_high_at_boot_is_calibrated_onto_the_gnss_altitude():
    sitl = _sitl(SIM_BARO_GLITCH=BARO_HIGH_M, SENS_BAR_AUTOCAL=1)
    try:
        firmware = sitl.firmware
        # GIVEN PX4's default SENS_BAR_AUTOCAL 1; before 2 s of fixes the baro is as it reads
        sitl.run_for(1.5)
        assert firmware.store.get("CAL_BARO0_OFF") == 0.0
        assert _baro_error_m(sitl) == pytest.approx(BARO_HIGH_M, abs=0.5)
        # WHEN the GNSS fixes have been stable for 2 s (the first arrives at 0.1 s)
        sitl.run_for(1.5)
        # THEN CAL_BARO0_OFF holds the pressure of those 30 m (within the GNSS's 2 s mean error),
        # and the baro the estimator fuses reads the true altitude
        home_m = firmware.origin.alt_m
        expected_pa = pressure_from_altitude_pa(home_m + BARO_HIGH_M) - pressure_from_altitude_pa(home_m)
        assert firmware.store.get("CAL_BARO0_OFF") == pytest.approx(expected_pa, abs=0.5 * 12.0)  # 12 Pa/m
        assert abs(_baro_error_m(sitl)) < 0.5
        # AND the estimator takes the baro as it is, with no bias learned against the GNSS height
        sitl.run_for(9.0)
        assert abs(firmware.estimator.height_bias_m("baro")) < 0.5
        assert not firmware.assess_health(sitl.now_us()).arming_failures
    finally:
        sitl.close()


def test_switched_off_the_baro_stays_off_and_the_estimator_carries_the_offset_as_a_bias():
    sitl = _sitl(SIM_BARO_GLITCH=BARO_HIGH_M, SENS_BAR_AUTOCAL=0)
    try:
        sitl.run_for(12.0)
        firmware = sitl.firmware
        assert firmware.store.get("CAL_BARO0_OFF") == 0.0
        assert _baro_error_m(sitl) == pytest.approx(BARO_HIGH_M, abs=0.5)
        # the estimator learned the 30 m as the baro's bias (down: the reading is high)
        assert firmware.estimator.height_bias_m("baro") == pytest.approx(-BARO_HIGH_M, abs=0.5)
    finally:
        sitl.close()


def test_the_offset_persists_and_the_next_boot_starts_from_it(tmp_path):
    sitl = _sitl(tmp_path, SIM_BARO_GLITCH=BARO_HIGH_M, SENS_BAR_AUTOCAL=1)
    try:
        sitl.run_for(3.0)
        saved_pa = sitl.store.get("CAL_BARO0_OFF")
        assert saved_pa < -300.0
    finally:
        sitl.close()
    # WHEN the vehicle boots again with its state THEN the offset is there and applies at once
    restarted = _sitl(tmp_path, SIM_BARO_GLITCH=BARO_HIGH_M, SENS_BAR_AUTOCAL=1)
    try:
        assert restarted.store.get("CAL_BARO0_OFF") == saved_pa
        restarted.run_for(0.5)
        assert abs(_baro_error_m(restarted)) < 0.5
        # AND this boot's calibration moves it by no more than the GNSS's error
        restarted.run_for(2.5)
        assert restarted.firmware.baro_calibration.done
        assert restarted.store.get("CAL_BARO0_OFF") == pytest.approx(saved_pa, abs=0.5 * 12.0)
    finally:
        restarted.close()


def test_a_healthy_baro_is_left_alone_by_default_and_moved_by_no_more_than_the_gnss_error_when_asked():
    default = _sitl()
    try:
        default.run_for(3.0)
        assert not default.firmware.baro_calibration.done and default.store.get("CAL_BARO0_OFF") == 0.0
    finally:
        default.close()
    sitl = _sitl(SENS_BAR_AUTOCAL=1)
    try:
        sitl.run_for(3.0)
        assert sitl.firmware.baro_calibration.done
        assert 0.0 < abs(sitl.store.get("CAL_BARO0_OFF")) < 0.5 * 12.0
        assert abs(_baro_error_m(sitl)) < 0.5
    finally:
        sitl.close()


@pytest.mark.parametrize("profile, announced", [("px4", True), ("ardupilot", False)])
def test_the_boot_calibration_is_announced_as_px4_announces_it_and_kept_quiet_as_ardupilot_keeps_its_own(
        monkeypatch, profile, announced):
    from tests.mavlink.lockstep_gcs import connected_gcs, of_type
    for gcs in connected_gcs(monkeypatch, profile, params={"SENS_BAR_AUTOCAL": 1}):
        # WHEN the vehicle stands on the ground past its 2 s of GNSS fixes
        heard = gcs.run(4.0)
        assert gcs.sitl.store.get("CAL_BARO0_OFF") != 0.0  # the calibration was made
        # THEN a PX4 vehicle announced its new CAL_BARO0_OFF (parameter manager), an ArduPilot one did not
        names = [m.param_id for m in of_type(heard, "PARAM_VALUE")]
        assert (names == ["CAL_BARO0_OFF"]) is announced and (names == []) is not announced
