"""The vehicle state file: parameters and plans survive a restart exactly; a bad file never stops a boot."""

from __future__ import annotations

import dataclasses
import json
import os
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_sim.emulator_params import default_store
from firmware_sim.runtime.state_file import FILE_NAME, LoadReport, VehicleStateFile
from slidequad_fc.mission_items import MissionItem, MissionStore
from slidequad_fc.params import ParamDef, ParamKind, ParamStore

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
REL_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
LAT_E7, LON_E7 = 473_977_419, 85_455_938
NAN = float("nan")
NEGATIVE_NAN = -NAN
PAYLOAD_NAN = struct.unpack("<f", bytes.fromhex("0100c07f"))[0]  # a float32 NaN with a payload, as a GCS may send

TABLE = (
    ParamDef("GAIN_P", 0.2, 0.0, 1.0, "", "a gain"),
    ParamDef("OFFSET", 1.0, -1.0, 1.0, "", "may be set to -0.0"),
    ParamDef("LIMIT", 5.0, 0.0, 10.0, "", "an untouched one"),
    ParamDef("ACTION", 0, -3, 3, "enum", "an integer", kind=ParamKind.INT32),
)


def bits(value: float) -> bytes:
    return struct.pack("<d", value)


def item_bits(item: MissionItem) -> tuple:
    """Every field, floats as bit patterns, so NaN sign/payload and -0.0 count."""
    return tuple(bits(v) if isinstance(v, float) else v for v in dataclasses.astuple(item))


def plan() -> list[MissionItem]:
    return [
        MissionItem(0, REL_INT, mavlink.MAV_CMD_NAV_TAKEOFF, 1, 1, 0.0, 0.0, 0.0, NAN, LAT_E7, LON_E7, 10.0),
        MissionItem(1, REL_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 2.0, -0.0, PAYLOAD_NAN, NEGATIVE_NAN,
                    LAT_E7 + 1000, LON_E7 - 1000, 15.5),
        MissionItem(2, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 0, 0.0, 1.0, 0.0, 90.0,
                    12_500, -30_000, -5.0),
        MissionItem(3, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_JUMP, 0, 1, 1.0, 2.0, 0.0, 0.0, 0, 0, 0.0),
        MissionItem(4, REL_INT, mavlink.MAV_CMD_NAV_LAND, 0, 1, 0.0, 0.0, 0.0, NAN, LAT_E7, LON_E7, 0.0),
    ]


def vehicle() -> tuple[ParamStore, MissionStore]:
    """A freshly booted vehicle: defaults and no plan."""
    return ParamStore(TABLE), MissionStore()


@pytest.fixture
def state(tmp_path) -> VehicleStateFile:
    return VehicleStateFile(tmp_path / "vehicle")  # not created yet: saving makes it


def write_document(state: VehicleStateFile, document: dict) -> None:
    state.directory.mkdir(parents=True, exist_ok=True)
    state.path.write_text(json.dumps(document), encoding="utf-8")


def saved_document(state: VehicleStateFile) -> dict:
    return json.loads(state.path.read_text(encoding="utf-8"))


# --- round trips ---------------------------------------------------------------------------------

def test_params_round_trip_exactly_and_only_changed_ones_are_stored(state):
    # GIVEN a vehicle with two parameters changed, one of them to -0.0
    store, missions = vehicle()
    store.set("GAIN_P", 0.35)
    store.set("OFFSET", -0.0)
    # WHEN they are saved and a new vehicle boots from the file
    state.save_params(store)
    booted, booted_missions = vehicle()
    report = state.load(booted, booted_missions)
    # THEN both come back bit for bit, the untouched one is not in the file, nothing was rejected
    assert bits(booted.get("GAIN_P")) == bits(0.35) and bits(booted.get("OFFSET")) == bits(-0.0)
    assert set(saved_document(state)["params"]) == {"GAIN_P", "OFFSET"}
    assert sorted(report.params_restored) == ["GAIN_P", "OFFSET"] and report.clean


