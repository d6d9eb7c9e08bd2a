"""MAVLink 2 transport over UDP and TCP, as PX4 SITL lays it out (every byte through pymavlink).

Endpoints:
- `UdpEndpoint` with a default remote ("send first", PX4 style): bound to a fixed local port, it
  sends to the remote (e.g. 127.0.0.1:14550) until someone talks to it, then to every peer it has
  heard from (it learns and follows addresses: a GCS that restarts on another port is found again).
- `UdpEndpoint` without a remote ("listen", udpin style): waits for peers.
- `TcpServerEndpoint`: accepts connections (ArduPilot's TCP 5760 style), one peer per connection.

A peer that has only ever sent MAVLink 1 is answered in MAVLink 1. Everything is non-blocking and
costs next to nothing when idle: one selector watches every socket, so `poll` is one zero-timeout
select while nothing has arrived. What arrives is read, parsed and admitted on a budget
(receive.py): `poll(wall_us, budget_us)` parses for at most `budget_us` of wall time and leaves the
rest for the next poll (`backlogged`), so no flood delays the control loop. The link's time is the wall clock (`poll(wall_us)`): peers silent
for PEER_TIMEOUT_US of it are forgotten, looked for once per EXPIRY_INTERVAL_US. `send` sends one
message at once (replies); `send_batch` sends a tick's telemetry as one datagram per peer (one
wake-up of the receiver instead of one per message; QGC, MAVSDK and pymavlink parse every packet
of a datagram). `Link.recorder`, if set, gets every packet received and, once per message whatever
the number of peers, every packet sent (the MAVLink 2 packing when a peer got one): the telemetry log.

A send-first UDP endpoint asks the kernel for ICMP errors (IP_RECVERR, Linux): while its remote has
refused a datagram ("port unreachable": nobody on that port) within REFUSAL_HOLD_US and no peer has
talked to it, it is not `listening`, and the streams give it only the heartbeat (outbound.py).

A UDP endpoint may be impaired (`impair`, see impairment.py): datagrams received pass through its
"up" `Impairment` after recvfrom and before parsing, datagrams sent through its "down" one before
sendto; delayed ones are delivered by `Link.poll` and `Link.flush` (the receive and transmit ticks).
TCP endpoints are never impaired.

An endpoint with `forwarding` on passes on what forwarding.py decides (`forward`: a received
packet, as it arrived, to every peer or to the remote while there is none).

With `Link.sign_with(signing)` (signing.py) every parser checks signatures against the vehicle's
signing state, each endpoint's encoder signs with its own link id, and `_decode` passes on only
what the signing policy admits: a UDP sender whose messages are all refused stays a candidate,
and a TCP connection accepted while the policy admits nothing unsigned starts `muted` (no
telemetry) until a message of its own has been admitted.
"""

from __future__ import annotations

import errno
import selectors
import socket
import sys
import time
from dataclasses import dataclass, field
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.encoder import HOT_IDS, pack_v2
from firmware_sim.mavlink.impairment import Impairment, LinkImpairment, endpoint_impairments
from firmware_sim.mavlink.receive import (BACKLOG_MAX_BYTES, MAX_CANDIDATES, MAX_PEERS, READ_BATCH, RxCounts,
                                          enable_overflow_count, parse_backlogs, recv_datagram)

PEER_TIMEOUT_US = 30_000_000
# a remote whose host answered a datagram with "port unreachable" within this much wall time has
# nobody listening: it gets only the heartbeat (one a second, each one asking again), not the streams
REFUSAL_HOLD_US = 2_500_000
# Linux: ask the kernel to report ICMP errors on an unconnected UDP socket (IP_RECVERR), with the
# address the failed datagram was sent to in its error queue
IP_RECVERR = getattr(socket, "IP_RECVERR", 11)
_ICMP_ERRNOS = frozenset((errno.ECONNREFUSED, errno.EHOSTUNREACH, errno.ENETUNREACH, errno.EMSGSIZE))
_ERRQUEUE_ANCILLARY_BYTES = 512
PEER_STALE_US = 3_000_000  # a peer silent this long may give its place to a newcomer (MAX_PEERS)
EXPIRY_INTERVAL_US = 1_000_000
MAX_DATAGRAM_BYTES = 1472  # a batch is split so no datagram is fragmented on a 1500-byte Ethernet MTU
_MAGIC_V1 = 0xFE
MAVLINK1_MAX_ID = 255
_NOTHING: tuple = ()

