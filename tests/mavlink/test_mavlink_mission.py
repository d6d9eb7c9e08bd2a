"""The mission server against the MAVLink mission protocol, on a fake clock, with fake GCS peers.

Every message crosses a real pymavlink MAVLink 2 encoder and decoder in both directions, so
float32 rounding, NaN, extension fields and source ids are what a socket would carry. Spec:
mavlink-devguide services/mission.md; cases mirror MAVSDK's mission transfer server tests.
"""

from __future__ import annotations

import dataclasses
import math
import random
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.mission import RETRY_INTERVAL_US, TRANSFER_TIMEOUT_US
from slidequad_fc.mission_executor import MissionState
from slidequad_fc.mission_items import MAX_MISSION_ITEMS, MissionItem, MissionStore, check_item
from tests.mavlink.mission_bench import (ACCEPTED, Bench, Gcs, LAT_E7, LON_E7, MISSION, MISSION_FRAME, NAN, REL_INT,
                                         TICK_US, VEHICLE_COMPID, VEHICLE_SYSID, WAYPOINT, ack_message, addressed_to,
                                         count_message, f32, flight_plan, item, item_int_message, legacy_item_message,
                                         message_fields, request_int_message, request_list_message, stored_fields,
                                         waypoints)


# --- upload and download -------------------------------------------------------------------------

def test_upload_requests_every_item_in_order_and_commits_on_the_last():
    # GIVEN a vehicle with no mission and a GCS
    bench = Bench()
    gcs = bench.gcs()
    plan = flight_plan()
    # WHEN the GCS announces the count
    gcs.send(count_message(len(plan)))
    # THEN the vehicle asks for item 0 with MISSION_REQUEST_INT, addressed to that GCS
    request = gcs.take_one("MISSION_REQUEST_INT")
    assert (request.seq, request.mission_type) == (0, MISSION) and addressed_to(gcs, request)
    # WHEN each requested item is sent
    for seq in range(len(plan)):
        assert bench.store.mission().items == ()  # nothing is stored before the last item
        gcs.send(item_int_message(plan[seq]))
        answer = gcs.take_one("MISSION_REQUEST_INT" if seq < len(plan) - 1 else "MISSION_ACK")
        assert addressed_to(gcs, answer)
        if seq < len(plan) - 1:
            assert answer.seq == seq + 1
    # THEN the last is ACKed ACCEPTED and the plan is stored exactly, NaN included
    assert (answer.type, answer.mission_type) == (ACCEPTED, MISSION)
    assert [stored_fields(it) for it in bench.store.mission().items] == [stored_fields(it) for it in plan]
    assert bench.store.current_seq == 0 and bench.server.opaque_id() != 0


def test_download_returns_the_items_bit_exact_with_current_only_on_the_current_item():
    # GIVEN an uploaded plan whose current item has been moved to 3
    bench = Bench()
    gcs = bench.gcs()
    plan = flight_plan()
    assert gcs.upload(plan).type == ACCEPTED
    assert bench.server.set_current(3)
    gcs.take()
    # WHEN a GCS downloads it
    count, received = gcs.download()
    # THEN the count, every field and every float bit are as uploaded; only item 3 is current
    assert (count.count, count.mission_type) == (len(plan), MISSION) and addressed_to(gcs, count)
    assert [message_fields(m) for m in received] == [stored_fields(it) for it in plan]
    assert [m.seq for m in received] == list(range(len(plan)))
    assert [m.current for m in received] == [int(seq == 3) for seq in range(len(plan))]
    assert all(math.isnan(m.param4) for m in (received[0], received[1], received[4], received[6]))


def test_legacy_float_items_upload_and_download_through_the_same_scaling():
    # GIVEN a GCS speaking legacy MISSION_ITEM: global positions in degrees, local in metres
    bench = Bench()
    gcs = bench.gcs()
    lat_deg, lon_deg = 47.3977419, 8.5455938
    legacy = [(item(0, mavlink.MAV_CMD_NAV_WAYPOINT, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT), lat_deg, lon_deg),
              (item(1, mavlink.MAV_CMD_NAV_WAYPOINT, frame=REL_INT), lat_deg, lon_deg),
              (item(2, mavlink.MAV_CMD_NAV_WAYPOINT, frame=mavlink.MAV_FRAME_LOCAL_NED), 1.25, -3.0),
              (item(3, mavlink.MAV_CMD_DO_JUMP, MISSION_FRAME, (1.0, 0.0, 0.0, 0.0)), NAN, NAN)]
    # WHEN it uploads them, answering our MISSION_REQUEST_INT with MISSION_ITEM
    gcs.send(count_message(len(legacy)))
    for it, x, y in legacy:
        assert gcs.take_one("MISSION_REQUEST_INT").seq == it.seq
        gcs.send(legacy_item_message(it, x, y))
    assert gcs.take_one("MISSION_ACK").type == ACCEPTED
    # THEN x, y are stored as MISSION_ITEM_INT carries them: degE7, metres * 1e4, unused NaN -> 0
    stored = bench.store.mission().items
    lat_f32, lon_f32 = struct.unpack("<ff", struct.pack("<ff", lat_deg, lon_deg))
    assert [(it.x, it.y) for it in stored] == [(round(lat_f32 * 1e7), round(lon_f32 * 1e7))] * 2 + \
        [(12_500, -30_000), (0, 0)]
    # WHEN the GCS downloads with legacy MISSION_REQUEST
    received = []
    for seq in range(len(legacy)):
        gcs.send(mavlink.MAVLink_mission_request_message(VEHICLE_SYSID, VEHICLE_COMPID, seq, MISSION))
        received.append(gcs.take_one("MISSION_ITEM"))
    # THEN it gets MISSION_ITEM back with the same float32 coordinates, the _INT frame named unscaled
    assert [(f32(m.x), f32(m.y)) for m in received[:3]] == [(f32(lat_deg), f32(lon_deg))] * 2 + \
        [(f32(1.25), f32(-3.0))]
    assert [m.frame for m in received] == [mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT] * 2 + \
        [mavlink.MAV_FRAME_LOCAL_NED, MISSION_FRAME]


