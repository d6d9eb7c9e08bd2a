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


# Of the names we share with PX4, these it declares PARAM_DEFINE_INT32, the rest PARAM_DEFINE_FLOAT
PX4_INT32 = {"NAV_DLL_ACT", "COM_DL_LOSS_T", "COM_LOW_BAT_ACT", "GF_ACTION"}
PX4_FLOAT = {"MC_ROLL_P", "MPC_XY_P", "MPC_XY_CRUISE", "MPC_TKO_SPEED", "NAV_ACC_RAD", "MIS_TAKEOFF_ALT",
             "RTL_RETURN_ALT", "COM_DISARM_LAND", "COM_DISARM_PRFLT", "COM_FAIL_ACT_T", "COM_POS_FS_EPH",
             "LNDMC_TRIG_TIME", "BAT_LOW_THR", "BAT_CRIT_THR", "BAT_EMERGEN_THR", "GF_MAX_VER_DIST"}


def test_each_parameter_has_the_type_px4_gives_it_and_choices_switches_and_counts_are_integers():
    kinds = {p.name: p.kind for p in ALL_PARAMS}
    assert {name: kinds[name] for name in PX4_INT32} == dict.fromkeys(PX4_INT32, ParamKind.INT32)
    assert {name: kinds[name] for name in PX4_FLOAT} == dict.fromkeys(PX4_FLOAT, ParamKind.FLOAT)
    # our own: an enum or a switch is a whole number, as PX4 declares its own (and a cell count)
    assert all(p.kind is ParamKind.INT32 for p in ALL_PARAMS if p.unit in ("enum", "bool", "cells"))
