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

A sample also by its behaviour: the battery's load and the baro's noise, set in flight, are on the
bus at the next samples.

Start-time: each is marked, the parameter metadata says rebootRequired, and a PARAM_SET of it gets
the STATUSTEXT saying so.

What the probe cannot tell: a value an owner keeps but uses only at some later event (a mode's
tunable, used when the mode is next entered) counts as applied, which it is, for that event; one
used only at an event that never comes again after start must be marked by hand (EKF_ATT_INIT:
the filter aligns once).
"""

from __future__ import annotations

import enum
import json
import math
import struct
from collections import deque
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.emulator_params import ALL_PARAMS, default_store
from firmware_sim.logs.onboard_log import OnboardLog
from firmware_sim.mavlink.component_metadata import PARAMETERS_PATH, ComponentMetadata
from firmware_sim.mavlink.gcs_presence import GcsPresence
from firmware_sim.mavlink.manual_control import ManualControlServer
from firmware_sim.mavlink.params import WIRE_TYPES, ParamServer, int32_as_float_bytes
from firmware_sim.runtime.bus import Bus, Subscription
from firmware_sim.runtime.firmware import BASE_RATE_HZ, Firmware
from firmware_sim.runtime.log_store import DATAFLASH, ULOG, LogStore
from firmware_sim.runtime.pacing import LOCKSTEP
from firmware_sim.runtime.plant_runner import make_plant_runner
from firmware_sim.runtime.scheduler import Scheduler
from firmware_sim.sim.fault_injection import Unit
from firmware_sim.sim.hal import Hal
from firmware_sim.sim.plant import Plant, PlantConfig
from firmware_sim.sim.sensors import Injected
from firmware_sim.sitl import DEFAULT_HOME, Sitl, SitlConfig
from slidequad_fc.airframe import Airframe
from slidequad_fc.atmosphere import pressure_from_altitude_pa
from slidequad_fc.messages import ParameterUpdate
from slidequad_fc.mission_items import MissionStore
from slidequad_fc.params import ParamDef, ParamKind, ParamStore

SEED = 3
KEEP = 0xFFFF  # RC_CHANNELS_OVERRIDE: this channel as it is
WARM_S = 1.0    # the estimator aligned and fusing, the GPS delivering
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
    """Every leaf value reachable from `root` by attribute, item and element, by path (the first path
    to a shared object only), through the project's objects and the builtin containers. Callables
    are left out, as are the parameter store, whole copies of its values, the parameter_update
    topic's messages, the subscriptions and the bus's generation counts (see the module notes)."""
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
            items = [(f"{path}[{key!r}]", item) for key, item in value.items() if key != "parameter_update"]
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


_ABSENT = object()


def differences(a: dict[str, object], b: dict[str, object]) -> list[str]:
    """The paths whose leaf differs between two states, or that only one has."""
    return sorted(path for path in a.keys() | b.keys() if a.get(path, _ABSENT) != b.get(path, _ABSENT))


def test_the_probe_sees_nothing_between_two_identical_runs_and_a_change_where_it_is(references):
    # GIVEN the same seed twice THEN the same state to the last bit (the probe cannot fail by noise)
    assert run() == reference(references, None, False)
    # AND a gain the cascade re-reads shows up in its derived state, named
    changed = differences(reference(references, None, False), run("MC_ROLL_P", 0.3))
    assert any(path.startswith("firmware.cascade.") for path in changed)


# ------------------------------------------------------------------ live outside the firmware
def _parsed(message, src: int = 255):
    """`message` as the vehicle gets it: packed by a ground station `src` and parsed by pymavlink."""
    encoder = mavlink.MAVLink(None, srcSystem=src, srcComponent=mavlink.MAV_COMP_ID_MISSIONPLANNER)
    (decoded,) = mavlink.MAVLink(None).parse_buffer(message.pack(encoder))
    return decoded


def _sticks_server_run(store: ParamStore, name: str | None, value: float, tmp_path: Path) -> list:
    """ArduPilot's sticks and mode switch (MAVLink side) on one script: RC overrides from two ground
    stations (255, SYSID_MYGCS's default, and 254) on distinct channels, the switch through its six
    positions on channels 5 and 6, three frames at 975 us throttle, a silence of 4 s, a frame setting
    channel 1 only (the others kept: RC_OVERRIDE_TIME), a silence of 40 s.
    `name` is set to `value` after the first frame. Returns everything the server did, with times."""
    done: list = []
    sink = SimpleNamespace(manual_input=lambda now_us, sample, source: done.append(("input", now_us, sample)),
                           select_mode=lambda now_us, mode: done.append(("mode", now_us, mode)))
    server = ManualControlServer(1, 1, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, store, sink, lambda peer: 1,
                                 lambda severity, text, target: done.append(("text", severity, text)),
                                 lambda now_us, failing: done.append(("failsafe", now_us, failing)))

    def send(now_us: int, src: int, *pwm: int) -> None:
        message = mavlink.MAVLink_rc_channels_override_message(1, 0, *pwm, *([0] * (18 - len(pwm))))
        server.handle(_parsed(message, src), ("127.0.0.1", 14550), now_us)

    def idle(from_us: int, to_us: int) -> None:
        for now_us in range(from_us, to_us, 50_000):
            server.update(now_us)

    send(0, 255, 1100, 1200, 1300, 1400, 1100, 1900, 1500, 1500)
    if name is not None:
        store.set(name, value)
    switch = (1100, 1300, 1400, 1550, 1700, 1900)  # positions 1 to 6
    t = 100_000
    for k, pwm in enumerate(switch):
        send(t, 255, 1150 + 10 * k, 1250, 1350 + 10 * k, 1450, pwm, switch[-1 - k], 1500, 1500)
        send(t + 1000, 254, 1600, 1650 + 10 * k, 1700, 1750, switch[-1 - k], pwm, 1500, 1500)
        idle(t, t + 300_000)
        t += 300_000
    for k in range(3):  # between FS_THR_VALUE's default (975: not below) and the next (976: below)
        send(t + k * 20_000, 255, 1500, 1500, 975, 1500, 1100, 1100, 1500, 1500)
    idle(t, t + 100_000)
    send(t + 100_000, 255, 1500, 1500, 1500, 1500, 1100, 1100, 1500, 1500)
    idle(t + 100_000, t + 4_100_000)
    send(t + 4_100_000, 255, 1500, *[KEEP] * 7)  # the other channels as they were, unless their override expired
    idle(t + 4_100_000, t + 44_100_000)
    send(t + 44_100_000, 255, 1500, 1500, 1500, 1500, 1900, 1900, 1500, 1500)
    return done


def _gcs_presence_run(store: ParamStore, name: str | None, value: float, tmp_path: Path) -> list:
    """The GCS presence (MAVLink side): one heartbeat, then 100 s of receive ticks."""
    changes: list = []
    presence = GcsPresence(store, lambda lost: changes.append((now_us, lost)))
    heartbeat = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    presence.handle(heartbeat, None, 0)
    if name is not None:
        store.set(name, value)
    for now_us in range(0, 100_000_000, 100_000):
        presence.update(now_us)
    return changes


def _onboard_log_run(store: ParamStore, name: str | None, value: float, rule: str, tmp_path: Path) -> list:
    """The onboard log's rule (PX4's SDLOG_MODE or ArduPilot's LOG_DISARMED) on a disarmed vehicle."""
    opened: list = []
    tmp_path.mkdir()
    firmware = SimpleNamespace(store=store, armed=False, event_listeners=[])
    session = SimpleNamespace(text=lambda *a: None, sample=lambda now_us: None, param=lambda *a: None,
                              close=lambda: opened.append("closed"))
    log = OnboardLog(LogStore(tmp_path, ULOG if rule == "px4" else DATAFLASH), tmp_path, firmware, rule,
                     lambda path, now_us, params: opened.append(("opened", now_us)) or session, 0)
    log(0)
    if name is not None:
        store.set(name, value)
    for now_us in range(20_000, 1_000_000, 20_000):
        log(now_us)
    return opened


def _failure_injection_run(store: ParamStore, name: str | None, value: float, tmp_path: Path) -> list:
    """MAV_CMD_INJECT_FAILURE's answers (the switch is read at the request, as PX4's link does)."""
    airframe = Airframe.from_geometry()
    hal = Hal(Plant(PlantConfig.from_params(store.values(), airframe=airframe)))
    firmware = Firmware(store, hal, DEFAULT_HOME, SEED, airframe, MissionStore())
    answers = [firmware.inject_failure(Unit.GPS, Injected.OFF, 0)]
    if name is not None:
        store.set(name, value)
    answers.append(firmware.inject_failure(Unit.GPS, Injected.OK, 0))
    return answers


EXTERNAL_PROBES = {
    **dict.fromkeys(("SYSID_MYGCS", "RC_OVERRIDE_TIME", "FLTMODE_CH", *(f"FLTMODE{n}" for n in range(1, 7)),
                     "RCMAP_ROLL", "RCMAP_PITCH", "RCMAP_THROTTLE", "RCMAP_YAW", "FS_THR_VALUE", "RC_FS_TIMEOUT"),
                    _sticks_server_run),
    "COM_DL_LOSS_T": _gcs_presence_run,
    "SYS_FAILURE_EN": _failure_injection_run,
    "SDLOG_MODE": lambda store, name, value, tmp_path: _onboard_log_run(store, name, value, "px4", tmp_path),
    "LOG_DISARMED": lambda store, name, value, tmp_path: _onboard_log_run(store, name, value, "ardupilot", tmp_path),
}


@pytest.mark.parametrize("name", sorted(EXTERNAL_PROBES))
def test_a_live_parameter_read_outside_the_firmware_changes_what_its_reader_does(name, tmp_path):
    probe = EXTERNAL_PROBES[name]
    definition = default_store().definition(name)
    assert not definition.reboot_required
    value = another_value(definition)
    before = probe(default_store(), None, math.nan, tmp_path / "before")
    assert probe(default_store(), None, math.nan, tmp_path / "again") == before  # the probe is deterministic
    assert probe(default_store(), name, value, tmp_path / "after") != before, \
        f"{name} set to {value:g} after its reader started changed nothing: read it live or mark it reboot_required"


FIRMWARE_LIVE = [d for d in ALL_PARAMS if not d.reboot_required and d.name not in EXTERNAL_PROBES]


@pytest.mark.parametrize("definition", FIRMWARE_LIVE, ids=lambda d: d.name)
def test_a_live_parameter_set_on_a_running_vehicle_changes_the_firmware(definition, references):
    value = another_value(definition)
    assert value != definition.default
    for arducopter in (False, True):
        if differences(reference(references, definition.name, arducopter), run(definition.name, value, arducopter)):
            return
    pytest.fail(f"{definition.name} set to {value:g} on a running vehicle changed nothing: "
                "apply it live or mark it reboot_required")


# ------------------------------------------------------------------ a sample, by behaviour
def test_set_in_flight_the_battery_load_and_the_baro_noise_change_what_the_bus_carries():
    sitl = Sitl(SitlConfig(timing=LOCKSTEP, seed=SEED))
    try:
        sitl.run_for(WARM_S)
        bus = sitl.firmware.bus
        # GIVEN disarmed: the rotors stopped, the pack feeds the avionics alone, the baro is noisy
        assert bus.latest("battery").current_a == 0.5
        assert _baro_error_pa(sitl) != 0.0
        # WHEN the avionics load and the baro noise are set on the running vehicle
        sitl.store.set("SIM_BAT_IDLE_A", 2.0)
        sitl.store.set("SIM_BARO_NOISE", 0.0)
        sitl.run_for(APPLY_S)
        # THEN the next samples carry them: 2 A drawn, the ISA pressure of the true altitude exactly
        assert bus.latest("battery").current_a == 2.0
        assert _baro_error_pa(sitl) == pytest.approx(0.0, abs=1e-6)
    finally:
        sitl.close()


def _baro_error_pa(sitl: Sitl) -> float:
    """The baro on the bus less the standard atmosphere at the true altitude (on the ground: the
    same at the baro's sample and the latest truth)."""
    firmware = sitl.firmware
    baro = firmware.bus.latest("sensor_baro")
    true_alt_m = firmware.origin.alt_m - firmware.latest_truth.state.position_ned_m[2]
    return baro.pressure_pa - pressure_from_altitude_pa(true_alt_m)


# ------------------------------------------------------------------ start-time
START_TIME = [d for d in ALL_PARAMS if d.reboot_required]


def test_the_start_time_parameters_are_the_physical_vehicle_and_the_state_at_turn_on():
    # the plant's physics, the battery pack fitted, the sensors' turn-on biases, the covariance the
    # estimator aligns with after boot: nothing else
    assert {d.name for d in START_TIME} == {
        "SIM_KF", "SIM_KM", "SIM_MOT_TAU", "SIM_MOT_WMIN", "SIM_MOT_WMAX", "SIM_ARM_WN", "SIM_ARM_ZETA",
        "SIM_ARM_STROKE", "SIM_ARM_VMAX", "SIM_MOVING_MASS", "SIM_BAT_CELLS", "SIM_BAT_CAP_MAH",
        "SIM_GYRO_BIAS0", "SIM_ACC_BIAS0", "EKF_GB_INIT", "EKF_AB_INIT", "EKF_ATT_INIT"}


@pytest.mark.parametrize("definition", START_TIME, ids=lambda d: d.name)
def test_a_start_time_parameter_is_in_the_metadata_as_reboot_required_and_a_set_says_so(definition):
    # THEN QGC's parameter metadata carries it
    metadata = ComponentMetadata(default_store(), "1.0.0")
    entries = {entry["name"]: entry for entry in json.loads(metadata.files[PARAMETERS_PATH])["parameters"]}
    assert entries[definition.name].get("rebootRequired") is True
    # AND a PARAM_SET of another value is stored and echoed, then the requester is told, once
    store, sent = default_store(), []
    server = ParamServer(store, 1, 1, lambda message, target: sent.append(message))
    value = another_value(definition)
    wire_value = int32_as_float_bytes(int(value)) if definition.kind is ParamKind.INT32 else value
    param_set = mavlink.MAVLink_param_set_message(1, 1, definition.name.encode(), wire_value,
                                                  WIRE_TYPES[definition.kind])
    server.handle(_parsed(param_set), ("127.0.0.1", 14550), 0)
    assert store.get(definition.name) == pytest.approx(value, rel=1e-6)
    echo, text = sent
    assert echo.get_type() == "PARAM_VALUE" and echo.param_id == definition.name
    assert text.get_type() == "STATUSTEXT" and text.severity == mavlink.MAV_SEVERITY_INFO
    assert text.text == f"{definition.name}: applies at the next start"
    server.handle(_parsed(param_set), ("127.0.0.1", 14550), 1)  # a retry of the same value: the echo only
    assert [m.get_type() for m in sent[2:]] == ["PARAM_VALUE"]


def test_a_live_parameter_is_not_reboot_required_in_the_metadata_and_a_set_gets_its_echo_only():
    metadata = ComponentMetadata(default_store(), "1.0.0")
    entries = json.loads(metadata.files[PARAMETERS_PATH])["parameters"]
    assert {e["name"] for e in entries if e.get("rebootRequired")} == {d.name for d in START_TIME}
    store, sent = default_store(), []
    server = ParamServer(store, 1, 1, lambda message, target: sent.append(message))
    server.handle(_parsed(mavlink.MAVLink_param_set_message(1, 1, b"EKF_GPS_V_GATE", 20.0,
                                                            mavlink.MAV_PARAM_TYPE_REAL32)), ("127.0.0.1", 14550), 0)
    assert [m.get_type() for m in sent] == ["PARAM_VALUE"] and store.get("EKF_GPS_V_GATE") == 20.0