def test_a_legacy_float_actuator_set_item_keeps_its_values_stored_in_1e7_units_as_mission_item_int():
    # GIVEN a GCS speaking legacy MISSION_ITEM: DO_SET_ACTUATOR with actuator 5 = -0.25, 6 unset (NaN)
    bench = Bench()
    gcs = bench.gcs()
    actuator_set = item(0, mavlink.MAV_CMD_DO_SET_ACTUATOR, MISSION_FRAME, (0.5, NAN, NAN, NAN))
    gcs.send(count_message(1))
    assert gcs.take_one("MISSION_REQUEST_INT").seq == 0
    gcs.send(legacy_item_message(actuator_set, -0.25, NAN))
    assert gcs.take_one("MISSION_ACK").type == ACCEPTED
    # THEN it is stored as MISSION_ITEM_INT carries it (PX4's scale, INT32_MAX unset)
    (stored,) = bench.store.mission().items
    assert (stored.x, stored.y) == (-2_500_000, INT32_MAX)
    # AND a legacy download gives the values back as they came
    gcs.send(mavlink.MAVLink_mission_request_message(VEHICLE_SYSID, VEHICLE_COMPID, 0, MISSION))
    received = gcs.take_one("MISSION_ITEM")
    assert received.x == -0.25 and math.isnan(received.y)


def test_download_answers_requests_in_any_order_and_any_number_of_times():
    # GIVEN a stored plan and a GCS that pipelines requests (MAVProxy style)
    bench = Bench()
    gcs = bench.gcs()
    plan = waypoints(5)
    gcs.upload(plan)
    gcs.send(request_list_message())
    gcs.take_one("MISSION_COUNT")
    # WHEN it asks out of order and repeats a request
    for seq in (3, 0, 4, 0, 2, 1):
        gcs.send(request_int_message(seq))
        # THEN each is answered with the item asked for
        assert gcs.take_one("MISSION_ITEM_INT").seq == seq


def test_download_of_an_empty_plan_is_a_zero_count():
    # GIVEN no mission WHEN a GCS lists it THEN MISSION_COUNT 0 and no plan id
    bench = Bench()
    gcs = bench.gcs()
    gcs.send(request_list_message())
    assert gcs.take_one("MISSION_COUNT").count == 0
    assert bench.server.opaque_id() == 0


def test_download_request_beyond_the_plan_is_an_error():
    # GIVEN a 2-item plan WHEN item 2 is requested THEN MISSION_ACK(ERROR), nothing else changes
    bench = Bench()
    gcs = bench.gcs()
    gcs.upload(waypoints(2))
    gcs.send(request_int_message(2))
    assert gcs.take_one("MISSION_ACK").type == mavlink.MAV_MISSION_ERROR
    assert len(bench.store.mission().items) == 2


def test_a_download_keeps_its_snapshot_when_another_gcs_commits_meanwhile():
    # GIVEN GCS B has listed a 3-item plan
    bench = Bench()
    gcs_a, gcs_b = bench.gcs("a"), bench.gcs("b", component_id=0)
    gcs_a.upload(waypoints(3, z=20.0))
    gcs_b.send(request_list_message())
    assert gcs_b.take_one("MISSION_COUNT").count == 3
    # WHEN GCS A uploads a different 1-item plan before B has requested the items
    assert gcs_a.upload(waypoints(1, z=30.0)).type == ACCEPTED
    # THEN B still downloads the plan it was counted, not a mix
    for seq in range(3):
        gcs_b.send(request_int_message(seq))
        assert gcs_b.take_one("MISSION_ITEM_INT").z == 20.0
    gcs_b.send(ack_message(ACCEPTED))
    # AND after its ACK a new listing shows the new plan
    gcs_b.send(request_list_message())
    assert gcs_b.take_one("MISSION_COUNT").count == 1


# --- loss, retries, timeouts ---------------------------------------------------------------------

def test_a_lost_request_is_repeated_after_the_retry_interval():
    # GIVEN an upload whose first MISSION_REQUEST_INT the GCS never saw
    bench = Bench()
    gcs = bench.gcs()
    gcs.send(count_message(2))
    gcs.take()
    # WHEN less than the retry interval passes THEN nothing is resent
    bench.run_for(RETRY_INTERVAL_US - TICK_US)
    assert gcs.take() == []
    # WHEN the interval is reached THEN item 0 is requested again
    bench.run_for(TICK_US)
    assert gcs.take_one("MISSION_REQUEST_INT").seq == 0
    # AND the transfer completes normally from there
    gcs.send(item_int_message(waypoints(2)[0]))
    assert gcs.take_one("MISSION_REQUEST_INT").seq == 1
    gcs.send(item_int_message(waypoints(2)[1]))
    assert gcs.take_one("MISSION_ACK").type == ACCEPTED


def test_an_item_never_arriving_cancels_the_upload_after_the_timeout_and_keeps_the_old_plan():
    # GIVEN a stored plan, and a new upload whose item 1 keeps getting lost
    bench = Bench()
    gcs = bench.gcs()
    gcs.upload(waypoints(3, z=20.0))
    old = bench.store.mission()
    gcs.send(count_message(2))
    gcs.take()
    gcs.send(item_int_message(waypoints(2, z=30.0)[0]))
    gcs.take()
    # WHEN almost the whole timeout passes
    bench.run_for(TRANSFER_TIMEOUT_US - TICK_US)
    # THEN item 1 was re-requested every retry interval, and nothing was given up yet
    requests = gcs.take()
    assert {m.get_type() for m in requests} == {"MISSION_REQUEST_INT"} and {m.seq for m in requests} == {1}
    assert len(requests) == (TRANSFER_TIMEOUT_US - TICK_US) // RETRY_INTERVAL_US
    # WHEN the timeout is reached
    bench.run_for(TICK_US)
    # THEN the vehicle cancels with OPERATION_CANCELLED, says why, and the old plan is intact
    answers = gcs.take()
    assert [m.get_type() for m in answers] == ["MISSION_ACK", "STATUSTEXT"]
    assert answers[0].type == mavlink.MAV_MISSION_OPERATION_CANCELLED and addressed_to(gcs, answers[0])
    assert bench.store.mission() is old and not bench.server.upload_in_progress
    # AND no more requests follow
    bench.run_for(RETRY_INTERVAL_US * 4)
    assert gcs.take() == []


