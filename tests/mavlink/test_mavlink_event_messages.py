"""The flight code's events as MAVLink messages, and the one STATUSTEXT builder every sender uses."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.event_messages import EventMessages
from firmware_sim.mavlink.service import STATUSTEXT_MAX_BYTES, statustext_messages
from slidequad_fc.events import (Disarmed, HomeChanged, Landed, MissionCurrentChanged, MissionItemReached, Severity,
                                 StatusText)
from slidequad_fc.messages import HomePosition


HOME = HomePosition(0, 47.4, 8.5, 488.0, (0.0, 0.0, 0.0), 0.0, False)


def wire_round_trip(message):
    return mavlink.MAVLink(None).parse_buffer(message.pack(mavlink.MAVLink(None)))[0]


def test_a_long_non_ascii_statustext_goes_out_in_chunks_of_fifty_ascii_bytes_a_receiver_joins():
    # GIVEN a text of 80 characters, a fifth of them not ASCII (96 bytes in UTF-8)
    text = "H\u00f6he \u00fcber Grund " * 5
    # WHEN it is built into STATUSTEXT
    chunks = [wire_round_trip(message) for message in statustext_messages(mavlink.MAV_SEVERITY_WARNING, text)]
    # THEN it goes out as two chunks of one nonzero id, numbered from 0, each non-ASCII character as "?"
    assert [(c.severity, c.id, c.chunk_seq) for c in chunks] == [(mavlink.MAV_SEVERITY_WARNING, chunks[0].id, 0),
                                                                 (mavlink.MAV_SEVERITY_WARNING, chunks[0].id, 1)]
    assert chunks[0].id != 0 and len(chunks[0].text.encode()) == STATUSTEXT_MAX_BYTES
    assert "".join(c.text for c in chunks) == text.replace("\u00f6", "?").replace("\u00fc", "?")


def test_a_text_of_exactly_two_fields_ends_with_an_empty_chunk_and_the_next_long_text_has_another_id():
    first = statustext_messages(mavlink.MAV_SEVERITY_CRITICAL, "x" * (2 * STATUSTEXT_MAX_BYTES))
    assert [len(m.text) for m in first] == [STATUSTEXT_MAX_BYTES, STATUSTEXT_MAX_BYTES, 0]
    text = "Arming denied: Resolve system health failures first"  # PX4's, 51 characters
    second = [wire_round_trip(m) for m in statustext_messages(mavlink.MAV_SEVERITY_CRITICAL, text)]
    assert len(second) == 2 and second[0].id not in (0, first[0].id)
    assert "".join(m.text for m in second) == text


def test_a_short_statustext_is_one_message_with_id_zero():
    [message] = statustext_messages(mavlink.MAV_SEVERITY_INFO, "Takeoff detected")
    received = wire_round_trip(message)
    assert (received.text, received.id, received.chunk_seq) == ("Takeoff detected", 0, 0)


def test_each_event_becomes_its_messages_and_landed_and_disarmed_none():
    mission_current = mavlink.MAVLink_mission_current_message(2, 5, mavlink.MISSION_STATE_ACTIVE, 1)
    homes = []
    events = EventMessages(lambda: mission_current, lambda now_us: homes.append(now_us) or "HOME_POSITION")
    [status] = events.messages(StatusText(Severity.WARNING, "Mission cleared, holding"), 0)
    assert (status.get_type(), status.severity, status.text) == ("STATUSTEXT", mavlink.MAV_SEVERITY_WARNING,
                                                                 "Mission cleared, holding")
    [reached] = events.messages(MissionItemReached(3), 0)
    assert (reached.get_type(), reached.seq) == ("MISSION_ITEM_REACHED", 3)
    assert events.messages(MissionCurrentChanged(2), 0) == [mission_current]
    assert events.messages(HomeChanged(HOME), 7_000) == ["HOME_POSITION"] and homes == [7_000]
    assert events.messages(Landed(), 0) == [] and events.messages(Disarmed("auto: landed"), 0) == []
