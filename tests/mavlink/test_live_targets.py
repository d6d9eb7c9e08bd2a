"""External targets flown by the whole vehicle: a pymavlink ground station on loopback UDP streams
SET_POSITION_TARGET_* / SET_ATTITUDE_TARGET to a lockstep `Sitl` and watches what it flies.

The ArduPilot profile flies them in GUIDED (ArduCopter's guided mode: a position is held until
replaced, a velocity stops GUID_TIMEOUT after the last message, targets outside GUIDED dropped);
the PX4 profile keeps them for OFFBOARD (entered only while the stream is alive, COM_OF_LOSS_T).
The vehicle's housekeeping clock is the simulated one, so every time here is simulated and exact
to the step. Positions are the vehicle's estimate (what LOCAL_POSITION_NED reports). Tolerances
are the figures measured at seed 1 with a margin, each said where it is asserted.
"""

from __future__ import annotations

import itertools
import math

import pytest
from pymavlink import mavextra
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.sitl import DEFAULT_HOME
from tests.mavlink.live_flight import STEP_S, T, Flight  # noqa: F401 (the fixture)
from slidequad_fc.modes import NavState


X, Y, Z, VX, VY, VZ, AX, AY, AZ = (getattr(T, f"POSITION_TARGET_TYPEMASK_{axis}_IGNORE")
                                   for axis in ("X", "Y", "Z", "VX", "VY", "VZ", "AX", "AY", "AZ"))
YAW_IGN, RATE_IGN = T.POSITION_TARGET_TYPEMASK_YAW_IGNORE, T.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
POS, VEL, ACC = X | Y | Z, VX | VY | VZ, AX | AY | AZ
POSITION_ONLY = VEL | ACC | YAW_IGN | RATE_IGN   # 0xDF8
VELOCITY_ONLY = POS | ACC | YAW_IGN | RATE_IGN   # 0xDC7
QGC_CHANGE_ALTITUDE = 0xFFF8  # QGC's ArduPilot guidedModeChangeAltitude: position used, the rest ignored
ARDUCOPTER_GUIDED, ARDUCOPTER_LOITER = 4, 5
PX4_OFFBOARD_MAIN = 6
CUSTOM = T.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
COMMANDER_PERIOD_US = 40_000  # the commander (failsafe) runs at 25 Hz
RECEIVE_PERIOD_US = 4_000     # the MAVLink receive task runs at 250 Hz

def local(mask: int, p=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), frame=T.MAV_FRAME_LOCAL_NED, target=(1, 1)):
    return mavlink.MAVLink_set_position_target_local_ned_message(0, *target, frame, mask, *p, *v, 0, 0, 0, 0, 0)


def speed_mps(state) -> float:
    return math.hypot(*state.velocity_ned_mps[:2])


def assert_no_internal_error(flight: Flight) -> None:
    assert not [text for _, text in flight.texts if text.startswith("Internal error")], flight.texts


# ------------------------------------------------------------------------- ArduPilot: GUIDED

def test_ardupilot_guided_flies_a_local_position_target_and_holds_it(flight):
    f = flight("ardupilot")
    f.take_off()
    assert f.commander.nav_state is NavState.HOLD  # shown as GUIDED
    target = (5.0, -3.0, -6.0)
    f.send(local(POSITION_ONLY, target))  # one message: ArduCopter holds a position until replaced
    sent_us = f.now_us
    f.run(12.0)
    # settled 5 s after the 5.8 m leg (measured: within 0.061 m from 4 s on); no stream needed
    assert f.worst_error_m(sent_us + 5_000_000, target) < 0.2
    assert f.commander.target.position_ned_m == target


