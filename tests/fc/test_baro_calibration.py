"""The GNSS-baro calibration (SENS_BAR_AUTOCAL) against PX4's documented rules: differences
collected over 2 s of good fixes (3D, epv <= 8 m), stable within 4 m, then the baro's pressure
offset set so that its altitude is the GNSS altitude, once per boot; the offset bounded to +-10 kPa.

Fixes and readings are made by hand from the standard atmosphere, so the expected offsets are
analytic.
"""

from __future__ import annotations

import pytest

from slidequad_fc.atmosphere import altitude_from_pressure_m, pressure_from_altitude_pa
from slidequad_fc.baro_calibration import OFFSET_LIMIT_PA, BaroCalibration
from slidequad_fc.messages import SensorBaro, SensorGps

FIX_PERIOD_US = 100_000  # a 10 Hz receiver
ALT_M = 488.0            # the vehicle stands at 488 m above mean sea level


def fix(t_us: int, alt_m: float = ALT_M, fix_type: int = 3, epv_m: float = 0.5) -> SensorGps:
    return SensorGps(t_us, 47.0, 8.0, alt_m, (0.0, 0.0, 0.0), fix_type, 0.3, epv_m, 12, 0.05)


def raw_reading(t_us: int, alt_m: float) -> SensorBaro:
    """What a barometer reads whose pressure altitude is `alt_m`."""
    return SensorBaro(t_us, pressure_from_altitude_pa(alt_m), 15.0)


def calibration(enabled: int = 1, offset_pa: float = 0.0) -> BaroCalibration:
    return BaroCalibration({"SENS_BAR_AUTOCAL": enabled, "CAL_BARO0_OFF": offset_pa})


def feed(cal: BaroCalibration, start_us: int, seconds: float, baro_alt_m: float, **fix_fields):
    """Fixes at 10 Hz from `start_us` with a raw baro reading `baro_alt_m`; (time, offset) of the
    first call that completed the calibration, or None."""
    for k in range(round(seconds * 1e6 / FIX_PERIOD_US)):
        t_us = start_us + k * FIX_PERIOD_US
        offset = cal.update(cal.corrected(raw_reading(t_us, baro_alt_m)), fix(t_us, **fix_fields))
        if offset is not None:
            return t_us, offset
    return None


def corrected_alt_m(cal: BaroCalibration, baro_alt_m: float) -> float:
    return altitude_from_pressure_m(cal.corrected(raw_reading(0, baro_alt_m)).pressure_pa)


def test_a_baro_reading_high_is_set_on_the_gnss_altitude_after_2_s_of_fixes():
    # GIVEN a baro whose pressure altitude is 30 m above the GNSS altitude (weather, sensor offset)
    cal = calibration()
    # WHEN good fixes come in at 10 Hz
    done = feed(cal, 1_000_000, 5.0, ALT_M + 30.0)
    # THEN the calibration completes when its window spans 2 s, not before
    assert done is not None and done[0] == 1_000_000 + 2_000_000
    # AND its offset is the pressure of those 30 m, so the corrected baro reads the GNSS altitude
    assert done[1] == pytest.approx(pressure_from_altitude_pa(ALT_M + 30.0) - pressure_from_altitude_pa(ALT_M))
    assert cal.offset_pa == done[1] < 0.0  # lower altitude, higher pressure: the offset is subtracted
    assert corrected_alt_m(cal, ALT_M + 30.0) == pytest.approx(ALT_M, abs=1e-6)


def test_it_calibrates_once_per_boot():
    cal = calibration()
    assert feed(cal, 0, 3.0, ALT_M + 10.0) is not None
    offset = cal.offset_pa
    # WHEN the baro drifts later THEN the offset stays (PX4: one calibration a boot)
    assert feed(cal, 3_000_000, 5.0, ALT_M + 20.0) is None
    assert cal.offset_pa == offset and cal.done


