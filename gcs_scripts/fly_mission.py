"""Upload a waypoint mission, check it downloads back identical, arm, fly it, land, and report.

    python -m gcs_scripts.fly_mission --connect udpin:0.0.0.0:14550            # the paper's waypoints
    python -m gcs_scripts.fly_mission --connect udpout:127.0.0.1:14560 --json

Exit status 0 only if every item was reached, the download matched and the vehicle landed and
disarmed. The waypoints are (north, east, up) metres from home, in GLOBAL_RELATIVE_ALT_INT;
times in the report are the vehicle's, counted from the mission start.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from gcs_scripts import mission_client as mc
from gcs_scripts import mission_flight
from gcs_scripts.mission_flight import MissionTracker
from gcs_scripts.plan_files import PlanItem

# the paper's waypoint study, (north, east, up) metres from home: the ground station's copy of the
# flight code's PAPER_WAYPOINTS_M (it may not import the flight code; tests/gcs/test_paper_waypoints.py)
PAPER_WAYPOINTS_NEU_M = ((1.0, 1.0, 1.0), (1.0, 2.0, 2.0), (2.0, 2.0, 1.0), (2.0, 3.0, 2.0))


def same_items(planned: list[PlanItem], downloaded: list, master) -> list[str]:
    """Differences between what we sent and what came back (empty when identical on the wire)."""
    problems = []
    if len(planned) != len(downloaded):
        return [f"{len(downloaded)} items came back, {len(planned)} were sent"]
    for seq, (item, got) in enumerate(zip(planned, downloaded)):
        sent = mc.item_message(master, seq, item)
        for field in ("frame", "command", "x", "y", "autocontinue"):
            if getattr(sent, field) != getattr(got, field):
                problems.append(f"item {seq}: {field} {getattr(got, field)} != {getattr(sent, field)}")
        for field in ("param1", "param2", "param3", "param4", "z"):
            a, b = float(getattr(sent, field)), float(getattr(got, field))
            if not (a == b or (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-6 * max(1.0, abs(a))):
                problems.append(f"item {seq}: {field} {b} != {a}")
    return problems


def fly(url: str, points_neu_m=PAPER_WAYPOINTS_NEU_M, acceptance_m: float = 0.3, timeout_s: float = 180.0) -> dict:
    master = mc.connect(url)
    try:
        mc.wait_armable(master, timeout_s=60.0)
        origin = mc.local_origin(master)
        home = mc.home_position(master)
        items = mc.relative_waypoints(home[0], home[1], points_neu_m, acceptance_m)
        mc.upload_mission(master, items)
        mismatches = same_items(items, mc.download_mission(master), master)
        mc.set_message_rates(master, mission_flight.TRACK_RATES_HZ)
        tracker = MissionTracker(master, master.target_system, items, origin, home[2])
        with mission_flight.tracking(master, [tracker]):
            mission_flight.arm_and_start(master, [tracker])
            mission_flight.fly(master, [tracker], timeout_s, progress=False)
    finally:
        master.close()
    report = tracker.report()
    return {"download_matches": not mismatches, "mismatches": mismatches,
            "reached_s": {str(i["seq"]): i["reached_s"] for i in report["items"] if i["reached_s"] is not None},
            "closest_approach_m": {str(i["seq"]): i["closest_approach_m"] for i in report["items"]},
            "max_cross_track_m": report["max_cross_track_m"], "mission_time_s": report["mission_time_s"],
            "duration_s": report["wall_time_s"], "landed": report["landed"], "disarmed": report["disarmed"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--connect", default="udpin:0.0.0.0:14550", help="pymavlink connection string")
    parser.add_argument("--acceptance", type=float, default=0.3, help="acceptance radius of each waypoint [m]")
    parser.add_argument("--timeout", type=float, default=180.0, help="give up after this many wall seconds")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    args = parser.parse_args(argv)
    try:
        report = fly(args.connect, acceptance_m=args.acceptance, timeout_s=args.timeout)
    except mc.GcsError as exc:
        print(f"fly_mission: {exc}", file=sys.stderr)
        return 1
    ok = report["download_matches"] and len(report["reached_s"]) == len(PAPER_WAYPOINTS_NEU_M) \
        and report["landed"] and report["disarmed"]
    print(json.dumps(report) if args.json else "\n".join(f"{k}: {v}" for k, v in report.items()))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
