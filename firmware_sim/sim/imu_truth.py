"""The accelerometer's physics: what specific force the IMU's truth is, ground impulses included.

The plant's instantaneous specific force is the rotors' alone. Ground contact is an inelastic stop
that no single instant shows (`Plant.contact_dv_total_ned` sums the velocity changes it imposed), but
an accelerometer integrating over its sample interval does see it: `ImuReader` averages the specific
force over the interval since its previous sample. `sensors.ImuModel` then adds the bias and noise.
"""

from __future__ import annotations

from firmware_sim.sim.hal import Hal, TruthSample
from slidequad_fc.frames import rotate_ned_to_body


class ImuReader:
    """An accelerometer's view of the truth: the specific force averaged over the interval since
    this reader's previous sample, so the ground's impulses (touchdown, resting) are in it."""

    def __init__(self, hal: Hal):
        self._hal = hal
        with hal.lock:
            self._last_us, _, self._last_force, _, _, _, self._last_dv = hal.plant.truth()

    def sample(self) -> TruthSample:
        """The sample is stamped with the plant's time: in real time the reader's clock and the
        plant's drift apart by a step or so, and an interval of no plant time repeats the last
        reading (there is nothing new to average) instead of reading the rotors' force alone."""
        hal = self._hal
        with hal.lock:
            now_us, state, force, arm, rotors, on_ground, dv_total = hal.plant.truth()
        interval_s = (now_us - self._last_us) * 1e-6
        if interval_s <= 0.0:
            force = self._last_force
        elif dv_total != self._last_dv:
            before = self._last_dv
            kick = rotate_ned_to_body(*state.q, (dv_total[0] - before[0]) / interval_s,
                                      (dv_total[1] - before[1]) / interval_s, (dv_total[2] - before[2]) / interval_s)
            force = (force[0] + kick[0], force[1] + kick[1], force[2] + kick[2])
        self._last_us, self._last_dv, self._last_force = now_us, dv_total, force
        return TruthSample(now_us, state, force, arm, rotors, on_ground)
