"""The paper's two studies flown end to end, and the `slidequad-paper` command line."""

from __future__ import annotations

import json
import math

import pytest

from firmware_sim.paper import cli as paper_cli
from firmware_sim.paper.metrics import figure_eight_metrics, waypoint_metrics
from firmware_sim.paper.scenarios import fly_figure_eight, fly_waypoints
from slidequad_fc.messages import ControlMode
from slidequad_fc.trajectories import PAPER_WAYPOINTS_M


@pytest.fixture(scope="module", params=[(m, f) for f in ("truth", "ekf") for m in ControlMode],
                ids=lambda p: f"{p[0].name.lower()}-{p[1]}")
def waypoint_run(request):
    mode, feed = request.param
    run = fly_waypoints(mode, feed=feed)
    return run, waypoint_metrics(run)


def test_every_mode_reaches_and_settles_on_all_four_waypoints(waypoint_run):
    # GIVEN the vehicle at rest on the ground at the origin, WHEN it flies the paper's waypoints
    run, metrics = waypoint_run
    # THEN each is reached in order and the vehicle ends settled within 0.10 m of the last one
    assert [w["target_m"] for w in metrics["waypoints"]] == [list(map(float, w)) for w in PAPER_WAYPOINTS_M]
    assert all(w["reached"] for w in metrics["waypoints"]), metrics["waypoints"]
    times = [w["time_s"] for w in metrics["waypoints"]]
    assert times == sorted(times)
    assert metrics["settled_at_last"] and metrics["final_error_max_m"] <= 0.10
    positions = run.record.positions()
    last = run.record.array("time_s") >= run.record.array("time_s")[-1] - 2.0
    assert max(math.dist(p, run.waypoints_ned_m[-1]) for p in positions[last]) <= 0.10


def test_arm_only_flies_with_roll_and_pitch_rotor_deltas_exactly_zero(waypoint_run):
    run, metrics = waypoint_run
    if run.mode is ControlMode.ARM_ONLY:
        # THEN the rotors never steer roll or pitch, and the arms do all of it
        assert metrics["max_abs_roll_pitch_rotor_delta_radps"] == 0.0
        assert metrics["peak_abs_arm_x_m"] > 0.005 and metrics["peak_abs_arm_y_m"] > 0.005
    elif run.mode is ControlMode.CONVENTIONAL:
        assert metrics["peak_abs_arm_x_m"] == 0.0 and metrics["peak_abs_arm_y_m"] == 0.0
        assert metrics["max_abs_roll_pitch_rotor_delta_radps"] > 0.1
    else:
        assert metrics["max_abs_roll_pitch_rotor_delta_radps"] > 0.1 and metrics["peak_abs_arm_x_m"] > 0.005


@pytest.mark.parametrize("mode", list(ControlMode), ids=lambda m: m.name.lower())
def test_figure_eight_with_noise_tracks_within_tolerance(mode):
    # GIVEN one lap of the figure-eight on truth with the paper's +-2 deg roll/pitch noise
    run = fly_figure_eight(mode, noise_deg=2.0, seed=3, laps=1)
    metrics = figure_eight_metrics(run)
    # THEN after the start transient the vehicle stays within 10 cm of the moving reference
    assert metrics["steady_tracking_error_max_m"] < 0.10
    assert metrics["cross_track_max_m"] < 0.10
    assert metrics["peak_roll_deg"] < 15.0 and metrics["peak_pitch_deg"] < 15.0
    if mode is ControlMode.ARM_ONLY:
        assert metrics["max_abs_roll_pitch_rotor_delta_radps"] == 0.0


@pytest.mark.parametrize("mode", list(ControlMode), ids=lambda m: m.name.lower())
def test_figure_eight_on_the_estimator_tracks_within_gps_grade_tolerance(mode):
    # GIVEN one lap flown on the EKF (GPS 0.3 m noise): the truth stays within 0.2 m of the reference
    metrics = figure_eight_metrics(fly_figure_eight(mode, noise_deg=0.0, seed=3, laps=1, feed="ekf"))
    assert metrics["steady_tracking_error_max_m"] < 0.20
    assert metrics["cross_track_max_m"] < 0.20


def test_figure_eight_noise_is_seeded():
    first = fly_figure_eight(ControlMode.COMBINED, noise_deg=2.0, seed=5, laps=1).record.rows[:300]
    again = fly_figure_eight(ControlMode.COMBINED, noise_deg=2.0, seed=5, laps=1).record.rows[:300]
    other = fly_figure_eight(ControlMode.COMBINED, noise_deg=2.0, seed=6, laps=1).record.rows[:300]
    assert first == again
    assert first != other


def test_cli_prints_one_json_object_per_mode(capsys):
    status = paper_cli.main(["waypoints", "--mode", "all", "--json"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert status == 0
    assert [json.loads(line)["mode"] for line in lines] == ["conventional", "arm_only", "combined"]


def test_cli_writes_the_paper_figures(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    status = paper_cli.main(["figure8", "--mode", "arm_only", "--laps", "1", "--plot", str(tmp_path)])
    assert status == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["figure8_arm_displacements.png", "figure8_euler.png", "figure8_rotor_speeds.png",
                     "figure8_trajectory_2d.png"]
    assert all((tmp_path / n).stat().st_size > 10_000 for n in names)


def test_cli_refuses_a_bad_parameter_with_a_clear_message(capsys):
    assert paper_cli.main(["waypoints", "--mode", "combined", "--param", "MPC_XY_P=1e9"]) == 2
    assert "MPC_XY_P" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        paper_cli.main(["waypoints", "--param", "NOEQUALS"])
