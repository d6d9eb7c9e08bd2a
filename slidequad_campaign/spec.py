"""The campaign file (TOML): what to fly, in which modes, on which seeds, over which parameters.

    name = "figure-eight, 200 seeds per mode"
    scenario = "paper:figure8"          # "paper:waypoints", or a `slidequad-gcs test` scenario file
    modes = ["conventional", "arm_only", "combined"]     # default: all three
    seeds = { first = 1, count = 200 }  # or a list: [1, 2, 3]

    [options]                           # the scenario's own settings (OPTIONS below)
    noise_deg = 2.0

    [params]                            # parameters set for every run ...
    SIM_ARM_ZETA = 0.7
    SIM_ARM_WN = [5.0, 15.0, 45.0]      # ... a list is a sweep: one run per value

    # and, in a paper:waypoints campaign only, a fault: parameters set this long after arming
    # [fault]
    # at_s = 5.0
    # params = { SIM_MOT_FAIL = 2, SIM_MOT_LOSS = [0.0, 0.1, 0.2] }

Every list (in [params], [options] and [fault].params) is a swept dimension; the campaign is the
cross product of the modes, every swept dimension and the seeds. Parameter names and values are
checked against the emulator's table before anything runs, and unknown keys are errors: a typo
must not silently drop a sweep.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from firmware_sim.emulator_params import default_store
from slidequad_fc.messages import ControlMode
from slidequad_fc.params import ParamError

PAPER_FIGURE8 = "paper:figure8"
PAPER_WAYPOINTS = "paper:waypoints"
# option name -> (default, check) per kind of scenario; a scenario file's options drive its vehicle
OPTIONS = {
    PAPER_FIGURE8: {"noise_deg": 2.0, "laps": 2, "feed": "truth"},
    PAPER_WAYPOINTS: {"feed": "truth", "waypoint_timeout_s": 30.0},
    "file": {"speedup": 4.0, "timeout_s": 300.0},
}
FEEDS = ("truth", "ekf")
MODE_NAMES = tuple(mode.name.lower() for mode in ControlMode)
_TOP_KEYS = {"name", "description", "scenario", "modes", "seeds", "options", "params", "fault"}
_FAULT_KEYS = {"at_s", "params"}
MAX_RUNS = 1_000_000


class CampaignError(ValueError):
    """A campaign file that cannot be run as written; the message names the file and the key."""


@dataclass(frozen=True)
class Run:
    """One flight of a campaign: everything that decides it, and nothing else (so its id is stable)."""

    scenario: str                                  # PAPER_FIGURE8, PAPER_WAYPOINTS or a scenario file's path as
                                                   # the campaign file gives it (relative to that file)
    mode: str
    seed: int
    params: tuple[tuple[str, float], ...]          # set before the flight, sorted by name
    options: tuple[tuple[str, object], ...]        # the scenario's options, sorted by name
    fault_at_s: float | None = None
    fault_params: tuple[tuple[str, float], ...] = ()
    scenario_digest: str = ""                      # a scenario file's content hash: an edit makes new runs
    scenario_file: str = ""                        # where that file is on this machine (not part of the id)

    @property
    def run_id(self) -> str:
        text = json.dumps([self.scenario, self.scenario_digest, self.mode, self.seed, self.params, self.options,
                           self.fault_at_s, self.fault_params])
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def describe(self) -> dict:
        """The run's configuration as table columns (see docs/campaigns.md, "The results table")."""
        row = {"run_id": self.run_id, "scenario": self.scenario, "mode": self.mode, "seed": self.seed}
        row.update({f"param.{name}": value for name, value in self.params})
        row.update({f"option.{name}": value for name, value in self.options})
        if self.fault_at_s is not None:
            row["option.fault_at_s"] = self.fault_at_s
            row.update({f"option.fault.{name}": value for name, value in self.fault_params})
        return row


@dataclass
class Campaign:
    name: str
    path: Path
    scenario: str
    runs: list[Run] = field(default_factory=list)
    description: str = ""