def test_the_full_emulator_table_round_trips(state):
    # GIVEN every parameter of the emulator moved off its default (to its minimum or maximum)
    store = default_store()
    for definition in store:
        store.set(definition.name, definition.max_value if definition.default != definition.max_value
                  else definition.min_value)
    # WHEN saved and restored into a fresh table
    state.save_params(store)
    booted = default_store()
    report = state.load(booted, MissionStore())
    # THEN every value is identical
    assert booted.values() == store.values() and report.clean


def test_an_integer_parameter_is_stored_as_a_json_integer_and_restored(state):
    store, missions = vehicle()
    store.set("ACTION", -2)
    state.save_params(store)
    saved = saved_document(state)["params"]["ACTION"]
    assert saved == -2 and type(saved) is int
    booted, booted_missions = vehicle()
    assert state.load(booted, booted_missions).clean and booted.get("ACTION") == -2


@pytest.mark.parametrize("saved, reason", [(2.5, "2.5 is not a whole number"), ("0x7ff8000000000000", "not finite")])
def test_a_fraction_saved_for_an_integer_parameter_is_rejected(state, saved, reason):
    # GIVEN a file from a build where ACTION was a float, or edited by hand
    write_document(state, {"format": "slidequad-state", "version": 1, "params": {"ACTION": saved, "GAIN_P": 0.5}})
    store, missions = vehicle()
    report = state.load(store, missions)
    # THEN it is rejected as the store refuses it, and the rest restored
    assert [r.what for r in report.rejected] == ["ACTION"] and store.get("ACTION") == 0
    assert reason in report.rejected[0].reason and report.params_restored == ("GAIN_P",)


def test_mission_round_trips_bit_exact_with_nan_payloads_negative_zero_and_current_item(state):
    # GIVEN a plan with NaN (plain, negative, with payload) and -0.0 params, current item moved to 2
    store, missions = vehicle()
    original = missions.replace(MISSION, plan(), current_seq=0)
    assert missions.set_current(2)
    # WHEN it is saved and a new vehicle boots from the file
    state.save_mission(missions)
    _, booted = vehicle()
    report = state.load(ParamStore(TABLE), booted)
    # THEN every item is identical to the bit, the plan id is the same, and item 2 is current
    assert [item_bits(i) for i in booted.mission().items] == [item_bits(i) for i in original.items]
    assert booted.mission().opaque_id == original.opaque_id
    assert booted.current_seq == 2
    assert report.missions_restored == (MISSION,) and report.clean


def test_the_file_is_strict_json_with_no_nan_or_infinity_literals(state):
    # GIVEN a plan with NaN params saved
    _, missions = vehicle()
    missions.replace(MISSION, plan())
    state.save_mission(missions)

    # WHEN read by a strict JSON parser
    def refuse(literal):
        raise AssertionError(f"non-standard JSON literal {literal}")

    document = json.loads(state.path.read_text(encoding="utf-8"), parse_constant=refuse)
    # THEN it parses, and says which format and version it is
    assert (document["format"], document["version"]) == ("slidequad-state", 1)


def test_saving_one_section_keeps_the_other(state):
    # GIVEN a saved plan
    store, missions = vehicle()
    missions.replace(MISSION, plan())
    state.save_mission(missions)
    # WHEN parameters are saved afterwards, and the plan then cleared and saved
    store.set("LIMIT", 7.0)
    state.save_params(store)
    booted_params, booted_missions = vehicle()
    state.load(booted_params, booted_missions)
    # THEN both sections were kept
    assert booted_params.get("LIMIT") == 7.0 and len(booted_missions.mission().items) == len(plan())
    missions.clear(MISSION)
    state.save_mission(missions)
    booted_params, booted_missions = vehicle()
    state.load(booted_params, booted_missions)
    assert booted_params.get("LIMIT") == 7.0 and booted_missions.mission().items == ()


def test_a_parameter_set_back_to_its_default_leaves_the_file(state):
    store, _ = vehicle()
    store.set("GAIN_P", 0.5)
    state.save_params(store)
    store.set("GAIN_P", 0.2)
    state.save_params(store)
    assert saved_document(state)["params"] == {}


