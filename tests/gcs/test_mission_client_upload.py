"""The mission uploader against scripted vehicle answers (no socket): which ACKs end a transfer."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs_scripts import mission_client
from gcs_scripts.mission_client import GcsError, PlanItem, upload_mission

ITEMS = [PlanItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_LOCAL_NED, (0, 0, 0, 0), float(k), 0.0, -2.0)
         for k in range(3)]


SILENCE = None  # in a script: the vehicle says nothing for the whole wait


class ScriptedVehicle:
    """Plays the vehicle's side: each `recv` returns the next scripted answer (SILENCE: a time-out);
    records what the GCS sent."""

    def __init__(self, answers):
        self.answers = list(answers)
        self.sent: list = []
        self.target_system, self.target_component, self.source_system = 1, 1, 255
        self.mav = self

    @property
    def sent_seqs(self) -> list[int]:
        return [m.seq for m in self.sent if m.get_type() == "MISSION_ITEM_INT"]

    def sent_types(self) -> list[str]:
        return [m.get_type() for m in self.sent]

    def send(self, message) -> None:
        self.sent.append(message)

    def recv(self, _master, types, timeout_s):
        if not self.answers or self.answers[0] is SILENCE:
            if self.answers:
                self.answers.pop(0)
            raise GcsError(f"no {types} within {timeout_s:g} s")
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


def test_a_lost_count_and_a_lost_final_ack_are_recovered_by_sending_again(monkeypatch):
    # GIVEN a vehicle whose first MISSION_COUNT was lost, and whose final ACK was lost once
    answers = [SILENCE, request(0), request(1), request(2), SILENCE, ack(mavlink.MAV_MISSION_ACCEPTED)]
    vehicle = run(monkeypatch, answers)
    # THEN the count went twice, and the last item again after the silence (the vehicle re-ACKs it)
    assert vehicle.sent_types()[:2] == ["MISSION_COUNT", "MISSION_COUNT"]
    assert vehicle.sent_seqs == [0, 1, 2, 2]


def test_a_vehicle_silent_through_every_retry_is_an_error(monkeypatch):
    with pytest.raises(GcsError, match="within"):
        run(monkeypatch, [SILENCE] * (mission_client.MAX_RETRIES + 1))


class SlowClock:
    """The clock mission_client's waits count (the connection's `clock_s`, see gcs_clock.now_s),
    advanced `step_s` by every answer of the scripted vehicle."""

    def __init__(self, step_s: float):
        self.now_s, self.step_s = 0.0, step_s

    def monotonic(self) -> float:
        return self.now_s


def test_the_timeout_bounds_the_wait_for_progress_not_the_whole_upload(monkeypatch):
    # GIVEN a vehicle that takes 0.4 s per answer and goes silent once, 1.2 s into a 1 s-timeout upload
    clock = SlowClock(0.4)
    vehicle = ScriptedVehicle([request(0), request(1), SILENCE, request(2), ack(mavlink.MAV_MISSION_ACCEPTED)])
    scripted_recv = vehicle.recv

    def slow_recv(master, types, timeout_s):
        clock.now_s += clock.step_s
        return scripted_recv(master, types, timeout_s)

    monkeypatch.setattr(mission_client, "recv", slow_recv)
    vehicle.clock_s = clock.monotonic
    # WHEN it uploads (longer in total than the timeout, never longer than it without a new request)
    upload_mission(vehicle, ITEMS, timeout_s=1.0)
    # THEN the silence cost one re-send of item 1, not the transfer
    assert vehicle.sent_seqs == [0, 1, 1, 2]
    assert clock.now_s > 1.0


def test_repeated_requests_for_the_same_item_do_not_hold_the_deadline_off(monkeypatch):
    # GIVEN a vehicle that asks for item 0 over and over, 0.4 s apart, then goes silent
    clock = SlowClock(0.4)
    vehicle = ScriptedVehicle([request(0)] * 4 + [SILENCE])
    scripted_recv = vehicle.recv

    def slow_recv(master, types, timeout_s):
        clock.now_s += clock.step_s
        return scripted_recv(master, types, timeout_s)

    monkeypatch.setattr(mission_client, "recv", slow_recv)
    vehicle.clock_s = clock.monotonic
    # THEN it gives up 1 s after the first request for item 0 (no progress since)
    with pytest.raises(GcsError, match="within"):
        upload_mission(vehicle, ITEMS, timeout_s=1.0)
    assert clock.now_s == pytest.approx(2.0)
