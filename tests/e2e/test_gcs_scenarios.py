"""Scripted mission tests as a user runs them: `slidequad-gcs test SCENARIO` against `slidequad-sitl`
processes, several at once on distinct instances and loopback ports."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest
from gcs_cli import run_scenarios_in_parallel, start_vehicles

MODES = ("conventional", "arm_only", "combined")

# What the flights measure, bounded here more tightly than the scenario files' pass/fail limits
# (examples/scenarios/*.toml: 0.50 m / 40 s for the paper waypoints, 0.30 m / 90 s for the figure
# eight), so that a regression in the flight or in the ground station's measurement shows. Measured
# over 13 flights of the paper waypoints and 15 of the figure eight: all three modes, vehicle seeds
# 1-9 (this test's 1-3, then 4-6, 7-9 twice), one of the runs beside a busy process (`python3 -c
# "while True: pass"`); the vehicles are paced at E2E_SPEEDUP, so a figure varies with the ground
# station's timing as well as with the seed (seeds 7-9 flown twice differed by up to 0.04 m).
# mission: (max cross-track [m], worst closest approach [m], mission time range [s])
MEASURED_BOUNDS = {
    # cross-track 0.11-0.32 m (arm-only the largest, 0.29-0.32), bound 0.40 m (+0.08 m, 25 %);
    # closest approach 0.055-0.20 m, bound 0.25 m (+0.05 m); mission time 9.2-10.2 s, bound 8-12 s.
    # With its waypoints passed, not stopped on (no hold time: PX4), seeds 1-3, all modes:
    # cross-track 0.24-0.31 m, closest approach 0.16-0.19 m, mission time 10.1-10.6 s
    "paper_waypoints": (0.40, 0.25, (8.0, 12.0)),
    # cross-track 0.09-0.24 m, bound 0.30 m (+0.06 m, 25 %); closest approach 0.056-0.233 m, bound
    # 0.30 m. Mission time: its 25 waypoints have no hold time, so they are passed without stopping
    # (PX4 multicopter); measured 15.7-16.3 s over seeds 1-3 and all modes (18.0-19.2 s when every
    # waypoint was stopped on; cross-track 0.08-0.13 m, closest approach within 0.15 m), bound
    # 13-20 s (20 %)
    "figure_eight": (0.30, 0.30, (13.0, 20.0)),
}


def _failures(results) -> str:
    return "\n\n".join(output for status, _, output in results if status != 0)


@pytest.mark.parametrize("mission", ["paper_waypoints", "figure_eight"])
def test_each_control_mode_flies_the_mission_within_its_tolerances(sitl_process, tmp_path, mission):
    # GIVEN three vehicles on their own instances and ports
    vehicles = start_vehicles(sitl_process, 3)
    # WHEN the mission's scenario is flown in every control mode at once, one mode per vehicle
    results = run_scenarios_in_parallel(vehicles, [f"{mission}_{mode}" for mode in MODES], tmp_path)
    # THEN every scenario passed, on its own vehicle, with every check reported
    assert all(status == 0 for status, _, _ in results), _failures(results)
    for vehicle, (_, report, output) in zip(vehicles, results):
        assert report["passed"] and report["vehicle"] == vehicle.instance + 1, output
        names = {c["check"] for c in report["checks"]}
        assert {"reached", "in_order", "closest_approach_m", "max_cross_track_m", "landed", "disarmed"} <= names
        flight = report["flight"]
        assert flight["all_reached"] and flight["landed"] and flight["disarmed"]
        assert len(report["plots"]) >= 2 and all(p.endswith(".png") for p in report["plots"])
        # AND it flew as well as it was measured to (see MEASURED_BOUNDS)
        max_cross_track_m, max_closest_m, (min_time_s, max_time_s) = MEASURED_BOUNDS[mission]
        measured = {c["check"]: c["measured"] for c in report["checks"]}
        assert flight["max_cross_track_m"] == measured["max_cross_track_m"] <= max_cross_track_m, output
        assert measured["closest_approach_m"] <= max_closest_m, output
        assert min_time_s <= flight["mission_time_s"] <= max_time_s, output
    # AND the arm-only vehicle steered with its arms, the conventional one did not move them: the
    #     figures are the arm encoders' (NAMED_VALUE_FLOAT ARM_DX / ARM_DY), so a centred arm reads
    #     its noise, SIM_ENC_NOISE 0.2 mm 1-sigma: at most 0.7 mm seen; below 2 mm is "not moved"
    #     (measured: arm-only 0.024-0.025 m on the paper waypoints, 0.052-0.060 m on the figure eight;
    #     combined 0.018-0.021 m and 0.038-0.039 m)
    by_mode = {mode: report["flight"] for mode, (_, report, _) in zip(MODES, results)}
    assert by_mode["arm_only"]["max_arm_displacement_m"] > 0.015
    assert by_mode["combined"]["max_arm_displacement_m"] > 0.010
    assert by_mode["conventional"]["max_arm_displacement_m"] < 0.002


def test_an_unreachable_tolerance_fails_with_a_report_naming_it_and_a_mode_switch_in_flight_holds(
        sitl_process, tmp_path):
    vehicles = start_vehicles(sitl_process, 2)
    (failed_status, failed, failed_output), (switch_status, switch, switch_output) = run_scenarios_in_parallel(
        vehicles, ["unreachable_tolerance", "mode_switch_in_flight"], tmp_path)
    # THEN the impossible scenario exits 1 and says which check failed, by how much
    assert failed_status == 1, failed_output
    assert not failed["passed"] and failed["error"] is None
    bad = [c for c in failed["checks"] if not c["passed"]]
    assert [c["check"] for c in bad] == ["max_cross_track_m"]
    assert bad[0]["expected"] == 0.001 and bad[0]["measured"] > 0.001
    assert "FAIL max_cross_track_m" in failed_output and "FAILED" in failed_output
    # and a CI reads the same from the JUnit XML beside report.json: one testcase per check, that one failed
    suite = ET.parse(tmp_path / "unreachable_tolerance" / "report.xml").getroot().find("testsuite")
    cases = {c.get("name"): c for c in suite.iter("testcase")}
    assert sorted(cases) == sorted(c["check"] for c in failed["checks"]) and suite.get("failures") == "1"
    assert cases["max_cross_track_m"].find("failure").get("message") == \
        f"measured {bad[0]['measured']}, expected 0.001"
    # and the flight itself was fine: every item reached
    assert failed["flight"]["all_reached"]
    # AND the scenario that switches to arm-only control at item 2 passed, the switch confirmed by the vehicle
    assert switch_status == 0, switch_output
    change = switch["flight"]["param_changes"][0]
    assert change["holds"] == {"SQ_CTRL_MODE": 1.0} and change["at_s"] > 0
    assert any(c["check"] == "param SQ_CTRL_MODE set in flight" and c["passed"] for c in switch["checks"])
