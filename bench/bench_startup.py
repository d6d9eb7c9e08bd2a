"""How long `slidequad-sitl` takes to come up: to its first HEARTBEAT, and from there to armable.

    python bench/bench_startup.py [--cold 3] [--repeats 5] [--base REV]

Cold: the first start of a fresh clone, its numba kernels compiled anew. Each cold start runs in a
fresh copy of the tree (the files git knows, no `__pycache__`), with NUMBA_CACHE_DIR unset, so
numba keeps its cache in the copy's `__pycache__/` as it does in an editable install, and Python
writes its bytecode there too (PYTHONDONTWRITEBYTECODE unset). Warm: the later starts of the
last such copy, the kernels loaded from its cache. Without numba installed, cold and warm differ
by the bytecode only. Each start is a new `python -m firmware_sim.sitl_cli` process at the
defaults (paced at 1x), with one send-first link to a local UDP socket and no logs. Measured from
the process's launch to the first HEARTBEAT received, then to the first COMMAND_ACK accepting an
arm command (sent every 100 ms; the vehicle refuses until its pre-arm checks pass), after which
the vehicle is disarmed and stopped; and the CPU the vehicle's process and its kernel-compiling
helpers had used by its first heartbeat (`start_once`). Prints each start, the medians and
/proc/loadavg. With
--base, an earlier revision (a temporary git worktree) is measured in the same run, its starts
alternating with this tree's, cold with cold and warm with warm.
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

TIMEOUT_S = 600.0  # a cold start on a busy 2-core machine takes minutes
ARM_RETRY_S = 0.1
REPO = Path(__file__).resolve().parents[1]


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def fresh_copy(tree: Path, into: Path) -> Path:
    """The files git knows in `tree` (tracked or not ignored, as they are in the work tree) copied
    to the new directory `into`: a fresh clone, without caches."""
    listed = subprocess.run(["git", "-C", str(tree), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                            check=True, capture_output=True).stdout.decode().split("\0")
    for name in filter(None, listed):
        source = tree / name
        if source.is_file():
            (into / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, into / name)
    return into


def cpu_s(pid: int) -> tuple[float, float]:
    """CPU seconds (user + system) of the process so far, and of its children it has reaped."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    tick = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / tick, (int(fields[13]) + int(fields[14])) / tick


def start_once(tree: Path) -> tuple[float, float, float, float]:
    """(seconds to the first heartbeat, seconds from it to an accepted arm command, CPU seconds of
    the vehicle process to its first heartbeat, and of its kernel-compiling helpers) of the
    emulator in `tree`, its caches where a user's would be. On a busy machine the wall times grow
    with the load; the CPU seconds hardly do: the larger of the two is what an idle machine with
    a core each for the vehicle and its helper would take."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.02)
    parser = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    parser.robust_parsing = True
    with tempfile.TemporaryDirectory() as state_dir:
        env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONDONTWRITEBYTECODE")}
        env["PYTHONPATH"] = str(tree)
        launched = time.perf_counter()
        vehicle = subprocess.Popen([sys.executable, "-m", "firmware_sim.sitl_cli", "--no-default-links",
                                    "--gcs", "127.0.0.1:%d" % sock.getsockname()[1], "--no-log", "--wipe",
                                    "--state-dir", state_dir, "--status-interval", "0"],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, cwd=tree)
        heartbeat_s = armed_s = cpu = None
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
                        cpu = cpu_s(vehicle.pid)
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
    return heartbeat_s, armed_s, cpu[0], cpu[1]


def report(name: str, cold: list[tuple], warm: list[tuple]) -> None:
    for kind, starts in (("cold", cold), ("warm", warm)):
        for k, (heartbeat_s, armed_s, cpu, helpers_cpu) in enumerate(starts, 1):
            print(f"{name}: {kind} start {k}: first heartbeat {heartbeat_s:.3f} s (CPU {cpu:.2f} s, helpers "
                  f"{helpers_cpu:.2f} s), then armable {armed_s:.2f} s")
    for kind, starts in (("cold", cold), ("warm", warm)):
        if starts:
            median = [statistics.median(start[i] for start in starts) for i in range(4)]
            print(f"{name}: {kind} medians of {len(starts)}: first heartbeat {median[0]:.3f} s (CPU {median[2]:.2f} s, "
                  f"helpers {median[3]:.2f} s), then armable {median[1]:.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cold", type=int, default=3, help="cold starts, each in a fresh copy")
    parser.add_argument("--repeats", type=int, default=5, help="warm starts")
    parser.add_argument("--base", help="also measure this earlier revision")
    args = parser.parse_args()
    print(f"load average before: {loadavg()}")
    with tempfile.TemporaryDirectory() as tmp:
        sources = {"this tree": REPO}
        if args.base:
            sources[args.base] = Path(tmp) / "base"
            subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(sources[args.base]), args.base],
                           check=True, capture_output=True)
        try:
            cold = {name: [] for name in sources}
            warm = {name: [] for name in sources}
            copies = {}
            for k in range(max(1, args.cold)):
                for n, (name, source) in enumerate(sources.items()):
                    copies[name] = fresh_copy(source, Path(tmp) / f"copy-{n}-{k}")
                    cold[name].append(start_once(copies[name]))
            for _ in range(args.repeats):
                for name in sources:
                    warm[name].append(start_once(copies[name]))
        finally:
            if args.base:
                subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(sources[args.base])],
                               capture_output=True)
    for name in sources:
        report(name, cold[name], warm[name])
    print(f"load average after: {loadavg()}")


if __name__ == "__main__":
    main()
