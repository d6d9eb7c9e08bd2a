"""The flight code's events as MAVLink messages, and the one STATUSTEXT builder every sender uses."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.event_messages import EventMessages
from firmware_sim.mavlink.service import statustext_message
from slidequad_fc.events import (Disarmed, HomeChanged, Landed, MissionCurrentChanged, MissionItemReached, Severity,
                                 StatusText)
from slidequad_fc.messages import HomePosition

HOME = HomePosition(0, 47.4, 8.5, 488.0, (0.0, 0.0, 0.0), 0.0, False)


def wire_round_trip(message):
    return mavlink.MAVLink(None).parse_buffer(message.pack(mavlink.MAVLink(None)))[0]


def test_a_long_non_ascii_statustext_is_cut_to_fifty_bytes_of_ascii():
    # GIVEN a text of 80 characters, a fifth of them not ASCII (96 bytes in UTF-8)
    text = "Höhe über Grund " * 5
    # WHEN it is built into a STATUSTEXT
    message = statustext_message(mavlink.MAV_SEVERITY_WARNING, text)
    # THEN it carries the first 50 characters, each non-ASCII one as "?", in exactly 50 bytes
    assert message.text == "H?he ?ber Grund H?he ?ber Grund H?he ?ber Grund H?"
    assert len(message.text.encode()) == 50
    # and arrives so, with its severity
    received = wire_round_trip(message)
    assert (received.severity, received.text) == (mavlink.MAV_SEVERITY_WARNING, message.text)


def test_a_short_statustext_is_sent_as_it_is():
    assert wire_round_trip(statustext_message(mavlink.MAV_SEVERITY_INFO, "Takeoff detected")).text == "Takeoff detected"


def test_each_event_becomes_its_message_and_landed_and_disarmed_none():
    mission_current = mavlink.MAVLink_mission_current_message(2, 5, mavlink.MISSION_STATE_ACTIVE, 1)
    homes = []
    events = EventMessages(lambda: mission_current, lambda now_us: homes.append(now_us) or "HOME_POSITION")
    status = events.message(StatusText(Severity.WARNING, "Mission cleared, holding"), 0)
    assert (status.get_type(), status.severity, status.text) == ("STATUSTEXT", mavlink.MAV_SEVERITY_WARNING,
                                                                 "Mission cleared, holding")
    reached = events.message(MissionItemReached(3), 0)
    assert (reached.get_type(), reached.seq) == ("MISSION_ITEM_REACHED", 3)
    assert events.message(MissionCurrentChanged(2), 0) is mission_current
    assert events.message(HomeChanged(HOME), 7_000) == "HOME_POSITION" and homes == [7_000]
    assert events.message(Landed(), 0) is None and events.message(Disarmed("auto: landed"), 0) is None
