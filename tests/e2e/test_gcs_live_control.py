"""Live control in scripted tests as a user runs them: `slidequad-gcs test` of the example step
scenarios against `slidequad-sitl` processes, PX4 (OFFBOARD setpoints, then sticks in Position
mode) and ArduPilot (GUIDED setpoints; sticks in AltHold on RC_CHANNELS_OVERRIDE) at once."""

from __future__ import annotations

from gcs_cli import run_scenarios_in_parallel, start_vehicles


def test_offboard_and_guided_step_scenarios_fly_and_every_step_holds(sitl_process, tmp_path):
    px4 = start_vehicles(sitl_process, 1)
    ardupilot = start_vehicles(sitl_process, 2, ("--profile", "ardupilot"))
    (px4_status, px4_report, px4_output), (ap_status, ap_report, ap_output), (rc_status, rc_report, rc_output) = \
        run_scenarios_in_parallel(px4 + ardupilot,
                                  ["offboard_live_control", "guided_live_control", "althold_sticks_ardupilot"], tmp_path)
    # THEN all three passed with every step flown and judged
    assert px4_status == 0, px4_output
    assert ap_status == 0, ap_output
    assert rc_status == 0, rc_output
    for report, count in ((px4_report, 9), (ap_report, 5), (rc_report, 4)):
        assert report["passed"] and report["error"] is None
        assert [r["step"] for r in report["steps"]] == list(range(count))
        assert all(r["error"] is None and r["end"] is not None for r in report["steps"])
        assert report["setpoints_sent"] > 100
    measured = {c["check"]: c["measured"] for c in px4_report["checks"]}
    # AND the PX4 vehicle flew each setpoint in OFFBOARD and the sticks in Position mode. The end-of-step
    #     sample rides the estimate's GPS noise, whose draw depends on when the stream's setpoints land:
    #     13 flights (4 beside each other on 2 cores, one in CI) measured 0.009-0.084 m after the 1 m step,
    #     0.009-0.029 m/s off the velocity, 0.10-0.13 deg off the attitude
    steps = px4_report["steps"]
    assert [s["end"]["mode"] for s in steps[:6]] == ["OFFBOARD"] * 6
    assert [s["end"]["mode"] for s in steps[6:8]] == ["POSCTL"] * 2
    assert measured["step 1 (position) within_m"] <= 0.12
    assert measured["step 2 (velocity) velocity_within_mps"] <= 0.06
    assert measured["step 4 (attitude) attitude_within_deg"] <= 0.6
    # the half-forward stick flew it north, the centred stick stopped it
    assert steps[6]["end"]["ned_m"][0] - steps[6]["start"]["ned_m"][0] > 1.0
    assert abs(steps[7]["end"]["velocity_mps"][0]) < 0.2
    assert not steps[8]["end"]["armed"]
    # AND the ArduPilot vehicle flew its setpoints in GUIDED
    assert [s["end"]["mode"] for s in ap_report["steps"][:4]] == ["GUIDED"] * 4
    assert not ap_report["steps"][4]["end"]["armed"]
    # AND the ArduPilot pilot flew AltHold on the RC override: it climbed on the throttle
    assert [s["end"]["mode"] for s in rc_report["steps"][:3]] == ["ALT_HOLD"] * 3
    climb = rc_report["steps"][1]
    assert climb["end"]["altitude_m"] - climb["start"]["altitude_m"] > 1.0
