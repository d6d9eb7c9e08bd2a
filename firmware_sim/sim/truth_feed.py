"""Ground truth in place of the estimate, with the paper's roll/pitch measurement noise.

For reproducing the paper (`SIM_TRUTH_EST=1`, `SIM_TRUTH_NOISE=2`): the controller sees the true
state with uniform +-noise on roll and pitch, drawn for every new state the control loops get (each
new IMU sample, at the estimator's rate) from a seeded generator.
"""

from __future__ import annotations

import math
import random
from dataclasses import replace

from slidequad_fc.messages import VehicleState
from slidequad_fc.params import ParamDef, ParamKind

PARAMS = (
    ParamDef("SIM_TRUTH_EST", 0, 0, 1, "bool", "1: the controller flies on ground truth, not the EKF",
             kind=ParamKind.INT32),
    ParamDef("SIM_TRUTH_NOISE", 0.0, 0.0, 20.0, "deg", "Uniform roll/pitch noise on truth (paper: 2)"),
)


class TruthFeed:
    def __init__(self, values: dict[str, float], seed: int):
        self._rng = random.Random(seed ^ 0x5EED)
        self.set_params(values)

    def set_params(self, values: dict[str, float]) -> None:
        self.enabled = values["SIM_TRUTH_EST"] >= 0.5
        self.bound_rad = math.radians(values["SIM_TRUTH_NOISE"])

    def apply(self, state: VehicleState) -> VehicleState:
        if self.bound_rad <= 0.0:
            return state
        b, rng = self.bound_rad, self._rng
        return replace(state, roll_rad=state.roll_rad + rng.uniform(-b, b),
                       pitch_rad=state.pitch_rad + rng.uniform(-b, b))
