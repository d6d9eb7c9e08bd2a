"""Whether the horizontal velocity estimate may still be flown on, and what to fly when it may not.

Without GPS the EKF's horizontal velocity is dead reckoning: good for a few seconds, then it drifts
(a tilt error of a few mrad is a few cm/s^2 of false acceleration, a metre a second within half a
minute). PX4's EKF2 keeps its horizontal velocity valid for EKF2_NOAID_TOUT (5 s by default) after
the last aiding and then declares it invalid; its multicopter position controller then stops
controlling the horizontal axes (the vehicle descends level: PX4's Descend), and its land detector
no longer counts horizontal movement. This vehicle does the same: `HorizontalAiding` says whether
the estimate is aided or within that time of it, and `level_horizontally` turns a setpoint into
one that asks for no horizontal correction (its horizontal position and velocity are the
estimate's, its horizontal acceleration zero), so a drifting estimate no longer drives the vehicle,
in the air or pressed against the ground, where chasing it tilts the vehicle and keeps the thrust
high enough that no landing is detected.
"""

from __future__ import annotations

from dataclasses import replace

from slidequad_fc.messages import TrajectorySetpoint, VehicleState

DEAD_RECKONING_US = 5_000_000  # PX4's EKF2_NOAID_TOUT default: horizontal velocity valid this long unaided


class HorizontalAiding:
    """Feed it the estimator's horizontal velocity validity (GPS velocity fused lately) each cycle."""

    def __init__(self):
        self._aided_us: int | None = None

    def update(self, now_us: int, velocity_valid: bool) -> bool:
        """Whether the horizontal velocity may be flown on: aided, or dead reckoning since at most
        DEAD_RECKONING_US. False before it was ever aided."""
        if velocity_valid:
            self._aided_us = now_us
        return self._aided_us is not None and now_us - self._aided_us <= DEAD_RECKONING_US


def level_horizontally(setpoint: TrajectorySetpoint, state: VehicleState) -> TrajectorySetpoint:
    """The setpoint with its horizontal part on the estimate: no horizontal error, no horizontal
    acceleration asked for; the vertical part and the yaw as they were."""
    pn, pe, _ = state.position_ned_m
    vn, ve, _ = state.velocity_ned_mps
    return replace(setpoint, position_ned_m=(pn, pe, setpoint.position_ned_m[2]),
                   velocity_ned_mps=(vn, ve, setpoint.velocity_ned_mps[2]),
                   acceleration_ned_mps2=(0.0, 0.0, setpoint.acceleration_ned_mps2[2]))
