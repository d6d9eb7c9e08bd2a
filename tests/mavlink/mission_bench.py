"""A MissionServer on a fake clock and a ground station that speaks the mission protocol to it through
real MAVLink encoding; the messages and plans of the mission, fence and rally tests."""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink

from tests.mavlink.fake_gcs import FakeGcs
from firmware_sim.runtime.clock import FakeClock
from firmware_sim.mavlink.mission import MissionServer
from slidequad_fc.mission_items import MissionItem, MissionStore


VEHICLE_SYSID, VEHICLE_COMPID = 1, 1
GCS_SYSID, GCS_COMPID = 255, mavlink.MAV_COMP_ID_MISSIONPLANNER
TICK_US = 10_000  # update at 100 Hz here (the vehicle calls it on every receive tick, 250 Hz)
NAN = float("nan")
LAT_E7, LON_E7 = 473_977_419, 85_455_938
REL_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
MISSION_FRAME = mavlink.MAV_FRAME_MISSION
WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
MISSION = mavlink.MAV_MISSION_TYPE_MISSION
ACCEPTED = mavlink.MAV_MISSION_ACCEPTED


def item(seq, command, frame=REL_INT, params=(0.0, 0.0, 0.0, 0.0), x=LAT_E7, y=LON_E7, z=10.0, current=0):
    return MissionItem(seq, frame, command, current, 1, *params, x, y, z, MISSION)


def flight_plan() -> list[MissionItem]:
    """Every accepted command and frame, NaN where the spec allows it, values exact in float32."""
    return [
        item(0, mavlink.MAV_CMD_NAV_TAKEOFF, params=(0.0, 0.0, 0.0, NAN), current=1),
        item(1, mavlink.MAV_CMD_NAV_WAYPOINT, params=(2.0, 0.5, 0.0, NAN), x=LAT_E7 + 1000, y=LON_E7 - 1000, z=15.0),
        item(2, mavlink.MAV_CMD_DO_CHANGE_SPEED, MISSION_FRAME, (1.0, 5.0, -1.0, 0.0), x=0, y=0, z=0.0),
        item(3, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_LOCAL_NED, (0.0, 1.0, 0.0, 90.0),
             x=12_500, y=-30_000, z=-5.0),  # 1.25 m north, 3 m west, 5 m up
        item(4, mavlink.MAV_CMD_NAV_LOITER_TIME, mavlink.MAV_FRAME_GLOBAL_INT, (3.0, 0.0, 0.0, NAN), z=500.25),
        item(5, mavlink.MAV_CMD_DO_JUMP, MISSION_FRAME, (1.0, 2.0, 0.0, 0.0), x=0, y=0, z=0.0),
        item(6, mavlink.MAV_CMD_NAV_LAND, params=(0.0, 0.0, 0.0, NAN), z=0.0),
        item(7, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, MISSION_FRAME, x=0, y=0, z=0.0),
        item(8, mavlink.MAV_CMD_NAV_LOITER_UNLIM, params=(0.0, 0.0, 2.0, NAN), z=12.0),
        item(9, mavlink.MAV_CMD_NAV_DELAY, MISSION_FRAME, (5.0, -1.0, -1.0, -1.0), x=0, y=0, z=0.0),
        item(10, mavlink.MAV_CMD_IMAGE_START_CAPTURE, MISSION_FRAME, (0.0, 2.0, 0.0, NAN), x=0, y=0, z=NAN),
    ]


def waypoints(n: int, z: float = 20.0) -> list[MissionItem]:
    return [item(i, mavlink.MAV_CMD_NAV_WAYPOINT, x=LAT_E7 + 100 * i, z=z) for i in range(n)]


def f32(value: float) -> bytes:
    return struct.pack("<f", value)


def wire_fields(frame, command, autocontinue, params, x, y, z):
    """What must survive a round trip bit for bit (floats compared as float32 bit patterns)."""
    return (frame, command, autocontinue, *map(f32, params), x, y, f32(z))


def stored_fields(it: MissionItem):
    return wire_fields(it.frame, it.command, it.autocontinue, (it.param1, it.param2, it.param3, it.param4),
                       it.x, it.y, it.z)


def message_fields(msg):
    return wire_fields(msg.frame, msg.command, msg.autocontinue, (msg.param1, msg.param2, msg.param3, msg.param4),
                       msg.x, msg.y, msg.z)


def item_int_message(it: MissionItem, mission_type: int = MISSION):
    return mavlink.MAVLink_mission_item_int_message(
        VEHICLE_SYSID, VEHICLE_COMPID, it.seq, it.frame, it.command, it.current, it.autocontinue,
        it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mission_type)


def legacy_item_message(it: MissionItem, x: float, y: float):
    return mavlink.MAVLink_mission_item_message(
        VEHICLE_SYSID, VEHICLE_COMPID, it.seq, it.frame, it.command, it.current, it.autocontinue,
        it.param1, it.param2, it.param3, it.param4, x, y, it.z, MISSION)


def count_message(n: int, mission_type: int = MISSION):
    return mavlink.MAVLink_mission_count_message(VEHICLE_SYSID, VEHICLE_COMPID, n, mission_type)


def request_list_message(mission_type: int = MISSION):
    return mavlink.MAVLink_mission_request_list_message(VEHICLE_SYSID, VEHICLE_COMPID, mission_type)


def request_int_message(seq: int, mission_type: int = MISSION):
    return mavlink.MAVLink_mission_request_int_message(VEHICLE_SYSID, VEHICLE_COMPID, seq, mission_type)


