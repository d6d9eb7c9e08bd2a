"""The campaign statistics against closed forms, table values and a seeded coverage simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from slidequad_campaign.stats import mean_interval, paired_comparison, proportion_interval

T_975_DF4 = 2.776445  # Student t, 97.5 % quantile, 4 degrees of freedom (printed tables)
Z_975 = 1.959964  # standard normal, 97.5 % quantile


def test_the_t_interval_of_a_known_sample_is_the_hand_computed_one():
    mean, low, high = mean_interval([1.0, 2.0, 3.0, 4.0, 5.0])
    half = T_975_DF4 * math.sqrt(2.5) / math.sqrt(5)  # sample variance of 1..5 is 2.5
    assert mean == 3.0
    assert low == pytest.approx(3.0 - half, abs=1e-5)
    assert high == pytest.approx(3.0 + half, abs=1e-5)


def test_nan_values_are_dropped_and_one_value_has_no_interval():
    assert mean_interval([1.0, np.nan, 2.0, 3.0, np.nan, 4.0, 5.0]) == mean_interval([1.0, 2.0, 3.0, 4.0, 5.0])
    mean, low, high = mean_interval([7.5, np.nan])
    assert mean == 7.5 and math.isnan(low) and math.isnan(high)
    assert all(math.isnan(v) for v in mean_interval([]))


def _wilson(k: int, n: int, z: float = Z_975) -> tuple[float, float]:
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


@pytest.mark.parametrize("k, n", [(7, 10), (0, 10), (10, 10), (1, 3), (45, 60)])
def test_the_proportion_interval_is_wilson_s_closed_form(k, n):
    rate, low, high = proportion_interval(k, n)
    want_low, want_high = _wilson(k, n)
    assert rate == k / n
    assert low == pytest.approx(want_low, abs=1e-6)
    assert high == pytest.approx(want_high, abs=1e-6)


def test_no_run_gives_no_rate():
    assert all(math.isnan(v) for v in proportion_interval(0, 0))


def test_about_95_percent_of_t_intervals_contain_the_true_mean():
    rng = np.random.default_rng(20240613)
    trials, true_mean = 2000, 3.0
    samples = rng.normal(true_mean, 2.0, size=(trials, 8))
    hits = sum(low <= true_mean <= high for _, low, high in map(mean_interval, samples))
    tolerance = 4 * math.sqrt(trials * 0.95 * 0.05)  # four binomial standard deviations
    assert abs(hits - 0.95 * trials) < tolerance, hits


def test_a_90_percent_interval_is_narrower_than_the_95_percent_one():
    values = [0.3, 1.2, 0.8, 2.2, 1.7, 0.9]
    _, low90, high90 = mean_interval(values, level=0.90)
    _, low95, high95 = mean_interval(values, level=0.95)
    assert low95 < low90 < high90 < high95


def test_a_known_downward_shift_is_better_and_upward_is_worse():
    rng = np.random.default_rng(3)
    b = rng.normal(1.0, 0.5, 20)  # large spread between seeds ...
    a = b - 0.2 + rng.normal(0.0, 0.02, 20)  # ... but a small, steady shift seed by seed
    lower = paired_comparison(a, b)
    d = a - b
    t = d.mean() / (d.std(ddof=1) / math.sqrt(d.size))
    assert lower.n == 20
    assert lower.mean_difference == pytest.approx(d.mean())
    assert lower.ci_high < 0
    assert lower.t_p == pytest.approx(2 * stats.t.sf(abs(t), d.size - 1), rel=1e-6)
    assert lower.wilcoxon_p < 0.01
    assert lower.share_a_better == 1.0
    assert lower.verdict == "better"
    assert paired_comparison(b, a).verdict == "worse"
    assert paired_comparison(b, a).share_a_better == 0.0


def test_identical_arrays_show_no_difference_and_undefined_tests():
    a = np.array([0.4, 0.9, 1.3, 0.2])
    same = paired_comparison(a, a.copy())
    assert same.verdict == "no significant difference"
    assert same.mean_difference == 0.0 and same.ci_low == 0.0 and same.ci_high == 0.0
    assert math.isnan(same.t_p) and math.isnan(same.wilcoxon_p)
    assert same.share_a_better == 0.0


def test_noise_without_a_shift_is_no_significant_difference():
    rng = np.random.default_rng(11)
    b = rng.normal(1.0, 0.3, 12)
    a = b + np.array([0.1, -0.1] * 6)
    result = paired_comparison(a, b)
    assert result.ci_low < 0 < result.ci_high
    assert result.verdict == "no significant difference"
    assert result.share_a_better == 0.5


def test_pairs_with_a_nan_on_either_side_are_dropped():
    a = [1.0, np.nan, 3.0, 4.0, 5.0]
    b = [1.5, 2.0, np.nan, 4.5, 5.25]
    result = paired_comparison(a, b)
    assert result.n == 3
    assert result.mean_difference == pytest.approx((-0.5 - 0.5 - 0.25) / 3)


def test_too_few_pairs_are_handled_without_a_verdict():
    one = paired_comparison([1.0], [2.0])
    assert one.n == 1 and one.mean_difference == -1.0
    assert math.isnan(one.ci_low) and math.isnan(one.t_p) and math.isnan(one.wilcoxon_p)
    assert one.verdict == "no significant difference"
    none = paired_comparison([np.nan], [2.0])
    assert none.n == 0 and math.isnan(none.share_a_better)


def test_bools_compare_as_0_and_1_with_higher_better():
    a = [True] * 10
    b = [True] * 5 + [False] * 5
    result = paired_comparison(a, b, higher_is_better=True)
    assert result.mean_difference == 0.5
    assert result.share_a_better == 0.5
    assert result.verdict == "better"
    assert paired_comparison(b, a, higher_is_better=True).verdict == "worse"


def test_a_constant_non_zero_difference_is_certain():
    result = paired_comparison([2.0, 3.0, 4.0], [1.0, 2.0, 3.0])
    assert result.t_p == 0.0 and result.ci_low == result.ci_high == 1.0
    assert result.verdict == "worse"


def test_arrays_of_different_lengths_are_refused():
    with pytest.raises(ValueError, match="differ in length"):
        paired_comparison([1.0, 2.0], [1.0])


def test_the_wilcoxon_p_is_exact_without_ties_and_normal_with_them():
    # five positive differences: only 1 of the 2**5 equally likely sign patterns is as extreme on each side
    assert paired_comparison([2.0, 4.0, 6.0, 8.0, 10.0], [1.0, 2.0, 3.0, 4.0, 5.0]).wilcoxon_p == pytest.approx(
        2 / 2**5)
    # eight tied |d| = 1 (rank 4.5 each), seven positive: W+ = 31.5, mean 18, variance 51 - (8**3 - 8) / 48
    z = (31.5 - 18.0) / math.sqrt(51.0 - 504.0 / 48.0)
    a = [1.0] * 7 + [0.0]
    b = [0.0] * 7 + [1.0]
    assert paired_comparison(a, b).wilcoxon_p == pytest.approx(2 * stats.norm.sf(z), rel=1e-9)
