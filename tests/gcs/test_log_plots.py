"""gcs_scripts.log_plots: reading a truth.csv and a .tlog, and the figures drawn from them."""

from __future__ import annotations

import csv
import math
import os
import struct
import subprocess
import sys

import numpy as np
import pytest
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink

from gcs_scripts import log_plots
from gcs_scripts.log_plots import TRUTH_CSV_NEEDS, load_log, plot_log

LOG_START_US = 1_700_000_000_000_000  # a tlog's timestamps are wall-clock microseconds
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def _must_not_be_called(*_args):
    raise AssertionError("the row-by-row fallback ran on a well-formed file")


def f32(values) -> np.ndarray:
    """What survives a MAVLink float field."""
    return np.asarray(values, dtype=np.float32).astype(float)


# ---------------------------------------------------------------------------------------- truth.csv
def circle_rows(n: int = 400, dt_s: float = 0.01) -> list[dict]:
    """A 2 m circle at 1.5 m altitude, yaw turning through the +-pi wrap, arms sliding."""
    rows = []
    for i in range(n):
        t = i * dt_s
        w = 2.0 * math.pi / (n * dt_s)
        north, east, down = 2.0 * math.cos(w * t), 2.0 * math.sin(w * t), -1.5
        vn, ve = -2.0 * w * math.sin(w * t), 2.0 * w * math.cos(w * t)
        roll, pitch = 0.05 * math.sin(w * t), -0.04 * math.cos(w * t)
        yaw = math.atan2(math.sin(w * t + 3.0), math.cos(w * t + 3.0))
        row = {
            "time_us": 5_000_000 + i * 10_000, "armed": 1 if 20 <= i < n - 20 else 0, "on_ground": 0, "ctrl_mode": 2,
            "true_north_m": north, "true_east_m": east, "true_down_m": down,
            "est_north_m": north + 0.01, "est_east_m": east - 0.02, "est_down_m": down + 0.03,
            "true_vn_mps": vn, "true_ve_mps": ve, "true_vd_mps": 0.0,
            "est_vn_mps": vn + 0.001, "est_ve_mps": ve, "est_vd_mps": 0.0,
            "true_roll_rad": roll, "true_pitch_rad": pitch, "true_yaw_rad": yaw,
            "est_roll_rad": roll + 0.002, "est_pitch_rad": pitch, "est_yaw_rad": yaw,
            "sp_north_m": north if i >= n // 2 else math.nan, "sp_east_m": east if i >= n // 2 else math.nan,
            "sp_down_m": down if i >= n // 2 else math.nan,
            "rotor1_radps": 600.0 + i * 0.1, "rotor2_radps": 601.0,
            "rotor3_radps": 602.0 - i * 0.1, "rotor4_radps": 603.0,
            "arm_x_m": 0.02 * math.sin(w * t), "arm_y_m": -0.01 * math.cos(w * t),
            "arm_x_cmd_m": 0.021 * math.sin(w * t), "arm_y_cmd_m": -0.011 * math.cos(w * t),
        }
        rows.append(row)
    return rows


# the columns of a truth.csv as the vehicle writes them (the reader takes them by name: this is a sample)
COLUMNS = tuple(circle_rows(1)[0])


def write_csv(path, rows, columns=COLUMNS, cell=repr) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([cell(row[c]) for c in columns])


def test_truth_csv_loads_exactly(tmp_path):
    rows = circle_rows()
    path = tmp_path / "truth.csv"
    write_csv(path, rows)
    data = load_log(path)
    for column in COLUMNS:
        expected = np.array([float(r[column]) for r in rows])
        np.testing.assert_array_equal(data[column], expected, err_msg=column)
    np.testing.assert_array_equal(data["time_s"], np.array([r["time_us"] for r in rows]) * 1e-6)
    assert data["time_s"][0] == 5.0 and data["time_s"][-1] == pytest.approx(8.99)
    for key in log_plots.TIME_KEYS:
        assert data[key] is data["time_s"]
    assert np.isnan(data["sp_north_m"][:200]).all() and np.isfinite(data["sp_north_m"][200:]).all()


