"""A send-first link whose remote nobody listens on (the host answers "port unreachable") gets only
the heartbeat: its streams are neither built nor sent until the remote stops refusing, and a peer
that talks to it gets them at once. The wall clock is a fake one the test moves."""

from __future__ import annotations

import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.link import REFUSAL_HOLD_US, Link, UdpEndpoint
from firmware_sim.mavlink.outbound import OutboundStreams
from firmware_sim.mavlink.streams import HEARTBEAT_ID

ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE
TICK_US = 4_000


class World:
    """One send-first endpoint to a closed loopback port, its streams, a fake wall clock."""

    def __init__(self):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind(("127.0.0.1", 0))
            self.port = probe.getsockname()[1]  # closed again: nobody listens there
        self.wall_us = 1_000_000_000
        self.endpoint = UdpEndpoint("gcs", ("127.0.0.1", 0), 1, 1, remote=("127.0.0.1", self.port))
        self.link = Link([self.endpoint], clock_us=lambda: self.wall_us)
        self.built: list[int] = []
        self.outbound = OutboundStreams(self.link, {self.endpoint: "gcs"}, self.build, lambda: self.wall_us)
        self.now_us = 0
        self.refusing = True  # nobody listens on the remote port

    def build(self, msg_id: int, now_us: int):
        self.built.append(msg_id)
        if msg_id == HEARTBEAT_ID:
            return mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)
        if msg_id == ATTITUDE:
            return mavlink.MAVLink_attitude_message(now_us // 1000, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        return None

    def run(self, seconds: float) -> list[int]:
        """Transmit and receive ticks for `seconds` of simulated and wall time; the ids built."""
        self.built = []
        for _ in range(int(seconds * 1e6) // TICK_US):
            sent = len(self.built)
            self.outbound.send_due(self.now_us)
            if self.refusing and len(self.built) > sent:
                self.link.wait_readable(1.0)  # the ICMP error for what was just sent
            self.poll()
            self.now_us += TICK_US
            self.wall_us += TICK_US
        return self.built

    def poll(self) -> None:
        """What the receive task does: read, then tell the streams the audience may have changed."""
        self.link.poll(self.wall_us)
        self.outbound.check_audience()

    def close(self):
        self.link.close()


@pytest.fixture
def world():
    w = World()
    yield w
    w.close()


def test_a_refused_remote_gets_only_the_heartbeat_and_its_streams_are_not_built(world):
    first = world.run(0.1)  # nothing refused yet: everything due is built and sent
    assert HEARTBEAT_ID in first and ATTITUDE in first
    assert not world.endpoint.listening  # the first datagrams were turned back
    later = world.run(3.0)
    assert ATTITUDE not in later
    assert later.count(HEARTBEAT_ID) == 3  # still beating once a second, each beat asking again
    assert not world.endpoint.listening


def test_the_streams_come_back_once_the_remote_stops_refusing(world):
    world.run(1.1)
    assert not world.endpoint.listening
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        gcs.bind(("127.0.0.1", world.port))
        gcs.setblocking(False)
        world.refusing = False
        world.run(REFUSAL_HOLD_US / 1e6 + 1.0)  # the refusals age out; the beats now arrive
        assert world.endpoint.listening
        built = world.run(1.0)
        assert built.count(ATTITUDE) == 15  # the GCS link's rate
        received = mavlink.MAVLink(None)
        kinds = set()
        while True:
            try:
                data = gcs.recv(65535)
            except BlockingIOError:
                break
            kinds.update(m.get_type() for m in received.parse_buffer(data) or ())
        assert {"HEARTBEAT", "ATTITUDE"} <= kinds


def test_a_peer_that_talks_gets_the_streams_at_once_whatever_the_remote_says(world):
    world.run(1.1)
    assert not world.endpoint.listening
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
        peer.bind(("127.0.0.1", 0))
        sender = mavlink.MAVLink(None, 255, 190)
        peer.sendto(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(sender), world.endpoint.local_address)
        world.refusing = False  # the streams go to the peer now
        world.link.wait_readable(1.0)
        world.poll()
        assert world.endpoint.peers and world.endpoint.listening
        assert ATTITUDE in world.run(0.2)


def test_an_endpoint_without_a_remote_is_unchanged(world):
    listen = UdpEndpoint("listen", ("127.0.0.1", 0), 1, 1)
    try:
        assert not listen.listening and not listen.has_targets
    finally:
        listen.close()
