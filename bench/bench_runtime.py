"""The whole stack (scheduler, sensors, EKF, cascade, mixer, plant thread) in real time and lockstep.

    python bench/bench_runtime.py [--realtime-s 30] [--lockstep-s 60] [--repeats 3]

1. Real time (1x) for `--realtime-s`: the vehicle armed and hovering at 1 m on the EKF; prints
   per-task lateness p50/p99/max against the release time, overruns of each task's budget, and the
   process's CPU use as a share of one core (both threads; CPU time / wall time).
2. Lockstep flat out for `--lockstep-s` simulated seconds, `--repeats` times: the vehicle flying the
   figure-eight on the EKF; prints the real-time factor (median, min, max).
Each runs twice: without MAVLink, and with telemetry on (a send-first GCS link to a local UDP
sink that reads and drops everything, so every stream is built, packed and sent at PX4's rates).
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time

from udp_sink import telemetry_sink

from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig
from slidequad_fc.messages import TrajectorySetpoint
from slidequad_fc.trajectories import FigureEight

GROUND_S = 3.0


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


def realtime(seconds: float, link: LinkConfig | None) -> None:
    with Sitl(SitlConfig(seed=1, link=link)) as sitl:
        _fly(sitl, figure_eight=False)
        sitl.scheduler.reset_stats()  # measure the flight only, not the ground wait
        cpu0, wall0 = time.process_time(), time.perf_counter()
        sitl.run_for(seconds)
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
        summary = sitl.summary()
    print(f"real time, {seconds:g} s hovering on the EKF, telemetry {'on' if link else 'off'}: "
          f"CPU {100 * cpu / wall:.1f} % of one core (plant backend {sitl.plant.backend})")
    print(f"{'task':18s} {'Hz':>5s} {'runs':>7s} {'overruns':>8s} {'skipped':>7s} {'mean us':>8s} "
          f"{'late p50':>8s} {'p99':>6s} {'max':>6s} (us)")
    for t in summary["tasks"]:
        print(f"{t['task']:18s} {t['rate_hz']:5d} {t['runs']:7d} {t['overruns']:8d} {t['skipped']:7d} "
              f"{t['mean_exec_us']:8.1f} {t['lateness_p50_us']:8d} {t['lateness_p99_us']:6d} {t['lateness_max_us']:6d}")


def lockstep(seconds: float, repeats: int, link: LinkConfig | None) -> None:
    factors = []
    for _ in range(repeats):
        with Sitl(SitlConfig(timing="lockstep", seed=1, link=link)) as sitl:
            _fly(sitl, figure_eight=True)
            wall0 = time.perf_counter()
            sitl.run_for(seconds)
            factors.append(seconds / (time.perf_counter() - wall0))
            backend = sitl.plant.backend
    print(f"lockstep, {seconds:g} s of figure-eight on the EKF, telemetry {'on' if link else 'off'}, "
          f"{repeats} runs (plant backend {backend}): "
          f"real-time factor median {statistics.median(factors):.1f}x "
          f"(min {min(factors):.1f}x, max {max(factors):.1f}x)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--realtime-s", type=float, default=30.0)
    parser.add_argument("--lockstep-s", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    for telemetry in (False, True):
        with telemetry_sink() if telemetry else contextlib.nullcontext() as sink:
            link = LinkConfig(default_links=False, gcs=(sink,)) if telemetry else None
            if args.realtime_s > 0:
                realtime(args.realtime_s, link)
            if args.lockstep_s > 0:
                lockstep(args.lockstep_s, args.repeats, link)


if __name__ == "__main__":
    main()
