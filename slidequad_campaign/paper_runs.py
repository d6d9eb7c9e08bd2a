"""A campaign run of one of the paper's studies: the `slidequad-paper` command line that flies it.

The run is turned into that command's arguments and flown through the very function the command
uses (`firmware_sim.paper.cli.fly_study`), so the command in the results table reproduces the
row's metrics bit for bit: the studies are lockstep and seeded.
"""

from __future__ import annotations

import shlex

from slidequad_campaign.spec import PAPER_FIGURE8, Run
from firmware_sim.paper.cli import build_parser, fly_study
from firmware_sim.paper.metrics import SURVIVE_MAX_TRACK_ERROR_M
from slidequad_fc.messages import ControlMode


def paper_arguments(run: Run) -> list[str]:
    """`slidequad-paper`'s arguments for `run` (floats as repr, which reads back exactly)."""
    options = dict(run.options)
    study = "figure8" if run.scenario == PAPER_FIGURE8 else "waypoints"
    argv = [study, "--mode", run.mode, "--seed", str(run.seed), "--feed", options["feed"], "--json"]
    if study == "figure8":
        argv += ["--noise-deg", repr(options["noise_deg"]), "--laps", str(options["laps"])]
    else:
        argv += ["--waypoint-timeout", repr(options["waypoint_timeout_s"])]
        argv += [f"--change={run.fault_at_s!r}:{name}={value!r}" for name, value in run.fault_params]
    argv += [f"--param={name}={value!r}" for name, value in run.params]
    return argv


def completed(metrics: dict) -> bool:
    """Did the flight do what it was for? Waypoints: all reached and settled at the last, or, with
    a fault, survived it (`fault_survival`); figure-eight: tracked to the end, never more than
    SURVIVE_MAX_TRACK_ERROR_M off the moving reference."""
    if metrics["scenario"] == "figure8":
        return metrics["tracking_error_max_m"] < SURVIVE_MAX_TRACK_ERROR_M
    if "fault_survival" in metrics:
        return metrics["fault_survival"]["survived"]
    return metrics["all_reached"] and metrics["settled_at_last"]


def run_paper(run: Run) -> tuple[dict, str]:
    """(the study's metrics, with `completed` and `peak_arm_displacement_m`; the command)."""
    argv = paper_arguments(run)
    _, metrics = fly_study(build_parser().parse_args(argv), ControlMode.from_name(run.mode))
    metrics["completed"] = completed(metrics)
    metrics["peak_arm_displacement_m"] = max(metrics["peak_abs_arm_x_m"], metrics["peak_abs_arm_y_m"])
    return metrics, "slidequad-paper " + shlex.join(argv)
