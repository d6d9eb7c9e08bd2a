"""A height sensor's offset from the height estimate: PX4 EKF2's height bias estimator, as the EKF uses it.

Why: the height sensor that is not the reference (EKF2_HGT_REF) is fused relative to the height,
its reading less this bias, so that a sensor that drifts or sticks is carried along instead of
pulling the height with it. As in PX4 it is a scalar Kalman filter outside the main one: it
measures (reading - height estimate) with the reading's variance plus the height's, gates that at
BIAS_GATE_SD, and watches its innovation sequence for an offset (the signed test ratio low-passed
over OFFSET_TAU_S beyond OFFSET_RATIO, or one sign for longer than OFFSET_TAU_S). Its variance
never exceeds the reading's (PX4's state noise limit).

One difference, on purpose: PX4 grows the bias variance at BIAS_NSD always and BIAS_BOOST times
faster while an offset shows; here it grows only while an offset shows. A bias that has never
seen an offset is exactly zero with zero variance, so the sensor is fused as it was before there
was a height reference, and flights on healthy sensors are the same to the last bit.
"""

from __future__ import annotations

BIAS_GATE_SD = 3.0     # PX4's bias estimator gate
BIAS_NSD = 0.13        # m/s/sqrt(Hz): PX4's baro and GNSS height bias process noise
BIAS_BOOST = 100.0     # PX4: the process noise multiplier while an offset shows
OFFSET_TAU_S = 2.0     # PX4's innovation sequence monitor: time constant and longest run of one sign
OFFSET_RATIO = 0.2     # PX4: the low-passed signed test ratio beyond which an offset shows
MIN_INNOVATION_VAR_M2 = 1e-4  # PX4's floor of the measurement variance


class HeightBias:
    """The bias [m, down: reading - height] of one height sensor and its variance [m^2]."""

    def __init__(self):
        self.value = 0.0
        self.variance = 0.0
        self._ratio_lpf = 0.0
        self._positive_s = 0.0  # how long the innovation has been positive / negative without a break
        self._negative_s = 0.0
        self._last_us: int | None = None

    def offset_detected(self) -> bool:
        return abs(self._ratio_lpf) > OFFSET_RATIO or max(self._positive_s, self._negative_s) > OFFSET_TAU_S

    def update(self, t_us: int, innovation: float, reading_var: float, height_var: float) -> None:
        """One reading of the sensor while it is not the reference: `innovation` is (reading -
        bias) - height estimate, `reading_var` and `height_var` their variances."""
        dt = 0.0 if self._last_us is None else max(t_us - self._last_us, 0) * 1e-6
        self._last_us = t_us
        if self.offset_detected():
            self.variance = min(self.variance + BIAS_BOOST * BIAS_NSD * BIAS_NSD * dt, reading_var)
        innovation_var = self.variance + max(MIN_INNOVATION_VAR_M2, reading_var + height_var)
        ratio = innovation * innovation / (BIAS_GATE_SD * BIAS_GATE_SD * innovation_var)
        if self.variance > 0.0 and ratio < 1.0:
            gain = self.variance / innovation_var
            self.value += gain * innovation
            self.variance -= gain * self.variance
        signed = min(ratio, 1.0) if innovation > 0.0 else -min(ratio, 1.0)
        alpha = dt / (dt + OFFSET_TAU_S)
        self._ratio_lpf += alpha * (signed - self._ratio_lpf)
        if innovation > 0.0:
            self._positive_s, self._negative_s = self._positive_s + dt, 0.0
        else:
            self._positive_s, self._negative_s = 0.0, self._negative_s + dt

    def shift(self, innovation: float) -> None:
        """Take the sensor relative to the height again (it was rejected too long, or starts):
        the bias moves by its innovation."""
        self.value += innovation
