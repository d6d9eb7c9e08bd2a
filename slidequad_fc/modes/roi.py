"""Which modes keep their nose on the region of interest (slidequad_fc/region_of_interest.py):
the auto modes whose yaw is not their own business, Hold and Mission (PX4's mission points its
heading at the ROI; Hold here does the same). Takeoff, Land and Return keep their own yaw, and the
modes that steer it themselves (Orbit, Follow Me, Offboard, the pilot's) are left alone.
"""

from __future__ import annotations

from slidequad_fc.modes.nav_state import NavState

YAWS_TO_ROI = frozenset({NavState.HOLD, NavState.MISSION})
