"""`slidequad-paper`: reproduce the paper's waypoint and figure-eight studies.

    slidequad-paper waypoints --mode all --json
    slidequad-paper figure8 --mode all --noise-deg 2 --seed 1 --plot out/
    slidequad-paper waypoints --feed ekf      # fly on the estimator instead of ground truth
    slidequad-paper waypoints --change 5:SIM_MOT_FAIL=2 --change 5:SIM_MOT_LOSS=0.2   # a fault in flight
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from firmware_sim.cli_args import param_assignment
from firmware_sim.paper.metrics import fault_survival, figure_eight_metrics, waypoint_metrics
from firmware_sim.paper.scenarios import FEEDS, fly_figure_eight, fly_waypoints
from slidequad_fc.messages import ControlMode
from slidequad_fc.params import ParamError

MODE_CHOICES = ("conventional", "arm_only", "combined", "all")


def _modes(choice: str) -> list[ControlMode]:
    return list(ControlMode) if choice == "all" else [ControlMode.from_name(choice)]


def timed_change(text: str) -> tuple[float, str, float]:
    """T_S:NAME=VALUE for --change: set NAME to VALUE T_S seconds after arming."""
    at, sep, assignment = text.partition(":")
    try:
        at_s = float(at)
    except ValueError:
        at_s = math.nan
    if not sep or not math.isfinite(at_s) or at_s < 0:
        raise argparse.ArgumentTypeError(f"expected T_S:NAME=VALUE with T_S >= 0 seconds after arming, got {text!r}")
    return (at_s, *param_assignment(assignment))


def param_changes(changes: list[tuple[float, str, float]]) -> list[tuple[float, dict[str, float]]]:
    """--change values grouped by time, in the form `fly_waypoints` takes."""
    grouped: dict[float, dict[str, float]] = {}
    for at_s, name, value in changes:
        grouped.setdefault(at_s, {})[name] = value
    return sorted(grouped.items())


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="slidequad-paper", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="study", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--mode", choices=MODE_CHOICES, default="all", help="control mode(s) to fly")
    common.add_argument("--json", action="store_true", help="print one JSON object of metrics per mode")
    common.add_argument("--plot", metavar="DIR", type=Path, help="write the paper's figures as PNG into DIR")
    common.add_argument("--param", metavar="NAME=VALUE", type=param_assignment, action="append", default=[],
                        help="override a parameter (repeatable)")
    common.add_argument("--feed", choices=FEEDS, default="truth",
                        help="what the controller flies on: ground truth (the paper's setting) or the EKF")
    common.add_argument("--seed", type=int, default=1, help="seed of every noise source")
    waypoints = sub.add_parser("waypoints", parents=[common],
                               help="visit (1,1,1) (1,2,2) (2,2,1) (2,3,2) m from rest on the ground at the origin")
    waypoints.add_argument("--change", metavar="T_S:NAME=VALUE", type=timed_change, action="append", default=[],
                           help="set a parameter T_S seconds after arming, as a PARAM_SET in flight (repeatable); "
                                "the JSON then also says whether the flight survived the earliest change")
    waypoints.add_argument("--waypoint-timeout", metavar="S", type=float, default=30.0,
                           help="a leg not settled within S seconds ends the run, unreached")
    f8 = sub.add_parser("figure8", parents=[common], help="track a figure-eight with roll/pitch noise")
    f8.add_argument("--noise-deg", type=float, default=2.0, help="uniform roll/pitch noise bound [deg]")
    f8.add_argument("--laps", type=int, default=2, help="periods of the figure-eight to fly")
    return parser


def _summary_line(metrics: dict) -> str:
    head = f"{metrics['scenario']:9s} {metrics['mode']:12s}"
    if metrics["scenario"] == "waypoints":
        reached = " ".join(f"{w['time_s']:.1f}s" if w["reached"] else "MISSED" for w in metrics["waypoints"])
        body = f"reached [{reached}]  settled={metrics['settled_at_last']}"
    else:
        body = (f"transient peak {metrics['transient_peak_error_m']:.3f} m  "
                f"steady max {metrics['steady_tracking_error_max_m']:.3f} m")
    return (f"{head} {body}  rms {metrics['tracking_error_rms_m']:.3f} m  cross-track max "
            f"{metrics['cross_track_max_m']:.3f} m  peak roll/pitch {metrics['peak_roll_deg']:.1f}/"
            f"{metrics['peak_pitch_deg']:.1f} deg  |dX|/|dY| {metrics['peak_abs_arm_x_m'] * 1000:.1f}/"
            f"{metrics['peak_abs_arm_y_m'] * 1000:.1f} mm")


def fly_study(args: argparse.Namespace, mode: ControlMode):
    """(the run, its metrics) of one mode of the study the parsed command line asks for: the one
    path by which both `slidequad-paper` and a campaign's paper runs fly, so that a campaign row's
    command reproduces it exactly."""
    overrides = dict(args.param)
    if args.study == "waypoints":
        changes = param_changes(args.change)
        run = fly_waypoints(mode, overrides, feed=args.feed, seed=args.seed,
                            waypoint_timeout_s=args.waypoint_timeout, param_changes=changes)
        metrics = waypoint_metrics(run)
        if changes:
            metrics["fault_survival"] = fault_survival(run, changes[0][0])
        return run, metrics
    run = fly_figure_eight(mode, args.noise_deg, args.seed, args.laps, overrides=overrides, feed=args.feed)
    return run, figure_eight_metrics(run)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    runs, all_metrics = [], []
    try:
        for mode in _modes(args.mode):
            run, metrics = fly_study(args, mode)
            runs.append(run)
            all_metrics.append(metrics)
            print(json.dumps(metrics) if args.json else _summary_line(metrics), flush=True)
    except ParamError as exc:
        print(f"slidequad-paper: {exc}", file=sys.stderr)
        return 2
    if args.plot:
        from firmware_sim.paper.plots import plot_figure_eight, plot_waypoints
        plot = plot_waypoints if args.study == "waypoints" else plot_figure_eight
        for path in plot(runs, args.plot):
            print(f"wrote {path}", file=sys.stderr)
    if args.study == "waypoints":
        return 0 if all(m["all_reached"] and m["settled_at_last"] for m in all_metrics) else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
