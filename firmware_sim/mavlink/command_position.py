"""Where a command's position is: a COMMAND_LONG / COMMAND_INT latitude, longitude and altitude
in the local NED frame the flight code flies in.

Commands carry positions the way the command protocol defines them (degrees, or degrees * 1e7 in
COMMAND_INT; altitude AMSL, or above home in the relative frames), and the commander takes
local NED metres; the conversion, with its rule for which reference a relative altitude is
measured from, lives here so every command that carries a position converts it the same way.
"""

from __future__ import annotations

import math
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from slidequad_fc.geodesy import GeodeticPoint, LocalProjection

GLOBAL_INT_FRAMES = {mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT}
RELATIVE_INT_FRAMES = {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


class CommandPositions:
    """Converts command positions for a vehicle whose local frame has its origin at `origin`;
    `home()` is the commander's home (None before there is one: the origin stands in)."""

    def __init__(self, origin: GeodeticPoint, home: Callable[[], GeodeticPoint | None]):
        self._origin = origin
        self._home = home
        self._projection = LocalProjection(origin)

    @property
    def has_home(self) -> bool:
        """Whether there is a home yet (until then relative altitudes are measured from the origin);
        setpoints in a relative frame wait for one, as both autopilots make them wait."""
        return self._home() is not None

    def home_alt_m(self) -> float:
        """AMSL altitude that altitudes relative to home are measured from."""
        return (self._home() or self._origin).alt_m

    def ned_of(self, x: float, y: float, z: float, is_int: bool,
               frame: int | None) -> tuple[float, float, float] | None:
        """A command's position in the local frame; NaN components stay NaN ("keep"); None if it is
        no position (latitude without longitude, or out of range). `frame`: COMMAND_INT's (None for
        COMMAND_LONG, whose altitude is AMSL)."""
        lat = x / 1e7 if is_int else x
        lon = y / 1e7 if is_int else y
        if math.isfinite(lat) != math.isfinite(lon):
            return None
        if math.isfinite(lat) and not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return None
        alt = z
        if math.isfinite(z) and frame in RELATIVE_INT_FRAMES:
            alt = z + self.home_alt_m()
        origin_alt_m = self._origin.alt_m
        north, east, down = (math.nan,) * 3
        if math.isfinite(lat):
            north, east, _ = self._projection.to_ned(lat, lon, origin_alt_m)
        if math.isfinite(alt):
            down = origin_alt_m - alt
        return north, east, down
