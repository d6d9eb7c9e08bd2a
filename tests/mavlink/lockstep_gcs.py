"""A pymavlink ground station on a lockstep vehicle in-process, over real UDP loopback.

The vehicle's housekeeping (wall) clock is a fake moved on with simulated time, so every exchange is
deterministic; the readers pick the replies a test looks at."""

from __future__ import annotations

import functools
import math
import socket

import pytest
from pymavlink import mavutil

from firmware_sim import sitl as sitl_module
from firmware_sim.runtime.clock import FakeClock
from firmware_sim.mavlink.vehicle import MavlinkVehicle
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig


mavlink = mavutil.mavlink
QGC_SYSID, QGC_COMPID = 255, 190


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class Gcs:
    """A pymavlink client driving a lockstep `Sitl`: `exchange` sends, runs sim time, collects replies.
    `wall` is the vehicle's housekeeping clock, moved on as much as simulated time."""

    def __init__(self, sitl: Sitl, port: int, wall: FakeClock):
        self.sitl, self.port, self.wall = sitl, port, wall
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=QGC_SYSID,
                                               source_component=QGC_COMPID)
        self.conn.target_system, self.conn.target_component = 1, 1

    def run(self, seconds: float) -> list:
        """Advance the vehicle and return everything it sent meanwhile."""
        received = []
        steps = max(1, int(round(seconds / 0.02)))
        for _ in range(steps):
            self.sitl.run_for(0.02)
            self.wall.advance_us(20_000)
            while (msg := self.conn.recv_match(blocking=False)) is not None:
                if msg.get_type() != "BAD_DATA":
                    received.append(msg)
        return received

    def command(self, command_id: int, *params: float, seconds: float = 0.1) -> list:
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(1, 1, command_id, 0, *p)
        return self.run(seconds)

    def close(self) -> None:
        self.conn.close()


def connected_gcs(monkeypatch, profile: str = "px4", params=None):
    """A Gcs on a lockstep vehicle (seed 1, one listening link, housekeeping on a fake wall clock)
    that has already heard the GCS's heartbeat; a generator: the vehicle is closed after its yield."""
    port = free_udp_port()
    wall = FakeClock()
    monkeypatch.setattr(sitl_module, "MavlinkVehicle",
                        functools.partial(MavlinkVehicle, housekeeping_clock_us=wall.now_us))
    sitl = Sitl(SitlConfig(timing="lockstep", seed=1, params=params or {},
                           link=LinkConfig(profile=profile, default_links=False, listen=(("127.0.0.1", port),))))
    client = Gcs(sitl, port, wall)
    client.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    client.run(0.1)
    yield client
    client.close()
    sitl.close()


def of_type(messages, kind):
    return [m for m in messages if m.get_type() == kind]


def acks(messages, command_id):
    return [m for m in of_type(messages, "COMMAND_ACK") if m.command == command_id]


# the command tests' vehicle (the `vehicle` fixture of conftest.py, parametrized by `px4` or `ardupilot`)
HOME_AMSL_M = 488.0
ALIGN_S = 8.0  # the EKF has aligned and home is known (SYS_STATUS pre-arm bit) well within this
NAN = math.nan


def ardupilot(**params):
    return pytest.mark.parametrize("vehicle", [("ardupilot", params)], indirect=True)


def px4(**params):
    return pytest.mark.parametrize("vehicle", [("px4", params)], indirect=True)


def result(replies, command_id) -> int:
    (ack,) = acks(replies, command_id)
    return ack.result


def texts(replies) -> list[str]:
    return [m.text for m in of_type(replies, "STATUSTEXT")]


def shown_mode(replies) -> int:
    return of_type(replies, "HEARTBEAT")[-1].custom_mode
