"""Regenerate the example mission files next to this script (both formats of each):

    python examples/make_examples.py

- paper_waypoints: the paper's waypoint study, four NAV_WAYPOINTs at (north, east, up) metres
  from home; acceptance 0.3 m, no hold, yaw held (NaN).
- figure_eight: one lap of the paper's figure-eight, north = A sin(2 pi t/T), east = B sin(4 pi t/T)
  with A = 1 m, B = 0.5 m, 1 m above home, as 25 waypoints (0.25 m apart on average, acceptance
  0.15 m) after a DO_CHANGE_SPEED to 0.5 m/s ground speed. The lap is closed: it starts and ends
  at its centre, straight above home, which is where the vehicle climbs to first from the ground.

Positions are latitude/longitude (GLOBAL_RELATIVE_ALT) around PX4 SITL's default home, which is
the emulator's default too: a file with absolute coordinates fits a vehicle whose home is there.
Metres become degrees with pymavlink's gps_offset, as gcs_scripts.mission_client does, rounded to
the 1e-7 deg a MISSION_ITEM_INT carries.
"""

from __future__ import annotations

import math
from pathlib import Path

from pymavlink import mavextra
from pymavlink.dialects.v20 import common as mavlink

from gcs_scripts.fly_mission import PAPER_WAYPOINTS_NEU_M
from gcs_scripts.plan_files import Plan, PlanItem, write_plan

HOME = (47.397742, 8.545594, 488.0)  # PX4 SITL's default home, Zurich: lat_deg, lon_deg, alt_m AMSL
FIGURE_EIGHT_NORTH_M, FIGURE_EIGHT_EAST_M, FIGURE_EIGHT_UP_M = 1.0, 0.5, 1.0
FIGURE_EIGHT_SEGMENTS = 24  # a 6.1 m lap: 0.25 m legs on average, 0.36 m at most
GROUND_SPEED = 1  # DO_CHANGE_SPEED param1: speed type ground speed
HERE = Path(__file__).resolve().parent


def waypoint(north_m: float, east_m: float, up_m: float, acceptance_m: float) -> PlanItem:
    """NAV_WAYPOINT at (north, east, up) metres from home: no hold, pass through (param3 0), yaw held."""
    lat_deg, lon_deg = mavextra.gps_offset(HOME[0], HOME[1], east_m, north_m)
    return PlanItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                    (0.0, acceptance_m, 0.0, math.nan), round(lat_deg, 7), round(lon_deg, 7), up_m)


def paper_waypoints() -> Plan:
    return Plan(tuple(waypoint(*point, acceptance_m=0.3) for point in PAPER_WAYPOINTS_NEU_M), HOME)


def figure_eight() -> Plan:
    change_speed = PlanItem(mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_FRAME_MISSION,
                            (GROUND_SPEED, 0.5, -1.0, 0.0), 0.0, 0.0, 0.0)
    lap = []
    for k in range(FIGURE_EIGHT_SEGMENTS + 1):
        phase = 2.0 * math.pi * k / FIGURE_EIGHT_SEGMENTS
        north_m = round(FIGURE_EIGHT_NORTH_M * math.sin(phase), 12)  # sin(pi) is 1e-16, not 0
        east_m = round(FIGURE_EIGHT_EAST_M * math.sin(2.0 * phase), 12)
        lap.append(waypoint(north_m, east_m, FIGURE_EIGHT_UP_M, acceptance_m=0.15))
    return Plan((change_speed, *lap), HOME)


def main() -> None:
    for name, plan in (("paper_waypoints", paper_waypoints()), ("figure_eight", figure_eight())):
        for suffix in (".plan", ".waypoints"):
            write_plan(HERE / f"{name}{suffix}", plan)
            print(f"wrote {HERE / (name + suffix)}: {len(plan.items)} items")


if __name__ == "__main__":
    main()
