"""The GCS connection loss failsafe in a real lockstep flight, through the vehicle's MAVLink side.

A ground station on a loopback UDP socket heartbeats (MAV_TYPE_GCS, once a second) and then
stops. The vehicle's housekeeping clock, which judges the silence, is the simulated clock here (a
fake wall clock running at exactly 1x), so COM_DL_LOSS_T passes without any real waiting and the
moment of the loss is exact.
"""

from __future__ import annotations

import socket

from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink.link import Link, UdpEndpoint
from firmware_sim.mavlink.profiles import PROFILES
from firmware_sim.mavlink.vehicle import MavlinkVehicle
from firmware_sim.runtime.pacing import LOCKSTEP
from firmware_sim.runtime.scheduler import Task
from firmware_sim.sitl import Sitl, SitlConfig
from gcs_scripts.status_text import StatusTextJoiner
from slidequad_fc.modes import NavState
from slidequad_fc.events import StatusText


GCS_SYSID, GCS_COMPID = 255, 190
HEARTBEAT_INTERVAL_US = 1_000_000
STATION_RATE_HZ = 50
STEP_S = 0.2


class GroundStation:
    """A GCS socket: heartbeats while `beating`, keeps what the vehicle sends."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self._parser = mavlink.MAVLink(None)
        self._encoder = mavlink.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self.vehicle_address = None
        self.beating = True
        self.last_beat_us: int | None = None
        self._joiner = StatusTextJoiner()  # texts over 50 bytes come in chunks, as PX4 sends them
        self.texts: list[str] = []
        self.system_states: set[int] = set()

    def pump(self, now_us: int) -> None:
        while True:
            try:
                data, self.vehicle_address = self.sock.recvfrom(65535)
            except BlockingIOError:
                break
            for msg in self._parser.parse_buffer(data) or ():
                if msg.get_type() == "STATUSTEXT" and (text := self._joiner.feed(msg)) is not None:
                    self.texts.append(text)
                elif msg.get_type() == "HEARTBEAT":
                    self.system_states.add(msg.system_status)
        due = self.last_beat_us is None or now_us - self.last_beat_us >= HEARTBEAT_INTERVAL_US
        if self.beating and self.vehicle_address is not None and due:
            beat = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 4)
            self.sock.sendto(beat.pack(self._encoder), self.vehicle_address)
            self.last_beat_us = now_us


class LinkedFlight:
    """A lockstep vehicle whose only link is to the ground station; wall clock = simulated clock."""

    def __init__(self, **params):
        self.station = GroundStation()
        self.sitl = Sitl(SitlConfig(timing=LOCKSTEP, seed=3, params=params))
        link = Link([UdpEndpoint("gcs", ("127.0.0.1", 0), 1, 1, remote=self.station.address)])
        self.vehicle = MavlinkVehicle(self.sitl.firmware, link, dict.fromkeys(link.endpoints, "gcs"), PROFILES["px4"],
                                      1, housekeeping_clock_us=self.sitl.now_us)
        for task in self.vehicle.tasks():
            self.sitl.add_task(task)
        self.sitl.add_task(Task("ground_station", self.station.pump, STATION_RATE_HZ, 1000, 30))
        self.commander = self.sitl.firmware.commander
        self.text_times_us: dict[str, int] = {}  # when the flight code first said each text
        self.sitl.firmware.event_listeners.append(self._note)

    def _note(self, event) -> None:
        if isinstance(event, StatusText):
            self.text_times_us.setdefault(event.text, self.sitl.now_us())

    def take_off(self) -> None:
        self.sitl.run_for(3.0)
        now_us = self.sitl.now_us()
        assert self.commander.takeoff(now_us).accepted and self.sitl.firmware.arm(now_us).accepted
        assert self.run_until(lambda: self.commander.nav_state is NavState.HOLD, 15.0)

    def run_until(self, done, limit_s: float) -> bool:
        for _ in range(round(limit_s / STEP_S)):
            self.sitl.run_for(STEP_S)
            if done():
                return True
        return False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.vehicle.close()
        self.sitl.close()
        self.station.sock.close()


def test_a_silent_ground_station_makes_the_vehicle_return_and_land_and_its_return_changes_nothing():
    # GIVEN NAV_DLL_ACT 2 (Return) and COM_DL_LOSS_T 5 s, a GCS heartbeating, the vehicle holding at 2.5 m
    with LinkedFlight(NAV_DLL_ACT=2, COM_DL_LOSS_T=5, RTL_RETURN_ALT=3.0) as flight:
        flight.take_off()
        # WHEN the ground station falls silent
        flight.station.beating = False
        last_beat_us = flight.station.last_beat_us
        assert flight.run_until(lambda: flight.commander.nav_state is NavState.RTL, 15.0)
        # THEN the link is lost COM_DL_LOSS_T after the last heartbeat (said within a receive tick of
        # 4 ms plus a commander cycle of 40 ms), and PX4's hold of COM_FAIL_ACT_T comes before the return
        lost_us = flight.text_times_us["Connection to ground station lost"]
        assert 5_000_000 < lost_us - last_beat_us <= 5_044_000
        assert 5_000_000 <= flight.text_times_us["GCS connection loss: switching to Return"] - lost_us < 5_100_000
        # WHEN the ground station is back during the return
        flight.station.beating = True
        assert flight.run_until(lambda: not flight.commander.armed, 40.0)
        # THEN the ground station was told all of it, in PX4's words and order
        expected = ["Connection to ground station lost", "GCS connection loss: switching to Return in 5 seconds",
                    "Failsafe activated: entering Hold for 5 seconds", "GCS connection loss: switching to Return",
                    "Failsafe activated", "GCS connection regained", "RTL: landing", "Landing detected",
                    "Disarmed by landing"]
        assert [text for text in flight.station.texts if text in expected] == expected
        # AND the regained link did not end the return (PX4: the action stays until a mode change):
        # the vehicle landed at home and disarmed, its HEARTBEAT CRITICAL on the way
        assert flight.commander.landed and mavlink.MAV_STATE_CRITICAL in flight.station.system_states


def test_with_the_failsafe_disabled_a_lost_link_is_only_reported():
    # GIVEN PX4's default NAV_DLL_ACT 0
    with LinkedFlight(COM_DL_LOSS_T=5) as flight:
        flight.take_off()
        # WHEN the ground station falls silent for longer than COM_DL_LOSS_T
        flight.station.beating = False
        flight.sitl.run_for(10.0)
        # THEN the loss is said, and the vehicle keeps holding, armed, with no failsafe
        assert "Connection to ground station lost" in flight.text_times_us
        assert flight.commander.nav_state is NavState.HOLD and flight.commander.armed
        assert not flight.commander.failsafe_active
        assert not any(text.startswith("Failsafe") or "switching" in text for text in flight.text_times_us)


def test_before_any_ground_station_was_heard_nothing_is_lost():
    # GIVEN the failsafe set to Return, and a station that never heartbeats (it only listens)
    with LinkedFlight(NAV_DLL_ACT=2, COM_DL_LOSS_T=5) as flight:
        flight.station.beating = False
        flight.take_off()
        # WHEN the vehicle flies for longer than COM_DL_LOSS_T
        flight.sitl.run_for(10.0)
        # THEN no link is lost and it keeps holding
        assert "Connection to ground station lost" not in flight.text_times_us
        assert flight.commander.nav_state is NavState.HOLD and not flight.commander.failsafe_active
        assert flight.station.texts  # the station did hear the vehicle all along
