"""MAVLink forwarding between the vehicle's links, with PX4's rules (mavlink_main's forward_message
and the receiver's component_was_seen) and ArduPilot's (MAVLink_routing's check_and_forward).

The vehicle's MAVLink side (`MavlinkVehicle` and its `Link`) runs on an unstepped firmware, its
receive and transmit tasks called tick by tick on a fake housekeeping clock; the stations are UDP
sockets on loopback (`UdpGcs`): a GCS (QGC's ids) on one link, a MAVSDK app (245/190) on another, a
camera and a battery of the vehicle's own system (1/100, 1/180) on a third. Only heartbeats are
streamed, so what a station receives besides them was forwarded or answered.
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.mavlink.fake_gcs import UdpGcs
from firmware_sim.mavlink import outbound
from firmware_sim.mavlink.forwarding import MAX_COMPONENTS_SEEN
from tests.mavlink.forwarding_bench import Bench, CAMERA_IDS, HEARTBEATS_ONLY, MAVSDK_IDS, heartbeat


def command(target_system: int, target_component: int):
    return mavlink.MAVLink_command_long_message(target_system, target_component,
                                                mavlink.MAV_CMD_REQUEST_CAMERA_INFORMATION, 0, 1, 0, 0, 0, 0, 0, 0)


def battery(battery_id: int):
    return mavlink.MAVLink_battery_status_message(battery_id, mavlink.MAV_BATTERY_FUNCTION_ALL,
                                                  mavlink.MAV_BATTERY_TYPE_LION, 2600, [4000] * 4 + [65535] * 6,
                                                  -1, -1, -1, 80)


@pytest.fixture
def make_bench(monkeypatch):
    monkeypatch.setattr(outbound, "DEFAULT_RATES_HZ", HEARTBEATS_ONLY)
    benches = []

    def make(profile: str = "px4", forwarding=(True, True, True)) -> Bench:
        benches.append(Bench(profile, forwarding))
        return benches[-1]
    yield make
    for bench in benches:
        bench.close()


def packets(messages) -> list[bytes]:
    return [bytes(m.get_msgbuf()) for m in messages]


# ------------------------------------------------------------------ PX4
def test_px4_a_message_for_a_station_on_another_link_reaches_it_as_the_bytes_that_arrived(make_bench):
    bench = make_bench()
    # WHEN the camera sends a command to the MAVSDK app (system 245), signed with nothing, seq as it is
    sent = bench.send(bench.camera, command(*MAVSDK_IDS))
    got = bench.take_all()
    # THEN the app gets exactly that packet (same source ids, sequence and CRC), and nobody else does:
    # the GCS link has never heard from system 245, the camera's own link never gets its own back
    assert packets(got[bench.mavsdk]) == [sent]
    assert (got[bench.mavsdk][0].get_srcSystem(), got[bench.mavsdk][0].get_srcComponent()) == CAMERA_IDS
    assert got[bench.gcs] == [] and got[bench.battery] == [] and got[bench.camera] == []


def test_px4_a_message_only_for_this_autopilot_is_not_forwarded(make_bench):
    bench = make_bench()
    # WHEN the GCS sends a command to the autopilot itself (1/1)
    bench.send(bench.gcs, command(1, 1))
    got = bench.take_all()
    # THEN it stays here: the autopilot answers the GCS and nobody else sees the command
    assert [m.get_type() for m in got[bench.gcs]] == ["COMMAND_ACK"]
    assert got[bench.mavsdk] == [] and got[bench.camera] == [] and got[bench.battery] == []


def test_px4_a_command_to_every_component_of_this_system_reaches_the_links_that_heard_one(make_bench):
    bench = make_bench()
    # WHEN the GCS sends a command to system 1, component 0 (all of them)
    sent = bench.send(bench.gcs, command(1, 0))
    got = bench.take_all()
    # THEN the payload link, which heard components of system 1, gets it (both stations on it);
    # the MAVSDK app's link, which heard only system 245, does not
    assert packets(m for m in got[bench.camera] if m.get_type() == "COMMAND_LONG") == [sent]
    assert packets(m for m in got[bench.battery] if m.get_type() == "COMMAND_LONG") == [sent]
    assert [m.get_type() for m in got[bench.mavsdk]] == []


def test_px4_a_broadcast_goes_to_every_other_link_never_back_to_its_own(make_bench):
    bench = make_bench()
    # WHEN the battery broadcasts its status (no target) on the payload link
    sent = bench.send(bench.battery, battery(120))
    got = bench.take_all()
    # THEN the GCS and the app get it, the camera sharing the battery's link does not
    assert packets(got[bench.gcs]) == [sent] and packets(got[bench.mavsdk]) == [sent]
    assert got[bench.camera] == [] and got[bench.battery] == []


def test_px4_heartbeats_are_forwarded_as_with_mav_hb_forw_en_default(make_bench):
    bench = make_bench()
    sent = bench.send(bench.camera, heartbeat(mavlink.MAV_TYPE_CAMERA))
    got = bench.take_all()
    assert packets(got[bench.gcs]) == [sent] and packets(got[bench.mavsdk]) == [sent]


def test_px4_a_target_never_heard_on_any_link_goes_nowhere(make_bench):
    bench = make_bench()
    bench.send(bench.gcs, command(7, 1))
    assert all(messages == [] for messages in bench.take_all().values())


def test_px4_setup_signing_is_never_forwarded(make_bench):
    bench = make_bench()
    bench.send(bench.gcs, mavlink.MAVLink_setup_signing_message(245, 190, bytes(32), 1))
    got = bench.take_all()
    assert got[bench.mavsdk] == [] and got[bench.camera] == []


def test_px4_a_link_without_forwarding_neither_passes_on_nor_gets_what_others_pass_on(make_bench):
    bench = make_bench(forwarding=(True, False, True))  # the API link started without -f
    bench.send(bench.mavsdk, command(*CAMERA_IDS))
    assert bench.take_all()[bench.camera] == []
    sent = bench.send(bench.battery, battery(120))
    got = bench.take_all()
    assert packets(got[bench.gcs]) == [sent] and got[bench.mavsdk] == []


def test_px4_a_link_remembers_a_bounded_number_of_components(make_bench):
    bench = make_bench()
    # WHEN components 1, 2, ... of system 10 talk on the GCS link, one more than PX4 remembers
    # besides the GCS itself
    station = UdpGcs(10, 1)
    try:
        station.vehicle_address = bench.gcs.vehicle_address
        for component in range(1, MAX_COMPONENTS_SEEN + 1):
            station._encoder.srcComponent = component
            bench.send(station, heartbeat())
        bench.take_all()
        # THEN a command to the last one remembered crosses from the payload link, one to the
        # component heard after the table was full does not
        bench.send(bench.camera, command(10, MAX_COMPONENTS_SEEN - 1))
        bench.send(bench.camera, command(10, MAX_COMPONENTS_SEEN))
        assert [m.target_component for m in station.take("COMMAND_LONG")] == [MAX_COMPONENTS_SEEN - 1]
    finally:
        station.close()


# ------------------------------------------------------------------ ArduPilot
def test_ardupilot_a_heartbeat_goes_to_every_other_link_that_is_not_a_route_to_its_sender(make_bench):
    bench = make_bench("ardupilot")
    sent = bench.send(bench.camera, heartbeat(mavlink.MAV_TYPE_CAMERA))
    got = bench.take_all()
    assert packets(got[bench.gcs]) == [sent] and packets(got[bench.mavsdk]) == [sent]
    assert got[bench.battery] == []


def test_ardupilot_a_targeted_message_goes_only_to_the_link_of_its_route(make_bench):
    bench = make_bench("ardupilot")
    sent = bench.send(bench.gcs, command(*CAMERA_IDS))
    got = bench.take_all()
    assert packets(m for m in got[bench.camera] if m.get_type() == "COMMAND_LONG") == [sent]
    assert got[bench.mavsdk] == []


def test_ardupilot_a_message_for_another_system_goes_to_its_route_whatever_the_component(make_bench):
    bench = make_bench("ardupilot")
    # (the MAVSDK app was heard as 245/190; a command to 245/1 still goes its way: not our system)
    sent = bench.send(bench.camera, command(245, 1))
    got = bench.take_all()
    assert packets(got[bench.mavsdk]) == [sent] and got[bench.gcs] == []


def test_ardupilot_keeps_what_is_only_for_it_and_radio_status(make_bench):
    bench = make_bench("ardupilot")
    bench.send(bench.gcs, command(1, 1))
    bench.send(bench.camera, mavlink.MAVLink_radio_status_message(200, 190, 100, 30, 20, 0, 0))
    got = bench.take_all()
    assert [m.get_type() for m in got[bench.gcs]] == ["COMMAND_ACK"]
    assert got[bench.mavsdk] == [] and got[bench.camera] == []


def test_ardupilot_never_passes_on_its_own_messages_looped_back(make_bench):
    bench = make_bench("ardupilot")
    own = UdpGcs(1, 1)
    try:
        own.vehicle_address = bench.gcs.vehicle_address
        bench.send(own, battery(0))
        got = bench.take_all()
        assert got[bench.mavsdk] == [] and got[bench.camera] == []
    finally:
        own.close()


def test_ardupilot_broadcasts_go_to_every_link_with_a_route(make_bench):
    bench = make_bench("ardupilot")
    sent = bench.send(bench.battery, battery(120))
    got = bench.take_all()
    assert packets(got[bench.gcs]) == [sent] and packets(got[bench.mavsdk]) == [sent]
    assert got[bench.camera] == []
