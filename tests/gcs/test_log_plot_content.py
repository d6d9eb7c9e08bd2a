"""gcs_scripts.log_plots: what the figures of a truth.csv and of a .tlog show, line by line.

tests/gcs/test_log_plots.py checks the loading and that the files are written; here the figures'
matplotlib objects are read back (tests/gcs/saved_figures.py): every plotted line must be the
log's signal, in the axis' units, under its axis label and legend name.
"""

from __future__ import annotations

import csv
import math
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink
from tests.saved_figures import assert_line, capture_saved_figures, legend_labels, lines, xy

from gcs_scripts.log_plots import TRUTH_CSV_NEEDS, plot_log

N = 300
T0_US, DT_US = 2_000_000, 10_000
ARMED_ROWS = range(50, 250)


def truth_columns() -> dict[str, np.ndarray]:
    """A 1.5 m circle at 2 m altitude, yaw through the +-180 deg wrap, arms sliding; the setpoint
    known only in the second half: the columns a truth.csv must have (zero where the figures do
    not draw them), and the optional commanded arm positions."""
    i = np.arange(N)
    t = (T0_US + i * DT_US) * 1e-6
    w = 2.0 * math.pi / (N * DT_US * 1e-6)
    a = w * (t - t[0])
    c = {name: np.zeros(N) for name in TRUTH_CSV_NEEDS}
    c["time_us"] = (T0_US + i * DT_US).astype(float)
    c["armed"] = np.where((i >= ARMED_ROWS.start) & (i < ARMED_ROWS.stop), 1.0, 0.0)
    c["ctrl_mode"] = np.full(N, 2.0)
    c["true_north_m"], c["true_east_m"], c["true_down_m"] = 1.5 * np.cos(a), 1.5 * np.sin(a), np.full(N, -2.0)
    c["est_north_m"] = c["true_north_m"] + 0.03
    c["est_east_m"] = c["true_east_m"] - 0.02
    c["est_down_m"] = c["true_down_m"] + 0.05
    c["true_roll_rad"], c["true_pitch_rad"] = 0.05 * np.sin(a), -0.04 * np.cos(a)
    c["true_yaw_rad"] = np.arctan2(np.sin(a + 2.5), np.cos(a + 2.5))
    c["est_roll_rad"], c["est_pitch_rad"] = c["true_roll_rad"] + 0.01, c["true_pitch_rad"] - 0.01
    c["est_yaw_rad"] = c["true_yaw_rad"]
    half = i >= N // 2
    for axis in ("north", "east", "down"):
        c[f"sp_{axis}_m"] = np.where(half, c[f"true_{axis}_m"] + 0.1, np.nan)
    for k in range(1, 5):
        c[f"rotor{k}_radps"] = 500.0 + 10.0 * k + 0.2 * i * (-1) ** k
    c["arm_x_m"], c["arm_y_m"] = 0.02 * np.sin(a), -0.015 * np.cos(a)
    c["arm_x_cmd_m"], c["arm_y_cmd_m"] = 0.022 * np.sin(a), -0.016 * np.cos(a)
    return c


def write_truth_csv(path, columns: dict[str, np.ndarray]) -> None:
    """Every column given, in reverse order: the reader goes by the names in the header."""
    names = list(reversed(columns))
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(names)
        for k in range(N):
            writer.writerow([repr(float(columns[name][k])) for name in names])


@pytest.fixture
def truth_figures(tmp_path, monkeypatch):
    columns = truth_columns()
    path = tmp_path / "truth.csv"
    write_truth_csv(path, columns)
    figures = capture_saved_figures(monkeypatch)
    paths = plot_log(path, tmp_path / "figs")
    assert [p.name for p in paths] == list(figures) == ["position.png", "attitude.png", "rotors.png", "arms.png"]
    return columns, columns["time_us"] * 1e-6, figures


def armed_spans(ax) -> list[tuple[float, float]]:
    spans = []
    for patch in ax.patches:
        if patch.get_label() == "armed" or patch.get_facecolor()[:3] == pytest.approx((0.85, 0.85, 0.85)):
            spans.append((patch.get_x(), patch.get_x() + patch.get_width()))
    return spans


