"""Setpoints from outside the vehicle: a companion computer's or ground station's targets, and sticks.

These are what the link hands the flight code once it has decoded a message, in the flight code's
own terms: local NED [m], body FRD, radians, normalised sticks. Everything about frames on the
wire (global, body, offset), type masks and profiles is resolved before one is built, so a mode
only ever sees one shape per kind of target.

- `PositionTarget`: any combination of position, velocity and acceleration, with yaw or yaw rate
  (MAVLink SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT after decoding). A NaN component is not
  controlled: velocity only is a NaN position, yaw rate only a NaN yaw.
- `AttitudeTarget`: an attitude (or none) and body rates (NaN: not controlled), with a collective
  demand (SET_ATTITUDE_TARGET). `thrust` is normalised 0..1 of full thrust for PX4 and the climb
  rate demand in 0..1 (0.5 holds altitude) for ArduCopter; `thrust_is_climb_rate` says which.
- `ManualInput`: a pilot's sticks, from MANUAL_CONTROL or RC channels: roll, pitch, yaw in -1..1
  (right, nose down / forward, nose right positive) and throttle 0..1, plus the flight-mode switch
  position when the input has one.
- `TargetReport`: a followed target's position and velocity (FOLLOW_TARGET after decoding).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

NAN3 = (math.nan, math.nan, math.nan)


@dataclass(frozen=True, slots=True)
class PositionTarget:
    """A trajectory target in local NED; NaN components are left to the controller."""

    timestamp_us: int
    position_ned_m: tuple[float, float, float] = NAN3
    velocity_ned_mps: tuple[float, float, float] = NAN3
    acceleration_ned_mps2: tuple[float, float, float] = NAN3
    yaw_rad: float = math.nan
    yaw_rate_radps: float = math.nan

    @property
    def controls_position(self) -> bool:
        return not any(math.isnan(c) for c in self.position_ned_m)

    @property
    def controls_velocity(self) -> bool:
        return not any(math.isnan(c) for c in self.velocity_ned_mps)

    @property
    def controls_acceleration(self) -> bool:
        return not any(math.isnan(c) for c in self.acceleration_ned_mps2)


@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """An attitude target: quaternion (w, x, y, z) body FRD -> NED or None, body rates [rad/s]
    (NaN: not controlled), and the collective (see the module docstring)."""

    timestamp_us: int
    attitude_wxyz: tuple[float, float, float, float] | None
    body_rates_frd_radps: tuple[float, float, float] = NAN3
    thrust: float = math.nan
    thrust_is_climb_rate: bool = False


@dataclass(frozen=True, slots=True)
class ManualInput:
    """Sticks: roll, pitch, yaw in -1..1 and throttle in 0..1; `mode_slot` the flight-mode switch
    position (0-5) when the input carries one, else None."""

    timestamp_us: int
    roll: float
    pitch: float
    yaw: float
    throttle: float
    mode_slot: int | None = None


@dataclass(frozen=True, slots=True)
class TargetReport:
    """Where a target the vehicle follows says it is (FOLLOW_TARGET, decoded): position in local NED
    about the vehicle's origin and velocity NED, NaN components unknown (a report of velocity only
    has a NaN position)."""

    timestamp_us: int
    position_ned_m: tuple[float, float, float] = NAN3
    velocity_ned_mps: tuple[float, float, float] = NAN3
