"""A ground station's UDP socket for the bare-transport tests, and the messages they send."""

from __future__ import annotations

import socket

from pymavlink.dialects.v20 import common as mavlink


WALL_US = 9_000_000_000  # the wall clock is not zero at boot


def heartbeat(dialect=mavlink):
    return dialect.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def named_value(k: int):
    return mavlink.MAVLink_named_value_float_message(k, b"N%d" % k, float(k))


class Client:
    """A GCS's UDP socket, speaking MAVLink 2 (or 1) as system 255."""

    def __init__(self, dialect=mavlink):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(1.0)
        self.address = self.sock.getsockname()
        self._encoder = dialect.MAVLink(None, srcSystem=255, srcComponent=190)

    def send_to(self, endpoint, message) -> None:
        self.sock.sendto(message.pack(self._encoder), endpoint.local_address)

    def datagram(self) -> bytes:
        return self.sock.recv(65535)

    def nothing_waiting(self) -> bool:
        self.sock.setblocking(False)
        try:
            self.sock.recv(65535)
            return False
        except BlockingIOError:
            return True
        finally:
            self.sock.settimeout(1.0)


def parse(data: bytes) -> list:
    return mavlink.MAVLink(None).parse_buffer(data) or []
