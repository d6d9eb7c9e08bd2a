"""A vehicle with three forwarding links and a ground station on each: the bench of the forwarding
and battery tests."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from tests.mavlink.fake_gcs import UdpGcs
from firmware_sim.mavlink.link import Link, UdpEndpoint
from firmware_sim.mavlink.profiles import PROFILES
from firmware_sim.mavlink.vehicle import MavlinkVehicle
from firmware_sim.runtime.clock import FakeClock
from firmware_sim.sitl import Sitl, SitlConfig


TICK_US = 4_000
QGC_IDS, MAVSDK_IDS, CAMERA_IDS, BATTERY_IDS = (255, 190), (245, 190), (1, 100), (1, 180)
HEARTBEATS_ONLY = {kind: {mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0} for kind in ("gcs", "api", "payload")}


def heartbeat(kind=mavlink.MAV_TYPE_GCS):
    return mavlink.MAVLink_heartbeat_message(kind, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


class Bench:
    """System 1 with three forwarding links: gcs (GCS), api (MAVSDK), payload (camera and battery)."""

    def __init__(self, profile: str, forwarding=(True, True, True)):
        self.sitl = Sitl(SitlConfig(timing="lockstep"))
        self.wall = FakeClock(start_us=7_000_000_000)
        self.sim_us = 0
        self.gcs, self.mavsdk = UdpGcs(*QGC_IDS), UdpGcs(*MAVSDK_IDS)
        self.camera, self.battery = UdpGcs(*CAMERA_IDS), UdpGcs(*BATTERY_IDS)
        self.stations = (self.gcs, self.mavsdk, self.camera, self.battery)
        endpoints = [UdpEndpoint(name, ("127.0.0.1", 0), 1, 1, remote=station.address)
                     for name, station in (("gcs", self.gcs), ("api", self.mavsdk), ("payload", self.camera))]
        for endpoint, on in zip(endpoints, forwarding):
            endpoint.forwarding = on
        self.endpoints = endpoints
        link = Link(endpoints)
        self.vehicle = MavlinkVehicle(self.sitl.firmware, link, dict(zip(endpoints, ("gcs", "api", "payload"))),
                                      PROFILES[profile], 1, housekeeping_clock_us=self.wall.now_us)
        self._rx, self._tx = (task.run for task in self.vehicle.tasks())
        self.tick()  # the vehicle's first heartbeats: the stations learn its addresses
        for station in self.stations[:3]:
            station.collect()
        self.battery.vehicle_address = self.camera.vehicle_address  # on the payload link too
        for station in self.stations:  # each is heard on its link
            station.send(heartbeat())
            self.tick()
        self.take_all()

    def tick(self, count: int = 1) -> None:
        for _ in range(count):
            self.sim_us += TICK_US
            self.wall.advance_us(TICK_US)
            self._rx(self.sim_us)
            self._tx(self.sim_us)

    def send(self, station: UdpGcs, message) -> bytes:
        """Send `message` from `station`, let the vehicle handle it; the packet as it went out."""
        packet = message.pack(station._encoder)
        station.sock.sendto(packet, station.vehicle_address)
        self.tick()
        return packet

    def take_all(self) -> dict:
        """What each station got that is not one of the vehicle's heartbeats, by station."""
        return {station: [m for m in station.take()
                          if not (m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1 and m.get_srcSystem() == 1)]
                for station in self.stations}

    def close(self) -> None:
        self.vehicle.close()
        self.sitl.close()
        for station in self.stations:
            station.close()
