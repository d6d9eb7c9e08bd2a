"""Actuator faults injected mid-mission on the paper's waypoints (in-process lockstep flights)."""

from __future__ import annotations

from firmware_sim.paper.metrics import SURVIVE_MAX_TRACK_ERROR_M, fault_survival, waypoint_metrics
from firmware_sim.paper.scenarios import fly_waypoints
from slidequad_fc.failure_detector import PARAMS as FD_PARAMS
from slidequad_fc.messages import ControlMode

TTRI_S = next(p.default for p in FD_PARAMS if p.name == "FD_ARM_TTRI")
STUCK_AT_S = 7.44  # just after the step to the third waypoint: arm X is some 12 mm forward, on its way


def test_an_arm_servo_stuck_mid_mission_falls_back_to_conventional_and_completes_the_mission():
    # GIVEN the combined-control waypoint mission, WHEN arm X's servo sticks 7.4 s after arming
    run = fly_waypoints(ControlMode.COMBINED, param_changes=[(STUCK_AT_S, {"SIM_ARM_STUCK": 1.0})])
    metrics = waypoint_metrics(run)
    # THEN the operator is told once, critically worded, soon after the command moves away from the
    #      stuck arm (measured 0.27 s after the injection: the fault applies at the next output
    #      cycle, then the error grows past FD_ARM_ERR, then FD_ARM_TTRI); bound 1 s
    stuck = [(t, text) for t, text in run.status_texts if "stuck" in text]
    assert [text for _, text in stuck] == ["Arm servo X stuck: conventional control"]
    assert STUCK_AT_S + TTRI_S <= stuck[0][0] <= STUCK_AT_S + 1.0
    # AND from then on the arms no longer steer: arm X stays where it stuck, arm Y is centred
    record = run.record
    after = record.array("time_s") > stuck[0][0] + 0.05
    arm_x = record.array("arm_x_m")[after]
    assert arm_x.max() - arm_x.min() == 0.0 and abs(arm_x[0]) > 0.005
    assert abs(record.array("arm_cmd_x_m")[after]).max() == 0.0 and abs(record.array("arm_cmd_y_m")[after]).max() == 0.0
    # AND every waypoint is still reached and settled on, the whole flight within the healthy
    #     combined flight's tracking (measured 0.171 m max with and without the fault; bound 0.25 m)
    assert metrics["all_reached"] and metrics["settled_at_last"], metrics["waypoints"]
    assert metrics["tracking_error_max_m"] < 0.25
    assert metrics["final_error_max_m"] < 0.06


def test_the_combined_mode_survives_a_rotor_losing_a_tenth_of_its_thrust():
    # GIVEN the combined-control waypoint mission on the estimator, WHEN rotor 1 (front) loses 10 %
    #       of its thrust and drag 5 s after arming (bench/bench_rotor_loss.py: rotor 1 survives up to
    #       0.266 in this mode, the worst rotor, 3, up to 0.062)
    fault_at_s = 5.0
    run = fly_waypoints(ControlMode.COMBINED, feed="ekf",
                        param_changes=[(fault_at_s, {"SIM_MOT_FAIL": 1.0, "SIM_MOT_LOSS": 0.1})])
    survival = fault_survival(run, fault_at_s)
    # THEN it survives: every waypoint settled on, above 0.5 m, tilt below 60 deg, within 1 m of the legs
    assert survival["survived"], survival
    assert survival["tracking_error_max_m"] < SURVIVE_MAX_TRACK_ERROR_M
