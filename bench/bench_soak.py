"""Soak: hours of simulated time of repeated missions, a GCS attached over UDP loopback, and what
changes between the start and the end: the vehicle's memory and each task's execution time.

    python bench/bench_soak.py                       # 2 simulated hours in lockstep, flat out
    python bench/bench_soak.py --sim-hours 0.2       # the quick check (12 simulated minutes)
    python bench/bench_soak.py --speedup 10          # paced at 10x instead of flat out
    python bench/bench_soak.py --no-tracemalloc      # memory by RSS only

The vehicle runs in a child process of this script, built with the `Sitl` API as `slidequad-sitl`
builds it (lockstep, flight logs and a state directory on, a udpin endpoint the GCS talks to), so
the script can measure inside it. The GCS is this process: the ground station's own client
(gcs_scripts: mission_client, mission_flight, param_client), heartbeating at 1 Hz of wall time and
receiving the vehicle's telemetry streams at PX4's GCS-link rates plus the fly view's track rates.
Each round (seeded, different every round): the control mode (conventional, arm only, combined,
in turn), 3-6 waypoints within 6 m of where the vehicle stands at 1.5-4 m, an acceptance radius, a
hold time, sometimes a speed change, then a landing or a return to launch; the GCS uploads it,
downloads it back and compares, arms, starts it and follows it until landed and disarmed. Rounds
repeat until `--sim-hours` of the vehicle's time have passed.

What it prints, and how the measurements are kept apart:
- Per task, the median and p99 execution time (the scheduler's own measurement of each run, on the
  wall clock) in the first and the last `--window-min` of simulated time, and their ratio; runs,
  skipped releases (0 in lockstep) and budget overruns over the whole run.
- Memory of the vehicle process: RSS (/proc/self/status) at boot, after the first mission, at the
  end of the first window and at the end, its slope from the end of the first window to where
  tracemalloc starts (tracemalloc's own tables raise it for good), and the peak (VmHWM).
  tracemalloc slows Python down about four times, so it runs only *between* the two timing
  windows, for `--trace-min` simulated minutes ending where the last window starts: snapshot A
  two minutes in, snapshot B at the end (then stopped); it prints the traced current / peak and
  the top growth sites from A to B.
- Missions flown and failed (with the reason), upload/download mismatches, the GCS's view of the
  link: vehicle heartbeat gaps (max, wall seconds; gaps during the vehicle's own snapshot pauses
  counted apart), messages received, packets lost by sequence number.
- The load average at the start and the end, and the wall time.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import random
import statistics
import sys
import tempfile
import time
from array import array
from pathlib import Path

import numpy as np

from gcs_scripts import mission_client as mc
from gcs_scripts import mission_flight, param_client
from gcs_scripts.fly_mission import same_items
from gcs_scripts.mission_flight import MissionTracker
from gcs_scripts.plan_files import PlanItem

mavlink = mc.mavlink
PROBE_TASK = "soak_probe"
PROBE_RATE_HZ = 1
PROBE_PRIORITY = 90               # after everything the vehicle runs, as the tests' probes
RSS_SAMPLE_S = 60                 # one RSS sample per simulated minute
CONTROL_MODES = (0, 1, 2)         # SQ_CTRL_MODE: conventional, arm_only, combined
MODE_NAMES = ("conventional", "arm_only", "combined")
READY_TIMEOUT_S = 300.0           # the vehicle's boot (kernels compiled after an install)
REPORT_TIMEOUT_S = 600.0
TOP_SITES = 12
TRACE_SETTLE_S = 120.0            # snapshot A this long after tracing starts (tracemalloc's own tables fill)


# ---- the vehicle's process -----------------------------------------------------------------------

def _status_kb(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise KeyError(field)


class _ExecWindows:
    """One task's execution times in its first `runs` runs and its last `runs` runs (a ring), fed by
    the scheduler's own `TaskStats.record` (so the figure is the one `--json-summary` averages);
    the arrays are allocated up front, so recording allocates nothing."""

    def __init__(self, stats, runs: int):
        self.runs, self.count = runs, 0
        self.first, self.last = array("q", bytes(8 * runs)), array("q", bytes(8 * runs))
        self._record = stats.record
        stats.record = self  # the instance's attribute: the scheduler's frames hold this TaskStats

    def __call__(self, exec_ns: int) -> None:
        self._record(exec_ns)
        k = self.count
        if k < self.runs:
            self.first[k] = exec_ns
        self.last[k % self.runs] = exec_ns
        self.count = k + 1

    def figures(self) -> dict:
        """Median and p99 [us] of each window (they overlap when the run is shorter than two)."""
        n = min(self.count, self.runs)
        first = np.frombuffer(self.first, dtype=np.int64)[:n] / 1000
        last = np.frombuffer(self.last, dtype=np.int64)[:n] / 1000
        return {"runs_per_window": n, "first_median_us": float(np.median(first)),
                "first_p99_us": float(np.percentile(first, 99)), "last_median_us": float(np.median(last)),
                "last_p99_us": float(np.percentile(last, 99))}


class _Probe:
    """A 1 Hz task in the vehicle: RSS samples, the bench's requests over the pipe ("mark", "stop"),
    and tracemalloc between the timing windows. Its own pauses (snapshots) are recorded on the
    monotonic clock, which the GCS process shares, so heartbeat gaps they cause can be told apart."""

    def __init__(self, sitl, conn, window_s: float, end_s: float, trace_s: float, use_tracemalloc: bool):
        self.sitl, self.conn = sitl, conn
        self.window_s = window_s
        self.snapshot_b_s = end_s - window_s
        self.trace_start_s = max(window_s, self.snapshot_b_s - trace_s)
        self.snapshot_a_s = self.trace_start_s + min(TRACE_SETTLE_S, (self.snapshot_b_s - self.trace_start_s) / 4)
        self.use_tracemalloc = use_tracemalloc and self.trace_start_s < self.snapshot_b_s
        self.rss_kb: list[tuple[float, int]] = []
        self.marks: dict[str, tuple[float, int]] = {}
        self.pauses: list[tuple[float, float, str]] = []
        self.snapshot_a = None
        self.traced: dict = {}
        self.next_rss_s = 0.0

    def __call__(self, now_us: int) -> None:
        now_s = now_us * 1e-6
        if now_s >= self.next_rss_s:
            self.rss_kb.append((now_s, _status_kb("VmRSS")))
            self.next_rss_s += RSS_SAMPLE_S
        self._requests(now_s)
        if now_s >= self.window_s and "first window" not in self.marks:
            self._mark("first window", now_s)
        if self.use_tracemalloc and now_s >= self.trace_start_s and "tracing" not in self.marks:
            import tracemalloc
            self._mark("tracing", now_s)
            tracemalloc.start()
        if self.use_tracemalloc and "tracing" in self.marks and not self.traced:
            if now_s >= self.snapshot_a_s and self.snapshot_a is None:
                self.snapshot_a = self._snapshot("snapshot A")
            elif now_s >= self.snapshot_b_s and not self.traced:
                self._growth(now_s)

    def _requests(self, now_s: float) -> None:
        try:
            while self.conn.poll():
                kind, label = self.conn.recv()
                if kind == "mark":
                    self._mark(label, now_s)
                elif kind == "stop":
                    self.sitl.stop()
        except EOFError:  # the bench has gone: nobody to fly for
            self.sitl.stop()

    def _mark(self, label: str, now_s: float) -> None:
        self.marks[label] = (now_s, _status_kb("VmRSS"), time.monotonic())

    def _snapshot(self, label: str):
        import tracemalloc
        start = time.monotonic()
        snapshot = tracemalloc.take_snapshot().filter_traces((
            tracemalloc.Filter(False, tracemalloc.__file__), tracemalloc.Filter(False, "<frozen importlib._bootstrap*>"),
            tracemalloc.Filter(False, "<unknown>")))
        self.pauses.append((start, time.monotonic(), label))
        return snapshot

    def _growth(self, now_s: float) -> None:
        import tracemalloc
        current, peak = tracemalloc.get_traced_memory()
        snapshot_b = self._snapshot("snapshot B")
        start = time.monotonic()
        tracemalloc.stop()
        self._mark("tracing stopped", now_s)
        diff = snapshot_b.compare_to(self.snapshot_a, "lineno")
        self.traced = {"a_s": self.snapshot_a_s, "b_s": now_s, "current_b": current, "peak": peak,
                       "total_a": sum(s.size for s in self.snapshot_a.statistics("filename")),
                       "total_b": sum(s.size for s in snapshot_b.statistics("filename")),
                       "top": [(str(d.traceback), d.size_diff, d.count_diff, d.size) for d in diff[:TOP_SITES]]}
        self.snapshot_a = None
        self.pauses.append((start, time.monotonic(), "snapshot comparison"))


def vehicle_main(conn, options: dict) -> None:
    """The vehicle: runs until the bench says stop (or a safety margin past the planned end), then
    sends its report over the pipe."""
    from firmware_sim.runtime.pacing import LOCKSTEP, PACED
    from firmware_sim.runtime.scheduler import Task
    from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig

    window_s, end_s = options["window_s"], options["end_s"]
    with tempfile.TemporaryDirectory(prefix="soak-") as tmp:
        link = LinkConfig(default_links=False, listen=(("127.0.0.1", options["port"]),))
        config = SitlConfig(timing=PACED if options["speedup"] else LOCKSTEP, speedup=options["speedup"] or 1.0,
                            seed=options["seed"], link=link, state_dir=Path(tmp) / "state", wipe=True,
                            log_dir=None if options["no_log"] else Path(tmp) / "logs")
        with Sitl(config) as sitl:
            probe = _Probe(sitl, conn, window_s, end_s, options["trace_s"], options["tracemalloc"])
            sitl.add_task(Task(PROBE_TASK, probe, PROBE_RATE_HZ, 10_000_000, PROBE_PRIORITY))
            sitl.start()
            windows = {name: _ExecWindows(stats, int(window_s * 1_000_000 // stats.period_us))
                       for name, stats in sitl.scheduler.stats.items()}
            probe._mark("boot", sitl.now_us() * 1e-6)
            conn.send(("ready", sitl.now_us()))
            sitl.run_until(int((end_s + 1800) * 1e6))  # the bench stops it; this only bounds a lost bench
            summary = sitl.summary()
            logs_mb = sum(p.stat().st_size for p in (Path(tmp) / "logs").rglob("*") if p.is_file()) / 1e6 \
                if not options["no_log"] else 0.0
        conn.send(("report", {"summary": summary, "windows": {n: w.figures() for n, w in windows.items()},
                              "rss_kb": probe.rss_kb, "marks": probe.marks, "pauses": probe.pauses,
                              "traced": probe.traced, "end_rss_kb": _status_kb("VmRSS"),
                              "hwm_kb": _status_kb("VmHWM"), "logs_mb": logs_mb,
                              "tracemalloc": probe.use_tracemalloc, "window_s": window_s}))


# ---- the ground station ----------------------------------------------------------------------------

class LinkWatch:
    """A message hook on the GCS connection: heartbeats the vehicle at 1 Hz of wall time (from the
    hook, so only this thread writes to the connection), times the gaps between the vehicle's
    heartbeats, counts messages and keeps the vehicle's latest time_boot_ms."""

    def __init__(self):
        self.sent = self.received = self.heartbeats = 0
        self.last_sent = -math.inf
        self.last_heartbeat: float | None = None
        self.gaps: list[tuple[float, float]] = []  # (gap in s, when it ended), the longest kept
        self.boot_s = 0.0

    def __call__(self, master, msg) -> None:
        now = time.monotonic()
        if now - self.last_sent >= 1.0:
            master.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.sent, self.last_sent = self.sent + 1, now
        if msg.get_type() == "BAD_DATA":
            return
        self.received += 1
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            self.boot_s = max(self.boot_s, boot_ms / 1000)
        if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == mc.AUTOPILOT_COMPONENT:
            self.heartbeats += 1
            if self.last_heartbeat is not None:
                self.gaps.append((now - self.last_heartbeat, now))
                if len(self.gaps) > 64:
                    self.gaps.sort(reverse=True)
                    del self.gaps[16:]
            self.last_heartbeat = now


