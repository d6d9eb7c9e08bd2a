"""The vehicle's MAVLink side over real UDP loopback, with the emulator stepped in lockstep in-process.

A pymavlink client (MAVLink 2) talks to a `listen` endpoint on a free port; the test advances
simulated time between its requests, and the vehicle's housekeeping (wall) clock is a fake that
advances with it, so every exchange is deterministic.
"""

from __future__ import annotations

import math
import os
import socket

import pytest


os.environ.setdefault("MAVLINK20", "1")

from firmware_sim.mavlink.commands import MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME  # noqa: E402
from firmware_sim.mavlink.params import WIRE_TYPES, int32_as_float_bytes, int32_from_float_bytes  # noqa: E402
from tests.mavlink.lockstep_gcs import QGC_COMPID, QGC_SYSID, acks, connected_gcs, mavlink, of_type

@pytest.fixture
def gcs(monkeypatch):
    yield from connected_gcs(monkeypatch)


def test_heartbeat_identity_and_unprompted_telemetry(gcs):
    # WHEN a GCS has spoken once and waits 3 simulated seconds
    messages = gcs.run(3.0)
    # THEN the vehicle beats at 1 Hz as a PX4 quadrotor from compid 1, disarmed in AUTO.LOITER
    beats = of_type(messages, "HEARTBEAT")
    assert 2 <= len(beats) <= 4
    hb = beats[-1]
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR and hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == (3 << 24) | (4 << 16)
    # AND the GCS link streams the PX4 NORMAL set unprompted, at about its rates
    counts = {kind: len(of_type(messages, kind)) for kind in
              ("ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS", "VFR_HUD", "EXTENDED_SYS_STATE", "GPS_RAW_INT",
               "LOCAL_POSITION_NED", "GPS_GLOBAL_ORIGIN", "SYSTEM_TIME", "MISSION_CURRENT", "BATTERY_STATUS",
               "NAMED_VALUE_FLOAT", "ACTUATOR_OUTPUT_STATUS")}
    assert 40 <= counts["ATTITUDE"] <= 50 and 13 <= counts["GLOBAL_POSITION_INT"] <= 17
    assert all(n > 0 for n in counts.values()), counts
    position = of_type(messages, "GLOBAL_POSITION_INT")[-1]
    assert abs(position.lat / 1e7 - 47.397742) < 1e-4 and abs(position.lon / 1e7 - 8.545594) < 1e-4
    names = {m.name for m in of_type(messages, "NAMED_VALUE_FLOAT")}
    assert {"ARM_DX", "ARM_DY", "COG_X", "J_XX"} <= names


def test_qgc_connect_sequence_is_answered_completely(gcs):
    gcs.run(6.0)  # the EKF aligns and home is known only once armed; GPS origin exists from boot
    # AUTOPILOT_VERSION first, with the capabilities QGC and MAVSDK look for
    replies = gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert [a.result for a in acks(replies, mavlink.MAV_CMD_REQUEST_MESSAGE)] == [mavlink.MAV_RESULT_ACCEPTED]
    ack = acks(replies, mavlink.MAV_CMD_REQUEST_MESSAGE)[0]
    assert (ack.target_system, ack.target_component) == (QGC_SYSID, QGC_COMPID)
    version = of_type(replies, "AUTOPILOT_VERSION")[0]
    for bit in (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2, mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
                mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT, mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
                mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY, mavlink.MAV_PROTOCOL_CAPABILITY_FTP):
        assert version.capabilities & bit
    assert version.uid != 0
    # standard modes and component metadata are answered at once (their contents:
    # tests/mavlink/test_mavlink_standard_modes.py, test_mavlink_ftp_metadata.py)
    for msg_id in (435, 397):
        replies = gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, msg_id, 1)
        assert [a.result for a in acks(replies, mavlink.MAV_CMD_REQUEST_MESSAGE)] == [mavlink.MAV_RESULT_ACCEPTED]
    # the whole parameter set, indices 0..count-1, each with its declared type
    gcs.conn.mav.param_request_list_send(1, 0)
    values = of_type(gcs.run(1.0), "PARAM_VALUE")
    count = values[0].param_count
    assert sorted(v.param_index for v in values) == list(range(count))
    assert {v.param_id: v.param_type for v in values} == {d.name: WIRE_TYPES[d.kind] for d in gcs.sitl.store}
    # the mission (empty) and the home/origin on request
    gcs.conn.mav.mission_request_list_send(1, 0, mavlink.MAV_MISSION_TYPE_MISSION)
    assert of_type(gcs.run(0.2), "MISSION_COUNT")[0].count == 0
    replies = gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
    assert acks(replies, mavlink.MAV_CMD_REQUEST_MESSAGE)[0].result == mavlink.MAV_RESULT_ACCEPTED
    assert of_type(replies, "GPS_GLOBAL_ORIGIN")