def test_truth_csv_with_blank_cells_text_mode_and_a_line_being_written(tmp_path):
    rows = circle_rows(50)
    for r in rows:
        r["ctrl_mode"] = "POSITION"
    path = tmp_path / "truth.csv"
    write_csv(path, rows, cell=lambda v: "" if isinstance(v, float) and math.isnan(v) else str(v))
    with open(path, "a") as f:
        f.write("5500000,1,0,POSI")  # the writer's next row, half flushed
    data = load_log(path)
    assert len(data["time_s"]) == 50
    assert np.isnan(data["sp_east_m"][:25]).all()
    np.testing.assert_array_equal(data["sp_east_m"][25:], [r["sp_east_m"] for r in rows[25:]])
    assert list(data["ctrl_mode"][:2]) == ["POSITION", "POSITION"]


@pytest.mark.slow
def test_truth_csv_of_100k_rows_loads_in_one_vectorised_read(tmp_path, monkeypatch):
    n = 100_000
    table = np.random.default_rng(1).normal(size=(n, len(COLUMNS)))
    table[:, 0] = np.arange(n) * 4000
    path = tmp_path / "truth.csv"
    np.savetxt(path, table, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.6f")
    monkeypatch.setattr(log_plots, "_load_csv_slowly", _must_not_be_called)  # the row-by-row fallback
    data = load_log(path)
    assert data["time_s"].shape == (n,)
    assert data["time_s"][-1] == pytest.approx((n - 1) * 0.004)


def test_truth_csv_missing_columns_are_named(tmp_path):
    columns = [c for c in COLUMNS if c not in ("true_east_m", "est_yaw_rad", "arm_y_cmd_m")]
    path = tmp_path / "truth.csv"
    write_csv(path, circle_rows(5), columns=columns)
    # arm_y_cmd_m is not needed: only the needed ones are named
    with pytest.raises(ValueError, match="missing columns: est_yaw_rad, true_east_m$"):
        load_log(path)


def test_truth_csv_columns_are_read_by_their_header_names(tmp_path):
    # GIVEN a truth.csv of a later vehicle: columns in another order, one more, the optional ones left out
    rows = circle_rows(30)
    for r in rows:
        r["battery_v"] = 16.8
    optional = {"on_ground", "ctrl_mode", "arm_x_cmd_m", "arm_y_cmd_m"}
    columns = sorted(set(COLUMNS) - optional) + ["battery_v"]
    assert columns[0] != "time_us" and set(TRUTH_CSV_NEEDS) <= set(columns)
    path = tmp_path / "truth.log"  # no .csv: recognised by its header
    write_csv(path, rows, columns=columns)
    # WHEN the ground station loads it THEN every column comes back under its name
    data = load_log(path)
    for column in columns:
        np.testing.assert_array_equal(data[column], [float(r[column]) for r in rows], err_msg=column)
    assert not optional & set(data)
    np.testing.assert_array_equal(data["time_s"], np.array([r["time_us"] for r in rows]) * 1e-6)


def test_truth_csv_with_a_non_numeric_value_names_the_column(tmp_path):
    rows = circle_rows(5)
    rows[3]["true_east_m"] = "oops"
    path = tmp_path / "truth.csv"
    write_csv(path, rows, cell=str)
    with pytest.raises(ValueError, match="true_east_m is not numeric"):
        load_log(path)


def test_empty_and_garbage_files_give_clear_errors(tmp_path):
    empty = tmp_path / "truth.csv"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match="empty"):
        load_log(empty)
    header_only = tmp_path / "header.csv"
    header_only.write_text(",".join(COLUMNS) + "\n")
    with pytest.raises(ValueError, match="no data rows"):
        load_log(header_only)
    text = tmp_path / "notes.csv"
    text.write_text("hello,world\n1,2\n")
    with pytest.raises(ValueError, match="missing columns: time_us, armed"):
        load_log(text)
    noise = tmp_path / "noise.tlog"
    junk = np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8).tobytes()
    noise.write_bytes(junk.replace(b"\xfd", b"\x00").replace(b"\xfe", b"\x00"))  # no MAVLink start byte
    with pytest.raises(ValueError, match="no MAVLink messages"):
        load_log(noise)
    unknown = tmp_path / "flight.dat"
    unknown.write_bytes(b"\x00\x01\x02 not a log at all")
    with pytest.raises(ValueError, match="not a truth.csv .*, a MAVLink .tlog, a ULog or a DataFlash log"):
        load_log(unknown)
    with pytest.raises(FileNotFoundError):
        load_log(tmp_path / "absent.tlog")


