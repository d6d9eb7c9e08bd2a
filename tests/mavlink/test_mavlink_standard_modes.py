"""MAVLink standard modes (AVAILABLE_MODES 435, CURRENT_MODE 436, DO_SET_STANDARD_MODE 262).

The list built from each profile's mode table, then the vehicle over real UDP loopback in
lockstep: a client on pymavlink's development dialect asks for the modes as QGC does (index 1, 2,
... until mode_index reaches number_modes) and all at once (index 0), sees CURRENT_MODE at every
mode change and at 0.5 Hz, and sets a mode by its standard mode; a client on the common dialect
gets the new messages as unknown ids and goes on working.
"""

from __future__ import annotations

import dataclasses
import math
import socket

from pymavlink.dialects.v20 import common, development

from firmware_sim.mavlink.profiles import PROFILES
from firmware_sim.mavlink.standard_modes import StandardModes
from slidequad_fc.modes import NavState
from tests.mavlink.dialect_client import STEP_S, connect


NOT_SELECTABLE = development.MAV_MODE_PROPERTY_NOT_USER_SELECTABLE
PX4_HOLD, PX4_MISSION, PX4_RTL, PX4_LAND, PX4_TAKEOFF = (
    (sub << 24) | (4 << 16) for sub in (3, 4, 5, 6, 2))
PX4_OFFBOARD, PX4_POSCTL, PX4_ALTCTL, PX4_STABILIZED, PX4_ACRO = (main << 16 for main in (6, 3, 2, 7, 5))
PX4_FOLLOW_ME, PX4_ORBIT = (8 << 24) | (4 << 16), (1 << 24) | (3 << 16)


def px4_modes(state: NavState = NavState.HOLD, profile=PROFILES["px4"]) -> StandardModes:
    return StandardModes(profile, lambda: state)


def by_custom_mode(messages) -> dict:
    return {m.custom_mode: m for m in messages}


# ---------------------------------------------------------------------- the list, per profile


def test_px4_modes_carry_px4s_standard_mapping_and_a_name_only_when_not_standard():
    listed = px4_modes().available_modes(0)
    modes = by_custom_mode(listed)
    assert {custom: m.standard_mode for custom, m in modes.items()} == {
        PX4_TAKEOFF: development.MAV_STANDARD_MODE_TAKEOFF, PX4_HOLD: development.MAV_STANDARD_MODE_NON_STANDARD,
        PX4_MISSION: development.MAV_STANDARD_MODE_MISSION, PX4_RTL: development.MAV_STANDARD_MODE_SAFE_RECOVERY,
        PX4_LAND: development.MAV_STANDARD_MODE_LAND, PX4_OFFBOARD: development.MAV_STANDARD_MODE_NON_STANDARD,
        PX4_POSCTL: development.MAV_STANDARD_MODE_POSITION_HOLD, PX4_ALTCTL: development.MAV_STANDARD_MODE_ALTITUDE_HOLD,
        PX4_STABILIZED: development.MAV_STANDARD_MODE_NON_STANDARD, PX4_ACRO: development.MAV_STANDARD_MODE_NON_STANDARD,
        PX4_FOLLOW_ME: development.MAV_STANDARD_MODE_NON_STANDARD, PX4_ORBIT: development.MAV_STANDARD_MODE_ORBIT}
    assert {custom: m.mode_name for custom, m in modes.items()} == {
        PX4_TAKEOFF: "", PX4_HOLD: "Hold", PX4_MISSION: "", PX4_RTL: "", PX4_LAND: "", PX4_OFFBOARD: "Offboard",
        PX4_POSCTL: "", PX4_ALTCTL: "", PX4_STABILIZED: "Stabilized", PX4_ACRO: "Acro", PX4_FOLLOW_ME: "Follow Me",
        PX4_ORBIT: ""}
    # every one can be asked for; numbered 1..n, each saying how many there are
    assert all(m.properties == 0 for m in listed)
    assert [m.mode_index for m in listed] == list(range(1, 13)) and {m.number_modes for m in listed} == {12}


def test_ardupilot_modes_are_all_non_standard_under_arducopters_own_names_and_numbers():
    listed = StandardModes(PROFILES["ardupilot"], lambda: NavState.HOLD).available_modes(0)
    modes = by_custom_mode(listed)
    assert {m.standard_mode for m in listed} == {development.MAV_STANDARD_MODE_NON_STANDARD}
    assert {3: "AUTO", 4: "GUIDED", 6: "RTL", 9: "LAND"}.items() <= {c: m.mode_name for c, m in modes.items()}.items()
    # each custom mode once (GUIDED both holds and takes off), in the order of the profile's table
    assert len(modes) == len(listed) == len(PROFILES["ardupilot"].mode_names)
    assert [m.custom_mode for m in listed] == list(PROFILES["ardupilot"].mode_names)


