"""The onboard log in each profile's format, read back with the libraries its users read it with.

A lockstep vehicle and a log dir in tmp_path: on the ground, armed, a hover at 1 m, disarmed. The
px4 profile's ULog is read with pyulog (what Flight Review and PlotJuggler use), its figures checked
against what the vehicle's own bus held at the time; the ardupilot profile's DataFlash log with
pymavlink's DFReader and `mavlogdump.py` (what MAVExplorer and MAVProxy use).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyulog")
from pyulog import ULog  # noqa: E402
from pymavlink import DFReader  # noqa: E402

from firmware_sim.emulator_params import ALL_PARAMS  # noqa: E402
from gcs_scripts.log_plots import load_log, plot_log  # noqa: E402

from firmware_sim.logs.px4_log import PX4_NAV_STATES, TOPIC_NAMES  # noqa: E402
from firmware_sim.runtime.log_store import LogStore  # noqa: E402
from firmware_sim.runtime.scheduler import Task  # noqa: E402
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig  # noqa: E402
from slidequad_fc.messages import TrajectorySetpoint  # noqa: E402

GROUND_S, FLIGHT_S = 2.0, 6.0
HOVER_NED_M = (0.0, 0.0, -1.0)


def fly(sitl: Sitl, flights: int = 1, ground_s: float = GROUND_S, flight_s: float = FLIGHT_S) -> None:
    """`flights` times: on the ground, armed and hovering at 1 m, disarmed (forced, in the air); the
    later armings are forced too (the drop from 1 m upsets the health checks for a while)."""
    for n in range(flights):
        sitl.run_for(ground_s)
        sitl.firmware.setpoint_source = lambda now_us, state: TrajectorySetpoint(now_us, HOVER_NED_M)
        assert sitl.firmware.arm(sitl.now_us(), force=n > 0).accepted
        sitl.run_for(flight_s)
        sitl.firmware.disarm(sitl.now_us(), force=True)
        sitl.run_for(0.2)


@pytest.fixture(scope="module")
def px4_flight(tmp_path_factory):
    log_dir = tmp_path_factory.mktemp("logs")
    truth = []
    with Sitl(SitlConfig(timing="lockstep", seed=3, log_dir=log_dir)) as sitl:
        sitl.add_task(Task("probe", lambda now: truth.append((now, sitl.firmware.bus.latest("vehicle_state"),
                                                               sitl.firmware.armed)), 50, 500, 99))
        sitl.run_for(GROUND_S)
        sitl.store.set("MPC_XY_VEL_MAX", 4.5)  # a parameter changed before the flight...
        sitl.firmware.setpoint_source = lambda now_us, state: TrajectorySetpoint(now_us, HOVER_NED_M)
        assert sitl.firmware.arm(sitl.now_us()).accepted
        armed_us = sitl.now_us()
        sitl.run_for(FLIGHT_S / 2)
        sitl.store.set("MPC_XY_VEL_MAX", 5.5)  # ...and one in flight
        sitl.run_for(FLIGHT_S / 2)
        sitl.firmware.disarm(sitl.now_us(), force=True)
        disarmed_us = sitl.now_us()
        sitl.run_for(1.0)
        run_dir, boot_unix_us = sitl.log_run_dir, sitl.boot_unix_us
    logs = sorted(run_dir.glob("*.ulg"))
    yield {"logs": logs, "ulog": ULog(str(logs[0])), "armed_us": armed_us, "disarmed_us": disarmed_us,
           "truth": truth, "boot_unix_us": boot_unix_us, "log_dir": log_dir}


def test_one_ulog_per_arming_named_by_its_utc_start_beside_the_tlog(px4_flight):
    (path,) = px4_flight["logs"]
    start_s = (px4_flight["boot_unix_us"] + px4_flight["armed_us"]) / 1e6
    # PX4's HH_MM_SS of the log's start, UTC (within the logger's 20 ms period of the arming)
    names = {f"{h:02d}_{m:02d}_{s:02d}.ulg" for t in (start_s, start_s + 0.02)
             for h, m, s in [(int(t // 3600 % 24), int(t // 60 % 60), int(t % 60))]}
    assert path.name in names
    assert (path.parent / "truth.csv").exists()
    ulog = px4_flight["ulog"]
    # from the arming to the disarming (SDLOG_MODE 0, the default), on the boot's clock
    assert abs(ulog.start_timestamp - px4_flight["armed_us"]) <= 20_000
    assert abs(ulog.last_timestamp - px4_flight["disarmed_us"]) <= 20_000


def test_pyulog_reads_every_topic_at_its_rate(px4_flight):
    ulog = px4_flight["ulog"]
    topics = {d.name: d for d in ulog.data_list}
    assert set(topics) == set(TOPIC_NAMES)
    duration_s = FLIGHT_S
    for name, dataset in topics.items():
        stamps = dataset.data["timestamp"]
        assert np.all(np.diff(stamps.astype(np.int64)) > 0), name
        rate_hz = len(stamps) / duration_s
        expected = {"vehicle_status": 5, "battery_status": 10, "sensor_gps": 10}.get(name, 50)
        assert rate_hz == pytest.approx(expected, rel=0.1), name
    assert ulog.msg_info_dict["sys_name"] == "PX4"


def test_the_logged_state_is_the_vehicles(px4_flight):
    ulog = px4_flight["ulog"]
    position = ulog.get_dataset("vehicle_local_position").data
    truth = {now: state for now, state, _ in px4_flight["truth"]}
    # the estimate the bus held at each logged tick, to float precision
    matched = [(i, truth[t]) for i, t in enumerate(position["timestamp"]) if int(t) in truth]
    assert len(matched) > 0.9 * len(position["timestamp"])
    for i, state in matched:
        assert position["z"][i] == pytest.approx(state.position_ned_m[2], abs=1e-5)
        assert position["vx"][i] == pytest.approx(state.velocity_ned_mps[0], abs=1e-5)
    assert position["z"][-1] == pytest.approx(-1.0, abs=0.15)  # the hover
    attitude = ulog.get_dataset("vehicle_attitude").data
    norms = np.sqrt(sum(attitude[f"q[{k}]"] ** 2 for k in range(4)))
    assert np.allclose(norms, 1.0, atol=1e-5)
    glob = ulog.get_dataset("vehicle_global_position").data
    assert glob["lat"][-1] == pytest.approx(47.397742, abs=1e-4) and glob["alt"][-1] == pytest.approx(489.0, abs=0.2)
    status = ulog.get_dataset("vehicle_status").data
    # armed throughout; the last record is the disarming's, written as the log closes
    assert set(status["arming_state"][:-1]) == {2} and status["arming_state"][-1] == 1
    assert set(status["nav_state"]) <= set(PX4_NAV_STATES.values())
    battery = ulog.get_dataset("battery_status").data
    assert np.all(np.diff(battery["discharged_mah"]) >= 0) and battery["discharged_mah"][-1] > 0
    outputs = ulog.get_dataset("actuator_outputs").data
    motor = outputs["output[0]"][:-1]  # armed: a pulse between the output's minimum and maximum
    assert set(outputs["noutputs"]) == {6} and np.all((1000 < motor) & (motor < 2000))


def test_the_airframes_own_topics_hold_the_arms_and_mass_properties(px4_flight):
    ulog = px4_flight["ulog"]
    arms = ulog.get_dataset("slidequad_arm_state").data
    assert {"displacement_m[0]", "displacement_m[1]", "velocity_m_s[1]"} <= set(arms)
    command = ulog.get_dataset("slidequad_actuator_command").data
    # hovering: the commanded rotor speeds hold the weight, about the same on every rotor
    speeds = np.array([command[f"rotor_speed_radps[{k}]"][-2] for k in range(4)])
    assert np.all(speeds > 100) and np.ptp(speeds) < 0.2 * speeds.mean()
    mass = ulog.get_dataset("slidequad_mass_properties").data
    assert np.all(mass["mass_kg"] > 0) and np.all(mass["inertia_kg_m2[0]"] > 0)
    # the CoG moves with the arms by the arm mass fraction (MassProperties' own rule)
    assert np.allclose(mass["cog_m[0]"], mass["arm_mass_fraction[0]"] * np.interp(
        mass["timestamp"], arms["timestamp"], arms["displacement_m[0]"]), atol=2e-3)


def test_parameters_and_their_changes_and_the_operators_texts_are_in_the_log(px4_flight):
    ulog = px4_flight["ulog"]
    params = ulog.initial_parameters
    assert params["MPC_XY_VEL_MAX"] == pytest.approx(4.5)
    assert params["SDLOG_MODE"] == 0 and isinstance(params["SDLOG_MODE"], int)
    changes = [(name, value) for _, name, value in ulog.changed_parameters]
    assert ("MPC_XY_VEL_MAX", pytest.approx(5.5)) in changes
    texts = [(m.log_level_str(), m.message) for m in ulog.logged_messages]
    assert ("INFO", "Takeoff detected") in texts


@pytest.mark.parametrize("mode, flights, expected", [(-1, 2, 0), (0, 2, 2), (1, 2, 2), (2, 2, 1)])
def test_sdlog_mode_decides_when_a_log_runs(tmp_path, mode, flights, expected):
    with Sitl(SitlConfig(timing="lockstep", seed=1, log_dir=tmp_path, params={"SDLOG_MODE": mode})) as sitl:
        fly(sitl, flights, ground_s=1.0, flight_s=1.0)
        boot_end_us = sitl.now_us()
    logs = sorted(tmp_path.glob("*/*.ulg"))
    assert len(logs) == expected
    if mode in (1, 2):  # from boot: the first log starts at time 0
        first = ULog(str(logs[0]))
        assert first.start_timestamp <= 20_000
        if mode == 2:
            assert first.last_timestamp >= boot_end_us - 20_000
        else:  # until the first disarming; the second flight has a log of its own
            assert first.last_timestamp <= 2_000_000 + 40_000
    assert [e.id for e in LogStore(tmp_path, "ulog").entries()] == list(range(expected))


# ------------------------------------------------------------------------------ DataFlash (ardupilot)
@pytest.fixture(scope="module")
def ardupilot_flight(tmp_path_factory):
    log_dir = tmp_path_factory.mktemp("aplogs")
    config = SitlConfig(timing="lockstep", seed=3, log_dir=log_dir,
                        link=LinkConfig(profile="ardupilot", default_links=False))
    with Sitl(config) as sitl:
        fly(sitl, flights=2, ground_s=1.0, flight_s=3.0)
        run_dir, boot_unix_us = sitl.log_run_dir, sitl.boot_unix_us
    yield {"run_dir": run_dir, "boot_unix_us": boot_unix_us, "log_dir": log_dir}


def read_dataflash(path) -> tuple[dict, DFReader.DFReader_binary]:
    reader = DFReader.DFReader_binary(str(path))
    messages: dict[str, list] = {}
    while (m := reader.recv_msg()) is not None:
        messages.setdefault(m.get_type(), []).append(m)
    return messages, reader


def test_ardupilot_numbers_a_log_per_arming_and_keeps_lastlog(ardupilot_flight):
    run_dir, log_dir = ardupilot_flight["run_dir"], ardupilot_flight["log_dir"]
    assert sorted(p.name for p in run_dir.glob("*.BIN")) == ["00000001.BIN", "00000002.BIN"]
    assert (log_dir / "LASTLOG.TXT").read_text().strip() == "2"
    # the next run numbers on from there
    with Sitl(SitlConfig(timing="lockstep", seed=3, log_dir=log_dir,
                         link=LinkConfig(profile="ardupilot", default_links=False))) as sitl:
        fly(sitl, flights=1, ground_s=0.5, flight_s=0.5)
        assert [p.name for p in sitl.log_run_dir.glob("*.BIN")] == ["00000003.BIN"]
    assert [e.id for e in LogStore(log_dir, "dataflash").entries()] == [1, 2, 3]


def test_dfreader_reads_every_message_with_arducopters_names(ardupilot_flight):
    messages, reader = read_dataflash(ardupilot_flight["run_dir"] / "00000001.BIN")
    assert set(messages) == {"FMT", "PARM", "MSG", "MODE", "ATT", "POS", "XKF1", "EV", "GPS", "IMU", "RCOU", "BAT",
                             "SQA", "SQR", "SQM"}
    assert [m.Id for m in messages["EV"]] == [10, 11]  # armed at the start, disarmed at the end
    assert messages["MSG"][0].Message.startswith("ArduCopter") and reader.flightmode == "GUIDED"
    assert reader.params["LOG_DISARMED"] == 0 and len(reader.params) == len(ALL_PARAMS)
    # DFReader dates the log from GPS week and milliseconds: the vehicle's boot clock exactly
    gps = messages["GPS"][0]
    assert gps._timestamp == pytest.approx(ardupilot_flight["boot_unix_us"] / 1e6 + gps.TimeUS / 1e6, abs=1e-3)
    att = messages["ATT"]
    assert len(att) == pytest.approx(3.0 * 50, rel=0.05) and len(messages["POS"]) == pytest.approx(3.0 * 10, rel=0.1)
    assert messages["POS"][-1].RelOriginAlt == pytest.approx(1.0, abs=0.15)
    assert messages["XKF1"][-2].PD == pytest.approx(-1.0, abs=0.15)
    assert messages["XKF1"][-2].Roll == pytest.approx(att[-2].Roll, abs=0.01)
    assert abs(att[-1].Roll) < 5 and 0 <= att[-1].Yaw < 360
    assert all(1000 <= m.C1 <= 2000 for m in messages["RCOU"][:-1]) and messages["RCOU"][0].C7 == 0
    assert messages["BAT"][-1].CurrTot > 0 and messages["BAT"][-1].Volt > 10
    sqm = messages["SQM"][-1]
    assert sqm.Mass > 0 and sqm.Jxx > 0 and 0 < sqm.FrX < 1


def test_mavlogdump_opens_the_dataflash_log(ardupilot_flight):
    path = ardupilot_flight["run_dir"] / "00000001.BIN"
    script = Path(sys.executable).with_name("mavlogdump.py")
    command = [str(script)] if script.exists() else [sys.executable, "-m", "pymavlink.tools.mavlogdump"]
    out = subprocess.run([*command, "--types", "MODE,MSG,SQA", str(path)], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    lines = out.splitlines()
    assert any("MSG {TimeUS" in line and "Takeoff detected" in line for line in lines)
    assert any("MODE {TimeUS" in line and "ModeNum : 4" in line for line in lines)
    assert sum("SQA {TimeUS" in line for line in lines) == pytest.approx(150, rel=0.05)


@pytest.mark.parametrize("log_disarmed, expected", [(0, 2), (1, 1)])
def test_log_disarmed_logs_from_boot_in_one_log(tmp_path, log_disarmed, expected):
    config = SitlConfig(timing="lockstep", seed=1, log_dir=tmp_path, params={"LOG_DISARMED": log_disarmed},
                        link=LinkConfig(profile="ardupilot", default_links=False))
    with Sitl(config) as sitl:
        fly(sitl, flights=2, ground_s=0.5, flight_s=0.5)
    logs = sorted(tmp_path.glob("*/*.BIN"))
    assert len(logs) == expected
    first, _ = read_dataflash(logs[0])
    start_us = first["MSG"][0].TimeUS
    assert (start_us <= 20_000) == bool(log_disarmed)


# ------------------------------------------------------------------------------ the ground station reads them
@pytest.mark.slow
def test_the_ground_stations_plot_reads_both_onboard_logs(px4_flight, ardupilot_flight, tmp_path):
    pytest.importorskip("matplotlib")
    for path in (px4_flight["logs"][0], ardupilot_flight["run_dir"] / "00000001.BIN"):
        data = load_log(path)
        # the hover, from the estimate in the log: up 1 m at the end, level, both arms' signals there
        assert -data["est_down_m"][-2] == pytest.approx(1.0, abs=0.15), path
        assert abs(np.degrees(data["est_roll_rad"][-2])) < 5 and np.all(data["rotor1_radps"][5:-2] > 100)
        assert data["armed"].max() == 1 and data["armed"][-1] == 0
        assert len(data["arm_x_m"]) == len(data["actuator_time_s"]) == len(data["arm_x_cmd_m"])
        written = plot_log(path, tmp_path / path.suffix.strip("."))
        assert sorted(p.name for p in written) == sorted(["position.png", "attitude.png", "rotors.png", "arms.png"])
    ulog = load_log(px4_flight["logs"][0])
    assert ulog["sp_down_m"][-2] == pytest.approx(-1.0)  # the hover setpoint (the DataFlash log has none)


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_logging_leaves_the_flight_exactly_as_it_is(tmp_path, profile):
    """Off the control path: the same seeded flight, with and without the onboard log, ends in the
    same state to the last bit."""
    finals = []
    for log_dir in (None, tmp_path):
        config = SitlConfig(timing="lockstep", seed=5, log_dir=log_dir,
                            link=LinkConfig(profile=profile, default_links=False))
        with Sitl(config) as sitl:
            fly(sitl, flights=1, ground_s=1.0, flight_s=2.0)
            finals.append((sitl.firmware.bus.latest("vehicle_state"), sitl.plant.vehicle_state()))
    assert len([p for p in tmp_path.glob("*/*") if p.suffix in (".ulg", ".BIN")]) == 1
    assert finals[0] == finals[1]