Received = list  # of (message, Peer), in arrival order


def wall_clock_us() -> int:
    """The wall clock, monotonic, in integer microseconds (what an impaired endpoint sends on)."""
    return time.monotonic_ns() // 1000


class _Sink:
    """The `file` pymavlink's encoder writes to: we take the bytes ourselves."""

    def write(self, data: bytes) -> None:
        raise RuntimeError("the link packs messages itself; nothing writes through the encoder")


@dataclass(eq=False)
class Peer:
    """Someone who has talked to us on an endpoint; also the target a reply goes to."""

    endpoint: "UdpEndpoint | TcpServerEndpoint"
    address: object
    parser: mavlink.MAVLink
    last_heard_us: int = 0  # wall clock
    mavlink1_only: bool = True
    connection: socket.socket | None = None
    admitted: bool = True  # False: heard from, but no valid message yet (receive.py)
    backlog: bytearray = field(default_factory=bytearray)  # received, not yet parsed
    muted: bool = False  # nothing of its own admitted yet under a strict signing policy: no telemetry

    def __repr__(self) -> str:
        return f"Peer({self.endpoint.name}, {self.address})"


def _parser(signing=None) -> mavlink.MAVLink:
    parser = mavlink.MAVLink(_Sink()) if signing is None else signing.parser(_Sink())
    parser.robust_parsing = True
    return parser


def _decode(peer: Peer, data: bytes, wall_us: int, received: Received) -> None:
    counts = peer.endpoint.rx_counts
    signing = peer.endpoint.signing
    for msg in peer.parser.parse_buffer(data) or _NOTHING:
        if msg.get_type() == "BAD_DATA" or isinstance(msg, mavlink.MAVLink_unknown):  # no CRC to trust it by
            counts.bad_data += 1
            continue
        if signing is not None and not signing.admit(msg, peer):
            continue  # counted by the signing state; a candidate stays one
        if not peer.admitted and not peer.endpoint.admit(peer, wall_us):
            counts.peers_refused += 1
            continue
        counts.messages += 1
        if peer.muted:
            peer.muted = False
            peer.endpoint.on_peers_changed()
        peer.last_heard_us = wall_us
        if msg.get_msgbuf()[0] != _MAGIC_V1:
            peer.mavlink1_only = False
        received.append((msg, peer))