def test_damaged_onboard_logs_give_clear_errors(tmp_path):
    pytest.importorskip("pyulog")
    junk = np.random.default_rng(1).integers(0, 256, 4000, dtype=np.uint8).tobytes()
    ulog = tmp_path / "log_0.ulg"
    ulog.write_bytes(b"ULog\x01\x12\x35\x01" + bytes(8) + junk)  # the header, then noise
    with pytest.raises(ValueError, match="ULog"):
        load_log(ulog)
    dataflash = tmp_path / "log_1.bin"
    dataflash.write_bytes(b"\xa3\x95\x80" + junk)
    with pytest.raises(ValueError, match="DataFlash"):
        load_log(dataflash)


def png_shape(path) -> tuple:
    image = pytest.importorskip("matplotlib.image")
    return image.imread(path).shape


@pytest.mark.slow
def test_truth_csv_figures(tmp_path):
    path = tmp_path / "truth.csv"
    write_csv(path, circle_rows())
    paths = plot_log(path, tmp_path / "figs")
    assert [p.name for p in paths] == ["position.png", "attitude.png", "rotors.png", "arms.png"]
    for p in paths:
        assert p.parent == tmp_path / "figs"
        height, width, channels = png_shape(p)
        assert height > 200 and width > 400 and channels in (3, 4)


def test_missing_matplotlib_says_which_extra(tmp_path, monkeypatch):
    path = tmp_path / "truth.csv"
    write_csv(path, circle_rows(5))
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(ImportError, match=r"pip install 'slidequad\[plot\]'"):
        plot_log(path, tmp_path)


# ---------------------------------------------------------------------------------------- .tlog
class TlogWriter:
    """pymavlink's tlog format (mavutil.mavfile's logfile): big-endian µs timestamp, then the packet."""

    def __init__(self, path):
        self.f = open(path, "wb")
        self.encoders = {}

    def put(self, t_us: int, sysid: int, compid: int, msg, dialect=mavlink) -> None:
        key = (sysid, compid, dialect)
        if key not in self.encoders:
            self.encoders[key] = dialect.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.f.write(struct.pack(">Q", t_us) + msg.pack(self.encoders[key]))

    def close(self):
        self.f.close()


def heartbeat(armed: bool, dialect=mavlink):
    return dialect.MAVLink_heartbeat_message(dialect.MAV_TYPE_QUADROTOR, dialect.MAV_AUTOPILOT_PX4,
                                             ARMED if armed else dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
                                             dialect.MAV_STATE_ACTIVE, 3)


def vehicle_messages(k: int, offset_m: float = 0.0):
    """The k-th sample of a circle flown by one vehicle (offset to tell vehicles apart)."""
    a = 0.1 * k
    position = (offset_m + 3.0 * math.cos(a), 3.0 * math.sin(a), -2.0 - 0.01 * k,
                -0.3 * math.sin(a), 0.3 * math.cos(a), -0.1)
    attitude = (0.01 * k, -0.02 * k, math.atan2(math.sin(a + 3.0), math.cos(a + 3.0)))
    outputs = (610.0 + k, 611.0, 612.0, 613.0 - k, 0.001 * k, -0.002 * k)
    return position, attitude, outputs


def write_vehicle(w: TlogWriter, sysid: int, t0_us: int, n: int, offset_m: float = 0.0, active: int = 0b111111,
                  dialect=mavlink) -> None:
    for k in range(n):
        t = t0_us + k * 100_000
        position, attitude, outputs = vehicle_messages(k, offset_m)
        if k % 5 == 0:
            w.put(t, sysid, 1, heartbeat(armed=2 <= k < n - 2, dialect=dialect), dialect)
        w.put(t + 1000, sysid, 1, dialect.MAVLink_local_position_ned_message(k * 100, *position), dialect)
        w.put(t + 2000, sysid, 1, dialect.MAVLink_attitude_message(k * 100, *attitude, 0.0, 0.0, 0.0), dialect)
        if dialect is mavlink:  # ACTUATOR_OUTPUT_STATUS has id 375: MAVLink 2 only
            w.put(t + 3000, sysid, 1, mavlink.MAVLink_actuator_output_status_message(
                k * 100_000, active, list(outputs) + [0.0] * 26))


