"""Joining chunked STATUSTEXT, against the messages the vehicle's own builder sends."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from gcs_scripts.status_text import StatusTextJoiner

LONG = ("Arming denied: Resolve system health failures first, "
        "and then some more words, enough of them to fill a third chunk of the text")


def received(*texts_ids_seqs, src=(1, 1)):
    """STATUSTEXT as a GCS decodes them off the wire."""
    out = []
    for text, chunk_id, seq in texts_ids_seqs:
        msg = mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, text.encode(), chunk_id, seq)
        mav = mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
        out.append(mavlink.MAVLink(None).parse_buffer(msg.pack(mav))[0])
    return out


def chunked(text: str, chunk_id: int):
    parts = [text[k:k + 50] for k in range(0, len(text), 50)]
    return [(part, chunk_id, seq) for seq, part in enumerate(parts)]


def test_a_whole_text_comes_out_at_once_and_chunks_at_the_last():
    joiner = StatusTextJoiner()
    assert [joiner.feed(m) for m in received(("Takeoff detected", 0, 0))] == ["Takeoff detected"]
    assert [joiner.feed(m) for m in received(*chunked(LONG, 7))] == [None, None, LONG]


def test_interleaved_texts_of_two_senders_are_kept_apart():
    joiner = StatusTextJoiner()
    a = received(*chunked(LONG, 3), src=(1, 1))
    b = received(*chunked(LONG.upper(), 3), src=(2, 1))
    assert [joiner.feed(m) for m in (a[0], b[0], a[1], b[1], a[2], b[2])] == [None, None, None, None, LONG,
                                                                              LONG.upper()]


def test_a_text_with_a_lost_chunk_is_not_shown_spliced():
    joiner = StatusTextJoiner()
    first, _lost, last = received(*chunked(LONG, 9))
    assert joiner.feed(first) is None and joiner.feed(last) is None
    # and the next text of that id starts clean
    assert [joiner.feed(m) for m in received(*chunked(LONG, 9))] == [None, None, LONG]
