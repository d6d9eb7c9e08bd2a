"""The bad radio: `Impairment` on a fake wall clock, and an impaired UDP endpoint on loopback."""

from __future__ import annotations

import math
import socket
import time

import pytest

from firmware_sim.mavlink.impairment import (REORDER_MAX_HOLD_US, Impairment, ImpairmentSpec, LinkImpairment,
                                             endpoint_impairments)
from firmware_sim.mavlink.link import Link, UdpEndpoint


N = 10_000


def _run(impairment: Impairment, count: int, step_us: int = 1_000, drain_us: int = 10_000_000):
    """`count` datagrams (their index) one per `step_us`, then the clock run on; [(index, delivered_us)]."""
    out = []
    for i in range(count):
        now = i * step_us
        out += [(item, now) for item in impairment.process([i], now)]
    end = count * step_us + drain_us
    out += [(item, end) for item in impairment.due(end)]
    return out


def test_zero_impairment_is_the_identity():
    impairment = Impairment(ImpairmentSpec(), seed=3)
    assert not impairment.active
    batch = [b"a", b"b", b"c"]
    assert impairment.process(batch, 0) == batch
    assert impairment.due(10**9) == []
    assert impairment.counts.dropped == impairment.counts.delayed == 0
    assert impairment.counts.seen == impairment.counts.delivered == 3


def test_loss_fraction_within_binomial_bounds_and_reproducible():
    p = 0.2
    first = _run(Impairment(ImpairmentSpec(loss=p), seed=7, stream="gcs/up"), N)
    second = _run(Impairment(ImpairmentSpec(loss=p), seed=7, stream="gcs/up"), N)
    lost = N - len(first)
    sigma = math.sqrt(N * p * (1 - p))
    assert abs(lost - N * p) < 5 * sigma, lost
    assert first == second  # the same seed drops the same datagrams
    other = _run(Impairment(ImpairmentSpec(loss=p), seed=8, stream="gcs/up"), N)
    assert [i for i, _ in other] != [i for i, _ in first]
    down = _run(Impairment(ImpairmentSpec(loss=p), seed=7, stream="gcs/down"), N)
    assert [i for i, _ in down] != [i for i, _ in first]  # each direction has its own stream
    # without delay what survives is delivered at once and in order
    assert all(at == i * 1_000 for i, at in first)
    assert [i for i, _ in first] == sorted(i for i, _ in first)


def test_every_delay_is_within_d_to_d_plus_j():
    impairment = Impairment(ImpairmentSpec(delay_ms=200, jitter_ms=50), seed=1)
    sent_us = {}
    delivered = []
    for i in range(2_000):
        now = i * 100
        sent_us[i] = now
        now_out = impairment.process([i], now)
        assert i not in now_out  # never at once
        delivered += [(item, now) for item in now_out]
    # the fake clock walks on in 100 us steps: every datagram delivered at its first tick past due
    now = 2_000 * 100
    while impairment.pending:
        now += 100
        delivered += [(item, now) for item in impairment.due(now)]
    assert sorted(item for item, _ in delivered) == list(range(2_000))
    delays = [at - sent_us[item] for item, at in delivered]
    assert min(delays) >= 200_000 and max(delays) <= 250_000 + 100
    assert max(delays) - min(delays) > 40_000  # the jitter is spread over J, not a constant
    assert impairment.counts.delayed == 2_000


def test_a_delayed_datagram_is_held_until_due_even_with_no_more_traffic():
    impairment = Impairment(ImpairmentSpec(delay_ms=200), seed=0)
    assert impairment.process([b"x"], 1_000_000) == []
    assert impairment.next_due_us() == 1_200_000
    assert impairment.due(1_199_999) == []
    assert impairment.due(1_200_000) == [b"x"]
    assert impairment.pending == 0


def test_duplicates_are_counted_and_delivered_twice():
    impairment = Impairment(ImpairmentSpec(dup=0.1), seed=2)
    out = [item for item, _ in _run(impairment, N)]
    copies = len(out) - N
    assert copies == impairment.counts.duplicated
    assert abs(copies - N * 0.1) < 5 * math.sqrt(N * 0.1 * 0.9)
    seen, doubled = set(), 0
    for i in out:
        doubled += i in seen
        seen.add(i)
    assert doubled == copies and seen == set(range(N))


def test_reordered_datagrams_arrive_after_the_next_one():
    impairment = Impairment(ImpairmentSpec(reorder=0.1), seed=4)
    out = [item for item, _ in _run(impairment, N)]
    assert sorted(out) == list(range(N))  # nothing lost, nothing doubled
    late = [out[k] for k in range(1, len(out)) if out[k] < out[k - 1]]
    assert impairment.counts.reordered > 0
    assert abs(impairment.counts.reordered - N * 0.1) < 5 * math.sqrt(N * 0.1 * 0.9)
    # each held datagram comes right after the one behind which it was held (several may queue)
    assert len(late) >= impairment.counts.reordered * 0.8
    assert out != list(range(N))


