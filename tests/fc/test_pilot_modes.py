"""PX4's pilot modes on the toy vehicle, flown on sticks as QGC's virtual joystick sends them:
entry needs manual control input; throttle above mid stick climbs and mid stick holds the
altitude; pitch forward flies north in Position and stops on a held position when released."""

import math

import pytest

from slidequad_fc.manual_input import InputSource, SourceKind
from slidequad_fc.modes import NavState
from slidequad_fc.modes.manual import NO_MANUAL_INPUT
from slidequad_fc.setpoints import ManualInput
from toy_flight import Flight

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
