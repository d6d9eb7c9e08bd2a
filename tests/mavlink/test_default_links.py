"""PX4 SITL's MAVLink links of an instance (px4-rc.mavlink), their stream tables, and a payload on
its own link reaching a MAVSDK app on the API link through the vehicle.

The links are bound at an instance whose ports are free (100 and up), never at instance 0's.
"""

from __future__ import annotations

import functools
import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.mavlink.fake_gcs import UdpGcs
from firmware_sim import sitl as sitl_module
from firmware_sim.mavlink import telemetry
from firmware_sim.mavlink.streams import (DEFAULT_RATES_HZ, NAMED_VALUES_PER_STREAM, PAYLOAD_DATA_RATE_BPS,
                                          packet_bytes)
from firmware_sim.mavlink.vehicle import MavlinkVehicle
from firmware_sim.runtime.clock import FakeClock
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig, build_link


HEARTBEAT_ID = mavlink.MAVLINK_MSG_ID_HEARTBEAT
GIMBAL_STATE_ID = mavlink.MAVLINK_MSG_ID_AUTOPILOT_STATE_FOR_GIMBAL_DEVICE


def ports_free(ports, kind=socket.SOCK_DGRAM) -> bool:
    probes = []
    try:
        for port in ports:
            probe = socket.socket(socket.AF_INET, kind)
            probes.append(probe)
            probe.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        for probe in probes:
            probe.close()


def local_ports(instance: int) -> tuple[int, ...]:
    """PX4 SITL's local ports of `instance`: GCS, API (offboard), payload, gimbal."""
    return 18570 + instance, 14580 + instance, 14280 + instance, 13030 + instance


@pytest.fixture
def instance() -> int:
    for candidate in range(100, 250):
        if ports_free(local_ports(candidate)):
            return candidate
    pytest.skip("no instance in 100..249 with its four ports free")


def layout(link, kinds) -> list:
    return [(e.name, e.local_address, e.remote, kinds[e], e.forwarding) for e in link.endpoints]


def test_the_px4_profile_opens_px4_sitls_four_links_each_forwarding(instance):
    link, kinds = build_link(LinkConfig(instance))
    try:
        gcs, api, payload, gimbal = local_ports(instance)
        assert layout(link, kinds) == [
            ("gcs", ("127.0.0.1", gcs), ("127.0.0.1", 14550), "gcs", True),
            ("api", ("127.0.0.1", api), ("127.0.0.1", 14540 + instance), "api", True),
            ("payload", ("127.0.0.1", payload), ("127.0.0.1", 14030 + instance), "payload", True),
            ("gimbal", ("127.0.0.1", gimbal), ("127.0.0.1", 13280 + instance), "gimbal", True)]
    finally:
        link.close()


def test_links_asked_for_do_not_forward_under_px4_and_no_default_links_drops_all_four(instance):
    listen = ("127.0.0.1", local_ports(instance)[0])  # a free port, not a default one at this instance
    link, kinds = build_link(LinkConfig(instance, default_links=False, listen=(listen,)))
    try:
        assert layout(link, kinds) == [("listen1", listen, None, "gcs", False)]
    finally:
        link.close()


def test_the_ardupilot_profile_has_no_onboard_links_and_routes_on_every_link(instance):
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        tcp_port = probe.getsockname()[1]
    link, kinds = build_link(LinkConfig(instance, profile="ardupilot", tcp=(tcp_port,)))
    try:
        assert [(e.name, e.forwarding) for e in link.endpoints] == [("gcs", True), ("api", True), ("tcp1", True)]
    finally:
        link.close()


def test_the_payload_link_streams_px4s_onboard_set_within_its_4000_bytes_a_second():
    onboard, payload = DEFAULT_RATES_HZ["api"], DEFAULT_RATES_HZ["payload"]
    assert payload[HEARTBEAT_ID] == onboard[HEARTBEAT_ID] == 1.0  # a constant-rate stream
    ratios = {payload[m] / onboard[m] for m in onboard if m != HEARTBEAT_ID and onboard[m] > 0}
    assert len({round(r, 12) for r in ratios}) == 1 and 0.05 <= ratios.pop() < 1.0  # one factor for all
    assert sum(packet_bytes(m) * hz for m, hz in payload.items()) == pytest.approx(PAYLOAD_DATA_RATE_BPS)
    assert NAMED_VALUES_PER_STREAM == len(telemetry.NAMED_VALUES)


def test_the_gimbal_link_streams_px4s_gimbal_mode():
    on = {m: hz for m, hz in DEFAULT_RATES_HZ["gimbal"].items() if hz > 0}
    assert on == {HEARTBEAT_ID: 1.0, GIMBAL_STATE_ID: 20.0}
    assert DEFAULT_RATES_HZ["gimbal"].keys() >= DEFAULT_RATES_HZ["api"].keys()  # the others on request


def test_a_battery_on_the_payload_port_reaches_the_api_link_forwarded_and_as_the_autopilots(instance, monkeypatch):
    # GIVEN a lockstep vehicle at `instance` (housekeeping on a fake wall clock), a MAVSDK app on its
    # API port, a smart battery of its system (component 180) on its payload port and a gimbal on
    # its gimbal port
    wall = FakeClock()
    monkeypatch.setattr(sitl_module, "MavlinkVehicle",
                        functools.partial(MavlinkVehicle, housekeeping_clock_us=wall.now_us))
    sitl = Sitl(SitlConfig(timing="lockstep", seed=1, link=LinkConfig(instance)))
    gcs, api, payload, gimbal_port = local_ports(instance)
    system_id = instance + 1
    app, pack, gimbal = UdpGcs(245, 190), UdpGcs(system_id, 180), UdpGcs(system_id, mavlink.MAV_COMP_ID_GIMBAL)
    try:
        for station, port in ((app, api), (pack, payload), (gimbal, gimbal_port)):
            station.vehicle_address = ("127.0.0.1", port)
            station.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, 0, 0, 0, 0, 3))
        sitl.run_for(0.1)
        wall.advance_us(100_000)
        # WHEN the battery reports itself
        pack.send(mavlink.MAVLink_battery_status_message(120, mavlink.MAV_BATTERY_FUNCTION_ALL,
                                                         mavlink.MAV_BATTERY_TYPE_LION, 2600, [4000] * 4 + [65535] * 6,
                                                         -1, -1, -1, 80))
        got, states = [], []
        for _ in range(30):  # 3 s: BATTERY_STATUS streams at 0.5 Hz on the API link
            sitl.run_for(0.1)
            wall.advance_us(100_000)
            got += app.take("BATTERY_STATUS")  # read as it comes: the socket's buffer holds less than 3 s
            states += gimbal.take("AUTOPILOT_STATE_FOR_GIMBAL_DEVICE")
        # THEN the app gets the battery's own message, forwarded, and the autopilot's report of it
        assert {(m.get_srcComponent(), m.id, m.temperature) for m in got} >= {(180, 120, 2600), (1, 120, 2600)}
        assert any((m.get_srcComponent(), m.id) == (1, 0) for m in got)  # and of its own battery
        # AND the gimbal got the autopilot's state at 20 Hz, on the ground
        assert 55 <= len(states) <= 65
        assert states[-1].landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
        assert sum(q * q for q in states[-1].q) == pytest.approx(1.0)
    finally:
        for station in (app, pack, gimbal):
            station.close()
        sitl.close()