# --- atomic writes -------------------------------------------------------------------------------

def _fail_fsync(fd):
    raise OSError(28, "No space left on device")


def _fail_replace(source, destination):
    raise OSError(5, "Input/output error")


@pytest.mark.parametrize("target, failure", [("fsync", _fail_fsync), ("replace", _fail_replace)])
def test_a_failed_write_leaves_the_previous_file_intact(state, monkeypatch, target, failure):
    # GIVEN a saved state
    store, missions = vehicle()
    store.set("GAIN_P", 0.5)
    state.save_params(store)
    before = state.path.read_bytes()
    # WHEN the next save fails half way (after the new text was written, or at the rename)
    monkeypatch.setattr(os, target, failure)
    store.set("GAIN_P", 0.9)
    with pytest.raises(OSError):
        state.save_params(store)
    monkeypatch.undo()
    # THEN the file is the old one, byte for byte, no temporary file is left, and it still loads
    assert state.path.read_bytes() == before
    assert sorted(p.name for p in state.directory.iterdir()) == [FILE_NAME]
    booted, booted_missions = vehicle()
    assert state.load(booted, booted_missions).clean and booted.get("GAIN_P") == 0.5


def test_a_temporary_file_left_by_a_crash_is_ignored_and_overwritten(state):
    # GIVEN a saved state and half a temporary file from a crash during the next save
    store, missions = vehicle()
    store.set("GAIN_P", 0.5)
    state.save_params(store)
    (state.directory / (FILE_NAME + ".tmp")).write_text('{"format": "slidequad-st', encoding="utf-8")
    # WHEN the vehicle boots and later saves again
    booted, booted_missions = vehicle()
    assert state.load(booted, booted_missions).clean and booted.get("GAIN_P") == 0.5
    booted.set("GAIN_P", 0.6)
    state.save_params(booted)
    # THEN the new state is in place and the leftover is gone
    assert sorted(p.name for p in state.directory.iterdir()) == [FILE_NAME]
    assert saved_document(state)["params"] == {"GAIN_P": 0.6}


# --- bad files -----------------------------------------------------------------------------------

@pytest.mark.parametrize("content", [
    b"",
    b"\x00\xff\xfe garbage",
    b'{"format": "slidequad-state", "version": 1, "params": {"GAIN_P": 0.',  # truncated
    b"[1, 2, 3]",
    b'{"format": "something-else", "version": 1}',
    b'{"format": "slidequad-state", "version": 99, "params": {"GAIN_P": 0.5}}',
    b"[" * 100_000,  # deep enough to exhaust the parser's recursion
])
def test_a_corrupt_file_is_reported_and_the_vehicle_boots_with_defaults(state, content):
    # GIVEN a damaged file (or one from a future version)
    state.directory.mkdir()
    state.path.write_bytes(content)
    store, missions = vehicle()
    # WHEN the vehicle boots
    report = state.load(store, missions)
    # THEN nothing was restored, the problem is reported, and everything is at its default
    assert report.file_error and not report.clean
    assert (report.params_restored, report.missions_restored) == ((), ())
    assert store.values() == ParamStore(TABLE).values() and missions.mission().items == ()


def test_an_unreadable_file_is_reported_not_raised(state):
    # GIVEN something that cannot be read as a file where the state file should be
    state.path.mkdir(parents=True)
    # WHEN the vehicle boots
    report = state.load(*vehicle())
    # THEN the error is reported
    assert "cannot read" in report.file_error


def test_no_file_is_a_fresh_vehicle_not_an_error(state):
    report = state.load(*vehicle())
    assert report == LoadReport() and report.clean


