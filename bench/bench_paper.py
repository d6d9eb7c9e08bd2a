"""The paper's two studies in every control mode: the results table of docs/results_paper.md, printed.

    python bench/bench_paper.py [--seeds 1,2,3] [--feeds truth,ekf] [--docs]

Flies what `slidequad-paper waypoints` and `slidequad-paper figure8` fly (firmware_sim.paper:
through the whole runtime in lockstep, default parameters), and prints one markdown row per study
and mode with the figures of firmware_sim.paper.metrics:
- waypoints (seed 1): the time each of the four waypoints was accepted (from arming), tracking RMS
  (distance to the active leg), cross-track max, peak roll / pitch, peak |dX| / |dY|; and whether
  the vehicle settled at the last (final error max);
- figure-eight (each of --seeds, two laps, +-2 deg roll/pitch noise on the truth feed): tracking
  RMS (to the moving reference), transient peak (first 5 s of tracking), steady max, cross-track
  max (to the path), peak roll / pitch, peak |dX| / |dY|; a range min-max over the seeds.
One table per feed: "truth" (the paper's setting: the controller flies on ground truth plus the
noise) and "ekf" (the controller flies on the estimator and the simulated sensors, no added noise).
A flight is deterministic for its seed (lockstep), so the figures do not depend on the machine's
load; the wall time and the load average (start and end) are printed anyway. `--docs` also writes
what it prints into its section of docs/results_paper.md (bench/docs_section.py).
"""

from __future__ import annotations

import argparse
import os
import time

from docs_section import printed, write_section
from firmware_sim.paper.metrics import figure_eight_metrics, waypoint_metrics
from firmware_sim.paper.scenarios import FEEDS, fly_figure_eight, fly_waypoints
from slidequad_fc.messages import ControlMode


def _loadavg() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _span(values, scale: float = 1.0, digits: int = 3) -> str:
    low, high = min(values) * scale, max(values) * scale
    text = f"{low:.{digits}f}"
    return text if f"{high:.{digits}f}" == text else f"{text}-{high:.{digits}f}"


def _peaks(runs: list[dict]) -> tuple[str, str]:
    attitude = (f"{_span([m['peak_roll_deg'] for m in runs], digits=1)} / "
                f"{_span([m['peak_pitch_deg'] for m in runs], digits=1)}")
    arms = (f"{_span([m['peak_abs_arm_x_m'] for m in runs], 1000, 0)} / "
            f"{_span([m['peak_abs_arm_y_m'] for m in runs], 1000, 0)}")
    return attitude, arms


def waypoint_row(mode: ControlMode, feed: str) -> str:
    m = waypoint_metrics(fly_waypoints(mode, feed=feed, seed=1))
    times = " ".join(f"{w['time_s']:.1f}" if w["reached"] else "MISSED" for w in m["waypoints"])
    attitude, arms = _peaks([m])
    return (f"| waypoints | {m['mode']} | {times} | {m['tracking_error_rms_m']:.3f} | | | "
            f"{m['cross_track_max_m']:.3f} | {attitude} | {arms} | settled {m['settled_at_last']}, "
            f"final error max {m['final_error_max_m']:.3f} m |")


def figure_eight_row(mode: ControlMode, feed: str, seeds: list[int]) -> str:
    noise_deg = 2.0 if feed == "truth" else 0.0
    runs = [figure_eight_metrics(fly_figure_eight(mode, noise_deg, seed, feed=feed)) for seed in seeds]
    attitude, arms = _peaks(runs)
    return (f"| figure-eight | {runs[0]['mode']} | | {_span([m['tracking_error_rms_m'] for m in runs])} | "
            f"{_span([m['transient_peak_error_m'] for m in runs])} | "
            f"{_span([m['steady_tracking_error_max_m'] for m in runs])} | "
            f"{_span([m['cross_track_max_m'] for m in runs])} | {attitude} | {arms} | |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="1,2,3", help="seeds of the figure-eight runs (comma-separated)")
    parser.add_argument("--feeds", default=",".join(FEEDS), help="truth, ekf or both (comma-separated)")
    parser.add_argument("--docs", action="store_true", help="also write the tables into docs/results_paper.md")
    args = parser.parse_args()
    with printed() as out:
        _tables([int(s) for s in args.seeds.split(",")], [f.strip() for f in args.feeds.split(",")], args.seeds)
    if args.docs:
        write_section("results_paper.md", "bench_paper", out.getvalue())


def _tables(seeds: list[int], feeds: list[str], seeds_text: str) -> None:
    print(f"load average at start {_loadavg()}")
    started = time.perf_counter()
    for feed in feeds:
        print(f"\nfeed {feed} (waypoints seed 1; figure-eight seeds {seeds_text}"
              f"{', +-2 deg roll/pitch noise' if feed == 'truth' else ''})\n")
        print("| study | mode | waypoint times [s] | tracking RMS [m] | transient peak [m] | steady max [m] | "
              "cross-track max [m] | peak roll/pitch [deg] | peak abs(dX)/abs(dY) [mm] | last waypoint |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for mode in ControlMode:
            print(waypoint_row(mode, feed), flush=True)
        for mode in ControlMode:
            print(figure_eight_row(mode, feed, seeds), flush=True)
    print(f"\n{time.perf_counter() - started:.0f} s wall; load average at end {_loadavg()}")


if __name__ == "__main__":
    main()