def _number(where: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CampaignError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _unknown(where: str, table: dict, allowed) -> None:
    extra = sorted(set(table) - set(allowed))
    if extra:
        raise CampaignError(f"{where}: unknown key(s) {', '.join(extra)} (allowed: {', '.join(sorted(allowed))})")


def _values(where: str, value) -> list:
    """A swept dimension's values (a list) or a fixed value (a one-element list)."""
    if isinstance(value, list):
        if not value:
            raise CampaignError(f"{where}: an empty list sweeps nothing")
        return value
    return [value]


def _param_values(where: str, table) -> dict[str, list[float]]:
    if not isinstance(table, dict):
        raise CampaignError(f"{where}: expected a table of NAME = value (or a list of values)")
    store = default_store()
    out = {}
    for raw_name, value in table.items():
        name = raw_name.upper()
        try:
            store.definition(name)
        except (KeyError, ParamError):
            raise CampaignError(f"{where}.{raw_name}: no such parameter") from None
        values = [_number(f"{where}.{raw_name}", v) for v in _values(f"{where}.{raw_name}", value)]
        for v in values:
            try:
                store.set(name, v)
            except ParamError as exc:
                raise CampaignError(f"{where}: {exc}") from None
        out[name] = values
    return out


def _option_values(where: str, kind: str, table) -> dict[str, list]:
    if not isinstance(table, dict):
        raise CampaignError(f"{where}: expected a table of option = value")
    defaults = OPTIONS[kind]
    _unknown(where, table, defaults)
    out = {name: [default] for name, default in defaults.items()}
    for name, value in table.items():
        values = _values(f"{where}.{name}", value)
        out[name] = [_option(f"{where}.{name}", name, v) for v in values]
    return out


def _option(where: str, name: str, value):
    if name == "feed":
        if value not in FEEDS:
            raise CampaignError(f"{where}: expected one of {', '.join(FEEDS)}, got {value!r}")
        return value
    if name == "laps":
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise CampaignError(f"{where}: expected a whole number of laps >= 1, got {value!r}")
        return value
    number = _number(where, value)
    if number < 0 or (name != "noise_deg" and number == 0):
        raise CampaignError(f"{where}: must be {'>= 0' if name == 'noise_deg' else 'positive'}, got {value!r}")
    return number


def _seeds(where: str, value) -> list[int]:
    if isinstance(value, dict):
        _unknown(where, value, {"first", "count"})
        first, count = value.get("first", 1), value.get("count")
        if any(isinstance(v, bool) or not isinstance(v, int) for v in (first, count)) or first < 0 or count < 1:
            raise CampaignError(f"{where}: expected {{ first = N >= 0, count = N >= 1 }}, got {value!r}")
        return list(range(first, first + count))
    if (isinstance(value, list) and value
            and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in value)):
        if len(set(value)) != len(value):
            raise CampaignError(f"{where}: a seed is listed twice")
        return value
    raise CampaignError(f"{where}: expected a list of seeds >= 0 or {{ first = 1, count = 200 }}, got {value!r}")


def _modes(where: str, value) -> list[str]:
    if not isinstance(value, list) or not value or any(m not in MODE_NAMES for m in value):
        raise CampaignError(f"{where}: expected a list of {', '.join(MODE_NAMES)}, got {value!r}")
    if len(set(value)) != len(value):
        raise CampaignError(f"{where}: a mode is listed twice")
    return value


SCENARIO_OWN_MODE = "scenario"  # the mode of a scenario file's runs when the file sets SQ_CTRL_MODE itself


