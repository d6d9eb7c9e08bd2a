"""What the whole stack costs: CPU at 1x (paced lockstep) and speed flat out (lockstep).

    python bench/bench_runtime.py [--realtime-s 30] [--lockstep-s 60] [--repeats 3] [--cli-s 30]

1. Paced at 1x for `--realtime-s`: the vehicle armed and hovering at 1 m on the EKF, telemetry on
   both default link kinds (a GCS link at PX4's NORMAL rates and an API link at its ONBOARD rates,
   each to a local UDP sink that reads and drops everything, so every stream is built, packed and
   sent): the process's CPU as a share of one core (every thread; CPU time / wall time), the
   achieved real-time factor and the skipped releases.
2. Lockstep flat out for `--lockstep-s` simulated seconds, `--repeats` times: the vehicle flying
   the figure-eight on the EKF, without MAVLink and with telemetry on both links: real-time factor
   (median, min, max) and CPU milliseconds per simulated second.
3. `slidequad-sitl` as a user runs it (flight logs on, both links to sinks), on the ground, for
   `--cli-s` simulated seconds after a 5 s warm-up (`--stats-after`), paced at 1x and in lockstep:
   its own summary's CPU share and real-time factor.
Prints /proc/loadavg before and after each part.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from contextlib import ExitStack

from udp_sink import telemetry_sink

from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig
from slidequad_fc.messages import TrajectorySetpoint
from slidequad_fc.trajectories import FigureEight

GROUND_S = 3.0
CLI_WARMUP_S = 5.0


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def _fly(sitl: Sitl, figure_eight: bool) -> None:
    trajectory = FigureEight()
    start = trajectory.setpoint(0.0, 0).position_ned_m
    sitl.run_for(GROUND_S)
    t0 = sitl.now_us()
    if figure_eight:
        sitl.firmware.setpoint_source = lambda now, state: trajectory.setpoint((now - t0) * 1e-6, now)
    else:
        sitl.firmware.setpoint_source = lambda now, state: TrajectorySetpoint(now, start)
    sitl.firmware.arm(t0)


def paced(seconds: float, link: LinkConfig) -> None:
    print(f"load {loadavg()}")
    with Sitl(SitlConfig(seed=1, link=link)) as sitl:
        _fly(sitl, figure_eight=False)
        sitl.reset_stats()  # measure the flight only, not the ground wait
        sitl.run_for(seconds)
        s = sitl.summary()
    print(f"paced 1x, {seconds:g} s hovering on the EKF, telemetry on both links: CPU {s['cpu_percent']:.1f} % "
          f"of one core, factor {s['real_time_factor']:.3f}, {s['skipped_releases']} releases skipped "
          f"(plant {sitl.plant.backend}, estimator {sitl.firmware.estimator.backend})")


def lockstep(seconds: float, repeats: int, link: LinkConfig | None) -> None:
    factors, cpu_ms = [], []
    for _ in range(repeats):
        with Sitl(SitlConfig(timing="lockstep", seed=1, link=link)) as sitl:
            _fly(sitl, figure_eight=True)
            sitl.reset_stats()
            sitl.run_for(seconds)
            s = sitl.summary()
        factors.append(s["real_time_factor"])
        cpu_ms.append(s["cpu_ms_per_sim_s"])
    print(f"lockstep, {seconds:g} s of figure-eight on the EKF, telemetry {'on both links' if link else 'off'}, "
          f"{repeats} runs: real-time factor median {statistics.median(factors):.1f}x "
          f"(min {min(factors):.1f}x, max {max(factors):.1f}x), {statistics.median(cpu_ms):.1f} ms CPU per "
          f"simulated second")


def cli(seconds: float, sinks: list[tuple[str, int]], timing: list[str]) -> None:
    with tempfile.TemporaryDirectory() as state_dir:
        argv = [sys.executable, "-m", "firmware_sim.sitl_cli", *timing, "--duration", str(CLI_WARMUP_S + seconds),
                "--stats-after", str(CLI_WARMUP_S), "--json-summary", "--status-interval", "0",
                "--no-default-links", "--gcs", "%s:%d" % sinks[0], "--api", "%s:%d" % sinks[1],
                "--state-dir", state_dir, "--wipe"]
        out = subprocess.run(argv, capture_output=True, text=True, timeout=CLI_WARMUP_S + seconds + 120).stdout
    s = json.loads(out.strip().splitlines()[-1])
    print(f"slidequad-sitl {' '.join(timing) or '(paced 1x)'}, logs on, both links, on the ground, {seconds:g} s: "
          f"CPU {s['cpu_percent']:.1f} % of one core, factor {s['real_time_factor']:.2f}, "
          f"{s['cpu_ms_per_sim_s']:.1f} ms CPU per simulated second")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--realtime-s", type=float, default=30.0)
    parser.add_argument("--lockstep-s", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cli-s", type=float, default=30.0)
    args = parser.parse_args()
    with ExitStack() as stack:
        sinks = [stack.enter_context(telemetry_sink()) for _ in range(2)]
        both = LinkConfig(default_links=False, gcs=(sinks[0],), api=(sinks[1],))
        started = time.perf_counter()
        if args.realtime_s > 0:
            paced(args.realtime_s, both)
        if args.lockstep_s > 0:
            print(f"load {loadavg()}")
            lockstep(args.lockstep_s, args.repeats, None)
            lockstep(args.lockstep_s, args.repeats, both)
        if args.cli_s > 0:
            print(f"load {loadavg()}")
            cli(args.cli_s, sinks, [])
            cli(args.cli_s, sinks, ["--lockstep"])
        print(f"load {loadavg()} ({time.perf_counter() - started:.0f} s)")


if __name__ == "__main__":
    main()
