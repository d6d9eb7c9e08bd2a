"""Flight commands answered as the profile's autopilot answers them, over real UDP loopback.

PX4 (the default profile): what QGroundControl's PX4 fly view and MAVSDK send, with PX4's answers
(commander and navigator): NAV_TAKEOFF before arming, LAND, RTL and DO_REPOSITION on the ground
as mode changes, TEMPORARILY_REJECTED refusals, DO_CHANGE_SPEED always accepted, MISSION_START
arming. ArduPilot: ArduCopter's set_mode and do_user_takeoff (FAILED, "Mode change to <MODE>
failed: <reason>", "No such mode"), LOITER and BRAKE. The emulator runs in lockstep in-process
(the Gcs client of lockstep_gcs.py), so every exchange is deterministic.
"""

from __future__ import annotations

import math

import pytest

from slidequad_fc.modes import NavState
from slidequad_fc.mission_items import MissionItem
from tests.mavlink.lockstep_gcs import (ALIGN_S, Gcs, HOME_AMSL_M, NAN, ardupilot, mavlink, of_type, px4, result,
                                        shown_mode, texts)


PX4_TAKEOFF, PX4_HOLD, PX4_MISSION, PX4_RTL, PX4_LAND = ((sub << 24) | (4 << 16) for sub in (2, 3, 4, 5, 6))
GUIDED, LOITER, BRAKE = 4, 5, 17


def armed(replies) -> bool:
    return bool(of_type(replies, "HEARTBEAT")[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def relative_alt_m(replies) -> float:
    return of_type(replies, "GLOBAL_POSITION_INT")[-1].relative_alt / 1000.0


def set_mode(vehicle: Gcs, custom_mode: int, seconds: float = 1.2) -> list:
    """ArduCopter's DO_SET_MODE as QGC sends it (custom-mode flag, the mode number)."""
    return vehicle.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode,
                           seconds=seconds)


# ---------------------------------------------------------------------------------- PX4


def test_px4_takeoff_sent_disarmed_is_takeoff_mode_and_climbs_to_its_amsl_altitude_once_armed(vehicle):
    # GIVEN a vehicle ready on the ground
    vehicle.run(ALIGN_S)
    # WHEN QGC's takeoff arrives while disarmed: p1 -1, yaw and position NaN, p7 AMSL 3 m above home
    replies = vehicle.command(mavlink.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, HOME_AMSL_M + 3.0, seconds=1.2)
    # THEN it is accepted, the heartbeat shows AUTO.TAKEOFF, and nothing moves
    assert result(replies, mavlink.MAV_CMD_NAV_TAKEOFF) == mavlink.MAV_RESULT_ACCEPTED
    assert shown_mode(replies) == PX4_TAKEOFF and not armed(replies)
    assert abs(relative_alt_m(replies)) < 0.1
    # WHEN QGC then arms, THEN the climb starts and ends holding 3 m above home (AUTO.LOITER)
    replies = vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, seconds=10.0)
    assert result(replies, mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == mavlink.MAV_RESULT_ACCEPTED
    assert shown_mode(replies) == PX4_HOLD and armed(replies)
    assert relative_alt_m(replies) == pytest.approx(3.0, abs=0.3)
    assert of_type(replies, "EXTENDED_SYS_STATE")[-1].landed_state == mavlink.MAV_LANDED_STATE_IN_AIR


@px4(COM_DISARM_PRFLT=3.0)
def test_px4_takeoff_below_the_vehicle_stays_on_the_ground_and_disarms_after_com_disarm_prflt(vehicle):
    # GIVEN a takeoff to 2.5 m AMSL (a relative altitude sent as AMSL), then arming
    vehicle.run(ALIGN_S)
    vehicle.command(mavlink.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, 2.5)
    replies = vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, seconds=5.0)
    # THEN PX4's navigator refuses to fly down, and the vehicle disarms itself COM_DISARM_PRFLT later
    assert "Already higher than takeoff altitude" in texts(replies)
    assert "Disarmed by auto preflight disarming" in texts(replies)
    assert not armed(replies) and abs(relative_alt_m(replies)) < 0.1


