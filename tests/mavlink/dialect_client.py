"""A MAVLink 2 client on a chosen pymavlink dialect, stepping a lockstep vehicle over UDP loopback."""

from __future__ import annotations

import socket

from pymavlink.dialects.v20 import development

from firmware_sim.runtime.clock import FakeClock
from firmware_sim.sitl import Sitl


STEP_S = 0.02  # the client steps the vehicle this long between looks


class Client:
    """A MAVLink 2 client on one dialect (255/190, QGC's ids) stepping a lockstep vehicle."""

    def __init__(self, sitl: Sitl, port: int, wall: FakeClock, dialect):
        self.sitl, self.wall = sitl, wall
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.vehicle = ("127.0.0.1", port)
        self.mav = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True

    def send(self, message) -> None:
        self.sock.sendto(message.pack(self.mav), self.vehicle)

    def run(self, seconds: float) -> list:
        received = []
        for _ in range(max(1, round(seconds / STEP_S))):
            self.sitl.run_for(STEP_S)
            self.wall.advance_us(int(STEP_S * 1e6))
            while True:
                try:
                    data = self.sock.recv(65535)
                except BlockingIOError:
                    break
                received += [m for m in self.mav.parse_buffer(data) or () if m.get_type() != "BAD_DATA"]
        return received

    def command(self, command_id: int, *params: float, seconds: float = 0.1) -> list:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(development.MAVLink_command_long_message(1, 1, command_id, 0, *p))
        return self.run(seconds)


def connect(vehicle, dialect) -> Client:
    client = Client(*vehicle, dialect)
    client.send(dialect.MAVLink_heartbeat_message(dialect.MAV_TYPE_GCS, dialect.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
    client.run(0.1)
    return client
