"""The paper's two studies flown end to end, and the `slidequad-paper` command line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests.saved_figures import capture_saved_figures, lines as labelled_lines

from firmware_sim.paper import cli as paper_cli
from firmware_sim.paper import plots as paper_plots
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
    # THEN each is reached in order and the vehicle ends settled close to the last one: over the last
    #      2 s, measured 0.035-0.041 m from it on truth and 0.061-0.068 m on the EKF, in the three
    #      modes; bounds 0.06 m and 0.09 m (+0.02 m)
    settle_m = {"truth": 0.06, "ekf": 0.09}[run.feed]
    assert [w["target_m"] for w in metrics["waypoints"]] == [list(map(float, w)) for w in PAPER_WAYPOINTS_M]
    assert all(w["reached"] for w in metrics["waypoints"]), metrics["waypoints"]
    times = [w["time_s"] for w in metrics["waypoints"]]
    assert times == sorted(times)
    # in the time measured: the first at 3.75-4.26 s, the last at 13.78-14.79 s (bounds 3-5 s, 12-17 s)
    assert 3.0 <= times[0] <= 5.0 and 12.0 <= times[-1] <= 17.0, times
    assert metrics["settled_at_last"] and metrics["final_error_max_m"] <= settle_m
    positions = run.record.positions()
    last = run.record.array("time_s") >= run.record.array("time_s")[-1] - 2.0
    assert max(math.dist(p, run.waypoints_ned_m[-1]) for p in positions[last]) <= settle_m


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
    # THEN after the start transient the vehicle stays within 5 cm of the moving reference (measured
    #      with seeds 1-3 over the three modes: steady 0.022-0.037 m, cross-track 0.019-0.034 m; bound
    #      0.05 m, +35 %), tilting at most 9 deg (measured 4.1-6.5 deg; the noise alone is 2 deg)
    assert metrics["steady_tracking_error_max_m"] < 0.05
    assert metrics["cross_track_max_m"] < 0.05
    assert metrics["peak_roll_deg"] < 9.0 and metrics["peak_pitch_deg"] < 9.0
    if mode is ControlMode.ARM_ONLY:
        assert metrics["max_abs_roll_pitch_rotor_delta_radps"] == 0.0


@pytest.mark.parametrize("mode", list(ControlMode), ids=lambda m: m.name.lower())
def test_figure_eight_on_the_estimator_tracks_within_gps_grade_tolerance(mode):
    # GIVEN one lap flown on the EKF (GPS 0.3 m noise): the truth stays within 0.15 m of the reference
    #       (measured with seeds 3 and 1 over the three modes: steady 0.091-0.130 m, cross-track
    #       0.073-0.118 m; bounds 0.16 m and 0.15 m, +0.03 m)
    metrics = figure_eight_metrics(fly_figure_eight(mode, noise_deg=0.0, seed=3, laps=1, feed="ekf"))
    assert metrics["steady_tracking_error_max_m"] < 0.16
    assert metrics["cross_track_max_m"] < 0.15


@pytest.mark.slow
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


def assert_drawn(line, x, y) -> None:
    np.testing.assert_array_equal(line.get_xdata(), np.asarray(x, dtype=float), err_msg=line.get_label())
    np.testing.assert_array_equal(line.get_ydata(), np.asarray(y, dtype=float), err_msg=line.get_label())


def test_cli_writes_the_paper_figures(tmp_path, capsys, monkeypatch):
    pytest.importorskip("matplotlib")
    figures = capture_saved_figures(monkeypatch)
    flown = []  # the runs the command line hands to the figures, to compare what they draw with
    original = paper_plots.plot_figure_eight

    def plot_figure_eight(runs, directory):
        flown.extend(runs)
        return original(runs, directory)
    monkeypatch.setattr(paper_plots, "plot_figure_eight", plot_figure_eight)
    status = paper_cli.main(["figure8", "--mode", "arm_only", "--laps", "1", "--plot", str(tmp_path)])
    assert status == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["figure8_arm_displacements.png", "figure8_euler.png", "figure8_rotor_speeds.png",
                     "figure8_trajectory_2d.png"]
    assert sorted(figures) == names
    (run,) = flown
    record = run.record
    t = record.array("time_s")
    # THEN the trajectory figure draws the reference path and the flown one, east across, north up
    (ax,) = figures["figure8_trajectory_2d.png"].axes
    drawn = labelled_lines(ax)
    assert sorted(drawn) == ["arm_only", "reference"]
    reference = run.trajectory.sample_path(1000)
    assert_drawn(drawn["reference"], [p[1] for p in reference], [p[0] for p in reference])
    assert_drawn(drawn["arm_only"], record.array("east_m"), record.array("north_m"))
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("y (east) [m]", "x (north) [m]")
    assert ax.get_title() == "Two-dimensional trajectory (+-2 deg noise)"
    assert [text.get_text() for text in ax.get_legend().get_texts()] == ["reference", "arm_only"]
    # AND the Euler angles in degrees, the arm displacements in metres, the four rotor speeds, against time
    axes = figures["figure8_euler.png"].axes
    for ax, angle in zip(axes, ("roll", "pitch", "yaw"), strict=True):
        assert_drawn(labelled_lines(ax)["arm_only"], t, record.array(f"{angle}_rad") * (180.0 / math.pi))
        assert ax.get_ylabel() == f"{angle} [deg]"
    assert axes[-1].get_xlabel() == "time [s]"
    axes = figures["figure8_arm_displacements.png"].axes
    for ax, axis in zip(axes, ("x", "y"), strict=True):
        assert_drawn(labelled_lines(ax)["arm_only"], t, record.array(f"arm_{axis}_m"))
        assert ax.get_ylabel() == f"d{axis.upper()} [m]"
    assert np.abs(record.array("arm_x_m")).max() > 0.005  # the arms did move: the lines are not flat
    (ax,) = figures["figure8_rotor_speeds.png"].axes
    drawn = labelled_lines(ax)
    assert sorted(drawn) == [f"rotor {i}" for i in range(1, 5)]
    for i in range(1, 5):
        assert_drawn(drawn[f"rotor {i}"], t, record.array(f"rotor{i}_radps"))
    assert (ax.get_title(), ax.get_ylabel()) == ("arm_only", "w [rad/s]")


def test_cli_refuses_a_bad_parameter_with_a_clear_message(capsys):
    assert paper_cli.main(["waypoints", "--mode", "combined", "--param", "MPC_XY_P=1e9"]) == 2
    assert "MPC_XY_P" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        paper_cli.main(["waypoints", "--param", "NOEQUALS"])
