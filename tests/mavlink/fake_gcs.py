"""Fake ground stations, through real MAVLink encoding.

`FakeGcs`, for the socket-free protocol-server tests, encodes as its own sysid/compid and has the
bench's vehicle-side decoder parse the bytes, so the server sees exactly what would come off the
wire; it reads what the server sent to its target. The bench provides `server`, `vehicle_decoder`,
`outbox` (a list of (target, decoded message)) and `current_us()`.

`UdpGcs` is one on a loopback UDP socket of its own, for tests that run a whole `MavlinkVehicle`
and its `Link`: several of them are several ground stations, each a peer the link tells apart.
"""

from __future__ import annotations

import socket

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.service import BROADCAST


class FakeGcs:
    def __init__(self, bench, target, system_id: int, component_id: int):
        self.bench, self.target = bench, target
        self.system_id, self.component_id = system_id, component_id
        self._encoder = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._cursor = 0

    def send(self, message) -> None:
        (decoded,) = self.bench.vehicle_decoder.parse_buffer(message.pack(self._encoder))
        self.bench.server.handle(decoded, self.target, self.bench.current_us())

    def take(self, type_name: str | None = None) -> list:
        """Messages sent to this peer (or broadcast) since the last take, optionally of one type."""
        new = self.bench.outbox[self._cursor:]
        self._cursor = len(self.bench.outbox)
        mine = [msg for target, msg in new if target in (self.target, BROADCAST)]
        return [msg for msg in mine if type_name is None or msg.get_type() == type_name]


class UdpGcs:
    """A ground station on 127.0.0.1, non-blocking: `send` goes to the address the vehicle last
    sent from (or `vehicle_address` set by the test), `take` reads what has arrived, by type."""

    def __init__(self, system_id: int, component_id: int):
        self.system_id, self.component_id = system_id, component_id
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.vehicle_address = None
        self._encoder = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._decoder = mavlink.MAVLink(None)
        self._inbox: list = []

    def send(self, message) -> None:
        self.sock.sendto(message.pack(self._encoder), self.vehicle_address)

    def collect(self) -> None:
        """Read every datagram waiting (loopback delivers at sendto, so a reply is here at once)."""
        while True:
            try:
                data, self.vehicle_address = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            self._inbox.extend(self._decoder.parse_buffer(data) or ())

    def take(self, *type_names: str) -> list:
        """What has arrived and not been taken yet, in order: every message, or only those of
        `type_names` (the others wait for a later take)."""
        self.collect()
        taken = [msg for msg in self._inbox if not type_names or msg.get_type() in type_names]
        self._inbox = [msg for msg in self._inbox if type_names and msg.get_type() not in type_names]
        return taken

    def close(self) -> None:
        self.sock.close()