def test_every_command_gets_exactly_one_ack_and_unknown_ones_are_unsupported(gcs):
    replies = gcs.command(mavlink.MAV_CMD_DO_FLIGHTTERMINATION, 1)
    assert [a.result for a in acks(replies, mavlink.MAV_CMD_DO_FLIGHTTERMINATION)] == [mavlink.MAV_RESULT_UNSUPPORTED]
    replies = gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 10_000)
    assert [a.result for a in acks(replies, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)] == [mavlink.MAV_RESULT_ACCEPTED]
    # a command addressed to another system is not ours: no ACK at all
    gcs.conn.mav.command_long_send(7, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert not acks(gcs.run(0.2), mavlink.MAV_CMD_COMPONENT_ARM_DISARM)


def test_set_message_interval_changes_the_rate_and_minus_one_stops_it(gcs):
    gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 20_000)
    assert 95 <= len(of_type(gcs.run(2.0), "ATTITUDE")) <= 105
    replies = gcs.command(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE)
    assert of_type(replies, "MESSAGE_INTERVAL")[0].interval_us == 20_000
    gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1)
    assert not of_type(gcs.run(1.0), "ATTITUDE")
    gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 0)  # back to default 15 Hz
    assert 13 <= len(of_type(gcs.run(1.0), "ATTITUDE")) <= 17
    # an id we cannot stream is UNSUPPORTED
    replies = gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_HIL_STATE, 10_000)
    assert acks(replies, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)[0].result == mavlink.MAV_RESULT_UNSUPPORTED


