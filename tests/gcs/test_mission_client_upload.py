"""The mission uploader against scripted vehicle answers (no socket): which ACKs end a transfer."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs_scripts import mission_client
from gcs_scripts.mission_client import GcsError, PlanItem, upload_mission

ITEMS = [PlanItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_LOCAL_NED, (0, 0, 0, 0), float(k), 0.0, -2.0)
         for k in range(3)]


class ScriptedVehicle:
    """Plays the vehicle's side: each `recv` returns the next scripted answer; records what was sent."""

    def __init__(self, answers):
        self.answers = list(answers)
        self.sent_seqs: list[int] = []
        self.target_system, self.target_component, self.source_system = 1, 1, 255
        self.mav = self

    def mission_count_send(self, *args) -> None:
        pass

    def send(self, message) -> None:
        self.sent_seqs.append(message.seq)

    def recv(self, _master, _types, _timeout_s):
        if not self.answers:
            raise GcsError("silence")
        return self.answers.pop(0)


def request(seq: int):
    return mavlink.MAVLink_mission_request_int_message(255, 0, seq, mavlink.MAV_MISSION_TYPE_MISSION)


def ack(result: int):
    return mavlink.MAVLink_mission_ack_message(255, 0, result, mavlink.MAV_MISSION_TYPE_MISSION)


def run(monkeypatch, answers) -> ScriptedVehicle:
    vehicle = ScriptedVehicle(answers)
    monkeypatch.setattr(mission_client, "recv", vehicle.recv)
    upload_mission(vehicle, ITEMS, timeout_s=1.0)
    return vehicle


def test_an_invalid_sequence_ack_does_not_end_the_upload(monkeypatch):
    # GIVEN a vehicle that answers one item with INVALID_SEQUENCE and asks again (ArduPilot)
    answers = [request(0), request(1), ack(mavlink.MAV_MISSION_INVALID_SEQUENCE), request(1), request(2),
               ack(mavlink.MAV_MISSION_ACCEPTED)]
    # THEN every request is answered and the upload ends at the ACCEPTED
    assert run(monkeypatch, answers).sent_seqs == [0, 1, 1, 2]


@pytest.mark.parametrize("result", [mavlink.MAV_MISSION_NO_SPACE, mavlink.MAV_MISSION_DENIED,
                                    mavlink.MAV_MISSION_OPERATION_CANCELLED])
def test_any_other_nack_ends_it_with_the_result_named(monkeypatch, result):
    name = mavlink.enums["MAV_MISSION_RESULT"][result].name
    with pytest.raises(GcsError, match=name):
        run(monkeypatch, [request(0), ack(result)])
