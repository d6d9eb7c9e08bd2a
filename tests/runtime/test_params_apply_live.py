"""Every parameter either applies live or is marked as read at the next start (`reboot_required`).

Live, through the firmware (the parameter_update path, firmware_sim/runtime/firmware.py): two
vehicles run the same seed in lockstep; on one, the parameter is set to another valid value after
WARM_S; APPLY_S later the state of everything the firmware owns (owners, their derived tunables,
the plant behind the HAL, the bus) must differ from the other vehicle's. Both runs are
deterministic, so a parameter nothing re-reads leaves the two identical, and the test names it.
The state compared leaves out the store itself, whole copies of its values, and the
parameter_update bookkeeping, which differ whenever anything is set, whoever reads it. A parameter
of the ArduCopter rules only (GUID_TIMEOUT) is looked for in an ArduCopter firmware too; one that
acts only with another set (SIM_MOT_LOSS needs a SIM_MOT_FAIL rotor) is tried with it (`COMPANIONS`).

Live outside the firmware: the readers on the MAVLink side and the onboard log, which read the store
when they act (the sticks' and mode switch's server, the GCS presence, the log rule, the failure
injection's switch). The same two-run comparison, on what each does with one script of input.

Start-time: each is marked, the parameter metadata says rebootRequired, and a PARAM_SET of it gets
the STATUSTEXT saying so.
"""

from __future__ import annotations

import enum
import math
import struct
from collections import deque

import numpy as np
import pytest

from firmware_sim.emulator_params import ALL_PARAMS, default_store
from firmware_sim.runtime.bus import Bus, Subscription
from firmware_sim.runtime.firmware import BASE_RATE_HZ, Firmware
from firmware_sim.runtime.pacing import LOCKSTEP
from firmware_sim.runtime.plant_runner import make_plant_runner
from firmware_sim.runtime.scheduler import Scheduler
from firmware_sim.sim.hal import Hal
from firmware_sim.sim.plant import Plant, PlantConfig
from firmware_sim.sitl import DEFAULT_HOME
from slidequad_fc.airframe import Airframe
from slidequad_fc.messages import ParameterUpdate
from slidequad_fc.mission_items import MissionStore
from slidequad_fc.params import ParamDef, ParamKind, ParamStore

SEED = 3
WARM_S = 1.0    # the estimator aligned, the GPS and the baro calibrated into their first samples
APPLY_S = 0.2   # every task of the table has run at least once since the set (the slowest: 10 Hz)
LEAF_TYPES = (bool, int, str, bytes, type(None))
PARAM_NAMES = frozenset(d.name for d in ALL_PARAMS)
PROJECT_PACKAGES = ("slidequad_fc", "firmware_sim")
SKIPPED_ATTRIBUTES = {"_param_generation"}  # the firmware's own count of the store's changes


# where the generic other value means the same as the default
OTHER_VALUES = {"FLW_TGT_ALT_M": 2}  # 1, above the terrain, is 0, above home, over the flat world


def another_value(definition: ParamDef) -> float:
    """A valid value other than the default, a quarter of the way to the farther bound (for an
    integer, the next one), or the one OTHER_VALUES names."""
    if definition.name in OTHER_VALUES:
        return OTHER_VALUES[definition.name]
    low, high, default = definition.min_value, definition.max_value, definition.default
    if definition.kind is ParamKind.INT32:
        return default + 1 if default + 1 <= high else default - 1
    if high - default >= default - low:
        return default + 0.25 * (high - default)
    return default - 0.25 * (default - low)


def state_of(root) -> dict[str, object]:
    """Every leaf value reachable from `root` by attribute, item and element, by path (first path
    to a shared object only) through the project's objects and the builtin containers; callables left
    out, as are the parameter store
    and the parameter_update topic's messages and subscriptions (see the module notes)."""
    leaves: dict[str, object] = {}
    seen: set[int] = set()
    stack = [("firmware", root)]
    while stack:
        path, value = stack.pop()
        if isinstance(value, float):
            leaves[path] = struct.pack("<d", value)  # NaN equal to NaN, -0.0 apart from 0.0
            continue
        if isinstance(value, enum.Enum) or isinstance(value, LEAF_TYPES):
            leaves[path] = value
            continue
        if isinstance(value, np.ndarray):
            leaves[path] = (value.dtype.str, value.shape, value.tobytes())
            continue
        if id(value) in seen or callable(value) or isinstance(value, (ParamStore, ParameterUpdate, Subscription)):
            continue
        seen.add(id(value))
        if isinstance(value, dict):
            if value.keys() >= PARAM_NAMES:  # a copy of the whole store: it differs whatever is set
                continue
            items = [(f"{path}[{key!r}]", item) for key, item in value.items()
                     if not (isinstance(value, dict) and key == "parameter_update")]
        elif isinstance(value, (list, tuple, deque, set, frozenset)):
            elements = sorted(value, key=repr) if isinstance(value, (set, frozenset)) else value
            items = [(f"{path}[{i}]", item) for i, item in enumerate(elements)]
        elif not type(value).__module__.startswith(PROJECT_PACKAGES):
            continue  # a library's object (a lock, a random generator): not the project's state
        else:
            names = list(getattr(value, "__dict__", {}))
            for cls in type(value).__mro__:
                names.extend(slot for slot in getattr(cls, "__slots__", ()) if slot not in names)
            items = [(f"{path}.{name}", getattr(value, name)) for name in names
                     if name not in SKIPPED_ATTRIBUTES and not name.startswith("__") and hasattr(value, name)]
            if isinstance(value, Bus):
                items = [(p, v) for p, v in items if not p.endswith("._generation")]
        stack.extend(reversed(items))
    return leaves


