"""Three vehicles from `slidequad-sitl --count 3` fly three different missions at once, commanded by
`slidequad-gcs fly` on one GCS connection (the udpin port every vehicle sends to)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

from conftest import E2E_SPEEDUP
from gcs_cli import EXAMPLES
from slidequad_testing import LinkRequest

from firmware_sim.runtime.pacing import WallPacer
from gcs_scripts.plan_files import Plan, PlanItem, read_plan, write_plan

NAV_WAYPOINT, RELATIVE_ALT = 16, 3

# sysid: (max cross-track [m], mission time range [s]) of its mission, at the plans' default cruise
# speed. Measured over three runs of this test, one beside a busy process (`python3 -c "while True:
# pass"`): paper waypoints 0.245-0.269 m, 6.00-6.26 s; figure eight 0.121-0.126 m, 17.90-17.94 s;
# square 0.317-0.356 m, 7.42-7.67 s. Bounds: cross-track +0.07-0.09 m (25-30 %), times -+20 %.
FLOWN = {1: (0.35, (5.0, 7.5)), 2: (0.20, (15.0, 21.5)), 3: (0.45, (6.0, 9.2))}
# how far ahead of its pace a paced vehicle may run (wall seconds: the pacer's quantum), and the
# millisecond rounding of the report's times
PACER_LEAD_S = WallPacer.QUANTUM_NS / 1e9 + 0.001


def _square(home: tuple[float, float, float], side_m: float) -> Plan:
    """A square 1.5 m up, its corners `side_m` apart, planned around `home`."""
    lat0, lon0, alt0 = home
    metres_per_deg_lat = 111_320.0
    metres_per_deg_lon = metres_per_deg_lat * math.cos(math.radians(lat0))
    corners = [(side_m, 0.0), (side_m, side_m), (0.0, side_m), (0.0, 0.0)]
    items = tuple(PlanItem(NAV_WAYPOINT, RELATIVE_ALT, (0.0, 0.3, 0.0, math.nan),
                           lat0 + n / metres_per_deg_lat, lon0 + e / metres_per_deg_lon, 1.5) for n, e in corners)
    return Plan(items, home)


def test_three_vehicles_fly_different_missions_at_once_from_one_connection(slidequad_start, tmp_path):
    # GIVEN three vehicles started by one command, all sending to one GCS port, every one heard there
    swarm = slidequad_start(count=3, speedup=float(E2E_SPEEDUP), until="heartbeat",
                            links=LinkRequest(mavsdk_port=None, listen_port=None))
    try:
        paper = read_plan(EXAMPLES / "paper_waypoints.plan")
        plans = {1: EXAMPLES / "paper_waypoints.plan", 2: EXAMPLES / "figure_eight.plan",
                 3: tmp_path / "square.plan"}
        write_plan(plans[3], _square(paper.home, 1.5))
        # WHEN one slidequad-gcs connection uploads a different mission to each and flies them together
        report_file = tmp_path / "swarm.json"
        result = subprocess.run(
            [sys.executable, "-m", "gcs_scripts.cli", "--connect", swarm.pymavlink_url, "fly",
             *[arg for sysid, path in plans.items() for arg in ("--vehicle", f"{sysid}={path}")],
             "--relocate", "--report", str(report_file), "--no-progress", "--timeout", "240"],
            capture_output=True, text=True, timeout=300)
    finally:
        output = swarm.stop()
    # THEN each vehicle flew its own mission to the end, landed and disarmed
    assert result.returncode == 0, result.stdout + result.stderr + output
    reports = {r["sysid"]: r for r in json.loads(report_file.read_text())}
    assert sorted(reports) == [1, 2, 3]
    assert [len(reports[s]["items"]) for s in (1, 2, 3)] == [len(read_plan(plans[s]).items) for s in (1, 2, 3)]
    for sysid, report in reports.items():
        assert report["all_reached"] and report["in_order"] and report["landed"] and report["disarmed"], report
        # AND each flew its mission as well and as long as measured (see FLOWN)
        max_cross_track_m, (min_time_s, max_time_s) = FLOWN[sysid]
        assert report["max_cross_track_m"] <= max_cross_track_m, report
        assert min_time_s <= report["mission_time_s"] <= max_time_s, report
        # AND its wall time, from its start to disarmed, is real: a paced vehicle leads its pace by less
        #     than the pacer's quantum of wall time (docs/timing.md), so it took at least its mission
        #     time over the speed-up less that lead (measured: 3.2-3.3, 6.0 and 3.5 s of wall time for
        #     1.5-1.6, 4.5 and 1.9 s of mission time over 4)
        assert report["wall_time_s"] >= report["mission_time_s"] / float(E2E_SPEEDUP) - PACER_LEAD_S, report