def _enable_unreachable_reports(sock: socket.socket) -> bool:
    """Ask the kernel to report ICMP errors on `sock` (Linux); whether it will."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        sock.setsockopt(socket.IPPROTO_IP, IP_RECVERR, 1)
    except OSError:
        return False
    return True


def _datagrams(packets: list[bytes]) -> list[bytes]:
    """`packets` joined into as few datagrams of at most MAX_DATAGRAM_BYTES as keep them whole."""
    datagrams, current, size = [], [], 0
    for packet in packets:
        if current and size + len(packet) > MAX_DATAGRAM_BYTES:
            datagrams.append(b"".join(current))
            current, size = [], 0
        current.append(packet)
        size += len(packet)
    if current:
        datagrams.append(b"".join(current))
    return datagrams


class _Encoder:
    """One MAVLink channel: our ids and its own sequence number."""

    def __init__(self, system_id: int, component_id: int):
        self._mav = mavlink.MAVLink(_Sink(), system_id, component_id)
        self._ids = system_id, component_id
        self._stamp = None

    def sign_with(self, signing, link_id: int) -> None:
        """Sign MAVLink 2 packets while `signing` has a key, as link `link_id`."""
        self._mav.signing = signing.outgoing(link_id)
        self._stamp = signing.stamp

    def pack(self, message, mavlink1: bool) -> bytes:
        """The next packet of this channel: the hot telemetry unsigned in MAVLink 2 through
        encoder.py, everything else through pymavlink."""
        mav = self._mav
        if type(message).id in HOT_IDS and not mavlink1 and not mav.signing.sign_outgoing:  # (a field may be named id)
            buf = pack_v2(message, mav.seq, *self._ids)
        else:
            if self._stamp is not None:
                self._stamp(mav.signing)
            buf = message.pack(mav, force_mavlink1=mavlink1)
        mav.seq = (mav.seq + 1) % 256
        return buf


class _Endpoint:
    """What both kinds share: a name, peers, an encoder, and a hook telling the link peers changed."""

    def __init__(self, name: str, system_id: int, component_id: int):
        self.name = name
        self.peers: dict[object, Peer] = {}
        self._encoder = _Encoder(system_id, component_id)
        self.signing = None  # the vehicle's signing state (signing.py), once the link signs
        self.on_peers_changed: Callable[[], None] = lambda: None
        self.clock_us: Callable[[], int] = wall_clock_us  # the link sets its own
        self.rx_counts = RxCounts()
        self.forwarding = False  # passes on what is not only for us (forwarding.py; PX4's `mavlink -f`)

    def waiting(self) -> list[Peer]:
        """The peers (admitted or not) with received bytes still to parse."""
        return [peer for peer in self.peers.values() if peer.backlog]

    def admit(self, peer: Peer, wall_us: int) -> bool:
        """Make a provisional peer a peer (its first valid message); False if there is no room
        (MAX_PEERS, none of them stale)."""
        return True

    @property
    def impaired(self) -> bool:
        return False

    def sign_with(self, signing, link_id: int) -> None:
        self.signing = signing
        self._encoder.sign_with(signing, link_id)

    def _new_peer(self, address, wall_us: int, connection: socket.socket | None = None, admitted: bool = True) -> Peer:
        muted = self.signing is not None and self.signing.mutes_new_peers
        return Peer(self, address, _parser(self.signing), wall_us, connection=connection, admitted=admitted,
                    muted=muted)

    def _audience(self) -> list[Peer]:
        return [peer for peer in self.peers.values() if not peer.muted]

    def impairment_counts(self) -> dict:
        return {}

    def flush(self, wall_us: int) -> None:
        """Deliver what an impairment has held until now (nothing to do unimpaired)."""

    @property
    def has_targets(self) -> bool:
        """Whether a broadcast from this endpoint reaches anyone (telemetry is built only then)."""
        return bool(self.peers)

    @property
    def listening(self) -> bool:
        """Whether its streams reach anyone (else only the heartbeat goes out)."""
        return self.has_targets


class UdpEndpoint(_Endpoint):
    """A bound UDP socket; `remote` makes it send first to that address."""

    def __init__(self, name: str, bind: tuple[str, int], system_id: int, component_id: int,
                 remote: tuple[str, int] | None = None):
        super().__init__(name, system_id, component_id)
        self.remote = remote
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        try:
            self.sock.bind(bind)
        except OSError as exc:
            self.sock.close()
            raise OSError(exc.errno, f"{name}: cannot bind UDP {bind[0]}:{bind[1]}: {exc.strerror}") from None
        self.local_address = self.sock.getsockname()
        self.uplink: Impairment | None = None    # on what is received
        self.downlink: Impairment | None = None  # on what is sent
        self._overflow_counted = enable_overflow_count(self.sock)
        self._candidates: dict[object, Peer] = {}  # heard from, no valid message yet
        self._unreachable_reported = remote is not None and _enable_unreachable_reports(self.sock)
        self._remote_refused_us: int | None = None  # wall time the remote last refused a datagram

    def impair(self, up: Impairment, down: Impairment) -> None:
        """Pass what is received through `up` and what is sent through `down` (unless they do nothing)."""
        self.uplink = up if up.active else None
        self.downlink = down if down.active else None

    @property
    def impaired(self) -> bool:
        return self.uplink is not None or self.downlink is not None

    def impairment_counts(self) -> dict:
        return {direction: impairment.counts.as_dict()
                for direction, impairment in (("up", self.uplink), ("down", self.downlink)) if impairment is not None}

    def flush(self, wall_us: int) -> None:
        if self.uplink is not None:
            for data, address in self.uplink.due(wall_us):
                self._handle(data, address, wall_us)
        if self.downlink is not None:
            for datagram, address in self.downlink.due(wall_us):
                self._sendto(datagram, address)

    def attach(self, selector: selectors.BaseSelector) -> None:
        selector.register(self.sock, selectors.EVENT_READ, self._read)

    def describe(self) -> str:
        host, port = self.local_address
        if self.remote:
            return f"{self.name}: udp {host}:{port} -> {self.remote[0]}:{self.remote[1]} (sends first)"
        return f"{self.name}: udp listening on {host}:{port}"

    @property
    def has_targets(self) -> bool:
        return bool(self.peers) or self.remote is not None

    @property
    def listening(self) -> bool:
        """Whether the streams reach anyone: a peer, or the remote unless it has refused a datagram
        within REFUSAL_HOLD_US (loopback, or a host that answers with ICMP: nobody on that port)."""
        if self.peers:
            return True
        refused_us = self._remote_refused_us
        return self.remote is not None and (refused_us is None or self.clock_us() - refused_us > REFUSAL_HOLD_US)

    def _note_unreachable(self) -> None:
        """Empty the socket's error queue (IP_RECVERR: each entry is a datagram ICMP turned back,
        with the address it was sent to), noting when the remote refused one."""
        if not self._unreachable_reported:
            return
        while True:
            try:
                _data, _ancillary, _flags, address = self.sock.recvmsg(1, _ERRQUEUE_ANCILLARY_BYTES,
                                                                       socket.MSG_ERRQUEUE)
            except OSError:  # empty (EAGAIN)
                return
            if address == self.remote:
                self._remote_refused_us = self.clock_us()

    def _read(self, wall_us: int, deadline_us: int | None) -> None:
        """Up to READ_BATCH datagrams into their peers' backlogs, until `deadline_us` (the rest wait
        in the kernel)."""
        counts = self.rx_counts
        for _ in range(READ_BATCH):
            if deadline_us is not None and self.clock_us() >= deadline_us:
                return
            try:
                data, address = recv_datagram(self.sock, counts, self._overflow_counted)
            except (BlockingIOError, InterruptedError):
                self._note_unreachable()  # readable for an ICMP error whose report a send took already
                return
            except OSError as exc:
                if exc.errno not in _ICMP_ERRNOS:
                    raise
                self._note_unreachable()  # ICMP for a datagram sent: a remote nobody listens on
                continue
            counts.datagrams += 1
            counts.bytes += len(data)
            if self.uplink is None:
                self._handle(data, address, wall_us)
            else:
                for data, address in self.uplink.process(((data, address),), wall_us):
                    self._handle(data, address, wall_us)

    def _handle(self, data: bytes, address, wall_us: int) -> None:
        """Into the sender's backlog; a sender never heard from waits as a candidate."""
        peer = self.peers.get(address) or self._candidates.get(address)
        if peer is None:
            if len(self._candidates) >= MAX_CANDIDATES:
                del self._candidates[next(iter(self._candidates))]  # the oldest
            peer = self._candidates[address] = self._new_peer(address, wall_us, admitted=False)
        if len(peer.backlog) + len(data) > BACKLOG_MAX_BYTES:
            self.rx_counts.backlog_dropped += 1
            return
        peer.backlog += data

    def waiting(self) -> list[Peer]:
        return [peer for peers in (self.peers, self._candidates) for peer in peers.values() if peer.backlog]

    def admit(self, peer: Peer, wall_us: int) -> bool:
        if len(self.peers) >= MAX_PEERS:
            # a newcomer takes the place of the peer silent longest, if that one has missed a few
            # heartbeats (a GCS that has gone: a script run again and again comes from a new port
            # each time); peers that are talking are never pushed out by newcomers
            address, stalest = min(self.peers.items(), key=lambda entry: entry[1].last_heard_us)
            if wall_us - stalest.last_heard_us < PEER_STALE_US:
                return False
            del self.peers[address]
            self.rx_counts.peers_replaced += 1
        self._candidates.pop(peer.address, None)
        peer.admitted = True
        self.peers[peer.address] = peer
        self.on_peers_changed()
        return True

    def forget_silent(self, wall_us: int) -> None:
        """Drop peers not heard from for PEER_TIMEOUT_US (over UDP nothing else says they have gone),
        and candidates as silent."""
        silent = [address for address, peer in self.peers.items() if wall_us - peer.last_heard_us > PEER_TIMEOUT_US]
        for address in silent:
            del self.peers[address]
        for address in [a for a, peer in self._candidates.items() if wall_us - peer.last_heard_us > PEER_TIMEOUT_US]:
            del self._candidates[address]
        if silent:
            self.on_peers_changed()

    def send(self, message, peer: Peer | None = None) -> bytes | None:
        """To one peer, or (None) to every peer heard from, or to the remote while there is none.
        Returns the packet that went out (MAVLink 2 if any peer got that), None if none did."""
        sent = self._send_packed([message], [peer] if peer is not None else None)
        return sent[0] if sent else None

    def send_batch(self, messages: list) -> list[bytes]:
        """Every message to every target, in as few datagrams as fit; the packets that went out."""
        return self._send_packed(messages, None)

    def _send_packed(self, messages: list, targets: list[Peer] | None) -> list[bytes]:
        if targets is None:
            targets = self._audience()
            if not targets:
                if self.remote is None:
                    return []
                packets = [self._encoder.pack(message, False) for message in messages]
                self._send_datagrams(packets, self.remote)
                return packets
        by_version: dict[bool, list[bytes | None]] = {}
        for target in targets:
            v1 = target.mavlink1_only
            if v1 not in by_version:  # MAVLink 1 cannot carry ids above 255
                by_version[v1] = [self._encoder.pack(m, v1) if not v1 or m.id <= MAVLINK1_MAX_ID else None
                                  for m in messages]
            self._send_datagrams([p for p in by_version[v1] if p is not None], target.address)
        if False in by_version:  # MAVLink 2 carries every message: that is the record
            return by_version[False]
        return [p for p in by_version.get(True, ()) if p is not None]

    def forward(self, packet: bytes) -> None:
        """Send a packet received elsewhere, as it arrived, to every peer (or the remote while there is none)."""
        targets = [peer.address for peer in self._audience()] or ([self.remote] if self.remote else [])
        for address in targets:
            self._send_datagrams([packet], address)

    def _send_datagrams(self, packets: list[bytes], address) -> None:
        datagrams = packets if len(packets) == 1 else _datagrams(packets)
        if self.downlink is not None:
            for datagram, to in self.downlink.process([(d, address) for d in datagrams], self.clock_us()):
                self._sendto(datagram, to)
            return
        for datagram in datagrams:
            self._sendto(datagram, address)

    def _sendto(self, datagram: bytes, address) -> None:
        try:
            self.sock.sendto(datagram, address)
        except (BlockingIOError, InterruptedError):
            pass  # a full buffer: UDP telemetry is best effort
        except OSError as exc:  # an earlier datagram's ICMP error, or no route
            if exc.errno not in _ICMP_ERRNOS and exc.errno != errno.EPERM:
                raise
            self._note_unreachable()

    def close(self) -> None:
        self.sock.close()


