"""A two-waypoint `slidequad-gcs test` scenario written to a test's directory, for the campaign's scenario runs."""

from __future__ import annotations

HOME = "0\t1\t0\t16\t0.0\t0.0\t0.0\t0.0\t47.397742\t8.545594\t488.0\t1"
# Two waypoints 1 m apart at 1 m height: 1 m north of home, then 1 m east of that
TWO_WAYPOINTS = ["1\t0\t3\t16\t0.0\t0.3\t0.0\tnan\t47.397751\t8.545594\t1.0\t1",
                 "2\t0\t3\t16\t0.0\t0.3\t0.0\tnan\t47.397751\t8.5456073\t1.0\t1"]
# NAV_LOITER_TURNS (18), which the vehicle does not fly: the upload is refused
LOITER_TURNS = "2\t0\t3\t18\t2.0\t0.0\t1.0\t0.0\t47.397751\t8.5456073\t1.0\t1"
SCENARIO = """name = "two waypoints"
mission = "{mission}"
relocate = true
timeout_s = 60
{extra}
[params]
MPC_XY_CRUISE = 1.0
MPC_ACC_HOR = 1.0
{params}
[expect]
reached = "all"
closest_approach_m = 0.3
max_cross_track_m = 0.4
landed = true
disarmed = true
"""


def write_scenario(tmp_path, items=TWO_WAYPOINTS, params="", extra="", name="scenario"):
    (tmp_path / f"{name}.waypoints").write_text("\n".join(["QGC WPL 110", HOME, *items]) + "\n")
    path = tmp_path / f"{name}.toml"
    path.write_text(SCENARIO.format(mission=f"{name}.waypoints", params=params, extra=extra))
    return path