def ack_message(result: int, mission_type: int = MISSION):
    return mavlink.MAVLink_mission_ack_message(VEHICLE_SYSID, VEHICLE_COMPID, result, mission_type)


class Bench:
    """The server, its store and a fake clock; what it sends is packed as the vehicle and decoded."""

    def __init__(self, **server_options):
        self.clock = FakeClock()
        self.store = MissionStore()
        self._vehicle_encoder = mavlink.MAVLink(None, srcSystem=VEHICLE_SYSID, srcComponent=VEHICLE_COMPID)
        self.vehicle_decoder = mavlink.MAVLink(None)
        self._gcs_decoder = mavlink.MAVLink(None)
        self.outbox: list[tuple[object, object]] = []  # (target, decoded message), in send order
        self.server_sent: list = []  # the messages as the server built them, in send order
        self.server = MissionServer(self.store, VEHICLE_SYSID, VEHICLE_COMPID, self._on_send, **server_options)

    def _on_send(self, message, target):
        (decoded,) = self._gcs_decoder.parse_buffer(message.pack(self._vehicle_encoder))
        self.outbox.append((target, decoded))
        self.server_sent.append(message)

    def gcs(self, target="gcs-a", system_id=GCS_SYSID, component_id=GCS_COMPID) -> "Gcs":
        return Gcs(self, target, system_id, component_id)

    def current_us(self) -> int:
        return self.clock.now_us()

    def run_for(self, duration_us: int) -> None:
        """Let time pass, calling update at the runtime's rate."""
        end_us = self.clock.now_us() + duration_us
        while self.clock.now_us() < end_us:
            self.clock.advance_us(min(TICK_US, end_us - self.clock.now_us()))
            self.server.update(self.clock.now_us())


class Gcs(FakeGcs):
    """The fake ground station with the mission protocol's client side."""

    def take_one(self, type_name: str):
        """The one protocol message sent since the last take (STATUSTEXT aside), of that type."""
        return self.take_one_of(type_name)

    def upload(self, items: list[MissionItem]):
        """The GCS side of an upload on a perfect link: answer each request; return the final ACK."""
        self.send(count_message(len(items)))
        while True:
            answer = self.take_one_of("MISSION_REQUEST_INT", "MISSION_ACK")
            if answer.get_type() == "MISSION_ACK":
                return answer
            self.send(item_int_message(items[answer.seq]))

    def take_one_of(self, *type_names: str):
        """The one protocol message sent since the last take (STATUSTEXT aside), of one of those types."""
        messages = [m for m in self.take() if m.get_type() != "STATUSTEXT"]
        assert len(messages) == 1 and messages[0].get_type() in type_names, messages
        return messages[0]

    def download(self) -> tuple[object, list]:
        """The GCS side of a download: count, then each item in order, then our ACK."""
        self.send(request_list_message())
        count = self.take_one("MISSION_COUNT")
        received = []
        for seq in range(count.count):
            self.send(request_int_message(seq))
            received.append(self.take_one("MISSION_ITEM_INT"))
        self.send(ack_message(ACCEPTED))
        return count, received


def addressed_to(gcs: Gcs, msg) -> bool:
    return msg.target_system == gcs.system_id and msg.target_component == gcs.component_id


# the fence and rally plans (MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_RALLY) as QGroundControl's Plan view sends them
FENCE, RALLY = mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_RALLY
GLOBAL_INT = mavlink.MAV_FRAME_GLOBAL_INT
INCLUSION, EXCLUSION = (mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
CIRCLE_IN, CIRCLE_OUT = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
RALLY_POINT = mavlink.MAV_CMD_NAV_RALLY_POINT


def fence_item(seq, command, param1, x=LAT_E7, y=LON_E7, frame=GLOBAL_INT, mission_type=FENCE):
    return MissionItem(seq, frame, command, int(seq == 0), 0, param1, 0.0, 0.0, 0.0, x, y, 0.0, mission_type)


def square(first_seq: int, command: int, side_e7: int, count: float = 4.0) -> list[MissionItem]:
    corners = [(0, 0), (side_e7, 0), (side_e7, side_e7), (0, side_e7)]
    return [fence_item(first_seq + i, command, count, LAT_E7 + dn, LON_E7 + de) for i, (dn, de) in enumerate(corners)]


def qgc_fence() -> list[MissionItem]:
    """An inclusion square, an exclusion square inside it, an exclusion circle and a return point."""
    items = square(0, INCLUSION, 20_000) + square(4, EXCLUSION, 5_000)
    items.append(fence_item(8, CIRCLE_OUT, 12.5, LAT_E7 + 15_000, LON_E7 + 15_000))
    items.append(fence_item(9, mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT, 0.0, LAT_E7 + 10_000, LON_E7 + 10_000))
    return items


def rally_items() -> list[MissionItem]:
    return [MissionItem(i, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, RALLY_POINT, int(i == 0), 0, 0.0, 0.0, 0.0, 0.0,
                        LAT_E7 + 3_000 * i, LON_E7 - 2_000 * i, 15.0 + i, RALLY) for i in range(3)]


def upload(gcs, items, mission_type):
    gcs.send(count_message(len(items), mission_type))
    while True:
        answer = gcs.take_one_of("MISSION_REQUEST_INT", "MISSION_ACK")
        if answer.get_type() == "MISSION_ACK":
            return answer
        assert answer.mission_type == mission_type
        gcs.send(item_int_message(items[answer.seq], mission_type))
