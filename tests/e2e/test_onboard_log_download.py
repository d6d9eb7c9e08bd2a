"""The flight's onboard ULog downloaded from `slidequad-sitl` by the real clients: MAVSDK's LogFiles
plugin (and its FTP plugin under @MAV_LOG), MAVProxy's `log list` / `log download`, and
`slidequad-gcs logs`; each copy is the vehicle's file byte for byte, and pyulog reads every topic.
And an ardupilot-profile vehicle's DataFlash log by MAVProxy, which `mavlogdump.py` then opens.

One short flight shared by the px4 tests: a vehicle on a loopback port with its log dir in tmp,
armed, taking off to 2.5 m, disarmed; its one ULog is then downloaded by each client in turn (the
erase comes last). The ardupilot vehicle is armed on the ground for a moment.
"""

from __future__ import annotations

import asyncio
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

pytest.importorskip("pyulog")
from pyulog import ULog  # noqa: E402

from conftest import E2E_SPEEDUP, free_port  # noqa: E402
from gcs_cli import gcs  # noqa: E402
from mavproxy_driver import MavproxyDriver  # noqa: E402

mavlink = mavutil.mavlink
CALL_BOUND_S = 60.0
TOPICS = {"vehicle_local_position", "vehicle_global_position", "vehicle_attitude", "vehicle_attitude_setpoint",
          "vehicle_local_position_setpoint", "vehicle_angular_velocity", "actuator_outputs", "vehicle_status",
          "battery_status", "sensor_combined", "sensor_gps", "slidequad_arm_state", "slidequad_actuator_command",
          "slidequad_mass_properties"}


def _command(conn, command: int, *params: float, timeout_s: float = 10.0):
    p = list(params) + [0.0] * (7 - len(params))
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.mav.command_long_send(1, 1, command, 0, *p)
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0)
        if ack is not None and ack.command == command:
            return ack.result
    raise AssertionError(f"no COMMAND_ACK for {command}")


