"""The MAP-Elites benchmarks run, and measure what they say they measure."""

from __future__ import annotations

import pytest

from bench import bench_map_elites
from learning.variation import CHOICES


def test_the_variation_bench_times_every_operator_a_map_can_name():
    rows = bench_map_elites.bench_variation(batch=20, dim=3, batches=2)
    assert [r["operator"] for r in rows] == list(CHOICES)
    for row in rows:
        assert row["ms_per_batch"] > 0 and row["us_per_offspring"] == pytest.approx(1e3 * row["ms_per_batch"] / 20)
