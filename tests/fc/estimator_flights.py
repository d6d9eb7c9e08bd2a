"""Flights recorded for the estimator tests, and exact synthetic motion: what the EKF is fed and compared with."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

from firmware_sim.sim import sensors
from firmware_sim.sim.imu_truth import ImuReader
from firmware_sim.runtime.firmware import ATTITUDE_RATE_HZ, BARO_MAG_RATE_HZ, GPS_RATE_HZ
from firmware_sim.runtime.scheduler import Task
from firmware_sim.sitl import Sitl, SitlConfig
from firmware_sim.sim.sensors import ImuModel, SensorSuite
from slidequad_fc import estimator as ekf
from slidequad_fc.frames import GRAVITY_MPS2, quat_from_euler
from slidequad_fc.geodesy import GeodeticPoint, LocalProjection
from slidequad_fc.messages import SensorGps, TrajectorySetpoint, VehicleState
from slidequad_fc.params import ParamStore
from slidequad_fc.trajectories import FigureEight


HOME = GeodeticPoint(47.397742, 8.545594, 488.0)
SENSOR_DEFAULTS = ParamStore(sensors.PARAMS).values()
EKF_DEFAULTS = ParamStore(ekf.PARAMS).values()


# the firmware's sensor rates (its task table), and the comparison with truth
IMU_US, BARO_MAG_US, GPS_US = (1_000_000 // hz for hz in (ATTITUDE_RATE_HZ, BARO_MAG_RATE_HZ, GPS_RATE_HZ))
TRUTH_US = 20_000


# ----------------------------------------------------------------------------- flights and replay
GROUND_S = 5.0  # armed at idle on the ground first, as before a real flight (the estimator settles)
BELOW_GROUND = TrajectorySetpoint(0, (0.0, 0.0, 1.0))  # keeps the thrust below the weight
HOVER = TrajectorySetpoint(0, (0.0, 0.0, -1.0))


class Recording(NamedTuple):
    events: list    # (kind, message) in arrival order: sensors, then "truth" for comparison
    imu: ImuModel   # the simulated IMU, holding its biases as they were at the end


def fly(hover_s: float, laps: int = 0, seed: int = 1, variants=None) -> dict[str, Recording]:
    """Fly once through the runtime and record each sensor variant (name -> SIM_ overrides;
    "default" always), sampled by a probe task at the firmware's sensor rates.

    GROUND_S armed on the ground at the origin, take-off to 1 m and `hover_s` there, then `laps` of
    the paper's figure-eight from its centre; the controller flies on truth with the paper's
    +-2 deg roll/pitch noise, so the recorded flight does not depend on the filters under test."""
    trajectory = FigureEight()
    variants = {"default": {}, **(variants or {})}
    suites = {name: SensorSuite({**SENSOR_DEFAULTS, **overrides}, HOME, seed) for name, overrides in variants.items()}
    recorded = {name: [] for name in variants}
    take_off_us = round(GROUND_S * 1e6)
    tracking_us = take_off_us + round(hover_s * 1e6)
    end_us = tracking_us + round(laps * trajectory.period_s * 1e6)
    with Sitl(SitlConfig(timing="lockstep", seed=seed, params={"SIM_TRUTH_EST": 1.0, "SIM_TRUTH_NOISE": 2.0})) as sitl:
        imu = ImuReader(sitl.hal)  # our own accelerometer view, ground impulses included

        def probe(t):
            sample = imu.sample()
            truth, force = sample.state, sample.specific_force_frd_mps2
            for name, suite in suites.items():
                events = recorded[name]
                events.append(("imu", suite.imu.sample(truth, force, t)))
                if t % BARO_MAG_US == 0:
                    events.append(("baro", suite.baro.sample(truth, t)))
                    events.append(("mag", suite.mag.sample(truth, t)))
                if t % GPS_US == 0:
                    fix = suite.gps.sample(truth, t)
                    if fix is not None:
                        events.append(("gps", fix))
                if t % TRUTH_US == 0:
                    events.append(("truth", truth))

        def setpoint(t, state):
            if t >= tracking_us:
                return trajectory.setpoint((t - tracking_us) * 1e-6, t)
            return HOVER if t >= take_off_us else BELOW_GROUND
        sitl.add_task(Task("probe", probe, 1_000_000 // IMU_US, 1000, 90))
        sitl.firmware.setpoint_source = setpoint
        sitl.run_for(0.004)
        assert sitl.firmware.arm(sitl.now_us(), force=True).accepted  # before the firmware's own EKF aligns
        sitl.run_until(end_us + 1)
    return {name: Recording(recorded[name], suites[name].imu) for name in variants}


def starting_at(events, t0_s: float):
    """The messages from `t0_s` on (an estimator switched on in flight)."""
    t0_us = round(t0_s * 1e6)
    first = next(i for i, (kind, m) in enumerate(events) if kind == "imu" and m.timestamp_us >= t0_us)
    return events[first:]


def wrong_start(events):
    first = next(m for k, m in events if k == "truth")
    return quat_from_euler(first.roll_rad + math.radians(15.0), first.pitch_rad - math.radians(10.0),
                           first.yaw_rad + math.radians(40.0))


# ----------------------------------------------------------------------------- outliers
def shift_east(fix: SensorGps, east_m: float) -> SensorGps:
    projection = LocalProjection(HOME)
    north, east, down = projection.to_ned(fix.lat_deg, fix.lon_deg, fix.alt_amsl_m)
    point = projection.to_geodetic(north, east + east_m, down)
    return replace(fix, lat_deg=point.lat_deg, lon_deg=point.lon_deg)


# ----------------------------------------------------------------------------- exact synthetic motion
ACCEL_NORTH_MPS2 = 1.0
PITCH_RAD = -math.atan2(ACCEL_NORTH_MPS2, GRAVITY_MPS2)  # nose down to accelerate north
Q_ACCEL = quat_from_euler(0.0, PITCH_RAD, 0.0)
THRUST_MPS2 = math.hypot(ACCEL_NORTH_MPS2, GRAVITY_MPS2)


def accelerating(t_us: int) -> VehicleState:
    t = t_us * 1e-6
    return VehicleState(t_us, (0.5 * ACCEL_NORTH_MPS2 * t * t, 0.0, -10.0), (ACCEL_NORTH_MPS2 * t, 0.0, 0.0),
                        Q_ACCEL, (0.0, 0.0, 0.0), 0.0, PITCH_RAD, 0.0)
