"""MISSION_WRITE_PARTIAL_LIST: ArduPilot's partial write of a plan, and PX4 ignoring the message.

The server is built with the options of the real profiles (firmware_sim/mavlink/profiles.py), on
the fake clock and through the real encoder and decoder of mission_bench.py. What is
asserted is ArduPilot's MissionItemProtocol: the range start..end inclusive against the stored
count (end = count appends), MAV_MISSION_ERROR for a bad one, DENIED while anything uploads, the
items requested one by one from start, only those replaced, one ACK at the end; flight plan and
rally items stored as they arrive, the fence staged and written whole; the result saved to the
state file as a whole upload's is (one lockstep vehicle over UDP loopback). PX4's mission manager
has no case for the message: no answer, nothing changed.
"""

from __future__ import annotations

import dataclasses
import functools
import random

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim import sitl as sitl_module
from firmware_sim.mavlink.profiles import PROFILES as AUTOPILOTS
from firmware_sim.mavlink.vehicle import MavlinkVehicle
from firmware_sim.runtime.clock import FakeClock
from firmware_sim.runtime.state_file import VehicleStateFile
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig
from slidequad_fc.mission_items import MissionItem, MissionStore
from slidequad_fc.params import ParamStore
from slidequad_fc.plan_checks import ARDUPILOT_RULES, check_stored_plan
from tests.mavlink.lockstep_gcs import Gcs as UdpClient, QGC_COMPID, QGC_SYSID, free_udp_port
from tests.mavlink.mission_bench import (ACCEPTED, Bench, FENCE, MISSION, RALLY, TICK_US, VEHICLE_COMPID, VEHICLE_SYSID,
                                         ack_message, addressed_to, count_message, item_int_message,
                                         legacy_item_message, message_fields, qgc_fence, rally_items,
                                         request_list_message, stored_fields, upload, waypoints)
from firmware_sim.mavlink.mission import RETRY_INTERVAL_US, TRANSFER_TIMEOUT_US


ERROR, DENIED = mavlink.MAV_MISSION_ERROR, mavlink.MAV_MISSION_DENIED


def server_options(profile: str) -> dict:
    """The MissionServer options MavlinkVehicle builds for `profile`."""
    p = AUTOPILOTS[profile]
    return dict(item0_is_home=p.item0_is_home, busy_result=p.mission_busy_result,
                download_during_upload=p.mission_download_during_upload, partial_writes=p.mission_partial_writes,
                rejects_reserved_params=p.rejects_reserved_params, plan_rules=p.plan_rules)


def partial_message(start: int, end: int, mission_type: int = MISSION):
    return mavlink.MAVLink_mission_write_partial_list_message(VEHICLE_SYSID, VEHICLE_COMPID, start, end,
                                                              mission_type)


def moved(it: MissionItem, **changes) -> MissionItem:
    return dataclasses.replace(it, **changes)


def partial_write(gcs, start: int, end: int, items: dict[int, MissionItem], mission_type: int = MISSION):
    """The GCS side on a perfect link: answer each request from `items`; the requested seqs and the ACK."""
    gcs.send(partial_message(start, end, mission_type))
    requested = []
    while True:
        answer = gcs.take_one_of("MISSION_REQUEST_INT", "MISSION_ACK")
        if answer.get_type() == "MISSION_ACK":
            return requested, answer
        assert answer.mission_type == mission_type and addressed_to(gcs, answer)
        requested.append(answer.seq)
        gcs.send(item_int_message(items[answer.seq], mission_type))


def ardupilot_bench_with_plan(n: int = 5):
    """An ardupilot-profile server holding home and n - 1 waypoints at 20 m, current item 2."""
    bench = Bench(**server_options("ardupilot"))
    gcs = bench.gcs()
    plan = waypoints(n, z=20.0)
    assert gcs.upload(plan).type == ACCEPTED
    assert bench.server.set_current(2)
    gcs.take()
    return bench, gcs, plan


# --- the ardupilot profile: partial writes -------------------------------------------------------

