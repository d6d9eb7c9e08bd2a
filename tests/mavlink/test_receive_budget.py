"""The receive side on a budget (receive.py): bounded parse per poll, nothing lost below the caps,
peers admitted only by valid MAVLink, and every drop counted."""

from __future__ import annotations

import math
import socket
import sys

import pytest

from firmware_sim.mavlink import receive
from firmware_sim.mavlink.link import PEER_STALE_US
from tests.mavlink.link_client import Client, WALL_US, named_value


class SteppingClock:
    """A wall clock that moves on `step_us` every time it is read: parsing "costs" time."""

    def __init__(self, start_us: int, step_us: int):
        self.now, self.step_us = start_us, step_us

    def __call__(self) -> int:
        self.now += self.step_us
        return self.now


def test_a_budget_spreads_the_parse_over_polls_in_order_and_loses_nothing(udp):
    link, endpoint, client = udp
    clock = SteppingClock(WALL_US, 100)
    link.set_clock(clock)
    # GIVEN 30 messages in one datagram, each look at the clock "costing" 100 us
    datagram = b"".join(named_value(k).pack(client._encoder) for k in range(30))
    client.sock.sendto(datagram, endpoint.local_address)
    # WHEN the link is polled with a 300 us budget (three chunks) until nothing waits
    polls, got = 0, []
    while polls < 100:
        polls += 1
        got += [msg.value for msg, _ in link.poll(clock(), budget_us=300)]
        if len(got) == 30 and not link.backlogged:
            break
    # THEN it took at least as many polls as three chunks a poll allow (reading costs a look at the
    # clock too), and every message came, in order
    assert got == [float(k) for k in range(30)]
    chunks = math.ceil(len(datagram) / receive.PARSE_CHUNK_BYTES)
    assert chunks >= polls >= math.ceil(chunks / 3) > 1
    counts = endpoint.rx_counts
    assert counts.deferred_ticks == polls - 1
    assert counts.messages == 30 and counts.bad_data == 0


def test_no_budget_parses_everything_at_once(udp):
    link, endpoint, client = udp
    for k in range(30):
        client.send_to(endpoint, named_value(k))
    received = []
    for _ in range(10):  # the datagrams may take a moment to be queued; READ_BATCH per poll
        received += link.poll(WALL_US)
        if len(received) == 30:
            break
    assert [msg.value for msg, _ in received] == [float(k) for k in range(30)]
    assert not link.backlogged


def test_garbage_from_many_ports_makes_no_peer_and_a_valid_message_does(udp):
    link, endpoint, client = udp
    sprayers = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(receive.MAX_CANDIDATES + 10)]
    try:
        # GIVEN garbage from more addresses than the candidates kept
        for index, sprayer in enumerate(sprayers):
            sprayer.sendto(b"\x00garbage" * (index + 1), endpoint.local_address)
        for _ in range(20):
            link.poll(WALL_US)
        # THEN none of them is a peer (telemetry goes nowhere), and the candidates stay bounded
        assert endpoint.peers == {}
        assert len(endpoint._candidates) <= receive.MAX_CANDIDATES
        # WHEN a real GCS speaks
        client.send_to(endpoint, named_value(1))
        for _ in range(20):
            if link.poll(WALL_US):
                break
        # THEN it is the one peer
        assert list(endpoint.peers) == [client.address]
    finally:
        for sprayer in sprayers:
            sprayer.close()


def test_peers_beyond_the_maximum_are_refused_and_counted(udp):
    link, endpoint, client = udp
    clients = [Client() for _ in range(receive.MAX_PEERS + 2)]
    try:
        for other in clients:
            other.send_to(endpoint, named_value(7))
        for _ in range(20):
            link.poll(WALL_US)
        assert len(endpoint.peers) == receive.MAX_PEERS
        assert endpoint.rx_counts.peers_refused == 2
    finally:
        for other in clients:
            other.sock.close()


def test_a_newcomer_replaces_the_peer_silent_longest_once_it_is_stale(udp):
    link, endpoint, client = udp
    clients = [Client() for _ in range(receive.MAX_PEERS)]
    newcomer = Client()
    try:
        # GIVEN a full table of peers, the first of them silent since WALL_US
        for other in clients:
            other.send_to(endpoint, named_value(7))
        for _ in range(20):
            link.poll(WALL_US)
        later_us = WALL_US + PEER_STALE_US
        for other in clients[1:]:
            other.send_to(endpoint, named_value(8))
        for _ in range(20):
            link.poll(later_us - 1)
        # WHEN a new address speaks just before and just after the first one has become stale
        newcomer.send_to(endpoint, named_value(9))
        for _ in range(20):
            link.poll(later_us - 1)
        refused_early = newcomer.address not in endpoint.peers
        newcomer.send_to(endpoint, named_value(9))
        for _ in range(20):
            link.poll(later_us)
        # THEN it was refused while every peer was talking, and then took the stale one's place
        assert refused_early and endpoint.rx_counts.peers_refused == 1
        assert newcomer.address in endpoint.peers and clients[0].address not in endpoint.peers
        assert len(endpoint.peers) == receive.MAX_PEERS and endpoint.rx_counts.peers_replaced == 1
    finally:
        for other in clients + [newcomer]:
            other.sock.close()


def test_a_full_backlog_drops_and_counts_the_datagram(udp):
    link, endpoint, client = udp
    # GIVEN a peer whose backlog is almost full (its bytes not parsed yet)
    client.send_to(endpoint, named_value(1))
    link.poll(WALL_US)
    peer = endpoint.peers[client.address]
    peer.backlog += b"\x00" * (receive.BACKLOG_MAX_BYTES - 10)
    # WHEN another datagram comes from it (a poll reads before it parses)
    client.send_to(endpoint, named_value(2))
    for _ in range(20):
        link.poll(WALL_US)
        if endpoint.rx_counts.backlog_dropped:
            break
    # THEN it is dropped and counted
    assert endpoint.rx_counts.backlog_dropped == 1


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SO_RXQ_OVFL is Linux's")
def test_the_kernels_drops_on_a_full_socket_buffer_are_counted(udp):
    link, endpoint, client = udp
    endpoint.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # the kernel doubles it; still small
    # GIVEN far more datagrams than the buffer holds, sent while the vehicle is not reading
    sent = 2000
    for k in range(sent):
        client.send_to(endpoint, named_value(k))
    # WHEN the link reads what the kernel kept, and one more datagram after (the kernel's count
    # comes with the next datagram it queues)
    received = []

    def drain():
        for _ in range(200):
            batch = link.poll(WALL_US)
            received.extend(batch)
            if not batch and not link.backlogged:
                return
    drain()
    client.send_to(endpoint, named_value(sent))
    drain()
    counts = endpoint.rx_counts
    # THEN what it got and what the kernel dropped add up to what was sent
    assert counts.kernel_dropped > 0
    assert len(received) + counts.kernel_dropped == sent + 1
