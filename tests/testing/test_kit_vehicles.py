"""The test kit with real vehicles: ready means heard, homed and armable; its clients' URLs reach the
vehicle; logs are where it says; bad input (a port in use, a vehicle that never gets ready) gets an
error naming the cause; and no vehicle process outlives its test, nor a test process killed mid-run."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil

from slidequad_testing import PortInUseError, Vehicle, VehicleNotReady, VehicleOptions, start_swarm
from tests.testing.kit_leftovers import processes_mentioning


SPEEDUP = 4.0


def _until_gone(text: str, what: str) -> None:
    for _ in range(300):  # bounded: 30 s of 0.1 s polls
        if not processes_mentioning(text):
            return
        time.sleep(0.1)
    raise AssertionError(f"{what}: still running:\n" + "\n".join(processes_mentioning(text)))


def test_a_ready_vehicle_answers_on_its_url_and_leaves_its_logs_where_it_says(tmp_path):
    with Vehicle(VehicleOptions(speedup=SPEEDUP, state_dir=tmp_path / "v")) as vehicle:
        master = mavutil.mavlink_connection(vehicle.pymavlink_url, source_system=255)
        try:
            beat = master.recv_match(type="HEARTBEAT", blocking=True, timeout=30)
            status = master.recv_match(type="SYS_STATUS", blocking=True, timeout=30)
        finally:
            master.close()
        assert beat.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4 and beat.get_srcSystem() == 1
        assert status.onboard_control_sensors_health & mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK  # what ready waited for
        assert vehicle.system_ids == [1] and vehicle.time_boot_ms() > 0
    logs = vehicle.logs
    assert logs.run_dir.parent == tmp_path / "v" / "logs" and logs.state_dir == tmp_path / "v"
    assert logs.tlog.stat().st_size > 0
    rows = logs.truth_csv.read_text().splitlines()
    assert len(rows) > 2  # a header and the rows of the run
    assert "real-time factor" in vehicle.output and not vehicle.running
    assert processes_mentioning(str(tmp_path)) == []


def test_a_vehicle_whose_gps_never_fixes_is_not_ready_and_the_error_says_home_never_came(tmp_path):
    vehicle = Vehicle(VehicleOptions(speedup=SPEEDUP, params={"SIM_GPS_FAIL": 1}, state_dir=tmp_path / "v"),
                      ready_timeout_s=8.0)
    with pytest.raises(VehicleNotReady) as raised:
        vehicle.start()
    assert raised.value.missing == {1: ["home", "armable"]}  # heard, but never homed nor armable
    message = str(raised.value)
    assert "not within 8 s" in message and "no HOME_POSITION (home is set at the first good GPS fix)" in message
    assert "slidequad-sitl: vehicle on the ground" in message  # its output's tail
    assert not vehicle.running and processes_mentioning(str(tmp_path)) == []  # stopped on the way out


def test_a_port_the_vehicle_must_bind_taken_by_another_socket_is_named(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("0.0.0.0", 0))
        port = taken.getsockname()[1]
        vehicle = Vehicle(VehicleOptions(extra_args=("--listen", f"127.0.0.1:{port}"), state_dir=tmp_path / "v"))
        with pytest.raises(PortInUseError, match=f"UDP port 127.0.0.1:{port} \\(--listen {port} of vehicle 1\\)"):
            vehicle.start()
    assert not vehicle.running and processes_mentioning(str(tmp_path)) == []


def test_a_swarm_stops_with_every_vehicle_of_it(tmp_path):
    swarm = start_swarm(2, speedup=SPEEDUP, until="heartbeat", state_dir=tmp_path / "swarm")
    children = swarm.process.swarm_children()
    assert swarm.system_ids == [1, 2] and len(children) == 2
    assert len(processes_mentioning(str(tmp_path))) == 3  # the supervisor and its two vehicles
    swarm.stop()
    assert processes_mentioning(str(tmp_path)) == []
    assert [m.logs.run_dir.parent for m in swarm.members] == [tmp_path / "swarm" / f"instance-{i}" / "logs"
                                                              for i in (0, 1)]


def test_a_vehicle_ends_when_the_test_process_that_started_it_is_killed(tmp_path):
    script = ("import os, sys\n"
              "from slidequad_testing import Vehicle, VehicleOptions\n"
              f"vehicle = Vehicle(VehicleOptions(state_dir={str(tmp_path / 'v')!r}), until='heartbeat').start()\n"
              "print(vehicle.process.pid, flush=True)\n"
              "os.kill(os.getpid(), 9)\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=180,
                          env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path)))
    assert done.returncode == -9 and done.stdout.strip().isdigit(), done.stdout + done.stderr
    _until_gone(str(tmp_path), "the vehicle of a killed test process")


def test_a_stepped_vehicle_is_started_silent_and_heard_once_its_test_moves_its_time(tmp_path):
    with Vehicle(VehicleOptions(stepped=True, state_dir=tmp_path / "v")) as vehicle:  # ready = started
        assert vehicle.control_port is not None and vehicle.time_boot_ms() is None  # nothing said yet
        with vehicle.stepper() as clock:
            assert clock.run_for(3.0) == 3_000_000
            vehicle.wait_ready(until="heartbeat", timeout_s=30)
            assert 0 < vehicle.time_boot_ms() <= 3000  # the vehicle's clock: what the test ran, no more
            # AND time held while the test looks: a pause answers the link and moves nothing
            assert clock.pause() == 3_000_000 and clock.run_until("disarmed", timeout_s=1.0)
    assert processes_mentioning(str(tmp_path)) == []