def test_a_partial_write_of_one_item_replaces_it_and_keeps_the_rest_the_count_and_the_current_item():
    # GIVEN a five-item plan flying item 2
    bench, gcs, plan = ardupilot_bench_with_plan()
    old_id, plan_generation = bench.server.opaque_id(), bench.store.plan_generation_of(MISSION)
    new3 = moved(plan[3], z=35.0)
    # WHEN a GCS writes item 3 alone (start = end = 3)
    requested, ack = partial_write(gcs, 3, 3, {3: new3})
    # THEN item 3 alone was requested, with MISSION_REQUEST_INT, and the write ACKed with the new plan id
    assert requested == [3]
    assert (ack.type, ack.mission_type) == (ACCEPTED, MISSION) and addressed_to(gcs, ack)
    assert bench.server_sent[-1].opaque_id == bench.server.opaque_id() not in (0, old_id)
    # AND only item 3 changed: same count, same current item, an edit and not a new plan
    stored = bench.store.mission().items
    assert [stored_fields(it) for it in stored] == [stored_fields(it) for it in plan[:3] + [new3] + plan[4:]]
    assert bench.store.current_seq == 2 and bench.store.plan_generation_of(MISSION) == plan_generation
    # AND a download shows exactly that
    count, received = gcs.download()
    assert count.count == 5 and [message_fields(m) for m in received] == [stored_fields(it) for it in stored]
    assert [m.current for m in received] == [0, 0, 1, 0, 0]


def test_a_partial_write_of_a_range_requests_start_to_end_inclusive_in_order():
    bench, gcs, plan = ardupilot_bench_with_plan()
    edits = {seq: moved(plan[seq], z=40.0 + seq) for seq in (1, 2, 3)}
    requested, ack = partial_write(gcs, 1, 3, edits)
    assert requested == [1, 2, 3] and ack.type == ACCEPTED
    assert [it.z for it in bench.store.mission().items] == [20.0, 41.0, 42.0, 43.0, 20.0]
    assert bench.store.current_seq == 2 and not bench.server.upload_in_progress


def test_an_end_index_equal_to_the_count_appends_one_item():
    # ArduPilot's check lets end reach the count; the item at seq = count is appended (add_cmd)
    bench, gcs, plan = ardupilot_bench_with_plan(3)
    extra = waypoints(4, z=50.0)[3]
    requested, ack = partial_write(gcs, 2, 3, {2: moved(plan[2], z=45.0), 3: extra})
    assert requested == [2, 3] and ack.type == ACCEPTED
    assert [it.z for it in bench.store.mission().items] == [20.0, 20.0, 45.0, 50.0]


@pytest.mark.parametrize("start, end", [(3, 2), (1, 6), (6, 6), (-1, 2), (2, -1)],
                         ids=["start after end", "end beyond the count", "start beyond the count",
                              "negative start", "negative end"])
def test_a_bad_range_is_mav_mission_error_and_changes_nothing(start, end):
    # GIVEN a five-item plan
    bench, gcs, plan = ardupilot_bench_with_plan()
    stored, generation = bench.store.mission(), bench.store.generation
    # WHEN the range is not within 0 <= start <= end <= 5
    gcs.send(partial_message(start, end))
    # THEN MISSION_ACK(ERROR) at once, addressed to the GCS, with the reason in a STATUSTEXT
    answers = gcs.take()
    assert [m.get_type() for m in answers] == ["MISSION_ACK", "STATUSTEXT"]
    assert (answers[0].type, answers[0].mission_type) == (ERROR, MISSION) and addressed_to(gcs, answers[0])
    assert answers[1].text.startswith("Flight plan update rejected")
    # AND nothing is requested or changed
    bench.run_for(RETRY_INTERVAL_US * 2)
    assert gcs.take() == [] and not bench.server.upload_in_progress
    assert bench.store.mission() is stored and bench.store.generation == generation


