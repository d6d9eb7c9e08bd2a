"""A multi-vehicle planner's test: one ground-station port hears every vehicle of the swarm, each
its own system id, each at its own home (3 m apart eastwards), each reachable on its own too."""

import math

import pytest
from pymavlink import mavutil


@pytest.mark.slidequad(count=2)
def test_one_connection_hears_every_vehicle_at_its_own_home(slidequad_swarm):
    assert slidequad_swarm.system_ids == [1, 2]
    master = mavutil.mavlink_connection(slidequad_swarm.pymavlink_url, source_system=255)
    homes = {}
    try:
        for _ in range(600):
            msg = master.recv_match(type="HOME_POSITION", blocking=True, timeout=0.1)
            if msg is not None:
                homes[msg.get_srcSystem()] = msg
            if len(homes) == 2:
                break
    finally:
        master.close()
    assert sorted(homes) == [1, 2]
    east_m = (homes[2].longitude - homes[1].longitude) / 1e7 * 111_320 * math.cos(math.radians(homes[1].latitude / 1e7))
    assert abs(east_m - 3.0) < 1.5  # home is where GPS puts it: 0.3 m of noise per axis, per vehicle
    # and each vehicle keeps its own logs
    assert len({m.logs.run_dir for m in slidequad_swarm.members}) == 2


@pytest.mark.slidequad(count=2)
def test_a_client_that_talks_first_reaches_one_vehicle_of_the_swarm(slidequad_swarm):
    second = slidequad_swarm.members[1]
    master = mavutil.mavlink_connection(second.pymavlink_out_url, source_system=255)
    try:
        beat = None
        for _ in range(100):  # udpout: the vehicle answers once it has heard us
            master.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            beat = master.recv_match(type="HEARTBEAT", blocking=True, timeout=0.3)
            if beat is not None and beat.get_srcComponent() == 1:
                break
        assert beat is not None and beat.get_srcSystem() == second.system_id
    finally:
        master.close()
