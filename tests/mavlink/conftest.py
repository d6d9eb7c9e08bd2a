"""Fixtures of the MAVLink room: lockstep vehicles in-process, reached over real UDP loopback,
and a bare `Link` with a client socket."""

from __future__ import annotations

import functools

import pytest

from firmware_sim import sitl as sitl_module
from firmware_sim.mavlink.link import Link, UdpEndpoint
from firmware_sim.mavlink.vehicle import MavlinkVehicle
from firmware_sim.runtime.clock import FakeClock
from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig
from tests.mavlink.link_client import Client
from tests.mavlink.live_flight import Flight
from tests.mavlink.lockstep_gcs import connected_gcs, free_udp_port


@pytest.fixture
def vehicle(monkeypatch, request):
    """A Gcs on a lockstep vehicle; `request.param`: (profile, parameter overrides)."""
    profile, params = getattr(request, "param", ("px4", {}))
    yield from connected_gcs(monkeypatch, profile, params)


@pytest.fixture
def lockstep_vehicle(monkeypatch):
    """(sitl, port, wall clock) of a px4-profile vehicle listening on a free port."""
    port = free_udp_port()
    wall = FakeClock()
    monkeypatch.setattr(sitl_module, "MavlinkVehicle", functools.partial(MavlinkVehicle,
                                                                         housekeeping_clock_us=wall.now_us))
    sitl = Sitl(SitlConfig(timing="lockstep", seed=1,
                           link=LinkConfig(default_links=False, listen=(("127.0.0.1", port),))))
    yield sitl, port, wall
    sitl.close()


@pytest.fixture
def udp():
    """(link, endpoint, client): a `Link` with one listening UDP endpoint and a GCS socket."""
    endpoint = UdpEndpoint("listen", ("127.0.0.1", 0), 1, 1)
    link = Link([endpoint])
    client = Client()
    yield link, endpoint, client
    link.close()
    client.sock.close()


@pytest.fixture
def flight(monkeypatch):
    """`flight(profile, **params)`: a Flight, closed after the test."""
    made = []

    def make(profile: str, **params) -> Flight:
        made.append(Flight(monkeypatch, profile, **params))
        return made[-1]
    yield make
    for one in made:
        one.close()
