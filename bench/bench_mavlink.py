"""What the vehicle's MAVLink side costs per tick, and mission transfer times and telemetry rates
over UDP loopback against `slidequad-sitl` at 1x.

    python bench/bench_mavlink.py [--tick-s 4] [--tick-repeats 3] [--sizes 4 500 5000] [--repeats 3]
                                  [--rate-window-s 5]

1. The cost of the two MAVLink tasks (`mavlink_rx` + `mavlink_tx`, mean CPU time per 250 Hz tick)
   in a vehicle on the ground, paced at 1x (as users run it: the process sleeps between ticks, so
   caches are cold and each system call costs more) and in lockstep, for `--tick-s` simulated
   seconds after a warm-up, `--tick-repeats` times (median, min, max): idle (both PX4 link kinds
   listening, no peer) and with PX4's default telemetry on both (a GCS link at NORMAL rates and an
   API link at ONBOARD rates, sending first to a UDP sink in another process, so every stream is
   built, packed and sent, and the receiver is woken as a GCS would be).
2. For each mission size: the median (and spread) of upload and download wall times with pymavlink
   (the vehicle running in real time, as a user's would). Then requested versus achieved rates of a
   few streams after SET_MESSAGE_INTERVAL, and the control loop's lateness over the whole run (from
   the emulator's exit summary), to show the transfers did not starve it.
Prints /proc/loadavg before and after.

Measured (part 1, rx + tx CPU per tick, medians of 7 runs of 4 s alternating with the implementation
before commit d89d9f4, in one process, on the shared 2-core machine at load average 3.6-5.4):
paced at 1x, idle 134.8 -> 29.5 us, default telemetry on both links 265.5 -> 176.1 us; in lockstep,
idle 81.2 -> 12.6 us, telemetry 186.0 -> 121.0 us. What is left idle is the one select; with
telemetry, pymavlink's packing and one sendto per endpoint and tick.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Callable

from udp_sink import telemetry_sink

from firmware_sim.mavlink.link import Link, UdpEndpoint
from firmware_sim.mavlink.profiles import PROFILES
from firmware_sim.mavlink.vehicle import LINK_RATE_HZ, MavlinkVehicle
from firmware_sim.runtime.pacing import LOCKSTEP, PACED
from firmware_sim.runtime.scheduler import Task
from firmware_sim.sitl import Sitl, SitlConfig
from gcs_scripts import mission_client as mc
from gcs_scripts.plan_files import PlanItem

mavlink = mc.mavlink
TICK_WARM_UP_S = 2.0  # the estimator aligns and every builder has run once before the measured window
REQUESTED_HZ = {"ATTITUDE": 50.0, "GLOBAL_POSITION_INT": 20.0, "LOCAL_POSITION_NED": 30.0, "VFR_HUD": 10.0,
                "SYS_STATUS": 2.0}


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _mission(size: int) -> list[PlanItem]:
    points = [(10.0 * (k % 20), 10.0 * (k // 20 % 20), 5.0 + k % 7) for k in range(size)]
    return mc.relative_waypoints(47.397742, 8.545594, points)


def default_links(firmware, sink: tuple[str, int] | None) -> MavlinkVehicle:
    """PX4's two link kinds, sending first to `sink`, or (None) listening with no peer."""
    link = Link([UdpEndpoint(kind, ("127.0.0.1", 0), 1, 1, remote=sink) for kind in ("gcs", "api")])
    return MavlinkVehicle(firmware, link, {e: e.name for e in link.endpoints}, PROFILES["px4"], 1)


class _CpuMeter:
    """Runs a task and adds up the CPU time of this thread it took: on a shared machine a wall-clock
    measure would count the time other processes had the core."""

    def __init__(self, run: Callable[[int], None]):
        self.run, self.total_ns, self.calls = run, 0, 0

    def __call__(self, now_us: int) -> None:
        start_ns = time.thread_time_ns()
        self.run(now_us)
        self.total_ns += time.thread_time_ns() - start_ns
        self.calls += 1

    def mean_us(self) -> float:
        return self.total_ns / self.calls / 1000


def tick_cost_us(sink: tuple[str, int] | None, seconds: float, timing: str = PACED,
                 make_vehicle: Callable = default_links) -> float:
    """CPU time of rx + tx per tick [us] of `make_vehicle(firmware, sink)`'s tasks, less what the
    meter itself costs (measured on an empty task in the same run)."""
    with Sitl(SitlConfig(timing=timing, seed=1)) as sitl:
        vehicle = make_vehicle(sitl.firmware, sink)
        try:
            meters = []
            for task in vehicle.tasks() + (Task("meter_zero", lambda now_us: None, LINK_RATE_HZ, 100, 22),):
                meters.append(_CpuMeter(task.run))
                sitl.add_task(dataclasses.replace(task, run=meters[-1]))
            sitl.run_for(TICK_WARM_UP_S)
            for meter in meters:
                meter.total_ns = meter.calls = 0
            sitl.run_for(seconds)
        finally:
            vehicle.close()
    rx, tx, zero = (meter.mean_us() for meter in meters)
    return rx + tx - 2 * zero


