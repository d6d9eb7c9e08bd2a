"""Parameters declared once: name, default, bounds, unit, description, and type.

Every module keeps its own tuple of `ParamDef` next to its code; the emulator's parameter table
(`firmware_sim.emulator_params`) joins them in an append-only order, which is also the MAVLink `param_index`. Algorithms never read the store: the
runtime reads values out of it and hands plain floats to the algorithms.

Type. A parameter is a float (`ParamKind.FLOAT`, the default) or a whole number
(`ParamKind.INT32`), as the autopilots declare theirs (PX4's PARAM_DEFINE_FLOAT / _INT32;
enums, switches and counts are integers), and a ground station sees the type on the wire. An
integer parameter is declared with integral default and bounds inside int32, e.g.

    ParamDef("NAV_DLL_ACT", 0, 0, 3, "", "GCS connection loss action: ...", kind=ParamKind.INT32)

and its store refuses a value that is not a whole number. The store keeps every value as a float
(an integer parameter's is integral), so the algorithms read all of them alike.

When it applies. A parameter applies live by default: its one reader takes the new value between
two cycles of its task (the runtime publishes a parameter update; each owner's task hands its owner
the values). `reboot_required=True` says it is read once, at the next start (PX4's
`@reboot_required true`): the physical vehicle the simulation builds, for one. A ground station
sees it in the parameter metadata (QGC's `rebootRequired`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import Iterable, Iterator

PARAM_NAME_MAX_LEN = 16  # MAVLink param_id is char[16]
INT32_MIN, INT32_MAX = -(1 << 31), (1 << 31) - 1


class ParamError(ValueError):
    """A parameter name is unknown or a value is refused; the message says which and why."""


class ParamKind(Enum):
    """What a parameter's values are: any float (MAVLink REAL32) or whole numbers (INT32)."""

    FLOAT = "float"
    INT32 = "int32"


@dataclass(frozen=True, slots=True)
class ParamDef:
    """One tunable value. `min_value <= default <= max_value`, units in `unit`; `kind` INT32:
    default and bounds are whole numbers within int32; `reboot_required`: read at start only (see
    the module notes)."""

    name: str
    default: float
    min_value: float
    max_value: float
    unit: str
    description: str
    kind: ParamKind = ParamKind.FLOAT
    reboot_required: bool = False

    def __post_init__(self) -> None:
        if not self.name or len(self.name) > PARAM_NAME_MAX_LEN or self.name.upper() != self.name:
            raise ValueError(f"parameter name {self.name!r} must be upper case and 1-{PARAM_NAME_MAX_LEN} chars")
        if not isinstance(self.kind, ParamKind):
            raise ValueError(f"parameter {self.name}: kind {self.kind!r} is not a ParamKind")
        if not self.min_value <= self.default <= self.max_value:
            raise ValueError(f"parameter {self.name}: default {self.default} outside "
                             f"[{self.min_value}, {self.max_value}]")
        if self.kind is ParamKind.INT32:
            for label, value in (("default", self.default), ("min_value", self.min_value),
                                 ("max_value", self.max_value)):
                if not is_whole(value) or not INT32_MIN <= value <= INT32_MAX:
                    raise ValueError(f"parameter {self.name}: {label} {value!r} of an INT32 parameter "
                                     f"is not a whole number in [{INT32_MIN}, {INT32_MAX}]")


class ParamStore:
    """Current values of an ordered parameter table; refuses out-of-range and non-finite values, and
    fractions for an INT32 parameter."""

    def __init__(self, definitions: Iterable[ParamDef]):
        self._defs: dict[str, ParamDef] = {}
        for definition in definitions:
            if definition.name in self._defs:
                raise ValueError(f"parameter {definition.name} declared twice")
            self._defs[definition.name] = definition
        self._index = {name: i for i, name in enumerate(self._defs)}
        self._values = {name: float(d.default) for name, d in self._defs.items()}
        self.generation = 0  # bumped on every accepted change, so users can re-read cheaply

    def __len__(self) -> int:
        return len(self._defs)

    def __iter__(self) -> Iterator[ParamDef]:
        return iter(self._defs.values())

    def __contains__(self, name: str) -> bool:
        return name in self._defs

    def definition(self, name: str) -> ParamDef:
        try:
            return self._defs[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def index(self, name: str) -> int:
        self.definition(name)
        return self._index[name]

    def get(self, name: str) -> float:
        self.definition(name)
        return self._values[name]

    def set(self, name: str, value: float) -> float:
        """Set `name` to `value` and return it; raise ParamError (value unchanged) when refused:
        not finite, out of range, or not a whole number for an INT32 parameter."""
        definition = self.definition(name)
        value = float(value)
        if not math.isfinite(value):
            raise ParamError(f"{name}: value {value} is not finite")
        if definition.kind is ParamKind.INT32:
            if not is_whole(value):
                raise ParamError(f"{name}: {value:g} is not a whole number (an INT32 parameter)")
            value = float(int(value))  # -0.0 is 0
        if not definition.min_value <= value <= definition.max_value:
            raise ParamError(f"{name}: {value:g} outside [{definition.min_value:g}, "
                             f"{definition.max_value:g}] {definition.unit}")
        if self._values[name] != value:
            self._values[name] = value
            self.generation += 1
        return value

    def values(self) -> dict[str, float]:
        """A snapshot of every value, in table order."""
        return dict(self._values)


def is_whole(value: float) -> bool:
    """`value` is a finite whole number (2 and 2.0 are; 2.5, NaN and infinities are not)."""
    return math.isfinite(value) and value == math.floor(value)
