"""Flying without horizontal aiding, as PX4 does after a GPS loss: the dead-reckoned horizontal
velocity is flown on for EKF2_NOAID_TOUT's 5 s, then the vehicle is levelled, the setpoint's lead
and the land detector judge the vertical alone (PX4: horizontal movement "not known")."""

import math

import pytest

from slidequad_fc.horizontal_aiding import DEAD_RECKONING_US, HorizontalAiding, level_horizontally
from slidequad_fc.land_detector import GroundContact, LandDetector
from slidequad_fc.messages import TrajectorySetpoint, VehicleState
from slidequad_fc.navigation import MotionLimits, PathFollower, SpeedLimits
from tests.fc.toy_flight import G, MASS_KG, params

HOVER_N = MASS_KG * G
LOW_N = 0.55 * HOVER_N  # below min + 0.3 (hover - min) = 0.572 hover
DRIFT = (1.6, -1.2, 0.0)  # a dead-reckoned velocity on the ground: 2 m/s, above LNDMC_XY_VEL_MAX


def state(position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0)) -> VehicleState:
    return VehicleState(0, position, velocity, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0.0)


def test_the_horizontal_velocity_counts_while_aided_and_for_the_dead_reckoning_time_after():
    aiding = HorizontalAiding()
    assert not aiding.update(0, False)  # never aided: nothing to fly on
    assert aiding.update(1_000_000, True)
    assert aiding.update(1_000_000 + DEAD_RECKONING_US, False)
    assert not aiding.update(1_000_001 + DEAD_RECKONING_US, False)
    assert aiding.update(9_000_000, True)  # aided again: at once


def test_a_levelled_setpoint_asks_for_no_horizontal_correction_and_keeps_its_vertical_part():
    setpoint = TrajectorySetpoint(5, (3.0, 4.0, -2.0), (1.0, 2.0, 0.7), (0.5, -0.5, 0.1), 1.2)
    levelled = level_horizontally(setpoint, state((10.0, 20.0, -1.0), (-0.3, 0.4, 0.6)))
    assert levelled == TrajectorySetpoint(5, (10.0, 20.0, -2.0), (-0.3, 0.4, 0.7), (0.0, 0.0, 0.1), 1.2)


def _lands(detector: LandDetector, aided: bool) -> bool:
    detector.update(0, state(), True, HOVER_N, HOVER_N)  # flying
    return any(detector.update(t_us, state(velocity=DRIFT), True, LOW_N, HOVER_N, aided)
               for t_us in range(10_000, 3_000_000, 10_000))


def test_a_drifting_unaided_horizontal_velocity_does_not_keep_the_vehicle_from_landing():
    # an aided 2 m/s is movement; an unaided one is not known, and low thrust, no vertical motion land it
    assert not _lands(LandDetector(params()), aided=True)
    assert _lands(LandDetector(params()), aided=False)


def test_ground_contact_ignores_an_unaided_horizontal_velocity():
    contact = GroundContact(params())
    assert not any(contact.update(t_us, state(velocity=DRIFT), True) for t_us in range(0, 2_000_000, 10_000))
    assert any(contact.update(t_us, state(velocity=DRIFT), True, False) for t_us in range(0, 2_000_000, 10_000))


@pytest.mark.parametrize("aided", [True, False])
def test_a_descent_is_held_up_by_a_drifted_horizontal_estimate_only_while_it_is_aided(aided):
    # GIVEN a descent at 1 m/s from 5 m, and an estimate that drifted 3 m sideways (beyond the 2 m lead)
    limits = MotionLimits(acc_horizontal_mps2=2.0, acc_up_mps2=3.0, acc_down_mps2=1.0, max_lead_m=2.0,
                          yaw_rate_radps=math.radians(45.0))
    follower = PathFollower(limits, SpeedLimits(4.0, 2.0, 1.0), (0.0, 0.0, -5.0), 0.0)
    follower.horizontal_aided = aided
    follower.descend(1.0)
    down_m = -5.0
    for k in range(1000):  # 10 s, the vehicle following the setpoint down
        down_m = follower.update(k * 10_000, state((3.0, 0.0, down_m))).position_ned_m[2]
    # THEN aided, the setpoint waits for the vehicle to come back; unaided it runs on down to the ground
    assert (down_m < -4.0) if aided else (down_m > 3.0)