def test_a_partial_write_cut_short_keeps_the_items_already_received_as_ardupilot_does():
    # GIVEN a five-item plan and a partial write of items 1..3 whose item 2 never comes
    bench, gcs, plan = ardupilot_bench_with_plan()
    gcs.send(partial_message(1, 3))
    assert gcs.take_one("MISSION_REQUEST_INT").seq == 1
    gcs.send(item_int_message(moved(plan[1], z=41.0)))
    assert gcs.take_one("MISSION_REQUEST_INT").seq == 2
    # THEN item 1 is stored at once (ArduPilot writes each item as it arrives)
    assert [it.z for it in bench.store.mission().items] == [20.0, 41.0, 20.0, 20.0, 20.0]
    # AND item 2 is asked for again every retry interval, as in a whole upload
    bench.run_for(TRANSFER_TIMEOUT_US - TICK_US)
    requests = gcs.take()
    assert {m.get_type() for m in requests} == {"MISSION_REQUEST_INT"} and {m.seq for m in requests} == {2}
    assert len(requests) == (TRANSFER_TIMEOUT_US - TICK_US) // RETRY_INTERVAL_US
    # WHEN the transfer timeout is reached THEN OPERATION_CANCELLED, and item 1 stays written
    bench.run_for(TICK_US)
    answers = gcs.take()
    assert [m.get_type() for m in answers] == ["MISSION_ACK", "STATUSTEXT"]
    assert answers[0].type == mavlink.MAV_MISSION_OPERATION_CANCELLED and not bench.server.upload_in_progress
    assert [it.z for it in bench.store.mission().items] == [20.0, 41.0, 20.0, 20.0, 20.0]
    assert bench.store.current_seq == 2


