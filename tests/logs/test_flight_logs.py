"""Flight logs: flight.tlog (every MAVLink packet in and out) and truth.csv (truth vs estimate).

A lockstep vehicle with a MAVLink `listen` endpoint on a free loopback port, two pymavlink clients
talking to it, and a log dir in tmp_path: one flight (3 s on the ground, arm by COMMAND_LONG,
hover at 1 m) is logged, then both files are read back the way a user would.
"""

from __future__ import annotations

import csv
import functools
import math
import os
import socket
import subprocess
import sys
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from firmware_sim import sitl as sitl_module  # noqa: E402
from firmware_sim import sitl_cli  # noqa: E402
from firmware_sim.mavlink.vehicle import MavlinkVehicle  # noqa: E402
from firmware_sim.runtime.scheduler import Task  # noqa: E402
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig, new_log_run_dir  # noqa: E402
from firmware_sim.logs.truth_log import COLUMNS  # noqa: E402
from slidequad_fc.messages import TrajectorySetpoint  # noqa: E402

mavlink = mavutil.mavlink
HEADER = ("time_us,armed,on_ground,ctrl_mode,true_north_m,true_east_m,true_down_m,est_north_m,est_east_m,"
          "est_down_m,true_vn_mps,true_ve_mps,true_vd_mps,est_vn_mps,est_ve_mps,est_vd_mps,true_roll_rad,"
          "true_pitch_rad,true_yaw_rad,est_roll_rad,est_pitch_rad,est_yaw_rad,sp_north_m,sp_east_m,sp_down_m,"
          "rotor1_radps,rotor2_radps,rotor3_radps,rotor4_radps,arm_x_m,arm_y_m,arm_x_cmd_m,arm_y_cmd_m")
GROUND_S, FLIGHT_S = 3.0, 7.0
HOVER_NED_M = (0.0, 0.0, -1.0)
LOG_RATE_HZ = 50
GCS_IDS = ((255, 190), (254, 191))


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def drain(clients) -> list:
    received = []
    for client in clients:
        while (msg := client.recv_match(blocking=False)) is not None:
            received.append(msg)
    return received


def run(sitl: Sitl, clients, seconds: float) -> list:
    """Advance the vehicle in 20 ms slices, collecting what the clients receive."""
    received = []
    for _ in range(int(round(seconds / 0.02))):
        sitl.run_for(0.02)
        received.extend(drain(clients))
    return received


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """One logged flight; yields what the test side saw, for comparison with the logs."""
    log_dir = tmp_path_factory.mktemp("logs")
    port = free_udp_port()
    config = SitlConfig(timing="lockstep", seed=1, log_dir=log_dir, log_rate_hz=LOG_RATE_HZ,
                        link=LinkConfig(default_links=False, listen=(("127.0.0.1", port),)))
    plant_rows = []
    clients = [mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=s, source_component=c)
               for s, c in GCS_IDS]
    clock = []
    try:
        # the link's housekeeping on simulated time: on a machine too busy for the lockstep flight to
        # outrun the wall clock, its at-least-once-a-wall-second heartbeat would add beats to the log
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(sitl_module, "MavlinkVehicle",
                          functools.partial(MavlinkVehicle, housekeeping_clock_us=lambda: clock[0]()))
            sitl = Sitl(config)
        clock.append(sitl.now_us)
        with sitl:
            # what the plant itself reports, read in the same ticks as the log's rows, just after them
            sitl.add_task(Task("plant_probe", lambda now: plant_rows.append(
                (now, sitl.plant.vehicle_state(), sitl.plant.rotor_speeds(), sitl.plant.arm_state())),
                LOG_RATE_HZ, 500, 99))
            for client in clients:  # two peers on one endpoint: every packet goes out twice
                client.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            received = run(sitl, clients, GROUND_S)
            sitl.firmware.setpoint_source = lambda now_us, state: TrajectorySetpoint(now_us, HOVER_NED_M)
            clients[0].mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            received += run(sitl, clients, FLIGHT_S)
            boot_unix_us, run_dir = sitl.boot_unix_us, sitl.log_run_dir
    finally:
        for client in clients:
            client.close()
    yield {"run_dir": run_dir, "boot_unix_us": boot_unix_us, "received": received, "plant_rows": plant_rows,
           "log_dir": log_dir}


def read_tlog(path) -> list:
    log = mavutil.mavlink_connection(str(path))
    try:
        messages = []
        while (msg := log.recv_match()) is not None:
            messages.append(msg)
        return messages
    finally:
        log.close()


