"""PX4's pilot modes on the toy vehicle, flown on sticks as QGC's virtual joystick sends them:
entry needs manual control input; throttle above mid stick climbs and mid stick holds the
altitude; pitch forward flies north in Position and stops on a held position when released."""

import math

import pytest

from slidequad_fc.events import StatusText
from slidequad_fc.manual_input import InputSource, SourceKind
from slidequad_fc.modes import NavState
from slidequad_fc.modes.manual import NO_MANUAL_INPUT
from slidequad_fc.setpoints import ManualInput, PositionTarget
from tests.fc.toy_flight import Flight

JOYSTICK = InputSource(SourceKind.MAVLINK, 1)
STICK_PERIOD_US = 40_000  # QGC's joystick: MANUAL_CONTROL at 25 Hz


def fly(flight: Flight, seconds: float, roll=0.0, pitch=0.0, yaw=0.0, throttle=0.5) -> None:
    end_us = flight.now_us + int(seconds * 1e6)
    while flight.now_us < end_us:
        if flight.now_us % STICK_PERIOD_US == 0:
            flight.commander.manual_input(flight.now_us, ManualInput(flight.now_us, roll, pitch, yaw, throttle),
                                          JOYSTICK)
            flight.commander.check_failsafes(flight.now_us)
        flight.step()


def airborne(mode: NavState) -> Flight:
    flight = Flight(COM_RC_IN_MODE=1)  # joystick only (MAVLink), as QGC's virtual joystick
    flight.run(0.2)
    assert flight.commander.set_nav_mode(mode, flight.now_us).accepted  # disarmed: any mode is selectable
    refused = flight.arm()
    assert not refused.accepted and "manual control" in refused.reason
    fly(flight, 0.5)
    assert flight.arm().accepted
    fly(flight, 4.0, throttle=0.9)  # climb
    assert flight.state.position_ned_m[2] < -2.0
    return flight


@pytest.mark.parametrize("mode", [NavState.POSCTL, NavState.ALTCTL])
def test_mid_throttle_holds_the_altitude_reached_and_full_throttle_climbs_at_the_limit(mode):
    flight = airborne(mode)
    fly(flight, 3.0)
    held_m = flight.state.position_ned_m[2]
    fly(flight, 3.0)
    assert flight.state.position_ned_m[2] == pytest.approx(held_m, abs=0.05)
    t0, z0 = flight.t_s, flight.state.position_ned_m[2]
    fly(flight, 3.0, throttle=1.0)
    climb_mps = -(flight.state.position_ned_m[2] - z0) / (flight.t_s - t0)
    assert climb_mps == pytest.approx(flight.values["MPC_Z_VEL_MAX_UP"], rel=0.1)


def test_position_mode_flies_forward_at_mpc_vel_manual_and_holds_where_it_stops():
    flight = airborne(NavState.POSCTL)
    fly(flight, 2.0)
    fly(flight, 12.0, pitch=1.0)  # full forward: north at MPC_VEL_MANUAL (PX4's stick drag: asymptotically)
    assert flight.state.velocity_ned_mps[0] == pytest.approx(flight.values["MPC_VEL_MANUAL"], rel=0.05)
    fly(flight, 6.0)  # released: brakes and locks a position
    stop = flight.state.position_ned_m
    fly(flight, 4.0)
    assert math.dist(flight.state.position_ned_m, stop) < 0.05
    assert flight.commander.nav_state is NavState.POSCTL


def test_entering_a_pilot_mode_in_flight_needs_sticks():
    flight = Flight()
    flight.run(0.2)
    assert flight.arm().accepted
    assert flight.commander.takeoff(flight.now_us, 3.0).accepted
    assert flight.run(30.0, until=lambda f: f.commander.nav_state is NavState.HOLD)
    refused = flight.commander.set_nav_mode(NavState.POSCTL, flight.now_us)
    assert not refused.accepted and refused.reason == NO_MANUAL_INPUT
    fly(flight, 0.2)
    assert flight.commander.set_nav_mode(NavState.POSCTL, flight.now_us).accepted


def test_sticks_that_stop_give_nav_rcl_act_after_com_rc_loss_t():
    flight = airborne(NavState.POSCTL)
    fly(flight, 1.0)
    last_stick_s = flight.t_s - STICK_PERIOD_US * 1e-6
    assert flight.run(3.0, until=lambda f: (f.commander.check_failsafes(f.now_us)
                                            or f.commander.nav_state is not NavState.POSCTL))
    # NAV_RCL_ACT 2 (PX4's default, Return), after PX4's COM_FAIL_ACT_T hold
    assert flight.commander.nav_state is NavState.HOLD
    assert 0.5 <= flight.t_s - last_stick_s <= 0.5 + 2 * STICK_PERIOD_US * 1e-6  # COM_RC_LOSS_T
    texts = [e.text for e in flight.kinds(StatusText)]
    assert "Manual control lost" in texts and "manual control loss: switching to Return in 5 seconds" in texts
    assert flight.run(6.0, until=lambda f: (f.commander.check_failsafes(f.now_us)
                                            or f.commander.nav_state is NavState.RTL))


def test_a_vehicle_armed_without_sticks_has_no_manual_control_loss_failsafe():
    flight = Flight(COM_RC_IN_MODE=1)
    flight.run(0.2)
    assert flight.arm().accepted
    assert flight.commander.takeoff(flight.now_us, 3.0).accepted
    assert flight.run(30.0, until=lambda f: f.commander.nav_state is NavState.HOLD)
    for _ in range(50):
        flight.commander.check_failsafes(flight.now_us)
        flight.run(0.04)
    assert flight.commander.nav_state is NavState.HOLD and not flight.commander.failsafe_active


def test_offboard_loss_with_sticks_falls_back_to_position_mode():
    flight = airborne(NavState.POSCTL)
    here = flight.state.position_ned_m
    end_us = flight.now_us + 500_000
    while flight.now_us < end_us:
        flight.commander.position_target(flight.now_us, PositionTarget(flight.now_us, here))
        fly(flight, 0.04)
    assert flight.commander.set_nav_mode(NavState.OFFBOARD, flight.now_us).accepted
    fly(flight, 2.0)  # sticks keep coming, targets do not: COM_OBL_RC_ACT 0, Position
    assert flight.commander.nav_state is NavState.POSCTL and flight.commander.failsafe_active
