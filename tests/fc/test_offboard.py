"""Offboard (PX4's rules) on the toy vehicle: entry and arming need a live stream, each kind of
trajectory target is flown axis by axis, and a stream that stops is PX4's mode fallback."""

import math

import pytest

from slidequad_fc.events import StatusText
from slidequad_fc.modes import NavState
from slidequad_fc.modes.offboard import NO_OFFBOARD_SIGNAL
from slidequad_fc.setpoints import PositionTarget
from tests.fc.toy_flight import Flight

NAN3 = (math.nan,) * 3
COMMANDER_PERIOD_US = 40_000  # the failsafe runs at the commander's 25 Hz


def airborne_in_hold(**overrides) -> Flight:
    flight = Flight(**overrides)
    flight.run(0.2)
    assert flight.arm().accepted
    assert flight.commander.takeoff(flight.now_us, 3.0).accepted
    assert flight.run(30.0, until=lambda f: f.commander.nav_state is NavState.HOLD)
    return flight


def stream(flight: Flight, target_of, seconds: float, rate_hz: float = 20.0, until=None) -> bool:
    """Step the flight, sending `target_of(flight)` at `rate_hz` and running the failsafe at 25 Hz."""
    period_us = int(1e6 / rate_hz)
    end_us = flight.now_us + int(seconds * 1e6)
    next_send_us = flight.now_us
    while flight.now_us < end_us:
        if target_of is not None and flight.now_us >= next_send_us:
            flight.commander.position_target(flight.now_us, target_of(flight))
            next_send_us += period_us
        if flight.now_us % COMMANDER_PERIOD_US == 0:
            flight.commander.check_failsafes(flight.now_us)
        flight.step()
        if until is not None and until(flight):
            return True
    return False


def position(north_m, east_m, down_m, yaw_rad=math.nan):
    return lambda f: PositionTarget(f.now_us, (north_m, east_m, down_m), yaw_rad=yaw_rad)


def test_offboard_is_refused_in_flight_without_a_stream_and_taken_with_one():
    flight = airborne_in_hold()
    refused = flight.commander.set_nav_mode(NavState.OFFBOARD, flight.now_us)
    assert not refused.accepted and refused.reason == NO_OFFBOARD_SIGNAL
    assert flight.commander.nav_state is NavState.HOLD
    stream(flight, position(0.0, 0.0, -3.0), 0.5)
    assert flight.commander.set_nav_mode(NavState.OFFBOARD, flight.now_us).accepted
    assert flight.commander.nav_state is NavState.OFFBOARD


def test_a_position_target_is_flown_to_and_held():
    flight = airborne_in_hold()
    stream(flight, position(4.0, -2.0, -5.0, yaw_rad=1.0), 0.5)
    assert flight.commander.set_nav_mode(NavState.OFFBOARD, flight.now_us).accepted
    stream(flight, position(4.0, -2.0, -5.0, yaw_rad=1.0), 10.0)
    north, east, down = flight.state.position_ned_m
    assert math.dist((north, east, down), (4.0, -2.0, -5.0)) < 0.05
    assert flight.state.yaw_rad == pytest.approx(1.0)
    assert flight.commander.target.position_ned_m == (4.0, -2.0, -5.0)


def test_a_velocity_target_moves_at_that_velocity_and_an_axis_left_out_holds():
    flight = airborne_in_hold()
    altitude_down_m = flight.state.position_ned_m[2]
    velocity = lambda f: PositionTarget(f.now_us, (math.nan, math.nan, altitude_down_m), (1.5, -0.5, math.nan))
    stream(flight, velocity, 0.5)
    assert flight.commander.set_nav_mode(NavState.OFFBOARD, flight.now_us).accepted
    stream(flight, velocity, 4.0)
    t0, p0 = flight.t_s, flight.state.position_ned_m
    stream(flight, velocity, 2.0)
    p1 = flight.state.position_ned_m
    assert (p1[0] - p0[0]) / (flight.t_s - t0) == pytest.approx(1.5, abs=0.02)
    assert (p1[1] - p0[1]) / (flight.t_s - t0) == pytest.approx(-0.5, abs=0.02)
    assert p1[2] == pytest.approx(altitude_down_m, abs=0.05)