def _scenario(path: Path, data: dict) -> tuple[str, str, str, bool]:
    """(the scenario as the runs name it, its kind for OPTIONS, its content digest, whether it sets
    the control mode itself)."""
    scenario = data.get("scenario")
    if not isinstance(scenario, str) or not scenario:
        raise CampaignError(f"{path}: 'scenario' is required: {PAPER_FIGURE8}, {PAPER_WAYPOINTS} or the path "
                            "of a slidequad-gcs test scenario file")
    if scenario in (PAPER_FIGURE8, PAPER_WAYPOINTS):
        return scenario, scenario, "", False
    if scenario.startswith("paper:"):
        raise CampaignError(f"{path}: scenario: no paper study {scenario!r} (there are {PAPER_FIGURE8} and "
                            f"{PAPER_WAYPOINTS})")
    from slidequad_campaign.scenario_runs import check_scenario
    from gcs_scripts.scenario import ScenarioError, load_scenario
    file = (path.parent / scenario).resolve()
    try:
        check_scenario(file, mode_set_by_campaign="modes" in data)
        test = load_scenario(file)
    except ScenarioError as exc:
        raise CampaignError(f"{path}: scenario: {exc}") from None
    sets_mode = "SQ_CTRL_MODE" in test.params or any("SQ_CTRL_MODE" in c.params for c in test.changes)
    return scenario, "file", hashlib.sha256(file.read_bytes()).hexdigest()[:16], sets_mode


def _fault(where: str, kind: str, table) -> tuple[list[float | None], dict[str, list[float]]]:
    if table is None:
        return [None], {}
    if kind != PAPER_WAYPOINTS:
        raise CampaignError(f"{where}: faults are injected in {PAPER_WAYPOINTS} runs only (a scenario file "
                            "changes parameters in flight with its own [[change]] tables)")
    if not isinstance(table, dict):
        raise CampaignError(f"{where}: expected a table with at_s and params")
    _unknown(where, table, _FAULT_KEYS)
    if "at_s" not in table or "params" not in table:
        raise CampaignError(f"{where}: both at_s (seconds after arming) and params are required")
    times = [_number(f"{where}.at_s", t) for t in _values(f"{where}.at_s", table["at_s"])]
    if any(t < 0 for t in times):
        raise CampaignError(f"{where}.at_s: must be >= 0 s after arming")
    return times, _param_values(f"{where}.params", table["params"])


def _product(dimensions: dict[str, list]) -> list[tuple[tuple[str, object], ...]]:
    names = sorted(dimensions)
    return [tuple(zip(names, combo)) for combo in itertools.product(*(dimensions[n] for n in names))]


def load_campaign(path) -> Campaign:
    """Parse and check `path`, and expand it to its runs (modes x sweeps x seeds, in that nesting)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise CampaignError(f"{path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(f"{path}: not valid TOML: {exc}") from None
    _unknown(str(path), data, _TOP_KEYS)
    scenario, kind, digest, sets_mode = _scenario(path, data)
    if "modes" in data:
        modes = _modes(f"{path}: modes", data["modes"])
    else:
        modes = [SCENARIO_OWN_MODE] if sets_mode else list(MODE_NAMES)
    if "seeds" not in data:
        raise CampaignError(f"{path}: 'seeds' is required (a list, or {{ first = 1, count = 200 }})")
    seeds = _seeds(f"{path}: seeds", data["seeds"])
    params = _param_values(f"{path}: [params]", data.get("params", {}))
    options = _option_values(f"{path}: [options]", kind, data.get("options", {}))
    fault_times, fault_params = _fault(f"{path}: [fault]", kind, data.get("fault"))
    count = len(modes) * len(seeds) * len(fault_times) * math.prod(
        len(v) for v in (*params.values(), *options.values(), *fault_params.values()))
    if count > MAX_RUNS:
        raise CampaignError(f"{path}: {count} runs is more than {MAX_RUNS}: split the campaign")
    scenario_file = str((path.parent / scenario).resolve()) if kind == "file" else ""
    runs = []
    for mode in modes:
        for param_set, option_set, fault_at_s, fault_set in itertools.product(
                _product(params), _product(options), fault_times, _product(fault_params)):
            for seed in seeds:
                runs.append(Run(scenario, mode, seed, param_set, option_set, fault_at_s,
                                fault_set if fault_at_s is not None else (), digest, scenario_file))
    return Campaign(name=str(data.get("name", path.stem)), path=path, scenario=scenario, runs=runs,
                    description=str(data.get("description", "")))
