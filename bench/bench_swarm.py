"""How many vehicles this machine runs in real time: `slidequad-sitl --count N` at 1x, N = 1, 2, 3, ...

    python bench/bench_swarm.py [--counts 1,2,3,4,6,8,10] [--duration-s 20] [--keep-going]

For each N (stopping after the first N at which some vehicle falls behind, unless --keep-going):
one supervisor with N vehicle processes for `--duration-s` simulated seconds, disarmed on the ground, telemetry on (a
send-first GCS link to one local UDP sink that reads and drops everything, so every stream is
built, packed and sent; flight logs on, as in any CLI run). A vehicle is on schedule when every
task's lateness p99 is at most one base tick (1000 us) and no release was skipped. Prints per N:
the worst lateness p99 of any task of any vehicle, skipped releases, CPU (all vehicle processes,
as a share of one core over the whole run, start-up included, from getrusage of the reaped
children), the real-time factor of the slowest vehicle, and the tasks that missed (vehicle:task
p99/skipped); then the largest N up to which every vehicle was on schedule. /proc/loadavg before
and after.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import socket
import subprocess
import sys
import tempfile
import threading
import time

BASE_TICK_US = 1000
TIMEOUT_MARGIN_S = 60.0  # startup and shutdown on top of the simulated duration


@contextlib.contextmanager
def telemetry_sink():
    """A UDP socket on loopback that swallows what the vehicles send; yields its port."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(0.2)
    stop = threading.Event()

    def drain():
        while not stop.is_set():
            try:
                sink.recv(65535)
            except socket.timeout:
                pass
    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        yield sink.getsockname()[1]
    finally:
        stop.set()
        reader.join(timeout=2.0)
        sink.close()


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def run_swarm(count: int, duration_s: float, port: int) -> tuple[list[dict], float, float]:
    """The vehicles' summaries, their CPU seconds and the wall seconds of the whole run."""
    with tempfile.TemporaryDirectory() as state_dir:
        argv = [sys.executable, "-m", "firmware_sim.sitl_cli", "--count", str(count), "--duration", str(duration_s),
                "--json-summary", "--no-default-links", "--gcs", f"127.0.0.1:{port}", "--state-dir", state_dir,
                "--wipe", "--status-interval", "0"]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        wall0 = time.perf_counter()
        done = subprocess.run(argv, capture_output=True, text=True, timeout=duration_s + TIMEOUT_MARGIN_S,
                              env=dict(os.environ, PYTHONUNBUFFERED="1"))
        wall = time.perf_counter() - wall0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(f"--count {count} exited with {done.returncode}:\n{done.stderr}")
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    summaries = summary if isinstance(summary, list) else [dict(summary, system_id=1)]  # --count 1: a plain run
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return summaries, cpu, wall


def misses(summary: dict) -> list[str]:
    """The tasks of one vehicle that were not on schedule."""
    return [f"{summary['system_id']}:{t['task']} {t['lateness_p99_us']}us/{t['skipped']}" for t in summary["tasks"]
            if t["lateness_p99_us"] > BASE_TICK_US or t["skipped"] > 0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--counts", default="1,2,3,4,6,8,10", help="comma-separated vehicle counts, ascending")
    parser.add_argument("--duration-s", type=float, default=20.0)
    parser.add_argument("--keep-going", action="store_true", help="run every count, even after one falls behind")
    args = parser.parse_args()
    counts = [int(c) for c in args.counts.split(",")]
    print(f"{os.cpu_count()} CPUs; load average before: {loadavg()}")
    print(f"{'N':>3s} {'on schedule':>11s} {'worst p99 us':>12s} {'(task)':18s} {'skipped':>7s} "
          f"{'CPU % core':>10s} {'per vehicle':>11s} {'RTF min':>7s} {'wall s':>6s}")
    largest, all_good = 0, True
    with telemetry_sink() as port:
        for count in counts:
            summaries, cpu_s, wall_s = run_swarm(count, args.duration_s, port)
            tasks = [(t["lateness_p99_us"], t["task"]) for s in summaries for t in s["tasks"]]
            worst_p99, worst_task = max(tasks)
            skipped = sum(t["skipped"] for s in summaries for t in s["tasks"])
            missed = [task for s in summaries for task in misses(s)]
            good = sum(not misses(s) for s in summaries)
            rtf = min(s["real_time_factor"] for s in summaries)
            print(f"{count:3d} {f'{good}/{count}':>11s} {worst_p99:12d} {worst_task:18s} {skipped:7d} "
                  f"{100 * cpu_s / wall_s:10.1f} {100 * cpu_s / wall_s / count:11.1f} {rtf:7.3f} {wall_s:6.1f}"
                  + (f"  missed: {', '.join(missed[:4])}{' ...' if len(missed) > 4 else ''}" if missed else ""),
                  flush=True)
            all_good = all_good and good == count
            if all_good:
                largest = count
            elif not args.keep_going:
                break
    print(f"largest N with every vehicle on schedule: {largest}")
    print(f"load average after: {loadavg()}")


if __name__ == "__main__":
    main()