def test_arming_is_refused_with_a_reason_until_the_estimate_is_good_then_accepted(gcs):
    # GIVEN a vehicle just booted (the EKF has not aligned yet): PX4's refusal
    replies = gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert acks(replies, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)[0].result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    texts = [m.text for m in of_type(replies, "STATUSTEXT")]
    assert any("Arming denied" in t for t in texts), texts
    # WHEN the estimate has converged (SYS_STATUS says pre-arm checks pass)
    status = of_type(gcs.run(8.0), "SYS_STATUS")[-1]
    assert status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    replies = gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, seconds=1.2)
    # THEN arming is accepted and the next heartbeat shows it, with HOME_POSITION sent
    assert acks(replies, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)[0].result == mavlink.MAV_RESULT_ACCEPTED
    assert of_type(replies, "HEARTBEAT")[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    home = of_type(replies, "HOME_POSITION")[-1]
    assert abs(home.latitude / 1e7 - 47.397742) < 1e-4
    # AND disarming on the ground is accepted
    replies = gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, seconds=1.2)
    assert acks(replies, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)[0].result == mavlink.MAV_RESULT_ACCEPTED
    assert not of_type(replies, "HEARTBEAT")[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


@pytest.mark.slow
def test_takeoff_hold_reposition_and_land_through_commands(gcs):
    gcs.run(8.0)
    gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    # PX4 profile: NAV_TAKEOFF altitude is AMSL; 3 m above the 488 m home
    replies = gcs.command(mavlink.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, math.nan, math.nan, math.nan, 491.0, seconds=8.0)
    assert acks(replies, mavlink.MAV_CMD_NAV_TAKEOFF)[0].result == mavlink.MAV_RESULT_ACCEPTED
    position = of_type(replies, "GLOBAL_POSITION_INT")[-1]
    assert abs(position.relative_alt / 1000.0 - 3.0) < 0.3
    assert of_type(replies, "HEARTBEAT")[-1].custom_mode == (3 << 24) | (4 << 16)  # back to AUTO.LOITER
    assert of_type(replies, "EXTENDED_SYS_STATE")[-1].landed_state == mavlink.MAV_LANDED_STATE_IN_AIR
    # DO_REPOSITION (COMMAND_INT, global relative frame) 5 m north at 4 m
    lat = int(round((47.397742 + 5.0 / 111_195.0) * 1e7))
    gcs.conn.mav.command_int_send(1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_DO_REPOSITION,
                                  0, 0, -1, mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, math.nan, lat,
                                  int(8.545594 * 1e7), 4.0)
    replies = gcs.run(8.0)
    assert acks(replies, mavlink.MAV_CMD_DO_REPOSITION)[0].result == mavlink.MAV_RESULT_ACCEPTED
    local = of_type(replies, "LOCAL_POSITION_NED")[-1]
    assert abs(local.x - 5.0) < 0.4 and abs(local.z + 4.0) < 0.4
    # a frame DO_REPOSITION cannot use
    gcs.conn.mav.command_int_send(1, 1, mavlink.MAV_FRAME_BODY_FRD, mavlink.MAV_CMD_DO_REPOSITION,
                                  0, 0, -1, 0, 0, math.nan, 0, 0, 4.0)
    assert acks(gcs.run(0.1), mavlink.MAV_CMD_DO_REPOSITION)[0].result == MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME
    # LAND: touches down and disarms by itself
    replies = gcs.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan, seconds=12.0)
    assert acks(replies, mavlink.MAV_CMD_NAV_LAND)[0].result == mavlink.MAV_RESULT_ACCEPTED
    assert of_type(replies, "EXTENDED_SYS_STATE")[-1].landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
    assert not of_type(replies, "HEARTBEAT")[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def test_set_mode_message_and_do_set_mode_show_in_the_next_heartbeat(gcs):
    gcs.run(0.5)
    # on the ground any mode may be selected (PX4), MISSION without a mission too
    replies = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4, seconds=1.2)
    assert acks(replies, mavlink.MAV_CMD_DO_SET_MODE)[0].result == mavlink.MAV_RESULT_ACCEPTED
    assert of_type(replies, "HEARTBEAT")[-1].custom_mode == (4 << 24) | (4 << 16)
    # SET_MODE (QGC's way with PX4) is answered with a COMMAND_ACK for DO_SET_MODE, as PX4 does
    gcs.conn.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, (3 << 24) | (4 << 16))
    replies = gcs.run(1.2)
    assert [a.result for a in acks(replies, mavlink.MAV_CMD_DO_SET_MODE)] == [mavlink.MAV_RESULT_ACCEPTED]
    assert of_type(replies, "HEARTBEAT")[-1].custom_mode == (3 << 24) | (4 << 16)
    # a PX4 mode we do not have (MANUAL) is UNSUPPORTED; the heartbeat stays AUTO.LOITER
    replies = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1, 0, seconds=1.2)
    assert acks(replies, mavlink.MAV_CMD_DO_SET_MODE)[0].result == mavlink.MAV_RESULT_UNSUPPORTED
    assert of_type(replies, "HEARTBEAT")[-1].custom_mode == (3 << 24) | (4 << 16)


def test_in_flight_control_mode_switch_through_param_set(gcs):
    # SQ_CTRL_MODE is an INT32: on the px4 profile its bytes travel in param_value
    gcs.conn.mav.param_set_send(1, 1, b"SQ_CTRL_MODE", int32_as_float_bytes(1), mavlink.MAV_PARAM_TYPE_INT32)
    replies = gcs.run(0.2)
    echo = [m for m in of_type(replies, "PARAM_VALUE") if m.param_id == "SQ_CTRL_MODE"]
    assert echo and int32_from_float_bytes(echo[-1].param_value) == 1
    assert gcs.sitl.firmware.cascade.attitude.mode.name == "ARM_ONLY"
    # out of range: refused, the old value echoed
    gcs.conn.mav.param_set_send(1, 1, b"SQ_CTRL_MODE", int32_as_float_bytes(7), mavlink.MAV_PARAM_TYPE_INT32)
    echo = [m for m in of_type(gcs.run(0.2), "PARAM_VALUE") if m.param_id == "SQ_CTRL_MODE"]
    assert echo and int32_from_float_bytes(echo[-1].param_value) == 1


def test_garbage_and_malformed_requests_do_not_disturb_the_vehicle(gcs):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.sendto(b"\xfd\x09garbage that is not mavlink" * 3, ("127.0.0.1", gcs.port))
    sock.close()
    replies = gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, math.nan)
    assert acks(replies, mavlink.MAV_CMD_REQUEST_MESSAGE)[0].result == mavlink.MAV_RESULT_UNSUPPORTED
    replies = gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, math.nan, math.inf)
    assert acks(replies, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)[0].result == mavlink.MAV_RESULT_DENIED
    assert of_type(gcs.run(1.1), "HEARTBEAT")
