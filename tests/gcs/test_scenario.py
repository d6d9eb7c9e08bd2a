"""Scenario files: every example loads; mistakes are named; expectations are judged as written."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs_scripts import scenario
from gcs_scripts.mission_flight import ParamChange

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.parametrize("path", sorted((EXAMPLES / "scenarios").glob("*.toml")), ids=lambda p: p.stem)
def test_every_example_scenario_loads_with_its_mission_or_its_live_control_steps(path):
    loaded = scenario.load_scenario(path)
    if loaded.plan is None:
        assert loaded.steps and all(step.expect for step in loaded.steps)
    else:
        assert loaded.plan.items and loaded.expect


def write(tmp_path, text: str) -> Path:
    (tmp_path / "m.plan").write_text((EXAMPLES / "figure_eight.plan").read_text())
    path = tmp_path / "s.toml"
    path.write_text('mission = "m.plan"\n' + text)
    return path


@pytest.mark.parametrize("text, named", [
    ("[expect]\nmax_crosstrack_m = 1\n", "unknown key(s) max_crosstrack_m"),
    ("speed = 3\n", "unknown key(s) speed"),
    ("[expect]\nreached = [0]\n", "reached"),                  # item 0 is DO_CHANGE_SPEED: never "reached"
    ("[expect]\nreached = [99]\n", "reached"),
    ("[expect]\nlanded = 1\n", "expect.landed: expected true or false"),
    ("[expect]\nmax_cross_track_m = -1\n", "must be positive"),
    ("[[change]]\nat_item = 2\nafter_s = 3\nparams = {A = 1}\n", "exactly one of at_item or after_s"),
    ("[[change]]\nat_item = 2\n", "'params' is required"),
    ("[params]\nSQ_CTRL_MODE = \"two\"\n", "params.SQ_CTRL_MODE: expected a number"),
    ("[params]\nA_NAME_LONGER_THAN_16 = 1\n", "1-16 ASCII characters"),
    ("timeout_s = 0\n", "timeout_s: must be positive"),
    ("[expect\n", "not valid TOML"),
])
def test_a_mistake_is_named(tmp_path, text, named):
    with pytest.raises(scenario.ScenarioError) as raised:
        scenario.load_scenario(write(tmp_path, text))
    assert named in str(raised.value) and "s.toml" in str(raised.value)


def test_a_missing_or_broken_mission_file_is_named(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('mission = "nowhere.plan"\n')
    with pytest.raises(scenario.ScenarioError, match="mission"):
        scenario.load_scenario(path)


class FakeTracker:
    positional = [1, 2]
    land_at_end, ends_on_ground = True, False

    def __init__(self, changes=()):
        self.changes = list(changes)


def flight(**overrides) -> dict:
    base = {"items": [{"closest_approach_m": None}, {"closest_approach_m": 0.1}, {"closest_approach_m": 0.2}],
            "reached": [1, 2], "in_order": True, "max_cross_track_m": 0.3, "mission_time_s": 12.0,
            "max_arm_displacement_m": 0.05, "landed": True, "disarmed": True}
    return base | overrides


def verdicts(checks) -> dict:
    return {c["check"]: c["passed"] for c in checks}


def test_evaluate_judges_each_expectation_with_its_measured_value():
    expect = {"reached": "all", "closest_approach_m": 0.15, "max_cross_track_m": 0.5, "max_mission_time_s": 10.0}
    checks = scenario.evaluate(expect, flight(), FakeTracker())
    assert verdicts(checks) == {"reached": True, "in_order": True, "closest_approach_m": False,
                                "max_cross_track_m": True, "max_mission_time_s": False, "landed": True,
                                "disarmed": True}
    approach = next(c for c in checks if c["check"] == "closest_approach_m")
    assert approach["measured"] == 0.2 and approach["expected"] == 0.15


def test_an_item_never_approached_fails_the_approach_check_and_a_missed_item_the_reached_check():
    never = flight(items=[{"closest_approach_m": None}, {"closest_approach_m": None}, {"closest_approach_m": 0.1}],
                   reached=[2])
    checks = verdicts(scenario.evaluate({"reached": "all", "closest_approach_m": 1.0}, never, FakeTracker()))
    assert checks["reached"] is False and checks["closest_approach_m"] is False


def test_an_in_flight_change_passes_only_if_the_vehicle_holds_the_value():
    held, refused = ParamChange({"SQ_CTRL_MODE": 1.0}, at_item=1), ParamChange({"MPC_XY_P": 50.0}, at_item=1)
    held.results, refused.results = {"SQ_CTRL_MODE": 1.0}, {"MPC_XY_P": 2.0}
    checks = verdicts(scenario.evaluate({}, flight(), FakeTracker([held, refused])))
    assert checks["param SQ_CTRL_MODE set in flight"] is True
    assert checks["param MPC_XY_P set in flight"] is False
