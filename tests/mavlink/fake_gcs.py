"""A fake ground station for the socket-free protocol-server tests, through real MAVLink encoding.

It encodes as its own sysid/compid and has the bench's vehicle-side decoder parse the bytes, so the
server sees exactly what would come off the wire; it reads what the server sent to its target.
The bench provides `server`, `vehicle_decoder`, `outbox` (a list of (target, decoded message)) and
`current_us()`.
"""

from __future__ import annotations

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
