"""The statistics the reports put behind their claims: the thesis' median [5th; 95th percentile], a bootstrap
confidence interval for a median, and one-sided rank tests (Wilcoxon signed-rank for paired samples,
Mann-Whitney U for independent ones).

A claim that one method beats another rests on :func:`compare`; a difference is reported as such only when its
p-value is below :data:`SIGNIFICANCE`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy import stats

SIGNIFICANCE = 0.05
"""The level below which a one-sided test's p-value counts as a difference."""


def finite(values: Sequence[float | None]) -> np.ndarray:
    """The finite values, as floats (a run that measured nothing is None or NaN and is left out)."""
    return np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)


def spread(values: Sequence[float | None]) -> tuple[float, float, float]:
    """Median, 5th and 95th percentiles (linear interpolation), NaN for no values."""
    v = finite(values)
    if v.size == 0:
        return math.nan, math.nan, math.nan
    return float(np.median(v)), float(np.percentile(v, 5)), float(np.percentile(v, 95))


def median_ci(values: Sequence[float | None], level: float = 0.95, resamples: int = 9_999,
              seed: int = 0) -> tuple[float, float]:
    """A percentile-bootstrap confidence interval of the median (NaN with fewer than two values)."""
    v = finite(values)
    if v.size < 2:
        return math.nan, math.nan
    if np.all(v == v[0]):
        return float(v[0]), float(v[0])
    result = stats.bootstrap((v,), np.median, confidence_level=level, n_resamples=resamples, method="percentile",
                             random_state=np.random.default_rng(seed))
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


@dataclass(frozen=True)
class Test:
    """A one-sided rank test of "``a`` is larger than ``b``" (or smaller, by ``alternative``)."""

    test: str  # "wilcoxon" (paired) or "mann-whitney"
    alternative: str  # "greater" or "less": a's values against b's
    n: int  # pairs (paired) or the smaller sample
    statistic: float
    p: float

    @property
    def significant(self) -> bool:
        return self.p < SIGNIFICANCE

    def to_json(self) -> dict[str, Any]:
        return {**asdict(self), "significant": self.significant}


def compare(a: Sequence[float | None], b: Sequence[float | None], paired: bool,
            alternative: str = "greater") -> Test:
    """One-sided Wilcoxon signed-rank (``paired``: a[i] and b[i] come from the same run; pairs with a
    missing value are dropped) or Mann-Whitney U test. Equal samples give p = 1: no evidence of a
    difference. p is NaN with no data to test."""
    if alternative not in ("greater", "less"):
        raise ValueError(f"alternative must be 'greater' or 'less', got {alternative!r}")
    if paired:
        if len(a) != len(b):
            raise ValueError(f"paired samples of different lengths ({len(a)} and {len(b)})")
        pairs = np.asarray([(x, y) for x, y in zip(a, b, strict=True) if x is not None and y is not None
                            and math.isfinite(x) and math.isfinite(y)], dtype=float).reshape(-1, 2)
        n = len(pairs)
        if n == 0:
            return Test("wilcoxon", alternative, 0, math.nan, math.nan)
        if np.all(pairs[:, 0] == pairs[:, 1]):
            return Test("wilcoxon", alternative, n, 0.0, 1.0)
        result = stats.wilcoxon(pairs[:, 0], pairs[:, 1], alternative=alternative)
        return Test("wilcoxon", alternative, n, float(result.statistic), float(result.pvalue))
    x, y = finite(a), finite(b)
    n = int(min(x.size, y.size))
    if n == 0:
        return Test("mann-whitney", alternative, 0, math.nan, math.nan)
    result = stats.mannwhitneyu(x, y, alternative=alternative)
    return Test("mann-whitney", alternative, n, float(result.statistic), float(result.pvalue))


def smallest_rank_p(n1: int, n2: int) -> float:
    """The smallest p a one-sided Mann-Whitney test of samples of ``n1`` and ``n2`` can give (no overlap, no
    ties): below ``SIGNIFICANCE`` only from about 3 against 4, so a report can say when seeds are too few."""
    return 1 / math.comb(n1 + n2, n1) if n1 and n2 else 1.0


def describe(values: Sequence[float | None], seed: int = 0) -> dict[str, Any]:
    """What a report's cell needs: n, median, 5th and 95th percentiles, and the median's 95% interval."""
    med, p5, p95 = spread(values)
    lo, hi = median_ci(values, seed=seed)
    return {"n": int(finite(values).size), "median": med, "p5": p5, "p95": p95, "ci_low": lo, "ci_high": hi}


def proportion_ci(successes: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The Clopper-Pearson (exact) interval of a success rate; NaN with no trials."""
    if n == 0:
        return math.nan, math.nan
    interval = stats.binomtest(int(successes), int(n)).proportion_ci(confidence_level=level, method="exact")
    return float(interval.low), float(interval.high)


def compare_successes(a: Sequence[bool], b: Sequence[bool]) -> Test:
    """Exact one-sided McNemar test of "``a`` succeeds more often than ``b``" on paired runs: of the runs
    where only one succeeds, is ``a`` the one more often than chance?"""
    if len(a) != len(b):
        raise ValueError(f"paired samples of different lengths ({len(a)} and {len(b)})")
    only_a = sum(bool(x) and not bool(y) for x, y in zip(a, b, strict=True))
    only_b = sum(bool(y) and not bool(x) for x, y in zip(a, b, strict=True))
    if only_a + only_b == 0:
        return Test("mcnemar", "greater", len(a), 0.0, 1.0)
    p = stats.binomtest(only_a, only_a + only_b, 0.5, alternative="greater").pvalue
    return Test("mcnemar", "greater", len(a), float(only_a), float(p))
