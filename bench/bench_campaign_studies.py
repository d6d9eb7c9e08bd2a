"""The campaign results of docs/results_campaigns.md: the shipped campaigns flown (or resumed), tables printed.

    python bench/bench_campaign_studies.py [--results campaign-results] [--workers N] [--only figure8,servo,rotor]
                                           [--docs]

Runs `slidequad-campaign` on each of examples/campaigns/ (a finished campaign is not flown again:
the journal resumes it), then prints:
- figure_eight_200_seeds: per mode, mean [95 % t interval] and worst run of the figure-eight
  metrics, and each mode paired with conventional on the same seeds (mean difference [interval],
  paired t-test and Wilcoxon p, share of seeds better, verdict: the interval excludes 0);
- arm_servo_sweep: for each servo natural frequency and stroke, arm-only and combined paired with
  conventional on transient peak and cross-track max;
- rotor_thrust_loss: per thrust-loss fraction, the share of runs that survived, per mode, with
  its 95 % Wilson interval.
Statistics are `slidequad_campaign.stats`, as `slidequad-campaign report` computes them. The
runs are lockstep and seeded, so the figures do not depend on the machine or its load; the wall
time of each campaign and the load average are printed anyway. `--docs` also writes each study's
tables into its section of docs/results_campaigns.md (bench/docs_section.py).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
from docs_section import printed, write_section

from slidequad_campaign.report import load_results
from slidequad_campaign.stats import mean_interval, paired_comparison, proportion_interval

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "campaigns"
CAMPAIGNS = {"figure8": "figure_eight_200_seeds", "servo": "arm_servo_sweep", "rotor": "rotor_thrust_loss"}
FIGURE8_METRICS = ("transient_peak_error_m", "cross_track_max_m", "cross_track_rms_m", "tracking_error_rms_m",
                   "steady_tracking_error_max_m", "peak_roll_deg", "peak_pitch_deg")


def _loadavg() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _fly(name: str, results: Path, workers: int | None) -> pd.DataFrame:
    out = results / name
    command = [sys.executable, "-m", "slidequad_campaign.cli", str(EXAMPLES / f"{name}.toml"), "--out", str(out),
               "--no-progress", *(["--workers", str(workers)] if workers else [])]
    started = time.perf_counter()
    subprocess.run(command, check=False)
    print(f"[{name}: {time.perf_counter() - started:.0f} s wall for what was left to fly; load {_loadavg()}]")
    table = load_results(out)
    return table[table["status"] == "ok"]


def _by_seed(cell: pd.DataFrame, metric: str) -> pd.Series:
    return cell.set_index("seed")[f"m.{metric}"].astype(float).sort_index()


def _paired(cell: pd.DataFrame, baseline: pd.DataFrame, metric: str):
    a, b = _by_seed(cell, metric), _by_seed(baseline, metric)
    seeds = a.index.intersection(b.index)
    return paired_comparison(a[seeds].to_numpy(), b[seeds].to_numpy())


def _interval(values) -> str:
    mean, low, high = mean_interval(values)
    return f"{mean:.4f} [{low:.4f}, {high:.4f}]"


def figure8(table: pd.DataFrame) -> None:
    print("\nfigure-eight, per mode: mean [95 % interval] (worst)\n")
    print("| metric | " + " | ".join(sorted(table["mode"].unique())) + " |")
    print("|---" * (1 + table["mode"].nunique()) + "|")
    for metric in FIGURE8_METRICS:
        cells = [f"{_interval(g[f'm.{metric}'].astype(float))} ({g[f'm.{metric}'].max():.4f})"
                 for _, g in table.groupby("mode", sort=True)]
        print(f"| {metric} | " + " | ".join(cells) + " |")
    base = table[table["mode"] == "conventional"]
    print("\npaired with conventional, seed by seed: mean difference [95 % interval], t-test p, Wilcoxon p, "
          "share of seeds better, verdict\n")
    print("| mode | metric | pairs | mean difference [95 % interval] | t-test p | Wilcoxon p | seeds better | "
          "verdict |")
    print("|---|---|---:|---|---|---|---:|---|")
    for mode in ("arm_only", "combined"):
        cell = table[table["mode"] == mode]
        for metric in FIGURE8_METRICS:
            r = _paired(cell, base, metric)
            print(f"| {mode} | {metric} | {r.n} | {r.mean_difference:+.5f} [{r.ci_low:+.5f}, {r.ci_high:+.5f}] | "
                  f"{r.t_p:.1e} | {r.wilcoxon_p:.1e} | {r.share_a_better:.0%} | {r.verdict} |")


def servo(table: pd.DataFrame) -> None:
    print("\narm servo sweep: mode - conventional on the same seeds, mean [95 % interval] (verdict)\n")
    print("| w_n [rad/s] | stroke [m] | arm_only transient peak [m] | arm_only cross-track max [m] | "
          "combined transient peak [m] | combined cross-track max [m] |")
    print("|---|---|---|---|---|---|")
    for (wn, stroke), cell in table.groupby(["param.SIM_ARM_WN", "param.SIM_ARM_STROKE"], sort=True):
        base = cell[cell["mode"] == "conventional"]
        parts = []
        for mode in ("arm_only", "combined"):
            for metric in ("transient_peak_error_m", "cross_track_max_m"):
                r = _paired(cell[cell["mode"] == mode], base, metric)
                parts.append(f"{r.mean_difference:+.4f} [{r.ci_low:+.4f}, {r.ci_high:+.4f}] ({r.verdict})")
        print(f"| {wn:g} | {stroke:g} | " + " | ".join(parts) + " |")


def rotor(table: pd.DataFrame) -> None:
    print("\nrotor 2 thrust loss: share of runs that survived [95 % Wilson interval] (survived / runs)\n")
    modes = sorted(table["mode"].unique())
    print("| loss | " + " | ".join(modes) + " |")
    print("|---" * (1 + len(modes)) + "|")
    for loss, cell in table.groupby("option.fault.SIM_MOT_LOSS", sort=True):
        parts = []
        for mode in modes:
            done = cell.loc[cell["mode"] == mode, "m.completed"].astype(bool)
            rate, low, high = proportion_interval(int(done.sum()), len(done))
            parts.append(f"{rate:.2f} [{low:.2f}, {high:.2f}] ({int(done.sum())}/{len(done)})")
        print(f"| {loss:g} | " + " | ".join(parts) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, default=Path("campaign-results"))
    parser.add_argument("--workers", type=int)
    parser.add_argument("--only", default="figure8,servo,rotor")
    parser.add_argument("--docs", action="store_true",
                        help="also write each study's tables into docs/results_campaigns.md")
    args = parser.parse_args()
    print(f"load average at start: {_loadavg()}")
    studies = {"figure8": figure8, "servo": servo, "rotor": rotor}
    for key in args.only.split(","):
        table = _fly(CAMPAIGNS[key], args.results, args.workers)
        with printed() as out:
            studies[key](table)
        if args.docs:
            write_section("results_campaigns.md", f"bench_campaign_studies.{key}", out.getvalue())
    print(f"\nload average at end: {_loadavg()}")


if __name__ == "__main__":
    main()
