"""Wall time of the scripted mission suite run serially versus in parallel, as a user runs it.

    python bench/bench_scripted.py [--speedup 4] [--scenarios paper_waypoints_conventional ...]

Serial: one `slidequad-sitl` (paced lockstep at --speedup) and one `slidequad-gcs test` at a time.
Parallel: every scenario on its own vehicle (its own instance and loopback port), all at once.
Prints both wall times, the ratio, and per scenario and run the verdict, the mission time (the
vehicle's clock), the cross-track error (max and RMS), the worst closest approach to an item and
the largest arm displacement: a parallel run that flew differently is visible, not hidden in a
faster number.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "examples" / "scenarios"
DEFAULT = ["paper_waypoints_conventional", "paper_waypoints_arm_only", "paper_waypoints_combined",
           "figure_eight_conventional", "figure_eight_arm_only", "figure_eight_combined"]


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _start_vehicle(instance: int, port: int, speedup: str, state_dir: Path) -> subprocess.Popen:
    process = subprocess.Popen(
        [sys.executable, "-m", "firmware_sim.sitl_cli", "--speedup", speedup, "--no-default-links",
         "--instance", str(instance), "--listen", f"127.0.0.1:{port}", "--state-dir", str(state_dir), "--wipe",
         "--no-log", "--status-interval", "0"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    time.sleep(1.0)  # binding takes well under this; the GCS retries its heartbeat anyway
    return process


def _run_batch(names: list[str], speedup: str, work: Path) -> tuple[float, list[dict]]:
    """All of `names` at once, one vehicle each; returns the wall time and the reports."""
    ports = [_free_port() for _ in names]
    start = time.perf_counter()
    vehicles = [_start_vehicle(i, port, speedup, work / f"state-{name}") for i, (name, port) in
                enumerate(zip(names, ports))]
    try:
        tests = [subprocess.Popen([sys.executable, "-m", "gcs_scripts.cli", "--connect", f"udpout:127.0.0.1:{port}",
                                   "test", str(SCENARIOS / f"{name}.toml"), "--out", str(work / name),
                                   "--no-progress", "--no-plots"], stdout=subprocess.DEVNULL)
                 for name, port in zip(names, ports)]
        for test in tests:
            test.wait(timeout=600)
    finally:
        for vehicle in vehicles:
            vehicle.terminate()
        for vehicle in vehicles:
            vehicle.wait(timeout=30)
    wall = time.perf_counter() - start
    return wall, [json.loads((work / name / "report.json").read_text()) for name in names]


def _row(report: dict) -> str:
    """Verdict, mission time, cross-track max / RMS, worst closest approach, largest arm displacement."""
    flight = report.get("flight") or {}
    approaches = [i["closest_approach_m"] for i in flight.get("items", []) if i["closest_approach_m"] is not None]

    def num(value, fmt):
        return format(value, fmt) if value is not None else "-"
    arm = flight.get("max_arm_displacement_m")
    return (f"{'pass' if report['passed'] else 'FAIL':7s} {num(flight.get('mission_time_s'), '9.1f')} "
            f"{num(flight.get('max_cross_track_m'), '8.2f')} / {num(flight.get('rms_cross_track_m'), '.2f'):>6s} "
            f"{num(max(approaches) if approaches else None, '16.2f')} {num(arm * 1000 if arm is not None else None, '10.0f')}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--speedup", default="4", help="each vehicle's pace (as the e2e tests use)")
    parser.add_argument("--scenarios", nargs="+", default=DEFAULT)
    args = parser.parse_args()
    print(f"load average before: {open('/proc/loadavg').read().split()[:3]}")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        serial_wall, serial_reports = 0.0, []
        for name in args.scenarios:
            wall, reports = _run_batch([name], args.speedup, work / "serial")
            serial_wall += wall
            serial_reports += reports
        parallel_wall, parallel_reports = _run_batch(args.scenarios, args.speedup, work / "parallel")
    print(f"{'scenario':30s} {'run':8s} {'verdict':7s} {'mission s':>9s} {'x-track max/RMS m':>17s} "
          f"{'worst approach m':>16s} {'max arm mm':>10s}")
    for name, s, p in zip(args.scenarios, serial_reports, parallel_reports):
        for run, report in (("serial", s), ("parallel", p)):
            print(f"{name:30s} {run:8s} {_row(report)}")
    print(f"serial wall time:   {serial_wall:7.1f} s")
    print(f"parallel wall time: {parallel_wall:7.1f} s  ({len(args.scenarios)} vehicles at once)")
    print(f"speed-up from running in parallel: {serial_wall / parallel_wall:.2f}x on {os.cpu_count()} cores")
    print(f"load average after: {open('/proc/loadavg').read().split()[:3]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
