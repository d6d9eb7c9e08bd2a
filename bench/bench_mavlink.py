"""Mission transfer times and telemetry rates over UDP loopback, against `slidequad-sitl` at 1x.

    python bench/bench_mavlink.py [--sizes 4 500 5000] [--repeats 3] [--rate-window-s 5]

For each mission size: the median (and spread) of upload and download wall times with pymavlink
(the vehicle running in real time, as a user's would). Then requested versus achieved rates of a
few streams after SET_MESSAGE_INTERVAL, and the control loop's lateness over the whole run (from
the emulator's exit summary), to show the transfers did not starve it.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time

from gcs_scripts import mission_client as mc
from gcs_scripts.plan_files import PlanItem

mavlink = mc.mavlink
REQUESTED_HZ = {"ATTITUDE": 50.0, "GLOBAL_POSITION_INT": 20.0, "LOCAL_POSITION_NED": 30.0, "VFR_HUD": 10.0,
                "SYS_STATUS": 2.0}


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _mission(size: int) -> list[PlanItem]:
    points = [(10.0 * (k % 20), 10.0 * (k // 20 % 20), 5.0 + k % 7) for k in range(size)]
    return mc.relative_waypoints(47.397742, 8.545594, points)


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
    args = parser.parse_args()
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


if __name__ == "__main__":
    main()