def test_a_value_now_out_of_range_or_unknown_is_rejected_and_the_rest_restored(state):
    # GIVEN a file from a build whose ranges and names differed
    write_document(state, {"format": "slidequad-state", "version": 1, "missions": {},
                           "params": {"GAIN_P": 5.0, "RENAMED_PARAM": 1.0, "OFFSET": -0.5}})
    store, missions = vehicle()
    # WHEN the vehicle boots
    report = state.load(store, missions)
    # THEN the valid value is restored, each bad one rejected with its reason, the others at default
    assert report.params_restored == ("OFFSET",) and store.get("OFFSET") == -0.5
    reasons = {r.what: r.reason for r in report.rejected}
    assert set(reasons) == {"GAIN_P", "RENAMED_PARAM"}
    assert "outside" in reasons["GAIN_P"] and "unknown" in reasons["RENAMED_PARAM"]
    assert store.get("GAIN_P") == 0.2


@pytest.mark.parametrize("saved", ["0x7ff0000000000000",  # +inf in the file's float convention
                                   "0x7ff8000000000000",  # NaN
                                   "seven", "0xzzzzzzzzzzzzzzzz", True, None, [0.5], 10 ** 400])
def test_a_saved_value_that_is_not_a_finite_number_is_rejected(state, saved):
    write_document(state, {"format": "slidequad-state", "version": 1, "params": {"GAIN_P": saved}})
    store, missions = vehicle()
    report = state.load(store, missions)
    assert [r.what for r in report.rejected] == ["GAIN_P"] and store.get("GAIN_P") == 0.2


def _saved_plan_document(state: VehicleStateFile) -> dict:
    _, missions = vehicle()
    missions.replace(MISSION, plan())
    state.save_mission(missions)
    return saved_document(state)


@pytest.mark.parametrize("damage", [
    lambda items: items[1].update(x=91 * 10_000_000),        # latitude no upload would pass
    lambda items: items[2].update(frame=1 << 12),             # beyond the wire type
    lambda items: items[3].update(param1=3.0),                # DO_JUMP to itself
    lambda items: items[0].pop("z"),                          # a field missing
    lambda items: items[0].update(z=1e300),                   # no float32
    lambda items: items[0].update(seq=7),                     # numbering broken
    lambda items: items.append("not an item"),
])
def test_a_damaged_plan_is_rejected_whole_and_params_still_restored(state, damage):
    # GIVEN a saved plan damaged in the file, next to a saved parameter
    document = _saved_plan_document(state)
    damage(document["missions"][str(MISSION)]["items"])
    document["params"] = {"GAIN_P": 0.5}
    write_document(state, document)
    store, missions = vehicle()
    # WHEN the vehicle boots
    report = state.load(store, missions)
    # THEN no part of the plan is loaded, the reason is given, the parameter is restored
    assert missions.mission().items == () and report.missions_restored == ()
    assert [r.what for r in report.rejected] == [f"mission type {MISSION}"] and report.rejected[0].reason
    assert store.get("GAIN_P") == 0.5


def test_a_current_item_outside_the_plan_rejects_the_plan(state):
    document = _saved_plan_document(state)
    document["missions"][str(MISSION)]["current_seq"] = 40
    write_document(state, document)
    store, missions = vehicle()
    report = state.load(store, missions)
    assert missions.mission().items == () and "current" in report.rejected[0].reason


def test_a_mission_type_this_vehicle_does_not_support_is_rejected(state):
    document = _saved_plan_document(state)
    document["missions"]["3"] = {"current_seq": 0, "items": []}  # no MAV_MISSION_TYPE 3
    write_document(state, document)
    store, missions = vehicle()
    report = state.load(store, missions)
    assert report.missions_restored == (MISSION,)
    assert [r.what for r in report.rejected] == ["mission type 3"]


# --- wipe ----------------------------------------------------------------------------------------

def test_wipe_returns_the_vehicle_to_factory_state(state):
    # GIVEN saved parameters and a plan
    store, missions = vehicle()
    store.set("GAIN_P", 0.5)
    missions.replace(MISSION, plan())
    state.save_params(store)
    state.save_mission(missions)
    # WHEN the state is wiped (twice: wiping nothing is fine too)
    state.wipe()
    state.wipe()
    # THEN the next boot has defaults and no plan, and is not an error
    booted, booted_missions = vehicle()
    assert state.load(booted, booted_missions) == LoadReport()
    assert booted.get("GAIN_P") == 0.2 and booted_missions.mission().items == ()
    assert not state.path.exists()