def round_mission(rng: random.Random, home: tuple[float, float, float]) -> tuple[list[PlanItem], bool]:
    """This round's items, and whether they end on the ground themselves (an RTL) or the GCS lands."""
    points = [(rng.uniform(-6, 6), rng.uniform(-6, 6), rng.uniform(1.5, 4.0)) for _ in range(rng.randint(3, 6))]
    items = mc.relative_waypoints(home[0], home[1], points, rng.choice((0.3, 0.5)), rng.choice((0.0, 0.5, 1.0)))
    if rng.random() < 0.3:
        speed = PlanItem(mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_FRAME_MISSION,
                         (1.0, rng.uniform(1.0, 3.0), -1.0, 0.0), 0.0, 0.0, 0.0)
        items.insert(1, speed)
    rtl = rng.random() < 0.5
    if rtl:
        items.append(PlanItem(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_FRAME_MISSION,
                              (0.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0))
    return items, rtl


def fly_round(master, rng: random.Random, origin, mode: int, timeout_s: float) -> dict:
    """One round; raises GcsError when the protocol or the flight fails."""
    param_client.set(master, "SQ_CTRL_MODE", float(mode))
    mc.wait_armable(master, timeout_s=60.0)
    home = mc.home_position(master)
    items, rtl = round_mission(rng, home)
    mc.upload_mission(master, items)
    mismatches = same_items(items, mc.download_mission(master), master)
    tracker = MissionTracker(master, master.target_system, items, origin, home[2])
    with mission_flight.tracking(master, [tracker]):
        mission_flight.arm_and_start(master, [tracker])
        mission_flight.fly(master, [tracker], timeout_s, progress=False)
    report = tracker.report()
    problems = list(report["errors"]) + mismatches
    if not report["all_reached"]:
        problems.append(f"reached {report['reached']} of {tracker.positional}")
    if not report["disarmed"]:
        problems.append("not disarmed")
    return {"mode": mode, "items": len(items), "rtl": rtl, "mission_s": report["mission_time_s"],
            "mismatches": len(mismatches), "problems": problems}


def recover(master, timeout_s: float = 120.0) -> None:
    """After a failed round: land and wait for the disarm, so the next round starts on the ground."""
    try:
        mc.land(master)
    except mc.GcsError:
        pass
    mc.recv(master, "HEARTBEAT", timeout_s, lambda m: m.get_srcComponent() == mc.AUTOPILOT_COMPONENT
            and not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def loadavg() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _receive(conn, kind: str, timeout_s: float, vehicle) -> object:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if conn.poll(1.0):
            got, payload = conn.recv()
            if got == kind:
                return payload
        elif not vehicle.is_alive():
            raise RuntimeError(f"the vehicle process ended (exit code {vehicle.exitcode}) before its {kind}")
    raise RuntimeError(f"no {kind} from the vehicle within {timeout_s:g} s")


def _free_port() -> int:
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def soak(args) -> tuple[dict, dict, LinkWatch, float]:
    end_s = args.sim_hours * 3600
    window_s = min(args.window_min * 60, end_s / 4)
    options = {"port": _free_port(), "seed": args.seed, "speedup": args.speedup, "window_s": window_s,
               "trace_s": args.trace_min * 60,
               "end_s": end_s, "tracemalloc": not args.no_tracemalloc, "no_log": args.no_log}
    context = multiprocessing.get_context("spawn")
    conn, child = context.Pipe()
    vehicle = context.Process(target=vehicle_main, args=(child, options), name="soak-vehicle")
    vehicle.start()
    child.close()
    rounds = {"flown": [], "failed": []}
    watch = LinkWatch()
    start_wall = time.monotonic()
    try:
        _receive(conn, "ready", READY_TIMEOUT_S, vehicle)
        master = mc.connect(f"udpout:127.0.0.1:{options['port']}", timeout_s=30.0)
        try:
            master.message_hooks.append(watch)
            mc.set_message_rates(master, mission_flight.TRACK_RATES_HZ)
            origin = mc.local_origin(master)
            rng = random.Random(args.seed)
            while watch.boot_s < end_s:
                mode = CONTROL_MODES[len(rounds["flown"]) % len(CONTROL_MODES)]
                try:
                    result = fly_round(master, rng, origin, mode, args.mission_timeout)
                except mc.GcsError as exc:
                    result = {"mode": mode, "problems": [str(exc)], "mismatches": 0}
                result["at_s"] = watch.boot_s
                rounds["flown"].append(result)
                if result["problems"]:
                    rounds["failed"].append(result)
                    recover(master)
                if len(rounds["flown"]) == 1:
                    conn.send(("mark", "after the first mission"))
                if not args.quiet and len(rounds["flown"]) % 10 == 0:
                    print(f"  {len(rounds['flown'])} missions, {watch.boot_s / 60:.1f} simulated min, "
                          f"{time.monotonic() - start_wall:.0f} s wall, {len(rounds['failed'])} failed", flush=True)
            lost, count = master.mav_loss, master.mav_count
        finally:
            master.close()
        conn.send(("stop", None))
        report = _receive(conn, "report", REPORT_TIMEOUT_S, vehicle)
        report["lost"], report["count"] = lost, count
    finally:
        vehicle.join(timeout=60)
        if vehicle.is_alive():
            vehicle.terminate()
            vehicle.join(timeout=30)
        conn.close()
    return report, rounds, watch, time.monotonic() - start_wall


# ---- the report -----------------------------------------------------------------------------------

def _mb(kb: int) -> str:
    return f"{kb / 1024:.1f} MB"


def print_report(args, report: dict, rounds: dict, watch: LinkWatch, wall_s: float) -> None:
    s = report["summary"]
    how = f"paced at {args.speedup:g}x" if args.speedup else "lockstep, flat out"
    print(f"\n{s['sim_time_s'] / 3600:.2f} simulated hours ({how}, seed {args.seed}) in {wall_s:.0f} s wall: "
          f"x{s['sim_time_s'] / wall_s:.1f}, vehicle CPU {s['cpu_ms_per_sim_s']:.1f} ms per simulated second"
          + ("" if args.no_log else f", flight logs {report['logs_mb']:.0f} MB"))
    flown, failed = rounds["flown"], rounds["failed"]
    per_mode = ", ".join(f"{name} {sum(1 for r in flown if r['mode'] == m)}" for m, name in enumerate(MODE_NAMES))
    times = [r["mission_s"] for r in flown if r.get("mission_s") is not None]
    print(f"missions flown {len(flown)} ({per_mode}; {sum(1 for r in flown if r.get('rtl'))} ending in RTL), "
          f"failures {len(failed)}, upload/download mismatches {sum(r['mismatches'] for r in flown)}; "
          f"mission time median {statistics.median(times) if times else 0:.1f} s (vehicle's clock)")
    for r in failed:
        print(f"  FAILED at {r['at_s'] / 60:.1f} min ({MODE_NAMES[r['mode']]}): {'; '.join(r['problems'])}")
    tasks = [t for t in s["tasks"] if t["task"] != PROBE_TASK]
    print(f"releases {sum(t['runs'] for t in tasks):,} ({len(tasks)} tasks), skipped {s['skipped_releases']}, "
          f"budget overruns {sum(t['overruns'] for t in tasks)} (wall-clock execution times, shared machine)")
    pauses = report["pauses"]
    gaps = sorted(watch.gaps, reverse=True)
    own = [g for g in gaps if any(start <= g[1] and g[1] - g[0] <= end for start, end, _ in pauses)]
    other = [g for g in gaps if g not in own]
    pause_text = ", ".join(f"{label} {end - start:.2f} s" for start, end, label in pauses) or "none"
    print(f"GCS: heartbeats sent {watch.sent} (1 Hz wall), vehicle heartbeats received {watch.heartbeats}, "
          f"max gap {other[0][0] if other else 0:.3f} s wall; during the vehicle's own pauses "
          f"({pause_text}): {own[0][0] if own else 0:.3f} s")
    print(f"GCS: messages received {watch.received:,} ({watch.received / wall_s:.0f} per wall second), "
          f"lost by sequence number {report['lost']} of {report['count'] + report['lost']}")
    _print_memory(report)
    print(f"\nper-task execution time [us] (the scheduler's measurement, wall clock), first "
          f"{report['window_s'] / 60:g} simulated minutes against the last:")
    print(f"  {'task':18s} {'runs':>10s} {'skip':>4s} {'over':>5s} {'median':>7s} {'->':>7s} {'ratio':>6s} "
          f"{'p99':>7s} {'->':>7s} {'ratio':>6s}")
    for t in tasks:
        w = report["windows"][t["task"]]
        print(f"  {t['task']:18s} {t['runs']:10d} {t['skipped']:4d} {t['overruns']:5d} "
              f"{w['first_median_us']:7.1f} {w['last_median_us']:7.1f} {w['last_median_us'] / w['first_median_us']:6.2f} "
              f"{w['first_p99_us']:7.1f} {w['last_p99_us']:7.1f} {w['last_p99_us'] / w['first_p99_us']:6.2f}")


def _print_memory(report: dict) -> None:
    marks, samples = report["marks"], report["rss_kb"]
    text = ", ".join(f"{label} ({at_s / 60:.1f} min) {_mb(kb)}" for label, (at_s, kb, _) in
                     sorted(marks.items(), key=lambda m: m[1][0]))
    ordered = sorted(marks.items(), key=lambda m: m[1][0])
    print("simulated time per wall second between these points: " + ", ".join(
        f"{a} -> {b} x{(sb - sa) / (wb - wa):.1f}" for (a, (sa, _, wa)), (b, (sb, _, wb)) in zip(ordered, ordered[1:])
        if wb > wa))
    print(f"vehicle RSS: {text}, at the end {_mb(report['end_rss_kb'])}; peak (VmHWM) {_mb(report['hwm_kb'])}")
    # tracemalloc's own tables raise the RSS for good: the slope is fitted before it starts
    start_s = marks["first window"][0] if "first window" in marks else 0.0
    end_s = marks["tracing"][0] if "tracing" in marks else math.inf
    span = [(t, kb) for t, kb in samples if start_s <= t <= end_s]
    if len(span) >= 3:
        t, kb = np.array(span, dtype=float).T
        slope = np.polyfit(t / 3600, kb / 1024, 1)[0]
        print(f"vehicle RSS from {t[0] / 60:.0f} to {t[-1] / 60:.0f} min, untraced ({len(span)} samples, one per "
              f"simulated minute): {_mb(int(kb.min()))} - {_mb(int(kb.max()))}, slope {slope:+.2f} MB per "
              f"simulated hour")
    traced = report["traced"]
    if not report["tracemalloc"]:
        print("tracemalloc: off")
        return
    if not traced:
        print("tracemalloc: the run ended before snapshot B")
        return
    (start_s, _, start_wall), (stop_s, _, stop_wall) = marks["tracing"], marks["tracing stopped"]
    print(f"tracemalloc from {start_s / 60:.1f} to {stop_s / 60:.1f} min (x{(stop_s - start_s) / (stop_wall - start_wall):.1f}"
          f" there, snapshots included): current "
          f"{traced['current_b'] / 1e6:.2f} MB, peak {traced['peak'] / 1e6:.2f} MB; live traced "
          f"{traced['total_a'] / 1e6:.2f} MB at A ({traced['a_s'] / 60:.1f} min), {traced['total_b'] / 1e6:.2f} MB "
          f"at B; top growth sites A -> B:")
    for where, size_diff, count_diff, size in traced["top"]:
        print(f"  {size_diff / 1024:+9.1f} KiB {count_diff:+7d} blocks (now {size / 1024:.1f} KiB)  "
              f"{_short(where)}")


def _short(where: str) -> str:
    for prefix in (str(Path(__file__).resolve().parents[1]) + os.sep, sys.prefix + os.sep):
        where = where.replace(prefix, "")
    return where


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sim-hours", type=float, default=2.0, help="simulated hours of missions (at least)")
    parser.add_argument("--speedup", type=float, default=None, help="paced at this factor (default: flat out)")
    parser.add_argument("--window-min", type=float, default=10.0,
                        help="simulated minutes compared at the start and the end (at most a quarter of the run)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--mission-timeout", type=float, default=300.0, help="wall seconds per mission")
    parser.add_argument("--trace-min", type=float, default=20.0,
                        help="simulated minutes traced by tracemalloc, ending where the last window starts")
    parser.add_argument("--no-tracemalloc", action="store_true")
    parser.add_argument("--no-log", action="store_true", help="without the vehicle's flight logs")
    parser.add_argument("--quiet", action="store_true", help="no progress line every 10 missions")
    parser.add_argument("--json", type=Path, help="also write every figure measured to this file")
    args = parser.parse_args()
    print(f"load average at the start: {loadavg()}")
    report, rounds, watch, wall_s = soak(args)
    if args.json is not None:
        args.json.write_text(json.dumps({"args": vars(args) | {"json": str(args.json)}, "vehicle": report,
                                         "rounds": rounds, "gcs": vars(watch), "wall_s": wall_s}) + "\n")
    print_report(args, report, rounds, watch, wall_s)
    print(f"\nload average at the end: {loadavg()}")
    return 1 if rounds["failed"] or report["summary"]["skipped_releases"] else 0


if __name__ == "__main__":
    sys.exit(main())
