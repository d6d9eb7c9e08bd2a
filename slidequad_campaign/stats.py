"""Confidence intervals and paired tests for campaign metrics: arrays in, numbers out (numpy and scipy only).

Every function drops NaN (a failed run has no metric) and treats bools as 0/1, so `m.completed` goes through the
same code as the distances.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

NAN = float("nan")


def _floats(values) -> np.ndarray:
    return np.asarray(values, dtype=float)


def mean_interval(values, level: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high): the Student-t interval of the mean; NaN bounds for one value, all NaN for none."""
    x = _floats(values)
    x = x[~np.isnan(x)]
    if x.size == 0:
        return NAN, NAN, NAN
    mean = float(x.mean())
    if x.size < 2:
        return mean, NAN, NAN
    half = stats.t.ppf(0.5 + level / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
    return mean, mean - half, mean + half


def proportion_interval(successes: int, n: int, level: float = 0.95) -> tuple[float, float, float]:
    """(rate, low, high): the Wilson score interval, which stays inside [0, 1] and is honest at 0/n and n/n."""
    if n == 0:
        return NAN, NAN, NAN
    ci = stats.binomtest(int(successes), int(n)).proportion_ci(confidence_level=level, method="wilson")
    return successes / n, float(ci.low), float(ci.high)


@dataclass(frozen=True)
class PairedComparison:
    """a - b over pairs matched by seed. `share_a_better`: the share of pairs where a beats b (strictly)."""

    n: int
    mean_difference: float
    ci_low: float
    ci_high: float
    t_p: float
    wilcoxon_p: float
    share_a_better: float
    higher_is_better: bool

    @property
    def verdict(self) -> str:
        """"better"/"worse" when the interval of the mean difference excludes 0, from a's point of view."""
        if self.ci_high < 0 or self.ci_low > 0:
            a_higher = self.ci_low > 0
            return "better" if a_higher == self.higher_is_better else "worse"
        return "no significant difference"  # includes 0, or too few pairs to tell (NaN bounds)


def _t_test_p(a: np.ndarray, b: np.ndarray) -> float:
    d = a - b
    if d.size < 2:
        return NAN
    if np.ptp(d) <= 1e-12 * np.abs(d).max():  # no spread (to rounding): t is 0/0 if every d is 0, else infinite
        return NAN if np.all(d == 0) else 0.0
    return float(stats.ttest_rel(a, b).pvalue)


def _wilcoxon_p(d: np.ndarray) -> float:
    """Exact for up to 50 distinct non-zero differences; else the normal approximation with its tie correction
    (scipy's own choice there, a permutation test, takes seconds and draws random numbers)."""
    if d.size < 2 or np.all(d == 0):
        return NAN
    exact = d.size <= 50 and np.all(d != 0) and np.unique(np.abs(d)).size == d.size
    return float(stats.wilcoxon(d, method="exact" if exact else "approx").pvalue)


def paired_comparison(a, b, level: float = 0.95, higher_is_better: bool = False) -> PairedComparison:
    """Compare a with b pair by pair (same index = same seed); pairs with a NaN on either side are dropped."""
    a, b = _floats(a), _floats(b)
    if a.shape != b.shape:
        raise ValueError(f"paired arrays differ in length: {a.shape} vs {b.shape}")
    keep = ~(np.isnan(a) | np.isnan(b))
    a, b = a[keep], b[keep]
    d = a - b
    mean, low, high = mean_interval(d, level)
    better = (a > b) if higher_is_better else (a < b)
    return PairedComparison(
        n=int(d.size),
        mean_difference=mean,
        ci_low=low,
        ci_high=high,
        t_p=_t_test_p(a, b),
        wilcoxon_p=_wilcoxon_p(d),
        share_a_better=float(better.mean()) if d.size else NAN,
        higher_is_better=higher_is_better,
    )
