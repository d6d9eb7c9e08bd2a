"""The MAVLink transport over real loopback sockets: idle cost, peers on the wall clock, batches."""

from __future__ import annotations

import socket

from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.link import (EXPIRY_INTERVAL_US, MAX_DATAGRAM_BYTES, PEER_TIMEOUT_US, Link,
                                       TcpServerEndpoint, UdpEndpoint)
from tests.mavlink.link_client import Client, WALL_US, heartbeat, named_value, parse


class CountingSocket:
    """Stands in for an endpoint's socket to count the receive calls made on it."""

    def __init__(self, sock):
        self._sock, self.recvfrom_calls = sock, 0

    def recvfrom(self, size):
        self.recvfrom_calls += 1
        return self._sock.recvfrom(size)

    def __getattr__(self, name):
        return getattr(self._sock, name)


def test_an_idle_poll_returns_nothing_without_touching_the_sockets(udp):
    link, endpoint, _ = udp
    endpoint.sock = counting = CountingSocket(endpoint.sock)
    for tick in range(1000):
        assert link.poll(WALL_US + tick * 4_000) == ()
    assert counting.recvfrom_calls == 0


def test_a_peer_is_learned_from_what_it_sends_and_answered_in_mavlink_2(udp):
    link, endpoint, client = udp
    version = link.peers_version
    client.send_to(endpoint, heartbeat())
    ((msg, peer),) = link.poll(WALL_US)
    assert msg.get_type() == "HEARTBEAT" and peer.address == client.address and not peer.mavlink1_only
    assert peer.last_heard_us == WALL_US and link.peers_version == version + 1
    link.send(named_value(1), peer)
    (reply,) = parse(client.datagram())
    assert reply.get_type() == "NAMED_VALUE_FLOAT" and reply.get_msgbuf()[0] == 0xFD


def test_a_mavlink_1_peer_is_answered_in_mavlink_1_and_misses_what_it_cannot_carry(udp):
    link, endpoint, client = udp
    client._encoder = mavlink1.MAVLink(None, srcSystem=255, srcComponent=190)
    client.send_to(endpoint, heartbeat(mavlink1))
    ((_, peer),) = link.poll(WALL_US)
    assert peer.mavlink1_only
    recorded = []
    link.recorder = recorded.append
    wide = mavlink.MAVLink_actuator_output_status_message(0, 0, [0.0] * 32)
    assert wide.id > 255
    link.send_batch(endpoint, [named_value(1), wide, named_value(2)])
    packets = parse(client.datagram())
    assert [m.get_type() for m in packets] == ["NAMED_VALUE_FLOAT"] * 2
    assert all(m.get_msgbuf()[0] == 0xFE for m in packets)
    assert len(recorded) == 2


def test_a_batch_is_one_datagram_per_peer_recorded_once_per_message(udp):
    link, endpoint, client = udp
    other = Client()
    for each in (client, other):
        each.send_to(endpoint, heartbeat())
    link.poll(WALL_US)
    recorded = []
    link.recorder = recorded.append
    link.send_batch(endpoint, [named_value(k) for k in range(5)])
    for each in (client, other):
        assert [m.value for m in parse(each.datagram())] == [0.0, 1.0, 2.0, 3.0, 4.0]
        assert each.nothing_waiting()
    assert [m.value for m in (parse(p)[0] for p in recorded)] == [0.0, 1.0, 2.0, 3.0, 4.0]
    other.sock.close()


def test_a_batch_too_big_for_one_datagram_is_split_between_whole_packets(udp):
    link, endpoint, client = udp
    client.send_to(endpoint, heartbeat())
    link.poll(WALL_US)
    link.send_batch(endpoint, [named_value(k) for k in range(100)])
    received = []
    while len(received) < 100:
        data = client.datagram()
        assert len(data) <= MAX_DATAGRAM_BYTES
        received += parse(data)
    assert [m.time_boot_ms for m in received] == list(range(100))


def test_peers_are_forgotten_after_thirty_wall_seconds_looked_for_once_a_second(udp):
    link, endpoint, client = udp
    client.send_to(endpoint, heartbeat())
    link.poll(WALL_US)
    version = link.peers_version
    link.poll(WALL_US + PEER_TIMEOUT_US)  # silent for exactly the timeout: kept
    assert endpoint.peers
    link.poll(WALL_US + PEER_TIMEOUT_US + EXPIRY_INTERVAL_US - 1)  # silent for longer, but not looked for yet
    assert endpoint.peers
    link.poll(WALL_US + PEER_TIMEOUT_US + EXPIRY_INTERVAL_US)
    assert not endpoint.peers and link.peers_version == version + 1
    assert not endpoint.has_targets


def test_a_send_first_endpoint_sends_to_its_remote_until_a_peer_talks_then_to_its_peers():
    remote, gcs = Client(), Client()
    endpoint = UdpEndpoint("gcs", ("127.0.0.1", 0), 1, 1, remote=remote.address)
    link = Link([endpoint])
    try:
        assert endpoint.has_targets
        link.send(named_value(1))
        assert parse(remote.datagram())[0].value == 1.0
        gcs.send_to(endpoint, heartbeat())
        link.poll(WALL_US)
        link.send(named_value(2))
        assert parse(gcs.datagram())[0].value == 2.0 and remote.nothing_waiting()
    finally:
        link.close()
        remote.sock.close()
        gcs.sock.close()


def test_wait_readable_says_whether_anything_arrived(udp):
    link, endpoint, client = udp
    assert not link.wait_readable(0.0)
    client.send_to(endpoint, heartbeat())
    assert link.wait_readable(1.0)


def test_tcp_peers_are_accepted_read_batched_to_and_dropped_when_they_close():
    endpoint = TcpServerEndpoint("tcp", ("127.0.0.1", 0), 1, 1)
    link = Link([endpoint])
    client = socket.create_connection(endpoint.local_address, timeout=1.0)
    try:
        assert link.wait_readable(1.0)
        assert link.poll(WALL_US) == [] and len(endpoint.peers) == 1 and endpoint.has_targets
        client.sendall(heartbeat().pack(mavlink.MAVLink(None, srcSystem=255, srcComponent=190)))
        assert link.wait_readable(1.0)
        ((msg, peer),) = link.poll(WALL_US)
        assert msg.get_type() == "HEARTBEAT" and not peer.mavlink1_only
        link.send_batch(endpoint, [named_value(k) for k in range(3)])
        stream = b""
        while len(parse(stream)) < 3:
            stream += client.recv(65535)
        assert [m.value for m in parse(stream)] == [0.0, 1.0, 2.0]
        version = link.peers_version
        client.close()
        assert link.wait_readable(1.0)
        assert link.poll(WALL_US) == [] and not endpoint.peers and link.peers_version == version + 1
        assert link.poll(WALL_US) == ()  # the closed connection is no longer watched
    finally:
        client.close()
        link.close()