def test_px4_land_rtl_and_reposition_on_the_ground_are_mode_changes_and_land_cannot_be_armed(vehicle):
    vehicle.run(ALIGN_S)
    replies = vehicle.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, seconds=1.2)
    assert result(replies, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH) == mavlink.MAV_RESULT_ACCEPTED
    assert "Returning to launch" in texts(replies) and shown_mode(replies) == PX4_RTL
    replies = vehicle.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, NAN, NAN, NAN, seconds=1.2)
    assert result(replies, mavlink.MAV_CMD_NAV_LAND) == mavlink.MAV_RESULT_ACCEPTED
    assert "Landing at current position" in texts(replies) and shown_mode(replies) == PX4_LAND
    # Land prevents arming (PX4's mode requirements): refused as PX4 refuses an arming
    replies = vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, seconds=1.2)
    assert result(replies, mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert not armed(replies)
    critical = [m.text for m in of_type(replies, "STATUSTEXT") if m.severity == mavlink.MAV_SEVERITY_CRITICAL]
    assert "Arming denied: mode not suitable for arming" in critical
    # DO_REPOSITION takes exactly the change-mode flag (PX4); with it, it is Hold, and nothing moves
    replies = vehicle.command(mavlink.MAV_CMD_DO_REPOSITION, -1, 0, 0, NAN, NAN, NAN, NAN)
    assert result(replies, mavlink.MAV_CMD_DO_REPOSITION) == mavlink.MAV_RESULT_UNSUPPORTED
    replies = vehicle.command(mavlink.MAV_CMD_DO_REPOSITION, -1, mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0,
                              NAN, 47.3978, 8.5456, HOME_AMSL_M + 5.0, seconds=3.0)
    assert result(replies, mavlink.MAV_CMD_DO_REPOSITION) == mavlink.MAV_RESULT_ACCEPTED
    assert shown_mode(replies) == PX4_HOLD and abs(relative_alt_m(replies)) < 0.1


def test_px4_refuses_an_armed_mode_change_it_cannot_fly_temporarily_with_its_words(vehicle):
    vehicle.run(ALIGN_S)
    vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    # armed, Mission without a mission cannot run (SET_MODE, as QGC sends it, ACKed as DO_SET_MODE)
    vehicle.conn.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
                                   PX4_MISSION)
    replies = vehicle.run(1.2)
    assert result(replies, mavlink.MAV_CMD_DO_SET_MODE) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert "Switching to Mission is currently not available" in texts(replies)
    assert shown_mode(replies) == PX4_HOLD


def test_px4_change_speed_is_always_accepted_a_positive_speed_is_the_cruise_anything_else_the_default(vehicle):
    commander = vehicle.sitl.firmware.commander
    # QGC's change speed (ground speed 2 m/s, throttle unchanged, absolute), even on the ground
    replies = vehicle.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0, -1, 0)
    assert result(replies, mavlink.MAV_CMD_DO_CHANGE_SPEED) == mavlink.MAV_RESULT_ACCEPTED
    assert commander.speeds.horizontal_mps == 2.0
    # PX4 does not tell the speed types apart: a "climb speed" sets the cruise too
    vehicle.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 2, 1.5, -1, 0)
    assert commander.speeds.horizontal_mps == 1.5 and commander.speeds.up_mps == 3.0
    # no speed (0, -1, NaN): back to MPC_XY_CRUISE, still ACCEPTED
    for speed in (0.0, -1.0, NAN):
        commander.change_speed(0, 2.0)
        replies = vehicle.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, speed, -1, 0)
        assert result(replies, mavlink.MAV_CMD_DO_CHANGE_SPEED) == mavlink.MAV_RESULT_ACCEPTED
        assert commander.speeds.horizontal_mps == 5.0


