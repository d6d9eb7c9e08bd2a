"""The link served in the pacer's idle time (`MavlinkVehicle.serve_idle`): a request is answered as it
arrives, with no tick of simulated time run for it, and idle time with nothing arriving changes nothing.

The vehicle is the lockstep one of lockstep_gcs.py; its housekeeping (wall) clock moves on 1 ms
each time it is read, so a call that must spend 20 ms of idle wall time ends after a bounded number
of looks at the clock."""

from __future__ import annotations

import pytest

from tests.mavlink.lockstep_gcs import connected_gcs, mavlink, of_type


IDLE_S = 0.02  # one quantum of the pacer (WallPacer.QUANTUM_NS)


@pytest.fixture
def gcs(monkeypatch):
    yield from connected_gcs(monkeypatch)


@pytest.fixture
def idle(gcs, monkeypatch):
    """`idle()` spends one pacer sleep at the vehicle's current simulated time; returns what it sent."""
    vehicle = gcs.sitl.mavlink

    def stepping_clock_us() -> int:
        gcs.wall.advance_us(1000)
        return gcs.wall.now_us()

    monkeypatch.setattr(vehicle, "_clock_us", stepping_clock_us)

    def spend() -> list:
        vehicle.serve_idle(gcs.sitl.hal.plant.time_us, IDLE_S)
        received = []
        while (msg := gcs.conn.recv_match(blocking=False)) is not None:
            if msg.get_type() != "BAD_DATA":
                received.append(msg)
        return received

    return spend


def waypoint(seq: int):
    return mavlink.MAVLink_mission_item_int_message(
        1, 1, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1,
        0.0, 0.5, 0.0, float("nan"), 473977420 + 100 * seq, 85455940 + 200 * seq, 5.0, mavlink.MAV_MISSION_TYPE_MISSION)


def test_an_upload_is_answered_request_by_request_within_idle_time_and_simulated_time_stands_still(gcs, idle):
    idle()  # what the connection's first exchange left
    sim_us = gcs.sitl.hal.plant.time_us
    # WHEN a GCS uploads three items, each message sent while the vehicle idles between two releases
    gcs.conn.mav.mission_count_send(1, 1, 3, mavlink.MAV_MISSION_TYPE_MISSION)
    for seq in range(3):
        requests = of_type(idle(), "MISSION_REQUEST_INT")
        # THEN each request came back within that idle time, in order
        assert [r.seq for r in requests] == [seq]
        gcs.conn.mav.send(waypoint(seq))
    acks = of_type(idle(), "MISSION_ACK")
    assert [a.type for a in acks] == [mavlink.MAV_MISSION_ACCEPTED]
    # AND the mission is stored while not one release of the flight code ran
    assert gcs.sitl.hal.plant.time_us == sim_us
    assert [item.y for item in gcs.sitl.firmware.missions.mission().items] == [85455940, 85456140, 85456340]


def test_a_command_is_acknowledged_in_idle_time(gcs, idle):
    idle()
    gcs.conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                   mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    sent = idle()
    assert [a.result for a in of_type(sent, "COMMAND_ACK")] == [mavlink.MAV_RESULT_ACCEPTED]
    assert len(of_type(sent, "AUTOPILOT_VERSION")) == 1


def test_idle_time_with_nothing_arriving_sends_nothing_and_changes_nothing(gcs, idle):
    idle()
    before = (gcs.sitl.firmware.store.values(), gcs.sitl.firmware.missions.mission(), gcs.sitl.hal.plant.time_us)
    wall_before_us = gcs.wall.now_us()
    assert idle() == []
    assert (gcs.sitl.firmware.store.values(), gcs.sitl.firmware.missions.mission(),
            gcs.sitl.hal.plant.time_us) == before
    # and it spent the whole idle time it was given, not less (simulated time would run ahead)
    assert gcs.wall.now_us() - wall_before_us >= IDLE_S * 1e6


def test_a_paced_vehicle_hands_its_pacers_sleeps_to_its_link():
    from firmware_sim.sitl import LinkConfig, Sitl, SitlConfig
    from tests.mavlink.lockstep_gcs import free_udp_port

    def link() -> LinkConfig:
        return LinkConfig(default_links=False, listen=(("127.0.0.1", free_udp_port()),))
    paced, lockstep = Sitl(SitlConfig(timing="paced", link=link())), Sitl(SitlConfig(timing="lockstep", link=link()))
    try:
        assert paced.runner.pacer.idle_work == paced.mavlink.serve_idle
        assert lockstep.runner.pacer is None  # flat out: no sleeps to spend
    finally:
        paced.close()
        lockstep.close()
