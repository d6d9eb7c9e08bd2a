"""A lockstep vehicle and a pymavlink ground station on loopback that steps it, streams a message at
20 Hz while one is set and keeps what it hears: the harness of the live-control tests (targets,
sticks). The vehicle's housekeeping clock is the simulated one, so every time is simulated and
exact to the step."""

from __future__ import annotations

import functools
import math
import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim import sitl as sitl_module
from firmware_sim.mavlink.vehicle import MavlinkVehicle
from firmware_sim.sitl import DEFAULT_HOME, LinkConfig, Sitl, SitlConfig
from gcs_scripts.status_text import StatusTextJoiner
from slidequad_fc.modes import NavState


STEP_S = 0.01          # the ground station looks and sends between steps of the vehicle this long
SEND_PERIOD_US = 50_000  # a stream is sent at 20 Hz, MAVSDK's offboard rate
TAKEOFF_M = 5.0
T = mavlink


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class Flight:
    """A vehicle of `profile` listening on a free loopback port and a ground station (255/190)
    that steps it, streams `self.stream()` at 20 Hz while set and keeps what it hears."""

    def __init__(self, monkeypatch, profile: str, **params):
        self.profile = profile
        port = free_udp_port()
        clock = []
        monkeypatch.setattr(sitl_module, "MavlinkVehicle", functools.partial(
            MavlinkVehicle, housekeeping_clock_us=lambda: clock[0]()))
        self.sitl = Sitl(SitlConfig(timing="lockstep", seed=1, params=params, link=LinkConfig(
            profile=profile, default_links=False, listen=(("127.0.0.1", port),))))
        clock.append(self.sitl.now_us)
        self.commander = self.sitl.firmware.commander
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.vehicle = ("127.0.0.1", port)
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self._joiner = StatusTextJoiner()
        self.texts: list[tuple[int, str]] = []  # (simulated us, text)
        self.acks: list = []
        self.heard: list = []
        self.stream = None
        self.last_sent_us: int | None = None
        self._next_send_us = 0
        self.samples: list[tuple[int, object]] = []  # (simulated us, VehicleState) after every step
        self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 4))

    @property
    def now_us(self) -> int:
        return self.sitl.now_us()

    @property
    def state(self):
        return self.sitl.firmware.bus.latest("vehicle_state")

    def send(self, message) -> None:
        self.sock.sendto(message.pack(self.mav), self.vehicle)

    def _pump(self) -> None:
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                return
            for msg in self.mav.parse_buffer(data) or ():
                kind = msg.get_type()
                if kind == "STATUSTEXT":
                    if (text := self._joiner.feed(msg)) is not None:
                        self.texts.append((self.now_us, text))
                elif kind == "COMMAND_ACK":
                    self.acks.append(msg)
                elif kind != "BAD_DATA":
                    self.heard.append(msg)

    def run(self, seconds: float, until=None) -> bool:
        for _ in range(max(1, round(seconds / STEP_S))):
            if self.stream is not None and self.now_us >= self._next_send_us:
                self.send(self.stream())
                self.last_sent_us = self.now_us
                self._next_send_us = self.now_us + SEND_PERIOD_US
            self.sitl.run_for(STEP_S)
            self._pump()
            self.samples.append((self.now_us, self.state))
            if until is not None and until(self):
                return True
        return until is None

    def command(self, command_id: int, *params: float) -> int | None:
        """COMMAND_LONG to the autopilot; its ACK's result (None: no ACK within 0.2 s)."""
        before = len(self.acks)
        self.send(mavlink.MAVLink_command_long_message(1, 1, command_id, 0, *params, *[0.0] * (7 - len(params))))
        self.run(0.2, until=lambda f: any(a.command == command_id for a in f.acks[before:]))
        results = [a.result for a in self.acks[before:] if a.command == command_id]
        return results[0] if results else None

    def texts_since(self, since_us: int) -> list[str]:
        return [text for at_us, text in self.texts if at_us >= since_us]

    def take_off(self) -> tuple[float, float, float]:
        """Arm and take off (ArduCopter: NAV_TAKEOFF to 5 m in GUIDED; PX4: to MIS_TAKEOFF_ALT), until
        holding; the position at arming (the home) is returned."""
        self.run(3.0)  # the estimate converges (the vehicle's pre-arm checks)
        home = self.state.position_ned_m
        altitude_m = TAKEOFF_M if self.profile == "ardupilot" else DEFAULT_HOME.alt_m - home[2] + TAKEOFF_M  # PX4: AMSL
        assert self.command(T.MAV_CMD_COMPONENT_ARM_DISARM, 1) == T.MAV_RESULT_ACCEPTED
        assert self.command(T.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                            altitude_m) == T.MAV_RESULT_ACCEPTED
        assert self.run(30.0, until=lambda f: f.commander.nav_state is NavState.HOLD and not f.commander.landed
                        and abs(f.state.velocity_ned_mps[2]) < 0.05)
        assert self.state.position_ned_m[2] == pytest.approx(home[2] - TAKEOFF_M, abs=0.2)
        return home

    def worst_error_m(self, since_us: int, target) -> float:
        """The largest distance from `target` of the positions estimated since `since_us`."""
        return max(math.dist(state.position_ned_m, target) for at_us, state in self.samples if at_us >= since_us)

    def close(self) -> None:
        self.sitl.close()
        self.sock.close()
