"""Parameter declarations and the store: bounds, and integer parameters holding whole numbers only."""

from __future__ import annotations

import math

import pytest

from slidequad_fc.params import INT32_MAX, INT32_MIN, ParamDef, ParamError, ParamKind, ParamStore


def store() -> ParamStore:
    return ParamStore([ParamDef("GAIN", 0.5, 0.0, 1.0, "", "a float"),
                       ParamDef("ACTION", 1, 0, 3, "enum", "an integer", kind=ParamKind.INT32)])


def test_a_declaration_is_a_float_unless_it_says_int32():
    assert store().definition("GAIN").kind is ParamKind.FLOAT
    assert store().definition("ACTION").kind is ParamKind.INT32


@pytest.mark.parametrize("value", [0, 3, 2.0, -0.0])
def test_an_integer_parameter_takes_whole_numbers_and_holds_them_as_floats(value):
    params = store()
    assert params.set("ACTION", value) == value
    held = params.get("ACTION")
    assert held == value and type(held) is float and math.copysign(1.0, held) == 1.0  # -0.0 held as 0


@pytest.mark.parametrize("value, reason", [(2.5, "ACTION: 2.5 is not a whole number"), (1e-9, "not a whole number"),
                                           (math.nan, "not finite"), (4, r"outside \[0, 3\]")])
def test_an_integer_parameter_refuses_fractions_and_keeps_its_value(value, reason):
    params = store()
    generation = params.generation
    with pytest.raises(ParamError, match=reason):
        params.set("ACTION", value)
    assert params.get("ACTION") == 1 and params.generation == generation


def test_a_float_parameter_still_takes_fractions():
    params = store()
    params.set("GAIN", 0.25)
    assert params.get("GAIN") == 0.25


@pytest.mark.parametrize("default, low, high", [(0.5, 0, 1), (0, -0.5, 1), (0, 0, 1.5), (0, 0, INT32_MAX + 1),
                                                (0, INT32_MIN - 1, 0), (0, 0, math.inf)])
def test_an_integer_declaration_needs_whole_bounds_and_default_inside_int32(default, low, high):
    with pytest.raises(ValueError, match="INT32 parameter is not a whole number"):
        ParamDef("BAD", default, low, high, "", "", kind=ParamKind.INT32)


def test_the_whole_int32_range_may_be_declared():
    definition = ParamDef("WIDE", 0, INT32_MIN, INT32_MAX, "", "", kind=ParamKind.INT32)
    assert (definition.min_value, definition.max_value) == (-(2**31), 2**31 - 1)


def test_a_kind_that_is_not_a_param_kind_is_refused():
    with pytest.raises(ValueError, match="is not a ParamKind"):
        ParamDef("BAD", 0, 0, 1, "", "", kind="int32")
