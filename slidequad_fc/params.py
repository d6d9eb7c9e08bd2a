"""Parameters declared once: name, default, bounds, unit, description.

Every module keeps its own tuple of `ParamDef` next to its code; the emulator's parameter table
(`firmware_sim.emulator_params`) joins them in an append-only order, which is also the MAVLink `param_index`. Algorithms never read the store: the
runtime reads values out of it and hands plain floats to the algorithms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Iterator

PARAM_NAME_MAX_LEN = 16  # MAVLink param_id is char[16]


class ParamError(ValueError):
    """A parameter name is unknown or a value is refused; the message says which and why."""


@dataclass(frozen=True, slots=True)
class ParamDef:
    """One tunable value. `min_value <= default <= max_value`, units in `unit`."""

    name: str
    default: float
    min_value: float
    max_value: float
    unit: str
    description: str

    def __post_init__(self) -> None:
        if not self.name or len(self.name) > PARAM_NAME_MAX_LEN or self.name.upper() != self.name:
            raise ValueError(f"parameter name {self.name!r} must be upper case and 1-{PARAM_NAME_MAX_LEN} chars")
        if not self.min_value <= self.default <= self.max_value:
            raise ValueError(f"parameter {self.name}: default {self.default} outside "
                             f"[{self.min_value}, {self.max_value}]")


class ParamStore:
    """Current values of an ordered parameter table; refuses out-of-range and non-finite values."""

    def __init__(self, definitions: Iterable[ParamDef]):
        self._defs: dict[str, ParamDef] = {}
        for definition in definitions:
            if definition.name in self._defs:
                raise ValueError(f"parameter {definition.name} declared twice")
            self._defs[definition.name] = definition
        self._index = {name: i for i, name in enumerate(self._defs)}
        self._values = {name: d.default for name, d in self._defs.items()}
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
        """Set `name` to `value` and return it; raise ParamError (value unchanged) when refused."""
        definition = self.definition(name)
        value = float(value)
        if not math.isfinite(value):
            raise ParamError(f"{name}: value {value} is not finite")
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
