"""The named conditions a step may run until, as text a test sends over the control channel.

    armed | disarmed | landed | airborne
    mode=MISSION                 (a navigation state: HOLD, TAKEOFF, MISSION, LAND, RTL, ...)
    altitude>=5 | altitude<=0.3  (metres above home, from the vehicle's estimate; above the local
                                  origin before home is set)
    item_reached=3               (MISSION_ITEM_REACHED's seq has been reported since the vehicle booted)

Each parses to a predicate of a `SteppedVehicle`; text that is none of these is a ValueError saying
what is accepted.
"""

from __future__ import annotations

import math
from typing import Callable

from slidequad_fc.modes.nav_state import NavState

GRAMMAR = ("armed, disarmed, landed, airborne, mode=NAME, altitude>=M, altitude<=M, item_reached=SEQ "
           f"(modes: {', '.join(s.name for s in NavState)})")

Predicate = Callable[[object], bool]


def altitude_m(vehicle) -> float:
    """Height above home (above the local origin before home is set), from the estimate; NaN before one."""
    firmware = vehicle.sitl.firmware
    state = firmware.bus.latest("vehicle_state")
    if state is None:
        return math.nan
    home = firmware.commander.home_ned_m
    return (home[2] if home is not None else 0.0) - state.position_ned_m[2]


def _number(text: str, condition: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise ValueError(f"condition {condition!r}: {text!r} is not a number")
    return value


def parse(condition: str) -> Predicate:
    """The predicate of `condition` (see the module notes); ValueError naming what is accepted."""
    if not isinstance(condition, str):
        raise ValueError(f"a condition is text, one of: {GRAMMAR}")
    text = condition.strip()
    simple = {"armed": lambda v: v.sitl.firmware.armed,
              "disarmed": lambda v: not v.sitl.firmware.armed,
              "landed": lambda v: v.sitl.firmware.commander.landed,
              "airborne": lambda v: not v.sitl.firmware.commander.landed}
    if text in simple:
        return simple[text]
    for op, holds in ((">=", lambda a, b: a >= b), ("<=", lambda a, b: a <= b)):
        name, sep, value = text.partition(op)
        if sep and name.strip() == "altitude":
            limit = _number(value.strip(), condition)
            return lambda v, limit=limit, holds=holds: holds(altitude_m(v), limit)
    name, sep, value = text.partition("=")
    if sep and name.strip() == "mode":
        try:
            state = NavState[value.strip().upper()]
        except KeyError:
            raise ValueError(f"condition {condition!r}: no mode {value.strip()!r}; {GRAMMAR}") from None
        return lambda v: v.sitl.firmware.commander.nav_state == state
    if sep and name.strip() == "item_reached":
        seq = _number(value.strip(), condition)
        if seq != int(seq) or seq < 0:
            raise ValueError(f"condition {condition!r}: a mission item's seq is a whole number 0 or more")
        return lambda v, seq=int(seq): seq in v.items_reached
    raise ValueError(f"unknown condition {condition!r}; one of: {GRAMMAR}")
