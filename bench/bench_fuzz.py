"""A flood of hostile datagrams while the vehicle flies a mission: what it costs the flight.

    python bench/bench_fuzz.py [--datagrams 100000] [--rate 4000] [--seed 1] [--timing paced free-running]

For each timing mode the same mission (the paper's four waypoints, then land) is flown twice at 1x
by an in-process vehicle: once quietly, once while another process sends `--datagrams` hostile
datagrams (gcs_scripts/fuzz.py, every kind mixed) at `--rate` per second to the port its ground
station uses. A ground station in a third process beats once a second and times the vehicle's
heartbeats on the wall clock. Printed per mode: the datagrams sent and what became of them (read,
parsed, bad, dropped by the vehicle's budget or by the kernel), control releases skipped, the
longest heartbeat gap, the largest distance between the two flights' tracks (truth, 50 Hz),
whether the stored mission is byte-identical afterwards, internal errors, and the receive task's
cost. Paced lockstep (the default mode) never skips a release by construction; free-running is
where a flood that took the CPU would show up as skipped releases.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import pickle
import queue
import socket
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ALIGN_S = 3.0
MISSION_S = 32.0
SETTLE_S = 6.0  # past the mission server's transfer time-out: a partial upload from the flood is gone
TRACE_HZ = 50
CONTROL_TASKS = ("sensors_imu", "estimator", "position_control", "attitude_control", "arm_control",
                 "actuator_output")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _flood(port: int, count: int, rate: float, seed: int, ready, start, done) -> None:
    """Another process: `count` hostile datagrams made (then `ready`), sent at `rate` per second
    once `start` is set."""
    from gcs_scripts.fuzz import HostileTraffic

    stream = HostileTraffic(seed).stream()
    datagrams = [next(stream).datagram for _ in range(count)]
    ready.set()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        start.wait(600)
        began = time.perf_counter()
        for index, datagram in enumerate(datagrams):
            due = began + index / rate
            if (ahead := due - time.perf_counter()) > 0:
                time.sleep(ahead)
            try:
                sock.sendto(datagram, ("127.0.0.1", port))
            except OSError:
                pass  # a full send buffer: the datagram is lost, as a radio's would be
    done.put(count)


def _ground_station(port: int, stop, result) -> None:
    """Another process: a GCS beating at 1 Hz, timing the vehicle's heartbeats on the wall clock."""
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    beats, next_beat = [], 0.0
    while not stop.is_set():
        now = time.monotonic()
        if now >= next_beat:
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            next_beat = now + 1.0
        msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)
        if msg is not None:
            beats.append(time.monotonic())
    conn.close()
    gaps = [b - a for a, b in zip(beats, beats[1:])]
    result.put((len(beats), max(gaps) if gaps else math.inf))


def _mission():
    from pymavlink.dialects.v20 import common as mavlink

    from slidequad_fc.mission_items import MissionItem
    from slidequad_fc.trajectories import PAPER_WAYPOINTS_M
    from slidequad_fc.geodesy import GeodeticPoint, LocalProjection
    from firmware_sim.sitl import SitlConfig

    projection = LocalProjection(SitlConfig().home)
    items = []
    for seq, (north, east, up) in enumerate(PAPER_WAYPOINTS_M + ((2.0, 3.0, 0.0),)):
        point: GeodeticPoint = projection.to_geodetic(north, east, 0.0)
        command = mavlink.MAV_CMD_NAV_WAYPOINT if seq < len(PAPER_WAYPOINTS_M) else mavlink.MAV_CMD_NAV_LAND
        items.append(MissionItem(seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, 0, 1, 0.0, 0.0, 0.0,
                                 math.nan, round(point.lat_deg * 1e7), round(point.lon_deg * 1e7), up))
    return items


