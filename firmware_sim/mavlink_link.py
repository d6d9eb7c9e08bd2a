"""MAVLink 2 transport over UDP and TCP, as PX4 SITL lays it out (every byte through pymavlink).

Endpoints:
- `UdpEndpoint` with a default remote ("send first", PX4 style): bound to a fixed local port, it
  sends to the remote (e.g. 127.0.0.1:14550) until someone talks to it, then to every peer it has
  heard from (it learns and follows addresses: a GCS that restarts on another port is found again).
- `UdpEndpoint` without a remote ("listen", udpin style): waits for peers.
- `TcpServerEndpoint`: accepts connections (ArduPilot's TCP 5760 style), one peer per connection.

A peer that has only ever sent MAVLink 1 is answered in MAVLink 1. Peers silent for
`PEER_TIMEOUT_US` are forgotten. Everything is non-blocking: `poll` drains what has arrived and
`send` never waits, so the link can run inside the scheduler's tasks. `Link.recorder`, if set,
gets every packet received and, once per message whatever the number of peers, every packet sent
(the MAVLink 2 packing when a peer got one): the telemetry log.
"""

from __future__ import annotations

import errno
import select
import socket
from dataclasses import dataclass, field
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

PEER_TIMEOUT_US = 30_000_000
MAX_DATAGRAMS_PER_POLL = 500
_MAGIC_V1 = 0xFE
MAVLINK1_MAX_ID = 255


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
    last_heard_us: int = 0
    mavlink1_only: bool = True
    connection: socket.socket | None = None

    def __repr__(self) -> str:
        return f"Peer({self.endpoint.name}, {self.address})"


def _parser() -> mavlink.MAVLink:
    parser = mavlink.MAVLink(_Sink())
    parser.robust_parsing = True
    return parser


def _decode(peer: Peer, data: bytes, now_us: int) -> list[tuple[object, Peer]]:
    out = []
    for msg in peer.parser.parse_buffer(data) or ():
        if msg.get_type() == "BAD_DATA":
            continue
        peer.last_heard_us = now_us
        if msg.get_msgbuf()[0] != _MAGIC_V1:
            peer.mavlink1_only = False
        out.append((msg, peer))
    return out


class _Encoder:
    """One MAVLink channel: our ids and its own sequence number."""

    def __init__(self, system_id: int, component_id: int):
        self._mav = mavlink.MAVLink(_Sink(), system_id, component_id)

    def pack(self, message, mavlink1: bool) -> bytes:
        buf = message.pack(self._mav, force_mavlink1=mavlink1)
        self._mav.seq = (self._mav.seq + 1) % 256
        return buf


class UdpEndpoint:
    """A bound UDP socket; `remote` makes it send first to that address."""

    def __init__(self, name: str, bind: tuple[str, int], system_id: int, component_id: int,
                 remote: tuple[str, int] | None = None):
        self.name = name
        self.remote = remote
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        try:
            self.sock.bind(bind)
        except OSError as exc:
            self.sock.close()
            raise OSError(exc.errno, f"{name}: cannot bind UDP {bind[0]}:{bind[1]}: {exc.strerror}") from None
        self.local_address = self.sock.getsockname()
        self.peers: dict[object, Peer] = {}
        self._encoder = _Encoder(system_id, component_id)

    def sockets(self) -> list[socket.socket]:
        return [self.sock]

    def describe(self) -> str:
        host, port = self.local_address
        if self.remote:
            return f"{self.name}: udp {host}:{port} -> {self.remote[0]}:{self.remote[1]} (sends first)"
        return f"{self.name}: udp listening on {host}:{port}"

    def poll(self, now_us: int) -> list[tuple[object, Peer]]:
        received = []
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            try:
                data, address = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                continue  # ICMP from a remote nobody listens on yet
            peer = self.peers.get(address)
            if peer is None:
                peer = self.peers[address] = Peer(self, address, _parser())
            received.extend(_decode(peer, data, now_us))
        self._forget_silent(now_us)
        return received

    def _forget_silent(self, now_us: int) -> None:
        for address, peer in list(self.peers.items()):
            if now_us - peer.last_heard_us > PEER_TIMEOUT_US:
                del self.peers[address]

    def send(self, message, peer: Peer | None = None) -> bytes | None:
        """To one peer, or (None) to every peer heard from, or to the remote while there is none.
        Returns the packet that went out (MAVLink 2 if any peer got that), None if none did."""
        targets = [peer] if peer is not None else list(self.peers.values())
        if not targets:
            if self.remote is None:
                return None
            packet = self._encoder.pack(message, False)
            self._sendto(packet, self.remote)
            return packet
        packed: dict[bool, bytes] = {}
        for target in targets:
            v1 = target.mavlink1_only
            if v1 and message.id > MAVLINK1_MAX_ID:
                continue  # MAVLink 1 cannot carry it
            if v1 not in packed:
                packed[v1] = self._encoder.pack(message, v1)
            self._sendto(packed[v1], target.address)
        return packed.get(False, packed.get(True))

    def _sendto(self, data: bytes, address) -> None:
        try:
            self.sock.sendto(data, address)
        except (BlockingIOError, ConnectionRefusedError, InterruptedError):
            pass  # a full buffer or nobody listening: UDP telemetry is best effort
        except OSError as exc:
            if exc.errno not in (errno.ENETUNREACH, errno.EHOSTUNREACH, errno.EPERM):
                raise

    def close(self) -> None:
        self.sock.close()


