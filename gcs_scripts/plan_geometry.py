"""Where a plan's items are in the vehicle's local NED frame, and moving a plan to another home.

The vehicle reports LOCAL_POSITION_NED relative to GPS_GLOBAL_ORIGIN; items are planned in
latitude/longitude with altitudes relative to home or above mean sea level. pymap3d does the
geodesy (WGS-84 tangent plane), so the GCS does not depend on the vehicle's own approximation.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pymap3d
from pymavlink.dialects.v20 import common as mavlink

from gcs_scripts.plan_files import Plan, PlanItem

POSITIONAL_COMMANDS = frozenset({mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND,
                                 mavlink.MAV_CMD_NAV_LOITER_TIME, mavlink.MAV_CMD_NAV_LOITER_UNLIM,
                                 mavlink.MAV_CMD_NAV_LOITER_TURNS})
RELATIVE_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
AMSL_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT})


def item_ned_m(item: PlanItem, origin: tuple[float, float, float], home_alt_m: float) -> np.ndarray | None:
    """A positional item's place in the local NED frame whose origin is `origin` (lat, lon, alt AMSL);
    None for an item without a position (DO_ commands) or in a frame we cannot place."""
    if item.command not in POSITIONAL_COMMANDS:
        return None
    if item.frame == mavlink.MAV_FRAME_LOCAL_NED:
        return np.array([item.x, item.y, item.z])
    if item.frame in RELATIVE_FRAMES:
        alt_m = home_alt_m + item.z
    elif item.frame in AMSL_FRAMES:
        alt_m = item.z
    else:
        return None
    return np.array(pymap3d.geodetic2ned(item.x, item.y, alt_m, *origin))


def relocated(plan: Plan, home: tuple[float, float, float]) -> Plan:
    """The same mission flown from `home`: every global item keeps its north/east/up offset from the
    plan's home (relative altitudes are unchanged; AMSL ones move with the home's altitude), and so
    do the geofence and the rally points."""
    if plan.home is None:
        raise ValueError("the plan has no planned home position to move from")
    old_lat, old_lon, old_alt = plan.home
    lat, lon, alt = home

    def moved(item: PlanItem, keep_z: bool = False) -> PlanItem:
        if item.frame not in RELATIVE_FRAMES and item.frame not in AMSL_FRAMES:
            return item
        n, e, d = pymap3d.geodetic2ned(item.x, item.y, old_alt, old_lat, old_lon, old_alt)
        new_lat, new_lon, _ = pymap3d.ned2geodetic(n, e, d, lat, lon, alt)
        z = item.z + (alt - old_alt if item.frame in AMSL_FRAMES and not keep_z else 0.0)
        return dataclasses.replace(item, x=float(new_lat), y=float(new_lon), z=z)
    # fence vertices and circles carry no altitude (z unused); rally points are relative to home
    return dataclasses.replace(plan, items=tuple(moved(i) for i in plan.items), home=home,
                               fence=tuple(moved(i, keep_z=True) for i in plan.fence),
                               rally=tuple(moved(i) for i in plan.rally))
