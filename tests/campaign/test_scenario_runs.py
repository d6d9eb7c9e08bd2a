"""A campaign run of a `slidequad-gcs test` scenario: a real emulator process, the real ground station."""

from __future__ import annotations

import shlex
import subprocess
import sys

import pytest

from slidequad_campaign.scenario_runs import ScenarioRunError, check_scenario, run_scenario
from gcs_scripts.scenario import ScenarioError, load_scenario
from tests.campaign.scenario_files import LOITER_TURNS, TWO_WAYPOINTS, write_scenario

pytestmark = pytest.mark.net  # the emulator and the ground station as processes, over loopback


SPEEDUP = 4.0  # as tests/e2e's E2E_SPEEDUP: paced, the same flight on a loaded machine, only slower


@pytest.fixture
def started(monkeypatch):
    """Every process the run starts (the emulator and the ground station), to check they are gone."""
    processes = []

    class Recorded(subprocess.Popen):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            processes.append(self)
    monkeypatch.setattr(subprocess, "Popen", Recorded)
    return processes


def modules_run(processes) -> list[str]:
    return [p.args[2] for p in processes]


@pytest.mark.slow
def test_a_run_flies_the_scenario_as_its_command_says_and_the_campaign_s_mode_reaches_the_vehicle(
        tmp_path, started):
    path = write_scenario(tmp_path)
    expect = load_scenario(path).expect
    # WHEN the scenario is flown in arm-only control (SQ_CTRL_MODE = 1), then in conventional (0)
    arm_only, command = run_scenario(path, 7, {"SQ_CTRL_MODE": 1}, SPEEDUP, 120.0, tmp_path / "arm_only")
    conventional, _ = run_scenario(path, 7, {"SQ_CTRL_MODE": 0}, SPEEDUP, 120.0, tmp_path / "conventional")
    # THEN both flights did what the scenario expects of them
    for metrics in (arm_only, conventional):
        assert metrics["completed"] is True, metrics
        assert metrics["reached_count"] == metrics["items_expected"] == len(TWO_WAYPOINTS)
        assert metrics["closest_approach_max_m"] <= expect["closest_approach_m"]
        assert 0 < metrics["tracking_error_rms_m"] <= metrics["cross_track_max_m"] <= expect["max_cross_track_m"]
        assert metrics["mission_time_s"] > 0 and metrics["landed"] and metrics["disarmed"]
        checks = {k: v for k, v in metrics.items() if k.startswith("check.")}
        assert set(checks) == {"check.reached", "check.in_order", "check.closest_approach_m",
                               "check.max_cross_track_m", "check.landed", "check.disarmed"}
        assert all(checks.values())
    # AND the mode reached the vehicle: arm-only steered with its arms, conventional never moved them
    #     (measured 0.046 m arm-only on this flight)
    assert arm_only["peak_arm_displacement_m"] > 0.015
    assert conventional["peak_arm_displacement_m"] < 0.002  # the encoders' noise (SIM_ENC_NOISE 0.2 mm) on centred arms
    # AND the command names exactly what the first run ran, with the console scripts
    assert modules_run(started) == ["firmware_sim.sitl_cli", "gcs_scripts.cli"] * 2
    sitl_part, rest = command.split(" & ")
    gcs_part, kill = rest.split("; ")
    here = str(tmp_path / "arm_only")  # the command writes into ./scenario-run instead of the run's directory
    assert shlex.split(sitl_part) == ["slidequad-sitl",
                                      *(a.replace(here, "scenario-run") for a in started[0].args[3:])]
    assert shlex.split(gcs_part) == ["slidequad-gcs", *(a.replace(here, "scenario-run") for a in started[1].args[3:])]
    assert here not in command
    assert kill == "kill %1"
    assert started[0].args[0] == started[1].args[0] == sys.executable
    assert {"--seed", "7", "--param", "SQ_CTRL_MODE=1", "--speedup", "4", "--wipe"} <= set(shlex.split(sitl_part))
    # AND no process outlived its run
    assert all(p.poll() is not None for p in started)


@pytest.mark.slow
def test_a_mission_the_vehicle_refuses_raises_with_the_refusal_and_stops_the_emulator(tmp_path, started):
    path = write_scenario(tmp_path, items=[TWO_WAYPOINTS[0], LOITER_TURNS])
    with pytest.raises(ScenarioRunError, match="refused: MAV_MISSION_UNSUPPORTED"):
        run_scenario(path, 1, {}, SPEEDUP, 120.0, tmp_path / "run")
    assert modules_run(started) == ["firmware_sim.sitl_cli", "gcs_scripts.cli"]
    assert all(p.poll() is not None for p in started)


@pytest.mark.slow
def test_a_ground_station_over_its_time_is_killed_and_the_run_raises(tmp_path, started):
    # From boot to disarmed on the ground the flight takes about 17 simulated seconds: at 4x, 4 wall seconds or more
    path = write_scenario(tmp_path)
    with pytest.raises(ScenarioRunError, match=r"scenario.toml did not finish within 1 s"):
        run_scenario(path, 1, {}, SPEEDUP, 1.0, tmp_path / "run")
    assert modules_run(started) == ["firmware_sim.sitl_cli", "gcs_scripts.cli"]
    assert all(p.poll() is not None for p in started)


@pytest.mark.slow
def test_a_scenario_the_ground_station_rejects_raises_with_its_message(tmp_path, started):
    path = write_scenario(tmp_path, extra="speed = 3")
    with pytest.raises(ScenarioRunError, match=r"(?s)status 2 without a report.*unknown key\(s\) speed"):
        run_scenario(path, 1, {}, SPEEDUP, 120.0, tmp_path / "run")
    assert all(p.poll() is not None for p in started)


@pytest.mark.parametrize("where, params, extra", [
    ("[params]", "SQ_CTRL_MODE = 2", ""),
    ("[[change]] 0", "", "[[change]]\nat_item = 1\nparams = { SQ_CTRL_MODE = 1 }\n"),
])
def test_a_scenario_that_sets_the_mode_itself_conflicts_with_a_campaign_s_modes(tmp_path, where, params, extra):
    path = write_scenario(tmp_path, params=params, extra=extra)
    check_scenario(path, mode_set_by_campaign=False)
    with pytest.raises(ScenarioError) as raised:
        check_scenario(path, mode_set_by_campaign=True)
    assert str(raised.value) == (f"{path}: {where} sets SQ_CTRL_MODE itself: leave `modes` out of the campaign, "
                                 f"or use a scenario that does not")


def test_check_scenario_passes_a_scenario_without_the_mode_and_names_a_bad_key(tmp_path):
    check_scenario(write_scenario(tmp_path), mode_set_by_campaign=True)
    bad = write_scenario(tmp_path, extra="speed = 3", name="bad")
    with pytest.raises(ScenarioError, match=r"bad.toml: unknown key\(s\) speed"):
        check_scenario(bad, mode_set_by_campaign=False)