def test_a_refused_item_ends_the_partial_write_with_its_code_and_the_items_before_it_stay():
    bench, gcs, plan = ardupilot_bench_with_plan()
    gcs.send(partial_message(1, 3))
    gcs.take()
    gcs.send(item_int_message(moved(plan[1], z=41.0)))
    gcs.take()
    gcs.send(item_int_message(moved(plan[2], command=mavlink.MAV_CMD_DO_FENCE_ENABLE)))  # not a command we fly
    ack = gcs.take_one("MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_UNSUPPORTED and not bench.server.upload_in_progress
    assert [(it.command, it.z) for it in bench.store.mission().items[1:3]] == [(plan[1].command, 41.0),
                                                                             (plan[2].command, 20.0)]


def test_an_item_out_of_sequence_is_invalid_sequence_and_the_partial_write_goes_on():
    bench, gcs, plan = ardupilot_bench_with_plan()
    gcs.send(partial_message(2, 3))
    assert gcs.take_one("MISSION_REQUEST_INT").seq == 2
    gcs.send(item_int_message(moved(plan[1], z=99.0)))  # seq 1: before the range, nothing accepted yet
    answers = [m for m in gcs.take() if m.get_type() != "STATUSTEXT"]
    assert [(m.get_type(), getattr(m, "type", None)) for m in answers] == [
        ("MISSION_ACK", mavlink.MAV_MISSION_INVALID_SEQUENCE), ("MISSION_REQUEST_INT", None)]
    assert answers[1].seq == 2
    gcs.send(item_int_message(moved(plan[2], z=42.0)))
    assert gcs.take_one("MISSION_REQUEST_INT").seq == 3
    gcs.send(item_int_message(moved(plan[3], z=43.0)))
    assert gcs.take_one("MISSION_ACK").type == ACCEPTED
    assert [it.z for it in bench.store.mission().items] == [20.0, 20.0, 42.0, 43.0, 20.0]


def test_a_gcs_refusing_request_int_is_asked_with_mission_request():
    bench, gcs, plan = ardupilot_bench_with_plan()
    gcs.send(partial_message(4, 4))
    gcs.take()
    gcs.send(ack_message(mavlink.MAV_MISSION_UNSUPPORTED))
    assert gcs.take_one("MISSION_REQUEST").seq == 4
    gcs.send(legacy_item_message(moved(plan[4], z=44.0), plan[4].x / 1e7, plan[4].y / 1e7))
    assert gcs.take_one("MISSION_ACK").type == ACCEPTED
    assert bench.store.mission().items[4].z == 44.0


def test_a_partial_write_is_denied_during_any_upload_and_downloads_wait_for_it():
    # GIVEN a stored plan and GCS A uploading a new one
    bench, gcs_a, plan = ardupilot_bench_with_plan()
    gcs_b = bench.gcs("b", system_id=254)
    gcs_b.take()  # the MISSION_CURRENT broadcast before it came
    gcs_a.send(count_message(5))
    gcs_a.take()
    # WHEN A itself, or B, asks for a partial write THEN DENIED (ArduPilot), and A's upload goes on
    for gcs in (gcs_a, gcs_b):
        gcs.send(partial_message(1, 1))
        ack = gcs.take_one("MISSION_ACK")
        assert ack.type == DENIED and addressed_to(gcs, ack)
    for it in waypoints(5, z=30.0):
        gcs_a.send(item_int_message(it))
    assert gcs_a.take()[-1].type == ACCEPTED
    # WHEN B writes item 1 partially THEN a download by A meanwhile is denied, as during an upload
    gcs_b.send(partial_message(1, 1))
    assert gcs_b.take_one("MISSION_REQUEST_INT").seq == 1
    gcs_a.send(request_list_message())
    assert gcs_a.take_one("MISSION_ACK").type == DENIED
    gcs_b.send(item_int_message(moved(plan[1], z=31.0)))
    assert gcs_b.take_one("MISSION_ACK").type == ACCEPTED
    assert [it.z for it in bench.store.mission().items] == [30.0, 31.0, 30.0, 30.0, 30.0]


def test_the_last_item_repeated_after_a_partial_write_is_acked_again():
    bench, gcs, plan = ardupilot_bench_with_plan()
    edit = moved(plan[3], z=33.0)
    partial_write(gcs, 3, 3, {3: edit})
    generation = bench.store.generation
    gcs.send(item_int_message(edit))
    assert gcs.take_one("MISSION_ACK").type == ACCEPTED and bench.store.generation == generation


def test_an_unknown_mission_type_is_unsupported():
    bench, gcs, _ = ardupilot_bench_with_plan()
    gcs.send(partial_message(0, 0, mission_type=3))
    assert gcs.take_one("MISSION_ACK").type == mavlink.MAV_MISSION_UNSUPPORTED


# --- fence and rally ----------------------------------------------------------------------------

def fence_bench():
    bench = Bench(**server_options("ardupilot"))
    gcs = bench.gcs()
    assert upload(gcs, qgc_fence(), FENCE).type == ACCEPTED
    return bench, gcs, qgc_fence()


def test_a_fence_partial_write_is_staged_and_stored_whole_at_the_end():
    # GIVEN the ten-item fence, and a partial write moving the first two vertices of its inclusion square
    bench, gcs, fence = fence_bench()
    before = bench.store.mission(FENCE)
    edits = {0: moved(fence[0], x=fence[0].x - 1_000), 1: moved(fence[1], x=fence[1].x + 1_000)}
    gcs.send(partial_message(0, 1, FENCE))
    assert gcs.take_one("MISSION_REQUEST_INT").seq == 0
    gcs.send(item_int_message(edits[0], FENCE))
    assert gcs.take_one("MISSION_REQUEST_INT").seq == 1
    # THEN nothing is stored while it runs (ArduPilot stages a fence)
    assert bench.store.mission(FENCE) is before
    gcs.send(item_int_message(edits[1], FENCE))
    ack = gcs.take_one("MISSION_ACK")
    assert (ack.type, ack.mission_type) == (ACCEPTED, FENCE)
    # AND then both vertices changed, the other eight not
    assert [stored_fields(it) for it in bench.store.mission(FENCE).items] == [
        stored_fields(it) for it in [edits[0], edits[1]] + fence[2:]]


def test_a_fence_partial_write_that_breaks_the_fence_is_refused_and_the_fence_stays():
    bench, gcs, fence = fence_bench()
    before = bench.store.mission(FENCE)
    five = {seq: moved(fence[seq], param1=5.0) for seq in (0, 1, 2, 3)}  # a square claiming 5 vertices
    requested, ack = partial_write(gcs, 0, 3, five, FENCE)
    assert requested == [0, 1, 2, 3] and (ack.type, ack.mission_type) == (ERROR, FENCE)
    assert bench.store.mission(FENCE) is before


def test_a_fence_partial_write_cannot_add_an_item_and_a_cut_short_one_changes_nothing():
    bench, gcs, fence = fence_bench()
    before = bench.store.mission(FENCE)
    # an item at seq = count: ArduPilot's fence protocol answers INVALID_SEQUENCE and ends the write
    extra = moved(fence[9], seq=10)
    requested, ack = partial_write(gcs, 9, 10, {9: fence[9], 10: extra}, FENCE)
    assert requested == [9, 10] and ack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    assert bench.store.mission(FENCE) is before and not bench.server.upload_in_progress
    # and a write that times out after its first item leaves the fence as it was
    gcs.send(partial_message(4, 5, FENCE))
    gcs.take()
    gcs.send(item_int_message(moved(fence[4], x=fence[4].x + 500), FENCE))
    bench.run_for(TRANSFER_TIMEOUT_US)
    assert gcs.take("MISSION_ACK")[-1].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert bench.store.mission(FENCE) is before


def test_a_rally_partial_write_replaces_and_appends_points_as_they_arrive():
    bench = Bench(**server_options("ardupilot"))
    gcs = bench.gcs()
    points = rally_items()
    assert upload(gcs, points, RALLY).type == ACCEPTED
    mission_generation = bench.store.generation_of(MISSION)
    fourth = moved(points[2], seq=3, x=points[2].x + 5_000)
    requested, ack = partial_write(gcs, 2, 3, {2: moved(points[2], z=25.0), 3: fourth}, RALLY)
    assert requested == [2, 3] and (ack.type, ack.mission_type) == (ACCEPTED, RALLY)
    assert [(it.seq, it.z) for it in bench.store.mission(RALLY).items] == [(0, 15.0), (1, 16.0), (2, 25.0), (3, 17.0)]
    assert bench.store.generation_of(MISSION) == mission_generation


def test_a_rally_point_beyond_the_capacity_is_an_error():
    # ArduPilot holds 10 rally points: an eleventh cannot be appended (AP_Rally.append fails)
    bench = Bench(**server_options("ardupilot"))
    gcs = bench.gcs()
    ten = [moved(rally_items()[0], seq=i, current=0, x=rally_items()[0].x + 100 * i) for i in range(10)]
    assert upload(gcs, ten, RALLY).type == ACCEPTED
    requested, ack = partial_write(gcs, 10, 10, {10: moved(ten[9], seq=10)}, RALLY)
    assert requested == [10] and ack.type == ERROR
    assert len(bench.store.mission(RALLY).items) == 10


@pytest.mark.slow
def test_random_partial_writes_among_other_mission_messages_leave_only_whole_valid_plans():
    # GIVEN an ardupilot-profile server holding a plan, a fence and rally points
    rng = random.Random(11)
    bench = Bench(**server_options("ardupilot"))
    gcs = bench.gcs()
    for mission_type, items in ((MISSION, waypoints(5)), (FENCE, qgc_fence()), (RALLY, rally_items())):
        assert upload(gcs, items, mission_type).type == ACCEPTED
    shapes = {MISSION: waypoints(12), FENCE: qgc_fence() + qgc_fence(), RALLY: rally_items() * 4}

    def some_item(mission_type: int, seq: int):
        it = moved(shapes[mission_type][seq], seq=seq, param1=rng.choice([0.0, 4.0, 5.0, -1.0]),
                   z=rng.choice([10.0, 20.0]))
        return item_int_message(it, mission_type)

    def answer():  # mostly the item last requested, as a GCS would send it
        requests = [m for _, m in bench.outbox if m.get_type() == "MISSION_REQUEST_INT"]
        if not requests or rng.random() < 0.2:
            return some_item(rng.choice([MISSION, FENCE, RALLY]), rng.randrange(0, 12))
        return some_item(requests[-1].mission_type, min(requests[-1].seq, 11))

    factories = [lambda: partial_message(rng.randrange(-2, 8), rng.randrange(-2, 8), rng.choice([0, 1, 2, 9])),
                 answer, answer, answer, answer,
                 lambda: count_message(rng.randrange(0, 6), rng.choice([0, 1, 2])),
                 lambda: ack_message(rng.choice([ACCEPTED, mavlink.MAV_MISSION_OPERATION_CANCELLED]),
                                     rng.choice([0, 1, 2]))]
    # WHEN thousands of them arrive, with time passing
    for _ in range(3000):
        gcs.send(rng.choice(factories)())
        bench.run_for(rng.choice([0, TICK_US, RETRY_INTERVAL_US]))
    # THEN nothing raised, and each stored plan is numbered 0..n-1 and passes its upload's checks
    for mission_type in (MISSION, FENCE, RALLY):
        items = bench.store.mission(mission_type).items
        assert [it.seq for it in items] == list(range(len(items)))
        assert check_stored_plan(mission_type, items, ARDUPILOT_RULES).accepted, mission_type
    # AND partial writes did edit plans (an edit moves a type's generation but not its plan generation)
    edits = sum(bench.store.generation_of(t) - bench.store.plan_generation_of(t) for t in (MISSION, FENCE, RALLY))
    assert edits > 10, edits


# --- the px4 profile: ignored ---------------------------------------------------------------------

@pytest.mark.parametrize("start, end, mission_type", [(1, 1, MISSION), (0, 2, MISSION), (3, 2, MISSION),
                                                      (0, 0, FENCE), (0, 0, 3)])
def test_px4_ignores_a_partial_write_no_answer_and_nothing_changed(start, end, mission_type):
    # GIVEN a px4-profile vehicle holding a plan and a fence
    bench = Bench(**server_options("px4"))
    gcs = bench.gcs()
    plan = waypoints(3)
    assert gcs.upload(plan).type == ACCEPTED
    assert upload(gcs, qgc_fence(), FENCE).type == ACCEPTED
    stored, generation = bench.store.mission(), bench.store.generation
    # WHEN a GCS asks for a partial write, valid or not
    gcs.send(partial_message(start, end, mission_type))
    bench.run_for(RETRY_INTERVAL_US * 4)
    # THEN nothing at all is sent back and nothing is under way or changed
    assert gcs.take() == [] and not bench.server.upload_in_progress
    assert bench.store.mission() is stored and bench.store.generation == generation
    # AND an item sent as if it had been requested is the stray item it is (PX4: ERROR)
    gcs.send(item_int_message(moved(plan[1], z=77.0)))
    assert gcs.take_one("MISSION_ACK").type == ERROR and bench.store.mission() is stored


# --- the store's edit ----------------------------------------------------------------------------

def test_store_edit_replaces_in_place_appends_at_the_end_and_refuses_a_gap():
    store = MissionStore()
    store.replace(MISSION, waypoints(3, z=20.0), current_seq=1)
    generation, plan_generation = store.generation_of(MISSION), store.plan_generation_of(MISSION)
    mission = store.edit(MISSION, [waypoints(4, z=30.0)[3], waypoints(3, z=31.0)[0]])
    assert [it.z for it in mission.items] == [31.0, 20.0, 20.0, 30.0] and store.mission() is mission
    assert store.current_seq == 1 and store.generation_of(MISSION) == generation + 1
    assert store.plan_generation_of(MISSION) == plan_generation
    for bad in (waypoints(6)[5], moved(waypoints(1)[0], mission_type=RALLY)):
        with pytest.raises(ValueError):
            store.edit(MISSION, [waypoints(2, z=40.0)[1], bad])
        assert store.mission() is mission
    store.replace(MISSION, waypoints(2))
    assert store.plan_generation_of(MISSION) == plan_generation + 1


# --- persisted like a whole upload ---------------------------------------------------------------

def test_a_partial_write_is_saved_to_the_state_file_like_a_whole_upload(monkeypatch, tmp_path):
    # GIVEN an ardupilot-profile vehicle in lockstep with a state directory, holding a three-item plan
    port, wall = free_udp_port(), FakeClock()
    monkeypatch.setattr(sitl_module, "MavlinkVehicle",
                        functools.partial(MavlinkVehicle, housekeeping_clock_us=wall.now_us))
    sitl = Sitl(SitlConfig(timing="lockstep", seed=1, state_dir=tmp_path, link=LinkConfig(
        profile="ardupilot", default_links=False, listen=(("127.0.0.1", port),))))
    client = UdpClient(sitl, port, wall)
    try:
        def answer_requests(items: dict[int, MissionItem]):
            for _ in range(50):
                for msg in client.run(0.02):
                    if msg.get_type() == "MISSION_REQUEST_INT" and msg.target_system == QGC_SYSID:
                        client.conn.mav.send(item_int_message(items[msg.seq]))
                    elif msg.get_type() == "MISSION_ACK" and msg.target_component == QGC_COMPID:
                        return msg.type
            raise AssertionError("no MISSION_ACK")

        plan = waypoints(3, z=20.0)
        client.conn.mav.mission_count_send(1, 1, 3, MISSION)
        assert answer_requests(dict(enumerate(plan))) == ACCEPTED
        # WHEN a GCS writes item 1 alone
        client.conn.mav.mission_write_partial_list_send(1, 1, 1, 1, MISSION)
        assert answer_requests({1: moved(plan[1], z=25.0)}) == ACCEPTED
        # THEN the state file holds the edited plan, as the vehicle does
        booted = MissionStore()
        assert VehicleStateFile(tmp_path).load(ParamStore(()), booted).missions_restored == (MISSION,)
        assert booted.mission() == sitl.firmware.missions.mission()
        assert [it.z for it in booted.mission().items] == [20.0, 25.0, 20.0]
    finally:
        client.close()
        sitl.close()