def test_the_last_item_repeated_after_the_commit_is_acked_again_with_the_same_plan_id():
    # GIVEN a completed upload whose ACK the GCS lost
    bench = Bench()
    gcs = bench.gcs()
    plan = waypoints(3)
    gcs.upload(plan)
    generation, plan_id = bench.store.generation, bench.server.opaque_id()
    # WHEN the GCS resends the last item
    gcs.send(item_int_message(plan[-1]))
    # THEN it is ACKed ACCEPTED again and nothing is stored twice
    assert gcs.take_one("MISSION_ACK").type == ACCEPTED
    assert (bench.store.generation, bench.server.opaque_id()) == (generation, plan_id)


def test_an_item_with_no_upload_in_progress_is_an_error():
    # GIVEN a completed upload WHEN a GCS sends an item that is not the repeated last one
    bench = Bench()
    gcs = bench.gcs()
    gcs.upload(waypoints(3))
    gcs.send(item_int_message(waypoints(3)[0]))
    # THEN MISSION_ACK(ERROR): there is no transfer to put it in
    assert gcs.take_one("MISSION_ACK").type == mavlink.MAV_MISSION_ERROR


class LossyGcs:
    """A GCS behind a link that loses a share of the messages each way; like MAVSDK's client it
    resends its last message after 0.5 s without hearing anything useful."""

    RESEND_US = 500_000

    def __init__(self, gcs: Gcs, rng: random.Random, loss: float):
        self.gcs, self.rng, self.loss = gcs, rng, loss

    def _send(self, message) -> None:
        if self.rng.random() >= self.loss:
            self.gcs.send(message)

    def transfer(self, first, respond, limit_us: int = 600_000_000):
        """Send `first`, then answer what gets through with `respond(msg) -> (done, reply)`."""
        bench = self.gcs.bench
        last, last_sent_us = first, bench.clock.now_us()
        self._send(last)
        while bench.clock.now_us() < limit_us:
            for msg in self.gcs.take():
                if self.rng.random() < self.loss:
                    continue
                done, reply = respond(msg)
                if done:
                    return msg
                if reply is not None:
                    last, last_sent_us = reply, bench.clock.now_us()
                    self._send(last)
            if bench.clock.now_us() - last_sent_us >= self.RESEND_US:
                last_sent_us = bench.clock.now_us()
                self._send(last)
            bench.run_for(TICK_US)
        raise AssertionError("the transfer never finished")


def test_a_lossy_link_transfers_the_plan_up_and_down_intact():
    # GIVEN a link losing 30 % of the messages each way (MAVSDK's Mission.TransferLossy drops 5 %)
    bench = Bench()
    lossy = LossyGcs(bench.gcs(), random.Random(7), loss=0.3)
    plan = [dataclasses.replace(it, seq=seq, current=int(seq == 0)) for seq, it in enumerate(flight_plan() * 3)]

    def upload_step(msg):
        if msg.get_type() == "MISSION_ACK":
            return True, None
        return False, item_int_message(plan[msg.seq]) if msg.get_type() == "MISSION_REQUEST_INT" else None

    # WHEN the plan is uploaded
    ack = lossy.transfer(count_message(len(plan)), upload_step)
    # THEN it arrives whole
    assert ack.type == ACCEPTED
    assert [stored_fields(it) for it in bench.store.mission().items] == [stored_fields(it) for it in plan]
    # WHEN it is downloaded over the same link, one request at a time
    received = []

    def download_step(msg):
        if msg.get_type() == "MISSION_ITEM_INT" and msg.seq == len(received):
            received.append(msg)
            if len(received) == len(plan):
                return True, None
        elif msg.get_type() != "MISSION_COUNT":
            return False, None
        return False, request_int_message(len(received))

    lossy.transfer(request_list_message(), download_step)
    # THEN every item comes back bit-exact
    assert [message_fields(m) for m in received] == [stored_fields(it) for it in plan]


# --- restarts, clears, sequence ------------------------------------------------------------------

def test_a_repeated_count_from_the_same_gcs_restarts_the_upload():
    # GIVEN an upload of 3 items, two of them already sent
    bench = Bench()
    gcs = bench.gcs()
    gcs.send(count_message(3))
    for it in waypoints(2, z=20.0):
        gcs.take()
        gcs.send(item_int_message(it))
    gcs.take()
    # WHEN the GCS sends MISSION_COUNT again (a retry, or a new plan)
    gcs.send(count_message(2))
    # THEN the vehicle starts over at item 0 and commits only the new upload
    assert gcs.take_one("MISSION_REQUEST_INT").seq == 0
    for it in waypoints(2, z=30.0):
        gcs.send(item_int_message(it))
        gcs.take()
    assert [it.z for it in bench.store.mission().items] == [30.0, 30.0]


def test_a_refused_recount_ends_the_upload_in_progress():
    # GIVEN an upload in progress
    bench = Bench()
    gcs = bench.gcs()
    gcs.send(count_message(3))
    gcs.take()
    # WHEN the same GCS recounts beyond the capacity
    gcs.send(count_message(MAX_MISSION_ITEMS + 1))
    # THEN NO_SPACE, and the earlier upload is over too: no request for it follows
    assert gcs.take_one("MISSION_ACK").type == mavlink.MAV_MISSION_NO_SPACE
    bench.run_for(RETRY_INTERVAL_US * 2)
    assert gcs.take() == [] and not bench.server.upload_in_progress


def test_count_zero_clears_the_plan_and_acks():
    # GIVEN a stored plan WHEN a GCS uploads an empty one
    bench = Bench()
    gcs = bench.gcs()
    gcs.upload(waypoints(3))
    generation = bench.store.generation
    gcs.send(count_message(0))
    # THEN ACCEPTED, no plan, no plan id, and the executor can see the change
    assert gcs.take_one("MISSION_ACK").type == ACCEPTED
    assert bench.store.mission().items == () and bench.server.opaque_id() == 0
    assert bench.store.generation > generation
    assert bench.server.current_message().total == 0xFFFF


