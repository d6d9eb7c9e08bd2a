"""Two ground stations on one vehicle at once: missions and parameters from both.

The whole MAVLink side of a vehicle (`MavlinkVehicle` and its `Link`) runs here on an unstepped
firmware, its receive and transmit tasks called tick by tick, its housekeeping clock a fake that
the test moves on, so time-outs take no real time. The ground stations are two UDP sockets on
loopback (`UdpGcs`) with QGC's ids (255/190) and MAVSDK's (245/190), either on two links of their
own (PX4's GCS and API links, two MAVLink instances on PX4) or both on one. What is refused is
refused as the profile's autopilot refuses it (firmware_sim/mavlink/mission.py, "Two ground
stations"); what is stored is compared item by item, float32 bit for bit, with what was sent.
"""

from __future__ import annotations

import random
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.mavlink.fake_gcs import UdpGcs
from firmware_sim.mavlink import outbound
from firmware_sim.mavlink.link import Link, UdpEndpoint
from firmware_sim.mavlink.mission import TRANSFER_TIMEOUT_US
from firmware_sim.mavlink.params import (HAS_PARAM_ERROR, PARAM_INTERVAL_US, int32_as_float_bytes,
                                         int32_from_float_bytes)
from firmware_sim.mavlink.profiles import PROFILES
from firmware_sim.mavlink.vehicle import MavlinkVehicle
from firmware_sim.runtime.clock import FakeClock
from firmware_sim.sitl import Sitl, SitlConfig
from slidequad_fc.params import ParamKind
from tests.mavlink.mission_bench import (ACCEPTED, MISSION, ack_message, count_message, flight_plan, item_int_message,
                                         message_fields, request_int_message, request_list_message, stored_fields,
                                         waypoints)


TICK_US = 4_000  # the MAVLink tasks' period
QGC_IDS, MAVSDK_IDS = (255, 190), (245, 190)
HEARTBEATS_ONLY = {"gcs": {mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0}, "api": {mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0}}
TRANSFER_TYPES = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT")
BUSY = {"px4": mavlink.MAV_MISSION_ERROR, "ardupilot": mavlink.MAV_MISSION_DENIED}  # a second uploader's answer
LAYOUTS = ("two links", "one link")


