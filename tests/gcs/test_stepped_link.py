"""The ground station's side of stepping, on its own: a connection whose waits step a vehicle, the
clock every wait counts on, and the vehicle's time as its messages tell it."""

from __future__ import annotations

import socket
import time
from types import SimpleNamespace

import pytest

from gcs_scripts import mission_client as mc
from gcs_scripts import step_client
from gcs_scripts.step_client import StepClient, StepError
from gcs_scripts.gcs_clock import VehicleTime, now_s
from gcs_scripts.stepped_link import QUANTUM_S, SteppedConnection

mavlink = mc.mavlink


class FakeVehicle:
    """Records the steps and pauses asked; `arrivals` maps a time to the messages sent by then."""

    def __init__(self, master):
        self.time_us = 0
        self.calls: list[tuple[str, int]] = []
        self.master = master
        self.arrivals: dict[int, list] = {}

    def pause(self) -> int:
        self.calls.append(("pause", self.time_us))
        return self.time_us

    def run_for(self, seconds: float) -> int:
        self.calls.append(("run_for", round(seconds * 1e6)))
        self.time_us += round(seconds * 1e6)
        for at_us in sorted(t for t in self.arrivals if t <= self.time_us):
            self.master.inbox.extend(self.arrivals.pop(at_us))
        return self.time_us


class FakeMaster:
    """pymavlink's connection as far as SteppedConnection uses it."""

    def __init__(self):
        self.mav = SimpleNamespace(total_packets_sent=0)
        self.inbox: list = []
        self.target_system = 0

    def recv_match(self, condition=None, type=None, blocking=False, timeout=None):
        assert not blocking  # the stepped connection never lets it wait on the wall clock
        while self.inbox:
            msg = self.inbox.pop(0)
            if type is None or msg.get_type() in type:
                return msg
        return None


def _connection():
    master = FakeMaster()
    vehicle = FakeVehicle(master)
    return SteppedConnection(master, vehicle), master, vehicle


def test_a_blocking_receive_steps_quanta_of_simulated_time_until_its_timeout():
    conn, _, vehicle = _connection()
    # WHEN nothing arrives within a 0.05 s wait
    assert conn.recv_match(type=["HEARTBEAT"], blocking=True, timeout=0.05) is None
    # THEN the vehicle ran exactly the wait, in quanta of QUANTUM_S, the last one what was left
    quantum_us = round(QUANTUM_S * 1e6)
    assert vehicle.calls == [("run_for", quantum_us), ("run_for", quantum_us), ("run_for", 50_000 - 2 * quantum_us)]
    assert vehicle.time_us == 50_000 and now_s(conn) == 0.05
    # AND a non-blocking receive never steps
    assert conn.recv_match(blocking=False) is None and len(vehicle.calls) == 3


def test_what_was_sent_is_answered_at_the_held_time_before_the_vehicle_runs_on():
    conn, master, vehicle = _connection()
    heartbeat = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0, 3)
    vehicle.arrivals[40_000] = [heartbeat]
    master.mav.total_packets_sent += 1  # the script sent a request
    # WHEN it waits for the answer
    assert conn.recv_match(type=["HEARTBEAT"], blocking=True, timeout=1.0) is heartbeat
    # THEN the vehicle first answered at the time it held, then ran until the answer was there
    assert vehicle.calls == [("pause", 0), ("run_for", 20_000), ("run_for", 20_000)]


def test_the_connection_is_its_pymavlink_connection_in_every_other_respect():
    conn, master, _ = _connection()
    conn.target_system = 3
    assert master.target_system == 3 == conn.target_system
    assert conn.mav is master.mav


def test_waits_count_wall_time_on_an_ordinary_connection():
    before = time.monotonic()
    assert before <= now_s(object()) <= time.monotonic()


def test_vehicle_time_is_the_latest_time_boot_ms_of_the_autopilot():
    clock = VehicleTime(system_id=1)
    assert clock.boot_s is None

    def sent(msg, system=1, component=1):
        msg.pack(mavlink.MAVLink(None, srcSystem=system, srcComponent=component))
        clock.handle(msg)
    sent(mavlink.MAVLink_system_time_message(1_700_000_000_000_000, 1_500))
    assert clock.boot_s == 1.5
    sent(mavlink.MAVLink_attitude_message(2_250, 0, 0, 0, 0, 0, 0))
    assert clock.boot_ms == 2_250
    sent(mavlink.MAVLink_system_time_message(0, 9_000), system=2)             # another vehicle
    sent(mavlink.MAVLink_system_time_message(0, 9_000), component=154)        # a gimbal's own clock
    sent(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))                # no time in it
    assert clock.boot_ms == 2_250
    sent(mavlink.MAVLink_system_time_message(0, 40))                          # rebooted
    assert clock.boot_ms == 40


def test_wait_heartbeat_steps_too():
    conn, _, vehicle = _connection()
    heartbeat = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0, 3)
    vehicle.arrivals[30_000] = [heartbeat]
    assert conn.wait_heartbeat(timeout=1.0) is heartbeat and vehicle.time_us == 40_000



class BootingVehicle:
    """Stands in for step_client's `socket` and `time`: refuses `refusals` connections, one per
    CONNECT_RETRY_S of a clock only its sleeps move, then accepts."""

    def __init__(self, refusals: int):
        self.refusals, self.attempts, self.now_s = refusals, 0, 0.0
        self.socket = SimpleNamespace(create_connection=self.create_connection, IPPROTO_TCP=socket.IPPROTO_TCP,
                                      TCP_NODELAY=socket.TCP_NODELAY)
        self.time = SimpleNamespace(monotonic=lambda: self.now_s, sleep=self.sleep)
        self.listener = socket.create_server(("127.0.0.1", 0))

    def create_connection(self, address, timeout):
        self.attempts += 1
        if self.attempts <= self.refusals:
            raise ConnectionRefusedError(111, "Connection refused")
        return socket.create_connection(self.listener.getsockname(), timeout=timeout)

    def sleep(self, seconds: float) -> None:
        self.now_s += seconds


def test_the_step_client_waits_for_a_booting_vehicle_then_says_none_is_there(monkeypatch):
    # GIVEN a vehicle that accepts on the fourth attempt
    booting = BootingVehicle(refusals=3)
    monkeypatch.setattr(step_client, "socket", booting.socket)
    monkeypatch.setattr(step_client, "time", booting.time)
    # WHEN the client may wait 1 s THEN it connects, having tried every CONNECT_RETRY_S
    StepClient(("127.0.0.1", 5555), connect_timeout_s=1.0).close()
    assert booting.attempts == 4 and booting.now_s == pytest.approx(3 * step_client.CONNECT_RETRY_S)
    booting.listener.close()
    # AND with less patience than the boot takes, it says where it found no vehicle
    booting = BootingVehicle(refusals=100)
    monkeypatch.setattr(step_client, "socket", booting.socket)
    monkeypatch.setattr(step_client, "time", booting.time)
    with pytest.raises(StepError, match="no stepped vehicle at 127.0.0.1:5555: Connection refused"):
        StepClient(("127.0.0.1", 5555), connect_timeout_s=0.25)
    assert booting.attempts == 4  # at 0, 0.1, 0.2 and 0.3 s: the last one past the deadline
    booting.listener.close()