def test_an_item_out_of_sequence_is_answered_invalid_sequence_and_the_upload_goes_on():
    # GIVEN an upload of 4 items expecting item 1
    bench = Bench()
    gcs = bench.gcs()
    plan = waypoints(4)
    gcs.send(count_message(4))
    gcs.take()
    gcs.send(item_int_message(plan[0]))
    gcs.take()
    # WHEN item 2 arrives instead THEN INVALID_SEQUENCE at once (ArduPilot) and item 1 is asked for again
    gcs.send(item_int_message(plan[2]))
    ack, request = [m for m in gcs.take() if m.get_type() != "STATUSTEXT"]
    assert ack.get_type() == "MISSION_ACK" and ack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    assert addressed_to(gcs, ack) and ack.mission_type == MISSION
    assert request.get_type() == "MISSION_REQUEST_INT" and request.seq == 1
    # AND the upload is still in progress: the next right item is taken and the plan completes in order
    assert bench.server.upload_in_progress
    gcs.send(item_int_message(plan[1]))
    assert gcs.take_one("MISSION_REQUEST_INT").seq == 2
    # WHEN an item far behind arrives (not the one just accepted) THEN that is out of sequence too
    gcs.send(item_int_message(plan[0]))
    assert [m.get_type() for m in gcs.take()] == ["MISSION_ACK", "MISSION_REQUEST_INT"]
    for it in plan[2:]:
        gcs.send(item_int_message(it))
        last = gcs.take_one_of("MISSION_REQUEST_INT", "MISSION_ACK")
    assert last.get_type() == "MISSION_ACK" and last.type == ACCEPTED
    assert [it.x for it in bench.store.mission().items] == [it.x for it in plan]


def test_a_duplicate_of_the_item_just_accepted_is_no_error_and_gets_no_answer():
    # GIVEN an upload that has just accepted item 1 and asked for item 2
    bench = Bench()
    gcs = bench.gcs()
    plan = waypoints(3)
    gcs.send(count_message(3))
    for it in plan[:2]:
        gcs.take()
        gcs.send(item_int_message(it))
    assert gcs.take_one("MISSION_REQUEST_INT").seq == 2
    # WHEN item 1 arrives again (our retry crossed its first copy, or a router doubled it)
    gcs.send(item_int_message(plan[1]))
    # THEN no error ACK and no answer: the request for item 2 is already out
    assert gcs.take() == []
    # AND if that request was the one lost, the retry timer asks again, and the upload completes
    bench.run_for(RETRY_INTERVAL_US)
    assert gcs.take_one("MISSION_REQUEST_INT").seq == 2
    gcs.send(item_int_message(plan[2]))
    assert gcs.take_one("MISSION_ACK").type == ACCEPTED


