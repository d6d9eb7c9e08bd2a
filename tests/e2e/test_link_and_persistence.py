"""`slidequad-sitl` as a process: endpoint kinds, instances, profiles, and state across restarts."""

from __future__ import annotations

import math
import socket

import pytest
from conftest import E2E_SPEEDUP, free_port

from gcs_scripts import mission_client as mc
from gcs_scripts.plan_files import PlanItem

mavlink = mc.mavlink


def test_send_first_endpoint_reaches_a_listening_gcs_which_then_commands_it(sitl_process):
    # GIVEN a GCS listening (udpin) on a free port and a vehicle told to send there (--gcs)
    port = free_port()
    master = mc.mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    try:
        sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--gcs", f"127.0.0.1:{port}"])
        # THEN heartbeats arrive without the GCS saying anything first
        beat = mc.recv(master, "HEARTBEAT", 10.0)
        assert (beat.get_srcSystem(), beat.get_srcComponent()) == (1, 1)
        master.target_system, master.target_component = 1, 1
        # AND once the GCS answers, its requests are answered to it
        assert mc.command(master, mavlink.MAV_CMD_REQUEST_MESSAGE,
                          mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == mavlink.MAV_RESULT_ACCEPTED
    finally:
        master.close()


def test_tcp_server_and_instance_offsets_the_system_id(sitl_process):
    port = free_port(socket.SOCK_STREAM)
    sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--instance", "2", "--tcp", str(port)])
    master = mc.connect(f"tcp:127.0.0.1:{port}")
    try:
        assert master.target_system == 3
        assert mc.recv(master, "GLOBAL_POSITION_INT", 5.0).get_srcSystem() == 3
    finally:
        master.close()


def test_ardupilot_profile_shows_arducopter_modes_and_keeps_item_zero_as_home(sitl_process):
    port = free_port()
    sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}", "--profile", "ardupilot"])
    master = mc.connect(f"udpout:127.0.0.1:{port}")
    try:
        beat = mc.recv(master, "HEARTBEAT", 5.0, lambda m: m.get_srcComponent() == 1)
        assert beat.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA and beat.custom_mode == 4  # GUIDED (hold)
        home = PlanItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, (0.0, 0.0, 0.0, 0.0),
                        47.397742, 8.545594, 488.0)
        items = [home] + mc.relative_waypoints(47.397742, 8.545594, [(1.0, 1.0, 1.0)])
        mc.upload_mission(master, items)
        assert [m.seq for m in mc.download_mission(master)] == [0, 1]
        # MISSION_CURRENT counts the flyable items only: home is not one
        current = mc.recv(master, "MISSION_CURRENT", 5.0)
        assert current.seq == 1 and current.total == 1
        # ArduCopter's ACRO (1) is not built in: answered as ArduCopter answers a mode its build
        # lacks (FAILED, "No such mode 1")
        result = mc.command(master, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1)
        assert result == mavlink.MAV_RESULT_FAILED
    finally:
        master.close()


def _param(master, name: str) -> float:
    master.mav.param_request_read_send(master.target_system, master.target_component, name.encode(), -1)
    return mc.recv(master, "PARAM_VALUE", 5.0, lambda m: m.param_id == name).param_value


def test_missions_and_parameters_survive_a_restart_and_wipe_forgets_them(sitl_process, tmp_path):
    state = tmp_path / "eeprom"
    port = free_port()
    args = ["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}"]
    # GIVEN a vehicle given a mission (with a NaN param) and a changed parameter
    first = sitl_process(args, state_dir=state)
    master = mc.connect(f"udpout:127.0.0.1:{port}")
    planned = mc.relative_waypoints(47.397742, 8.545594, [(3.0, 0.0, 2.0), (3.0, 4.0, 2.5)], hold_s=1.5)
    try:
        mc.upload_mission(master, planned)
        master.mav.param_set_send(1, 1, b"MPC_XY_CRUISE", 3.5, mavlink.MAV_PARAM_TYPE_REAL32)
        mc.recv(master, "PARAM_VALUE", 5.0, lambda m: m.param_id == "MPC_XY_CRUISE" and m.param_value == 3.5)
    finally:
        master.close()
    first.stop()
    # WHEN it restarts from the same state directory
    sitl_process(args, state_dir=state)
    master = mc.connect(f"udpout:127.0.0.1:{port}")
    try:
        items = mc.download_mission(master)
        # THEN the mission and the parameter are as they were, NaN included
        assert [(m.x, m.y, m.z, m.param1) for m in items] == [
            (int(round(w.x * 1e7)), int(round(w.y * 1e7)), pytest.approx(w.z), w.params[0]) for w in planned]
        assert all(math.isnan(m.param4) for m in items)
        assert _param(master, "MPC_XY_CRUISE") == 3.5
    finally:
        master.close()


def test_wipe_starts_from_defaults(sitl_process, tmp_path):
    state = tmp_path / "eeprom"
    port = free_port()
    args = ["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port}"]
    first = sitl_process(args, state_dir=state)
    master = mc.connect(f"udpout:127.0.0.1:{port}")
    try:
        mc.upload_mission(master, mc.relative_waypoints(47.397742, 8.545594, [(3.0, 0.0, 2.0)]))
    finally:
        master.close()
    first.stop()
    sitl_process([*args, "--wipe"], state_dir=state)
    master = mc.connect(f"udpout:127.0.0.1:{port}")
    try:
        assert mc.download_mission(master) == []
    finally:
        master.close()