class TcpServerEndpoint(_Endpoint):
    """A listening TCP socket; every accepted connection is a peer with its own stream parser."""

    def __init__(self, name: str, bind: tuple[str, int], system_id: int, component_id: int):
        super().__init__(name, system_id, component_id)
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.server.bind(bind)
        except OSError as exc:
            self.server.close()
            raise OSError(exc.errno, f"{name}: cannot bind TCP {bind[0]}:{bind[1]}: {exc.strerror}") from None
        self.server.listen(8)
        self.server.setblocking(False)
        self.local_address = self.server.getsockname()
        self._selector: selectors.BaseSelector | None = None

    def attach(self, selector: selectors.BaseSelector) -> None:
        self._selector = selector
        selector.register(self.server, selectors.EVENT_READ, self._accept)

    def describe(self) -> str:
        host, port = self.local_address
        return f"{self.name}: tcp server on {host}:{port}"

    def _accept(self, wall_us: int, deadline_us: int | None) -> None:
        try:
            connection, address = self.server.accept()
        except (BlockingIOError, InterruptedError, ConnectionAbortedError):
            return
        connection.setblocking(False)
        connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        peer = self.peers[address] = self._new_peer(address, wall_us, connection)
        self._selector.register(connection, selectors.EVENT_READ, lambda now, deadline: self._read(peer, now))
        self.on_peers_changed()

    def _read(self, peer: Peer, wall_us: int) -> None:
        """Into the peer's backlog, as much as it has room for (TCP holds the rest at the sender)."""
        room = BACKLOG_MAX_BYTES - len(peer.backlog)
        if room <= 0:
            return
        try:
            data = peer.connection.recv(room)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if data:
            self.rx_counts.datagrams += 1
            self.rx_counts.bytes += len(data)
            peer.backlog += data
        else:
            self._drop(peer.address)

    def forget_silent(self, wall_us: int) -> None:
        """A TCP peer leaves when its connection closes: nothing to expire."""

    def send(self, message, peer: Peer | None = None) -> bytes | None:
        """Returns a packet that went out (MAVLink 2 if any peer got that), None if none did."""
        sent = self._send_packed([message], [peer] if peer is not None else self._audience())
        return sent[0] if sent else None

    def send_batch(self, messages: list) -> list[bytes]:
        return self._send_packed(messages, self._audience())

    def _send_packed(self, messages: list, targets: list[Peer]) -> list[bytes]:
        sent: list[bytes | None] = [None] * len(messages)
        for target in targets:
            v1 = target.mavlink1_only
            packets = [self._encoder.pack(m, v1) if not v1 or m.id <= MAVLINK1_MAX_ID else None for m in messages]
            for index, packet in enumerate(packets):
                if packet is not None and (sent[index] is None or not v1):
                    sent[index] = packet
            try:
                target.connection.sendall(b"".join(p for p in packets if p is not None))
            except BlockingIOError:
                pass  # a slow reader loses telemetry rather than stalling the control loop
            except OSError:
                self._drop(target.address)
        return [p for p in sent if p is not None]

    def forward(self, packet: bytes) -> None:
        """Send a packet received elsewhere, as it arrived, to every connection."""
        for target in self._audience():
            try:
                target.connection.sendall(packet)
            except BlockingIOError:
                pass
            except OSError:
                self._drop(target.address)

    def _drop(self, address) -> None:
        peer = self.peers.pop(address, None)
        if peer is not None:
            self._selector.unregister(peer.connection)
            peer.connection.close()
            self.on_peers_changed()

    def close(self) -> None:
        for address in list(self.peers):
            self._drop(address)
        self.server.close()


