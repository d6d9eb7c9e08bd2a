"""gcs_scripts.track_plots: the cross-track distance and the mission-test report figures."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tests.saved_figures import (annotations, assert_line, assert_line_3d, capture_saved_figures, horizontal_lines_y,
                           legend_labels, lines, vertical_lines_x)

from gcs_scripts import track_plots
from gcs_scripts.track_plots import cross_track_m, plot_mission_track

LINE = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
ELL = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 10.0, 0.0]])


@pytest.mark.parametrize(("point", "expected"), [
    ((5.0, 0.0, 0.0), 0.0),              # on the segment
    ((0.0, 0.0, 0.0), 0.0),              # on a vertex
    ((15.0, 0.0, 0.0), 5.0),             # beyond the end: to the end vertex
    ((-3.0, 4.0, 0.0), 5.0),             # before the start: to the start vertex
    ((5.0, 3.0, 0.0), 3.0),              # perpendicular offset
    ((5.0, 3.0, -4.0), 5.0),             # perpendicular offset in 3-D
    ((13.0, 4.0, 0.0), 5.0),             # beyond the end, off the axis
])
def test_cross_track_single_segment(point, expected):
    assert cross_track_m(np.array([point]), LINE)[0] == pytest.approx(expected, abs=1e-12)


def test_cross_track_polyline_takes_the_nearest_segment():
    points = np.array([
        [12.0, 5.0, 0.0],    # 2 m beside the second leg
        [11.0, -1.0, 0.0],   # outside the corner: to the corner vertex
        [5.0, 1.0, 0.0],     # 1 m off the first leg (9 m from the second)
        [10.0, 12.0, 0.0],   # beyond the last vertex
        [8.0, 2.0, 3.0],     # inside the corner, 3-D: 2 m to either leg in plan, 3 m below
    ])
    expected = [2.0, math.sqrt(2.0), 1.0, 2.0, math.sqrt(4.0 + 9.0)]
    np.testing.assert_allclose(cross_track_m(points, ELL), expected, rtol=0, atol=1e-12)


def test_cross_track_single_vertex_and_repeated_vertices():
    points = np.array([[3.0, 4.0, 0.0], [1.0, 2.0, 2.0]])
    np.testing.assert_allclose(cross_track_m(points, np.array([[0.0, 0.0, 0.0]])), [5.0, 3.0])
    repeated = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    np.testing.assert_allclose(cross_track_m(np.array([[5.0, 2.0, 0.0], [-1.0, 0.0, 0.0]]), repeated), [2.0, 1.0])
    all_same = np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]])
    np.testing.assert_allclose(cross_track_m(np.array([[1.0, 1.0, 4.0]]), all_same), [3.0])


def brute_force(points, path):
    best = np.full(len(points), np.inf)
    for a, b in zip(path[:-1], path[1:]):
        for i, p in enumerate(points):
            d = b - a
            s = 0.0 if not d.any() else min(1.0, max(0.0, float(np.dot(p - a, d) / np.dot(d, d))))
            best[i] = min(best[i], float(np.linalg.norm(p - (a + s * d))))
    return best


def test_cross_track_matches_a_plain_loop_in_blocks(monkeypatch):
    rng = np.random.default_rng(7)
    path = rng.normal(scale=5.0, size=(6, 3))
    points = rng.normal(scale=8.0, size=(257, 3))
    monkeypatch.setattr(track_plots, "_CHUNK_ELEMENTS", 50)  # several blocks of 8 points
    np.testing.assert_allclose(cross_track_m(points, path), brute_force(points, path), rtol=1e-12, atol=1e-12)


def test_cross_track_refuses_bad_shapes():
    with pytest.raises(ValueError, match="points_ned"):
        cross_track_m(np.zeros((4, 2)), LINE)
    with pytest.raises(ValueError, match="path_ned"):
        cross_track_m(np.zeros((4, 3)), np.zeros((0, 3)))
    assert cross_track_m(np.zeros((0, 3)), LINE).shape == (0,)


# ---------------------------------------------------------------------------------------- figures
PLANNED = np.array([[1.0, 1.0, -1.0], [1.0, 2.0, -2.0], [2.0, 2.0, -1.0], [2.0, 3.0, -2.0]])


def flown_trace(with_arms: bool = True) -> dict:
    """The planned legs flown with a small wobble, 10 s per leg."""
    t = np.linspace(0.0, 30.0, 601)
    leg = np.minimum((t // 10).astype(int), 2)
    s = (t - 10.0 * leg) / 10.0
    s[-1] = 1.0
    flown = PLANNED[leg] + s[:, None] * (PLANNED[leg + 1] - PLANNED[leg])
    flown[:, 1] += 0.05 * np.sin(t)
    trace = {
        "time_s": t, "north_m": flown[:, 0], "east_m": flown[:, 1], "down_m": flown[:, 2],
        "cross_track_m": cross_track_m(flown, PLANNED),
        "target_distance_m": np.linalg.norm(flown - PLANNED[leg + 1], axis=1),
        "current_seq": (leg + 1).astype(float),
    }
    if with_arms:
        trace["arm_x_m"] = np.where(t < 1.0, np.nan, 0.01 * np.sin(t))
        trace["arm_y_m"] = np.full_like(t, np.nan)
    return trace


REACHED = {0: 0.0, 1: 10.0, 2: 20.0, 3: 30.0}


def png_shape(path) -> tuple:
    image = pytest.importorskip("matplotlib.image")
    return image.imread(path).shape


@pytest.mark.slow
def test_mission_track_figures(tmp_path, monkeypatch):
    figures = capture_saved_figures(monkeypatch)
    trace = flown_trace()
    paths = plot_mission_track(tmp_path / "report", PLANNED, trace, REACHED, "paper waypoints")
    assert [p.name for p in paths] == ["track.png", "errors.png", "arms.png"]
    for p in paths:
        assert p.is_file() and p.parent == tmp_path / "report"
        height, width, channels = png_shape(p)
        assert height > 200 and width > 400 and channels in (3, 4)
    assert sorted(figures) == ["arms.png", "errors.png", "track.png"]
    north, east, down, t = trace["north_m"], trace["east_m"], trace["down_m"], trace["time_s"]

    # track.png: plan view (east across, north up), 3-D view (N, E, up), altitude (up) against time
    plan, view, alt = figures["track.png"].axes
    assert figures["track.png"]._suptitle.get_text() == "paper waypoints: planned vs flown track"
    drawn = lines(plan)
    assert_line(drawn["planned"], PLANNED[:, 1], PLANNED[:, 0])
    assert drawn["planned"].get_marker() == "o" and drawn["planned"].get_linestyle() == "--"
    assert_line(drawn["flown"], east, north)
    assert_line(drawn["start"], east[:1], north[:1])
    assert_line(drawn["end"], east[-1:], north[-1:])
    assert legend_labels(plan) == ["planned", "flown", "start", "end"]
    assert (plan.get_xlabel(), plan.get_ylabel()) == ("y (east) [m]", "x (north) [m]")
    # each waypoint is numbered by its row, at its (east, north)
    assert annotations(plan) == {str(k): (e, n) for k, (n, e, _) in enumerate(PLANNED)}
    drawn = lines(view)
    assert_line_3d(drawn["planned"], PLANNED[:, 0], PLANNED[:, 1], -PLANNED[:, 2])
    assert_line_3d(drawn["flown"], north, east, -down)
    assert (view.get_xlabel(), view.get_ylabel(), view.get_zlabel()) == ("x (north) [m]", "y (east) [m]",
                                                                          "z (up) [m]")
    assert_line(lines(alt)["flown"], t, -down)
    assert sorted(horizontal_lines_y(alt)) == [1.0, 2.0]  # the planned altitudes, once each
    assert vertical_lines_x(alt) == [0.0, 10.0, 20.0, 30.0]  # MISSION_ITEM_REACHED, by seq
    assert "reached" not in lines(alt)  # rows and seqs are not known to agree without waypoint_seqs
    assert (alt.get_xlabel(), alt.get_ylabel()) == ("time [s]", "altitude (up) [m]")
    assert legend_labels(alt) == ["flown", "planned altitudes"]

    # errors.png: cross-track, distance to the current target, current seq (a step), against time
    cross, target, seq = figures["errors.png"].axes
    assert_line(lines(cross)["cross-track"], t, trace["cross_track_m"])
    assert_line(lines(target)["to current target"], t, trace["target_distance_m"])
    assert_line(lines(seq)["current item"], t, trace["current_seq"])
    assert lines(seq)["current item"].get_drawstyle() == "steps-post"
    assert [ax.get_ylabel() for ax in (cross, target, seq)] == ["cross-track [m]", "target distance [m]",
                                                                "current seq"]
    assert seq.get_xlabel() == "time [s]"
    assert all(vertical_lines_x(ax) == [0.0, 10.0, 20.0, 30.0] for ax in (cross, target, seq))

    # arms.png: dX in millimetres (NaN before the first report); dY, all unknown, says so
    arm_x, arm_y = figures["arms.png"].axes
    assert_line(lines(arm_x)["dX"], t, 1000.0 * trace["arm_x_m"])
    assert lines(arm_y) == {} and [text.get_text() for text in arm_y.texts] == ["no data"]
    assert (arm_x.get_ylabel(), arm_y.get_ylabel(), arm_y.get_xlabel()) == ("dX [mm]", "dY [mm]", "time [s]")


def test_waypoint_seqs_number_the_markers(tmp_path, monkeypatch):
    figures = capture_saved_figures(monkeypatch)
    reached = {2: 0.0, 3: 10.0, 4: 20.0, 5: 30.0}
    paths = plot_mission_track(tmp_path, PLANNED, flown_trace(), reached, "takeoff first",
                               waypoint_seqs=[2, 3, 4, 5])
    assert [p.name for p in paths] == ["track.png", "errors.png", "arms.png"]
    plan, _, alt = figures["track.png"].axes
    # THEN the markers carry the mission seqs, at the waypoints' coordinates
    assert annotations(plan) == {str(seq): (e, n) for seq, (n, e, _) in zip([2, 3, 4, 5], PLANNED)}
    # AND the altitude plot marks each waypoint's altitude at the time it was reached
    assert_line(lines(alt)["reached"], [0.0, 10.0, 20.0, 30.0], -PLANNED[:, 2])
    with pytest.raises(ValueError, match="waypoint_seqs has 3 entries for 4 waypoints"):
        plot_mission_track(tmp_path, PLANNED, flown_trace(), {}, "x", waypoint_seqs=[1, 2, 3])


def test_no_arm_data_means_no_arms_figure(tmp_path):
    trace = flown_trace(with_arms=False)
    del trace["current_seq"]
    paths = plot_mission_track(tmp_path / "a", PLANNED, trace, {1: 10.0}, "no arms")
    assert [p.name for p in paths] == ["track.png", "errors.png"]
    assert not (tmp_path / "a" / "arms.png").exists()
    trace = flown_trace(with_arms=True)
    trace["arm_x_m"] = np.full_like(trace["time_s"], np.nan)
    paths = plot_mission_track(tmp_path / "b", PLANNED, trace, {}, "arms unknown")
    assert [p.name for p in paths] == ["track.png", "errors.png"]
    assert not (tmp_path / "b" / "arms.png").exists()


def test_malformed_trace_is_refused(tmp_path):
    trace = flown_trace()
    del trace["target_distance_m"]
    with pytest.raises(ValueError, match="missing keys: target_distance_m"):
        plot_mission_track(tmp_path, PLANNED, trace, REACHED, "x")
    trace = flown_trace()
    trace["east_m"] = trace["east_m"][:-1]
    with pytest.raises(ValueError, match="east_m"):
        plot_mission_track(tmp_path, PLANNED, trace, REACHED, "x")
    with pytest.raises(ValueError, match="K×3"):
        plot_mission_track(tmp_path, PLANNED[:, :2], flown_trace(), REACHED, "x")
