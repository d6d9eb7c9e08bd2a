"""Geofence and rally plans over the mission protocol, as QGroundControl's Plan view sends them.

The Plan view's upload is three transactions in a row, each with its own MISSION_COUNT and final
MISSION_ACK: the mission, then the fence (MAV_MISSION_TYPE_FENCE), then the rally points
(MAV_MISSION_TYPE_RALLY). Each plan must come back exactly as sent and independently of the others
(devguide services/mission.md, "Mission Types"); bad fences get the refusal of the profile's
autopilot (slidequad_fc/plan_checks.py) and leave the stored fence as it was.
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink

from slidequad_fc.mission_items import MissionItem
from slidequad_fc.plan_checks import ARDUPILOT_RULES, PX4_RULES, fence_plan
from tests.mavlink.mission_bench import (ACCEPTED, Bench, CIRCLE_IN, EXCLUSION, FENCE, INCLUSION, MISSION, NAN, RALLY,
                                         RALLY_POINT, VEHICLE_COMPID, VEHICLE_SYSID, ack_message, count_message,
                                         fence_item, item_int_message, legacy_item_message, message_fields, qgc_fence,
                                         rally_items, request_int_message, request_list_message, square, stored_fields,
                                         upload, waypoints)


PROFILES = {"px4": dict(plan_rules=PX4_RULES),
            "ardupilot": dict(plan_rules=ARDUPILOT_RULES, item0_is_home=True, download_during_upload=False)}
# the refusal of a fence that is wrong as a whole (PX4 main INVALID_PARAM1, ArduPilot MAV_MISSION_ERROR)
PLAN_ERROR = {"px4": mavlink.MAV_MISSION_INVALID_PARAM1, "ardupilot": mavlink.MAV_MISSION_ERROR}


def download(gcs, mission_type):
    gcs.send(request_list_message(mission_type))
    count = gcs.take_one("MISSION_COUNT")
    received = []
    for seq in range(count.count):
        gcs.send(request_int_message(seq, mission_type))
        received.append(gcs.take_one("MISSION_ITEM_INT"))
    gcs.send(ack_message(ACCEPTED, mission_type))
    return count, received


@pytest.mark.parametrize("profile", PROFILES)
def test_qgc_plan_view_sequence_round_trips_each_type_exactly_and_independently(profile):
    bench = Bench(**PROFILES[profile])
    gcs = bench.gcs()
    plans = {MISSION: waypoints(3), FENCE: qgc_fence(), RALLY: rally_items()}
    # WHEN QGC uploads the mission, then the fence, then the rally points, one transaction each
    acks, built = {}, {}  # the ACK as decoded, and as the server built it (with its MAVLink 2 extension)
    for mission_type, items in plans.items():
        acks[mission_type] = upload(gcs, items, mission_type)
        built[mission_type] = bench.server_sent[-1]
    # THEN each is ACCEPTED for its own type with its own plan id
    for mission_type, ack in acks.items():
        assert (ack.type, ack.mission_type) == (ACCEPTED, mission_type)
        assert built[mission_type].opaque_id == bench.store.mission(mission_type).opaque_id != 0
    assert len({ack.opaque_id for ack in built.values()}) == 3
    # AND each downloads exactly as sent, with its own count and id
    for mission_type, items in plans.items():
        count, received = download(gcs, mission_type)
        assert (count.count, count.mission_type) == (len(items), mission_type)
        assert [message_fields(m) for m in received] == [stored_fields(i) for i in items]
        assert {m.mission_type for m in received} == {mission_type}
    # AND MISSION_CURRENT names the three plans
    current = bench.server.current_message()
    assert (current.mission_id, current.fence_id, current.rally_points_id) == tuple(
        built[t].opaque_id for t in (MISSION, FENCE, RALLY))
    # WHEN the fence alone is cleared THEN the mission and the rally points stay
    gcs.send(mavlink.MAVLink_mission_clear_all_message(VEHICLE_SYSID, VEHICLE_COMPID, FENCE))
    assert (gcs.take_one("MISSION_ACK").type, bench.store.mission(FENCE).items) == (ACCEPTED, ())
    assert len(bench.store.mission(MISSION).items) == 3 and len(bench.store.mission(RALLY).items) == 3
    # WHEN everything is cleared (MAV_MISSION_TYPE_ALL) THEN every plan is empty
    gcs.send(mavlink.MAVLink_mission_clear_all_message(VEHICLE_SYSID, VEHICLE_COMPID, mavlink.MAV_MISSION_TYPE_ALL))
    assert gcs.take_one("MISSION_ACK").type == ACCEPTED
    assert all(bench.store.mission(t).items == () for t in plans)


def test_the_fence_plan_reads_as_its_shapes():
    plan = fence_plan(qgc_fence())
    assert [(p.inclusion, len(p.vertices_deg)) for p in plan.polygons] == [(True, 4), (False, 4)]
    assert [(c.inclusion, c.radius_m) for c in plan.circles] == [(False, 12.5)]


def bad_fences():
    """(name, items, {profile: (result, at which seq the refusal comes: None = the last item)})."""
    two = square(0, INCLUSION, 10_000, count=2.0)[:2]
    nan_param = [fence_item(0, CIRCLE_IN, NAN)]
    negative_radius = [fence_item(0, CIRCLE_IN, -5.0)]
    short_run = square(0, INCLUSION, 10_000, count=5.0)[:4]  # param1 says 5, 4 vertices follow
    mixed = square(0, INCLUSION, 10_000)[:2] + [fence_item(2, EXCLUSION, 4.0), fence_item(3, EXCLUSION, 4.0)]
    rally_in_fence = [fence_item(0, RALLY_POINT, 0.0)]
    waypoint_in_fence = [fence_item(0, mavlink.MAV_CMD_NAV_WAYPOINT, 0.0)]
    local = [fence_item(0, CIRCLE_IN, 10.0, frame=mavlink.MAV_FRAME_LOCAL_NED)]
    return [
        ("2 vertices", two, {"px4": (mavlink.MAV_MISSION_INVALID_PARAM1, 0), "ardupilot": (PLAN_ERROR["ardupilot"], None)}),
        ("NaN radius", nan_param, {p: (mavlink.MAV_MISSION_INVALID_PARAM1, 0) for p in PROFILES}),
        ("negative radius", negative_radius,
         {"px4": (mavlink.MAV_MISSION_INVALID_PARAM1, 0), "ardupilot": (PLAN_ERROR["ardupilot"], None)}),
        ("count does not match", short_run, {p: (PLAN_ERROR[p], None) for p in PROFILES}),
        ("mixed kinds", mixed, {p: (PLAN_ERROR[p], None) for p in PROFILES}),
        ("rally point in the fence", rally_in_fence, {p: (mavlink.MAV_MISSION_UNSUPPORTED, 0) for p in PROFILES}),
        ("waypoint in the fence", waypoint_in_fence, {p: (mavlink.MAV_MISSION_UNSUPPORTED, 0) for p in PROFILES}),
        ("local frame", local, {p: (mavlink.MAV_MISSION_UNSUPPORTED_FRAME, 0) for p in PROFILES}),
    ]


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("name, items, expected", bad_fences(), ids=[case[0] for case in bad_fences()])
def test_a_bad_fence_gets_the_autopilots_refusal_and_the_stored_fence_stays(profile, name, items, expected):
    bench = Bench(**PROFILES[profile])
    gcs = bench.gcs()
    assert upload(gcs, qgc_fence(), FENCE).type == ACCEPTED
    stored = bench.store.mission(FENCE)
    result, at_seq = expected[profile]
    gcs.send(count_message(len(items), FENCE))
    last_seq = None
    while True:
        answer = gcs.take_one_of("MISSION_REQUEST_INT", "MISSION_ACK")
        if answer.get_type() == "MISSION_ACK":
            break
        last_seq = answer.seq
        gcs.send(item_int_message(items[answer.seq], FENCE))
    assert (answer.type, answer.mission_type) == (result, FENCE)
    assert last_seq == (len(items) - 1 if at_seq is None else at_seq)
    assert bench.store.mission(FENCE) is stored
    assert not bench.server.upload_in_progress


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("count", [0xFFFF, 65])
def test_a_fence_beyond_capacity_is_no_space_and_the_stored_fence_stays(profile, count):
    bench = Bench(**PROFILES[profile])
    gcs = bench.gcs()
    assert upload(gcs, qgc_fence(), FENCE).type == ACCEPTED
    stored = bench.store.mission(FENCE)
    gcs.send(count_message(count, FENCE))
    answer = gcs.take_one_of("MISSION_ACK", "MISSION_REQUEST_INT")
    fits = count <= PROFILES[profile]["plan_rules"].fence_capacity
    assert answer.get_type() == ("MISSION_REQUEST_INT" if fits else "MISSION_ACK")
    if not fits:
        assert answer.type == mavlink.MAV_MISSION_NO_SPACE and bench.store.mission(FENCE) is stored


def test_nan_coordinates_in_a_legacy_fence_item_are_refused():
    bench = Bench()
    gcs = bench.gcs()
    assert upload(gcs, qgc_fence(), FENCE).type == ACCEPTED
    stored = bench.store.mission(FENCE)
    gcs.send(count_message(1, FENCE))
    gcs.take_one("MISSION_REQUEST_INT")
    vertex = fence_item(0, CIRCLE_IN, 10.0, frame=mavlink.MAV_FRAME_GLOBAL)
    message = legacy_item_message(vertex, NAN, 8.5)
    message.mission_type = FENCE
    gcs.send(message)
    ack = gcs.take_one("MISSION_ACK")
    assert (ack.type, ack.mission_type) == (mavlink.MAV_MISSION_INVALID_PARAM5_X, FENCE)
    assert bench.store.mission(FENCE) is stored


def test_a_fence_item_in_the_rally_plan_and_a_nan_rally_altitude_are_refused():
    bench = Bench()
    gcs = bench.gcs()
    assert upload(gcs, rally_items(), RALLY).type == ACCEPTED
    stored = bench.store.mission(RALLY)
    circle = fence_item(0, CIRCLE_IN, 10.0, mission_type=RALLY)
    assert upload(gcs, [circle], RALLY).type == mavlink.MAV_MISSION_UNSUPPORTED
    point = rally_items()[0]
    nan_z = MissionItem(0, point.frame, point.command, 1, 0, 0.0, 0.0, 0.0, 0.0, point.x, point.y, NAN, RALLY)
    assert upload(gcs, [nan_z], RALLY).type == mavlink.MAV_MISSION_INVALID_PARAM7
    assert bench.store.mission(RALLY) is stored


def test_a_fence_upload_leaves_a_running_mission_alone():
    bench = Bench()
    gcs = bench.gcs()
    upload(gcs, waypoints(3), MISSION)
    generation = bench.store.generation_of(MISSION)
    upload(gcs, qgc_fence(), FENCE)
    assert bench.store.generation_of(MISSION) == generation
    assert bench.store.generation_of(FENCE) == 1


def test_fence_and_rally_plans_persist_and_restore_exactly(tmp_path):
    from firmware_sim.runtime.state_file import VehicleStateFile
    from slidequad_fc.mission_items import MissionStore
    from slidequad_fc.params import ParamStore

    bench = Bench()
    gcs = bench.gcs()
    for mission_type, items in ((MISSION, waypoints(2)), (FENCE, qgc_fence()), (RALLY, rally_items())):
        assert upload(gcs, items, mission_type).type == ACCEPTED
    state = VehicleStateFile(tmp_path)
    state.save_mission(bench.store)
    booted = MissionStore()
    report = state.load(ParamStore(()), booted)
    assert report.clean and sorted(report.missions_restored) == [MISSION, FENCE, RALLY]
    for mission_type in (MISSION, FENCE, RALLY):
        assert booted.mission(mission_type) == bench.store.mission(mission_type)


def test_fence_status_reports_ardupilots_fence_and_nothing_for_px4():
    from types import SimpleNamespace

    from firmware_sim.emulator_params import default_store
    from firmware_sim.mavlink.profiles import PROFILES as AUTOPILOTS
    from firmware_sim.mavlink.telemetry import TelemetryBuilder
    from slidequad_fc.commander import Commander
    from slidequad_fc.geodesy import GeodeticPoint, LocalProjection
    from slidequad_fc.geofence import FenceResponse
    from slidequad_fc.mission_items import MissionStore

    origin = GeodeticPoint(47.397742, 8.545594, 488.0)
    store = default_store()
    store.set("FENCE_ENABLE", 1)
    store.set("FENCE_TYPE", 2)
    store.set("FENCE_RADIUS", 50.0)
    builds = {}
    for arducopter in (False, True):
        commander = Commander(store.values(), origin, MissionStore(), int(arducopter), arducopter)
        telemetry = TelemetryBuilder(SimpleNamespace(commander=commander), None, AUTOPILOTS["ardupilot"],
                                     LocalProjection(origin))
        if arducopter:
            assert telemetry.fence_status(0).breach_status == 0
            fence = commander.ardupilot_fence
            assert fence.update(2_500_000, (60.0, 0.0), 5.0, (0.0, 0.0), True, False) is FenceResponse.RTL
        builds[arducopter] = telemetry.fence_status(3_000_000)
    assert builds[False] is None
    status = builds[True]
    assert (status.breach_status, status.breach_count, status.breach_type, status.breach_time) == (
        1, 1, mavlink.FENCE_BREACH_BOUNDARY, 2500)


@pytest.mark.parametrize("params, present, enabled", [
    ({}, True, False),                                     # the circle and altitude fences configured, off
    ({"FENCE_ENABLE": 1}, True, True),
    ({"FENCE_ENABLE": 1, "FENCE_ACTION": 0}, True, False),  # report only: not shown enabled
    ({"FENCE_ENABLE": 1, "FENCE_TYPE": 4}, False, False),   # polygons only, none uploaded
])
def test_ardupilot_sys_status_shows_the_fence_as_ac_fence_reports_it_healthy_unbreached(monkeypatch, params, present,
                                                                                        enabled):
    from tests.mavlink.lockstep_gcs import connected_gcs, of_type
    for gcs in connected_gcs(monkeypatch, "ardupilot", params=params):
        status = of_type(gcs.run(1.5), "SYS_STATUS")[-1]
        bit = mavlink.MAV_SYS_STATUS_GEOFENCE
        # (MAVProxy says "fence breach" when the health bit is clear)
        assert (bool(status.onboard_control_sensors_present & bit), bool(status.onboard_control_sensors_enabled & bit),
                bool(status.onboard_control_sensors_health & bit)) == (present, enabled, True)