class Link:
    """Every endpoint of the vehicle; `send(message, target=None)` is what the services call.

    `peers_version` counts changes to any endpoint's peers, so the transmit task can tell when an
    endpoint has gained or lost its audience without looking at every endpoint every tick.
    """

    def __init__(self, endpoints=(), recorder: Callable[[bytes], None] | None = None,
                 clock_us: Callable[[], int] | None = None):
        self.endpoints = list(endpoints)
        self.recorder = recorder  # gets every packet in and out (see the module notes)
        self.peers_version = 0
        self._selector = selectors.DefaultSelector()
        self._next_expiry_us = 0
        for endpoint in self.endpoints:
            endpoint.attach(self._selector)
            endpoint.on_peers_changed = self._peers_changed
        self.set_clock(clock_us or wall_clock_us)
        self._impaired: list = [endpoint for endpoint in self.endpoints if endpoint.impaired]
        self.backlogged = False  # bytes received and not yet parsed (the last poll's budget ran out)

    def impair(self, impairment: LinkImpairment, seed: int) -> None:
        """Impair every UDP endpoint both ways, each direction of each with its own stream of `seed`."""
        for endpoint in self.endpoints:
            if isinstance(endpoint, UdpEndpoint):
                endpoint.impair(**endpoint_impairments(impairment, seed, endpoint.name))
        self._impaired = [endpoint for endpoint in self.endpoints if endpoint.impaired]

    def sign_with(self, signing) -> None:
        """Check, sign and admit through `signing` (signing.py); each endpoint's link id is its index."""
        for link_id, endpoint in enumerate(self.endpoints):
            endpoint.sign_with(signing, link_id)

    def set_clock(self, clock_us: Callable[[], int]) -> None:
        """The wall clock impaired endpoints time their delays on and the receive budget is spent
        on (the vehicle's housekeeping clock)."""
        self._clock_us = clock_us
        for endpoint in self.endpoints:
            endpoint.clock_us = clock_us

    def rx_counts(self) -> dict:
        """Per endpoint: what was read, parsed, dropped and deferred (receive.RxCounts)."""
        return {endpoint.name: endpoint.rx_counts.as_dict() for endpoint in self.endpoints}

    @property
    def impaired(self) -> list:
        """The endpoints with an impairment (see impairment.py)."""
        return self._impaired

    def impairment_counts(self) -> dict:
        """Per impaired endpoint and direction: seen, delivered, dropped, duplicated, reordered, delayed."""
        return {endpoint.name: endpoint.impairment_counts() for endpoint in self.impaired}

    def flush(self, wall_us: int) -> None:
        """Send what an impairment has delayed until now (the transmit tick calls it)."""
        for endpoint in self._impaired:
            if endpoint.downlink is not None:
                for datagram, address in endpoint.downlink.due(wall_us):
                    endpoint._sendto(datagram, address)

    def _peers_changed(self) -> None:
        self.peers_version += 1

    def poll(self, wall_us: int, budget_us: int | None = None,
             deliver: Callable[[object, Peer], None] | None = None) -> Received | tuple:
        """What has arrived, as (message, peer); `wall_us` is the wall clock. With `budget_us`, the
        parse stops once that much wall time has gone and the rest waits (`backlogged`); `deliver`,
        if given, gets each message as soon as it is parsed, so its handling is inside the budget."""
        if wall_us >= self._next_expiry_us:
            self._next_expiry_us = wall_us + EXPIRY_INTERVAL_US
            for endpoint in self.endpoints:
                endpoint.forget_silent(wall_us)
        for endpoint in self._impaired:
            endpoint.flush(wall_us)
            self.backlogged = self.backlogged or bool(endpoint.waiting())
        ready = self._selector.select(0)
        if not ready and not self.backlogged:
            return _NOTHING
        deadline_us = None if budget_us is None else wall_us + budget_us
        for key, _ in ready:  # reading counts against the budget too
            key.data(wall_us, deadline_us)
        received: Received = []

        def decode(peer: Peer, chunk: bytes) -> None:
            first = len(received)
            _decode(peer, chunk, wall_us, received)
            for msg, sender in received[first:]:
                if self.recorder is not None:
                    self.recorder(msg.get_msgbuf())
                if deliver is not None:
                    deliver(msg, sender)

        self.backlogged = parse_backlogs(self._waiting, decode, deadline_us, self._clock_us)
        if self.backlogged:
            for endpoint in self.endpoints:
                if endpoint.waiting():
                    endpoint.rx_counts.deferred_ticks += 1
        return received

    def _waiting(self) -> list[Peer]:
        return [peer for endpoint in self.endpoints for peer in endpoint.waiting()]

    def fileno(self) -> int:
        """A descriptor readable whenever some endpoint is (the selector's own), for a caller that
        waits on the link and on sockets of its own at once (a stepped vehicle's control channel)."""
        return self._selector.fileno()

    def wait_readable(self, timeout_s: float) -> bool:
        """Block up to `timeout_s` until some endpoint has data (True) or not (False); True at
        once while received bytes wait to be parsed."""
        return self.backlogged or bool(self._selector.select(max(0.0, timeout_s)))

    def send(self, message, target: Peer | None = None) -> None:
        if target is not None:
            self._record(target.endpoint.send(message, target))
            return
        sent = None
        for endpoint in self.endpoints:
            sent = endpoint.send(message) or sent
        self._record(sent)

    def send_batch(self, endpoint, messages: list) -> None:
        """On one endpoint only, together: what its own stream table says is due this tick."""
        packets = endpoint.send_batch(messages)
        if self.recorder is not None:
            for packet in packets:
                self.recorder(packet)

    def send_batch_to(self, target: Peer, messages: list) -> None:
        """To one peer only, together (a log download's chunks): as few datagrams as keep them whole."""
        packets = target.endpoint._send_packed(messages, [target])
        if self.recorder is not None:
            for packet in packets:
                self.recorder(packet)

    def _record(self, packet: bytes | None) -> None:
        if packet is not None and self.recorder is not None:
            self.recorder(packet)

    def describe(self) -> list[str]:
        return [e.describe() for e in self.endpoints]

    def close(self) -> None:
        for endpoint in self.endpoints:
            endpoint.close()
        self._selector.close()
