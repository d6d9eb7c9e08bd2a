"""The followed target's position, velocity and acceleration from its reports (PX4's follow-target
estimator, an alpha-beta-gamma filter).

Why a filter: a ground station or phone reports its GNSS fix about once a second, noisy by a metre
or more, and the same fix several times over; the vehicle needs a smooth estimate between reports.
Between reports the state is predicted as a point mass (position, velocity, acceleration). A
report's position is fused at most every 0.5 s and only if it changed (or 1 s has passed), its
velocity at most every 0.1 s likewise, with gains from the responsiveness FLW_TGT_RS r (clamped
to 0.1..1): beta = r^(1/3), position gains G = 1 - beta^3, H = 1.5 (1 - beta)^2 (1 + beta),
K = 0.5 (1 - beta)^3, velocity gains from 0.9 beta. The acceleration is kept within 2 g.
Reports older than the last fused one, or stamped as the last one, are dropped.

A target is known only once a report carried a position: velocity alone leaves the estimate
empty (invalid), so the vehicle does not move. No report for 3 s: the target is stale, its
velocity and acceleration are zeroed and the last position is kept.
"""

from __future__ import annotations

import math

from slidequad_fc.setpoints import TargetReport

Vector = tuple[float, float, float]
NAN3 = (math.nan, math.nan, math.nan)
STALE_US = 3_000_000
POSITION_FUSION_US = 500_000
VELOCITY_FUSION_US = 100_000
ACCELERATION_MAX_MPS2 = 20.0


def _finite(v: Vector) -> bool:
    return all(math.isfinite(c) for c in v)


class TargetEstimator:
    """Predict with `predict(now_us)`, fuse with `fuse(report)`; `valid` once a position was fused."""

    def __init__(self, responsiveness: float):
        self.set_responsiveness(responsiveness)
        self.reset()

    def set_responsiveness(self, responsiveness: float) -> None:
        r = min(1.0, max(0.1, responsiveness))
        beta_p = r ** (1.0 / 3.0)
        beta_v = 0.9 * beta_p
        self._g_p = 1.0 - beta_p ** 3
        self._h_p = 1.5 * (1.0 - beta_p) ** 2 * (1.0 + beta_p)
        self._k_p = 0.5 * (1.0 - beta_p) ** 3
        self._g_v = 1.0 - beta_v ** 2
        self._h_v = (1.0 - beta_v) ** 2

    def reset(self) -> None:
        self.position_ned_m = self.velocity_ned_mps = self.acceleration_ned_mps2 = NAN3
        self._last_report_us = 0
        self._pos_fused_us = self._vel_fused_us = 0
        self._pos_old = self._vel_old = NAN3
        self._last_us: int | None = None

    @property
    def valid(self) -> bool:
        return _finite(self.position_ned_m) and _finite(self.velocity_ned_mps) and _finite(self.acceleration_ned_mps2)

    def stale(self, now_us: int) -> bool:
        return now_us - self._last_report_us >= STALE_US

    def predict(self, now_us: int) -> None:
        """Carry the state to `now_us` (each position cycle)."""
        if self._last_us is None:
            self._last_us = now_us
            return
        dt = min(2.0, max(1e-3, (now_us - self._last_us) * 1e-6))
        self._last_us = now_us
        p, v, a = self.position_ned_m, self.velocity_ned_mps, self.acceleration_ned_mps2
        if _finite(v):
            self.position_ned_m = tuple(p[k] + dt * v[k] + 0.5 * a[k] * dt * dt for k in range(3))
        if _finite(a):
            self.velocity_ned_mps = tuple(v[k] + dt * a[k] for k in range(3))
        self._settle(now_us)

    def fuse(self, report: TargetReport) -> None:
        now_us = report.timestamp_us
        if now_us == self._last_report_us or self._pos_fused_us >= now_us:
            return
        measured_p, measured_v = report.position_ned_m, report.velocity_ned_mps
        if self._last_report_us == 0:
            self.position_ned_m = measured_p
            self.velocity_ned_mps = measured_v if _finite(measured_v) else (0.0, 0.0, 0.0)
            self.acceleration_ned_mps2 = (0.0, 0.0, 0.0)
            self._pos_old, self._vel_old = measured_p, measured_v
        self._last_report_us = now_us
        if self._can_fuse(measured_p, self._pos_old, self._pos_fused_us, POSITION_FUSION_US, now_us):
            dt = min(20.0, max(1e-3, (now_us - self._pos_fused_us) * 1e-6))
            self._pos_fused_us = now_us
            innovation = tuple(m - e for m, e in zip(measured_p, self.position_ned_m))
            self.position_ned_m = tuple(e + self._g_p * i for e, i in zip(self.position_ned_m, innovation))
            self.velocity_ned_mps = tuple(e + self._h_p / dt * i for e, i in zip(self.velocity_ned_mps, innovation))
            self.acceleration_ned_mps2 = tuple(e + 2.0 * self._k_p / (dt * dt) * i
                                               for e, i in zip(self.acceleration_ned_mps2, innovation))
            self._pos_old = measured_p
        if self._can_fuse(measured_v, self._vel_old, self._vel_fused_us, VELOCITY_FUSION_US, now_us):
            dt = min(20.0, max(1e-3, (now_us - self._vel_fused_us) * 1e-6))
            self._vel_fused_us = now_us
            innovation = tuple(m - e for m, e in zip(measured_v, self.velocity_ned_mps))
            self.velocity_ned_mps = tuple(e + self._g_v * i for e, i in zip(self.velocity_ned_mps, innovation))
            self.acceleration_ned_mps2 = tuple(e + self._h_v / dt * i
                                               for e, i in zip(self.acceleration_ned_mps2, innovation))
            self._vel_old = measured_v
        a = self.acceleration_ned_mps2
        norm = math.sqrt(sum(c * c for c in a))
        if norm > ACCELERATION_MAX_MPS2:
            self.acceleration_ned_mps2 = tuple(c * ACCELERATION_MAX_MPS2 / norm for c in a)
        self._settle(now_us)

    @staticmethod
    def _can_fuse(measured: Vector, previous: Vector, fused_us: int, min_us: int, now_us: int) -> bool:
        if not _finite(measured):
            return False
        changed = not _finite(previous) or math.dist(measured, previous) > 2.4e-7  # PX4's 2 FLT_EPSILON
        return now_us - fused_us > min_us and (changed or now_us - fused_us > 2 * min_us)

    def _settle(self, now_us: int) -> None:
        if self.stale(now_us):
            self.velocity_ned_mps = self.acceleration_ned_mps2 = (0.0, 0.0, 0.0)
        if not self.valid:
            self.reset()
            self._last_us = now_us
