"""Metrics of the paper runs, computed from their 100 Hz flight records.

Distances are metres at the body reference point; angles are reported in degrees. Positions in the
output are in the paper's frame (x = north, y = east, z = up).
"""

from __future__ import annotations

import math

import numpy as np

from firmware_sim.paper.flight_record import FlightRecord
from firmware_sim.paper.scenarios import FigureEightRun, WaypointRun

SETTLE_RADIUS_M = 0.10


def _to_paper(point_ned) -> list[float]:
    n, e, d = point_ned
    return [round(float(n), 4), round(float(e), 4), round(float(-d), 4)]


def _common(record: FlightRecord, hover_speed_radps: float) -> dict:
    """Peaks over the whole flight (rotor deviation over the airborne part only: on the ground the
    rotors spin up from rest)."""
    airborne = record.array("on_ground") < 0.5
    rotors = np.column_stack([record.array(f"rotor{i}_radps") for i in range(1, 5)])
    rotor_dev = np.abs(rotors[airborne] - hover_speed_radps)
    deltas = np.abs(np.column_stack([record.array("delta_roll_radps"), record.array("delta_pitch_radps")]))
    return {
        "peak_roll_deg": round(math.degrees(float(np.max(np.abs(record.array("roll_rad"))))), 3),
        "peak_pitch_deg": round(math.degrees(float(np.max(np.abs(record.array("pitch_rad"))))), 3),
        "peak_yaw_deg": round(math.degrees(float(np.max(np.abs(record.array("yaw_rad"))))), 3),
        "peak_rotor_speed_deviation_radps": round(float(rotor_dev.max()) if rotor_dev.size else 0.0, 3),
        "peak_abs_arm_x_m": round(float(np.max(np.abs(record.array("arm_x_m")))), 5),
        "peak_abs_arm_y_m": round(float(np.max(np.abs(record.array("arm_y_m")))), 5),
        # exact, not rounded: arm_only must give exactly 0.0
        "max_abs_roll_pitch_rotor_delta_radps": float(deltas.max()),
        "duration_s": round(float(record.array("time_s")[-1]), 2),
    }