def test_the_generic_numbering_lists_every_state_and_its_position_hold_is_the_standard_one():
    modes = StandardModes(PROFILES["generic"], lambda: NavState.HOLD)
    listed = {m.custom_mode: m for m in modes.available_modes(0)}
    assert sorted(listed) == [int(state) + 1 for state in NavState]
    poshold = listed[int(NavState.POSHOLD) + 1]
    assert (poshold.standard_mode, poshold.mode_name) == (development.MAV_STANDARD_MODE_POSITION_HOLD, "")
    assert modes.standard_mode_state(development.MAV_STANDARD_MODE_POSITION_HOLD) is NavState.POSHOLD
    assert listed[int(NavState.BRAKE) + 1].standard_mode == development.MAV_STANDARD_MODE_NON_STANDARD


def test_the_list_is_read_from_the_profile_when_asked_and_a_mode_it_refuses_is_not_selectable():
    # GIVEN a px4 profile that shows Takeoff but no longer accepts it in a mode request
    px4 = PROFILES["px4"]
    profile = dataclasses.replace(px4, requested_state=lambda custom: None if custom == PX4_TAKEOFF
                                  else px4.requested_state(custom))
    modes = by_custom_mode(px4_modes(profile=profile).available_modes(0))
    # THEN it is listed as not user-selectable, still as the TAKEOFF standard mode; the others as before
    assert modes[PX4_TAKEOFF].properties == NOT_SELECTABLE
    assert modes[PX4_TAKEOFF].standard_mode == development.MAV_STANDARD_MODE_TAKEOFF
    assert all(m.properties == 0 for c, m in modes.items() if c != PX4_TAKEOFF)
    # AND DO_SET_STANDARD_MODE no longer finds it
    assert px4_modes(profile=profile).standard_mode_state(development.MAV_STANDARD_MODE_TAKEOFF) is None
    assert px4_modes().standard_mode_state(development.MAV_STANDARD_MODE_TAKEOFF) is NavState.TAKEOFF


def test_one_mode_by_index_and_none_beyond_the_list():
    modes = px4_modes()
    all_modes = modes.available_modes(0)
    for index in range(1, len(all_modes) + 1):
        (one,) = modes.available_modes(index)
        assert (one.mode_index, one.custom_mode) == (index, all_modes[index - 1].custom_mode)
    assert modes.available_modes(len(all_modes) + 1) is None


def test_current_mode_says_the_mode_flown_and_is_announced_once_per_change():
    state = [NavState.HOLD]
    modes = StandardModes(PROFILES["px4"], lambda: state[0])
    first = modes.current_mode_if_changed()
    assert (first.standard_mode, first.custom_mode, first.intended_custom_mode) == (
        development.MAV_STANDARD_MODE_NON_STANDARD, PX4_HOLD, PX4_HOLD)
    assert modes.current_mode_if_changed() is None
    state[0] = NavState.RTL
    changed = modes.current_mode_if_changed()
    assert (changed.standard_mode, changed.custom_mode) == (development.MAV_STANDARD_MODE_SAFE_RECOVERY, PX4_RTL)
    assert modes.current_mode_if_changed() is None


# ---------------------------------------------------------------------- over the wire


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def of_type(messages, kind):
    return [m for m in messages if m.get_type() == kind]


def ack_of(messages, command_id):
    (ack,) = [m for m in of_type(messages, "COMMAND_ACK") if m.command == command_id]
    return ack.result


REQUEST_MESSAGE = development.MAV_CMD_REQUEST_MESSAGE
AVAILABLE_MODES = development.MAVLINK_MSG_ID_AVAILABLE_MODES


def test_a_gcs_reads_the_modes_one_index_at_a_time_as_qgc_does_and_all_at_once(lockstep_vehicle):
    client = connect(lockstep_vehicle, development)
    # WHEN it asks for index 1, 2, ... until mode_index reaches number_modes (QGC's StandardModes loop)
    listed, index = [], 1
    while True:
        replies = client.command(REQUEST_MESSAGE, AVAILABLE_MODES, index)
        assert ack_of(replies, REQUEST_MESSAGE) == development.MAV_RESULT_ACCEPTED
        (mode,) = of_type(replies, "AVAILABLE_MODES")
        listed.append(mode)
        if mode.mode_index >= mode.number_modes:
            break
        index += 1
    # THEN it has the px4 profile's modes, as built from its table
    expected = px4_modes().available_modes(0)
    assert [(m.mode_index, m.standard_mode, m.custom_mode, m.properties, m.mode_name) for m in listed] == [
        (m.mode_index, m.standard_mode, m.custom_mode, m.properties, m.mode_name) for m in expected]
    # AND index 0 gives them all in one answer; NaN (unset, MAVSDK) too; beyond the list: no message
    assert len(of_type(client.command(REQUEST_MESSAGE, AVAILABLE_MODES, 0), "AVAILABLE_MODES")) == len(expected)
    assert len(of_type(client.command(REQUEST_MESSAGE, AVAILABLE_MODES, math.nan), "AVAILABLE_MODES")) == len(expected)
    replies = client.command(REQUEST_MESSAGE, AVAILABLE_MODES, len(expected) + 1)
    assert ack_of(replies, REQUEST_MESSAGE) != development.MAV_RESULT_ACCEPTED
    assert not of_type(replies, "AVAILABLE_MODES")


