"""How much of one rotor's thrust each control mode survives losing mid-flight; and the healthy arm
tracking behind the failure detector's defaults.

    python bench/bench_rotor_loss.py [--feed ekf|truth] [--fault-at 5.0] [--steps 6] [--jobs 2] [--docs]

Rotor loss: the paper's waypoint mission (firmware_sim.paper.scenarios.fly_waypoints, lockstep,
seed 1, default parameters) with SIM_MOT_FAIL = rotor and SIM_MOT_LOSS = f set `--fault-at`
seconds after arming (by default 5 s: on the second leg, between the first waypoint, reached at
3.8-4.1 s, and the second). "Survives" is firmware_sim.paper.metrics.fault_survival: every
waypoint reached (within 0.10 m, slowly, for 1 s), and from the fault on never below 0.5 m,
tilt below 60 deg, the whole flight within 1 m of the straight legs. For each mode and each rotor, the largest f that
survives is found by bisection on [0, 1] (`--steps` halvings: resolution 1/2^steps; f = 0 and
f = 1 are flown first, survival taken as monotone in f); the mode's figure is its worst rotor.
The table gives, per mode, that fraction, the rotor, and the maximum tilt and track error of the
flight at that fraction; then each rotor's fraction. (mode, rotor) pairs run in `--jobs`
processes. Runs are deterministic, so the figures do not depend on the load; the wall time and
the load average (start, end) are printed anyway.

Arm tracking (healthy flights: the waypoints and a figure-eight lap, arm_only and combined, on
truth and on the EKF): the largest |command - arm|, the longest time above FD_ARM_ERR, and the
longest time the failure detector's condition holds (above FD_ARM_ERR and closing in slower than
FD_ARM_VEL), from the 100 Hz flight record (true arm position and rate; the detector sees the
encoders, 0.2 mm and 2 mm/s noisier). FD_ARM_TTRI must stay well above the last.

`--docs` also writes the tables it prints into their section of docs/results_paper.md
(bench/docs_section.py).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import time

import numpy as np

from docs_section import printed, write_section
from firmware_sim.paper.metrics import fault_survival
from firmware_sim.paper.scenarios import FEEDS, fly_figure_eight, fly_waypoints
from slidequad_fc.failure_detector import PARAMS as FD_PARAMS
from slidequad_fc.messages import ControlMode

ROTORS = (1, 2, 3, 4)
SEED = 1
WAYPOINT_TIMEOUT_S = 15.0  # a leg not settled by then counts as not survived (healthy legs take 3-4 s)
FD_DEFAULTS = {p.name: p.default for p in FD_PARAMS}


def _loadavg() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def fly_with_loss(mode: ControlMode, rotor: int, fraction: float, feed: str, fault_at_s: float) -> dict:
    run = fly_waypoints(mode, feed=feed, seed=SEED, waypoint_timeout_s=WAYPOINT_TIMEOUT_S,
                        param_changes=[(fault_at_s, {"SIM_MOT_FAIL": float(rotor), "SIM_MOT_LOSS": fraction})])
    return fault_survival(run, fault_at_s)


def largest_survived(job: tuple) -> tuple:
    """(mode, rotor, largest fraction survived, its flight's survival figures)."""
    mode, rotor, feed, fault_at_s, steps = job
    best = fly_with_loss(mode, rotor, 0.0, feed, fault_at_s)
    if not best["survived"]:
        return mode, rotor, None, best
    full = fly_with_loss(mode, rotor, 1.0, feed, fault_at_s)
    if full["survived"]:
        return mode, rotor, 1.0, full
    low, high = 0.0, 1.0
    for _ in range(steps):
        middle = 0.5 * (low + high)
        result = fly_with_loss(mode, rotor, middle, feed, fault_at_s)
        if result["survived"]:
            low, best = middle, result
        else:
            high = middle
    return mode, rotor, low, best


def _longest_s(mask: np.ndarray, time_s: np.ndarray) -> float:
    """The longest run of consecutive True samples, in seconds (sample spacing taken as the record's)."""
    dt = float(np.median(np.diff(time_s)))
    best = current = 0
    for value in mask:
        current = current + 1 if value else 0
        best = max(best, current)
    return best * dt


def tracking_row(job: tuple) -> str:
    mode, feed, study = job
    run = (fly_waypoints(mode, feed=feed, seed=SEED) if study == "waypoints"
           else fly_figure_eight(mode, noise_deg=2.0 if feed == "truth" else 0.0, seed=SEED, laps=1, feed=feed))
    record = run.record
    t = record.array("time_s")
    airborne = record.array("on_ground") < 0.5
    worst_error = longest_above = longest_suspect = 0.0
    for arm, cmd, rate in (("arm_x_m", "arm_cmd_x_m", "arm_vx_mps"), ("arm_y_m", "arm_cmd_y_m", "arm_vy_mps")):
        error = record.array(cmd) - record.array(arm)
        closing = np.where(error > 0.0, record.array(rate), -record.array(rate))
        above = (np.abs(error) > FD_DEFAULTS["FD_ARM_ERR"]) & airborne
        worst_error = max(worst_error, float(np.abs(error[airborne]).max()))
        longest_above = max(longest_above, _longest_s(above, t))
        longest_suspect = max(longest_suspect, _longest_s(above & (closing < FD_DEFAULTS["FD_ARM_VEL"]), t))
    tripped = any("stuck" in text for _, text in getattr(run, "status_texts", ()))
    return (f"| {study} | {mode.name.lower()} | {feed} | {worst_error * 1000:.1f} | {longest_above:.2f} | "
            f"{longest_suspect:.2f} | {'yes' if tripped else 'no'} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--feed", choices=FEEDS, default="ekf", help="what the controller flies on")
    parser.add_argument("--fault-at", type=float, default=5.0, help="seconds after arming the rotor fails")
    parser.add_argument("--steps", type=int, default=6, help="bisection halvings (resolution 1/2^steps)")
    parser.add_argument("--jobs", type=int, default=2, help="processes")
    parser.add_argument("--no-tracking", action="store_true", help="skip the healthy arm tracking table")
    parser.add_argument("--docs", action="store_true", help="also write the tables into docs/results_paper.md")
    args = parser.parse_args()
    print(f"load average at start: {_loadavg()}", flush=True)
    start = time.perf_counter()
    jobs = [(mode, rotor, args.feed, args.fault_at, args.steps) for mode in ControlMode for rotor in ROTORS]
    with multiprocessing.get_context("fork").Pool(args.jobs) as pool:
        results = pool.map(largest_survived, jobs, chunksize=1)
        tracking = [] if args.no_tracking else pool.map(
            tracking_row, [(mode, feed, study) for mode in (ControlMode.ARM_ONLY, ControlMode.COMBINED)
                           for feed in FEEDS for study in ("waypoints", "figure8")], chunksize=1)
    with printed() as out:
        print(f"\nRotor thrust loss at {args.fault_at:g} s after arming, paper waypoints, feed {args.feed}, "
              f"seed {SEED}, bisection resolution 1/{2 ** args.steps}")
        print("\n| mode | fraction survived (worst rotor) | rotor | max tilt after the fault [deg] | "
              "max track error [m] | per rotor 1 / 2 / 3 / 4 |")
        print("|---|---:|---:|---:|---:|---|")
        for mode in ControlMode:
            rows = [r for r in results if r[0] is mode]
            per_rotor = " / ".join("-" if r[2] is None else f"{r[2]:.3f}" for r in rows)
            worst = min(rows, key=lambda r: -1.0 if r[2] is None else r[2])
            _, rotor, fraction, figures = worst
            shown = "none" if fraction is None else f"{fraction:.3f}"
            print(f"| {mode.name.lower()} | {shown} | {rotor} | {figures['max_tilt_after_deg']:.1f} | "
                  f"{figures['tracking_error_max_m']:.3f} | {per_rotor} |")
        if tracking:
            print(f"\nHealthy arm tracking (FD_ARM_ERR {FD_DEFAULTS['FD_ARM_ERR']:g} m, FD_ARM_VEL "
                  f"{FD_DEFAULTS['FD_ARM_VEL']:g} m/s, FD_ARM_TTRI {FD_DEFAULTS['FD_ARM_TTRI']:g} s)")
            print("\n| flight | mode | feed | max error [mm] | longest above FD_ARM_ERR [s] | "
                  "longest detector condition [s] | detector tripped |")
            print("|---|---|---|---:|---:|---:|---|")
            print("\n".join(tracking))
    print(f"\nwall time {time.perf_counter() - start:.0f} s with {args.jobs} processes; "
          f"load average at end: {_loadavg()}")
    if args.docs:
        write_section("results_paper.md", "bench_rotor_loss", out.getvalue())


if __name__ == "__main__":
    main()
