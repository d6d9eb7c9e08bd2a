"""Where one vehicle's CPU goes: per task (the scheduler's own execution times) and per function
(cProfile), hovering at the command line's defaults (px4 profile, its default links, logs on).

    python bench/bench_profile.py [--timing paced|lockstep] [--seconds 10] [--top 25] [--no-profile]

The vehicle is built in process as `slidequad-sitl` builds it, on instance --instance (its ports
offset so as not to meet another vehicle on this machine), with a UDP sink listening on the GCS
link's remote when --gcs-port is free (else nobody listens and the datagrams are refused, which
costs the vehicle the same sendto). After 3 s on the ground and 2 s of take-off, `--seconds` of
hovering are measured: CPU per simulated second and CPU share of the wall, every task's mean
execution time times its rate (us per simulated second), and without --no-profile the cProfile
entries with the most internal CPU time (cProfile slows Python code about twice, so read its shares,
not its absolute times). Prints the load average before and after.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig  # noqa: E402
from slidequad_fc.messages import TrajectorySetpoint  # noqa: E402


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def measure(timing: str, seconds: float, instance: int, profile: bool, top: int, logs: bool = True) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        config = SitlConfig(timing=timing, seed=1, link=LinkConfig(instance=instance),
                            log_dir=Path(tmp) if logs else None)
        with Sitl(config) as sitl:
            sitl.run_for(3.0)
            t0 = sitl.now_us()
            hold = sitl.firmware.bus.latest("vehicle_state").position_ned_m
            target = (hold[0], hold[1], hold[2] - 2.0)
            sitl.firmware.setpoint_source = lambda now, state: TrajectorySetpoint(now, target)
            sitl.firmware.arm(t0)
            sitl.run_for(2.0)
            sitl.reset_stats()
            profiler = cProfile.Profile(time.process_time) if profile else None  # CPU, not the sleeps
            cpu0, wall0, sim0 = time.process_time(), time.perf_counter(), sitl.now_us()
            if profiler is not None:
                profiler.enable()
            sitl.run_for(seconds)
            if profiler is not None:
                profiler.disable()
            cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
            sim_s = (sitl.now_us() - sim0) * 1e-6
            tasks = {name: stats.total_exec_ns / 1000 / sim_s for name, stats in sitl.scheduler.stats.items()}
    result = {"cpu_ms_per_sim_s": 1000 * cpu / sim_s, "cpu_percent": 100 * cpu / wall, "speed_x": sim_s / wall,
              "tasks_us_per_sim_s": tasks}
    if profiler is not None:
        out = io.StringIO()
        stats = pstats.Stats(profiler, stream=out)
        stats.sort_stats("tottime").print_stats(top)
        stats.sort_stats("cumulative").print_stats(r"telemetry.py|setpoint_targets.py|link.py|outbound.py|tlog.py", top)
        result["profile"] = out.getvalue()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--timing", choices=("paced", "lockstep"), default="paced")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--instance", type=int, default=37)
    parser.add_argument("--top", type=int, default=25)
    parser.add_argument("--no-profile", action="store_true")
    parser.add_argument("--no-log", action="store_true")
    args = parser.parse_args()
    print(f"load average before: {loadavg()}")
    result = measure(args.timing, args.seconds, args.instance, not args.no_profile, args.top, not args.no_log)
    print(f"{args.timing}: {result['cpu_ms_per_sim_s']:.1f} ms CPU per simulated s, {result['cpu_percent']:.1f} % "
          f"of a core, {result['speed_x']:.1f}x")
    total = sum(result["tasks_us_per_sim_s"].values())
    for name, us in sorted(result["tasks_us_per_sim_s"].items(), key=lambda kv: -kv[1]):
        print(f"  {name:20s} {us / 1000:8.2f} ms/sim s  {100 * us / total:5.1f} %")
    if "profile" in result:
        print(result["profile"])
    print(f"load average after: {loadavg()}")


if __name__ == "__main__":
    main()
