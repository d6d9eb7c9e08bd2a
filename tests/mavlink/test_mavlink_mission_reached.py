"""MISSION_ITEM_REACHED on the wire for every item the mission completes, DO items included (PX4),
none for DO_JUMP: a plan uploaded through the mission protocol and flown by the lockstep vehicle."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from slidequad_fc.geodesy import LocalProjection
from tests.mavlink.dialect_client import connect
from tests.mavlink.lockstep_gcs import of_type


REL_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
NAN = math.nan


@pytest.mark.slow
def test_every_item_flown_is_reported_reached_with_its_seq_do_change_speed_too_but_not_do_jump(lockstep_vehicle):
    client = connect(lockstep_vehicle, mavlink)
    projection = LocalProjection(client.sitl.firmware.origin)

    def global_item(seq, command, north_m=0.0, up_m=2.0, params=(0.0, 0.0, 0.0, NAN)):
        point = projection.to_geodetic(north_m, 0.0, 0.0)
        return mavlink.MAVLink_mission_item_int_message(
            1, 1, seq, REL_INT, command, int(seq == 0), 1, *params, round(point.lat_deg * 1e7),
            round(point.lon_deg * 1e7), up_m, mavlink.MAV_MISSION_TYPE_MISSION)

    def do_item(seq, command, *params):
        return mavlink.MAVLink_mission_item_int_message(
            1, 1, seq, mavlink.MAV_FRAME_MISSION, command, 0, 1, *params, 0, 0, 0.0, mavlink.MAV_MISSION_TYPE_MISSION)

    plan = [global_item(0, mavlink.MAV_CMD_NAV_TAKEOFF),
            do_item(1, mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.SPEED_TYPE_GROUNDSPEED, 2.0, -1.0, 0.0),
            global_item(2, mavlink.MAV_CMD_NAV_WAYPOINT, north_m=3.0),
            do_item(3, mavlink.MAV_CMD_DO_JUMP, 2.0, 0.0, 0.0, 0.0),  # jumps no more times: passed on
            global_item(4, mavlink.MAV_CMD_NAV_WAYPOINT, north_m=0.0)]
    # GIVEN the plan uploaded through the mission protocol
    client.send(mavlink.MAVLink_mission_count_message(1, 1, len(plan), mavlink.MAV_MISSION_TYPE_MISSION))
    for _ in range(len(plan) + 1):
        replies = client.run(0.02)
        answer = [m for m in replies if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK")][-1]
        if answer.get_type() == "MISSION_ACK":
            break
        client.send(plan[answer.seq])
    assert answer.get_type() == "MISSION_ACK" and answer.type == mavlink.MAV_MISSION_ACCEPTED
    # WHEN the estimate has converged and the vehicle is put in MISSION and armed
    client.run(8.0)
    client.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4)
    replies = client.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, seconds=40.0)
    # THEN every item but the jump is reported reached, in order, each once, with its own seq
    assert [m.seq for m in of_type(replies, "MISSION_ITEM_REACHED")] == [0, 1, 2, 4]
    assert of_type(replies, "MISSION_CURRENT")[-1].mission_state == mavlink.MISSION_STATE_COMPLETE
