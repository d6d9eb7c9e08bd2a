"""The region of interest (MAV_CMD_DO_SET_ROI_LOCATION, DO_SET_ROI_NONE, as commands or mission
items): a point the vehicle keeps its nose on in the auto modes that do not steer the yaw
themselves (slidequad_fc/modes/roi.py says which), until it is cleared.

PX4's navigator keeps one (vehicle_roi, ROI_LOCATION), set by the command or by the mission item
alike, and its mission points the heading at it while the vehicle is farther than the acceptance
radius (NAV_ACC_RAD) from it horizontally, so it does not spin over the point itself. The yaw
turns at MPC_YAWRAUTO_MAX like any auto yaw (the path follower's).
"""

from __future__ import annotations

import math

from slidequad_fc.messages import VehicleState
from slidequad_fc.navigation import PathFollower, Vector


class RegionOfInterest:
    """The ROI in force (`point_ned_m`, local NED; None: none), shared by the commander and the mission."""

    def __init__(self):
        self.point_ned_m: Vector | None = None

    def aim(self, follower: PathFollower, acceptance_m: float, state: VehicleState) -> None:
        """Turn `follower`'s yaw towards the ROI, if there is one and it is not overhead."""
        if self.point_ned_m is None:
            return
        dn, de = self.point_ned_m[0] - state.position_ned_m[0], self.point_ned_m[1] - state.position_ned_m[1]
        if math.hypot(dn, de) > acceptance_m:
            follower.set_yaw(math.atan2(de, dn))