def _loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def _transfer_times(master, size: int, repeats: int) -> tuple[list[float], list[float]]:
    ups, downs = [], []
    items = _mission(size)
    for _ in range(repeats):
        start = time.perf_counter()
        mc.upload_mission(master, items, timeout_s=120.0)
        ups.append(time.perf_counter() - start)
        start = time.perf_counter()
        got = mc.download_mission(master, timeout_s=120.0)
        downs.append(time.perf_counter() - start)
        assert len(got) == size
    return ups, downs


def _rates(master, window_s: float) -> dict[str, float]:
    for name, hz in REQUESTED_HZ.items():
        msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
        mc.command(master, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
    counts = dict.fromkeys(REQUESTED_HZ, 0)
    end = time.perf_counter() + window_s
    while time.perf_counter() < end:
        msg = master.recv_match(blocking=True, timeout=0.1)
        if msg is not None and msg.get_type() in counts:
            counts[msg.get_type()] += 1
    return {name: count / window_s for name, count in counts.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[4, 500, 5000])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rate-window-s", type=float, default=5.0)
    parser.add_argument("--tick-s", type=float, default=4.0, help="simulated seconds per tick-cost sample (0: skip)")
    parser.add_argument("--tick-repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"load average {_loadavg()}")
    if args.tick_s > 0:
        with telemetry_sink() as sink:
            for timing, how in ((PACED, "paced at 1x"), (LOCKSTEP, "in lockstep (flat out)")):
                print(f"\nMAVLink rx + tx, CPU per 250 Hz tick, {how}, on the ground, "
                      f"{args.tick_repeats} x {args.tick_s:g} s:")
                for name, target in (("idle (listening, no peer)", None), ("default telemetry, GCS + API links", sink)):
                    costs = [tick_cost_us(target, args.tick_s, timing) for _ in range(args.tick_repeats)]
                    print(f"  {name:36s} median {statistics.median(costs):6.1f} us "
                          f"(min {min(costs):.1f}, max {max(costs):.1f})")
        print()
    port = _free_port()
    with tempfile.TemporaryDirectory() as state:
        vehicle = subprocess.Popen([sys.executable, "-m", "firmware_sim.sitl_cli", "--no-default-links", "--listen",
                                    f"127.0.0.1:{port}", "--state-dir", state, "--status-interval", "0",
                                    "--json-summary"], stdout=subprocess.PIPE, text=True,
                                   env=dict(os.environ, PYTHONUNBUFFERED="1"))
        try:
            time.sleep(2.0)
            master = mc.connect(f"udpout:127.0.0.1:{port}")
            print(f"{'items':>6s} {'upload median s':>16s} {'min':>7s} {'max':>7s} {'download median s':>18s} "
                  f"{'min':>7s} {'max':>7s}")
            for size in args.sizes:
                ups, downs = _transfer_times(master, size, args.repeats)
                print(f"{size:6d} {statistics.median(ups):16.3f} {min(ups):7.3f} {max(ups):7.3f} "
                      f"{statistics.median(downs):18.3f} {min(downs):7.3f} {max(downs):7.3f}")
            print(f"\n{'stream':22s} {'requested Hz':>12s} {'achieved Hz':>12s}")
            for name, achieved in _rates(master, args.rate_window_s).items():
                print(f"{name:22s} {REQUESTED_HZ[name]:12.1f} {achieved:12.1f}")
            master.close()
        finally:
            vehicle.terminate()
            out, _ = vehicle.communicate(timeout=30)
    summary = json.loads(out.strip().splitlines()[-1])
    print(f"\ncontrol loop over the run ({summary['sim_time_s']:.0f} s at 1x):")
    for task in summary["tasks"]:
        if task["task"] in ("attitude_control", "position_control", "mavlink_rx", "mavlink_tx"):
            print(f"  {task['task']:18s} lateness p50 {task['lateness_p50_us']} us, p99 {task['lateness_p99_us']} us, "
                  f"max {task['lateness_max_us']} us; overruns {task['overruns']}, skipped {task['skipped']}")
    print(f"load average {_loadavg()}")


if __name__ == "__main__":
    main()
