"""Scripted mission tests: a small declarative TOML file, flown against a running vehicle, judged.

    name = "paper waypoints, combined control"
    mission = "../paper_waypoints.plan"    # .plan or .waypoints, relative to this file
    relocate = true                        # fly it from the vehicle's home (default false)
    land = true                            # land after the last item (default true)
    timeout_s = 180                        # seconds for the whole flight (wall; simulated under --stepped)

    [params]                               # set before arming, restored afterwards
    SQ_CTRL_MODE = 2

    [[change]]                             # in flight: when item 2 becomes current (or after_s = 5.0)
    at_item = 2
    params = { SQ_CTRL_MODE = 1 }

    [expect]
    reached = "all"                        # or a list of item indices (0 = the plan's first item)
    in_order = true
    closest_approach_m = 0.35              # every expected item came at least this close
    max_cross_track_m = 0.5                # off the planned path, from the first to the last item
    max_mission_time_s = 60                # vehicle time from the start to the last item
    max_arm_displacement_m = 0.05
    landed = true
    disarmed = true

Instead of a mission, a scenario may fly live control: `[[step]]` tables that stream offboard or
guided setpoints or the pilot's sticks for a while, each with its own `expect` (gcs_scripts/live_steps.py
says how); `name`, `description`, `timeout_s` and `[params]` mean the same there.

Unknown keys are errors (a typo must not silently drop an expectation). The report lists every
check with its expected and measured value; the test passes only if every check holds.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from gcs_scripts import live_steps
from gcs_scripts import mission_client as mc
from gcs_scripts import param_client
from gcs_scripts.gcs_clock import now_s
from gcs_scripts.junit_report import write_junit
from gcs_scripts.mission_flight import TRACK_RATES_HZ, MissionTracker, ParamChange, arm_and_start, fly, tracking
from gcs_scripts.plan_files import Plan, read_plan
from gcs_scripts.plan_geometry import POSITIONAL_COMMANDS, relocated

_TOP_KEYS = {"name", "description", "mission", "relocate", "land", "timeout_s", "params", "change", "expect", "step"}
_LIVE_KEYS = {"name", "description", "timeout_s", "params", "step"}
_EXPECT_KEYS = {"reached", "in_order", "closest_approach_m", "max_cross_track_m", "max_mission_time_s",
                "max_arm_displacement_m", "landed", "disarmed"}
_CHANGE_KEYS = {"at_item", "after_s", "params"}


class ScenarioError(ValueError):
    """A scenario file that cannot be run as written; the message names the file and the key."""


@dataclass
class Scenario:
    name: str
    path: Path
    plan: Plan | None  # None: a live-control scenario (`steps`)
    relocate: bool = False
    land: bool = True
    timeout_s: float = 180.0
    params: dict[str, float] = field(default_factory=dict)
    changes: list[ParamChange] = field(default_factory=list)
    expect: dict = field(default_factory=dict)
    steps: list[live_steps.Step] = field(default_factory=list)


def _number(where: str, value, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: expected a number, got {value!r}")
    if positive and value <= 0:
        raise ScenarioError(f"{where}: must be positive, got {value!r}")
    return float(value)


def _flag(where: str, value) -> bool:
    if not isinstance(value, bool):
        raise ScenarioError(f"{where}: expected true or false, got {value!r}")
    return value


def _params(where: str, table) -> dict[str, float]:
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: expected a table of NAME = value")
    out = {}
    for name, value in table.items():
        if not name.isascii() or not 0 < len(name) <= 16:
            raise ScenarioError(f"{where}.{name}: a parameter name is 1-16 ASCII characters")
        out[name.upper()] = _number(f"{where}.{name}", value)
    return out


def _unknown(where: str, table: dict, allowed: set[str]) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise ScenarioError(f"{where}: unknown key(s) {', '.join(extra)} (allowed: {', '.join(sorted(allowed))})")


def load_scenario(path) -> Scenario:
    """Parse and check `path`; the mission file it names is read and checked too."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ScenarioError(f"{path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    _unknown(str(path), data, _TOP_KEYS)
    if "step" in data:
        return _live_scenario(path, data)
    if "mission" not in data or not isinstance(data["mission"], str):
        raise ScenarioError(f"{path}: 'mission' (the path of a .plan or .waypoints file) is required")
    try:
        plan = read_plan(path.parent / data["mission"])
    except (OSError, ValueError) as exc:
        raise ScenarioError(f"{path}: mission: {exc}") from None
    expect = data.get("expect", {})
    if not isinstance(expect, dict):
        raise ScenarioError(f"{path}: [expect] must be a table")
    _unknown(f"{path}: [expect]", expect, _EXPECT_KEYS)
    positional = [i for i, item in enumerate(plan.items) if item.command in POSITIONAL_COMMANDS]
    checked = _expectations(f"{path}: expect", expect, positional)
    changes = []
    for n, entry in enumerate(data.get("change", [])):
        where = f"{path}: change[{n}]"
        if not isinstance(entry, dict):
            raise ScenarioError(f"{where}: must be a table")
        _unknown(where, entry, _CHANGE_KEYS)
        if ("at_item" in entry) == ("after_s" in entry):
            raise ScenarioError(f"{where}: give exactly one of at_item or after_s")
        at_item = entry.get("at_item")
        if at_item is not None and (isinstance(at_item, bool) or not isinstance(at_item, int)
                                    or not 0 <= at_item < len(plan.items)):
            raise ScenarioError(f"{where}.at_item: expected an item index 0..{len(plan.items) - 1}, got {at_item!r}")
        after_s = _number(f"{where}.after_s", entry["after_s"]) if "after_s" in entry else None
        if "params" not in entry:
            raise ScenarioError(f"{where}: 'params' is required")
        changes.append(ParamChange(_params(f"{where}.params", entry["params"]), at_item, after_s))
    return Scenario(name=str(data.get("name", path.stem)), path=path, plan=plan,
                    relocate=_flag(f"{path}: relocate", data.get("relocate", False)),
                    land=_flag(f"{path}: land", data.get("land", True)),
                    timeout_s=_number(f"{path}: timeout_s", data.get("timeout_s", 180.0), positive=True),
                    params=_params(f"{path}: params", data.get("params", {})), changes=changes, expect=checked)


def _live_scenario(path: Path, data: dict) -> Scenario:
    if "mission" in data:
        raise ScenarioError(f"{path}: give a mission or [[step]] tables, not both")
    _unknown(f"{path} (a [[step]] scenario)", data, _LIVE_KEYS)
    try:
        steps = live_steps.parse_steps(str(path), data["step"])
    except live_steps.StepError as exc:
        raise ScenarioError(str(exc)) from None
    return Scenario(name=str(data.get("name", path.stem)), path=path, plan=None, steps=steps,
                    timeout_s=_number(f"{path}: timeout_s", data.get("timeout_s", 180.0), positive=True),
                    params=_params(f"{path}: params", data.get("params", {})))


def _expectations(where: str, expect: dict, positional: list[int]) -> dict:
    """Checked expectations; `reached` may only name items with a position (only those are reported
    reached by the vehicle)."""
    out = {}
    for key, value in expect.items():
        if key == "reached":
            if value == "all":
                out[key] = value
            elif isinstance(value, list) and value and all(isinstance(i, int) and not isinstance(i, bool)
                                                           and i in positional for i in value):
                out[key] = sorted(set(value))
            else:
                raise ScenarioError(f"{where}.reached: expected \"all\" or a list of the indices of items "
                                    f"with a position {positional}, got {value!r}")
        elif key in ("in_order", "landed", "disarmed"):
            out[key] = _flag(f"{where}.{key}", value)
        else:
            out[key] = _number(f"{where}.{key}", value, positive=True)
    return out


def _check(name: str, expected, measured, passed: bool) -> dict:
    return {"check": name, "expected": expected, "measured": measured, "passed": bool(passed)}


def evaluate(expect: dict, flight: dict, tracker: MissionTracker) -> list[dict]:
    """One entry per expectation (and per in-flight parameter change): expected, measured, passed."""
    wanted = list(tracker.positional) if expect.get("reached", "all") == "all" else expect["reached"]
    checks = [_check("reached", wanted, flight["reached"], all(i in flight["reached"] for i in wanted))]
    if expect.get("in_order", True):
        checks.append(_check("in_order", True, flight["in_order"], flight["in_order"]))
    if "closest_approach_m" in expect:
        approaches = [flight["items"][i]["closest_approach_m"] for i in wanted]
        worst = max((math.inf if a is None else a for a in approaches), default=0.0)
        checks.append(_check("closest_approach_m", expect["closest_approach_m"], _finite(worst),
                             worst <= expect["closest_approach_m"]))
    for key, measured_key in (("max_cross_track_m", "max_cross_track_m"), ("max_mission_time_s", "mission_time_s"),
                              ("max_arm_displacement_m", "max_arm_displacement_m")):
        if key in expect:
            measured = flight[measured_key]
            checks.append(_check(key, expect[key], measured, measured is not None and measured <= expect[key]))
    for key in ("landed", "disarmed"):
        if key in expect or tracker.land_at_end or tracker.ends_on_ground:
            wanted_flag = expect.get(key, True)
            checks.append(_check(key, wanted_flag, flight[key], flight[key] == wanted_flag))
    for change in tracker.changes:
        for name, value in change.params.items():
            holds = change.results.get(name)
            checks.append(_check(f"param {name} set in flight", value, holds,
                                 holds is not None and math.isclose(holds, value, rel_tol=1e-6, abs_tol=1e-6)))
    return checks


def _finite(value: float):
    return value if math.isfinite(value) else None


def run(master, scenario: Scenario, out_dir: Path, progress: bool = True, plots: bool = True) -> dict:
    """Fly `scenario` on the connection's target vehicle; write report.json, its JUnit XML twin
    report.xml (`junit_report`) and the plots in `out_dir`."""
    started = now_s(master)
    out_dir.mkdir(parents=True, exist_ok=True)
    report = {"scenario": scenario.name, "file": str(scenario.path), "vehicle": master.target_system,
              "passed": False, "checks": [], "error": None}
    restore: dict[str, float] = {}
    types: dict[str, int] = {}  # MAV_PARAM_TYPE of each parameter the scenario sets
    tracker = None
    try:
        mc.wait_armable(master, timeout_s=60.0)
        if scenario.steps:
            _set_params(master, scenario.params, restore, types)
            _run_steps(master, scenario, report)
        else:
            origin, home = mc.local_origin(master), mc.home_position(master)
            plan = relocated(scenario.plan, home) if scenario.relocate else scenario.plan
            names = set(scenario.params) | {n for c in scenario.changes for n in c.params}
            before = {name: param_client.get(master, name) for name in sorted(names)}
            types = {name: param.type for name, param in before.items()}
            restore = {name: param.value for name, param in before.items()}
            for name, value in scenario.params.items():
                param_client.set(master, name, value, param_type=types[name])
            mc.upload_plan(master, plan)
            first_seq = 1 if mc.item_zero_is_home(master) else 0
            mc.set_message_rates(master, TRACK_RATES_HZ)
            tracker = MissionTracker(master, master.target_system, list(plan.items), origin, home[2], first_seq,
                                     scenario.land, scenario.changes, types)
            with tracking(master, [tracker]):
                arm_and_start(master, [tracker])
                try:
                    fly(master, [tracker], scenario.timeout_s, progress)
                except mc.GcsError as exc:
                    report["error"] = str(exc)
            flight = tracker.report()
            report["flight"] = flight
            report["checks"] = evaluate(scenario.expect, flight, tracker)
            report["passed"] = report["error"] is None and all(c["passed"] for c in report["checks"])
    except (mc.GcsError, ValueError) as exc:
        report["error"] = str(exc)
    finally:
        _restore(master, restore, types, report)
    if plots and tracker is not None and tracker.samples:
        report["plots"] = [str(p) for p in _plots(out_dir, scenario, tracker)]
    (out_dir / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    write_junit(report, out_dir, now_s(master) - started)
    return report


def _set_params(master, params: dict[str, float], restore: dict[str, float], types: dict[str, int]) -> None:
    """Note each parameter's value (in `restore`) and type (in `types`), then set them all."""
    for name in sorted(params):
        param = param_client.get(master, name)
        restore[name], types[name] = param.value, param.type
    for name, value in params.items():
        param_client.set(master, name, value, param_type=types[name])


def _run_steps(master, scenario: Scenario, report: dict) -> None:
    """Fly the live-control steps and judge them into `report`."""
    home = mc.home_position(master)
    mc.set_message_rates(master, live_steps.TELEMETRY_RATES_HZ)
    runner = live_steps.StepRunner(master, mc.autopilot_type(master), home[2], now_s(master) + scenario.timeout_s)
    records = runner.run(scenario.steps)
    report["steps"] = records
    report["setpoints_sent"] = runner.sent
    errors = [f"step {r['step']} ({r['type']}): {r['error']}" for r in records if r["error"]]
    report["error"] = errors[0] if errors else None
    report["checks"] = live_steps.step_checks(scenario.steps, records)
    report["passed"] = report["error"] is None and all(c["passed"] for c in report["checks"])


def _restore(master, restore: dict[str, float], types: dict[str, int], report: dict) -> None:
    for name, value in restore.items():
        try:
            param_client.set(master, name, value, param_type=types[name])
        except mc.GcsError as exc:
            report.setdefault("warnings", []).append(f"could not restore {name}: {exc}")


def _plots(out_dir: Path, scenario: Scenario, tracker: MissionTracker) -> list[Path]:
    from gcs_scripts.track_plots import plot_mission_track
    return plot_mission_track(out_dir, tracker.planned_ned_m(), tracker.trace(), tracker.reached_s,
                              f"{scenario.name} (vehicle {tracker.sysid})", waypoint_seqs=tracker.positional)


def summary_lines(report: dict) -> list[str]:
    """The report as a person reads it: one line per check, then the verdict."""
    lines = [f"scenario: {report['scenario']} on vehicle {report['vehicle']}"]
    for check in report["checks"]:
        mark = "PASS" if check["passed"] else "FAIL"
        lines.append(f"  {mark} {check['check']}: measured {check['measured']}, expected {check['expected']}")
    if report["error"]:
        lines.append(f"  ERROR {report['error']}")
    lines.append("PASSED" if report["passed"] else "FAILED")
    return lines
