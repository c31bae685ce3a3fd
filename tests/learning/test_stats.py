"""The report statistics against exact references: the exact null distributions of the rank tests on small
samples, numpy's percentiles, and what a bootstrap interval must contain."""

from __future__ import annotations

import math

import numpy as np
import pytest

from learning.stats import compare, describe, median_ci, smallest_rank_p, spread


def test_spread_is_the_median_and_numpys_5th_and_95th_percentiles():
    v = np.random.default_rng(1).normal(size=37)
    assert spread(list(v) + [None, math.nan]) == (np.median(v), np.percentile(v, 5), np.percentile(v, 95))
    assert all(math.isnan(x) for x in spread([]))


def test_wilcoxon_one_sided_p_is_exact_on_a_small_sample():
    # five pairs all in favour of a: the exact one-sided p is 1 / 2^5
    t = compare([2, 3, 4, 5, 6], [1, 1, 1, 1, 1.5], paired=True)
    assert t.test == "wilcoxon" and t.n == 5
    assert t.p == pytest.approx(1 / 32) and t.significant
    assert compare([2, 3, 4, 5, 6], [1, 1, 1, 1, 1.5], paired=True, alternative="less").p == pytest.approx(1.0)


def test_paired_test_drops_incomplete_pairs_and_equal_samples_give_no_evidence():
    assert compare([1.0, None, 3.0], [0.5, 2.0, math.nan], paired=True).n == 1
    equal = compare([1, 2, 3], [1, 2, 3], paired=True)
    assert equal.p == 1.0 and not equal.significant
    assert math.isnan(compare([None], [1.0], paired=True).p)
    with pytest.raises(ValueError, match="different lengths"):
        compare([1, 2], [1], paired=True)


def test_mann_whitney_three_against_three_cannot_go_below_one_in_twenty():
    t = compare([4, 5, 6], [1, 2, 3], paired=False)
    assert t.test == "mann-whitney" and t.p == pytest.approx(1 / math.comb(6, 3))
    assert not t.significant  # the reports say why three seeds cannot show a difference


def test_bootstrap_interval_contains_the_median_and_narrows_with_more_data():
    rng = np.random.default_rng(0)
    small, large = rng.normal(size=10), rng.normal(size=400)
    lo, hi = median_ci(small)
    assert lo <= np.median(small) <= hi
    lo2, hi2 = median_ci(large)
    assert lo2 <= np.median(large) <= hi2 and hi2 - lo2 < hi - lo
    assert median_ci([2.0, 2.0, 2.0]) == (2.0, 2.0)
    assert all(math.isnan(x) for x in median_ci([1.0]))
    assert median_ci(small, seed=4) == median_ci(small, seed=4)


def test_describe_counts_only_measured_values():
    d = describe([1.0, 2.0, None, 3.0])
    assert d["n"] == 3 and d["median"] == 2.0 and d["ci_low"] <= 2.0 <= d["ci_high"]


def test_exact_mcnemar_counts_only_the_runs_where_one_method_alone_succeeds():
    from learning.stats import compare_successes

    a = [True] * 6 + [False] * 4
    b = [False] * 6 + [False] * 4  # a alone succeeds in 6 runs, b alone in none: p = 1 / 2^6
    assert compare_successes(a, b).p == pytest.approx(1 / 64)
    assert compare_successes(a, a).p == 1.0
    assert compare_successes(b, a).p == pytest.approx(1.0)


def test_clopper_pearson_interval_matches_its_closed_form_at_the_edges():
    from learning.stats import proportion_ci

    lo, hi = proportion_ci(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 10))
    lo, hi = proportion_ci(10, 10)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / 10))
    assert all(math.isnan(x) for x in proportion_ci(0, 0))


@pytest.mark.parametrize("n1, n2", [(2, 2), (3, 3), (2, 4), (3, 4), (5, 5)])
def test_the_smallest_rank_p_is_what_samples_apart_give(n1, n2):
    low, high = np.arange(n1, dtype=float), 10.0 + np.arange(n2)
    assert smallest_rank_p(n1, n2) == pytest.approx(compare(low, high, paired=False, alternative="less").p)
    assert smallest_rank_p(0, 3) == 1.0