def run(name: str | None = None, value: float = math.nan, arducopter: bool = False) -> dict[str, object]:
    """The firmware's state APPLY_S after `name` was set to `value` at WARM_S (None: nothing set);
    any companion of `name` is set in both runs from the start."""
    store = default_store()
    for companion, companion_value in COMPANIONS.get(name, {}).items():
        store.set(companion, companion_value)
    airframe = Airframe.from_geometry()
    hal = Hal(Plant(PlantConfig.from_params(store.values(), airframe=airframe)))
    runner = make_plant_runner(hal, LOCKSTEP)
    firmware = Firmware(store, hal, DEFAULT_HOME, SEED, airframe, MissionStore(),
                        first_item_seq=1 if arducopter else 0, arducopter=arducopter)
    runner.start()
    try:
        scheduler = Scheduler(firmware.tasks(), BASE_RATE_HZ, runner.clock)
        scheduler.run(scheduler.start_us + round(WARM_S * 1e6))
        if name is not None:
            store.set(name, value)
        scheduler.run(runner.clock.now_us() + round(APPLY_S * 1e6))
        return state_of(firmware)
    finally:
        runner.stop()


# parameters that act only with another one set: (another's value) in both runs
COMPANIONS = {"SIM_MOT_LOSS": {"SIM_MOT_FAIL": 1}, "SIM_MOT_FAIL": {"SIM_MOT_LOSS": 0.5}}


@pytest.fixture(scope="module")
def references() -> dict[tuple, dict[str, object]]:
    """The reference run of each rule set and companion setting, made once."""
    return {}


def reference(references, name: str | None, arducopter: bool) -> dict[str, object]:
    """The run to compare `name`'s with: nothing set, but `name`'s companions (`name` set to its default)."""
    companions = COMPANIONS.get(name, {})
    key = (tuple(companions.items()), arducopter)
    if key not in references:
        references[key] = run(name, default_store().get(name), arducopter) if companions else run(arducopter=arducopter)
    return references[key]


def differences(a: dict[str, object], b: dict[str, object]) -> list[str]:
    return sorted(path for path in a.keys() | b.keys() if a.get(path, a) != b.get(path, b))


def test_the_probe_sees_nothing_between_two_identical_runs_and_a_change_where_it_is(references):
    # GIVEN the same seed twice THEN the same state to the last bit (the probe cannot fail by noise)
    assert run() == reference(references, None, False)
    # AND a gain the cascade re-reads shows up in its derived state, named
    changed = differences(reference(references, None, False), run("MC_ROLL_P", 0.3))
    assert any(path.startswith("firmware.cascade.") for path in changed)


EXTERNAL = {"SYSID_MYGCS", "RC_OVERRIDE_TIME", "FLTMODE_CH", *(f"FLTMODE{n}" for n in range(1, 7)),
            "RCMAP_ROLL", "RCMAP_PITCH", "RCMAP_THROTTLE", "RCMAP_YAW", "FS_THR_VALUE", "RC_FS_TIMEOUT",
            "COM_DL_LOSS_T", "SYS_FAILURE_EN", "SDLOG_MODE", "LOG_DISARMED"}
FIRMWARE_LIVE = [d for d in ALL_PARAMS if not d.reboot_required and d.name not in EXTERNAL]


@pytest.mark.parametrize("definition", FIRMWARE_LIVE, ids=lambda d: d.name)
def test_a_live_parameter_set_on_a_running_vehicle_changes_the_firmware(definition, references):
    value = another_value(definition)
    assert value != definition.default
    for arducopter in (False, True):
        if differences(reference(references, definition.name, arducopter), run(definition.name, value, arducopter)):
            return
    pytest.fail(f"{definition.name} set to {value:g} on a running vehicle changed nothing: "
                "apply it live or mark it reboot_required")