def test_px4_reposition_speed_is_its_param1_and_entering_hold_without_one_resets_the_cruise(vehicle):
    commander = vehicle.sitl.firmware.commander
    vehicle.run(ALIGN_S)
    vehicle.command(mavlink.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, HOME_AMSL_M + 3.0)
    vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, seconds=8.0)
    change_mode = mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
    vehicle.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0, -1, 0)
    # in Hold already, QGC's go-to (param1 -1) keeps the speed set; a positive param1 is the new speed
    vehicle.command(mavlink.MAV_CMD_DO_REPOSITION, -1, change_mode, 0, NAN, NAN, NAN, NAN)
    assert commander.speeds.horizontal_mps == 2.0
    vehicle.command(mavlink.MAV_CMD_DO_REPOSITION, 3.0, change_mode, 0, NAN, NAN, NAN, NAN)
    assert commander.speeds.horizontal_mps == 3.0
    # entering Hold from another mode without a speed: back to MPC_XY_CRUISE
    vehicle.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    replies = vehicle.command(mavlink.MAV_CMD_DO_REPOSITION, -1, change_mode, 0, NAN, NAN, NAN, NAN, seconds=1.2)
    assert result(replies, mavlink.MAV_CMD_DO_REPOSITION) == mavlink.MAV_RESULT_ACCEPTED
    assert shown_mode(replies) == PX4_HOLD and commander.speeds.horizontal_mps == 5.0


def test_px4_mission_start_is_denied_without_a_mission_and_arms_with_one(vehicle):
    vehicle.run(ALIGN_S)
    replies = vehicle.command(mavlink.MAV_CMD_MISSION_START, 0, 0)
    assert result(replies, mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_DENIED
    assert "Mission start denied! No valid mission" in texts(replies)
    vehicle.sitl.firmware.missions.replace(mavlink.MAV_MISSION_TYPE_MISSION, [
        MissionItem(0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 1, 0.0, 0.0, 0.0,
                    NAN, 473977420, 85455940, 3.0)])
    replies = vehicle.command(mavlink.MAV_CMD_MISSION_START, 0, 0, seconds=1.2)
    assert result(replies, mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_ACCEPTED
    assert armed(replies) and shown_mode(replies) == PX4_MISSION


@px4(SIM_GPS_FAIL=1.0)
def test_px4_mission_start_that_cannot_arm_is_temporarily_rejected_with_the_arming_reason(vehicle):
    vehicle.run(ALIGN_S)
    vehicle.sitl.firmware.missions.replace(mavlink.MAV_MISSION_TYPE_MISSION, [
        MissionItem(0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 1, 0.0, 0.0, 0.0,
                    NAN, 473977420, 85455940, 3.0)])
    replies = vehicle.command(mavlink.MAV_CMD_MISSION_START, 0, 0, seconds=1.2)
    assert result(replies, mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert not armed(replies) and shown_mode(replies) == PX4_MISSION  # the mode is taken, as PX4 does
    said = texts(replies)
    assert "Switching to Mission is currently not available" in said
    assert any(text.startswith("Arming denied") for text in said), said


# ---------------------------------------------------------------------------------- ArduPilot


@ardupilot()
def test_ardupilot_takeoff_fails_unless_armed_on_the_ground_in_guided(vehicle):
    vehicle.run(ALIGN_S)
    # disarmed (QGC's order is Guided, arm, takeoff; MAVSDK's unset params are 0 for ArduPilot)
    replies = vehicle.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)
    assert result(replies, mavlink.MAV_CMD_NAV_TAKEOFF) == mavlink.MAV_RESULT_FAILED
    # armed in GUIDED: FAILED for a takeoff not upwards, then the climb
    assert result(set_mode(vehicle, GUIDED), mavlink.MAV_CMD_DO_SET_MODE) == mavlink.MAV_RESULT_ACCEPTED
    vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    replies = vehicle.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0.0)
    assert result(replies, mavlink.MAV_CMD_NAV_TAKEOFF) == mavlink.MAV_RESULT_FAILED
    replies = vehicle.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0, seconds=8.0)
    assert result(replies, mavlink.MAV_CMD_NAV_TAKEOFF) == mavlink.MAV_RESULT_ACCEPTED
    assert relative_alt_m(replies) == pytest.approx(3.0, abs=0.3) and shown_mode(replies) == GUIDED
    # and once flying, a second takeoff fails (not on the ground)
    replies = vehicle.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0)
    assert result(replies, mavlink.MAV_CMD_NAV_TAKEOFF) == mavlink.MAV_RESULT_FAILED