def test_ardupilot_qgc_change_altitude_climbs_by_the_offset(flight):
    f = flight("ardupilot")
    f.take_off()
    before = f.state.position_ned_m
    # QGC's "change altitude" on ArduPilot: LOCAL_OFFSET_NED, type_mask 0xFFF8, z = -change
    f.send(local(QGC_CHANGE_ALTITUDE, (0.0, 0.0, -3.0), frame=T.MAV_FRAME_LOCAL_OFFSET_NED))
    sent_us = f.now_us
    f.run(8.0)
    target = (before[0], before[1], before[2] - 3.0)
    # the offset is from where the vehicle was: 3 m up, in place (measured: within 0.07 m after 4 s)
    assert f.worst_error_m(sent_us + 4_000_000, target) < 0.15


def test_ardupilot_a_velocity_target_stops_guid_timeout_after_the_last_message(flight):
    f = flight("ardupilot")  # GUID_TIMEOUT 3 s, ArduCopter's default
    f.take_off()
    down_m = f.state.position_ned_m[2]
    velocity = (1.5, 0.0, 0.0)
    f.stream = lambda: local(VELOCITY_ONLY, v=velocity)
    f.run(4.0)
    assert speed_mps(f.state) == pytest.approx(1.5, abs=0.05)  # flown at the speed asked (measured 1.495)
    f.stream = None
    last_us = f.last_sent_us
    assert f.run(6.0, until=lambda f: speed_mps(f.state) < 1.35)  # 90 % of the speed asked
    # still flown until GUID_TIMEOUT has passed since the last message (received within a receive
    # period, judged by the position loop) ...
    assert min(speed_mps(s) for at_us, s in f.samples if last_us < at_us <= last_us + 3_000_000) > 1.45
    # ... then the brake takes the speed under 90 % (measured 3.19 s after the last message)
    assert f.now_us - last_us < 3_000_000 + 350_000, f.now_us - last_us
    f.run(5.0)
    assert speed_mps(f.state) < 0.05 and f.commander.target is None  # stopped, and holding
    assert f.state.position_ned_m[2] == pytest.approx(down_m, abs=0.25)  # measured 0.14 m lower


def test_ardupilot_a_global_relative_altitude_target_is_flown_to(flight):
    f = flight("ardupilot")
    home = f.take_off()
    north, east, up = 4.0, 2.0, 7.0
    lat, lon = mavextra.gps_offset(DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, east, north)
    f.send(mavlink.MAVLink_set_position_target_global_int_message(
        0, 1, 1, T.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_ONLY, int(round(lat * 1e7)), int(round(lon * 1e7)),
        up, 0, 0, 0, 0, 0, 0, 0, 0))
    sent_us = f.now_us
    f.run(10.0)
    # home is where the vehicle armed, the origin under it (default home); 1e-7 deg is 1 cm
    target = (north, east, home[2] - up)
    assert f.worst_error_m(sent_us + 5_000_000, target) < 0.2  # measured: within 0.09 m after 5 s


def test_ardupilot_targets_outside_guided_are_ignored(flight):
    f = flight("ardupilot")
    f.take_off()
    assert f.command(T.MAV_CMD_DO_SET_MODE, CUSTOM, ARDUCOPTER_LOITER) == T.MAV_RESULT_ACCEPTED
    assert f.commander.nav_state is NavState.LOITER
    here = f.state.position_ned_m
    f.stream = lambda: local(POSITION_ONLY, (here[0] + 5.0, here[1], here[2]))
    sent_us = f.now_us
    f.run(5.0)
    # LOITER keeps its position (measured: within 0.11 m); the targets were dropped unread
    assert f.worst_error_m(sent_us, here) < 0.25
    assert f.commander.nav_state is NavState.LOITER and f.commander.target is None
    # AND back in GUIDED the next target is flown
    assert f.command(T.MAV_CMD_DO_SET_MODE, CUSTOM, ARDUCOPTER_GUIDED) == T.MAV_RESULT_ACCEPTED
    f.run(8.0)
    assert f.state.position_ned_m[0] == pytest.approx(here[0] + 5.0, abs=0.2)


