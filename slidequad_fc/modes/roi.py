"""The region of interest (MAV_CMD_DO_SET_ROI_LOCATION, DO_SET_ROI_NONE): a point the vehicle keeps
its nose on in the auto modes that do not steer the yaw themselves, until it is cleared.

PX4's navigator keeps it (vehicle_roi, ROI_LOCATION) and its mission points the heading at it
while the vehicle is farther than the acceptance radius (NAV_ACC_RAD) from it horizontally, so it
does not spin over the point itself; here Hold does the same. The yaw turns at MPC_YAWRAUTO_MAX
like any auto yaw.
"""

from __future__ import annotations

import math

from slidequad_fc.messages import VehicleState
from slidequad_fc.modes.base import Navigation
from slidequad_fc.modes.nav_state import NavState

YAWS_TO_ROI = frozenset({NavState.HOLD, NavState.MISSION})


def aim_at_roi(nav: Navigation, roi_ned_m: tuple[float, float, float] | None, state: VehicleState) -> None:
    """Turn the auto yaw towards `roi_ned_m` (None: no ROI, the yaw is the mode's)."""
    if roi_ned_m is None:
        return
    dn, de = roi_ned_m[0] - state.position_ned_m[0], roi_ned_m[1] - state.position_ned_m[1]
    if math.hypot(dn, de) > nav.acceptance_m:
        nav.follower.set_yaw(math.atan2(de, dn))
