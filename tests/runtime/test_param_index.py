"""The MAVLink param_index of every parameter is pinned: new parameters append, nothing renumbers.

`tests/data/param_index.txt` holds the names in index order as released. The emulator's table may
grow at its end (the pinned list stays a prefix of it); any other change of an index fails here.
"""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import pytest

from firmware_sim.emulator_params import ALL_PARAMS, default_store, index_order
from slidequad_fc.params import ParamDef, ParamKind

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "param_index.txt"
REGENERATE = ('.venv/bin/python -c "from firmware_sim.emulator_params import ALL_PARAMS; '
              "print(*(p.name for p in ALL_PARAMS), sep='\\n')\" > tests/data/param_index.txt")


def test_every_pinned_parameter_keeps_its_index():
    pinned = GOLDEN.read_text().split()
    store = default_store()
    moved = [f"{name}: pinned {i}, now {store.index(name) if name in store else 'gone'}"
             for i, name in enumerate(pinned) if name not in store or store.index(name) != i]
    assert not moved, ("parameter indices changed (ground stations cache the table by index). New parameters "
                       "append: a row (module, 1) at the end of firmware_sim.emulator_params.INDEX_ROWS; "
                       f"then pin them with\n    {REGENERATE}\n" + "\n".join(moved))
    assert [p.name for p in ALL_PARAMS[:len(pinned)]] == pinned


def module(name: str, *params: str) -> ModuleType:
    declaring = ModuleType(name)
    declaring.PARAMS = tuple(ParamDef(p, 0.0, 0.0, 1.0, "", "") for p in params)
    return declaring


def test_a_parameter_appended_to_a_module_in_the_middle_of_the_rows_takes_the_last_index():
    a, b = module("a", "A_ONE", "A_TWO"), module("b", "B_ONE")
    assert [p.name for p in index_order(((a, 2), (b, 1)))] == ["A_ONE", "A_TWO", "B_ONE"]
    # WHEN module a gains a parameter at the end of its table
    a.PARAMS += (ParamDef("A_NEW", 0.0, 0.0, 1.0, "", ""),)
    # THEN the rows must place it, and only a row at the end keeps every other index
    with pytest.raises(ValueError, match=r"a.PARAMS has 3 parameters; the index rows place 2: append the row \(a, 1\)"):
        index_order(((a, 2), (b, 1)))
    assert [p.name for p in index_order(((a, 2), (b, 1), (a, 1)))] == ["A_ONE", "A_TWO", "B_ONE", "A_NEW"]
    with pytest.raises(ValueError, match="a.PARAMS has 3 parameters; the index rows place 4"):
        index_order(((a, 2), (b, 1), (a, 2)))


# Of the names we share with PX4, these it declares PARAM_DEFINE_INT32, those PARAM_DEFINE_FLOAT; of
# ArduPilot's, these are AP_Int8 / AP_Int16 (INT32 here), those AP_Float
PX4_INT32 = {"NAV_DLL_ACT", "COM_DL_LOSS_T", "COM_LOW_BAT_ACT", "GF_ACTION", "COM_OBL_RC_ACT", "COM_RC_IN_MODE",
             "COM_RCL_EXCEPT", "MPC_THR_CURVE"}
PX4_FLOAT = {"MC_ROLL_P", "MPC_XY_P", "MPC_XY_CRUISE", "MPC_TKO_SPEED", "NAV_ACC_RAD", "MIS_TAKEOFF_ALT",
             "RTL_RETURN_ALT", "COM_DISARM_LAND", "COM_DISARM_PRFLT", "COM_FAIL_ACT_T", "COM_POS_FS_EPH",
             "LNDMC_TRIG_TIME", "BAT_LOW_THR", "BAT_CRIT_THR", "BAT_EMERGEN_THR", "GF_MAX_VER_DIST",
             "COM_OF_LOSS_T", "COM_RC_LOSS_T", "MPC_MAN_TILT_MAX", "MC_ACRO_R_MAX"}
ARDUPILOT_INTEGER = {"FS_THR_ENABLE", "FS_THR_VALUE", "ANGLE_MAX", "PILOT_SPEED_UP", "PILOT_SPEED_DN", "THR_DZ",
                     "SYSID_MYGCS", "FLTMODE_CH", "FLTMODE1", "FLTMODE6", "RCMAP_ROLL", "RCMAP_YAW"}
ARDUPILOT_FLOAT = {"GUID_TIMEOUT", "RC_FS_TIMEOUT", "PILOT_Y_RATE", "LOIT_SPEED", "MOT_THST_HOVER",
                   "RC_OVERRIDE_TIME"}


def test_each_parameter_has_the_type_its_autopilot_gives_it_and_choices_switches_and_counts_are_integers():
    kinds = {p.name: p.kind for p in ALL_PARAMS}
    for integers, floats in ((PX4_INT32, PX4_FLOAT), (ARDUPILOT_INTEGER, ARDUPILOT_FLOAT)):
        assert {name: kinds[name] for name in integers} == dict.fromkeys(integers, ParamKind.INT32)
        assert {name: kinds[name] for name in floats} == dict.fromkeys(floats, ParamKind.FLOAT)
    # our own: an enum or a switch is a whole number, as PX4 declares its own (and a cell count)
    assert all(p.kind is ParamKind.INT32 for p in ALL_PARAMS if p.unit in ("enum", "bool", "bitmask", "cells"))