# ------------------------------------------------------------------------------ PX4: OFFBOARD

def offboard(f: Flight) -> int | None:
    """DO_SET_MODE to OFFBOARD as MAVSDK and QGC send it: custom mode enabled, PX4 main mode 6."""
    return f.command(T.MAV_CMD_DO_SET_MODE, CUSTOM, PX4_OFFBOARD_MAIN)


def test_px4_offboard_needs_a_stream_flies_its_position_target_and_echoes_it(flight):
    f = flight("px4")
    f.take_off()
    # WHEN Offboard is asked for with no setpoint stream
    asked_us = f.now_us
    assert offboard(f) == T.MAV_RESULT_TEMPORARILY_REJECTED
    # THEN PX4's refusal (commander's printRejectMode), and the vehicle keeps holding
    assert "Switching to Offboard is currently not available" in f.texts_since(asked_us)
    assert f.commander.nav_state is NavState.HOLD
    # WHEN a position target 5 m north, 3 m up streams at 20 Hz and Offboard is asked for again
    here = f.state.position_ned_m
    target = (here[0] + 5.0, here[1], here[2] - 3.0)
    f.stream = lambda: local(POSITION_ONLY, target)
    f.run(0.5)
    assert offboard(f) == T.MAV_RESULT_ACCEPTED
    assert f.commander.nav_state is NavState.OFFBOARD
    entered_us = f.now_us
    f.run(10.0)
    # THEN it is flown to (measured: within 0.08 m from 4 s after the switch on)
    assert f.worst_error_m(entered_us + 5_000_000, target) < 0.2
    # AND POSITION_TARGET_LOCAL_NED (1.5 Hz on a ground station link) echoes it, float32 for float32,
    # with PX4's type_mask: velocity, acceleration, yaw and yaw rate not controlled
    echo = [m for m in f.heard if m.get_type() == "POSITION_TARGET_LOCAL_NED"][-1]
    assert (echo.coordinate_frame, echo.type_mask) == (T.MAV_FRAME_LOCAL_NED, POSITION_ONLY)
    assert (echo.x, echo.y, echo.z) == pytest.approx(target, abs=1e-6)
    assert all(math.isnan(v) for v in (echo.vx, echo.vy, echo.vz, echo.afx, echo.yaw, echo.yaw_rate))


@pytest.mark.parametrize("loss_s", [1.0, 2.5])  # PX4's default COM_OF_LOSS_T, and another
def test_px4_a_stream_that_stops_gives_the_failsafe_com_of_loss_t_after_the_last_target(flight, loss_s):
    f = flight("px4", COM_OF_LOSS_T=loss_s)
    f.take_off()
    here = f.state.position_ned_m
    f.stream = lambda: local(POSITION_ONLY, here)
    f.run(0.5)
    assert offboard(f) == T.MAV_RESULT_ACCEPTED
    f.run(2.0)
    # WHEN the stream stops
    f.stream = None
    last_us = f.last_sent_us
    assert f.run(loss_s + 1.0, until=lambda f: f.commander.nav_state is not NavState.OFFBOARD)
    # THEN COM_OBL_RC_ACT's default (0, a pilot's Position mode: without sticks, Return) is flown once
    # COM_OF_LOSS_T has passed since the last target: received within a receive period, judged at
    # the next commander cycle, seen at the end of a step (measured: loss + 0.03 s)
    lost_us = f.now_us - last_us
    assert loss_s * 1e6 <= lost_us <= loss_s * 1e6 + RECEIVE_PERIOD_US + COMMANDER_PERIOD_US + STEP_S * 1e6, lost_us
    assert f.commander.nav_state is NavState.RTL
    f.run(0.2)
    assert "Failsafe activated" in f.texts_since(last_us)


# ------------------------------------------------------------------------------ bad input

