"""The barometer's offset to the GNSS altitude, measured after boot: PX4's GNSS-baro calibration
(SENS_BAR_AUTOCAL, done by its sensors module, vehicle_air_data).

Why: a barometer gives pressure altitude, the standard atmosphere's altitude of the pressure it
reads, and that is not the altitude above mean sea level a GNSS receiver gives: the day's sea-level
pressure is seldom the standard 1013.25 hPa (1 hPa is about 8 m), and the sensor has an offset of
its own. PX4 measures the difference while the vehicle stands after boot and keeps it as the baro's
pressure offset, CAL_BARO0_OFF (Pa; the corrected pressure is the raw one less the offset), which
it saves, so that the baro altitude starts out as the GNSS altitude.

How, as PX4 documents it ("collects altitude differences over a 2-second filtered window, and
verifies stability within 4m tolerance"): with SENS_BAR_AUTOCAL 1, each GNSS fix good enough (a 3D
fix whose vertical accuracy epv is at most GNSS_MAX_EPV_M) gives the difference GNSS altitude -
baro altitude (of the corrected reading at hand). The differences are averaged over a window; one
more than STABLE_M from the window's mean starts a new window. Once a window spans WINDOW_S, the
offset moves by the pressure that puts the baro altitude on itself plus the mean difference, and
the calibration is done until the next boot. The mean of 2 s of fixes still carries part of the
GNSS altitude's error into the baro (PX4's documented caveat; about 0.1 m with the simulated
receiver's 0.5 m of white noise at 10 Hz). SENS_BAR_AUTOCAL 0 stops a calibration under way (the test of PX4's that
compares two parameter downloads sets it so that CAL_BARO0_OFF cannot change between them); set to
1 later it starts one, if none was done. A saved offset applies from boot on, and the calibration
corrects it further. PX4 finds the offset by bisection, to 0.1 m, within +-OFFSET_LIMIT_PA; here
the standard atmosphere is inverted exactly, and the offset kept within the same bounds.

The default here is 0, not PX4's 1: the simulated barometer reads the standard atmosphere at the
true altitude (its SIM_BARO_* faults aside), so at boot there is no offset for the calibration to
find, and it would only copy the GNSS altitude's 2 s mean error into the baro: 0.0-0.28 m over seeds
1-6, which moved the paper's figure eight flown on the estimator from 0.09 to 0.16 m off its
reference. Set it to 1 for PX4's behaviour, e.g. with a baro offset at boot (SIM_BARO_GLITCH).

Not modelled: PX4's relative calibration of further barometers against the first (this board has
one), and the tracking of newer PX4 versions that recalibrates a landed, disarmed vehicle whose
baro drifts from the GNSS altitude.
"""

from __future__ import annotations

from slidequad_fc.atmosphere import altitude_from_pressure_m, pressure_from_altitude_pa
from slidequad_fc.messages import SensorBaro, SensorGps
from slidequad_fc.params import ParamDef, ParamKind

GNSS_FIX_3D = 3
GNSS_MAX_EPV_M = 8.0   # PX4: the fix's vertical accuracy the calibration needs
WINDOW_S = 2.0         # PX4: the differences are collected over 2 s
STABLE_M = 4.0         # PX4: within 4 m of the filtered difference
OFFSET_LIMIT_PA = 10_000.0  # PX4's bisection searches the offset within +-10 kPa

PARAMS = (
    ParamDef("SENS_BAR_AUTOCAL", 0, 0, 1, "bool",
             "Barometer auto calibration: 1 sets CAL_BARO0_OFF from the GNSS altitude once after boot "
             "(PX4's default; 0 here, module notes), 0 leaves the offset alone", kind=ParamKind.INT32),
    ParamDef("CAL_BARO0_OFF", 0.0, -OFFSET_LIMIT_PA, OFFSET_LIMIT_PA, "Pa",
             "Baro 0 offset: subtracted from the pressure read; set by the GNSS auto calibration"),
)


class BaroCalibration:
    """The baro's pressure offset (`offset_pa`) and the GNSS calibration that sets it (module notes)."""

    def __init__(self, values: dict[str, float]):
        self.done = False  # a calibration has completed since boot
        self._start_us: int | None = None  # when the current window began (None: none)
        self._sum_m = 0.0  # the window's differences GNSS altitude - baro altitude, summed
        self._count = 0
        self.set_params(values)

    def set_params(self, values: dict[str, float]) -> None:
        self.enabled = values["SENS_BAR_AUTOCAL"] >= 0.5
        self.offset_pa = values["CAL_BARO0_OFF"]

    def corrected(self, raw: SensorBaro) -> SensorBaro:
        """The reading less the offset: what the estimator and the telemetry use."""
        return SensorBaro(raw.timestamp_us, raw.pressure_pa - self.offset_pa, raw.temperature_degc)

    def update(self, baro: SensorBaro, gps: SensorGps, armed: bool) -> float | None:
        """One GNSS fix with the corrected baro reading at hand; the new offset [Pa] when this
        completes the calibration (it then applies from the next `corrected`), else None. Only a
        disarmed vehicle calibrates: the home altitude is taken at arming, and a baro that moved
        in flight would move the vehicle against its mission's altitudes; arming ends a window
        under way, and the calibration starts again once disarmed, if none completed."""
        if self.done:
            return None
        if armed or not (self.enabled and gps.fix_type >= GNSS_FIX_3D and gps.epv_m <= GNSS_MAX_EPV_M):
            self._start_us = None
            return None
        baro_alt_m = altitude_from_pressure_m(baro.pressure_pa)
        difference_m = gps.alt_amsl_m - baro_alt_m
        t_us = gps.timestamp_us
        if self._start_us is None or abs(difference_m - self._sum_m / self._count) > STABLE_M:
            self._start_us, self._sum_m, self._count = t_us, difference_m, 1
            return None
        self._sum_m += difference_m
        self._count += 1
        if t_us - self._start_us < WINDOW_S * 1e6:
            return None
        shift_pa = baro.pressure_pa - pressure_from_altitude_pa(baro_alt_m + self._sum_m / self._count)
        self.offset_pa = min(max(self.offset_pa + shift_pa, -OFFSET_LIMIT_PA), OFFSET_LIMIT_PA)
        self.done = True
        return self.offset_pa
