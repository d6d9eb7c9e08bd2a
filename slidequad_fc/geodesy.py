"""Geodetic <-> local NED conversions, in one place.

The local frame is a flat-earth NED frame at an origin (home): altitude is -down, and horizontal
positions use the WGS-84 meridian and prime-vertical radii at the origin (an equirectangular
projection with the exact local scale). This is how PX4 and ArduPilot SITL relate LOCAL_POSITION_NED
to GLOBAL_POSITION_INT. Compared with an exact ellipsoidal tangent plane (pymap3d, in the tests),
the difference is below 0.3 m within 1 km of the origin up to 70 deg latitude (0.1 m near the
equator). An exact library conversion costs
about 300 us per call in Python, too much for the GPS model, the telemetry and every command
position; this costs about 1 us.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

WGS84_A_M = 6_378_137.0
WGS84_E2 = 6.694_379_990_14e-3  # first eccentricity squared


@dataclass(frozen=True, slots=True)
class GeodeticPoint:
    lat_deg: float
    lon_deg: float
    alt_m: float  # above mean sea level

    @classmethod
    def parse(cls, text: str) -> "GeodeticPoint":
        """Read 'LAT,LON,ALT' (degrees, degrees, metres), with a clear error."""
        parts = text.split(",")
        try:
            lat, lon, alt = (float(p) for p in parts)
        except ValueError:
            raise ValueError(f"expected LAT,LON,ALT in degrees and metres, got {text!r}") from None
        if not (-90.0 < lat < 90.0 and -180.0 <= lon <= 180.0 and -500.0 <= alt <= 10_000.0):
            raise ValueError(f"{text!r} is outside lat (-90, 90), lon [-180, 180], alt [-500, 10000] m")
        return cls(lat, lon, alt)


class LocalProjection:
    """Converts between geodetic points and the flat-earth NED frame at `origin`."""

    def __init__(self, origin: GeodeticPoint):
        self.origin = origin
        lat0 = math.radians(origin.lat_deg)
        s2 = math.sin(lat0) ** 2
        w = math.sqrt(1.0 - WGS84_E2 * s2)
        self._m_per_deg_lat = math.radians(WGS84_A_M * (1.0 - WGS84_E2) / w ** 3)  # meridian radius
        self._m_per_rad_lon = WGS84_A_M / w                                         # prime vertical

    def _m_per_deg_lon(self, lat_deg: float) -> float:
        """East scale at the mid-latitude of the origin and the point (meridians converge)."""
        return math.radians(self._m_per_rad_lon * math.cos(math.radians(0.5 * (lat_deg + self.origin.lat_deg))))

    def to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        d_lon = (lon_deg - self.origin.lon_deg + 180.0) % 360.0 - 180.0
        return ((lat_deg - self.origin.lat_deg) * self._m_per_deg_lat,
                d_lon * self._m_per_deg_lon(lat_deg),
                self.origin.alt_m - alt_m)

    def to_geodetic(self, north_m: float, east_m: float, down_m: float) -> GeodeticPoint:
        lat = self.origin.lat_deg + north_m / self._m_per_deg_lat
        lon = self.origin.lon_deg + east_m / self._m_per_deg_lon(lat)
        return GeodeticPoint(lat, (lon + 180.0) % 360.0 - 180.0, self.origin.alt_m - down_m)