@ardupilot()
def test_ardupilot_takeoff_in_loiter_climbs_and_stays_in_loiter(vehicle):
    vehicle.run(ALIGN_S)
    set_mode(vehicle, LOITER)
    vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    replies = vehicle.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0, seconds=8.0)
    assert result(replies, mavlink.MAV_CMD_NAV_TAKEOFF) == mavlink.MAV_RESULT_ACCEPTED
    assert relative_alt_m(replies) == pytest.approx(3.0, abs=0.3)
    assert {m.custom_mode for m in of_type(replies, "HEARTBEAT")} == {LOITER}


@ardupilot()
def test_ardupilot_loiter_and_brake_hold_position_and_brake_cannot_be_armed(vehicle):
    vehicle.run(ALIGN_S)
    for mode in (LOITER, BRAKE):
        replies = set_mode(vehicle, mode)
        assert result(replies, mavlink.MAV_CMD_DO_SET_MODE) == mavlink.MAV_RESULT_ACCEPTED
        assert shown_mode(replies) == mode
    replies = vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, seconds=1.2)
    assert result(replies, mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == mavlink.MAV_RESULT_FAILED and not armed(replies)
    assert "Arm: BRAKE mode not armable" in texts(replies)
    # flying in GUIDED, then BRAKE and LOITER: it holds where it is, shown as the mode chosen
    set_mode(vehicle, GUIDED)
    vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    vehicle.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0, seconds=8.0)
    for mode in (BRAKE, LOITER):
        replies = set_mode(vehicle, mode, seconds=4.0)
        assert result(replies, mavlink.MAV_CMD_DO_SET_MODE) == mavlink.MAV_RESULT_ACCEPTED
        assert shown_mode(replies) == mode and relative_alt_m(replies) == pytest.approx(3.0, abs=0.3)
        local = of_type(replies, "LOCAL_POSITION_NED")[-1]
        assert math.hypot(local.x, local.y) < 0.3 and math.hypot(local.vx, local.vy) < 0.1
    # DO_CHANGE_SPEED is for the modes with a speed of their own: not LOITER
    replies = vehicle.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0, -1, 0)
    assert result(replies, mavlink.MAV_CMD_DO_CHANGE_SPEED) == mavlink.MAV_RESULT_FAILED
    set_mode(vehicle, GUIDED)
    replies = vehicle.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0, -1, 0)
    assert result(replies, mavlink.MAV_CMD_DO_CHANGE_SPEED) == mavlink.MAV_RESULT_ACCEPTED
    assert vehicle.sitl.firmware.commander.speeds.horizontal_mps == 2.0


@ardupilot()
def test_ardupilot_does_not_arm_in_auto_land_or_rtl_and_arms_in_guided(vehicle):
    vehicle.run(ALIGN_S)
    for mode, name in ((3, "AUTO"), (9, "LAND"), (6, "RTL")):
        set_mode(vehicle, mode, seconds=0.1)
        replies = vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert result(replies, mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == mavlink.MAV_RESULT_FAILED
        assert f"Arm: {name} mode not armable" in texts(replies)
    set_mode(vehicle, GUIDED, seconds=0.1)
    replies = vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, seconds=1.2)
    assert result(replies, mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == mavlink.MAV_RESULT_ACCEPTED and armed(replies)


@ardupilot()
def test_ardupilot_answers_a_mode_it_lacks_as_a_build_without_it_and_acks_set_mode_as_command_11(vehicle):
    replies = set_mode(vehicle, 1)  # ACRO
    assert result(replies, mavlink.MAV_CMD_DO_SET_MODE) == mavlink.MAV_RESULT_FAILED
    assert "No such mode 1" in texts(replies)
    # DO_SET_MODE without the custom-mode flag is not a mode ArduPilot sets
    replies = vehicle.command(mavlink.MAV_CMD_DO_SET_MODE, 0, LOITER)
    assert result(replies, mavlink.MAV_CMD_DO_SET_MODE) == mavlink.MAV_RESULT_UNSUPPORTED
    # SET_MODE is acknowledged as a "command" 11
    vehicle.conn.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LOITER)
    replies = vehicle.run(1.2)
    assert result(replies, mavlink.MAVLINK_MSG_ID_SET_MODE) == mavlink.MAV_RESULT_ACCEPTED
    assert shown_mode(replies) == LOITER