def test_tlog_loads_what_the_autopilot_reported(tmp_path):
    path = tmp_path / "flight.tlog"
    w = TlogWriter(path)
    w.put(LOG_START_US, 255, 190, mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                                                    ARMED, 0, 0, 3))  # the GCS: not a vehicle
    write_vehicle(w, 1, LOG_START_US + 500_000, 20)
    for k in range(4):  # a camera on the vehicle, never armed: its heartbeat must not count
        w.put(LOG_START_US + 600_000 + k * 1_000_000, 1, 100, mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
    w.put(LOG_START_US + 700_000, 1, 1, mavlink.MAVLink_position_target_local_ned_message(
        0, mavlink.MAV_FRAME_LOCAL_NED, 0, 1.0, 2.0, -3.0, 0, 0, 0, 0, 0, 0, 0, 0))
    w.put(LOG_START_US + 800_000, 1, 1, mavlink.MAVLink_position_target_local_ned_message(
        0, mavlink.MAV_FRAME_LOCAL_NED, 0b111, 9.0, 9.0, 9.0, 0, 0, 0, 0, 0, 0, 0, 0))  # position ignored
    w.close()

    data = load_log(path)
    samples = [vehicle_messages(k) for k in range(20)]
    np.testing.assert_allclose(data["position_time_s"], 0.501 + 0.1 * np.arange(20), rtol=0, atol=1e-9)
    np.testing.assert_allclose(data["attitude_time_s"], 0.502 + 0.1 * np.arange(20), rtol=0, atol=1e-9)
    for i, key in enumerate(log_plots.POSITION_KEYS):
        np.testing.assert_array_equal(data[key], f32([s[0][i] for s in samples]), err_msg=key)
    for i, key in enumerate(log_plots.ATTITUDE_KEYS):
        np.testing.assert_array_equal(data[key], f32([s[1][i] for s in samples]), err_msg=key)
    for i, key in enumerate(log_plots.ACTUATOR_KEYS):
        np.testing.assert_array_equal(data[key], f32([s[2][i] for s in samples]), err_msg=key)
    np.testing.assert_allclose(data["heartbeat_time_s"], 0.5 + 0.5 * np.arange(4), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(data["armed"], [0.0, 1.0, 1.0, 1.0])  # k = 0, 5, 10, 15
    np.testing.assert_allclose(data["setpoint_time_s"], [0.7, 0.8], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(data["sp_north_m"], [1.0, math.nan])
    np.testing.assert_array_equal(data["sp_down_m"], [-3.0, math.nan])
    assert "true_north_m" not in data


def test_tlog_actuator_active_count_limits_the_outputs(tmp_path):
    path = tmp_path / "flight.tlog"
    w = TlogWriter(path)
    write_vehicle(w, 1, LOG_START_US, 3, active=4)  # a count: four rotors, no arm outputs
    w.close()
    data = load_log(path)
    assert np.isfinite(data["rotor4_radps"]).all()
    assert np.isnan(data["arm_x_m"]).all() and np.isnan(data["arm_y_m"]).all()


def test_tlog_rotor_speeds_and_arms_come_from_named_values_where_the_vehicle_sends_them(tmp_path):
    # GIVEN a PX4-profile log: ACTUATOR_OUTPUT_STATUS in pulse widths [us], the rotor speeds and arm
    #       displacements as NAMED_VALUE_FLOAT batches (one time_boot_ms each, other names between)
    path = tmp_path / "flight.tlog"
    w = TlogWriter(path)
    w.put(LOG_START_US, 1, 1, heartbeat(armed=True))
    for k in range(3):
        t = LOG_START_US + 1000 + k * 100_000
        w.put(t, 1, 1, mavlink.MAVLink_actuator_output_status_message(k * 100_000, 6, [1500.0] * 6 + [0.0] * 26))
        for i, (name, value) in enumerate((("ARM_DX", 0.01 * k), ("ARM_DY", -0.02), ("J_XX", 0.05), ("W1", 400.0 + k),
                                           ("W2", 401.0), ("W3", 402.0), ("W4", 403.0))):
            w.put(t + 10 + i, 1, 1, mavlink.MAVLink_named_value_float_message(k * 100, name.encode(), value))
    w.close()
    # THEN the rotor and arm signals are the named values, one sample per batch
    data = load_log(path)
    np.testing.assert_array_equal(data["rotor1_radps"], [400.0, 401.0, 402.0])
    np.testing.assert_array_equal(data["arm_x_m"], f32([0.0, 0.01, 0.02]))
    assert data["actuator_time_s"].size == 3 and (data["rotor4_radps"] == 403.0).all()


def test_tlog_in_mavlink1_is_read(tmp_path):
    path = tmp_path / "v1.tlog"
    w = TlogWriter(path)
    write_vehicle(w, 3, LOG_START_US, 10, dialect=mavlink1)
    w.close()
    data = load_log(path)
    np.testing.assert_array_equal(data["est_east_m"], f32([vehicle_messages(k)[0][1] for k in range(10)]))
    assert data["actuator_time_s"].size == 0 and data["rotor1_radps"].size == 0


def test_tlog_is_read_as_mavlink2_even_if_mavutil_was_loaded_for_mavlink1(tmp_path):
    path = tmp_path / "mixed.tlog"
    w = TlogWriter(path)
    write_vehicle(w, 1, LOG_START_US, 5, dialect=mavlink1)  # MAVLink 1 first: pymavlink would stay on v1
    write_vehicle(w, 1, LOG_START_US + 10_000_000, 5)
    w.close()
    script = ("from pymavlink import mavutil; assert mavutil.mavlink.WIRE_PROTOCOL_VERSION == '1.0'\n"
              "from gcs_scripts.log_plots import load_log\n"
              f"d = load_log({str(path)!r}); print(len(d['position_time_s']), len(d['actuator_time_s']))")
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["10", "5"]


def write_two_vehicles(path) -> None:
    w = TlogWriter(path)
    write_vehicle(w, 2, LOG_START_US, 10, offset_m=100.0)  # sysid 2 is heard first
    write_vehicle(w, 1, LOG_START_US + 50_000, 12, offset_m=-100.0)
    w.close()


def test_tlog_with_several_vehicles_picks_one(tmp_path):
    path = tmp_path / "two.tlog"
    write_two_vehicles(path)
    first = load_log(path)
    assert len(first["est_north_m"]) == 10 and first["est_north_m"][0] == pytest.approx(103.0)
    one = load_log(path, sysid=1)
    assert len(one["est_north_m"]) == 12 and one["est_north_m"][0] == pytest.approx(-97.0)
    np.testing.assert_allclose(one["position_time_s"][0], 0.051, atol=1e-9)  # time from the log's first packet
    with pytest.raises(ValueError, match=r"no vehicle with sysid 7; vehicles in this log: \[2, 1\]"):
        load_log(path, sysid=7)
    assert "vehicle sysid 1 of 2 vehicles" in log_plots._load(path, 1)[1]


@pytest.mark.slow
def test_tlog_figures(tmp_path):
    path = tmp_path / "two.tlog"
    write_two_vehicles(path)
    paths = plot_log(path, tmp_path / "figs", sysid=1)
    assert [p.name for p in paths] == ["position.png", "attitude.png", "rotors.png", "arms.png"]
    for p in paths:
        height, width, _ = png_shape(p)
        assert height > 200 and width > 400


def test_tlog_without_actuator_outputs_draws_what_it_has(tmp_path):
    path = tmp_path / "v1.tlog"
    w = TlogWriter(path)
    write_vehicle(w, 1, LOG_START_US, 10, dialect=mavlink1)
    w.close()
    assert [p.name for p in plot_log(path, tmp_path)] == ["position.png", "attitude.png"]


def test_tlog_without_an_autopilot_is_refused(tmp_path):
    path = tmp_path / "gcs_only.tlog"
    w = TlogWriter(path)
    w.put(LOG_START_US, 255, 190, mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                                                    0, 0, 0, 3))
    w.close()
    with pytest.raises(ValueError, match="no autopilot heartbeat"):
        load_log(path)