def read_truth(path) -> tuple[str, list[dict]]:
    with open(path, newline="") as f:
        header = f.readline().rstrip("\n")
        f.seek(0)
        return header, [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def sim_s(msg, boot_unix_us: int) -> float:
    return msg._timestamp - boot_unix_us * 1e-6


# ------------------------------------------------------------------------------ flight.tlog
def test_the_tlog_holds_the_vehicles_telemetry_stamped_with_simulated_time(flight):
    messages = read_tlog(flight["run_dir"] / "flight.tlog")
    types = {m.get_type() for m in messages}
    assert {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT", "COMMAND_ACK"} <= types
    assert "BAD_DATA" not in types
    stamps = [m._timestamp for m in messages]
    assert stamps == sorted(stamps)
    # the lockstep flight took about a second of wall time; the log spans its 10 simulated seconds
    assert sim_s(messages[0], flight["boot_unix_us"]) == pytest.approx(0.0, abs=0.01)
    assert sim_s(messages[-1], flight["boot_unix_us"]) == pytest.approx(GROUND_S + FLIGHT_S, abs=0.1)
    # once per message although two peers each got a copy: heartbeats exactly 1 s apart
    beats = [sim_s(m, flight["boot_unix_us"]) for m in messages
             if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
    assert len(beats) == GROUND_S + FLIGHT_S
    assert [round(b - a, 4) for a, b in zip(beats, beats[1:])] == [1.0] * (len(beats) - 1)


def test_the_tlog_holds_what_the_vehicle_received_and_answered(flight):
    messages = read_tlog(flight["run_dir"] / "flight.tlog")
    from_gcs = {(m.get_srcSystem(), m.get_type()) for m in messages if m.get_srcSystem() != 1}
    assert {(255, "HEARTBEAT"), (254, "HEARTBEAT"), (255, "COMMAND_LONG")} <= from_gcs
    arm = next(m for m in messages if m.get_type() == "COMMAND_LONG")
    ack = next(m for m in messages if m.get_type() == "COMMAND_ACK")
    assert (arm.command, arm.param1) == (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    assert (ack.command, ack.result, ack.target_system) == (arm.command, mavlink.MAV_RESULT_ACCEPTED, 255)
    assert sim_s(arm, flight["boot_unix_us"]) == pytest.approx(GROUND_S, abs=0.01)
    assert arm._timestamp <= ack._timestamp
    # the log's packets are the ones on the wire: the client got the same ACK, byte for byte
    wire = [m for m in flight["received"] if m.get_type() == "COMMAND_ACK"]
    assert bytes(ack.get_msgbuf()) in {bytes(m.get_msgbuf()) for m in wire}


def test_mavlogdump_reads_the_tlog(flight):
    out = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types", "HEARTBEAT",
                          str(flight["run_dir"] / "flight.tlog")],
                         capture_output=True, text=True, timeout=60, check=True).stdout
    vehicle_beats = [line for line in out.splitlines() if "HEARTBEAT" in line and "type : 2," in line]
    assert len(vehicle_beats) == GROUND_S + FLIGHT_S


# ------------------------------------------------------------------------------ truth.csv
def test_the_truth_log_has_its_header_and_a_row_per_tick(flight):
    header, rows = read_truth(flight["run_dir"] / "truth.csv")
    assert header == HEADER == ",".join(COLUMNS)
    times = [int(r["time_us"]) for r in rows]
    assert len(rows) == (GROUND_S + FLIGHT_S) * LOG_RATE_HZ
    assert set(b - a for a, b in zip(times, times[1:])) == {1_000_000 // LOG_RATE_HZ}


def test_the_truth_log_follows_the_flight(flight):
    _, rows = read_truth(flight["run_dir"] / "truth.csv")
    ground = [r for r in rows if r["time_us"] < GROUND_S * 1e6]
    hover = [r for r in rows if r["time_us"] >= (GROUND_S + FLIGHT_S - 3.0) * 1e6]
    assert all(r["armed"] == 0 and r["on_ground"] == 1 and r["rotor1_radps"] == 0 for r in ground)
    assert all(math.isnan(r["sp_down_m"]) for r in ground)  # no setpoint while disarmed
    assert all(r["armed"] == 1 and r["on_ground"] == 0 for r in hover)
    assert all((r["sp_north_m"], r["sp_east_m"], r["sp_down_m"]) == HOVER_NED_M for r in hover)
    assert {r["ctrl_mode"] for r in rows} == {2}  # SQ_CTRL_MODE's default, combined
    assert all(r["true_down_m"] == pytest.approx(-1.0, abs=0.1) for r in hover)
    assert all(r["rotor1_radps"] > 0 and r["arm_x_cmd_m"] != 0 for r in hover)


def test_truth_and_estimate_agree_within_centimetres_in_hover(flight):
    _, rows = read_truth(flight["run_dir"] / "truth.csv")
    hover = [r for r in rows if r["time_us"] >= (GROUND_S + FLIGHT_S - 3.0) * 1e6]

    def worst(name):
        return max(abs(r[f"true_{name}"] - r[f"est_{name}"]) for r in hover)
    assert worst("north_m") < 0.1 and worst("east_m") < 0.1 and worst("down_m") < 0.05
    assert max(worst(v) for v in ("vn_mps", "ve_mps", "vd_mps")) < 0.05
    assert math.degrees(max(worst("roll_rad"), worst("pitch_rad"))) < 0.5
    assert math.degrees(worst("yaw_rad")) < 1.0
    # two sources, not one column written twice
    assert any(r["true_north_m"] != r["est_north_m"] for r in hover)


def test_the_truth_columns_are_what_the_plant_reports(flight):
    _, rows = read_truth(flight["run_dir"] / "truth.csv")
    probes = {now: rest for now, *rest in flight["plant_rows"]}
    assert len(probes) == len(rows)
    for row in rows:
        state, rotors, arm = probes[int(row["time_us"])]
        logged = [row[c] for c in ("true_north_m", "true_east_m", "true_down_m", "true_vn_mps", "true_ve_mps",
                                   "true_vd_mps", "true_roll_rad", "true_pitch_rad", "true_yaw_rad",
                                   "rotor1_radps", "rotor2_radps", "rotor3_radps", "rotor4_radps",
                                   "arm_x_m", "arm_y_m")]
        plant = [*state.position_ned_m, *state.velocity_ned_mps, state.roll_rad, state.pitch_rad, state.yaw_rad,
                 *rotors, *arm.displacement_m]
        assert logged == pytest.approx(plant, rel=1e-8, abs=1e-12)  # 9 significant digits


def test_the_ground_station_reads_every_column_by_the_header_the_vehicle_writes(flight):
    # gcs_scripts may not import the emulator: the header is the contract, the writer owns the columns
    from gcs_scripts.log_plots import load_log
    path = flight["run_dir"] / "truth.csv"
    data = load_log(path)
    _, rows = read_truth(path)
    for name in COLUMNS:
        np.testing.assert_array_equal(data[name], [r[name] for r in rows], err_msg=name)


# ------------------------------------------------------------------------------ run directories and the CLI
def test_run_directories_are_named_by_time_and_never_reused(tmp_path):
    when = datetime(2024, 5, 17, 9, 3, 7)
    names = [new_log_run_dir(tmp_path / "logs", when).name for _ in range(3)]
    assert names == ["2024-05-17_09-03-07", "2024-05-17_09-03-07_2", "2024-05-17_09-03-07_3"]


def test_without_a_log_dir_nothing_is_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with Sitl(SitlConfig(timing="lockstep", state_dir=tmp_path / "state")) as sitl:
        sitl.run_for(0.5)
        assert sitl.log_run_dir is None and sitl.summary()["log_dir"] is None
    assert not [p for p in tmp_path.rglob("*") if p.is_file() and p.suffix in (".csv", ".tlog", ".ulg", ".BIN")]


def cli(tmp_path, *extra: str) -> list[str]:
    return ["--lockstep", "--duration", "3", "--status-interval", "0", "--no-default-links",
            "--gcs", f"127.0.0.1:{free_udp_port()}", "--state-dir", str(tmp_path / "state"), *extra]


def test_cli_writes_both_logs_to_a_new_directory_each_run(tmp_path, capsys):
    assert sitl_cli.main(cli(tmp_path, "--log-rate", "100")) == 0
    assert sitl_cli.main(cli(tmp_path)) == 0
    banners = [line for line in capsys.readouterr().out.splitlines() if "logs in" in line]
    dirs = [Path(line.split("logs in ", 1)[1]) for line in banners]
    assert len(dirs) == 2 and dirs[0] != dirs[1]
    assert sorted(p.parent for p in (tmp_path / "state" / "logs").glob("*/truth.csv")) == sorted(dirs)
    for run_dir, rate_hz in zip(dirs, (100, LOG_RATE_HZ)):
        assert {p.name for p in run_dir.iterdir()} == {"flight.tlog", "truth.csv"}
        _, rows = read_truth(run_dir / "truth.csv")
        assert len(rows) == 3 * rate_hz
        assert {m.get_type() for m in read_tlog(run_dir / "flight.tlog")} >= {"HEARTBEAT", "ATTITUDE"}


def test_cli_no_log_writes_nothing(tmp_path, capsys):
    assert sitl_cli.main(cli(tmp_path, "--no-log")) == 0
    assert "logs in" not in capsys.readouterr().out
    assert not (tmp_path / "state" / "logs").exists()


def test_cli_log_dir_option_and_mavlink_off(tmp_path, capsys):
    argv = ["--lockstep", "--duration", "1", "--status-interval", "0", "--no-mavlink",
            "--state-dir", str(tmp_path / "state"), "--log-dir", str(tmp_path / "mine")]
    assert sitl_cli.main(argv) == 0
    run_dir, = (tmp_path / "mine").iterdir()
    assert [p.name for p in run_dir.iterdir()] == ["truth.csv"]  # no link, no tlog
    assert f"logs in {run_dir}" in capsys.readouterr().out


@pytest.mark.parametrize("rate", ["7", "0", "2000", "fifty"])
def test_a_log_rate_the_scheduler_cannot_run_is_refused_clearly(rate, capsys):
    with pytest.raises(SystemExit) as info:
        sitl_cli.main(["--log-rate", rate])
    assert info.value.code == 2
    assert "--log-rate" in capsys.readouterr().err


def test_the_library_refuses_a_bad_log_rate_before_writing_anything(tmp_path):
    with pytest.raises(ValueError, match="must divide the firmware's 1000 Hz"):
        Sitl(SitlConfig(timing="lockstep", log_dir=tmp_path / "logs", log_rate_hz=300))
    assert not (tmp_path / "logs").exists()