@pytest.mark.slow
def test_truth_csv_position_figure_draws_truth_estimate_and_setpoint(truth_figures):
    c, t, figures = truth_figures
    north, east, altitude, plan = figures["position.png"].axes
    # THEN each component is drawn against time: truth solid, estimate dashed, setpoint dotted,
    #      altitude as up (minus down), NaN where the setpoint is not known
    for ax, suffix, sign, ylabel in ((north, "north_m", 1.0, "north [m]"), (east, "east_m", 1.0, "east [m]"),
                                     (altitude, "down_m", -1.0, "altitude (up) [m]")):
        drawn = lines(ax)
        assert sorted(drawn) == ["estimate", "setpoint", "truth"], ax.get_ylabel()
        assert_line(drawn["truth"], t, sign * c[f"true_{suffix}"])
        assert_line(drawn["estimate"], t, sign * c[f"est_{suffix}"])
        assert_line(drawn["setpoint"], t, sign * c[f"sp_{suffix}"])
        assert [drawn[k].get_linestyle() for k in ("truth", "estimate", "setpoint")] == ["-", "--", ":"]
        assert ax.get_ylabel() == ylabel
        # AND the armed interval is shaded, from the first armed row to the first disarmed one
        assert armed_spans(ax) == [(t[ARMED_ROWS.start], t[ARMED_ROWS.stop])]
    assert altitude.get_xlabel() == "time [s]"
    assert north.get_title() == "truth.csv (truth vs estimate): position"
    assert legend_labels(north) == ["truth", "estimate", "setpoint", "armed"]
    # AND the plan view has east across and north up, the start and the end marked on the truth
    drawn = lines(plan)
    assert_line(drawn["truth"], c["true_east_m"], c["true_north_m"])
    assert_line(drawn["estimate"], c["est_east_m"], c["est_north_m"])
    assert_line(drawn["setpoint"], c["sp_east_m"], c["sp_north_m"])
    assert_line(drawn["start"], c["true_east_m"][:1], c["true_north_m"][:1])
    assert_line(drawn["end"], c["true_east_m"][-1:], c["true_north_m"][-1:])
    assert (plan.get_xlabel(), plan.get_ylabel()) == ("y (east) [m]", "x (north) [m]")


def test_truth_csv_attitude_figure_is_in_degrees_and_breaks_the_yaw_line_at_the_wrap(truth_figures):
    c, t, figures = truth_figures
    roll, pitch, yaw = figures["attitude.png"].axes
    for ax, angle in ((roll, "roll"), (pitch, "pitch")):
        drawn = lines(ax)
        assert_line(drawn["truth"], t, np.degrees(c[f"true_{angle}_rad"]))
        assert_line(drawn["estimate"], t, np.degrees(c[f"est_{angle}_rad"]))
        assert ax.get_ylabel() == f"{angle} [deg]"
    assert yaw.get_ylabel() == "yaw [deg]" and yaw.get_xlabel() == "time [s]"
    expected_deg = np.degrees(c["true_yaw_rad"])
    wraps = np.flatnonzero(np.abs(np.diff(expected_deg)) > 180.0)
    assert len(wraps) == 1  # the data cross the wrap once
    for name in ("truth", "estimate"):
        x, y = xy(lines(yaw)[name])
        # the yaw is every sample in degrees, with one NaN (a gap, no line across the plot) at the wrap
        assert np.isnan(y).sum() == 1 and np.isnan(x).sum() == 1
        gap = int(np.flatnonzero(np.isnan(y))[0])
        assert gap == wraps[0] + 1
        np.testing.assert_array_equal(x[~np.isnan(x)], t)
        np.testing.assert_array_equal(y[~np.isnan(y)], expected_deg)
    assert legend_labels(roll) == ["truth", "estimate"]


def test_truth_csv_rotor_and_arm_figures(truth_figures):
    c, t, figures = truth_figures
    (ax,) = figures["rotors.png"].axes
    drawn = lines(ax)
    assert sorted(drawn) == ["rotor 1", "rotor 2", "rotor 3", "rotor 4"]
    for k in range(1, 5):
        assert_line(drawn[f"rotor {k}"], t, c[f"rotor{k}_radps"])
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("time [s]", "rotor speed [rad/s]")
    assert armed_spans(ax) == [(t[ARMED_ROWS.start], t[ARMED_ROWS.stop])]
    assert legend_labels(ax) == ["rotor 1", "rotor 2", "rotor 3", "rotor 4", "armed"]
    # the arm displacements in millimetres, measured and commanded
    arm_x, arm_y = figures["arms.png"].axes
    for ax, axis in ((arm_x, "x"), (arm_y, "y")):
        drawn = lines(ax)
        assert_line(drawn["measured"], t, 1000.0 * c[f"arm_{axis}_m"])
        assert_line(drawn["commanded"], t, 1000.0 * c[f"arm_{axis}_cmd_m"])
        assert ax.get_ylabel() == f"d{axis.upper()} [mm]"
    assert legend_labels(arm_x) == ["measured", "commanded"]


# ---------------------------------------------------------------------------------------- .tlog
LOG_START_US = 1_700_000_000_000_000
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def f32(values) -> np.ndarray:
    return np.asarray(values, dtype=np.float32).astype(float)