def _segment_distances(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance to the segment, distance to its infinite line, and signed progress past `end` [m]."""
    leg = end - start
    length = float(np.linalg.norm(leg))
    unit = leg / length
    along = (points - start) @ unit
    perpendicular = np.linalg.norm((points - start) - np.outer(along, unit), axis=1)
    clamped = np.clip(along, 0.0, length)
    to_segment = np.linalg.norm(points - (start + np.outer(clamped, unit)), axis=1)
    return to_segment, perpendicular, along - length


def waypoint_metrics(run: WaypointRun) -> dict:
    record = run.record
    t = record.array("time_s")
    pos = record.positions()
    legs = []
    tracking, cross = [], []
    start = pos[0]
    leg_start_s = 0.0
    for k, target in enumerate(run.waypoints_ned_m):
        target = np.array(target)
        reached = k < len(run.reached_at_s)
        leg_end_s = run.reached_at_s[k] if reached else t[-1]
        mask = (t >= leg_start_s) & (t <= leg_end_s)
        to_segment, perpendicular, past_end = _segment_distances(pos[mask], start, target)
        tracking.append(to_segment)
        cross.append(perpendicular)
        legs.append({
            "target_m": _to_paper(target),
            "reached": reached,
            "time_s": round(leg_end_s, 2) if reached else None,
            "overshoot_m": round(float(max(past_end.max(), 0.0)), 4),
            "cross_track_max_m": round(float(perpendicular.max()), 4),
        })
        start, leg_start_s = target, leg_end_s
    final_window = t >= t[-1] - 2.0
    final_error = np.linalg.norm(pos[final_window] - np.array(run.waypoints_ned_m[-1]), axis=1)
    tracking_all, cross_all = np.concatenate(tracking), np.concatenate(cross)
    all_reached = len(run.reached_at_s) == len(run.waypoints_ned_m)
    return {
        "scenario": "waypoints",
        "mode": run.mode.name.lower(),
        "feed": run.feed,
        "start": "at rest on the ground at the origin; times from arming",
        "acceptance": f"within {SETTLE_RADIUS_M} m, slower than 0.10 m/s, for 1 s",
        "waypoints": legs,
        "all_reached": all_reached,
        "settled_at_last": bool(all_reached and final_error.max() <= SETTLE_RADIUS_M),
        "final_error_max_m": round(float(final_error.max()), 4),
        "tracking_error_rms_m": round(float(np.sqrt(np.mean(tracking_all ** 2))), 4),
        "tracking_error_max_m": round(float(tracking_all.max()), 4),
        "cross_track_rms_m": round(float(np.sqrt(np.mean(cross_all ** 2))), 4),
        "cross_track_max_m": round(float(cross_all.max()), 4),
        **_common(record, run.hover_speed_radps),
    }


def figure_eight_metrics(run: FigureEightRun, transient_s: float = 5.0) -> dict:
    record = run.record
    t = record.array("time_s")
    pos = record.positions()
    sp = np.column_stack([record.array("sp_north_m"), record.array("sp_east_m"), record.array("sp_down_m")])
    tracking = np.linalg.norm(pos - sp, axis=1)
    path = np.array(run.trajectory.sample_path(4000))
    # distance to the nearest point of the path, whatever the timing (lateral / cross-track)
    cross = np.array([np.min(np.linalg.norm(path - p, axis=1)) for p in pos])
    steady = t >= transient_s
    trj = run.trajectory
    return {
        "scenario": "figure8",
        "mode": run.mode.name.lower(),
        "feed": run.feed,
        "start": "in hover at rest at the figure's centre (after take-off from the ground)",
        "trajectory": {"amplitude_north_m": trj.amplitude_north_m, "amplitude_east_m": trj.amplitude_east_m,
                       "period_s": trj.period_s, "altitude_m": trj.altitude_m, "laps": run.laps},
        "noise_deg": run.noise_deg,
        "seed": run.seed,
        "tracking_error_rms_m": round(float(np.sqrt(np.mean(tracking ** 2))), 4),
        "tracking_error_max_m": round(float(tracking.max()), 4),
        "transient_peak_error_m": round(float(tracking[~steady].max()), 4),
        "steady_tracking_error_max_m": round(float(tracking[steady].max()), 4),
        "steady_tracking_error_rms_m": round(float(np.sqrt(np.mean(tracking[steady] ** 2))), 4),
        "cross_track_rms_m": round(float(np.sqrt(np.mean(cross ** 2))), 4),
        "cross_track_max_m": round(float(cross.max()), 4),
        **_common(record, run.hover_speed_radps),
    }


# what surviving an actuator fault injected mid-flight means (bench/bench_rotor_loss.py, docs/actuator_faults.md)
SURVIVE_MIN_HEIGHT_M = 0.5
SURVIVE_MAX_TILT_DEG = 60.0
SURVIVE_MAX_TRACK_ERROR_M = 1.0


def fault_survival(run: WaypointRun, fault_at_s: float) -> dict:
    """Did the waypoint run survive a fault injected `fault_at_s` after arming? It must reach every
    waypoint (within SETTLE_RADIUS_M, slowly, for 1 s: `waypoint_metrics`), and from the fault on
    never come below SURVIVE_MIN_HEIGHT_M nor tilt SURVIVE_MAX_TILT_DEG or more, with the whole
    flight within SURVIVE_MAX_TRACK_ERROR_M of the straight legs between the waypoints. Where it is
    when the record ends (`settled_at_last`) is reported, not judged: a run stops soon after its
    last waypoint, and a vehicle trimming out a fault may still be drifting by a few centimetres
    then, which is no loss of control."""
    metrics = waypoint_metrics(run)
    record = run.record
    after = record.array("time_s") >= fault_at_s
    tilt = np.degrees(np.arccos(np.clip(np.cos(record.array("roll_rad")) * np.cos(record.array("pitch_rad")),
                                        -1.0, 1.0)))
    max_tilt_deg = float(tilt[after].max())
    min_height_m = float(-record.array("down_m")[after].max())
    survived = bool(metrics["all_reached"] and min_height_m >= SURVIVE_MIN_HEIGHT_M
                    and max_tilt_deg < SURVIVE_MAX_TILT_DEG
                    and metrics["tracking_error_max_m"] < SURVIVE_MAX_TRACK_ERROR_M)
    return {"survived": survived, "all_reached": metrics["all_reached"], "settled_at_last": metrics["settled_at_last"],
            "min_height_after_m": round(min_height_m, 4), "max_tilt_after_deg": round(max_tilt_deg, 2),
            "tracking_error_max_m": metrics["tracking_error_max_m"]}