@ardupilot(SIM_GPS_FAIL=1.0)
def test_ardupilot_armed_without_a_position_refuses_the_position_modes_in_its_words(vehicle):
    # GIVEN a copter whose GPS has no fix, armed by force (ArduPilot's 2989)
    replies = vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 2989, seconds=3.0)
    assert result(replies, mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == mavlink.MAV_RESULT_ACCEPTED
    assert not vehicle.sitl.firmware.estimator.status(vehicle.sitl.now_us()).position_valid
    # THEN LOITER and BRAKE need a position, LAND does not
    for mode, name in ((LOITER, "LOITER"), (BRAKE, "BRAKE")):
        replies = set_mode(vehicle, mode, seconds=0.1)
        assert result(replies, mavlink.MAV_CMD_DO_SET_MODE) == mavlink.MAV_RESULT_FAILED
        assert f"Mode change to {name} failed: requires position" in texts(replies)
    replies = set_mode(vehicle, 9, seconds=0.1)
    assert result(replies, mavlink.MAV_CMD_DO_SET_MODE) == mavlink.MAV_RESULT_ACCEPTED
    assert vehicle.sitl.firmware.commander.nav_state is NavState.LAND


@px4(SIM_BARO_FAIL=1.0)
def test_run_prearm_checks_says_what_blocks_arming_and_nothing_when_ready(vehicle):
    # GIVEN a vehicle whose barometer has failed
    vehicle.run(ALIGN_S)
    # WHEN QGC asks for the pre-arm checks THEN they are ACCEPTED and each failure is told, as arming would
    replies = vehicle.command(mavlink.MAV_CMD_RUN_PREARM_CHECKS, seconds=0.5)
    assert result(replies, mavlink.MAV_CMD_RUN_PREARM_CHECKS) == mavlink.MAV_RESULT_ACCEPTED
    assert "Preflight Fail: barometer 0 missing" in texts(replies)
    # WHEN the fault is cleared and the filter has the baro again THEN the same request says nothing
    vehicle.sitl.firmware.store.set("SIM_BARO_FAIL", 0.0)
    vehicle.run(3.0)
    replies = vehicle.command(mavlink.MAV_CMD_RUN_PREARM_CHECKS, seconds=0.5)
    assert result(replies, mavlink.MAV_CMD_RUN_PREARM_CHECKS) == mavlink.MAV_RESULT_ACCEPTED
    assert texts(replies) == []


# ---------------------------------------------------------------------- params PX4 does not read

RESERVED_PARAM_CASES = {
    # (command, params 1..7, what PX4 answers); PX4's table of the params each command reads
    "rtl with param1": (mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, (1.0,), mavlink.MAV_RESULT_DENIED),
    "rtl with param7": (mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, (NAN, NAN, NAN, NAN, NAN, NAN, 10.0),
                        mavlink.MAV_RESULT_DENIED),
    "rtl all NaN": (mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, (NAN,) * 7, mavlink.MAV_RESULT_ACCEPTED),
    "disarm with param3": (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, 0.0, 1.0), mavlink.MAV_RESULT_DENIED),
    "arm with -0.0 in param3": (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0.0, -0.0), mavlink.MAV_RESULT_ACCEPTED),
    # a waypoint is no command this vehicle flies, but the table judges it first (PX4's boundary)
    "waypoint with param3": (mavlink.MAV_CMD_NAV_WAYPOINT, (0.0, 2.0, 1.0, 0.0), mavlink.MAV_RESULT_DENIED),
    "waypoint without": (mavlink.MAV_CMD_NAV_WAYPOINT, (0.0, 2.0, 0.0, 0.0), mavlink.MAV_RESULT_UNSUPPORTED),
    # QGC's multicopter takeoff sends its pitch as -1: PX4 takes param1 on multicopters too
    "takeoff with pitch": (mavlink.MAV_CMD_NAV_TAKEOFF, (-1.0, 0.0, 0.0, NAN, NAN, NAN, HOME_AMSL_M + 5.0),
                           mavlink.MAV_RESULT_ACCEPTED),
    "takeoff with param2": (mavlink.MAV_CMD_NAV_TAKEOFF, (NAN, 5.0, 0.0, NAN, NAN, NAN, HOME_AMSL_M + 5.0),
                            mavlink.MAV_RESULT_DENIED),
    "speed change with param4": (mavlink.MAV_CMD_DO_CHANGE_SPEED, (1.0, 3.0, -1.0, 1.0), mavlink.MAV_RESULT_DENIED),
    # not in PX4's table: not checked
    "message interval with param7": (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (33.0, 100_000.0, 0, 0, 0, 0, 1.0),
                                     mavlink.MAV_RESULT_ACCEPTED),
}


