"""Property: no sequence of hostile datagrams crashes the vehicle, silences it, or changes anything.

Hypothesis draws sequences of the hostile kinds of gcs_scripts/fuzz.py (garbage, truncated and
corrupted frames, bad CRCs, unknown ids, wrong targets, NaN/inf/out-of-range commands, absurd
counts, stray and partial mission uploads, bad parameter sets). They go to a lockstep vehicle
holding a mission, from two sockets: the wire damage from one, the refusable requests from the
other (so a truncated frame cannot swallow the request after it). Every request gets its correct
refusal, and afterwards the stored mission, parameters, mode and arming are exactly as before,
the vehicle reported no internal error, and it still beats and answers.
"""

from __future__ import annotations

import socket

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs_scripts.fuzz import KINDS, REQUEST_KINDS, WIRE_KINDS, HostileTraffic
from slidequad_fc.mission_items import MissionItem
from tests.mavlink.lockstep_gcs import connected_gcs, mavlink, of_type


TRANSFER_TIMEOUT_US = 6_000_000  # past the mission server's 5 s: a partial upload has been given up


def _mission() -> list[MissionItem]:
    return [MissionItem(seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1,
                        0.0, 0.5, 0.0, float("nan"), 473977420 + 100 * seq, 85455940 + 200 * seq, 2.0 + seq)
            for seq in range(4)]


class Bench:
    """The vehicle, its legitimate GCS, and the two hostile sockets."""

    def __init__(self, gcs):
        self.gcs = gcs
        self.firmware = gcs.sitl.firmware
        self.firmware.missions.replace(mavlink.MAV_MISSION_TYPE_MISSION, _mission())
        self.wire = self._socket()
        self.requests = self._socket()
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True

    def state(self) -> tuple:
        """Everything the hostile traffic must not change."""
        firmware = self.firmware
        return (firmware.missions.mission(), firmware.missions.current_seq, firmware.store.values(),
                firmware.armed, firmware.commander.nav_state)

    @staticmethod
    def _socket() -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.setblocking(False)
        return sock

    def replies(self, sock: socket.socket | None = None) -> list:
        """What the vehicle has sent the requests socket (or `sock`)."""
        sock = sock or self.requests
        out = []
        while True:
            try:
                data = sock.recv(65535)
            except BlockingIOError:
                return out
            out += [m for m in self._parser.parse_buffer(data) or () if m.get_type() != "BAD_DATA"]

    def close(self) -> None:
        self.wire.close()
        self.requests.close()


@pytest.fixture(scope="module")
def bench():
    with pytest.MonkeyPatch.context() as patch:
        vehicle = connected_gcs(patch)
        bench = Bench(next(vehicle))
        yield bench
        bench.close()
        next(vehicle, None)  # the vehicle's own clean-up


@pytest.mark.slow
@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(kinds=st.lists(st.sampled_from(KINDS), min_size=1, max_size=30), seed=st.integers(0, 2**32 - 1))
def test_hostile_datagrams_are_refused_or_ignored_and_change_nothing(bench, kinds, seed):
    gcs, address = bench.gcs, ("127.0.0.1", bench.gcs.port)
    before = bench.state()
    traffic = HostileTraffic(seed)
    hostiles = [traffic.make(kind) for kind in kinds]
    bench.replies()  # whatever an earlier example left
    # WHEN the hostile datagrams arrive (the GCS keeps beating) and the vehicle runs on
    gcs.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    for hostile in hostiles:
        sock = bench.requests if hostile.kind in REQUEST_KINDS else bench.wire
        sock.sendto(hostile.datagram, address)
    seen = gcs.run(0.4)
    replies = bench.replies()
    # THEN each request got its refusal (one matching reply per request, at least)
    for hostile in hostiles:
        if hostile.expect is not None:
            matching = [r for r in replies if hostile.expect.matches(r)]
            wanted = sum(h.expect == hostile.expect for h in hostiles)
            assert len(matching) >= wanted, (hostile.kind, hostile.expect, [r.to_dict() for r in replies])
    # AND once a partial upload has timed out, nothing the vehicle keeps has changed
    gcs.wall.advance_us(TRANSFER_TIMEOUT_US)
    seen += gcs.run(0.1)
    assert not gcs.sitl.mavlink.mission_server.transfer_in_progress
    assert bench.state() == before
    # AND the vehicle reported no internal error and still beats and answers the GCS
    texts = [m.text for m in of_type(seen + replies, "STATUSTEXT")]
    assert not [t for t in texts if t.startswith("Internal error")]
    assert not gcs.sitl.mavlink._failed_kinds
    assert of_type(seen, "HEARTBEAT")
    gcs.conn.mav.ping_send(123, 77, 0, 0)
    assert [p for p in of_type(gcs.run(0.1), "PING") if p.seq == 77]


@pytest.mark.parametrize("kind", WIRE_KINDS)
def test_wire_damage_is_counted_as_bad_data_or_ignored_silently(bench, kind):
    # GIVEN one damaged datagram of each wire kind (wrong targets are valid frames: ignored, not bad)
    (counts,) = bench.gcs.sitl.mavlink.link.rx_counts().values()
    bad_before = counts["bad_data"]
    bench.replies(bench.wire)
    for seed in range(5):
        bench.wire.sendto(HostileTraffic(seed).make(kind).datagram, ("127.0.0.1", bench.gcs.port))
    bench.gcs.run(0.2)
    (counts,) = bench.gcs.sitl.mavlink.link.rx_counts().values()
    # THEN damage is counted, and nothing is answered (telemetry may flow: a wrong target is a peer)
    if kind in ("corrupted", "bad_crc", "unknown_id", "garbage"):
        assert counts["bad_data"] > bad_before
    answers = {"COMMAND_ACK", "MISSION_ACK", "MISSION_REQUEST_INT", "MISSION_REQUEST", "PARAM_VALUE", "PARAM_ERROR"}
    assert not [m for m in bench.replies(bench.wire) if m.get_type() in answers]
