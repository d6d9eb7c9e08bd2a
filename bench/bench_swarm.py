"""How many vehicles this machine runs in real time: `slidequad-sitl --count N` at 1x, N = 1, 2, 3, ...

    python bench/bench_swarm.py [--counts 1,2,3,4,6,8,10] [--warmup-s 10] [--duration-s 20] [--keep-going]

For each N (stopping after the first N at which some vehicle falls behind, unless --keep-going):
one supervisor with N vehicle processes, disarmed on the ground, telemetry on (a send-first GCS
link to one local UDP sink that reads and drops everything, so every stream is built, packed and
sent; flight logs on, as in any CLI run). Each vehicle runs `--warmup-s` + `--duration-s`
simulated seconds and, with `--stats-after`, measures only the last `--duration-s`: steady state.
The warm-up leaves out each vehicle's own start (imports, numba's cache load, first calls) and the
other vehicles' starts, which take a core each for about a second and a half and starve the ones
already flying; the bench checks that every vehicle was up (its banner printed) before any
vehicle's measurement began, and marks the row otherwise. A vehicle is on schedule when every
task's lateness p99 is at most one base tick (1000 us) and no release was skipped.

Prints per N: the worst lateness p99 of any task of any vehicle, skipped releases, CPU per vehicle
in steady state (each vehicle process's CPU over its measured window, as a share of one core:
median and max of the vehicles), for comparison the CPU per vehicle over the whole run start-up
included (getrusage of the reaped children / wall time of the run), the spread of the vehicles'
boots, the real-time factor of the slowest vehicle, and the tasks that missed (vehicle:task
p99/skipped); then the largest N up to which every vehicle was on schedule. /proc/loadavg before
and after.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time

from udp_sink import telemetry_sink

BASE_TICK_US = 1000
TIMEOUT_MARGIN_S = 60.0  # startup and shutdown on top of the simulated duration
BANNER = "slidequad-sitl: vehicle on the ground"  # a vehicle prints it just before its scheduler starts


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def run_swarm(count: int, warmup_s: float, duration_s: float, port: int) -> tuple[list[dict], float, float, float]:
    """The vehicles' summaries (steady state), their CPU seconds over the whole run, its wall
    seconds, and the wall seconds between the first vehicle's boot and the last one's."""
    with tempfile.TemporaryDirectory() as state_dir:
        argv = [sys.executable, "-m", "firmware_sim.sitl_cli", "--count", str(count),
                "--duration", str(warmup_s + duration_s), "--stats-after", str(warmup_s),
                "--json-summary", "--no-default-links", "--gcs", f"127.0.0.1:{port}", "--state-dir", state_dir,
                "--wipe", "--status-interval", "0"]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        wall0 = time.perf_counter()
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=dict(os.environ, PYTHONUNBUFFERED="1"))
        timer = threading.Timer(warmup_s + duration_s + TIMEOUT_MARGIN_S, proc.kill)
        timer.start()
        errors = []
        err_reader = threading.Thread(target=lambda: errors.extend(proc.stderr), daemon=True)
        err_reader.start()
        boots, lines = [], []
        for line in proc.stdout:
            if BANNER in line:
                boots.append(time.perf_counter())
            lines.append(line)
        proc.wait()
        wall = time.perf_counter() - wall0
        timer.cancel()
        err_reader.join(timeout=5.0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"--count {count} exited with {proc.returncode}:\n{''.join(errors)}")
    summary = json.loads(lines[-1])
    summaries = summary if isinstance(summary, list) else [dict(summary, system_id=1)]  # --count 1: a plain run
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return summaries, cpu, wall, max(boots) - min(boots) if len(boots) == count else float("inf")


def misses(summary: dict) -> list[str]:
    """The tasks of one vehicle that were not on schedule."""
    return [f"{summary['system_id']}:{t['task']} {t['lateness_p99_us']}us/{t['skipped']}" for t in summary["tasks"]
            if t["lateness_p99_us"] > BASE_TICK_US or t["skipped"] > 0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--counts", default="1,2,3,4,6,8,10", help="comma-separated vehicle counts, ascending")
    parser.add_argument("--warmup-s", type=float, default=10.0, help="simulated seconds left out of the figures")
    parser.add_argument("--duration-s", type=float, default=20.0, help="simulated seconds measured")
    parser.add_argument("--keep-going", action="store_true", help="run every count, even after one falls behind")
    args = parser.parse_args()
    counts = [int(c) for c in args.counts.split(",")]
    print(f"{os.cpu_count()} CPUs; load average before: {loadavg()}")
    print(f"steady state: {args.duration_s:g} s measured after a {args.warmup_s:g} s warm-up (start-up excluded)")
    print(f"{'N':>3s} {'on schedule':>11s} {'worst p99 us':>12s} {'(task)':18s} {'skipped':>7s} "
          f"{'CPU %/vehicle':>13s} {'(max)':>5s} {'whole run':>9s} {'boot spread s':>13s} {'RTF min':>7s}")
    largest, all_good = 0, True
    with telemetry_sink() as (_, port):
        for count in counts:
            summaries, cpu_s, wall_s, spread_s = run_swarm(count, args.warmup_s, args.duration_s, port)
            tasks = [(t["lateness_p99_us"], t["task"]) for s in summaries for t in s["tasks"]]
            worst_p99, worst_task = max(tasks)
            skipped = sum(t["skipped"] for s in summaries for t in s["tasks"])
            missed = [task for s in summaries for task in misses(s)]
            good = sum(not misses(s) for s in summaries)
            rtf = min(s["real_time_factor"] for s in summaries)
            cpus = [s["cpu_percent"] for s in summaries]
            overlapped = spread_s >= args.warmup_s  # some vehicle measured while another was still booting
            print(f"{count:3d} {f'{good}/{count}':>11s} {worst_p99:12d} {worst_task:18s} {skipped:7d} "
                  f"{statistics.median(cpus):13.1f} {max(cpus):5.1f} {100 * cpu_s / wall_s / count:9.1f} "
                  f"{spread_s:13.1f} {rtf:7.3f}"
                  + ("  WARM-UP TOO SHORT: a vehicle booted inside another's window" if overlapped else "")
                  + (f"  missed: {', '.join(missed[:4])}{' ...' if len(missed) > 4 else ''}" if missed else ""),
                  flush=True)
            all_good = all_good and good == count and not overlapped
            if all_good:
                largest = count
            elif not args.keep_going:
                break
    print(f"largest N with every vehicle on schedule: {largest}")
    print(f"load average after: {loadavg()}")


if __name__ == "__main__":
    main()