def fly(timing: str, flood: dict | None, seed: int) -> dict:
    """One flight; `flood`: {"datagrams", "rate", "seed"} or None."""
    from pymavlink.dialects.v20 import common as mavlink

    from firmware_sim.runtime.scheduler import Task
    from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig
    from slidequad_fc.modes import NavState

    context = multiprocessing.get_context("spawn")
    port = _free_port()
    stop, gcs_result = context.Event(), context.Queue()
    gcs = context.Process(target=_ground_station, args=(port, stop, gcs_result))
    ready, start, flood_done = context.Event(), context.Event(), context.Queue()
    flooder = None
    if flood is not None:
        flooder = context.Process(target=_flood, args=(port, flood["datagrams"], flood["rate"], flood["seed"],
                                                       ready, start, flood_done))
        flooder.start()
        if not ready.wait(600):
            raise RuntimeError("the flood process did not get ready")
    gcs.start()
    config = SitlConfig(timing=timing, speedup=1.0, seed=seed,
                        link=LinkConfig(default_links=False, listen=(("127.0.0.1", port),)))
    trace = []
    try:
        with Sitl(config) as sitl:
            firmware = sitl.firmware
            sitl.add_task(Task("trace", lambda now: trace.append(tuple(sitl.plant.state[:3])), TRACE_HZ, 200, 90))
            firmware.missions.replace(mavlink.MAV_MISSION_TYPE_MISSION, _mission())
            stored = pickle.dumps(firmware.missions.mission())
            sitl.run_for(ALIGN_S)
            sitl.reset_stats()
            assert firmware.commander.set_nav_mode(NavState.MISSION, sitl.now_us()).accepted
            assert firmware.arm(sitl.now_us()).accepted
            start.set()
            wall_start = time.perf_counter()
            sitl.run_for(MISSION_S)
            sent = 0
            while flooder is not None and not sent:  # the vehicle flies on till the flood has ended
                try:
                    sent = flood_done.get_nowait()
                except queue.Empty:
                    sitl.run_for(1.0)
            flood_wall_s = time.perf_counter() - wall_start
            sitl.run_for(SETTLE_S)
            summary = sitl.summary()
            vehicle = sitl.mavlink
            result = {
                "trace": trace, "sent": sent, "flood_wall_s": flood_wall_s,
                "mission_identical": pickle.dumps(firmware.missions.mission()) == stored,
                "landed_disarmed": not firmware.armed and sitl.plant.on_ground,
                "internal_errors": sorted(vehicle._failed_kinds),
                "rx": next(iter(summary["link_rx"].values())),
                "skipped": summary["skipped_releases"],
                "skipped_control": sum(t["skipped"] for t in summary["tasks"] if t["task"] in CONTROL_TASKS),
                "real_time_factor": summary["real_time_factor"],
                "cpu_ms_per_sim_s": summary["cpu_ms_per_sim_s"],
                "rx_task": next(t for t in summary["tasks"] if t["task"] == "mavlink_rx"),
            }
    finally:
        stop.set()
        beats, gap = gcs_result.get(timeout=30)
        gcs.join(10)
        if flooder is not None:
            flooder.join(10)
    result.update(heartbeats=beats, max_heartbeat_gap_s=gap)
    return result


def _track_difference_m(a: list, b: list) -> float:
    n = min(len(a), len(b))
    return max(math.dist(p, q) for p, q in zip(a[:n], b[:n])) if n else math.inf


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--datagrams", type=int, default=100_000)
    parser.add_argument("--rate", type=float, default=4000.0, help="hostile datagrams per wall second")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--timing", nargs="+", default=["paced", "free-running"])
    args = parser.parse_args(argv)
    print(f"load average before: {os.getloadavg()[0]:.2f}; {args.datagrams} hostile datagrams at "
          f"{args.rate:g}/s per flooded flight, mission {MISSION_S:g} s at 1x", flush=True)
    failures = 0
    for timing in args.timing:
        quiet = fly(timing, None, args.seed)
        flooded = fly(timing, {"datagrams": args.datagrams, "rate": args.rate, "seed": args.seed}, args.seed)
        rx, task = flooded["rx"], flooded["rx_task"]
        difference = _track_difference_m(quiet["trace"], flooded["trace"])
        print(f"\n== {timing} ==")
        print(f"flood: {flooded['sent']} sent during {flooded['flood_wall_s']:.1f} s of flight; vehicle read "
              f"{rx['datagrams']} datagrams ({rx['bytes']} bytes), parsed {rx['messages']} messages, "
              f"{rx['bad_data']} bad; dropped {rx['backlog_dropped']} (backlog full) + {rx['kernel_dropped']} "
              f"(socket buffer full); {rx['deferred_ticks']} ticks over the receive budget")
        print(f"releases skipped: {flooded['skipped']} ({flooded['skipped_control']} of control tasks); "
              f"quiet flight: {quiet['skipped']}")
        print(f"heartbeat: {flooded['heartbeats']} seen, longest gap {flooded['max_heartbeat_gap_s']:.2f} s "
              f"(quiet {quiet['max_heartbeat_gap_s']:.2f} s)")
        print(f"track: largest distance from the quiet flight {difference:.4f} m; mission byte-identical: "
              f"{flooded['mission_identical']}; landed and disarmed: {flooded['landed_disarmed']}; internal "
              f"errors: {flooded['internal_errors'] or 'none'}")
        print(f"receive task: mean {task['mean_exec_us']:.0f} us (quiet {quiet['rx_task']['mean_exec_us']:.0f} us), "
              f"overruns {task['overruns']} of {task['runs']}; CPU {flooded['cpu_ms_per_sim_s']} ms per simulated "
              f"second (quiet {quiet['cpu_ms_per_sim_s']}); real-time factor {flooded['real_time_factor']} "
              f"(quiet {quiet['real_time_factor']})")
        survived = (flooded["max_heartbeat_gap_s"] <= 1.5 and flooded["mission_identical"]
                    and not flooded["internal_errors"] and flooded["landed_disarmed"])
        if timing == "free-running":  # the plant on the wall clock: load skips releases, flood or not
            print("verdict:", "SURVIVED" if survived else "FAIL", "(free-running is a timing study: its skips and "
                  "track follow the machine's load, so they are reported, not judged)")
            failures += not survived
            continue
        ok = survived and flooded["skipped_control"] == 0 and difference <= 0.05
        failures += not ok
        print("verdict:", "PASS" if ok else "FAIL")
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