def test_the_mean_of_the_window_is_taken_and_a_wobble_within_4_m_keeps_the_window():
    cal = calibration()
    # GIVEN GNSS altitudes alternating 1.5 m either side of the truth (3 m apart: within the 4 m tolerance)
    result = None
    for k in range(21):
        t_us = k * FIX_PERIOD_US
        result = cal.update(cal.corrected(raw_reading(t_us, ALT_M)), fix(t_us, ALT_M + (1.5 if k % 2 else -1.5)))
        if result is not None:
            break
    # THEN the window is not restarted: it completes after 2 s, on the mean of its 21 differences
    assert result is not None and k == 20
    mean_m = (10 * 1.5 - 11 * 1.5) / 21
    assert corrected_alt_m(cal, ALT_M) == pytest.approx(ALT_M + mean_m, abs=1e-6)


def test_a_jump_beyond_4_m_starts_the_window_again():
    cal = calibration()
    assert feed(cal, 0, 1.5, ALT_M) is None
    # WHEN the difference jumps by 5 m THEN 2 s must pass again from the jump, and the new one counts
    done = feed(cal, 1_500_000, 5.0, ALT_M + 5.0)
    assert done is not None and done[0] == 1_500_000 + 2_000_000
    assert corrected_alt_m(cal, ALT_M + 5.0) == pytest.approx(ALT_M, abs=1e-6)


@pytest.mark.parametrize("fix_fields", [{"epv_m": 8.5}, {"fix_type": 2}, {"fix_type": 1}],
                         ids=["epv-9m", "2d-fix", "no-fix"])
def test_fixes_not_good_enough_are_not_used(fix_fields):
    cal = calibration()
    assert feed(cal, 0, 5.0, ALT_M + 30.0, **fix_fields) is None
    assert cal.offset_pa == 0.0 and not cal.done
    # AND one in between restarts the window: 1.5 s of good fixes, a bad one, then 2 s again
    assert feed(cal, 5_000_000, 1.5, ALT_M + 30.0) is None
    assert feed(cal, 6_500_000, 0.1, ALT_M + 30.0, **fix_fields) is None
    done = feed(cal, 6_600_000, 3.0, ALT_M + 30.0)
    assert done is not None and done[0] == 6_600_000 + 2_000_000


def test_switched_off_it_never_calibrates_and_switched_on_later_it_does():
    # GIVEN SENS_BAR_AUTOCAL 0 (PX4's parameter-download test sets it so)
    cal = calibration(enabled=0)
    assert feed(cal, 0, 10.0, ALT_M + 30.0) is None
    assert cal.offset_pa == 0.0 and corrected_alt_m(cal, ALT_M + 30.0) == pytest.approx(ALT_M + 30.0)
    # WHEN it is switched on THEN a calibration runs, 2 s of fixes from then
    cal.set_params({"SENS_BAR_AUTOCAL": 1, "CAL_BARO0_OFF": 0.0})
    done = feed(cal, 10_000_000, 5.0, ALT_M + 30.0)
    assert done is not None and done[0] == 12_000_000


def test_switched_off_during_the_window_it_stops_there():
    cal = calibration()
    assert feed(cal, 0, 1.5, ALT_M + 30.0) is None
    cal.set_params({"SENS_BAR_AUTOCAL": 0, "CAL_BARO0_OFF": 0.0})
    assert feed(cal, 1_500_000, 5.0, ALT_M + 30.0) is None and cal.offset_pa == 0.0


def test_a_saved_offset_applies_from_boot_and_is_corrected_further():
    # GIVEN the offset a previous boot saved, for a baro then 30 m high; now it reads 32 m high
    saved_pa = pressure_from_altitude_pa(ALT_M + 30.0) - pressure_from_altitude_pa(ALT_M)
    cal = calibration(offset_pa=saved_pa)
    # THEN from boot on the corrected baro is 2 m high, not 32
    assert corrected_alt_m(cal, ALT_M + 32.0) == pytest.approx(ALT_M + 2.0, abs=0.01)
    # AND the calibration moves the offset the rest of the way
    assert feed(cal, 0, 3.0, ALT_M + 32.0) is not None
    assert corrected_alt_m(cal, ALT_M + 32.0) == pytest.approx(ALT_M, abs=1e-6)


def test_the_offset_stays_within_px4s_search_range():
    cal = calibration()
    assert feed(cal, 0, 3.0, ALT_M + 2000.0) is not None  # 2 km of error: about 21 kPa
    assert cal.offset_pa == -OFFSET_LIMIT_PA
