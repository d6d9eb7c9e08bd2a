"""A simple battery: rotor shaft power drawn from a LiPo pack with an internal resistance.

Shaft power of a rotor is its drag torque times its speed, k_m w^3; the pack supplies that over an
efficiency, plus a constant avionics load. The open-circuit cell voltage follows a typical LiPo
discharge curve of the state of charge. Good enough for BATTERY_STATUS and a low-battery check,
not for endurance studies.
"""

from __future__ import annotations

import bisect

from slidequad_fc.messages import BatteryState
from slidequad_fc.params import ParamDef, ParamKind

PARAMS = (
    # the pack fitted: a new one is fitted at the next start, not in flight
    ParamDef("SIM_BAT_CELLS", 4, 1, 14, "cells", "LiPo cells in series", kind=ParamKind.INT32,
             reboot_required=True),
    ParamDef("SIM_BAT_CAP_MAH", 5000.0, 100.0, 100000.0, "mAh", "Pack capacity", reboot_required=True),
    ParamDef("SIM_BAT_R_OHM", 0.02, 0.0, 1.0, "ohm", "Pack internal resistance"),
    ParamDef("SIM_BAT_EFF", 0.7, 0.1, 1.0, "", "Motor and ESC efficiency, shaft power / battery power"),
    ParamDef("SIM_BAT_IDLE_A", 0.5, 0.0, 10.0, "A", "Avionics current"),
)

# open-circuit cell voltage against state of charge (typical LiPo)
_SOC = (0.0, 0.05, 0.10, 0.20, 0.50, 0.80, 0.95, 1.0)
_CELL_V = (3.30, 3.50, 3.60, 3.70, 3.80, 3.95, 4.10, 4.20)


def open_circuit_cell_voltage(soc: float) -> float:
    soc = min(max(soc, 0.0), 1.0)
    i = min(max(bisect.bisect_right(_SOC, soc) - 1, 0), len(_SOC) - 2)
    f = (soc - _SOC[i]) / (_SOC[i + 1] - _SOC[i])
    return _CELL_V[i] + f * (_CELL_V[i + 1] - _CELL_V[i])


class BatteryModel:
    """The pack (cells, capacity) is the one fitted at start; its resistance, the drive's efficiency
    and the avionics load apply live (`set_params`). `km`: the rotors' drag-torque coefficient."""

    def __init__(self, values: dict[str, float], km: float):
        self.cells = int(values["SIM_BAT_CELLS"])
        self.capacity_mah = values["SIM_BAT_CAP_MAH"]
        self.km = km
        self.consumed_mah = 0.0
        self.set_params(values)

    def set_params(self, values: dict[str, float]) -> None:
        self.resistance_ohm = values["SIM_BAT_R_OHM"]
        self.efficiency = values["SIM_BAT_EFF"]
        self.idle_a = values["SIM_BAT_IDLE_A"]

    def update(self, rotor_speed_radps, dt_s: float, timestamp_us: int) -> BatteryState:
        soc = max(0.0, 1.0 - self.consumed_mah / self.capacity_mah)
        ocv = self.cells * open_circuit_cell_voltage(soc)
        power_w = sum(self.km * w * w * w for w in rotor_speed_radps) / self.efficiency
        # P = (ocv - I R) I  ->  I = (ocv - sqrt(ocv^2 - 4 R P)) / (2 R)
        r = self.resistance_ohm
        disc = ocv * ocv - 4.0 * r * power_w
        motor_a = power_w / ocv if r == 0.0 else (ocv - max(disc, 0.0) ** 0.5) / (2.0 * r)
        current_a = motor_a + self.idle_a
        self.consumed_mah += current_a * dt_s * 1000.0 / 3600.0
        voltage_v = ocv - current_a * r
        return BatteryState(timestamp_us, voltage_v, current_a, self.consumed_mah, soc)
