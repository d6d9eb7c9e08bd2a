"""The vehicle's MAVLink side when simulated time runs slower or faster than the wall clock.

Ground stations time out and retry on their own wall clock, so the vehicle's heartbeat and its
protocol timers must hold on wall time whatever the speed of simulated time, while what messages
say stays simulated. The vehicle's tasks are run here at 250 Hz of simulated time on an unstepped
firmware, with a fake housekeeping clock advanced `speed` times slower (or faster) per tick, and
test-side UDP sockets on loopback as the ground stations of its two PX4 links.
"""

from __future__ import annotations

import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.mavlink import outbound
from firmware_sim.mavlink.vehicle import MavlinkVehicle
from firmware_sim.runtime.clock import FakeClock
from firmware_sim.mavlink.link import Link, UdpEndpoint
from firmware_sim.mavlink.mission import RETRY_INTERVAL_US, TRANSFER_TIMEOUT_US
from firmware_sim.mavlink.params import PARAM_BURST, PARAM_INTERVAL_US
from firmware_sim.mavlink.profiles import PROFILES
from firmware_sim.sitl import Sitl, SitlConfig


TICK_US = 4_000  # the MAVLink tasks' period in simulated time
GCS_SYSID, GCS_COMPID = 255, 190
LAT_E7, LON_E7 = 473_977_420, 85_455_940
HEARTBEATS_ONLY = {"gcs": {mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0}, "api": {mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0}}


