"""Scripted mission tests as a user runs them: `slidequad-gcs test SCENARIO` against `slidequad-sitl`
processes, several at once on distinct instances and loopback ports."""

from __future__ import annotations

import pytest
from gcs_cli import run_scenarios_in_parallel, start_vehicles

MODES = ("conventional", "arm_only", "combined")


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
    # AND the arm-only vehicle steered with its arms, the conventional one did not move them
    by_mode = {mode: report["flight"] for mode, (_, report, _) in zip(MODES, results)}
    assert by_mode["arm_only"]["max_arm_displacement_m"] > 0.005
    assert by_mode["conventional"]["max_arm_displacement_m"] < 1e-3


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
    # and the flight itself was fine: every item reached
    assert failed["flight"]["all_reached"]
    # AND the scenario that switches to arm-only control at item 2 passed, the switch confirmed by the vehicle
    assert switch_status == 0, switch_output
    change = switch["flight"]["param_changes"][0]
    assert change["holds"] == {"SQ_CTRL_MODE": 1.0} and change["at_s"] > 0
    assert any(c["check"] == "param SQ_CTRL_MODE set in flight" and c["passed"] for c in switch["checks"])