def write_tlog(path, n: int = 30) -> dict[str, np.ndarray]:
    """Vehicle 1 reporting a square-ish climb at 10 Hz (pymavlink's tlog layout: big-endian µs
    timestamp, then the packet); returns the values sent, keyed as the plots' signals."""
    encoder = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    sent = {k: [] for k in ("position_t", "north", "east", "down", "attitude_t", "roll", "pitch", "yaw",
                            "actuator_t", "rotor1", "rotor4", "arm_x", "arm_y")}
    with open(path, "wb") as f:
        def put(t_us, msg):
            f.write(struct.pack(">Q", t_us) + msg.pack(encoder))
        for k in range(n):
            t = LOG_START_US + k * 100_000
            if k % 5 == 0:
                put(t, mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                                         ARMED if 5 <= k < n - 5 else 0, 0,
                                                         mavlink.MAV_STATE_ACTIVE, 3))
            north, east, down = 0.1 * k, 0.05 * k * k / n, -1.0 - 0.02 * k
            put(t + 1000, mavlink.MAVLink_local_position_ned_message(k * 100, north, east, down, 0.0, 0.0, 0.0))
            roll, pitch, yaw = 0.01 * k, -0.005 * k, 0.3
            put(t + 2000, mavlink.MAVLink_attitude_message(k * 100, roll, pitch, yaw, 0.0, 0.0, 0.0))
            outputs = [600.0 + k, 601.0, 602.0, 603.0 - k, 0.001 * k, -0.0005 * k]
            put(t + 3000, mavlink.MAVLink_actuator_output_status_message(k * 100_000, 0b111111, outputs + [0.0] * 26))
            for key, value in (("position_t", (t + 1000 - LOG_START_US) * 1e-6), ("north", north),
                               ("east", east), ("down", down), ("attitude_t", (t + 2000 - LOG_START_US) * 1e-6),
                               ("roll", roll), ("pitch", pitch), ("yaw", yaw),
                               ("actuator_t", (t + 3000 - LOG_START_US) * 1e-6), ("rotor1", outputs[0]),
                               ("rotor4", outputs[3]), ("arm_x", outputs[4]), ("arm_y", outputs[5])):
                sent[key].append(value)
    return {k: np.array(v) for k, v in sent.items()}


def test_tlog_figures_draw_the_vehicle_estimate_only(tmp_path, monkeypatch):
    path = tmp_path / "flight.tlog"
    sent = write_tlog(path)
    figures = capture_saved_figures(monkeypatch)
    plot_log(path, tmp_path / "figs")
    assert list(figures) == ["position.png", "attitude.png", "rotors.png", "arms.png"]
    # THEN a tlog has one series, the vehicle's estimate as sent (float32 on the wire), on the
    #      logger's clock from the log's first packet; no truth, no setpoint (none was sent)
    north, east, altitude, plan = figures["position.png"].axes
    for ax, values in ((north, f32(sent["north"])), (east, f32(sent["east"])), (altitude, -f32(sent["down"]))):
        drawn = lines(ax)
        assert sorted(drawn) == ["vehicle estimate"]
        x, y = xy(drawn["vehicle estimate"])
        np.testing.assert_allclose(x, sent["position_t"], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(y, values)
    assert north.get_title() == "flight.tlog (vehicle sysid 1): position"
    assert_line(lines(plan)["vehicle estimate"], f32(sent["east"]), f32(sent["north"]))
    roll = figures["attitude.png"].axes[0]
    np.testing.assert_array_equal(xy(lines(roll)["vehicle estimate"])[1], np.degrees(f32(sent["roll"])))
    (rotors,) = figures["rotors.png"].axes
    assert rotors.get_title() == "flight.tlog (vehicle sysid 1): rotor speeds (vehicle report)"
    x, y = xy(lines(rotors)["rotor 4"])
    np.testing.assert_allclose(x, sent["actuator_t"], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(y, f32(sent["rotor4"]))
    # the armed shading spans the heartbeats that said armed (k = 5 .. 20) up to the first that did not
    heartbeat_t = (np.arange(0, 30, 5) * 100_000) * 1e-6
    spans = armed_spans(rotors)
    assert len(spans) == 1 and spans[0] == pytest.approx((heartbeat_t[1], heartbeat_t[5]), abs=1e-9)
    arm_x, _ = figures["arms.png"].axes
    drawn = lines(arm_x)
    assert sorted(drawn) == ["measured"]  # a tlog has no commanded arm position
    np.testing.assert_array_equal(xy(drawn["measured"])[1], 1000.0 * f32(sent["arm_x"]))