class TcpServerEndpoint:
    """A listening TCP socket; every accepted connection is a peer with its own stream parser."""

    def __init__(self, name: str, bind: tuple[str, int], system_id: int, component_id: int):
        self.name = name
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
        self.peers: dict[object, Peer] = {}
        self._encoder = _Encoder(system_id, component_id)

    def sockets(self) -> list[socket.socket]:
        return [self.server] + [peer.connection for peer in self.peers.values()]

    def describe(self) -> str:
        host, port = self.local_address
        return f"{self.name}: tcp server on {host}:{port}"

    def poll(self, now_us: int) -> list[tuple[object, Peer]]:
        while True:
            try:
                connection, address = self.server.accept()
            except (BlockingIOError, InterruptedError):
                break
            connection.setblocking(False)
            connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.peers[address] = Peer(self, address, _parser(), now_us, connection=connection)
        received = []
        for address, peer in list(self.peers.items()):
            while True:
                try:
                    data = peer.connection.recv(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    data = b""
                if not data:
                    self._drop(address)
                    break
                received.extend(_decode(peer, data, now_us))
        return received

    def send(self, message, peer: Peer | None = None) -> bytes | None:
        """Returns a packet that went out (MAVLink 2 if any peer got that), None if none did."""
        targets = [peer] if peer is not None else list(self.peers.values())
        sent = None
        for target in targets:
            if target.mavlink1_only and message.id > MAVLINK1_MAX_ID:
                continue
            data = self._encoder.pack(message, target.mavlink1_only)
            if sent is None or not target.mavlink1_only:
                sent = data
            try:
                target.connection.sendall(data)
            except BlockingIOError:
                pass  # a slow reader loses telemetry rather than stalling the control loop
            except OSError:
                self._drop(target.address)
        return sent

    def _drop(self, address) -> None:
        peer = self.peers.pop(address, None)
        if peer is not None:
            peer.connection.close()

    def close(self) -> None:
        for address in list(self.peers):
            self._drop(address)
        self.server.close()


@dataclass
class Link:
    """Every endpoint of the vehicle; `send(message, target=None)` is what the services call."""

    endpoints: list = field(default_factory=list)
    recorder: Callable[[bytes], None] | None = None  # gets every packet in and out (see the module notes)

    def poll(self, now_us: int) -> list[tuple[object, Peer]]:
        received = []
        for endpoint in self.endpoints:
            received.extend(endpoint.poll(now_us))
        if self.recorder is not None:
            for msg, _ in received:
                self.recorder(msg.get_msgbuf())
        return received

    def wait_readable(self, timeout_s: float) -> bool:
        """Block up to `timeout_s` until some endpoint has data (True) or not (False)."""
        sockets = []
        for endpoint in self.endpoints:
            sockets.extend(endpoint.sockets())
        if not sockets:
            return False
        readable, _, _ = select.select(sockets, [], [], max(0.0, timeout_s))
        return bool(readable)

    def send(self, message, target: Peer | None = None) -> None:
        if target is not None:
            self._record(target.endpoint.send(message, target))
            return
        sent = None
        for endpoint in self.endpoints:
            sent = endpoint.send(message) or sent
        self._record(sent)

    def send_on(self, endpoint, message) -> None:
        """On one endpoint only: what its own stream table says is due."""
        self._record(endpoint.send(message))

    def _record(self, packet: bytes | None) -> None:
        if packet is not None and self.recorder is not None:
            self.recorder(packet)

    def describe(self) -> list[str]:
        return [e.describe() for e in self.endpoints]

    def close(self) -> None:
        for endpoint in self.endpoints:
            endpoint.close()
