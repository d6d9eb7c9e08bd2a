"""How many vehicles this machine runs at 1x: `slidequad-sitl --count N` (paced lockstep), N = 1, 5, 10, ...

    python bench/bench_swarm.py [--counts 1,5,10,20,30,40] [--warmup-s 10] [--duration-s 60] [--no-log]
                                [--keep-going]

For each N (stopping after the first N at which some vehicle falls behind, unless --keep-going):
one supervisor forking N vehicles, disarmed on the ground, telemetry on (a send-first GCS link to
one local UDP sink that reads and drops everything, so every stream is built, packed and sent),
flight logs on unless --no-log. Each vehicle runs `--warmup-s` + `--duration-s` simulated
seconds and, with `--stats-after`, measures only the last `--duration-s`: steady state. A vehicle
keeps up when it skipped no release (paced lockstep never does) and its achieved real-time factor
over the measured window is at least 0.97.

Prints per N: how many vehicles kept up, the slowest vehicle's achieved factor, skipped releases,
CPU per vehicle in steady state (each vehicle's process CPU over its window, as a share of one core:
median and max), memory per vehicle sampled in the middle of the window from /proc/PID/smaps_rollup
(RSS, PSS: its fair share of pages shared with its siblings and the supervisor, and USS: its own
pages; medians), and the supervisor's RSS; then the largest N at which every vehicle kept up.
/proc/loadavg before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time

from udp_sink import telemetry_sink

KEEP_UP_FACTOR = 0.97
TIMEOUT_MARGIN_S = 120.0  # start-up and shutdown on top of the simulated duration
PID_LINE = re.compile(r"^slidequad-sitl: vehicle sysid \d+: pid (\d+)$")
SMAPS_FIELD = re.compile(r"^(\w+):\s+(\d+) kB$")


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def memory_kb(pid: int) -> dict[str, int]:
    """Rss, Pss and Uss (private clean + dirty) of a process [kB]; empty if it is gone."""
    try:
        with open(f"/proc/{pid}/smaps_rollup") as f:
            kb = {m.group(1): int(m.group(2)) for m in map(SMAPS_FIELD.match, f) if m}
    except OSError:
        return {}
    return {"rss": kb["Rss"], "pss": kb["Pss"], "uss": kb["Private_Clean"] + kb["Private_Dirty"]}


def run_swarm(count: int, args, port: int) -> tuple[list[dict], list[dict], dict]:
    """The vehicles' summaries (steady state), their memory, and the supervisor's."""
    with tempfile.TemporaryDirectory() as state_dir:
        argv = [sys.executable, "-m", "firmware_sim.sitl_cli", "--count", str(count),
                "--duration", str(args.warmup_s + args.duration_s), "--stats-after", str(args.warmup_s),
                "--json-summary", "--no-default-links", "--gcs", f"127.0.0.1:{port}", "--state-dir", state_dir,
                "--wipe", "--status-interval", "0"] + (["--no-log"] if args.no_log else [])
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=dict(os.environ, PYTHONUNBUFFERED="1"))
        timer = threading.Timer(args.warmup_s + args.duration_s + TIMEOUT_MARGIN_S, proc.kill)
        timer.start()
        errors, lines, pids = [], [], []
        err_reader = threading.Thread(target=lambda: errors.extend(proc.stderr), daemon=True)
        err_reader.start()
        sampled: list[dict] = []
        sample_at = time.monotonic() + args.warmup_s + args.duration_s / 2  # mid-window at 1x

        def sample():
            while time.monotonic() < sample_at and proc.poll() is None:
                time.sleep(0.2)
            sampled.extend(m for m in (memory_kb(pid) for pid in pids) if m)
            if count > 1:
                sampled.append(dict(memory_kb(proc.pid), supervisor=True))
        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        if count == 1:
            pids.append(proc.pid)  # a plain run: the vehicle is the process itself
        for line in proc.stdout:
            if match := PID_LINE.match(line.strip()):
                pids.append(int(match.group(1)))
            lines.append(line)
        proc.wait()
        timer.cancel()
        err_reader.join(timeout=5.0)
        sampler.join(timeout=5.0)
    if proc.returncode != 0:
        raise RuntimeError(f"--count {count} exited with {proc.returncode}:\n{''.join(errors)}")
    summary = json.loads(lines[-1])
    summaries = summary if isinstance(summary, list) else [dict(summary, system_id=1)]  # --count 1: a plain run
    supervisor = next((m for m in sampled if m.get("supervisor")), {})
    return summaries, [m for m in sampled if not m.get("supervisor")], supervisor


def keeps_up(summary: dict) -> bool:
    return summary["skipped_releases"] == 0 and summary["real_time_factor"] >= KEEP_UP_FACTOR


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--counts", default="1,5,10,20,30,40", help="comma-separated vehicle counts, ascending")
    parser.add_argument("--warmup-s", type=float, default=10.0, help="simulated seconds left out of the figures")
    parser.add_argument("--duration-s", type=float, default=60.0, help="simulated seconds measured")
    parser.add_argument("--no-log", action="store_true", help="vehicles write no flight logs")
    parser.add_argument("--keep-going", action="store_true", help="run every count, even after one falls behind")
    args = parser.parse_args()
    counts = [int(c) for c in args.counts.split(",")]
    print(f"{os.cpu_count()} CPUs; load average before: {loadavg()}")
    print(f"steady state: {args.duration_s:g} s measured after a {args.warmup_s:g} s warm-up; "
          f"logs {'off' if args.no_log else 'on'}, telemetry on to one GCS port")
    print(f"{'N':>3s} {'kept up':>8s} {'slowest x':>9s} {'skipped':>7s} {'CPU %/vehicle':>13s} {'(max)':>6s} "
          f"{'RSS MB':>7s} {'PSS MB':>7s} {'USS MB':>7s} {'supervisor RSS MB':>17s}")
    largest, all_good = 0, True
    with telemetry_sink() as (_, port):
        for count in counts:
            summaries, memory, supervisor = run_swarm(count, args, port)
            good = sum(keeps_up(s) for s in summaries)
            slowest = min(s["real_time_factor"] for s in summaries)
            skipped = sum(s["skipped_releases"] for s in summaries)
            cpus = [s["cpu_percent"] for s in summaries]

            def median_mb(key):
                return statistics.median(m[key] for m in memory) / 1024 if memory else float("nan")
            print(f"{count:3d} {f'{good}/{count}':>8s} {slowest:9.3f} {skipped:7d} {statistics.median(cpus):13.1f} "
                  f"{max(cpus):6.1f} {median_mb('rss'):7.1f} {median_mb('pss'):7.1f} {median_mb('uss'):7.1f} "
                  f"{supervisor.get('rss', 0) / 1024:17.1f}", flush=True)
            all_good = all_good and good == count
            if all_good:
                largest = count
            elif not args.keep_going:
                break
    print(f"largest N with every vehicle keeping up at 1x: {largest}")
    print(f"load average after: {loadavg()}")


if __name__ == "__main__":
    main()