@pytest.mark.parametrize("case", RESERVED_PARAM_CASES, ids=list(RESERVED_PARAM_CASES))
def test_px4_denies_a_command_setting_a_param_it_does_not_read(vehicle, case):
    command, params, expected = RESERVED_PARAM_CASES[case]
    vehicle.run(ALIGN_S)
    replies = vehicle.command(command, *params, seconds=0.2)
    assert result(replies, command) == expected
    # PX4 refuses silently: no STATUSTEXT says why
    if expected == mavlink.MAV_RESULT_DENIED:
        assert texts(replies) == []


def test_px4_denies_a_command_int_setting_an_unread_x_y_and_takes_0_and_int32_max_as_unset(vehicle):
    vehicle.run(ALIGN_S)
    outcomes = []
    for x, y in ((0, 0), (2**31 - 1, 2**31 - 1), (-2**31, 0), (473_977_420, 0), (0, 85_456_060)):
        vehicle.conn.mav.command_int_send(1, 1, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                                          0, 0, NAN, NAN, NAN, NAN, x, y, NAN)
        outcomes.append(result(vehicle.run(0.2), mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH))
    assert outcomes[3:] == [mavlink.MAV_RESULT_DENIED] * 2
    assert mavlink.MAV_RESULT_DENIED not in outcomes[:3]


@ardupilot()
def test_ardupilot_ignores_params_it_does_not_read(vehicle):
    # ArduPilot reads the params it knows and ignores the rest: an RTL with param1 set is just an RTL
    vehicle.run(ALIGN_S)
    replies = vehicle.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, 1.0, seconds=0.2)
    assert result(replies, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH) != mavlink.MAV_RESULT_DENIED


def output_pulses_us(vehicle: Gcs) -> list[float]:
    """The six outputs of an ACTUATOR_OUTPUT_STATUS asked for now (PX4: pulse widths, 6 active)."""
    status = of_type(vehicle.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS,
                                     seconds=0.1), "ACTUATOR_OUTPUT_STATUS")[-1]
    assert status.active == 6 and not any(status.actuator[6:])
    return list(status.actuator[:6])


@px4(PWM_MAIN_FUNC5=305, PWM_MAIN_FUNC6=306)
def test_px4_set_actuator_drives_the_peripheral_outputs_long_and_int_forms_and_unset_leaves_a_value(vehicle):
    # GIVEN outputs 5 and 6 as "Peripheral via Actuator Set 5 and 6" (the arm servos' outputs), armed
    vehicle.run(ALIGN_S)
    assert result(vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1),
                  mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == mavlink.MAV_RESULT_ACCEPTED
    # THEN never set, they show their disarmed value
    assert output_pulses_us(vehicle)[4:] == [1500.0, 1500.0]
    # WHEN a COMMAND_INT sets actuator 5 to 0.5 (x in 1e-7) and leaves 6 unset (y INT32_MAX)
    vehicle.conn.mav.command_int_send(1, 1, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_SET_ACTUATOR, 0, 0,
                                      NAN, NAN, NAN, NAN, 5_000_000, 2**31 - 1, 0.0)
    replies = vehicle.run(0.1)
    assert result(replies, mavlink.MAV_CMD_DO_SET_ACTUATOR) == mavlink.MAV_RESULT_ACCEPTED
    # THEN output 5 is at 1000 + (0.5 + 1) / 2 * 1000 us, output 6 as it was
    assert output_pulses_us(vehicle)[4:] == [1750.0, 1500.0]
    # WHEN a COMMAND_LONG sets only actuator 6 (param6), THEN actuator 5 holds its value
    replies = vehicle.command(mavlink.MAV_CMD_DO_SET_ACTUATOR, NAN, NAN, NAN, NAN, NAN, -0.5, 0.0)
    assert result(replies, mavlink.MAV_CMD_DO_SET_ACTUATOR) == mavlink.MAV_RESULT_ACCEPTED
    assert output_pulses_us(vehicle)[4:] == [1750.0, 1250.0]
    # WHEN another actuator set index is commanded, THEN it is accepted and changes nothing here
    replies = vehicle.command(mavlink.MAV_CMD_DO_SET_ACTUATOR, NAN, NAN, NAN, NAN, 1.0, 1.0, 1.0)
    assert result(replies, mavlink.MAV_CMD_DO_SET_ACTUATOR) == mavlink.MAV_RESULT_ACCEPTED
    assert output_pulses_us(vehicle)[4:] == [1750.0, 1250.0]
    # AND the arm X servo, whose output is gone, holds its centre
    assert abs(vehicle.sitl.firmware.latest_truth.arm.displacement_m[0]) < 1e-6


