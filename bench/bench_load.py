"""Does a flight depend on the machine's load? The paper's four waypoints flown over MAVLink at 1x,
on a quiet machine and beside busy processes, same seed.

    python bench/bench_load.py [--busy 3] [--speedup 1] [--seed 1] [--timing paced|free-running]

For each condition (quiet; `--busy` processes spinning `while True: pass`, killed by their PIDs
afterwards; quiet again): one `slidequad-sitl` (paced lockstep by default, telemetry on its listen
link, no logs) and one `slidequad-gcs fly examples/paper_waypoints.plan --relocate` against it.
Prints the vehicle's skipped releases (summed over its tasks), its achieved real-time factor and
CPU, the flight's wall time and mission time (the vehicle's clock), the closest approach to each
waypoint in every run and its largest difference from the first quiet run, and /proc/loadavg
before and after. The second quiet run shows the floor: the GCS's commands reach the vehicle at
wall-clock moments, so two flights differ a little even on an idle machine.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PLAN = REPO / "examples" / "paper_waypoints.plan"
FLY_TIMEOUT_S = 600


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@contextlib.contextmanager
def busy_processes(count: int):
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]
    try:
        yield [p.pid for p in procs]
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()


def fly(args, work: Path) -> dict:
    """One flight: the vehicle's summary and the GCS's report."""
    port = free_port()
    timing = ["--free-running"] if args.timing == "free-running" else []
    vehicle = subprocess.Popen(
        [sys.executable, "-m", "firmware_sim.sitl_cli", "--speedup", str(args.speedup), *timing,
         "--seed", str(args.seed), "--no-default-links", "--listen", f"127.0.0.1:{port}",
         "--state-dir", str(work / "state"), "--wipe", "--no-log", "--status-interval", "0", "--json-summary"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    report_file = work / "report.json"
    try:
        gcs = subprocess.run([sys.executable, "-m", "gcs_scripts.cli", "--connect", f"udpout:127.0.0.1:{port}",
                              "fly", str(PLAN), "--relocate", "--report", str(report_file), "--no-progress"],
                             capture_output=True, text=True, timeout=FLY_TIMEOUT_S)
    finally:
        vehicle.terminate()
        out, err = vehicle.communicate(timeout=60)
    if gcs.returncode != 0:
        raise SystemExit(f"the flight failed:\n{gcs.stdout}{gcs.stderr}\nvehicle:\n{err}")
    summary = json.loads(out.strip().splitlines()[-1])
    report = json.loads(report_file.read_text())
    return {"summary": summary, "report": report[0] if isinstance(report, list) else report}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--busy", type=int, default=3, help="busy processes beside the loaded run")
    parser.add_argument("--speedup", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--timing", choices=("paced", "free-running"), default="paced")
    args = parser.parse_args()
    runs = {}
    for name, busy in (("quiet", 0), (f"{args.busy} busy", args.busy), ("quiet again", 0)):
        with tempfile.TemporaryDirectory() as tmp, busy_processes(busy):
            before = loadavg()
            started = time.perf_counter()
            runs[name] = fly(args, Path(tmp))
            runs[name]["bench_wall_s"] = time.perf_counter() - started
            runs[name]["load"] = f"{before} -> {loadavg()}"
    print(f"paper waypoints over MAVLink, {args.timing} at {args.speedup:g}x, seed {args.seed}")
    print(f"{'':12s} {'skipped':>7s} {'factor':>7s} {'CPU %':>6s} {'fly wall s':>10s} {'mission s':>9s}  load average")
    for name, run in runs.items():
        s, r = run["summary"], run["report"]
        print(f"{name:12s} {s['skipped_releases']:7d} {s['real_time_factor']:7.3f} {s['cpu_percent']:6.1f} "
              f"{r['wall_time_s']:10.1f} {r['mission_time_s']:9.2f}  {run['load']}")
    names = list(runs)
    items = {name: runs[name]["report"]["items"] for name in names}
    print("closest approach per waypoint [m]: " + "  ".join(names))
    worst = dict.fromkeys(names[1:], 0.0)
    for k, first in enumerate(items[names[0]]):
        if first["closest_approach_m"] is None:
            continue
        row = [items[name][k]["closest_approach_m"] for name in names]
        for name, value in zip(names[1:], row[1:]):
            worst[name] = max(worst[name], abs(value - row[0]))
        print(f"  item {first['seq']} {first['command']:24s} " + "  ".join(f"{v:.3f}" for v in row))
    for name, diff in worst.items():
        print(f"largest difference from the first quiet run, {name}: {diff:.3f} m")


if __name__ == "__main__":
    main()