def test_current_mode_streams_at_half_a_hertz_and_comes_at_once_on_a_mode_change(lockstep_vehicle):
    client = connect(lockstep_vehicle, development)
    # GIVEN 10 s of simulated time in HOLD: CURRENT_MODE every 2 s, saying Hold
    quiet = of_type(client.run(10.0), "CURRENT_MODE")
    assert 4 <= len(quiet) <= 6
    assert {(m.custom_mode, m.intended_custom_mode, m.standard_mode) for m in quiet} == {
        (PX4_HOLD, PX4_HOLD, development.MAV_STANDARD_MODE_NON_STANDARD)}
    # WHEN, half a second after a streamed one, the mode changes (LAND by DO_SET_MODE, accepted on
    # the ground as PX4 does)
    while not of_type(client.run(STEP_S), "CURRENT_MODE"):
        pass
    assert not of_type(client.run(0.5), "CURRENT_MODE")
    client.send(development.MAVLink_command_long_message(
        1, 1, development.MAV_CMD_DO_SET_MODE, 0, development.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 6, 0, 0, 0, 0))
    replies = client.run(STEP_S)
    # THEN CURRENT_MODE says LAND in the same step as the ACK, before the next heartbeat
    assert ack_of(replies, development.MAV_CMD_DO_SET_MODE) == development.MAV_RESULT_ACCEPTED
    assert [(m.custom_mode, m.standard_mode) for m in of_type(replies, "CURRENT_MODE")] == [
        (PX4_LAND, development.MAV_STANDARD_MODE_LAND)]


def test_do_set_standard_mode_enters_the_mode_and_fails_for_one_the_vehicle_lacks(lockstep_vehicle):
    client = connect(lockstep_vehicle, development)
    replies = client.command(development.MAV_CMD_DO_SET_STANDARD_MODE, development.MAV_STANDARD_MODE_SAFE_RECOVERY,
                             seconds=1.2)
    assert ack_of(replies, development.MAV_CMD_DO_SET_STANDARD_MODE) == development.MAV_RESULT_ACCEPTED
    assert of_type(replies, "HEARTBEAT")[-1].custom_mode == PX4_RTL
    assert of_type(replies, "CURRENT_MODE")[0].standard_mode == development.MAV_STANDARD_MODE_SAFE_RECOVERY
    # NON_STANDARD names no mode (PX4: FAILED); CRUISE (a fixed wing's) is a mode this vehicle lacks
    for standard in (development.MAV_STANDARD_MODE_CRUISE, development.MAV_STANDARD_MODE_NON_STANDARD):
        replies = client.command(development.MAV_CMD_DO_SET_STANDARD_MODE, standard, seconds=1.2)
        assert ack_of(replies, development.MAV_CMD_DO_SET_STANDARD_MODE) == development.MAV_RESULT_FAILED
        assert of_type(replies, "HEARTBEAT")[-1].custom_mode == PX4_RTL
    # POSITION_HOLD is PX4's Position mode (selectable on the ground)
    replies = client.command(development.MAV_CMD_DO_SET_STANDARD_MODE, development.MAV_STANDARD_MODE_POSITION_HOLD,
                             seconds=1.2)
    assert ack_of(replies, development.MAV_CMD_DO_SET_STANDARD_MODE) == development.MAV_RESULT_ACCEPTED
    assert of_type(replies, "HEARTBEAT")[-1].custom_mode == PX4_POSCTL


def test_a_common_dialect_client_gets_them_as_unknown_ids_and_keeps_working(lockstep_vehicle):
    client = connect(lockstep_vehicle, common)
    # WHEN a common-dialect client (which lacks 435/436) asks for the modes and listens for a while
    replies = client.command(REQUEST_MESSAGE, AVAILABLE_MODES, 0, seconds=3.0)
    # THEN the new messages arrive as unknown ids pymavlink skips, with a valid CRC so the stream
    # stays in sync, and everything around them is decoded as before
    kinds = [m.get_type() for m in replies]
    assert "UNKNOWN_435" in kinds and "UNKNOWN_436" in kinds
    assert ack_of(replies, REQUEST_MESSAGE) == common.MAV_RESULT_ACCEPTED
    assert len(of_type(replies, "HEARTBEAT")) >= 3 and of_type(replies, "HEARTBEAT")[-1].custom_mode == PX4_HOLD
    assert client.mav.total_receive_errors == 0
    # AND it can still do what it did before: a parameter read and a mission listing
    client.send(common.MAVLink_param_request_read_message(1, 1, b"SQ_CTRL_MODE", -1))
    client.send(common.MAVLink_mission_request_list_message(1, 1, common.MAV_MISSION_TYPE_MISSION))
    replies = client.run(0.2)
    assert [m.param_id for m in of_type(replies, "PARAM_VALUE")] == ["SQ_CTRL_MODE"]
    assert [m.count for m in of_type(replies, "MISSION_COUNT")] == [0]
