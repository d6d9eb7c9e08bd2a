"""Two pymavlink ground stations on two links of one `slidequad-sitl` process, at once.

A has QGC's ids (255/190), B MAVSDK's (245/190); each talks to a `--listen` port of its own, as a
GCS and an API client each have a MAVLink instance of their own on PX4. The clients are the
repo's (gcs_scripts.mission_client, gcs_scripts.param_client).
"""

from __future__ import annotations

import struct

import pytest
from conftest import E2E_SPEEDUP, free_port

from gcs_scripts import mission_client as mc
from gcs_scripts import param_client
from gcs_scripts.mission_client import GcsError, mavlink

HOME_LAT, HOME_LON = 47.397742, 8.545594  # the emulator's default home


def f32(value: float) -> bytes:
    return struct.pack("<f", value)


def item_fields(msg):
    """What a stored item must keep bit for bit (floats as float32)."""
    return (msg.seq, msg.frame, msg.command, msg.autocontinue,
            *map(f32, (msg.param1, msg.param2, msg.param3, msg.param4)), msg.x, msg.y, f32(msg.z))


@pytest.fixture
def two_gcs(sitl_process):
    """A PX4-profile vehicle and two connected ground stations (A, B), each on its own UDP link."""
    port_a, port_b = free_port(), free_port()
    sitl_process(["--speedup", E2E_SPEEDUP, "--no-default-links", "--listen", f"127.0.0.1:{port_a}",
                  "--listen", f"127.0.0.1:{port_b}"])
    a = mc.connect(f"udpout:127.0.0.1:{port_a}", source_system=255, source_component=190)
    b = mc.connect(f"udpout:127.0.0.1:{port_b}", source_system=245, source_component=190)
    yield a, b
    a.close()
    b.close()


def test_two_gcs_uploading_at_once_the_second_is_refused_and_both_see_the_same_mission_and_parameters(two_gcs):
    a, b = two_gcs
    plan_a = mc.relative_waypoints(HOME_LAT, HOME_LON, [(0.0, 0.0, 5.0), (10.0, 0.0, 10.0), (10.0, 10.0, 10.0)])
    plan_b = mc.relative_waypoints(HOME_LAT, HOME_LON, [(5.0, 5.0, 8.0)])
    # GIVEN A has opened an upload and been asked for item 0
    a.mav.mission_count_send(a.target_system, a.target_component, len(plan_a), mavlink.MAV_MISSION_TYPE_MISSION)
    mc.recv(a, "MISSION_REQUEST_INT", 5.0, lambda m: m.target_system == a.source_system and m.seq == 0)
    # WHEN B uploads its plan THEN the vehicle refuses it with PX4's code for a second partner
    with pytest.raises(GcsError, match="refused: MAV_MISSION_ERROR"):
        mc.upload_mission(b, plan_b)
    # AND A's upload (restarted by its client's own MISSION_COUNT) completes
    mc.upload_mission(a, plan_a)
    # AND B downloads exactly the plan A sent
    sent = [mc.item_message(a, seq, item) for seq, item in enumerate(plan_a)]
    assert [item_fields(m) for m in mc.download_mission(b)] == [item_fields(m) for m in sent]
    # WHEN A sets a gain THEN B is told without asking; WHEN B sets it again THEN A is told
    assert param_client.set(a, "MPC_XY_P", 2.5) == 2.5
    mc.recv(b, "PARAM_VALUE", 5.0, lambda m: param_client.param_name(m.param_id) == "MPC_XY_P"
            and m.param_value == 2.5)
    assert param_client.set(b, "MPC_XY_P", 3.0) == 3.0
    mc.recv(a, "PARAM_VALUE", 5.0, lambda m: param_client.param_name(m.param_id) == "MPC_XY_P"
            and m.param_value == 3.0)
    # THEN both fetch the same whole table, holding the last write
    table_a, table_b = param_client.fetch_all(a, timeout_s=15), param_client.fetch_all(b, timeout_s=15)
    assert {n: f32(p.value) for n, p in table_a.items()} == {n: f32(p.value) for n, p in table_b.items()}
    assert table_a["MPC_XY_P"].value == 3.0
