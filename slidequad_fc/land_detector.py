"""Land detector: is the vehicle resting on the ground? (PX4's multicopter land detector, reduced.)

There is no range sensor, so ground contact is inferred from what the controller already has: the
estimate and the thrust the position loop commands. A vehicle on the ground does not move, and a
position loop whose setpoint is at or below it asks for little thrust (on touchdown the descent
setpoint runs on below the vehicle; resting, the commander asks for none). A vehicle in the air
needs about hover thrust to hold, climb or descend steadily, so it is never taken for landed.

Landed once all of these have held for LNDMC_TRIG_TIME:
- vertical speed below LNDMC_Z_VEL_MAX and horizontal speed below LNDMC_XY_VEL_MAX; the horizontal
  speed only while the estimator says it is valid (GPS velocity fused lately): without GPS it is
  dead reckoning, which drifts on the ground by a metre a second within half a minute, and PX4's
  detector counts horizontal movement as "not known" then, not as movement;
- thrust below min + LNDMC_LOW_T_THR (hover - min), PX4's definition of "low thrust", where min is
  the lowest thrust the position loop commands, m (g - MPC_ACC_Z_MAX), and hover is m g.
Airborne as soon as one fails: a takeoff must not wait for a timer. Disarmed means landed (rotors
stopped: on the ground, or about to be).

`landed_state_of` turns the verdict and the commander's phase into the vehicle's LandedState (the
link sends it as EXTENDED_SYS_STATE's MAV_LANDED_STATE), as PX4 does: taking off and landing are
in the air, in a phase that says so.
"""

from __future__ import annotations

import math
from enum import Enum, IntEnum

from slidequad_fc.frames import GRAVITY_MPS2
from slidequad_fc.messages import VehicleState
from slidequad_fc.params import ParamDef

PARAMS = (
    ParamDef("LNDMC_Z_VEL_MAX", 0.5, 0.05, 5.0, "m/s", "Largest vertical speed of a landed vehicle"),
    ParamDef("LNDMC_XY_VEL_MAX", 1.5, 0.05, 10.0, "m/s", "Largest horizontal speed of a landed vehicle"),
    ParamDef("LNDMC_LOW_T_THR", 0.3, 0.0, 1.0, "", "Low thrust: this fraction of the way from min to hover"),
    ParamDef("LNDMC_TRIG_TIME", 1.0, 0.1, 10.0, "s", "How long the landed conditions must hold"),
)


class FlightPhase(IntEnum):
    """What the commander is doing with the vehicle's height, for the LandedState."""

    CRUISE = 0
    TAKEOFF = 1
    LANDING = 2


class LandedState(Enum):
    """Where the vehicle is with respect to the ground, as reported to the operator."""

    ON_GROUND = "on ground"
    IN_AIR = "in air"
    TAKEOFF = "taking off"
    LANDING = "landing"


def landed_state_of(landed: bool, phase: FlightPhase) -> LandedState:
    if landed:
        return LandedState.ON_GROUND
    if phase is FlightPhase.TAKEOFF:
        return LandedState.TAKEOFF
    if phase is FlightPhase.LANDING:
        return LandedState.LANDING
    return LandedState.IN_AIR


class LandDetector:
    """Call `update` at the position-loop rate (or the commander's) with the latest thrust demand."""

    def __init__(self, params: dict[str, float]):
        self.set_params(params)
        self._landed = True
        self._resting_since_us: int | None = None

    def set_params(self, v: dict[str, float]) -> None:
        self.z_vel_max_mps = v["LNDMC_Z_VEL_MAX"]
        self.xy_vel_max_mps = v["LNDMC_XY_VEL_MAX"]
        self.low_thrust_fraction = v["LNDMC_LOW_T_THR"]
        self.trigger_us = int(round(v["LNDMC_TRIG_TIME"] * 1e6))
        self.min_thrust_fraction = max(0.0, 1.0 - v["MPC_ACC_Z_MAX"] / GRAVITY_MPS2)

    @property
    def landed(self) -> bool:
        return self._landed

    def update(self, now_us: int, state: VehicleState, armed: bool, thrust_n: float, hover_thrust_n: float,
               velocity_xy_valid: bool = True) -> bool:
        """The verdict at `now_us`. `thrust_n`: the attitude setpoint's collective; `hover_thrust_n`: m g;
        `velocity_xy_valid`: the estimator's horizontal velocity is aided (else it is not judged)."""
        if not armed:
            self._landed, self._resting_since_us = True, None
            return True
        min_thrust_n = self.min_thrust_fraction * hover_thrust_n
        low_thrust = thrust_n < min_thrust_n + self.low_thrust_fraction * (hover_thrust_n - min_thrust_n)
        vn, ve, vd = state.velocity_ned_mps
        still = abs(vd) < self.z_vel_max_mps and (not velocity_xy_valid or math.hypot(vn, ve) < self.xy_vel_max_mps)
        if not (low_thrust and still):
            self._landed, self._resting_since_us = False, None
            return False
        if self._resting_since_us is None:
            self._resting_since_us = now_us
        if now_us - self._resting_since_us >= self.trigger_us:
            self._landed = True
        return self._landed


class GroundContact:
    """PX4's ground-contact stage, for the modes that fly a descent they are given (an offboard or
    guided velocity down, a pilot's throttle down): the descent asked for, the vehicle not
    descending and still horizontally, for a third of LNDMC_TRIG_TIME. Then the mode stops
    pushing (rests on the ground), the thrust drops, and the land detector can see the landing;
    without it a velocity loop holding "1 m/s down" against the ground keeps near-hover thrust
    and the vehicle never counts as landed (PX4 cuts the thrust on ground contact the same way)."""

    def __init__(self, params: dict[str, float]):
        self.set_params(params)
        self._since_us: int | None = None

    def set_params(self, v: dict[str, float]) -> None:
        self._z_vel_max_mps = v["LNDMC_Z_VEL_MAX"]
        self._xy_vel_max_mps = v["LNDMC_XY_VEL_MAX"]
        self._trigger_us = int(round(v["LNDMC_TRIG_TIME"] * 1e6 / 3.0))

    def update(self, now_us: int, state: VehicleState, descent_asked: bool, velocity_xy_valid: bool = True) -> bool:
        vn, ve, vd = state.velocity_ned_mps
        still_xy = not velocity_xy_valid or math.hypot(vn, ve) < self._xy_vel_max_mps
        if not (descent_asked and abs(vd) < self._z_vel_max_mps and still_xy):
            self._since_us = None
            return False
        if self._since_us is None:
            self._since_us = now_us
        return now_us - self._since_us >= self._trigger_us