def test_px4_outputs_show_their_disarmed_pulses_disarmed_and_the_rotors_in_range_armed(vehicle):
    vehicle.run(ALIGN_S)
    assert output_pulses_us(vehicle) == [900.0] * 4 + [1500.0] * 2
    assert result(vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1),
                  mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == mavlink.MAV_RESULT_ACCEPTED
    vehicle.run(0.5)
    pulses = output_pulses_us(vehicle)
    assert all(1000.0 <= p < 2000.0 for p in pulses[:4]) and all(1000.0 <= p <= 2000.0 for p in pulses[4:])
    # AND the rotor speeds themselves come as NAMED_VALUE_FLOAT W1-W4, the plant's truth when sent
    # (compared on the tick that sends them: the idle rotors follow the attitude loop from tick to tick)
    named = {}
    for _ in range(500):  # up to 2 s of 4 ms ticks
        named = {m.name: m.value for m in of_type(vehicle.run(0.004), "NAMED_VALUE_FLOAT")}
        if "W4" in named:
            break
    truth = vehicle.sitl.firmware.latest_truth.rotor_speed_radps
    assert [named[f"W{i}"] for i in range(1, 5)] == pytest.approx(truth, rel=0.05)


@px4(PWM_MAIN_FUNC1=0)
def test_px4_a_rotor_whose_output_is_disabled_gets_no_command_and_stays_stopped_armed(vehicle):
    # GIVEN output 1 (motor 1) disabled, WHEN armed
    vehicle.run(ALIGN_S)
    assert result(vehicle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1),
                  mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == mavlink.MAV_RESULT_ACCEPTED
    vehicle.run(1.0)
    # THEN rotor 1 does not turn while the others idle, and its output shows its disarmed pulse
    rotors = vehicle.sitl.firmware.latest_truth.rotor_speed_radps
    assert rotors[0] == 0.0 and min(rotors[1:]) > 10.0
    pulses = output_pulses_us(vehicle)
    assert pulses[0] == 900.0 and min(pulses[1:4]) > 1000.0


@ardupilot()
def test_ardupilot_actuator_output_status_carries_the_rotor_speeds_and_arm_displacements(vehicle):
    # ArduPilot sends no ACTUATOR_OUTPUT_STATUS of its own (SERVO_OUTPUT_RAW): this profile keeps the
    # airframe's physical values there
    vehicle.run(ALIGN_S)
    status = of_type(vehicle.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS,
                                     seconds=0.1), "ACTUATOR_OUTPUT_STATUS")[-1]
    truth = vehicle.sitl.firmware.latest_truth
    assert status.active == 0b111111
    assert list(status.actuator[:6]) == pytest.approx([*truth.rotor_speed_radps, *truth.arm.displacement_m], abs=1e-3)


@ardupilot()
def test_ardupilot_does_not_take_set_actuator(vehicle):
    replies = vehicle.command(mavlink.MAV_CMD_DO_SET_ACTUATOR, 0.5, NAN, NAN, NAN, NAN, NAN, 0.0, seconds=0.2)
    assert result(replies, mavlink.MAV_CMD_DO_SET_ACTUATOR) == mavlink.MAV_RESULT_UNSUPPORTED