def test_a_held_datagram_goes_out_alone_after_the_maximum_hold():
    impairment = Impairment(ImpairmentSpec(reorder=1.0), seed=0)
    assert impairment.process([b"only"], 0) == []
    assert impairment.due(REORDER_MAX_HOLD_US - 1) == []
    assert impairment.due(REORDER_MAX_HOLD_US) == [b"only"]


@pytest.mark.parametrize("kwargs", [{"loss": 1.5}, {"loss": -0.1}, {"dup": math.nan}, {"reorder": 2},
                                    {"delay_ms": -1}, {"jitter_ms": math.inf}])
def test_bad_values_are_refused(kwargs):
    with pytest.raises(ValueError):
        ImpairmentSpec(**kwargs)


def test_an_impaired_udp_endpoint_delays_both_ways_on_its_clock():
    # GIVEN an endpoint impaired by 100 ms each way on a fake wall clock, and a peer socket
    wall = [0]
    endpoint = UdpEndpoint("gcs", ("127.0.0.1", 0), 1, 1)
    link = Link([endpoint], clock_us=lambda: wall[0])
    link.impair(LinkImpairment(ImpairmentSpec(delay_ms=100), ImpairmentSpec(delay_ms=100)), seed=0)
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    peer.settimeout(0.0)
    try:
        from pymavlink.dialects.v20 import common as mavlink
        gcs = mavlink.MAVLink(None, 255, 190)
        heartbeat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
        peer.sendto(heartbeat.pack(gcs), endpoint.local_address)
        time.sleep(0.05)
        # WHEN the link is polled before and after the delay
        assert not link.poll(50_000)  # arrived on the socket, held by the impairment until 150 ms
        assert not link.poll(149_999)
        wall[0] = 150_000
        received = link.poll(150_000)
        # THEN the heartbeat is received only once due, and the reply only leaves once due
        assert [m.get_type() for m, _ in received] == ["HEARTBEAT"]
        link.send(heartbeat, received[0][1])
        time.sleep(0.05)
        with pytest.raises(BlockingIOError):
            peer.recv(2048)
        link.flush(249_999)
        time.sleep(0.05)
        with pytest.raises(BlockingIOError):
            peer.recv(2048)
        link.flush(250_000)  # the transmit tick, with no new traffic
        time.sleep(0.05)
        assert peer.recv(2048)
        counts = link.impairment_counts()["gcs"]
        assert counts["up"]["delayed"] == 1 and counts["down"]["delayed"] == 1
    finally:
        peer.close()
        link.close()


def test_the_endpoints_get_streams_of_their_own():
    spec = ImpairmentSpec(loss=0.5)
    a = endpoint_impairments(LinkImpairment(spec, spec), 1, "gcs")
    b = endpoint_impairments(LinkImpairment(spec, spec), 1, "api")
    runs = [[item for item, _ in _run(x, 200)] for x in (a["up"], a["down"], b["up"])]
    assert runs[0] != runs[1] and runs[0] != runs[2]


@pytest.mark.parametrize("argv, message", [
    (["--link-loss", "1.5"], "not a fraction from 0 to 1"),
    (["--link-dup", "up=0.1,down=-0.2"], "not a fraction from 0 to 1"),
    (["--link-reorder", "nan"], "not a fraction from 0 to 1"),
    (["--link-delay-ms", "-5"], "not 0 or more milliseconds"),
    (["--link-jitter-ms", "up=inf"], "not 0 or more milliseconds"),
    (["--link-loss", "sideways=0.1"], "expected X, or up=X,down=Y"),
    (["--link-loss", "lots"], "not a fraction from 0 to 1"),
])
def test_bad_cli_values_exit_2_with_a_clear_error(argv, message, capsys):
    from firmware_sim import sitl_cli
    with pytest.raises(SystemExit) as exited:
        sitl_cli.main(["--no-mavlink", *argv])
    assert exited.value.code == 2
    assert message in capsys.readouterr().err


def test_cli_values_per_direction():
    from firmware_sim import sitl_cli
    args = sitl_cli.build_parser().parse_args(["--link-loss", "up=0.1,down=0.3", "--link-delay-ms", "200",
                                               "--link-dup", "down=0.5"])
    impairment = sitl_cli.impairment_of(args)
    assert impairment.up == ImpairmentSpec(loss=0.1, delay_ms=200)
    assert impairment.down == ImpairmentSpec(loss=0.3, delay_ms=200, dup=0.5)
    assert not sitl_cli.impairment_of(sitl_cli.build_parser().parse_args([])).active
