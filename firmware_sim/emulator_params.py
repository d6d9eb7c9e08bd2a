"""Every parameter of the emulator: the flight code's first, then the simulation's (SIM_)."""

from firmware_sim.runtime import firmware
from firmware_sim.sim import battery, plant, sensors
from slidequad_fc.param_table import FLIGHT_PARAMS
from slidequad_fc.params import ParamStore

ALL_PARAMS = FLIGHT_PARAMS + plant.PARAMS + sensors.PARAMS + firmware.PARAMS + battery.PARAMS


def default_store() -> ParamStore:
    return ParamStore(ALL_PARAMS)
