"""This tree against an earlier revision, measured in one run: CPU per simulated second flat out
and CPU share at 1x, alternating old and new so that a noisy machine treats both alike.

    python bench/bench_versus.py --base REV [--rounds 3] [--lockstep-s 30] [--realtime-s 20]

REV (a commit, tag or branch of this repository) is checked out in a temporary git worktree. Each
round runs, in fresh processes and in the order old, new: (1) lockstep flat out, the vehicle
flying the figure-eight on the EKF, without MAVLink and with one GCS-rate telemetry link to a
local UDP sink (the set-up both revisions can run); (2) the vehicle's real-time mode at 1x
hovering on the EKF with that link (for old revisions: free-running; here: paced lockstep).
Prints per case the medians over the rounds of CPU milliseconds per simulated second (process
CPU over the measured window, every thread) and their ratio old / new, and the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from udp_sink import telemetry_sink

REPO = Path(__file__).resolve().parents[1]

# runs in either tree: it adapts to the SitlConfig of the day
PROBE = r"""
import json, sys, time
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig
from slidequad_fc.messages import TrajectorySetpoint
from slidequad_fc.trajectories import FigureEight
mode, seconds, sink = sys.argv[1], float(sys.argv[2]), sys.argv[3]
link = None if sink == "-" else LinkConfig(default_links=False, gcs=(("127.0.0.1", int(sink)),))
flat = mode == "lockstep"
try:
    config = SitlConfig(timing="lockstep" if flat else "paced", seed=1, link=link)
except TypeError:
    config = SitlConfig(lockstep=flat, seed=1, link=link)
with Sitl(config) as sitl:
    trajectory = FigureEight()
    start = trajectory.setpoint(0.0, 0).position_ned_m
    sitl.run_for(3.0)
    t0 = sitl.now_us()
    if flat:
        sitl.firmware.setpoint_source = lambda now, state: trajectory.setpoint((now - t0) * 1e-6, now)
    else:
        sitl.firmware.setpoint_source = lambda now, state: TrajectorySetpoint(now, start)
    sitl.firmware.arm(t0)
    sitl.run_for(2.0)
    cpu0, wall0, sim0 = time.process_time(), time.perf_counter(), sitl.now_us()
    sitl.run_for(seconds)
    cpu, wall, sim = time.process_time() - cpu0, time.perf_counter() - wall0, (sitl.now_us() - sim0) * 1e-6
print(json.dumps({"cpu_ms_per_sim_s": 1000 * cpu / sim, "cpu_percent": 100 * cpu / wall}))
"""


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def probe(tree: Path, mode: str, seconds: float, sink_port: int | None) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, "-c", PROBE, mode, str(seconds), str(sink_port or "-")], cwd=tree,
                         env=env, capture_output=True, text=True, timeout=600 + 10 * seconds)
    if out.returncode != 0:
        raise SystemExit(f"probe failed in {tree}:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", required=True, help="the earlier revision")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--lockstep-s", type=float, default=30.0)
    parser.add_argument("--realtime-s", type=float, default=20.0)
    args = parser.parse_args()
    cases = [("lockstep, figure-eight, no MAVLink", "lockstep", args.lockstep_s, False),
             ("lockstep, figure-eight, GCS telemetry", "lockstep", args.lockstep_s, True),
             ("1x, hover, GCS telemetry", "realtime", args.realtime_s, True)]
    results = {case[0]: {"old": [], "new": []} for case in cases}
    print(f"base {args.base}; load average before: {loadavg()}")
    with tempfile.TemporaryDirectory() as tmp, telemetry_sink() as (_, port):
        base = Path(tmp) / "base"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(base), args.base],
                       check=True, capture_output=True)
        try:
            for _ in range(args.rounds):
                for name, mode, seconds, telemetry in cases:
                    for which, tree in (("old", base), ("new", REPO)):
                        results[name][which].append(probe(tree, mode, seconds, port if telemetry else None))
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(base)], capture_output=True)
    print(f"{'case':40s} {'old ms CPU/sim s':>16s} {'new':>8s} {'old/new':>8s} {'old CPU %':>9s} {'new CPU %':>9s}")
    for name, _, _, _ in cases:
        old = statistics.median(r["cpu_ms_per_sim_s"] for r in results[name]["old"])
        new = statistics.median(r["cpu_ms_per_sim_s"] for r in results[name]["new"])
        old_pct = statistics.median(r["cpu_percent"] for r in results[name]["old"])
        new_pct = statistics.median(r["cpu_percent"] for r in results[name]["new"])
        print(f"{name:40s} {old:16.1f} {new:8.1f} {old / new:8.2f} {old_pct:9.1f} {new_pct:9.1f}")
    print(f"load average after: {loadavg()}")


if __name__ == "__main__":
    main()