def test_items_only_out_of_sequence_are_no_progress_and_the_upload_still_times_out():
    # GIVEN an upload WHEN the GCS sends only wrong items for the whole transfer timeout
    bench = Bench()
    gcs = bench.gcs()
    gcs.send(count_message(3))
    gcs.take()
    for _ in range(TRANSFER_TIMEOUT_US // RETRY_INTERVAL_US):
        gcs.send(item_int_message(waypoints(3)[2]))
        bench.run_for(RETRY_INTERVAL_US)
    # THEN it is abandoned as stalled, with OPERATION_CANCELLED, after the unchanged timeout
    acks = [m.type for m in gcs.take() if m.get_type() == "MISSION_ACK"]
    assert acks[-1] == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert set(acks[:-1]) == {mavlink.MAV_MISSION_INVALID_SEQUENCE}
    assert not bench.server.upload_in_progress


def test_clear_all_clears_and_acks_and_is_refused_during_an_upload():
    # GIVEN a stored plan
    bench = Bench()
    gcs = bench.gcs()
    gcs.upload(waypoints(2))
    # WHEN MISSION_CLEAR_ALL arrives during an upload THEN ERROR and the plan stays
    gcs.send(count_message(1))
    gcs.take()
    gcs.send(mavlink.MAVLink_mission_clear_all_message(VEHICLE_SYSID, VEHICLE_COMPID, MISSION))
    assert gcs.take_one("MISSION_ACK").type == mavlink.MAV_MISSION_ERROR
    assert len(bench.store.mission().items) == 2
    # WHEN the upload is cancelled by the GCS and it clears again THEN ACCEPTED and empty
    gcs.send(ack_message(mavlink.MAV_MISSION_OPERATION_CANCELLED))
    gcs.send(mavlink.MAVLink_mission_clear_all_message(VEHICLE_SYSID, VEHICLE_COMPID, MISSION))
    assert gcs.take_one("MISSION_ACK").type == ACCEPTED
    assert bench.store.mission().items == ()
    # AND MAV_MISSION_TYPE_ALL clears every supported type
    gcs.upload(waypoints(2))
    gcs.send(mavlink.MAVLink_mission_clear_all_message(VEHICLE_SYSID, VEHICLE_COMPID, mavlink.MAV_MISSION_TYPE_ALL))
    ack = gcs.take_one("MISSION_ACK")
    assert (ack.type, ack.mission_type) == (ACCEPTED, mavlink.MAV_MISSION_TYPE_ALL)
    assert bench.store.mission().items == ()


def test_a_cancel_from_the_uploading_gcs_ends_the_upload_and_keeps_the_plan():
    # GIVEN a stored plan and an upload in progress
    bench = Bench()
    gcs = bench.gcs()
    gcs.upload(waypoints(2))
    old = bench.store.mission()
    gcs.send(count_message(3))
    gcs.send(item_int_message(waypoints(3)[0]))
    gcs.take()
    # WHEN the GCS answers our request with OPERATION_CANCELLED
    gcs.send(ack_message(mavlink.MAV_MISSION_OPERATION_CANCELLED))
    # THEN the vehicle is idle (no more requests) and the old plan is still there
    bench.run_for(RETRY_INTERVAL_US * 2)
    assert gcs.take() == [] and not bench.server.upload_in_progress
    assert bench.store.mission() is old


def test_a_gcs_refusing_request_int_gets_legacy_requests():
    # GIVEN an upload in progress
    bench = Bench()
    gcs = bench.gcs()
    gcs.send(count_message(1))
    gcs.take()
    # WHEN the GCS answers MISSION_REQUEST_INT with MISSION_ACK(UNSUPPORTED)
    gcs.send(ack_message(mavlink.MAV_MISSION_UNSUPPORTED))
    # THEN the vehicle asks again with MISSION_REQUEST, and a MISSION_ITEM completes the upload
    assert gcs.take_one("MISSION_REQUEST").seq == 0
    gcs.send(legacy_item_message(waypoints(1)[0], 47.0, 8.0))
    assert gcs.take_one("MISSION_ACK").type == ACCEPTED


# --- rejections ----------------------------------------------------------------------------------

def with_item(index: int, **changes) -> list[MissionItem]:
    """Three waypoints with item `index` changed."""
    plan = waypoints(3)
    plan[index] = dataclasses.replace(plan[index], **changes)
    return plan


REJECTIONS = {
    "terrain frame": (with_item(1, frame=mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT),
                      mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    "ENU frame": (with_item(1, frame=mavlink.MAV_FRAME_LOCAL_ENU), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    "waypoint in MISSION frame": (with_item(1, frame=MISSION_FRAME), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    "loiter turns": (with_item(1, command=mavlink.MAV_CMD_NAV_LOITER_TURNS), mavlink.MAV_MISSION_UNSUPPORTED),
    "set mission current as an item": (with_item(1, command=mavlink.MAV_CMD_DO_SET_MISSION_CURRENT,
                                                 frame=MISSION_FRAME), mavlink.MAV_MISSION_UNSUPPORTED),
    "negative hold time": (with_item(1, param1=-1.0), mavlink.MAV_MISSION_INVALID_PARAM1),
    "negative acceptance radius": (with_item(1, param2=-0.5), mavlink.MAV_MISSION_INVALID_PARAM2),
    "infinite yaw": (with_item(1, param4=math.inf), mavlink.MAV_MISSION_INVALID_PARAM4),
    "latitude beyond 90": (with_item(1, x=900_000_001), mavlink.MAV_MISSION_INVALID_PARAM5_X),
    "longitude beyond -180": (with_item(1, y=-1_800_000_001), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
    "NaN altitude": (with_item(1, z=NAN), mavlink.MAV_MISSION_INVALID_PARAM7),
    "loiter without a time": (with_item(1, command=mavlink.MAV_CMD_NAV_LOITER_TIME, param1=NAN),
                              mavlink.MAV_MISSION_INVALID_PARAM1),
    "jump beyond the plan": (with_item(2, command=mavlink.MAV_CMD_DO_JUMP, frame=MISSION_FRAME, param1=3.0),
                             mavlink.MAV_MISSION_INVALID_PARAM1),
    "jump to itself": (with_item(2, command=mavlink.MAV_CMD_DO_JUMP, frame=MISSION_FRAME, param1=2.0),
                       mavlink.MAV_MISSION_INVALID_PARAM1),
    "negative jump repeat": (with_item(2, command=mavlink.MAV_CMD_DO_JUMP, frame=MISSION_FRAME, param1=0.0,
                                       param2=-1.0), mavlink.MAV_MISSION_INVALID_PARAM2),
    "unknown speed type": (with_item(1, command=mavlink.MAV_CMD_DO_CHANGE_SPEED, frame=MISSION_FRAME, param1=7.0),
                           mavlink.MAV_MISSION_INVALID_PARAM1),
    "delay until a time of day": (with_item(1, command=mavlink.MAV_CMD_NAV_DELAY, frame=MISSION_FRAME, param1=-1.0),
                                  mavlink.MAV_MISSION_INVALID_PARAM1),
    "speed between the sentinels": (with_item(1, command=mavlink.MAV_CMD_DO_CHANGE_SPEED, frame=MISSION_FRAME,
                                              param1=1.0, param2=-1.5), mavlink.MAV_MISSION_INVALID_PARAM2),
}


@pytest.mark.parametrize("case", REJECTIONS, ids=list(REJECTIONS))
def test_a_bad_item_ends_the_upload_with_its_code_and_keeps_the_old_plan(case):
    # GIVEN a stored plan and a new upload containing a bad item
    plan, expected = REJECTIONS[case]
    bench = Bench()
    gcs = bench.gcs()
    gcs.upload(waypoints(1))
    old = bench.store.mission()
    # WHEN it is uploaded, each requested item in turn
    gcs.send(count_message(len(plan)))
    for _ in range(len(plan) + 1):
        answers = gcs.take()
        if answers[0].get_type() != "MISSION_REQUEST_INT":
            break
        gcs.send(item_int_message(plan[answers[0].seq]))
    # THEN the ACK carries the specific code, a STATUSTEXT says why (in chunks if long), and the old plan is intact
    assert answers[0].get_type() == "MISSION_ACK" and {m.get_type() for m in answers[1:]} == {"STATUSTEXT"}
    assert [m.chunk_seq for m in answers[1:]] == list(range(len(answers) - 1))
    assert answers[0].type == expected and addressed_to(gcs, answers[0])
    assert bench.store.mission() is old
    # AND the transfer is over: no re-request follows, a further item is an error
    bench.run_for(RETRY_INTERVAL_US * 2)
    assert gcs.take() == []
    gcs.send(item_int_message(plan[-1]))
    assert gcs.take_one("MISSION_ACK").type == mavlink.MAV_MISSION_ERROR


def test_a_count_beyond_capacity_is_no_space():
    # GIVEN a vehicle holding at most MAX_MISSION_ITEMS items
    bench = Bench()
    gcs = bench.gcs()
    # WHEN one more is announced THEN NO_SPACE
    gcs.send(count_message(MAX_MISSION_ITEMS + 1))
    assert gcs.take_one("MISSION_ACK").type == mavlink.MAV_MISSION_NO_SPACE
    assert not bench.server.upload_in_progress
    # WHEN exactly the capacity is announced THEN the upload starts
    gcs.send(count_message(MAX_MISSION_ITEMS))
    assert gcs.take_one("MISSION_REQUEST_INT").seq == 0


def test_an_unknown_mission_type_is_unsupported_for_every_operation():
    # GIVEN a stored flight plan, and a mission type common.xml does not define (3)
    mission_type = 3
    bench = Bench()
    gcs = bench.gcs()
    gcs.upload(waypoints(2))
    old = bench.store.mission()
    # WHEN a GCS uploads, downloads, requests, sends an item or clears a plan of that type
    for message in (count_message(1, mission_type), request_list_message(mission_type),
                    request_int_message(0, mission_type), item_int_message(waypoints(1)[0], mission_type),
                    mavlink.MAVLink_mission_clear_all_message(VEHICLE_SYSID, VEHICLE_COMPID, mission_type)):
        gcs.send(message)
        # THEN each is answered UNSUPPORTED for that type, and the flight plan is untouched
        ack = gcs.take_one("MISSION_ACK")
        assert (ack.type, ack.mission_type) == (mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
    assert bench.store.mission() is old


def test_a_second_gcs_is_denied_while_an_upload_is_in_progress():
    # GIVEN GCS A uploading, to a server that holds downloads back meanwhile (ArduPilot's way)
    bench = Bench(download_during_upload=False)
    gcs_a, gcs_b = bench.gcs("a"), bench.gcs("b", system_id=254)
    plan = waypoints(2, z=20.0)
    gcs_a.send(count_message(2))
    gcs_a.take()
    # WHEN GCS B starts an upload, sends an item, or asks to download
    for message in (count_message(1), item_int_message(waypoints(1, z=99.0)[0]), request_list_message()):
        gcs_b.send(message)
        # THEN B is denied, at B's address
        ack = gcs_b.take_one("MISSION_ACK")
        assert ack.type == mavlink.MAV_MISSION_DENIED and addressed_to(gcs_b, ack)
    # AND A's upload goes on unaffected
    assert gcs_a.take() == []
    for it in plan:
        gcs_a.send(item_int_message(it))
    assert gcs_a.take()[-1].type == ACCEPTED
    assert [it.z for it in bench.store.mission().items] == [20.0, 20.0]
    # AND afterwards B may upload
    assert gcs_b.upload(waypoints(1, z=30.0)).type == ACCEPTED


def test_messages_for_another_vehicle_are_ignored():
    # GIVEN a vehicle with sysid 1 WHEN a count addressed to sysid 2 arrives THEN no answer, no upload
    bench = Bench()
    gcs = bench.gcs()
    gcs.send(mavlink.MAVLink_mission_count_message(2, VEHICLE_COMPID, 3, MISSION))
    assert gcs.take() == [] and not bench.server.upload_in_progress


# --- plan id ---------------------------------------------------------------------------------------

def test_the_plan_id_changes_with_each_new_plan_and_is_zero_without_one():
    # GIVEN three commits: plan A, plan B, plan A again
    bench = Bench()
    gcs = bench.gcs()
    ids = []
    for plan in (waypoints(3, z=20.0), waypoints(3, z=21.0), waypoints(3, z=20.0)):
        gcs.upload(plan)
        ids.append(bench.server.opaque_id())
    # THEN every plan has a nonzero id, different plans differ, and identical content is recognised
    assert all(ids) and ids[0] != ids[1] and ids[2] == ids[0]
    # AND clearing leaves no id
    gcs.send(count_message(0))
    assert bench.server.opaque_id() == 0


def extension_uint32s(message, base_class, n: int) -> tuple[int, ...]:
    """The `n` uint32 extension fields after `base_class`'s payload in `message` as the vehicle
    packs it for MAVLink 2 (trailing zeros the packing strips put back). pymavlink 2.4.50's own
    decoder drops them: it is the wire that is checked here."""
    packet = message.pack(mavlink.MAVLink(None, srcSystem=VEHICLE_SYSID, srcComponent=VEHICLE_COMPID))
    payload = packet[10:10 + packet[1]]
    size = base_class.unpacker.size
    return struct.unpack(f"<{n}I", payload[size:].ljust(4 * n, b"\0"))


def test_the_plan_id_is_on_the_wire_in_ack_count_and_mission_current():
    # GIVEN a completed upload WHEN the plan is listed THEN ACK, COUNT and MISSION_CURRENT carry its id
    bench = Bench()
    gcs = bench.gcs()
    gcs.send(count_message(2))
    for it in waypoints(2):
        gcs.take()
        gcs.send(item_int_message(it))
    assert gcs.take_one("MISSION_ACK").type == ACCEPTED  # a common-dialect decoder reads it as before
    plan_id = bench.server.opaque_id()
    assert plan_id != 0
    sent = [m for m in bench.server_sent if m.get_type() == "MISSION_ACK"]
    assert extension_uint32s(sent[-1], mavlink.MAVLink_mission_ack_message, 1) == (plan_id,)
    gcs.send(request_list_message())
    count = [m for m in bench.server_sent if m.get_type() == "MISSION_COUNT"][-1]
    assert extension_uint32s(count, mavlink.MAVLink_mission_count_message, 1) == (plan_id,)
    # mission_id, then no fence and no rally plan (0)
    current = bench.server.current_message()
    assert extension_uint32s(current, mavlink.MAVLink_mission_current_message, 3) == (plan_id, 0, 0)
    assert gcs.take_one("MISSION_COUNT").count == 2
    # AND an error ACK carries no plan id
    gcs.send(item_int_message(waypoints(3)[2]))
    error = [m for m in bench.server_sent if m.get_type() == "MISSION_ACK"][-1]
    assert error.type == mavlink.MAV_MISSION_ERROR
    assert extension_uint32s(error, mavlink.MAVLink_mission_ack_message, 1) == (0,)


def test_the_plan_ids_are_left_off_over_mavlink1():
    bench = Bench()
    bench.gcs().upload(waypoints(2))
    current = bench.server.current_message()
    packet = current.pack(mavlink.MAVLink(None, srcSystem=VEHICLE_SYSID, srcComponent=VEHICLE_COMPID),
                          force_mavlink1=True)
    assert packet[0] == 0xFE and packet[1] == mavlink.MAVLink_mission_current_message.unpacker.size


# --- current item ----------------------------------------------------------------------------------

def test_set_current_moves_the_current_item_and_broadcasts_mission_current():
    # GIVEN a 4-item plan
    bench = Bench()
    gcs, other = bench.gcs("a"), bench.gcs("b", system_id=254)
    gcs.upload(waypoints(4))
    other.take()
    # WHEN a GCS sends MISSION_SET_CURRENT(2)
    gcs.send(mavlink.MAVLink_mission_set_current_message(VEHICLE_SYSID, VEHICLE_COMPID, 2))
    # THEN the current item is 2 and every peer gets MISSION_CURRENT(2, total 4)
    assert bench.store.current_seq == 2
    for peer in (gcs, other):
        current = peer.take_one("MISSION_CURRENT")
        assert (current.seq, current.total) == (2, 4)


def test_set_current_to_a_missing_item_changes_nothing_and_says_so():
    # GIVEN a 4-item plan at item 1
    bench = Bench()
    gcs = bench.gcs()
    gcs.upload(waypoints(4))
    assert bench.server.set_current(1)
    gcs.take()
    # WHEN a GCS asks for item 4
    gcs.send(mavlink.MAVLink_mission_set_current_message(VEHICLE_SYSID, VEHICLE_COMPID, 4))
    # THEN the current item stays, and a STATUSTEXT (not MISSION_CURRENT) is broadcast (spec)
    assert bench.store.current_seq == 1
    assert [m.get_type() for m in gcs.take()] == ["STATUSTEXT"]


def test_mission_current_reports_state_from_the_executor_and_no_mission_when_empty():
    # GIVEN an executor reporting an active mission in mission mode
    bench = Bench(mission_status=lambda: (MissionState.ACTIVE, True))
    gcs = bench.gcs()
    # WHEN there is no plan THEN NO_MISSION with total UINT16_MAX, whatever the executor says
    current = bench.server.current_message()
    assert (current.seq, current.total, current.mission_state) == (0, 0xFFFF, mavlink.MISSION_STATE_NO_MISSION)
    # WHEN a plan is stored THEN its size and the executor's state
    gcs.upload(waypoints(3))
    current = bench.server.current_message()
    assert (current.total, current.mission_state, current.mission_mode) == (3, mavlink.MISSION_STATE_ACTIVE, 1)


def test_the_current_item_after_an_upload_is_the_one_flagged_current():
    # GIVEN a plan whose item 2 is flagged current WHEN it is uploaded THEN item 2 is current
    bench = Bench()
    gcs = bench.gcs()
    plan = waypoints(4)
    plan[2] = MissionItem(2, REL_INT, WAYPOINT, 1, 1, 0.0, 0.0, 0.0, 0.0, LAT_E7, LON_E7, 5.0)
    gcs.upload(plan)
    assert bench.store.current_seq == 2


# --- ArduPilot profile: item 0 is home ---------------------------------------------------------------

def test_item0_is_home_keeps_home_as_uploaded_and_flies_from_item_1():
    # GIVEN the ArduPilot convention and a plan of home + 3 waypoints, home flagged current as QGC may
    bench = Bench(item0_is_home=True)
    gcs = bench.gcs()
    home = item(0, WAYPOINT, frame=mavlink.MAV_FRAME_GLOBAL, z=488.0, current=1)
    plan = [home] + waypoints(4)[1:]
    # WHEN it is uploaded
    assert gcs.upload(plan).type == ACCEPTED
    # THEN home is stored and returned as uploaded, the first real item is current, total excludes home
    count, received = gcs.download()
    assert count.count == 4 and message_fields(received[0]) == stored_fields(home)
    assert [m.current for m in received] == [0, 1, 0, 0]
    assert bench.server.current_message().total == 3
    # AND home cannot be made current
    assert not bench.server.set_current(0) and bench.store.current_seq == 1


def test_item0_is_home_makes_item_0_no_jump_target():
    # GIVEN the ArduPilot convention WHEN a DO_JUMP to item 0 (home) is uploaded THEN INVALID_PARAM1
    plan = with_item(2, command=mavlink.MAV_CMD_DO_JUMP, frame=MISSION_FRAME, param1=0.0)
    ardupilot, px4 = Bench(item0_is_home=True), Bench()
    assert ardupilot.gcs().upload(plan).type == mavlink.MAV_MISSION_INVALID_PARAM1
    # AND without it (PX4) the same jump is valid
    assert px4.gcs().upload(plan).type == ACCEPTED


# --- store ---------------------------------------------------------------------------------------------

def test_store_replace_refuses_misnumbered_items_and_keeps_the_old_plan():
    # GIVEN a store with a plan WHEN items numbered 0, 2 are offered THEN ValueError, nothing changes
    store = MissionStore()
    store.replace(MISSION, waypoints(2))
    old, generation = store.mission(), store.generation
    with pytest.raises(ValueError):
        store.replace(MISSION, [waypoints(3)[0], waypoints(3)[2]])
    assert store.mission() is old and store.generation == generation


def test_the_server_survives_arbitrary_mission_messages():
    # GIVEN a stored plan and a peer sending random mission messages with random fields
    rng = random.Random(3)
    bench = Bench()
    gcs = bench.gcs()
    gcs.upload(waypoints(3))
    factories = [
        lambda: count_message(rng.randrange(0, 20), rng.choice([0, 1, 2, 255, 9])),
        lambda: item_int_message(MissionItem(rng.randrange(0, 20), rng.randrange(0, 12), rng.randrange(0, 300),
                                             rng.randrange(0, 3), rng.randrange(0, 2),
                                             *(rng.choice([NAN, -1.0, 0.0, 3.0, math.inf]) for _ in range(4)),
                                             rng.randrange(-2**31, 2**31), rng.randrange(-2**31, 2**31),
                                             rng.choice([NAN, 10.0])), rng.choice([0, 1])),
        lambda: request_list_message(rng.choice([0, 1, 255])),
        lambda: request_int_message(rng.randrange(0, 20), rng.choice([0, 2])),
        lambda: ack_message(rng.randrange(0, 16), rng.choice([0, 1])),
        lambda: mavlink.MAVLink_mission_set_current_message(VEHICLE_SYSID, VEHICLE_COMPID, rng.randrange(0, 20)),
        lambda: mavlink.MAVLink_mission_clear_all_message(VEHICLE_SYSID, VEHICLE_COMPID, rng.choice([0, 1, 255])),
    ]
    # WHEN thousands arrive, with time passing
    for _ in range(3000):
        gcs.send(rng.choice(factories)())
        bench.run_for(rng.choice([0, TICK_US, RETRY_INTERVAL_US]))
    # THEN nothing raised, and whatever is stored is a whole plan whose every item passes validation
    items = bench.store.mission().items
    assert [it.seq for it in items] == list(range(len(items)))
    assert all(check_item(it, len(items)).accepted for it in items)


# --- params PX4 does not read --------------------------------------------------------------------

INT32_MAX, INT32_MIN = 2**31 - 1, -2**31
RTL, TAKEOFF, DELAY = (mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_DELAY)
GLOBAL_INT = mavlink.MAV_FRAME_GLOBAL_INT

RESERVED_PARAM_ITEMS = {
    # PX4's own regression cases (its param-validation script), then ours
    "waypoint": (item(0, WAYPOINT, GLOBAL_INT, (0.0, 2.0, NAN, NAN), z=50.0), ACCEPTED),
    "waypoint with param3": (item(0, WAYPOINT, GLOBAL_INT, (0.0, 2.0, 1.0, NAN), z=50.0),
                             mavlink.MAV_MISSION_INVALID_PARAM3),
    "rtl with param1": (item(0, RTL, GLOBAL_INT, (1.0, NAN, NAN, NAN), z=50.0), mavlink.MAV_MISSION_INVALID_PARAM1),
    # in a position frame x, y, z are the item's position, not params (PX4's script: ACCEPTED)
    "rtl with a position": (item(0, RTL, GLOBAL_INT, (NAN,) * 4, z=50.0), ACCEPTED),
    "rtl in the mission frame": (item(0, RTL, MISSION_FRAME, (NAN,) * 4, x=0, y=0, z=0.0), ACCEPTED),
    "delay with x": (item(0, DELAY, MISSION_FRAME, (10.0, NAN, NAN, NAN), x=42, y=0, z=0.0),
                     mavlink.MAV_MISSION_INVALID_PARAM5_X),
    "delay": (item(0, DELAY, MISSION_FRAME, (10.0, NAN, NAN, NAN), x=0, y=0, z=0.0), ACCEPTED),
    "delay with x, y not used": (item(0, DELAY, MISSION_FRAME, (10.0, NAN, NAN, NAN), x=INT32_MAX, y=INT32_MIN,
                                      z=NAN), ACCEPTED),
    "delay with z": (item(0, DELAY, MISSION_FRAME, (10.0, NAN, NAN, NAN), x=0, y=0, z=1.0),
                     mavlink.MAV_MISSION_INVALID_PARAM7),
    "takeoff with param2": (item(0, TAKEOFF, GLOBAL_INT, (NAN, 5.0, NAN, NAN), z=50.0),
                            mavlink.MAV_MISSION_INVALID_PARAM2),
    "takeoff with QGC's pitch": (item(0, TAKEOFF, GLOBAL_INT, (-1.0, NAN, NAN, NAN), z=50.0), ACCEPTED),
    "disarm item with param3": (item(0, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, MISSION_FRAME, (0.0, 0.0, 1.0, NAN),
                                     x=0, y=0, z=0.0), mavlink.MAV_MISSION_INVALID_PARAM3),
    # not in PX4's table: not checked (and a set of actuator values is an item this vehicle flies)
    "actuator set": (item(0, mavlink.MAV_CMD_DO_SET_ACTUATOR, MISSION_FRAME, (0.5, -1.0, NAN, NAN), x=INT32_MAX,
                          y=INT32_MAX, z=0.0), ACCEPTED),
    # the frame is judged first
    "rtl with param1 in a terrain frame": (item(0, RTL, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, (1.0, NAN, NAN, NAN)),
                                           mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
}


@pytest.mark.parametrize("case", RESERVED_PARAM_ITEMS, ids=list(RESERVED_PARAM_ITEMS))
def test_px4_refuses_an_item_setting_a_param_its_command_does_not_read(case):
    plan_item, expected = RESERVED_PARAM_ITEMS[case]
    gcs = Bench(rejects_reserved_params=True).gcs()
    ack = gcs.upload([plan_item])
    assert ack.type == expected


def test_px4_judges_a_legacy_mission_frame_item_s_float_x_y_nan_and_zero_as_unset():
    bench = Bench(rejects_reserved_params=True)
    gcs = bench.gcs()
    for x, y, expected in ((NAN, NAN, ACCEPTED), (0.0, 0.0, ACCEPTED), (4.0, 2.0, mavlink.MAV_MISSION_INVALID_PARAM5_X)):
        delay = item(0, DELAY, MISSION_FRAME, (10.0, NAN, NAN, NAN), x=0, y=0, z=0.0)
        gcs.send(count_message(1))
        gcs.take_one("MISSION_REQUEST_INT")
        gcs.send(legacy_item_message(delay, x, y))
        assert gcs.take_one("MISSION_ACK").type == expected


def test_without_that_rule_the_same_items_are_judged_on_their_values_only():
    # ArduPilot ignores what it does not read: the RTL with param1 set, the delay with x and the
    # disarm item with param3 are plans
    for case in ("rtl with param1", "delay with x", "disarm item with param3"):
        plan_item, _ = RESERVED_PARAM_ITEMS[case]
        assert Bench().gcs().upload([plan_item]).type == ACCEPTED


def test_every_item_of_the_flight_plan_sets_only_params_px4_reads():
    assert Bench(rejects_reserved_params=True).gcs().upload(flight_plan()).type == ACCEPTED