def test_a_yaw_rate_target_turns_at_that_rate():
    flight = airborne_in_hold()
    here = flight.state.position_ned_m
    turning = lambda f: PositionTarget(f.now_us, here, yaw_rate_radps=0.5)
    stream(flight, turning, 0.5)
    assert flight.commander.set_nav_mode(NavState.OFFBOARD, flight.now_us).accepted
    yaw0, t0 = flight.state.yaw_rad, flight.t_s
    stream(flight, turning, 2.0)
    assert (flight.state.yaw_rad - yaw0) / (flight.t_s - t0) == pytest.approx(0.5, abs=0.03)


def test_arming_in_offboard_needs_the_stream_and_a_climbing_target_takes_off():
    flight = Flight()
    flight.run(0.2)
    assert flight.commander.set_nav_mode(NavState.OFFBOARD, flight.now_us).accepted  # disarmed: any mode
    refused = flight.arm()
    assert not refused.accepted and "offboard" in refused.reason
    stream(flight, position(0.0, 0.0, -2.0), 0.5)
    assert flight.arm().accepted
    stream(flight, position(0.0, 0.0, -2.0), 8.0)
    assert flight.state.position_ned_m[2] == pytest.approx(-2.0, abs=0.05)
    assert not flight.commander.landed


@pytest.mark.parametrize("action, fallback", [(0, NavState.RTL), (4, NavState.LAND), (5, NavState.HOLD)])
def test_a_stream_that_stops_gives_com_obl_rc_act_after_com_of_loss_t_and_offboard_again_when_it_returns(
        action, fallback):
    flight = airborne_in_hold(COM_OBL_RC_ACT=action, COM_OF_LOSS_T=1.0)
    target = position(2.0, 0.0, -3.0)
    stream(flight, target, 0.5)
    assert flight.commander.set_nav_mode(NavState.OFFBOARD, flight.now_us).accepted
    stream(flight, target, 2.0)
    last_target_s = flight.t_s - 0.05
    assert stream(flight, None, 3.0, until=lambda f: f.commander.nav_state is not NavState.OFFBOARD)
    assert flight.commander.nav_state is fallback
    # lost once no target came for COM_OF_LOSS_T, seen at the next failsafe cycle
    assert 1.0 <= flight.t_s - last_target_s <= 1.0 + 0.05 + COMMANDER_PERIOD_US * 1e-6
    assert any(isinstance(e, StatusText) and e.text.startswith("Failsafe activated") for e in flight.events)
    assert flight.commander.failsafe_active
    assert stream(flight, target, 1.0, until=lambda f: f.commander.nav_state is NavState.OFFBOARD)
    assert not flight.commander.failsafe_active


def test_offboard_loss_set_to_disarm_disarms():
    flight = airborne_in_hold(COM_OBL_RC_ACT=7)
    stream(flight, position(0.0, 0.0, -3.0), 0.5)
    assert flight.commander.set_nav_mode(NavState.OFFBOARD, flight.now_us).accepted
    assert stream(flight, None, 2.0, until=lambda f: not f.commander.armed)


def test_an_axis_a_later_target_leaves_out_holds_where_the_vehicle_was_not_where_offboard_began():
    # GIVEN Offboard entered at the takeoff point and flown 4 m north
    flight = airborne_in_hold()
    stream(flight, position(4.0, -2.0, -5.0), 0.5)
    assert flight.commander.set_nav_mode(NavState.OFFBOARD, flight.now_us).accepted
    stream(flight, position(4.0, -2.0, -5.0), 10.0)
    # WHEN the targets leave north out (PX4: a NaN position field is not controlled)
    stream(flight, position(math.nan, -2.0, -5.0), 5.0)
    # THEN north holds where the vehicle was when that target came, not at the entry point
    assert math.dist(flight.state.position_ned_m, (4.0, -2.0, -5.0)) < 0.05

