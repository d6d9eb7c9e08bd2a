"""How long `slidequad-sitl` takes to come up: to its first HEARTBEAT, and from there to armable.

    python bench/bench_startup.py [--repeats 5] [--base REV]

Cold: the first start after an install, the numba kernels compiled anew (a fresh, empty
NUMBA_CACHE_DIR; without numba installed, cold and warm are the same). Warm: every later start,
the kernels loaded from that cache. Each start is a new `python -m firmware_sim.sitl_cli` process
(paced at 1x, one send-first link to a local UDP socket, no logs). Measured from the process's
launch to the first HEARTBEAT received, then to the first COMMAND_ACK accepting an arm command
(sent every 100 ms; the vehicle refuses until its pre-arm checks pass), after which the vehicle
is disarmed and stopped. Prints each start and the medians, and /proc/loadavg. With --base, the
same is measured for an earlier revision of this repository (checked out in a temporary git
worktree, with a numba cache of its own), its warm starts alternating with this tree's.
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

TIMEOUT_S = 120.0
ARM_RETRY_S = 0.1
REPO = Path(__file__).resolve().parents[1]


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def start_once(numba_cache_dir: str, tree: Path = REPO) -> tuple[float, float]:
    """(seconds to the first heartbeat, seconds from it to an accepted arm command) of the
    emulator in `tree`."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.02)
    parser = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    parser.robust_parsing = True
    with tempfile.TemporaryDirectory() as state_dir:
        env = dict(os.environ, NUMBA_CACHE_DIR=numba_cache_dir, PYTHONPATH=str(tree))
        launched = time.perf_counter()
        vehicle = subprocess.Popen([sys.executable, "-m", "firmware_sim.sitl_cli", "--no-default-links",
                                    "--gcs", "127.0.0.1:%d" % sock.getsockname()[1], "--no-log", "--wipe",
                                    "--state-dir", state_dir, "--status-interval", "0"],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, cwd=tree)
        heartbeat_s = armed_s = None
        last_arm = 0.0
        try:
            while time.perf_counter() - launched < TIMEOUT_S and armed_s is None:
                try:
                    data, address = sock.recvfrom(65535)
                except socket.timeout:
                    data, address = b"", None
                now = time.perf_counter()
                for msg in parser.parse_buffer(data) or ():
                    if msg.get_type() == "HEARTBEAT" and heartbeat_s is None:
                        heartbeat_s, vehicle_address = now - launched, address
                    elif (msg.get_type() == "COMMAND_ACK" and msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM
                          and msg.result == mavlink.MAV_RESULT_ACCEPTED):
                        armed_s = now - launched - heartbeat_s
                if heartbeat_s is not None and armed_s is None and now - last_arm >= ARM_RETRY_S:
                    last_arm = now
                    sock.sendto(parser.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                           1, 0, 0, 0, 0, 0, 0).pack(parser), vehicle_address)
            if armed_s is not None:
                sock.sendto(parser.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                       0, 0, 0, 0, 0, 0, 0).pack(parser), vehicle_address)
        finally:
            vehicle.terminate()
            _, err = vehicle.communicate(timeout=30)
            sock.close()
    if heartbeat_s is None or armed_s is None:
        raise SystemExit(f"the vehicle did not come up within {TIMEOUT_S:g} s:\n{err.decode()[-2000:]}")
    return heartbeat_s, armed_s


def report(name: str, cold: tuple[float, float], warm: list[tuple[float, float]]) -> None:
    print(f"{name}: cold start: first heartbeat {cold[0]:.2f} s, then armable {cold[1]:.2f} s")
    for k, (heartbeat_s, armed_s) in enumerate(warm, 1):
        print(f"{name}: warm start {k}: first heartbeat {heartbeat_s:.3f} s, then armable {armed_s:.2f} s")
    print(f"{name}: warm medians: first heartbeat {statistics.median(h for h, _ in warm):.3f} s, "
          f"then armable {statistics.median(a for _, a in warm):.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="warm starts")
    parser.add_argument("--base", help="also measure this earlier revision")
    args = parser.parse_args()
    print(f"load average before: {loadavg()}")
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"this tree": REPO}
        if args.base:
            trees[args.base] = Path(tmp) / "base"
            subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(trees[args.base]), args.base],
                           check=True, capture_output=True)
        try:
            caches = {name: tempfile.mkdtemp(dir=tmp) for name in trees}
            cold = {name: start_once(caches[name], tree) for name, tree in trees.items()}
            warm = {name: [] for name in trees}
            for _ in range(args.repeats):
                for name, tree in trees.items():
                    warm[name].append(start_once(caches[name], tree))
        finally:
            if args.base:
                subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(trees[args.base])],
                               capture_output=True)
    for name in trees:
        report(name, cold[name], warm[name])
    print(f"load average after: {loadavg()}")


if __name__ == "__main__":
    main()
