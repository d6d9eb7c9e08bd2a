"""The paper's four waypoints are declared twice, as the ground station may not import the flight
code: the flight code's (paper x, y, z up) and the ground station's demo mission (north, east, up)."""

from gcs_scripts.fly_mission import PAPER_WAYPOINTS_NEU_M
from slidequad_fc.trajectories import PAPER_WAYPOINTS_M, paper_to_ned


def test_the_ground_stations_mission_is_the_flight_codes_paper_waypoints():
    assert len(PAPER_WAYPOINTS_M) == 4
    # (north, east, up) from home is the NED point the flight code flies to, with up = -down
    assert [(n, e, -u) for n, e, u in PAPER_WAYPOINTS_NEU_M] == [paper_to_ned(w) for w in PAPER_WAYPOINTS_M]