NAN = math.nan
EVERY_BIT = 0xFFFF  # every ignore bit and the four no message defines: nothing is controlled
ATTITUDE_RATES_IGNORED = (T.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                          | T.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                          | T.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
# each bad input as a function of the position held; "invalid": PX4 says so (CRITICAL) and drops it;
# "stop": ArduCopter's "input is not valid so stop", "ignored": neither looks at it
BAD_INPUTS = {
    "NaN position": (lambda here: local(POSITION_ONLY, (NAN, NAN, NAN)), "invalid", "stop"),
    "NaN north": (lambda here: local(POSITION_ONLY, (NAN, here[1], here[2])), "ignored", "stop"),
    "zero quaternion": (lambda here: mavlink.MAVLink_set_attitude_target_message(
        0, 1, 1, ATTITUDE_RATES_IGNORED, (0.0, 0.0, 0.0, 0.0), 0, 0, 0, 0.5), "ignored", "stop"),
    "type_mask 0xFFFF": (lambda here: local(EVERY_BIT, here), "invalid", "stop"),
    "another system": (lambda here: local(POSITION_ONLY, (here[0] + 20.0, here[1], here[2] - 5.0), target=(2, 1)),
                       "ignored", "ignored"),
}


@pytest.mark.parametrize("kind", BAD_INPUTS)
@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_bad_input_leaves_the_vehicle_holding_its_target_without_an_internal_error(flight, profile, kind):
    make_bad, px4_answer, ardupilot_answer = BAD_INPUTS[kind]
    f = flight(profile)
    f.take_off()
    # GIVEN the vehicle holding a target away from the origin (a NaN read as 0 would show)
    held = (3.0, -2.0, f.state.position_ned_m[2])
    good = local(POSITION_ONLY, held)
    if profile == "px4":  # in Offboard on a stream of it
        f.stream = lambda: good
        f.run(0.5)
        assert offboard(f) == T.MAV_RESULT_ACCEPTED
    else:  # in GUIDED, one message
        f.send(good)
    f.run(6.0)
    assert f.worst_error_m(f.now_us - 500_000, held) < 0.15
    # WHEN the bad input streams at 20 Hz (PX4: every other message, the good stream goes on)
    bad = make_bad(held)
    messages = itertools.cycle((bad, good) if profile == "px4" else (bad,))
    f.stream = lambda: next(messages)
    started_us = f.now_us
    f.run(3.0)
    # THEN the vehicle holds where it was (measured: within 0.07 m), in its mode, armed, and no
    # handler failed
    assert f.worst_error_m(started_us, held) < 0.15
    assert f.commander.nav_state is (NavState.OFFBOARD if profile == "px4" else NavState.HOLD)
    assert f.commander.armed
    assert_no_internal_error(f)
    said = f.texts_since(started_us)
    if profile == "px4":
        assert ("SET_POSITION_TARGET_LOCAL_NED invalid" in said) == (px4_answer == "invalid"), said
    else:
        flown = f.commander.target
        if ardupilot_answer == "stop":  # braked to zero velocity, holding where it stopped
            assert flown.velocity_ned_mps == (0.0, 0.0, 0.0) and all(map(math.isnan, flown.position_ned_m))
        else:
            assert flown.position_ned_m == pytest.approx(held, abs=1e-5)  # the good target, float32


def test_px4_offboard_velocity_descent_lands_and_disarms(flight):
    # PX4's MAVSDK offboard tests land with 1 m/s down until disarmed: the ground stops the descent,
    # ground contact stops the mode pushing, the land detector sees it, COM_DISARM_LAND disarms
    f = flight("px4")
    f.take_off()
    f.stream = lambda: local(POS | ACC | YAW_IGN | RATE_IGN, v=(0.0, 0.0, 1.0))
    f.run(0.5)
    assert offboard(f) == T.MAV_RESULT_ACCEPTED
    assert f.run(20.0, until=lambda g: not g.commander.armed)
    assert "Landing detected" in f.texts_since(0)
