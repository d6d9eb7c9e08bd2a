"""MissionTracker fed MAVLink messages as a vehicle sends them: progress, approach, requests, results."""

from __future__ import annotations

import math
import struct
from types import SimpleNamespace

import numpy as np
import pytest

from gcs_scripts import mission_client as mc
from gcs_scripts.mission_flight import MissionTracker, ParamChange
from gcs_scripts.plan_files import PlanItem

mavlink = mc.mavlink
ORIGIN = (47.397742, 8.545594, 488.0)


class FakeMaster:
    """What the tracker uses of a pymavlink connection: an encoder, `send`, and the autopilot type
    its HEARTBEATs told (`sysid_state`)."""

    def __init__(self, autopilot: int = mavlink.MAV_AUTOPILOT_PX4):
        self.mav = mavlink.MAVLink(None, 255, 190)
        self.sent = []
        self.mav.send = self.sent.append
        self.sysid_state = {1: SimpleNamespace(mav_autopilot=autopilot)}


def from_vehicle(message, sysid: int = 1, compid: int = 1):
    """`message` as it arrives from vehicle `sysid`: packed by it and parsed by us."""
    buf = message.pack(mavlink.MAVLink(None, sysid, compid))
    return mavlink.MAVLink(None).decode(bytearray(buf))


def local(t_ms: int, n: float, e: float, d: float):
    return from_vehicle(mavlink.MAVLink_local_position_ned_message(t_ms, n, e, d, 0, 0, 0))


def heartbeat(armed: bool):
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return from_vehicle(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                                          flags, 0, mavlink.MAV_STATE_ACTIVE, 3))


def waypoints(*points_ned):
    return [PlanItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_LOCAL_NED, (0.0, 0.3, 0.0, math.nan), *p)
            for p in points_ned]


def started_tracker(items, first_seq=0, land=True, changes=None, boot_ms=10_000, param_types=None,
                    autopilot=mavlink.MAV_AUTOPILOT_PX4):
    master = FakeMaster(autopilot)
    tracker = MissionTracker(master, 1, items, ORIGIN, ORIGIN[2], first_seq, land, changes, param_types)
    tracker.handle(local(boot_ms, 0.0, 0.0, 0.0))  # before the start: time only
    tracker.mark_started()
    return master, tracker


def test_times_count_from_the_start_and_reached_items_map_through_the_first_seq():
    # GIVEN a vehicle that keeps home as item 0 (ArduPilot): our item i is its seq i + 1
    items = waypoints((1.0, 0.0, -1.0), (1.0, 1.0, -1.0))
    master, tracker = started_tracker(items, first_seq=1, land=False)
    assert tracker.samples == []  # nothing recorded before the start
    tracker.handle(local(12_500, 1.0, 0.05, -1.0))
    tracker.handle(from_vehicle(mavlink.MAVLink_mission_item_reached_message(1)))
    tracker.handle(local(14_000, 1.0, 1.2, -1.0))
    tracker.handle(from_vehicle(mavlink.MAVLink_mission_item_reached_message(2)))
    # THEN both were reached, at the vehicle's times from the start, and the closest approaches are exact
    assert tracker.reached_s == {0: pytest.approx(2.5), 1: pytest.approx(4.0)}
    assert tracker.closest_m == [pytest.approx(0.05), pytest.approx(0.2)]
    assert tracker.finished and tracker.done  # no landing asked for
    report = tracker.report()
    assert report["all_reached"] and report["in_order"] and report["mission_time_s"] == 4.0


def test_the_last_item_sends_a_land_until_acked_and_done_waits_for_the_disarm():
    master, tracker = started_tracker(waypoints((0.0, 0.0, -1.0)))
    tracker.handle(local(10_100, 0.0, 0.0, -1.0))
    tracker.handle(from_vehicle(mavlink.MAVLink_mission_item_reached_message(0)))
    tracker.service(now_wall=100.0)
    tracker.service(now_wall=100.1)  # too soon to resend
    tracker.service(now_wall=100.6)  # resent: no ACK yet
    lands = [m for m in master.sent if m.get_type() == "COMMAND_LONG"]
    assert [m.command for m in lands] == [mavlink.MAV_CMD_NAV_LAND] * 2 and lands[0].target_system == 1
    tracker.handle(from_vehicle(mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_NAV_LAND,
                                                                    mavlink.MAV_RESULT_ACCEPTED)))
    tracker.service(now_wall=101.5)
    assert len([m for m in master.sent if m.get_type() == "COMMAND_LONG"]) == 2
    assert not tracker.done
    tracker.handle(from_vehicle(mavlink.MAVLink_extended_sys_state_message(0, mavlink.MAV_LANDED_STATE_ON_GROUND)))
    tracker.handle(heartbeat(armed=False))
    assert tracker.landed and tracker.disarmed and tracker.done and not tracker.errors


def test_a_disarm_before_the_end_aborts_with_an_error():
    master, tracker = started_tracker(waypoints((0.0, 0.0, -1.0), (1.0, 0.0, -1.0)))
    tracker.handle(heartbeat(armed=True))
    tracker.handle(heartbeat(armed=False))
    assert tracker.done and not tracker.finished
    assert tracker.errors == ["vehicle 1: disarmed before the mission finished"]