class Station:
    """A ground station's UDP socket: what arrived, stamped with both clocks when the test read it."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self._parser = mavlink.MAVLink(None)
        self._encoder = mavlink.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self.received: list[tuple[int, int, object]] = []  # (simulated us, wall us, message)
        self.vehicle_address = None

    def collect(self, sim_us: int, wall_us: int) -> None:
        while True:
            try:
                data, self.vehicle_address = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            for msg in self._parser.parse_buffer(data) or ():
                self.received.append((sim_us, wall_us, msg))

    def send(self, message) -> None:
        self.sock.sendto(message.pack(self._encoder), self.vehicle_address)

    def of_type(self, kind: str) -> list[tuple[int, int, object]]:
        return [entry for entry in self.received if entry[2].get_type() == kind]


class Bench:
    """The vehicle with two send-first links (GCS and API kinds) whose simulated time runs `speed`
    times as fast as its fake wall clock."""

    def __init__(self, speed: float):
        self.sitl = Sitl(SitlConfig(timing="lockstep"))
        self.wall = FakeClock(start_us=7_000_000_000)  # a monotonic clock is not zero at boot
        self.wall_per_tick_us = round(TICK_US / speed)
        self.sim_us = 0
        self.gcs, self.api = Station(), Station()
        link = Link([UdpEndpoint("gcs", ("127.0.0.1", 0), 1, 1, remote=self.gcs.address),
                     UdpEndpoint("api", ("127.0.0.1", 0), 1, 1, remote=self.api.address)])
        kinds = dict(zip(link.endpoints, ("gcs", "api")))
        self.vehicle = MavlinkVehicle(self.sitl.firmware, link, kinds, PROFILES["px4"], 1,
                                      housekeeping_clock_us=self.wall.now_us)
        self._rx, self._tx = (task.run for task in self.vehicle.tasks())
        self.run_wall(TICK_US)  # one tick: both stations learn the vehicle's address

    def tick(self) -> None:
        self.sim_us += TICK_US
        self.wall.advance_us(self.wall_per_tick_us)
        self._rx(self.sim_us)
        self._tx(self.sim_us)
        for station in (self.gcs, self.api):
            station.collect(self.sim_us, self.wall.now_us())

    def run_wall(self, duration_us: int) -> None:
        end_us = self.wall.now_us() + duration_us
        while self.wall.now_us() < end_us:
            self.tick()

    def close(self) -> None:
        self.vehicle.close()
        self.sitl.close()
        for station in (self.gcs, self.api):
            station.sock.close()


@pytest.fixture
def make_bench(monkeypatch):
    benches = []

    def make(speed: float, heartbeats_only: bool = False) -> Bench:
        if heartbeats_only:  # protocol tests: no telemetry to read past
            monkeypatch.setattr(outbound, "DEFAULT_RATES_HZ", HEARTBEATS_ONLY)
        benches.append(Bench(speed))
        return benches[-1]
    yield make
    for bench in benches:
        bench.close()


def gaps(stamps: list[int]) -> list[int]:
    return [b - a for a, b in zip(stamps, stamps[1:])]


# --- heartbeats ------------------------------------------------------------------------------------

def test_with_simulated_time_ten_times_slower_heartbeats_still_leave_every_wall_second(make_bench):
    bench = make_bench(speed=0.1)
    bench.run_wall(10_000_000)  # one simulated second
    for station in (bench.gcs, bench.api):
        walls = [wall for _, wall, _ in station.of_type("HEARTBEAT")]
        assert len(walls) >= 10 and max(gaps(walls)) <= 1_000_000, gaps(walls)
    # AND the rest of the telemetry stays on simulated time: SYS_STATUS at 5 Hz of it on the API link
    assert 5 <= len(bench.api.of_type("SYS_STATUS")) <= 6


def test_with_simulated_time_twenty_times_faster_heartbeats_keep_their_simulated_interval(make_bench):
    bench = make_bench(speed=20.0)
    bench.run_wall(500_000)  # ten simulated seconds
    for station in (bench.gcs, bench.api):
        beats = station.of_type("HEARTBEAT")
        assert gaps([sim for sim, _, _ in beats]) == [1_000_000] * (len(beats) - 1)
        assert len(beats) >= 10
        assert max(gaps([wall for _, wall, _ in beats])) <= 1_000_000


def test_a_heartbeat_interval_asked_for_holds_on_the_wall_clock_too(make_bench):
    bench = make_bench(speed=0.1, heartbeats_only=True)
    bench.gcs.send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                        mavlink.MAVLINK_MSG_ID_HEARTBEAT, 250_000, 0, 0, 0, 0, 0))
    bench.run_wall(2_000_000)
    walls = [wall for _, wall, _ in bench.gcs.of_type("HEARTBEAT")][1:]  # after the one the change sent at once
    assert len(walls) >= 8 and max(gaps(walls)) <= 250_000 + bench.wall_per_tick_us
    # the other link keeps its default
    assert max(gaps([wall for _, wall, _ in bench.api.of_type("HEARTBEAT")])) <= 1_000_000


# --- mission upload --------------------------------------------------------------------------------

def plan(n: int) -> list:
    return [mavlink.MAVLink_mission_item_int_message(1, 1, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                     mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                                     LAT_E7 + 100 * seq, LON_E7, 10.0, mavlink.MAV_MISSION_TYPE_MISSION)
            for seq in range(n)]


def requests_and_acks(station: Station) -> list[tuple[int, int, object]]:
    return [entry for entry in station.received if entry[2].get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK")]


@pytest.mark.parametrize("speed", [0.1, 20.0, 50.0])
def test_a_gcs_answering_within_a_wall_second_is_never_timed_out_and_is_re_requested_on_wall_time(make_bench,
                                                                                                 speed):
    # GIVEN a GCS that answers each request 0.9 s of its time after the vehicle first asked
    bench = make_bench(speed, heartbeats_only=True)
    items = plan(3)
    bench.gcs.send(mavlink.MAVLink_mission_count_message(1, 1, len(items), mavlink.MAV_MISSION_TYPE_MISSION))
    answered, first_asked_us = set(), {}
    while not bench.gcs.of_type("MISSION_ACK"):
        bench.tick()
        for _, wall, msg in bench.gcs.of_type("MISSION_REQUEST_INT"):
            first_asked_us.setdefault(msg.seq, wall)
        for seq, asked_us in first_asked_us.items():
            if seq not in answered and bench.wall.now_us() - asked_us >= 900_000:
                bench.gcs.send(items[seq])
                answered.add(seq)
    # THEN the plan is accepted, however fast or slow simulated time ran
    (ack,) = [msg for _, _, msg in bench.gcs.of_type("MISSION_ACK")]
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert len(bench.sitl.firmware.missions.mission().items) == 3
    # AND each item was asked for again every 250 ms of wall time while the GCS took its time
    for seq in range(3):
        walls = [wall for _, wall, msg in bench.gcs.of_type("MISSION_REQUEST_INT") if msg.seq == seq]
        assert len(walls) == 4, walls  # at 0, 0.25, 0.5 and 0.75 s
        assert all(RETRY_INTERVAL_US <= gap < RETRY_INTERVAL_US + bench.wall_per_tick_us for gap in gaps(walls))


@pytest.mark.parametrize("speed", [0.1, 20.0])
def test_an_upload_without_progress_is_cancelled_after_five_wall_seconds(make_bench, speed):
    bench = make_bench(speed, heartbeats_only=True)
    bench.gcs.send(mavlink.MAVLink_mission_count_message(1, 1, 2, mavlink.MAV_MISSION_TYPE_MISSION))
    start_us = bench.wall.now_us()
    bench.run_wall(TRANSFER_TIMEOUT_US - bench.wall_per_tick_us)
    assert not bench.gcs.of_type("MISSION_ACK")
    bench.run_wall(2 * bench.wall_per_tick_us)
    (cancel,) = bench.gcs.of_type("MISSION_ACK")
    assert cancel[2].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert TRANSFER_TIMEOUT_US <= cancel[1] - start_us <= TRANSFER_TIMEOUT_US + bench.wall_per_tick_us
    # AND re-requested every 250 ms of wall time until then (the first tick after: 20 in 5 s at 20x)
    walls = [wall for _, wall, _ in bench.gcs.of_type("MISSION_REQUEST_INT")]
    assert all(RETRY_INTERVAL_US <= gap < RETRY_INTERVAL_US + bench.wall_per_tick_us for gap in gaps(walls))
    assert walls[-1] - walls[0] > TRANSFER_TIMEOUT_US - RETRY_INTERVAL_US - bench.wall_per_tick_us


# --- parameters ------------------------------------------------------------------------------------

@pytest.mark.parametrize("speed", [0.1, 20.0])
def test_the_parameter_list_is_paced_on_wall_time(make_bench, speed):
    bench = make_bench(speed, heartbeats_only=True)
    count = len(bench.sitl.firmware.store)
    bench.gcs.send(mavlink.MAVLink_param_request_list_message(1, 1))
    bench.run_wall(100_000)
    sent_by_then = len(bench.gcs.of_type("PARAM_VALUE"))
    assert sent_by_then <= PARAM_BURST + 100_000 // PARAM_INTERVAL_US < count
    bench.run_wall(count * max(PARAM_INTERVAL_US, bench.wall_per_tick_us // PARAM_BURST))  # a burst per tick
    assert sorted(msg.param_index for _, _, msg in bench.gcs.of_type("PARAM_VALUE")) == list(range(count))


# --- what stays on simulated time ------------------------------------------------------------------

def test_timesync_and_system_time_say_simulated_time(make_bench):
    bench = make_bench(speed=20.0)
    bench.run_wall(100_000)  # two simulated seconds
    sim_us, _, msg = bench.gcs.of_type("SYSTEM_TIME")[-1]
    assert msg.time_boot_ms == sim_us // 1000
    bench.gcs.send(mavlink.MAVLink_timesync_message(0, 12345))
    bench.tick()
    sim_us, _, reply = bench.gcs.of_type("TIMESYNC")[-1]
    assert (reply.tc1, reply.ts1) == (sim_us * 1000, 12345)