def _fly(start, log_dir, profile: str, takeoff_alt_m: float | None) -> dict:
    """A vehicle of `profile` armed (taking off to `takeoff_alt_m` if given) and disarmed; its log."""
    port = free_port()
    sitl = start(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}",
                  "--log-dir", str(log_dir), "--profile", profile, "--wipe"])
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=254, source_component=190)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # armable once the estimate has converged
            conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            if _command(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED:
                break
            time.sleep(0.5)
        if takeoff_alt_m is not None:
            assert _command(conn, mavlink.MAV_CMD_NAV_TAKEOFF, *[float("nan")] * 6, takeoff_alt_m) == \
                mavlink.MAV_RESULT_ACCEPTED
        time.sleep(6.0 / float(E2E_SPEEDUP))
        assert _command(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == mavlink.MAV_RESULT_ACCEPTED
        time.sleep(0.5)
    except AssertionError as exc:
        raise AssertionError(f"{exc}\n--- slidequad-sitl ---\n{sitl.stop()}") from None
    finally:
        conn.close()
    (path,) = [p for p in log_dir.glob("*/*") if p.suffix in (".ulg", ".BIN")]
    return {"port": port, "path": path, "sitl": sitl}


@pytest.fixture(scope="module")
def flown(module_sitl_process, tmp_path_factory):
    """The px4 vehicle after its flight, and the ULog it wrote."""
    return _fly(module_sitl_process, tmp_path_factory.mktemp("logs"), "px4", 488.0 + 2.5)


def read_every_topic(path) -> set[str]:
    ulog = ULog(str(path))
    assert all(len(d.data["timestamp"]) > 0 for d in ulog.data_list)
    return {d.name for d in ulog.data_list}


async def _mavsdk_session(url: str, out_dir) -> dict:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.ftp import FtpAsync
    from mavsdk.plugins.ftp import FilesystemEntry
    from mavsdk.asyncio.plugins.log_files import LogFilesAsync
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    plugins = []
    try:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=30.0)
        assert system is not None, f"MAVSDK discovered no autopilot on {url}"
        log_files, ftp = LogFilesAsync(system), FtpAsync(system)
        plugins += [log_files, ftp]
        entries = await asyncio.wait_for(log_files.get_entries(), CALL_BOUND_S)
        target = out_dir / "mavsdk.ulg"

        async def drain(generator):
            return [result async for result, _ in generator][-1]
        started = time.monotonic()
        await asyncio.wait_for(drain(log_files.download_log_file(entries[0], str(target))), CALL_BOUND_S)
        seconds = time.monotonic() - started
        top = await asyncio.wait_for(ftp.list_directory("@MAV_LOG"), CALL_BOUND_S)
        dirs = [e.name for e in top.entries if e.entry_type == FilesystemEntry.EntryType.DIRECTORY]
        inner = await asyncio.wait_for(ftp.list_directory(f"@MAV_LOG/{dirs[0]}"), CALL_BOUND_S)
        files = [(e.name, e.size_bytes) for e in inner.entries if e.entry_type == FilesystemEntry.EntryType.FILE]
        ftp_dir = out_dir / "ftp"
        ftp_dir.mkdir()
        await asyncio.wait_for(drain(ftp.download(f"@MAV_LOG/{dirs[0]}/{files[0][0]}", str(ftp_dir), True)),
                               CALL_BOUND_S)
        return {"entries": entries, "target": target, "seconds": seconds, "dirs": dirs, "files": files,
                "ftp": ftp_dir / files[0][0]}
    finally:
        for plugin in plugins:
            plugin.destroy()
        mavsdk.destroy()


@pytest.mark.timeout(240)
def test_mavsdk_downloads_the_flights_ulog_and_pyulog_reads_every_topic(flown, tmp_path):
    pytest.importorskip("mavsdk.asyncio", reason="needs the MAVSDK client library: pip install 'mavsdk>=4'")
    path = flown["path"]
    try:
        seen = asyncio.run(_mavsdk_session(f"udpout://127.0.0.1:{flown['port']}", tmp_path))
    except (AssertionError, asyncio.TimeoutError, Exception) as error:
        raise AssertionError(f"{error!r}\n--- slidequad-sitl output:\n{flown['sitl'].output}") from None
    (entry,) = seen["entries"]
    assert entry.id == 0 and entry.size_bytes == path.stat().st_size
    assert seen["target"].read_bytes() == path.read_bytes()
    assert read_every_topic(seen["target"]) == TOPICS
    # the same log by FTP, as QGC's FTP log page lists and fetches it
    assert seen["dirs"] == [path.parent.name]
    assert seen["files"] == [(path.name, path.stat().st_size)]
    assert seen["ftp"].read_bytes() == path.read_bytes()


@pytest.mark.timeout(180)
def test_mavproxy_lists_and_downloads_the_ulog(flown, tmp_path):
    path = flown["path"]
    mp = MavproxyDriver(f"udpout:127.0.0.1:{flown['port']}", tmp_path, ["--streamrate=1"])
    try:
        mp.expect(r"online system 1", 60.0, since=0)
        listed = mp.command("log list", r"Log (\d+)\s+numLogs (\d+) lastLog (\d+) size (\d+)", 20.0)
        assert listed.groups() == ("0", "1", "0", str(path.stat().st_size))
        done = mp.command("log download 0 mavproxy.ulg", r"Finished downloading mavproxy\.ulg \((\d+) bytes", 60.0)
        assert int(done.group(1)) == path.stat().st_size
    finally:
        mp.close()
    assert (tmp_path / "mavproxy.ulg").read_bytes() == path.read_bytes()


@pytest.mark.timeout(180)
def test_slidequad_gcs_lists_downloads_and_erases_the_logs(flown, tmp_path):
    url = ["--connect", f"udpout:127.0.0.1:{flown['port']}"]
    path = flown["path"]
    listed = gcs(*url, "logs", "list")
    assert listed.returncode == 0, listed.stderr
    assert re.search(rf"^\s+0\s+{path.stat().st_size} B", listed.stdout, re.M) and "1 logs" in listed.stdout
    missing = gcs(*url, "logs", "download", "7", "--out", str(tmp_path))
    assert missing.returncode == 1 and "no log 7" in missing.stderr
    fetched = gcs(*url, "logs", "download", "0", "--out", str(tmp_path))
    assert fetched.returncode == 0, fetched.stderr
    assert (tmp_path / "log_0.ulg").read_bytes() == path.read_bytes()
    plotted = gcs("plot", str(tmp_path / "log_0.ulg"), "--out", str(tmp_path / "figures"))
    assert plotted.returncode == 0 and (tmp_path / "figures" / "position.png").exists(), plotted.stderr
    erased = gcs(*url, "logs", "erase")
    assert erased.returncode == 0 and "erased 1 logs; 0 left" in erased.stdout, erased.stdout + erased.stderr
    assert not path.exists() and (path.parent / "truth.csv").exists()


@pytest.mark.timeout(180)
def test_mavproxy_downloads_an_ardupilot_vehicles_dataflash_log_which_mavlogdump_opens(sitl_process, tmp_path):
    flown = _fly(sitl_process, tmp_path / "logs", "ardupilot", None)
    path = flown["path"]
    assert path.name == "00000001.BIN"
    mp = MavproxyDriver(f"udpout:127.0.0.1:{flown['port']}", tmp_path, ["--streamrate=1"])
    try:
        mp.expect(r"online system 1", 60.0, since=0)
        listed = mp.command("log list", r"Log (\d+)\s+numLogs (\d+) lastLog (\d+) size (\d+)", 20.0)
        assert listed.groups() == ("1", "1", "1", str(path.stat().st_size))
        mp.command("log download 1 copy.bin", r"Finished downloading copy\.bin", 60.0)
    finally:
        mp.close()
    copy = tmp_path / "copy.bin"
    assert copy.read_bytes() == path.read_bytes()
    script = Path(sys.executable).with_name("mavlogdump.py")
    command = [str(script)] if script.exists() else [sys.executable, "-m", "pymavlink.tools.mavlogdump"]
    dump = subprocess.run([*command, "--types", "MSG,MODE", str(copy)], capture_output=True, text=True, timeout=60,
                          check=True).stdout
    assert "ArduCopter (slidequad" in dump and "MODE {TimeUS" in dump
