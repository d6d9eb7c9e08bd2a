"""Every parameter of the emulator, the flight code's and the simulation's (SIM_), in MAVLink index order.

Each module declares its parameters in its own `PARAMS`; `INDEX_ROWS` is the one place that orders
them. A row `(module, count)` takes the next `count` parameters of `module.PARAMS`, so a table's
index order is the rows' order, not the order the modules happen to be listed in.

The rule: new parameters append. Add a parameter at the end of its module's `PARAMS` and a row
`(module, 1)` at the end of `INDEX_ROWS` (`index_order` refuses a table the rows do not cover
exactly, and says which row to append): it takes the next free index and no other index moves, as
ground stations cache the table by index. Never reorder, remove or grow a row in the middle.
`tests/runtime/test_param_index.py` checks the order against `tests/data/param_index.txt`; after
appending, pin the new names too by regenerating that file:

    .venv/bin/python -c "from firmware_sim.emulator_params import ALL_PARAMS; print(*(p.name for p in ALL_PARAMS), sep='\\n')" > tests/data/param_index.txt
"""

from __future__ import annotations

from types import ModuleType

from firmware_sim.logs import onboard_log
from firmware_sim.mavlink import manual_control
from firmware_sim.runtime import outputs
from firmware_sim.sim import battery, fault_injection, plant, sensors, truth_feed
from slidequad_fc import (attitude_control, baro_calibration, cascade, commander, estimator, failsafe,
                          failure_detector, geofence, land_detector, manual_input, navigation, position_control,
                          stick_shaping)
from slidequad_fc.modes import follow, guided, offboard, orbit, rtl, takeoff
from slidequad_fc.params import ParamDef, ParamStore

INDEX_ROWS = (
    (attitude_control, 19), (position_control, 11), (cascade, 5), (estimator, 18), (navigation, 13),
    (takeoff, 1), (rtl, 1), (commander, 2), (land_detector, 4),
    (plant, 10), (sensors, 14), (truth_feed, 2), (battery, 5),
    # new rows here, at the end
    (sensors, 9),
    (failsafe, 10),
    (plant, 3), (failure_detector, 3),
    (failsafe, 1), (offboard, 1), (guided, 1),
    (manual_input, 6), (stick_shaping, 28), (manual_control, 13),
    (fault_injection, 1),
    (failsafe, 1),
    (follow, 6), (orbit, 2),
    (navigation, 1),
    (estimator, 1),
    (outputs, 24),
    (fault_injection, 6),
    (baro_calibration, 2),
    (onboard_log, 2),
    (geofence, 8),
    (rtl, 3),
)


def index_order(rows) -> tuple[ParamDef, ...]:
    """The parameters `rows` place, in index order. ValueError when a row asks for more parameters
    than its module has left, or when the rows leave some of a module's out."""
    placed: dict[ModuleType, int] = {}
    table: list[ParamDef] = []
    for module, count in rows:
        start = placed.get(module, 0)
        if start + count > len(module.PARAMS):
            raise ValueError(f"{module.__name__}.PARAMS has {len(module.PARAMS)} parameters; the index rows "
                             f"place {start + count}")
        table.extend(module.PARAMS[start:start + count])
        placed[module] = start + count
    for module, count in placed.items():
        if count < len(module.PARAMS):
            raise ValueError(f"{module.__name__}.PARAMS has {len(module.PARAMS)} parameters; the index rows "
                             f"place {count}: append the row ({module.__name__}, {len(module.PARAMS) - count}) "
                             "at the end of INDEX_ROWS")
    return tuple(table)


ALL_PARAMS = index_order(INDEX_ROWS)


def default_store() -> ParamStore:
    return ParamStore(ALL_PARAMS)