def test_an_in_flight_change_is_sent_when_its_item_becomes_current_and_the_held_value_recorded():
    change = ParamChange({"SQ_CTRL_MODE": 1.0}, at_item=1)
    master, tracker = started_tracker(waypoints((0.0, 0.0, -1.0), (1.0, 0.0, -1.0)), changes=[change])
    tracker.service(now_wall=0.0)
    assert master.sent == []  # item 0 is current
    tracker.handle(local(13_000, 0.5, 0.0, -1.0))
    tracker.handle(from_vehicle(mavlink.MAVLink_mission_current_message(1)))
    tracker.service(now_wall=1.0)
    (param_set,) = master.sent
    assert param_set.get_type() == "PARAM_SET" and param_set.param_id == "SQ_CTRL_MODE" and param_set.param_value == 1
    assert change.applied_s == pytest.approx(3.0)
    tracker.handle(from_vehicle(mavlink.MAVLink_param_value_message(b"SQ_CTRL_MODE", 1.0,
                                                                    mavlink.MAV_PARAM_TYPE_REAL32, 105, 7)))
    tracker.service(now_wall=1.1)
    assert change.results == {"SQ_CTRL_MODE": 1.0}
    assert tracker.report()["param_changes"] == [{"at_s": 3.0, "set": {"SQ_CTRL_MODE": 1.0},
                                                  "holds": {"SQ_CTRL_MODE": 1.0}}]


INT32 = mavlink.MAV_PARAM_TYPE_INT32


def int32_bytes(value: int) -> float:
    return struct.unpack("<f", struct.pack("<i", value))[0]


@pytest.mark.parametrize("autopilot, wire", [(mavlink.MAV_AUTOPILOT_PX4, int32_bytes(1)),
                                             (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 1.0)])
def test_an_in_flight_change_of_an_integer_carries_its_type_in_the_autopilots_encoding(autopilot, wire):
    # GIVEN SQ_CTRL_MODE read as INT32 before the flight, on a PX4 (bytewise) or ArduPilot (C-cast) vehicle
    change = ParamChange({"SQ_CTRL_MODE": 1.0}, after_s=0.0)
    master, tracker = started_tracker(waypoints((0.0, 0.0, -1.0)), changes=[change],
                                      param_types={"SQ_CTRL_MODE": INT32}, autopilot=autopilot)
    # WHEN the change is due THEN the PARAM_SET is INT32, the integer encoded as that autopilot does
    tracker.service(now_wall=0.0)
    (param_set,) = master.sent
    assert param_set.param_type == INT32 and struct.pack("<f", param_set.param_value) == struct.pack("<f", wire)
    # AND the echo, in the same encoding, is recorded as the integer
    tracker.handle(from_vehicle(mavlink.MAVLink_param_value_message(b"SQ_CTRL_MODE", wire, INT32, 105, 7)))
    tracker.service(now_wall=0.1)
    assert change.results == {"SQ_CTRL_MODE": 1}


def test_an_in_flight_change_the_type_cannot_hold_is_an_error_and_not_sent():
    change = ParamChange({"SQ_CTRL_MODE": 1.5}, after_s=0.0)
    master, tracker = started_tracker(waypoints((0.0, 0.0, -1.0)), changes=[change],
                                      param_types={"SQ_CTRL_MODE": INT32})
    tracker.service(now_wall=0.0)
    assert master.sent == [] and change.results == {}
    assert tracker.errors == ["vehicle 1: cannot set SQ_CTRL_MODE: 1.5 is not a whole number, as a "
                              "MAV_PARAM_TYPE_INT32 parameter needs"]


def test_messages_of_other_components_do_not_count_as_the_autopilot():
    master, tracker = started_tracker(waypoints((0.0, 0.0, -1.0)))
    camera = from_vehicle(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID,
                                                            0, 0, 0, 3), compid=100)
    tracker.handle(camera)
    assert not tracker.aborted


def test_the_trace_measures_cross_track_from_the_planned_path():
    items = waypoints((0.0, 0.0, -1.0), (2.0, 0.0, -1.0))
    master, tracker = started_tracker(items, land=False)
    for k, east in enumerate((0.0, 0.1, -0.3, 0.0)):
        tracker.handle(local(10_000 + 500 * k, 0.5 * k, east, -1.0))
    trace = tracker.trace()
    np.testing.assert_allclose(trace["cross_track_m"], [0.0, 0.1, 0.3, 0.0], atol=1e-12)
    np.testing.assert_allclose(trace["time_s"], [0.0, 0.5, 1.0, 1.5])
    np.testing.assert_allclose(trace["target_distance_m"][0], 0.0)


def test_a_home_set_again_at_arming_moves_the_planned_heights_with_it():
    # GIVEN a waypoint 2 m above home, home read before arming at the local origin's height
    item = PlanItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.3, 0.0, math.nan),
                    ORIGIN[0], ORIGIN[1], 2.0)
    master, tracker = started_tracker([item], land=False)
    # WHEN the vehicle arms and sets its home 0.14 m higher (its baro calibrated to the GNSS altitude)
    tracker.handle(from_vehicle(mavlink.MAVLink_home_position_message(
        int(ORIGIN[0] * 1e7), int(ORIGIN[1] * 1e7), round((ORIGIN[2] + 0.14) * 1000), 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)))
    # AND it flies to 2 m above that home
    tracker.handle(local(11_000, 0.0, 0.0, -2.14))
    # THEN it reached the waypoint where it was meant: 2 m above the home of the flight
    assert tracker.closest_m[0] == pytest.approx(0.0, abs=1e-6)
