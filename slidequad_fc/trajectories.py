"""Reference trajectories of the paper's two studies, as setpoint generators.

Paper coordinates (x, y, z) with z up are mapped to NED as (north, east, -up) (`paper_to_ned`): a
waypoint (x, y, z) of `PAPER_WAYPOINTS_M` is flown x north, y east and z up from home. The mapping
is a mirror image of the paper's ENU picture, which the symmetric plus frame flies identically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from slidequad_fc.messages import TrajectorySetpoint

# the paper's waypoint study, (x, y, z up) metres; the ground station's demo mission has them too
# (gcs_scripts.fly_mission.PAPER_WAYPOINTS_NEU_M, pinned equal by tests/gcs/test_paper_waypoints.py)
PAPER_WAYPOINTS_M = ((1.0, 1.0, 1.0), (1.0, 2.0, 2.0), (2.0, 2.0, 1.0), (2.0, 3.0, 2.0))


def paper_to_ned(point_xyz_up_m) -> tuple[float, float, float]:
    x, y, z = point_xyz_up_m
    return float(x), float(y), -float(z)


class WaypointSequencer:
    """Steps the position setpoint through waypoints, each accepted once settled inside a radius.

    A waypoint counts as reached when the vehicle has stayed within `acceptance_radius_m` of it,
    slower than `settle_speed_mps`, for `hold_s`; the setpoint then jumps to the next one (the
    paper commands the waypoints as steps).
    """

    def __init__(self, waypoints_ned_m, acceptance_radius_m: float = 0.10, settle_speed_mps: float = 0.10,
                 hold_s: float = 1.0, yaw_rad: float = 0.0):
        self.waypoints = tuple(tuple(w) for w in waypoints_ned_m)
        self.acceptance_radius_m = acceptance_radius_m
        self.settle_speed_mps = settle_speed_mps
        self.hold_s = hold_s
        self.yaw_rad = yaw_rad
        self.index = 0
        self.reached_at_s: list[float] = []
        self._inside_since_s: float | None = None

    @property
    def finished(self) -> bool:
        return len(self.reached_at_s) == len(self.waypoints)

    def setpoint(self, timestamp_us: int) -> TrajectorySetpoint:
        target = self.waypoints[min(self.index, len(self.waypoints) - 1)]
        return TrajectorySetpoint(timestamp_us, target, yaw_rad=self.yaw_rad)

    def update(self, time_s: float, position_ned_m, velocity_ned_mps) -> None:
        if self.finished:
            return
        target = self.waypoints[self.index]
        distance = math.dist(target, position_ned_m)
        speed = math.hypot(*velocity_ned_mps)
        if distance <= self.acceptance_radius_m and speed <= self.settle_speed_mps:
            if self._inside_since_s is None:
                self._inside_since_s = time_s
            if time_s - self._inside_since_s >= self.hold_s:
                self.reached_at_s.append(time_s)
                self.index += 1
                self._inside_since_s = None
        else:
            self._inside_since_s = None


@dataclass(frozen=True)
class FigureEight:
    """Figure-eight (1:2 Lissajous / lemniscate of Gerono) at constant altitude and yaw.

        north(t) = A sin(2 pi t / T),   east(t) = B sin(4 pi t / T),   down = -altitude
    with analytic velocity and acceleration as feed-forward. The paper takes its equations from
    Kumar et al. 2017, which could not be retrieved; this standard form is configurable.
    """

    amplitude_north_m: float = 1.0
    amplitude_east_m: float = 0.5
    period_s: float = 20.0
    altitude_m: float = 1.0
    yaw_rad: float = 0.0

    def setpoint(self, time_s: float, timestamp_us: int) -> TrajectorySetpoint:
        w = 2.0 * math.pi / self.period_s
        a, b = self.amplitude_north_m, self.amplitude_east_m
        s1, c1 = math.sin(w * time_s), math.cos(w * time_s)
        s2, c2 = math.sin(2.0 * w * time_s), math.cos(2.0 * w * time_s)
        return TrajectorySetpoint(
            timestamp_us,
            (a * s1, b * s2, -self.altitude_m),
            (a * w * c1, 2.0 * b * w * c2, 0.0),
            (-a * w * w * s1, -4.0 * b * w * w * s2, 0.0),
            self.yaw_rad,
        )

    def sample_path(self, points: int = 2000) -> list[tuple[float, float, float]]:
        """Points along one period, for path (cross-track) distances."""
        return [self.setpoint(self.period_s * k / points, 0).position_ned_m for k in range(points)]
