"""A pilot's sticks flown by the whole vehicle: QGC's virtual joystick (MANUAL_CONTROL) in PX4's
Position and Altitude modes, MAVProxy's `rc` (RC_CHANNELS_OVERRIDE) in ArduCopter's Loiter, and
its `switch` (the flight-mode channel). Times are simulated and exact to the step (live_flight)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.mavlink.live_flight import T, Flight  # noqa: F401 (the fixture)
from slidequad_fc.modes import NavState


CUSTOM = T.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
PX4_POSCTL, PX4_ALTCTL = 3, 2
ARDUCOPTER_LOITER = 5
UNUSED = 65535  # RC_CHANNELS_OVERRIDE: leave the channel as it is


def joystick(pitch=0.0, roll=0.0, throttle=0.5, yaw=0.0):
    """QGC's MANUAL_CONTROL: x pitch and y roll -1000..1000, z thrust 0..1000, r yaw."""
    return lambda: mavlink.MAVLink_manual_control_message(1, round(pitch * 1000), round(roll * 1000),
                                                          round(throttle * 1000), round(yaw * 1000), 0)


def rc(roll=1500, pitch=1500, throttle=1500, yaw=1500, ch5=UNUSED):
    """MAVProxy's `rc`: channels 1-4 roll, pitch, throttle, yaw (RCMAP defaults), 5 the mode switch."""
    return lambda: mavlink.MAVLink_rc_channels_override_message(1, 1, roll, pitch, throttle, yaw, ch5,
                                                                UNUSED, UNUSED, UNUSED)


def climb_mps(f: Flight, seconds: float) -> float:
    t0, z0 = f.now_us, f.state.position_ned_m[2]
    f.run(seconds)
    return -(f.state.position_ned_m[2] - z0) / ((f.now_us - t0) * 1e-6)


@pytest.mark.parametrize("main_mode", [PX4_POSCTL, PX4_ALTCTL])
def test_px4_virtual_joystick_climbs_holds_the_altitude_and_flies_forward(flight, main_mode):
    f = flight("px4")
    f.run(3.0)
    f.stream = joystick()
    f.run(0.5)
    assert f.command(T.MAV_CMD_DO_SET_MODE, CUSTOM, main_mode, 0) == T.MAV_RESULT_ACCEPTED
    assert f.command(T.MAV_CMD_COMPONENT_ARM_DISARM, 1) == T.MAV_RESULT_ACCEPTED
    f.stream = joystick(throttle=1.0)
    assert f.run(10.0, until=lambda g: g.state.position_ned_m[2] < -3.0)
    assert climb_mps(f, 1.0) == pytest.approx(f.sitl.store.get("MPC_Z_VEL_MAX_UP"), rel=0.1)
    f.stream = joystick()  # mid stick: the altitude where the climb stops
    f.run(3.0)
    held_m = f.state.position_ned_m[2]
    f.run(3.0)
    assert f.state.position_ned_m[2] == pytest.approx(held_m, abs=0.1)  # measured within 0.03 m
    north0 = f.state.position_ned_m[0]
    f.stream = joystick(pitch=0.5)
    f.run(4.0)
    assert f.state.position_ned_m[0] - north0 > 2.0  # forward is north at yaw 0
    assert f.state.position_ned_m[2] == pytest.approx(held_m, abs=0.3)
    if main_mode == PX4_POSCTL:  # released: brakes and holds a position (Altitude only levels, and the
        f.stream = joystick()     # plant has no air drag to slow it)
        f.run(8.0)
        assert math.hypot(*f.state.velocity_ned_mps[:2]) < 0.1
        here = f.state.position_ned_m
        f.run(3.0)
        assert math.dist(f.state.position_ned_m, here) < 0.1


def test_px4_joystick_that_stops_gives_the_manual_control_loss_failsafe(flight):
    f = flight("px4")
    f.run(3.0)
    f.stream = joystick()
    f.run(0.5)
    assert f.command(T.MAV_CMD_DO_SET_MODE, CUSTOM, PX4_POSCTL, 0) == T.MAV_RESULT_ACCEPTED
    assert f.command(T.MAV_CMD_COMPONENT_ARM_DISARM, 1) == T.MAV_RESULT_ACCEPTED
    f.stream = joystick(throttle=1.0)
    assert f.run(10.0, until=lambda g: g.state.position_ned_m[2] < -3.0)
    f.stream = joystick()
    f.run(1.0)
    f.stream = None
    stopped_us = f.last_sent_us
    assert f.run(2.0, until=lambda g: g.commander.nav_state is not NavState.POSCTL)
    assert 0.5 <= (f.now_us - stopped_us) * 1e-6 <= 0.5 + 0.1  # COM_RC_LOSS_T, then the failsafe's cycle
    assert "Manual control lost" in f.texts_since(stopped_us)


def test_px4_position_mode_without_sticks_is_refused(flight):
    f = flight("px4")
    f.take_off()
    assert f.command(T.MAV_CMD_DO_SET_MODE, CUSTOM, PX4_POSCTL, 0) == T.MAV_RESULT_TEMPORARILY_REJECTED
    assert "Switching to Position is currently not available" in f.texts_since(0)


@pytest.mark.slow
def test_ardupilot_rc_override_flies_loiter_and_holds_when_centred(flight):
    f = flight("ardupilot")
    f.take_off()
    f.stream = rc()
    f.run(0.5)
    assert f.command(T.MAV_CMD_DO_SET_MODE, CUSTOM, ARDUCOPTER_LOITER) == T.MAV_RESULT_ACCEPTED
    here = f.state.position_ned_m
    f.run(3.0)
    assert math.dist(f.state.position_ned_m, here) < 0.2  # centred sticks hold (measured 0.05 m)
    f.stream = rc(pitch=1300)  # stick forward: PWM below trim
    f.run(4.0)
    assert f.state.position_ned_m[0] - here[0] > 2.0
    f.stream = rc()
    f.run(6.0)
    stop = f.state.position_ned_m
    f.run(3.0)
    assert math.dist(f.state.position_ned_m, stop) < 0.1
    f.stream = rc(throttle=1900)
    assert climb_mps(f, 2.0) > 1.0  # PILOT_SPEED_UP 2.5 m/s at full stick


def test_ardupilot_mode_switch_selects_fltmode_n(flight):
    f = flight("ardupilot", FLTMODE6=ARDUCOPTER_LOITER)
    f.take_off()
    f.stream = rc(ch5=1900)  # switch position 6
    assert f.run(1.0, until=lambda g: g.commander.nav_state is NavState.LOITER)


@pytest.mark.parametrize("action, fallback", [(1, NavState.RTL), (3, NavState.LAND), (7, NavState.BRAKE)])
def test_ardupilot_radio_that_stops_gives_fs_thr_enable_after_rc_fs_timeout(flight, action, fallback):
    f = flight("ardupilot", FS_THR_ENABLE=action)
    f.take_off()
    f.stream = rc()
    f.run(0.5)
    assert f.command(T.MAV_CMD_DO_SET_MODE, CUSTOM, ARDUCOPTER_LOITER) == T.MAV_RESULT_ACCEPTED
    f.run(1.0)
    f.stream = None
    stopped_us = f.last_sent_us
    assert f.run(3.0, until=lambda g: g.commander.nav_state is fallback)
    assert 1.0 <= (f.now_us - stopped_us) * 1e-6 <= 1.0 + 0.02  # RC_FS_TIMEOUT, seen at the next receive tick
    assert "Radio Failsafe" in f.texts_since(stopped_us)
