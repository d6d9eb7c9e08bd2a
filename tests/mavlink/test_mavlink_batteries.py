"""Batteries reported by other components of the vehicle's system, as PX4 takes them (batteries.py).

The bench of forwarding_bench.py (a GCS, a MAVSDK app and, on the payload link, a smart battery 1/180),
with the vehicle's own battery published once and only HEARTBEAT and BATTERY_STATUS streamed, at
1 Hz. What the MAVSDK app reads from component 1 is what PX4's BATTERY_STATUS stream would send.
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.mavlink.fake_gcs import UdpGcs
from firmware_sim.mavlink import outbound
from firmware_sim.mavlink.batteries import MAX_INSTANCES, ONBOARD_BATTERIES, STALE_US
from tests.mavlink.forwarding_bench import Bench, TICK_US


STREAMS = {kind: {mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0, mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0}
           for kind in ("gcs", "api", "payload")}
SECOND_TICKS = 1_000_000 // TICK_US
UNKNOWN_TEMPERATURE = 32767
CELLS = [4000] * 4 + [65535] * 6


def report(battery_id: int, function=mavlink.MAV_BATTERY_FUNCTION_ALL, temperature=2600, remaining=80):
    return mavlink.MAVLink_battery_status_message(battery_id, function, mavlink.MAV_BATTERY_TYPE_LION, temperature,
                                                  CELLS, 150, 420, 9000, remaining, 600,
                                                  mavlink.MAV_BATTERY_CHARGE_STATE_OK, [0, 0, 0, 0], 0, 0)


@pytest.fixture
def make_bench(monkeypatch):
    monkeypatch.setattr(outbound, "DEFAULT_RATES_HZ", STREAMS)
    benches = []

    def make(profile: str = "px4") -> Bench:
        bench = Bench(profile)
        bench.sitl.run_for(0.2)  # the power module's first samples: the vehicle's own battery
        benches.append(bench)
        return bench
    yield make
    for bench in benches:
        bench.close()


def reported(bench: Bench, seconds: float = 1.2) -> dict:
    """The autopilot's BATTERY_STATUS (component 1) the MAVSDK app got over `seconds`, by battery id."""
    bench.take_all()
    bench.tick(int(seconds * SECOND_TICKS))
    return {m.id: m for m in bench.mavsdk.take("BATTERY_STATUS") if (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)}


def test_batteries_of_other_components_are_reported_by_the_autopilot_with_their_ids_payload_excepted(make_bench):
    bench = make_bench()
    # WHEN the battery component reports a payload battery, then two others (one without a temperature)
    for message in (report(122, mavlink.MAV_BATTERY_FUNCTION_PAYLOAD, remaining=0), report(120),
                    report(121, temperature=UNKNOWN_TEMPERATURE)):
        bench.send(bench.battery, message)
    # THEN the autopilot reports its own battery (id 0) and the two, keeping their ids and what
    # they said, as a battery of all functions; never the payload's
    batteries = reported(bench)
    assert sorted(batteries) == [0, 120, 121]
    b120, b121 = batteries[120], batteries[121]
    assert (b120.temperature, b121.temperature) == (2600, UNKNOWN_TEMPERATURE)
    assert list(b120.voltages) == CELLS and b120.battery_remaining == 80
    assert (b120.current_battery, b120.current_consumed, b120.time_remaining) == (150, 420, 600)
    assert b120.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_OK
    assert (b120.battery_function, b120.type, b120.energy_consumed) == (
        mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, -1)  # PX4's stream says so of every battery


def test_the_battery_instances_are_limited_and_a_payload_battery_takes_none(make_bench):
    bench = make_bench()
    slots = MAX_INSTANCES - ONBOARD_BATTERIES
    # WHEN a payload battery comes first, then one battery more than there are instances left
    bench.send(bench.battery, report(99, mavlink.MAV_BATTERY_FUNCTION_PAYLOAD))
    for battery_id in range(120, 120 + slots + 1):
        bench.send(bench.battery, report(battery_id))
    # THEN the first `slots` are reported (the payload battery took no instance); the last is not,
    # nor after the others go silent (an instance, once given, is kept)
    assert sorted(reported(bench)) == [0, *range(120, 120 + slots)]
    bench.tick(int(STALE_US / TICK_US) + 1)
    bench.send(bench.battery, report(120 + slots))
    assert sorted(reported(bench)) == [0, *range(120, 120 + slots)]


def test_reports_not_from_another_component_of_this_system_are_ignored(make_bench):
    bench = make_bench()
    other_system, autopilot = UdpGcs(2, 180), UdpGcs(1, 1)
    try:
        for station in (other_system, autopilot):
            station.vehicle_address = bench.camera.vehicle_address
            bench.send(station, report(130))
        bench.send(bench.battery, report(255))  # no id to keep
        assert sorted(reported(bench)) == [0]
    finally:
        other_system.close()
        autopilot.close()


def test_a_battery_silent_for_five_seconds_is_reported_unhealthy_until_it_reports_again(make_bench):
    bench = make_bench()
    bench.send(bench.battery, report(120))
    bench.tick(int(STALE_US / TICK_US) - SECOND_TICKS * 2)
    assert reported(bench)[120].charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_OK
    assert reported(bench, 2.0)[120].charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_UNHEALTHY
    bench.send(bench.battery, report(120))
    assert reported(bench)[120].charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_OK


def test_stopping_and_restarting_the_stream_reports_every_battery_again(make_bench):
    bench = make_bench()

    def set_interval(interval_us: float) -> None:
        bench.send(bench.mavsdk, mavlink.MAVLink_command_long_message(
            1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, interval_us,
            0, 0, 0, 0, 0))
        (ack,) = bench.mavsdk.take("COMMAND_ACK")
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    # WHEN the app stops the stream (-1), the batteries report meanwhile (their own messages still
    # reach it, forwarded), and it asks for the default back (0)
    set_interval(-1)
    for battery_id in (120, 121):
        bench.send(bench.battery, report(battery_id))
    forwarded = {m.id for m in bench.mavsdk.take("BATTERY_STATUS") if m.get_srcComponent() == 180}
    assert forwarded == {120, 121} and reported(bench, 3.0) == {}
    set_interval(0)
    # THEN the first report after the restart carries every battery, its own first
    bench.tick()
    first = [m.id for m in bench.mavsdk.take("BATTERY_STATUS") if m.get_srcComponent() == 1]
    assert first == [0, 120, 121]


def test_the_ardupilot_profile_does_not_take_batteries_from_other_components(make_bench):
    bench = make_bench("ardupilot")
    bench.send(bench.battery, report(120))
    assert sorted(reported(bench)) == [0]
