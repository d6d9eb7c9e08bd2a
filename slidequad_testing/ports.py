"""Free loopback ports for a vehicle and its clients, and a clear error when a port asked for is taken.

A port found free here may be taken by another process before the vehicle binds it (the usual race
of every "free port" helper); the ports the vehicle itself binds are checked again just before it
starts, so a taken one is named in the error instead of surfacing as the vehicle's bare errno.
"""

from __future__ import annotations

import errno
import socket

LOOPBACK = "127.0.0.1"
KIND_NAMES = {socket.SOCK_DGRAM: "UDP", socket.SOCK_STREAM: "TCP"}


class PortInUseError(OSError):
    """A port the vehicle must bind is held by another socket; the message names it and its role."""

    def __init__(self, port: int, kind: int, role: str):
        self.port, self.kind, self.role = port, kind, role
        super().__init__(errno.EADDRINUSE, f"{KIND_NAMES[kind]} port {LOOPBACK}:{port} ({role}) is already in use "
                                           "by another process: pick another port, or leave it out for a free one")


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A loopback port no socket holds now (the kernel's pick)."""
    with socket.socket(socket.AF_INET, kind) as probe:
        probe.bind((LOOPBACK, 0))
        return probe.getsockname()[1]


def free_ports(count: int, kind: int = socket.SOCK_DGRAM) -> list[int]:
    """`count` distinct free loopback ports (held together while picked, so none repeats)."""
    held = []
    try:
        for _ in range(count):
            probe = socket.socket(socket.AF_INET, kind)
            held.append(probe)
            probe.bind((LOOPBACK, 0))
        return [probe.getsockname()[1] for probe in held]
    finally:
        for probe in held:
            probe.close()


def free_port_run(length: int, kind: int = socket.SOCK_DGRAM, exclude=(), attempts: int = 50) -> int:
    """The first of `length` consecutive free loopback ports, none of them in `exclude` (a swarm's
    --listen P gives vehicle k P+k)."""
    for _ in range(attempts):
        first = free_port(kind)
        run = range(first, first + length)
        if run[-1] <= 65535 and not set(run) & set(exclude) and all(is_free(port, kind) for port in run[1:]):
            return first
    raise OSError(f"no run of {length} consecutive free {KIND_NAMES[kind]} ports found in {attempts} attempts")


def is_free(port: int, kind: int = socket.SOCK_DGRAM) -> bool:
    with socket.socket(socket.AF_INET, kind) as probe:
        try:
            probe.bind((LOOPBACK, port))
        except OSError:
            return False
        return True


def check_free(port: int, kind: int, role: str) -> None:
    """Raise PortInUseError naming `port` and its `role` when another socket holds it."""
    if not is_free(port, kind):
        raise PortInUseError(port, kind, role)
