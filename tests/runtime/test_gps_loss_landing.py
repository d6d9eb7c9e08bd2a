"""GPS lost while cruising (PX4's test_land_on_gps_lost_during_mission): the estimator failsafe lands
without a position, and the landing must be seen although the horizontal estimate is dead
reckoning by then. As PX4: the dead-reckoned velocity is flown on for 5 s (EKF2_NOAID_TOUT), then the
vehicle descends level, and on the ground neither the setpoint's lead nor the land detector judges
a horizontal velocity that is not aided. Before, on seed 3, the estimate drifted on the ground to
1-2 m/s within 10 s, the position loop tilted the vehicle against the ground after it, the thrust
never came down to the land detector's low thrust, and it never disarmed.
"""

from __future__ import annotations

import math

from firmware_sim.sim.fault_injection import Outcome, Unit
from firmware_sim.sim.sensors import Injected
from slidequad_fc.horizontal_aiding import DEAD_RECKONING_US
from slidequad_fc.modes import NavState

from tests.runtime.failsafe_flight import Flight

CRUISE_M = 60.0


def test_gps_lost_at_cruise_speed_lands_level_and_disarms():
    # GIVEN the baro as height reference (EKF2_HGT_REF 0), flying north at cruise speed
    with Flight(seed=3, EKF2_HGT_REF=0, MIS_TAKEOFF_ALT=10.0) as flight:
        flight.take_off()
        home = flight.commander.home_ned_m
        assert flight.commander.reposition(flight.sitl.now_us(), (home[0] + CRUISE_M, home[1], math.nan)).accepted
        flight.sitl.run_for(6.0)
        assert math.hypot(*flight.firmware.latest_truth.state.velocity_ned_mps[:2]) > 4.0
        # WHEN the GPS goes off
        assert flight.firmware.inject_failure(Unit.GPS, Injected.OFF, 0) is Outcome.ACCEPTED
        lost_us = flight.sitl.now_us()
        # THEN it lands (no position: PX4's fallback)
        assert flight.run_until(lambda: flight.commander.nav_state is NavState.LAND, 3.0)
        # AND once the dead reckoning is over it descends level, its setpoint not chasing the estimate
        flight.run_until(lambda: flight.sitl.now_us() > lost_us + DEAD_RECKONING_US + 1_000_000, 8.0)
        tilts = []
        while flight.firmware.latest_truth.state.position_ned_m[2] < home[2] - 1.0:
            flight.sitl.run_for(0.2)
            setpoint = flight.firmware.cascade.attitude_setpoint
            tilts.append(max(abs(setpoint.roll_rad), abs(setpoint.pitch_rad)))
        assert tilts and max(tilts) < math.radians(2.0)
        # AND the touchdown is detected and it disarms
        assert flight.run_until_disarmed(30.0)
        flight.sitl.run_for(0.1)
        assert flight.ended_landed_and_disarmed()
