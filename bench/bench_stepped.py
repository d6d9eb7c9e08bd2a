"""A scripted scenario in stepped mode: its wall time against the simulated time it flew, and whether
two runs gave the same report.

    python bench/bench_stepped.py [--scenario paper_waypoints_conventional] [--runs 2]

Each run starts `slidequad-sitl --stepped` (one vehicle, seed 1, fresh state) and flies the scenario
with `slidequad-gcs test --stepped`; the vehicle's simulated time is read from its control channel
once the ground station is done. Printed per run: the ground station's wall time (connection to
report, the vehicle's boot excluded), the simulated time, their ratio, the vehicle process's CPU; then
whether every report was the same bytes as the first.
"""

from __future__ import annotations

import argparse
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from gcs_scripts.step_client import StepClient  # noqa: E402

SCENARIOS = REPO / "examples" / "scenarios"
CONTROL_LINE = re.compile(r"control channel tcp 127\.0\.0\.1:(\d+)")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _cpu_s(pid: int) -> float:
    """User + system CPU of a running process (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _run(scenario: str, work: Path) -> tuple[float, float, float, bytes]:
    """One stepped flight: (wall s, simulated s, vehicle CPU s during the flight, report bytes)."""
    port = _free_port()
    vehicle = subprocess.Popen(
        [sys.executable, "-m", "firmware_sim.sitl_cli", "--stepped", "--no-default-links", "--listen",
         f"127.0.0.1:{port}", "--seed", "1", "--state-dir", str(work / "state"), "--wipe", "--no-log",
         "--status-interval", "0"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"))
    try:
        for line in vehicle.stdout:
            found = CONTROL_LINE.search(line)
            if found:
                control = int(found.group(1))
                break
        else:
            raise RuntimeError("the vehicle did not start")
        cpu_before = _cpu_s(vehicle.pid)
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "gcs_scripts.cli", "--connect", f"udpout:127.0.0.1:{port}", "test",
                        str(SCENARIOS / f"{scenario}.toml"), "--stepped", str(control), "--out", str(work / "out"),
                        "--no-progress", "--no-plots"], stdout=subprocess.DEVNULL, check=False, timeout=1200)
        wall_s = time.perf_counter() - started
        cpu_s = _cpu_s(vehicle.pid) - cpu_before
        with StepClient(("127.0.0.1", control)) as client:
            sim_s = client.time() / 1e6
            client.stop()
        vehicle.wait(timeout=30)
    finally:
        if vehicle.poll() is None:
            vehicle.kill()
            vehicle.wait()
    return wall_s, sim_s, cpu_s, (work / "out" / "report.json").read_bytes()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="paper_waypoints_conventional")
    parser.add_argument("--runs", type=int, default=2)
    args = parser.parse_args()
    print(f"load average before: {open('/proc/loadavg').read().split()[:3]}")
    reports = []
    print(f"{'run':>3s} {'wall s':>7s} {'simulated s':>11s} {'sim/wall':>8s} {'vehicle CPU s':>13s}")
    for run in range(args.runs):
        with tempfile.TemporaryDirectory() as tmp:
            wall_s, sim_s, cpu_s, report = _run(args.scenario, Path(tmp))
        reports.append(report)
        print(f"{run + 1:3d} {wall_s:7.2f} {sim_s:11.2f} {sim_s / wall_s:7.2f}x {cpu_s:13.2f}")
    same = all(report == reports[0] for report in reports)
    print(f"{args.scenario}: {'every report the same bytes' if same else 'REPORTS DIFFER'} over {args.runs} runs")
    print(f"load average after: {open('/proc/loadavg').read().split()[:3]}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
