"""What arrives, on a budget: per-peer backlogs, the admission of new peers, the bounded parse, the counts.

A flood must cost the control loop nothing, whatever its size or content, as ArduPilot bounds its
GCS receive time per cycle. Two things are expensive and both are bounded here:
- Parsing. pymavlink parses about a byte per microsecond (a valid 40-byte message ~40 us, a 1472-byte
  datagram of garbage ~1.3 ms). Received bytes wait in their peer's backlog and are parsed in
  PARSE_CHUNK_BYTES pieces, one peer after another (a flood from one address cannot starve
  another), until the tick's budget of wall time is spent; the rest waits for the next tick.
- Reading. At most READ_BATCH datagrams per endpoint per tick leave the socket, and none once the
  budget is spent; the others wait in the kernel's buffer, which drops what overflows it (Linux
  counts those for us: SO_RXQ_OVFL). A datagram for a peer whose backlog is full
  (BACKLOG_MAX_BYTES, some 7 ms of parsing) is dropped.
Each poll parses at least one chunk, so a backlog always drains, however small the budget.

Peers are admitted only by a valid MAVLink message: bytes from an address nobody has heard from wait
under a provisional `Peer` (at most MAX_CANDIDATES, the oldest evicted), so a spray of garbage from
many ports never becomes thousands of telemetry targets; an endpoint admits at most MAX_PEERS
(a newcomer replaces the peer silent longest if that one has been silent for 3 s).

Everything dropped or deferred is counted in `RxCounts` (the exit summary's `link_rx`).
"""

from __future__ import annotations

import socket
import struct
import sys
from dataclasses import asdict, dataclass
from typing import Callable

PARSE_CHUNK_BYTES = 64     # the unit of parsing between two looks at the clock (~70 us of garbage at most)
READ_BATCH = 32            # datagrams read from one socket per tick (a few microseconds each)
BACKLOG_MAX_BYTES = 8192   # bytes waiting to be parsed per peer
MAX_CANDIDATES = 64        # addresses heard from but not yet admitted, per endpoint
MAX_PEERS = 16             # admitted peers per endpoint
MAX_DATAGRAM_READ_BYTES = 65535

# Linux: ask the kernel to attach its count of datagrams dropped on a full receive buffer
SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)
_OVERFLOW_SUPPORTED = sys.platform.startswith("linux")
_ANCILLARY_BYTES = socket.CMSG_SPACE(4) if _OVERFLOW_SUPPORTED else 0


@dataclass
class RxCounts:
    """One endpoint's receive side, since start."""

    datagrams: int = 0          # read from the socket (or stream reads, for TCP)
    bytes: int = 0              # of those
    messages: int = 0           # valid MAVLink messages parsed
    bad_data: int = 0           # pymavlink BAD_DATA results: garbage, bad CRCs, unknown ids
    backlog_dropped: int = 0    # datagrams dropped because their peer's backlog was full
    kernel_dropped: int = 0     # datagrams the kernel dropped on a full socket buffer (Linux)
    deferred_ticks: int = 0     # ticks whose budget ran out with bytes still waiting
    peers_refused: int = 0      # valid messages from a new address while MAX_PEERS talking peers were admitted
    peers_replaced: int = 0     # peers silent for PEER_STALE_US that gave their place to a new address

    def as_dict(self) -> dict:
        return asdict(self)


def enable_overflow_count(sock: socket.socket) -> bool:
    """Ask the kernel to report its drops on `sock`; whether it will."""
    if not _OVERFLOW_SUPPORTED:
        return False
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
    except OSError:
        return False
    return True


def recv_datagram(sock: socket.socket, counts: RxCounts, overflow: bool):
    """One datagram and its sender, noting the kernel's drop count when it comes with it."""
    if not overflow:
        return sock.recvfrom(MAX_DATAGRAM_READ_BYTES)
    data, ancillary, _flags, address = sock.recvmsg(MAX_DATAGRAM_READ_BYTES, _ANCILLARY_BYTES)
    for level, kind, payload in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_RXQ_OVFL and len(payload) >= 4:
            counts.kernel_dropped = max(counts.kernel_dropped, struct.unpack("=I", payload[:4])[0])
    return data, address


def parse_backlogs(peers: Callable[[], list], decode: Callable, deadline_us: int | None,
                   clock_us: Callable[[], int]) -> bool:
    """Parse the waiting bytes of `peers()` (objects with a `backlog` bytearray) chunk by chunk,
    round robin, with `decode(peer, chunk)`, until none wait or the clock passes `deadline_us`
    (None: no deadline). Whether bytes are still waiting."""
    while True:
        waiting = [peer for peer in peers() if peer.backlog]
        if not waiting:
            return False
        for peer in waiting:
            chunk = bytes(peer.backlog[:PARSE_CHUNK_BYTES])
            del peer.backlog[:PARSE_CHUNK_BYTES]
            decode(peer, chunk)
            if deadline_us is not None and clock_us() >= deadline_us:
                return any(peer.backlog for peer in peers())
