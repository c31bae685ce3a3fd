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


def test_the_emitters_bench_builds_maps_as_the_command_line_does_and_tests_each_setting(tmp_path):
    from tools import cli

    for seed in (1, 2):
        assert cli.main(["map", "new", "--task", "arm", "--variation", "cmame", "--evals", "1200", "--seed", str(seed),
                         "--workers", "1", "--out", str(tmp_path / f"arm-seed{seed}.npz")]) == 0
    built = bench_map_elites.bench_emitters(1200, "arm", seeds=(1, 2), settings=({"emitters": 3},))
    read = bench_map_elites.bench_emitters(1200, "arm", seeds=(1, 2), settings=({"emitters": 3},),
                                           baseline=str(tmp_path / "arm-seed{seed}.npz"))
    assert built["rows"] == read["rows"]  # the default's maps, built here, are the command line's maps
    assert [r["setting"] for r in read["rows"]] == ["default", "default", "emitters 3", "emitters 3"]
    other = read["summary"][1]
    assert other["setting"] == "emitters 3" and set(other["p"]) == {"coverage", "qd_score", "best"}
    assert all(0 < p <= 1 for ways in other["p"].values() for p in ways.values())
    with pytest.raises(SystemExit, match="not a default CMA-ME map of 2000 evaluations or more"):
        bench_map_elites.bench_emitters(2000, "arm", seeds=(1,), settings=(), baseline=str(tmp_path / "arm-seed{seed}.npz"))
    with pytest.raises(SystemExit, match="no map matches"):
        bench_map_elites.bench_emitters(1200, "arm", seeds=(1,), settings=(), baseline=str(tmp_path / "x-seed{seed}.npz"))


def test_emitter_settings_read_from_the_command_line():
    assert bench_map_elites._setting("emitters=5, sigma0=0.2") == {"emitters": 5, "sigma0": 0.2}
    assert isinstance(bench_map_elites._setting("emitters=5")["emitters"], int)  # CMAImprovement wants an int
    assert bench_map_elites._setting_name({"emitters": 5, "sigma0": 0.2}) == "emitters 5, sigma0 0.2"


def test_the_emitters_bench_measures_a_longer_run_on_its_curve_at_the_budget(tmp_path):
    from tools import cli

    def build(name, evals, *extra):
        for seed in (1, 2):
            out = tmp_path / f"{name}-seed{seed}.npz"
            curve = ["--metrics", str(out.with_suffix(".metrics.jsonl"))]  # beside the map, as a protocol logs it
            assert cli.main(["map", "new", "--task", "arm", "--variation", "cmame", "--evals", str(evals), "--seed",
                             str(seed), "--workers", "1", "--out", str(out), *extra, *curve]) == 0
        return str(tmp_path / f"{name}-seed{{seed}}.npz")

    short = build("short", 1200)
    long = build("long", 2400, "--checkpoint-every", "1200")
    at_budget = bench_map_elites.bench_emitters(1200, "arm", seeds=(1,), settings=(), baseline=short)
    past_it = bench_map_elites.bench_emitters(1200, "arm", seeds=(1,), settings=(), baseline=long)
    assert past_it["rows"] == at_budget["rows"]  # the long run's maps, as they were at 1,200 evaluations
    with pytest.raises(SystemExit, match="logs its measures at 1000"):
        bench_map_elites.bench_emitters(1000, "arm", seeds=(1,), settings=(), baseline=long)