class Bench:
    """One vehicle (system 1) and two ground stations A (QGC's ids) and B (MAVSDK's)."""

    def __init__(self, profile: str = "px4", layout: str = "two links"):
        self.sitl = Sitl(SitlConfig(timing="lockstep"))
        self.wall = FakeClock(start_us=7_000_000_000)
        self.sim_us = 0
        self.a, self.b = UdpGcs(*QGC_IDS), UdpGcs(*MAVSDK_IDS)
        endpoints = [UdpEndpoint("gcs", ("127.0.0.1", 0), 1, 1, remote=self.a.address)]
        if layout == "two links":
            endpoints.append(UdpEndpoint("api", ("127.0.0.1", 0), 1, 1, remote=self.b.address))
        link = Link(endpoints)
        kinds = dict(zip(link.endpoints, ("gcs", "api")))
        self.vehicle = MavlinkVehicle(self.sitl.firmware, link, kinds, PROFILES[profile], 1,
                                      housekeeping_clock_us=self.wall.now_us)
        self.missions, self.params = self.sitl.firmware.missions, self.sitl.firmware.store
        self._rx, self._tx = (task.run for task in self.vehicle.tasks())
        self.tick()  # the vehicle's first heartbeats: the stations learn its addresses
        self.a.collect()
        self.b.collect()
        if layout == "one link":
            self.b.vehicle_address = self.a.vehicle_address
        for gcs in (self.a, self.b):  # each becomes a peer of its link
            gcs.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
        self.tick()
        for gcs in (self.a, self.b):
            gcs.take()

    def tick(self, count: int = 1) -> None:
        for _ in range(count):
            self.sim_us += TICK_US
            self.wall.advance_us(TICK_US)
            self._rx(self.sim_us)
            self._tx(self.sim_us)

    def run_for(self, duration_us: int) -> None:
        self.tick(-(-duration_us // TICK_US))

    def close(self) -> None:
        self.vehicle.close()
        self.sitl.close()
        self.a.close()
        self.b.close()


@pytest.fixture
def make_bench(monkeypatch):
    monkeypatch.setattr(outbound, "DEFAULT_RATES_HZ", HEARTBEATS_ONLY)  # no telemetry to read past
    benches = []

    def make(profile: str = "px4", layout: str = "two links") -> Bench:
        benches.append(Bench(profile, layout))
        return benches[-1]
    yield make
    for bench in benches:
        bench.close()


def transfer(gcs: UdpGcs) -> list:
    """The mission-transfer messages that reached `gcs` since it last looked; each must be its own."""
    messages = gcs.take(*TRANSFER_TYPES)
    for msg in messages:
        assert (msg.target_system, msg.target_component) == (gcs.system_id, gcs.component_id), msg
    return messages


def one(gcs: UdpGcs, type_name: str):
    (msg,) = transfer(gcs)
    assert msg.get_type() == type_name, msg
    return msg


def exchange(bench: Bench, gcs: UdpGcs, message, type_name: str):
    """Send, let the vehicle take it in, return its one answer of `type_name`."""
    gcs.send(message)
    bench.tick()
    return one(gcs, type_name)


def upload(bench: Bench, gcs: UdpGcs, plan) -> object:
    """A GCS's whole upload on a perfect link: count, answer each request; the final MISSION_ACK."""
    answer = exchange(bench, gcs, count_message(len(plan)), "MISSION_REQUEST_INT")
    while answer.get_type() == "MISSION_REQUEST_INT":
        gcs.send(item_int_message(plan[answer.seq]))
        bench.tick()
        (answer,) = transfer(gcs)
    return answer


def download(bench: Bench, gcs: UdpGcs) -> list:
    """A GCS's whole download: count, each item in order, its ACK; the items received."""
    count = exchange(bench, gcs, request_list_message(), "MISSION_COUNT").count
    items = [exchange(bench, gcs, request_int_message(seq), "MISSION_ITEM_INT") for seq in range(count)]
    gcs.send(ack_message(ACCEPTED))
    bench.tick()
    return items


def assert_stored(bench: Bench, plan) -> None:
    """The vehicle's plan is `plan`, item for item, float32 bit for bit."""
    stored = bench.missions.mission().items
    assert [it.seq for it in stored] == [it.seq for it in plan]
    assert [stored_fields(it) for it in stored] == [stored_fields(it) for it in plan]


def texts(gcs: UdpGcs) -> list[str]:
    return [msg.text for msg in gcs.take("STATUSTEXT")]


# --- two uploads ---------------------------------------------------------------------------------

@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_of_two_simultaneous_uploads_the_second_is_refused_and_the_first_is_stored_intact(make_bench, profile,
                                                                                          layout):
    bench = make_bench(profile, layout)
    plan_a, plan_b = flight_plan(), waypoints(3, z=99.0)
    # GIVEN A has started an upload and been asked for item 0
    assert exchange(bench, bench.a, count_message(len(plan_a)), "MISSION_REQUEST_INT").seq == 0
    # WHEN B starts one of its own
    refusal = exchange(bench, bench.b, count_message(len(plan_b)), "MISSION_ACK")
    # THEN B is refused with the code of the profile's autopilot (PX4 ERROR, ArduPilot DENIED), told
    # why, and A hears nothing of it
    assert (refusal.type, refusal.mission_type) == (BUSY[profile], MISSION)
    assert texts(bench.b) == ["Mission upload in progress with another GCS"]
    assert transfer(bench.a) == [] and texts(bench.a) == []
    # AND B's client giving up with OPERATION_CANCELLED (MAVSDK sends it) cancels nothing of A's
    bench.b.send(ack_message(mavlink.MAV_MISSION_OPERATION_CANCELLED))
    bench.tick()
    assert transfer(bench.b) == [] and bench.vehicle.mission_server.upload_in_progress
    # WHEN A sends item 0 and, in the same tick, B sends the item A is to send next
    bench.a.send(item_int_message(plan_a[0]))
    bench.b.send(item_int_message(plan_b[1]))
    bench.tick()
    # THEN B's item is refused the same way and A is asked for item 1: B's item was not taken
    assert one(bench.b, "MISSION_ACK").type == BUSY[profile]
    assert one(bench.a, "MISSION_REQUEST_INT").seq == 1
    # WHEN A answers the rest
    for it in plan_a[1:]:
        bench.a.send(item_int_message(it))
        bench.tick()
    final = transfer(bench.a)[-1]
    # THEN A's plan is committed exactly as A sent it
    assert (final.get_type(), final.type) == ("MISSION_ACK", ACCEPTED)
    assert_stored(bench, plan_a)
    # AND B's retry afterwards goes through and replaces it
    assert upload(bench, bench.b, plan_b).type == ACCEPTED
    assert_stored(bench, plan_b)


# --- a ground station that disappears ------------------------------------------------------------------

@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_a_gcs_that_disappears_mid_upload_is_given_up_the_old_plan_kept_and_the_next_upload_works(make_bench,
                                                                                                   profile):
    bench = make_bench(profile)
    old_plan, plan_b = waypoints(3, z=20.0), waypoints(2, z=40.0)
    assert upload(bench, bench.a, old_plan).type == ACCEPTED
    old = bench.missions.mission()
    # GIVEN A starts a new 5-item upload, sends two items and falls silent
    new_plan = waypoints(5, z=30.0)
    exchange(bench, bench.a, count_message(5), "MISSION_REQUEST_INT")
    for it in new_plan[:2]:
        bench.a.send(item_int_message(it))
        bench.tick()
    bench.a.take()
    last_progress_us = bench.wall.now_us()
    # WHEN B tries to upload every second until just before the timeout
    refusals = []
    while bench.wall.now_us() + 1_000_000 < last_progress_us + TRANSFER_TIMEOUT_US:
        refusals.append(exchange(bench, bench.b, count_message(len(plan_b)), "MISSION_ACK").type)
        bench.run_for(1_000_000 - TICK_US)
    # THEN each try is refused, and A alone is re-asked for item 2, the old plan still in place
    assert refusals == [BUSY[profile]] * 4
    requests = transfer(bench.a)
    assert requests and {(m.get_type(), m.seq) for m in requests} == {("MISSION_REQUEST_INT", 2)}
    assert bench.missions.mission() is old
    # WHEN the timeout passes, counted from A's last item: B's tries did not keep the upload alive
    bench.run_for(last_progress_us + TRANSFER_TIMEOUT_US - bench.wall.now_us())
    # THEN A is told the upload was cancelled, at its own address, and why
    cancelled = [m for m in transfer(bench.a) if m.get_type() == "MISSION_ACK"]
    assert [m.type for m in cancelled] == [mavlink.MAV_MISSION_OPERATION_CANCELLED]
    assert "Mission upload timed out" in texts(bench.a)
    assert transfer(bench.b) == []
    # AND the old plan is untouched, and B's upload now goes through
    assert bench.missions.mission() is old
    assert_stored(bench, old_plan)
    texts(bench.b)
    assert upload(bench, bench.b, plan_b).type == ACCEPTED
    assert_stored(bench, plan_b)
    # AND A coming back to send its next item gets the error for an item with no upload of its own
    assert exchange(bench, bench.a, item_int_message(new_plan[2]), "MISSION_ACK").type == mavlink.MAV_MISSION_ERROR
    assert_stored(bench, plan_b)


# --- a download, a clear, other mission types, during an upload ------------------------------------------

def test_under_px4_a_download_during_another_gcs_upload_gets_the_stored_plan(make_bench):
    bench = make_bench("px4")
    old_plan, new_plan = waypoints(3, z=20.0), waypoints(2, z=30.0)
    assert upload(bench, bench.a, old_plan).type == ACCEPTED
    # GIVEN A is half-way through uploading a new plan
    exchange(bench, bench.a, count_message(len(new_plan)), "MISSION_REQUEST_INT")
    bench.a.send(item_int_message(new_plan[0]))
    bench.tick()
    assert one(bench.a, "MISSION_REQUEST_INT").seq == 1
    # WHEN B downloads THEN it gets the stored plan, complete and exact (PX4 serves it from the
    # buffer the upload does not write)
    downloaded = download(bench, bench.b)
    assert [message_fields(m) for m in downloaded] == [stored_fields(it) for it in old_plan]
    # AND A's upload was not disturbed: it completes and commits its plan
    assert transfer(bench.a) == []
    bench.a.send(item_int_message(new_plan[1]))
    bench.tick()
    assert one(bench.a, "MISSION_ACK").type == ACCEPTED
    assert_stored(bench, new_plan)
    # AND B's next download is the new plan
    assert [message_fields(m) for m in download(bench, bench.b)] == [stored_fields(it) for it in new_plan]


def test_under_ardupilot_a_download_during_another_gcs_upload_is_denied_until_it_ends(make_bench):
    bench = make_bench("ardupilot")
    old_plan, new_plan = waypoints(3, z=20.0), waypoints(2, z=30.0)
    assert upload(bench, bench.a, old_plan).type == ACCEPTED
    # GIVEN A is uploading a new plan
    exchange(bench, bench.a, count_message(len(new_plan)), "MISSION_REQUEST_INT")
    # WHEN B asks for the list, or for an item THEN it is denied (ArduPilot: "someone is uploading a
    # mission; reject fetching of points until done or timeout")
    for request in (request_list_message(), request_int_message(0)):
        refusal = exchange(bench, bench.b, request, "MISSION_ACK")
        assert (refusal.type, refusal.mission_type) == (mavlink.MAV_MISSION_DENIED, MISSION)
    assert transfer(bench.a) == []
    # WHEN A's upload ends THEN B downloads the new plan
    for it in new_plan:
        bench.a.send(item_int_message(it))
        bench.tick()
    assert transfer(bench.a)[-1].type == ACCEPTED
    assert [message_fields(m) for m in download(bench, bench.b)] == [stored_fields(it) for it in new_plan]


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_clear_all_from_another_gcs_during_an_upload_is_refused_and_the_upload_completes(make_bench, profile):
    bench = make_bench(profile)
    old_plan, new_plan = waypoints(3, z=20.0), waypoints(2, z=30.0)
    assert upload(bench, bench.a, old_plan).type == ACCEPTED
    # GIVEN A is uploading
    exchange(bench, bench.a, count_message(len(new_plan)), "MISSION_REQUEST_INT")
    # WHEN B clears the mission THEN it gets MAV_MISSION_ERROR and the stored plan stays
    clear = mavlink.MAVLink_mission_clear_all_message(1, 1, MISSION)
    assert exchange(bench, bench.b, clear, "MISSION_ACK").type == mavlink.MAV_MISSION_ERROR
    assert_stored(bench, old_plan)
    # AND A's upload completes with A's plan
    for it in new_plan:
        bench.a.send(item_int_message(it))
        bench.tick()
    assert transfer(bench.a)[-1].type == ACCEPTED
    assert_stored(bench, new_plan)
    # AND B's clear now goes through
    assert exchange(bench, bench.b, clear, "MISSION_ACK").type == ACCEPTED
    assert bench.missions.mission().items == ()


@pytest.mark.parametrize("mission_type", [mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_RALLY])
def test_a_fence_or_rally_upload_during_a_mission_upload_is_refused_and_the_mission_upload_goes_on(
        make_bench, mission_type):
    bench = make_bench()
    plan = waypoints(2)
    exchange(bench, bench.a, count_message(len(plan)), "MISSION_REQUEST_INT")
    # WHEN B uploads a geofence or rally points meanwhile THEN it is refused as another upload
    # would be (one upload at a time for the whole vehicle: PX4's single transfer)
    refusal = exchange(bench, bench.b, count_message(3, mission_type), "MISSION_ACK")
    assert (refusal.type, refusal.mission_type) == (BUSY["px4"], mission_type)
    # AND A's mission upload completes
    for it in plan:
        bench.a.send(item_int_message(it))
        bench.tick()
    assert transfer(bench.a)[-1].type == ACCEPTED
    assert_stored(bench, plan)


# --- parameters ------------------------------------------------------------------------------------------

def f32(value: float) -> bytes:
    return struct.pack("<f", value)


class ParamView:
    """What a GCS believes the vehicle holds: every PARAM_VALUE it received, the latest winning."""

    def __init__(self, gcs: UdpGcs):
        self.gcs = gcs
        self.values: dict[str, float] = {}
        self.seen: list[tuple[str, float]] = []

    def update(self) -> None:
        for msg in self.gcs.take("PARAM_VALUE"):
            value = msg.param_value
            if msg.param_type == mavlink.MAV_PARAM_TYPE_INT32:  # the px4 profile: bytewise
                value = int32_from_float_bytes(value)
            self.values[msg.param_id] = value
            self.seen.append((msg.param_id, value))

    def set(self, name: str, value: float, integer: bool = False) -> None:
        wire, param_type = ((int32_as_float_bytes(value), mavlink.MAV_PARAM_TYPE_INT32) if integer
                            else (value, mavlink.MAV_PARAM_TYPE_REAL32))
        self.gcs.send(mavlink.MAVLink_param_set_message(1, 1, name.encode("ascii"), wire, param_type))


def vehicle_values(bench: Bench) -> dict[str, bytes]:
    return {definition.name: f32(bench.params.get(definition.name)) for definition in bench.params}


ANNOUNCED_US = 3 * TICK_US  # PX4 announces a change 5 ms after its parameter server notices it


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("profile, heard_at_once", [("px4", ([2.5], [])), ("ardupilot", ([2.5], [2.5]))])
def test_a_parameter_set_by_either_gcs_reaches_both_and_the_last_writer_wins(make_bench, layout, profile,
                                                                              heard_at_once):
    bench = make_bench(profile=profile, layout=layout)
    view_a, view_b = ParamView(bench.a), ParamView(bench.b)
    # WHEN A sets a gain THEN A has the echo at once; so has B under ArduPilot (a broadcast echo),
    # not under PX4 (the answer goes on the writer's link)
    view_a.set("MPC_XY_P", 2.5)
    bench.tick()
    for view, values in zip((view_a, view_b), heard_at_once):
        view.update()
        assert view.seen == [("MPC_XY_P", value) for value in values]
    # AND then B has it too without having asked (PX4: announced to every link 5 ms after the
    # change, A hearing it a second time)
    bench.run_for(ANNOUNCED_US)
    for view, times in zip((view_a, view_b), {"px4": (2, 1), "ardupilot": (1, 1)}[profile]):
        view.update()
        assert view.seen == [("MPC_XY_P", 2.5)] * times
    # WHEN B then sets it to another value THEN both see that, and the vehicle holds it
    view_b.set("MPC_XY_P", 3.0)
    bench.run_for(ANNOUNCED_US)
    for view in (view_a, view_b):
        view.update()
        assert view.seen[-1] == ("MPC_XY_P", 3.0)
    assert bench.params.get("MPC_XY_P") == 3.0
    # WHEN both set it in the same tick THEN both hear the last of the two last, and it is what the
    # vehicle holds: neither GCS is left with a stale value
    view_a.set("MPC_XY_P", 4.0)
    view_b.set("MPC_XY_P", 5.0)
    bench.run_for(ANNOUNCED_US)
    for view in (view_a, view_b):
        view.update()
    assert {v for _, v in view_a.seen[-2:]} | {v for _, v in view_b.seen[-2:]} == {4.0, 5.0}
    assert view_a.seen[-1] == view_b.seen[-1] == ("MPC_XY_P", bench.params.get("MPC_XY_P"))
    # WHEN one sets a value out of range THEN both hold the value kept
    view_b.set("MPC_XY_P", 1e6)
    bench.run_for(ANNOUNCED_US)
    for view in (view_a, view_b):
        view.update()
        assert view.values["MPC_XY_P"] == bench.params.get("MPC_XY_P")
    # AND the error, where the dialect has PARAM_ERROR, goes to B alone
    assert len(bench.b.take("PARAM_ERROR")) == int(HAS_PARAM_ERROR)
    assert bench.a.take("PARAM_ERROR") == []


def test_a_list_by_one_gcs_while_the_other_sets_leaves_both_with_the_vehicle_values(make_bench):
    bench = make_bench()
    view_a, view_b = ParamView(bench.a), ParamView(bench.b)
    names = [definition.name for definition in bench.params]
    rng = random.Random(12)
    # GIVEN B lists every parameter, and A fetches the list too once B's is half done
    bench.b.send(mavlink.MAVLink_param_request_list_message(1, 0))
    # WHEN A meanwhile sets 20 parameters, to values in their range, at random moments and indices
    # (some the list has sent B already, some it has yet to send)
    list_us = len(names) * PARAM_INTERVAL_US
    set_at = sorted(rng.sample(range(0, list_us, TICK_US), 20))
    written = {}
    tick_us = 0
    while tick_us < 2 * list_us:
        if tick_us in set_at:
            definition = bench.params.definition(rng.choice(names))
            value = definition.min_value + (definition.max_value - definition.min_value) * rng.randint(1, 7) / 8
            integer = definition.kind is ParamKind.INT32
            value = round(value) if integer else value
            view_a.set(definition.name, value, integer)
            written[definition.name] = value
        if tick_us <= list_us // 2 < tick_us + TICK_US:
            bench.a.send(mavlink.MAVLink_param_request_list_message(1, 0))
        bench.tick()
        tick_us += TICK_US
        view_a.update()
        view_b.update()
    # THEN both hold every parameter, and exactly the value the vehicle holds
    expected = vehicle_values(bench)
    for view in (view_a, view_b):
        assert {name: f32(value) for name, value in view.values.items()} == expected
    # AND that is what A last wrote, where it wrote
    assert {name: expected[name] for name in written} == {name: f32(value) for name, value in written.items()}
