"""FOLLOW_TARGET (144) in: where the target of Follow Me is, decoded into a `TargetReport` as PX4's
MAVLink receiver reads it.

QGC (its follow-me on the ground station's own GNSS) and MAVSDK's FollowMe plugin stream it about
once a second while the vehicle shows Follow Me. PX4 reads lat/lon (degE7), alt (AMSL, m) and
vel (NED, m/s) and nothing else (est_capabilities, accelerations, attitude and covariances are
ignored), stamps it with its own receive time and does not look at who sent it (the message has
no target fields). Here: a latitude beyond +-90 deg or a longitude beyond +-180 deg (MAVSDK sends
INT32_MIN for an unset latitude), or a non-finite altitude, is no position (NaN), leaving a
velocity-only report; a non-finite velocity component stays NaN. Whether the vehicle flies it is
the commander's business (only in Follow Me). The ardupilot profile ignores the message (its
Follow mode is not built in).
"""

from __future__ import annotations

import math
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.profiles import Profile
from slidequad_fc.geodesy import GeodeticPoint, LocalProjection
from slidequad_fc.setpoints import NAN3, TargetReport

Sink = Callable[[int, TargetReport], None]  # the commander's follow_target(now_us, report)


def decode(msg, projection: LocalProjection, origin_alt_m: float, now_us: int) -> TargetReport:
    """A FOLLOW_TARGET message as a report in local NED about the origin (see the module notes)."""
    lat, lon, alt = msg.lat / 1e7, msg.lon / 1e7, msg.alt
    position = NAN3
    if -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt):
        north, east, _ = projection.to_ned(lat, lon, origin_alt_m)
        position = (north, east, origin_alt_m - alt)
    velocity = tuple(float(v) if math.isfinite(v) else math.nan for v in msg.vel)
    return TargetReport(now_us, position, velocity)


class FollowTargetReceiver:
    """Hands each FOLLOW_TARGET to `sink` (PX4's rules), for the vehicle whose local origin is `origin`."""

    MESSAGE_TYPES = ("FOLLOW_TARGET",)

    def __init__(self, profile: Profile, origin: GeodeticPoint, sink: Sink):
        self._enabled = profile.autopilot != mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        self._projection = LocalProjection(origin)
        self._origin_alt_m = origin.alt_m
        self._sink = sink

    def handle(self, msg, target, now_us: int) -> None:
        if self._enabled and msg.get_type() == "FOLLOW_TARGET":
            self._sink(now_us, decode(msg, self._projection, self._origin_alt_m, now_us))
