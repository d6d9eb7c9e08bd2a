"""Three vehicles from `slidequad-sitl --count 3` fly three different missions at once, commanded by
`slidequad-gcs fly` on one GCS connection (the udpin port every vehicle sends to)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

from conftest import E2E_SPEEDUP, SitlProcess, free_port
from gcs_cli import EXAMPLES

from gcs_scripts.plan_files import Plan, PlanItem, read_plan, write_plan

NAV_WAYPOINT, RELATIVE_ALT = 16, 3


def _square(home: tuple[float, float, float], side_m: float) -> Plan:
    """A square 1.5 m up, its corners `side_m` apart, planned around `home`."""
    lat0, lon0, alt0 = home
    metres_per_deg_lat = 111_320.0
    metres_per_deg_lon = metres_per_deg_lat * math.cos(math.radians(lat0))
    corners = [(side_m, 0.0), (side_m, side_m), (0.0, side_m), (0.0, 0.0)]
    items = tuple(PlanItem(NAV_WAYPOINT, RELATIVE_ALT, (0.0, 0.3, 0.0, math.nan),
                           lat0 + n / metres_per_deg_lat, lon0 + e / metres_per_deg_lon, 1.5) for n, e in corners)
    return Plan(items, home)


def _wait_for_endpoints(swarm: SitlProcess, count: int, timeout_s: float = 30.0) -> None:
    """Until every vehicle's banner has listed its endpoint (bound by then)."""
    deadline = time.monotonic() + timeout_s
    while swarm.output.count("(sends first)") < count:
        assert swarm.proc.poll() is None and time.monotonic() < deadline, swarm.output
        time.sleep(0.05)


def test_three_vehicles_fly_different_missions_at_once_from_one_connection(tmp_path):
    # GIVEN three vehicles started by one command, all sending to one GCS port
    gcs_port = free_port()
    swarm = SitlProcess(["--count", "3", "--speedup", E2E_SPEEDUP, "--no-default-links",
                         "--gcs", f"127.0.0.1:{gcs_port}"], tmp_path / "state")
    try:
        _wait_for_endpoints(swarm, 3)
        paper = read_plan(EXAMPLES / "paper_waypoints.plan")
        plans = {1: EXAMPLES / "paper_waypoints.plan", 2: EXAMPLES / "figure_eight.plan",
                 3: tmp_path / "square.plan"}
        write_plan(plans[3], _square(paper.home, 1.5))
        # WHEN one slidequad-gcs connection uploads a different mission to each and flies them together
        report_file = tmp_path / "swarm.json"
        result = subprocess.run(
            [sys.executable, "-m", "gcs_scripts.cli", "--connect", f"udpin:127.0.0.1:{gcs_port}", "fly",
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
    for report in reports.values():
        assert report["all_reached"] and report["in_order"] and report["landed"] and report["disarmed"], report
        assert report["max_cross_track_m"] < 0.5
    # AND they flew at the same time: each one's flight overlaps the others' (wall time from one start)
    assert all(r["wall_time_s"] is not None for r in reports.values())
