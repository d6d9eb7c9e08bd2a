"""Where each kind of client reaches the vehicle, and the `slidequad-sitl` link options that open it.

PX4 SITL's layout, on free loopback ports instead of its fixed ones (so parallel test workers never
meet): the vehicle sends first to a ground station's port (PX4's 14550: pymavlink `udpin:`, or
QGroundControl listening there) and to an API port at the onboard link's higher rates (PX4's 14540:
MAVSDK `udpin://`); it also waits on a port of its own for a client that talks first (`udpout:`;
in a swarm vehicle k waits on that port + k, one client per vehicle). The send-first ports are
shared by a swarm's vehicles, as one QGC on 14550 sees every PX4 SITL instance. A last send-first
port is the kit's own listener (`watch.VehicleWatch`), which never transmits, so it neither counts
as a ground station nor steals a client's link.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass

from slidequad_testing.ports import LOOPBACK, check_free, free_port_run, free_ports

FREE = 0  # a port request: any free port (None: no such link)


@dataclass(frozen=True)
class LinkRequest:
    """Ports asked for: FREE (the default) for a free one, a number for that one, None for no link."""

    pymavlink_port: int | None = FREE   # the vehicle sends to it; the client listens (udpin)
    mavsdk_port: int | None = FREE      # the same at the API link's rates
    listen_port: int | None = FREE      # the vehicle listens on it; the client sends first (udpout)
    qgc_port: int | None = None         # e.g. 14550 for a QGroundControl watching the test (not FREE)


@dataclass(frozen=True)
class ClientLinks:
    """The ports of one run (one vehicle, or a swarm's shared ports), resolved."""

    probe_port: int
    pymavlink_port: int | None
    mavsdk_port: int | None
    listen_port: int | None
    qgc_port: int | None
    count: int = 1

    @classmethod
    def resolve(cls, request: LinkRequest, probe_port: int, count: int) -> ClientLinks:
        """Free ports for what asks for FREE; the vehicle's own (listen) ports checked free."""
        asked = (request.pymavlink_port, request.mavsdk_port)
        free = iter(free_ports(sum(port == FREE for port in asked)))  # distinct from each other
        pymavlink, mavsdk = (next(free) if port == FREE else port for port in asked)
        if request.listen_port == FREE:
            listen = free_port_run(count, exclude=(pymavlink, mavsdk, probe_port))
        else:
            listen = request.listen_port
            if listen is not None:
                for k in range(count):
                    check_free(listen + k, socket.SOCK_DGRAM, f"vehicle {k + 1}'s listen port")
        return cls(probe_port, pymavlink, mavsdk, listen, request.qgc_port, count)

    def argv(self) -> list[str]:
        argv = ["--no-default-links", "--gcs", f"{LOOPBACK}:{self.probe_port}"]
        if self.pymavlink_port is not None:
            argv += ["--gcs", f"{LOOPBACK}:{self.pymavlink_port}"]
        if self.mavsdk_port is not None:
            argv += ["--api", f"{LOOPBACK}:{self.mavsdk_port}"]
        if self.listen_port is not None:
            argv += ["--listen", f"{LOOPBACK}:{self.listen_port}"]
        if self.qgc_port is not None:
            argv += ["--gcs", f"{LOOPBACK}:{self.qgc_port}"]
        return argv

    @property
    def pymavlink_url(self) -> str | None:
        """pymavlink's `mavutil.mavlink_connection(url)`: heartbeats arrive at once (every vehicle of a swarm)."""
        return None if self.pymavlink_port is None else f"udpin:{LOOPBACK}:{self.pymavlink_port}"

    @property
    def mavsdk_url(self) -> str | None:
        """MAVSDK 4's `add_any_connection(url)` (or System.connect): it listens, the vehicle sends first."""
        return None if self.mavsdk_port is None else f"udpin://{LOOPBACK}:{self.mavsdk_port}"

    def listen_port_of(self, k: int) -> int | None:
        return None if self.listen_port is None else self.listen_port + k

    def pymavlink_out_url(self, k: int = 0) -> str | None:
        """pymavlink talking first to vehicle k (it must send a HEARTBEAT before it hears anything)."""
        port = self.listen_port_of(k)
        return None if port is None else f"udpout:{LOOPBACK}:{port}"

    def mavsdk_out_url(self, k: int = 0) -> str | None:
        """MAVSDK talking first to vehicle k (MAVSDK heartbeats at once as a ground station)."""
        port = self.listen_port_of(k)
        return None if port is None else f"udpout://{LOOPBACK}:{port}"
