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
    def measured(rows):  # what the maps hold (the rows read from a baseline do not say which code built them)
        return [{k: v for k, v in r.items() if k != "built_on"} for r in rows]

    assert measured(built["rows"]) == measured(read["rows"])  # the default's maps, built here, are the command line's
    assert [r["setting"] for r in read["rows"]] == ["default", "default", "emitters 3", "emitters 3"]
    other = read["summary"][1]
    assert other["setting"] == "emitters 3" and set(other["p"]) == {"coverage", "qd_score", "best"}
    assert all(0 < p <= 1 for ways in other["p"].values() for p in ways.values())
    with pytest.raises(SystemExit, match="not a default CMA-ME map of 2000 evaluations or more"):
        bench_map_elites.bench_emitters(2000, "arm", seeds=(1,), settings=(), baseline=str(tmp_path / "arm-seed{seed}.npz"))
    with pytest.raises(SystemExit, match="no map matches"):
        bench_map_elites.bench_emitters(1200, "arm", seeds=(1,), settings=(), baseline=str(tmp_path / "x-seed{seed}.npz"))


def test_an_emitters_study_cut_off_builds_only_the_maps_it_lacks(tmp_path, monkeypatch):
    rows = tmp_path / "rows.jsonl"
    whole = bench_map_elites.bench_emitters(800, "arm", seeds=(1, 2), settings=({"emitters": 3},), rows_file=rows)
    lines = rows.read_text().splitlines()
    assert len(lines) == 4  # one per map: the default's two, the setting's two
    rows.write_text("\n".join(lines[:2]) + "\n" + lines[2][:25])  # killed while writing the third
    built = []
    run = bench_map_elites.MapElites.run
    monkeypatch.setattr(bench_map_elites.MapElites, "run", lambda self, *a, **k: built.append(1) or run(self, *a, **k))
    again = bench_map_elites.bench_emitters(800, "arm", seeds=(1, 2), settings=({"emitters": 3},), rows_file=rows)
    assert len(built) == 2 and again["rows"] == whole["rows"] and again["summary"] == whole["summary"]
    assert rows.read_text().splitlines() == lines  # the cut-off line gave way to its map's whole one
    with pytest.raises(SystemExit, match="arm at 800 evaluations, where this run builds arm at 1200"):
        bench_map_elites.bench_emitters(1200, "arm", seeds=(1,), settings=(), rows_file=rows)


def test_an_emitters_study_cut_off_mid_map_continues_it_from_its_checkpoint(tmp_path):
    from learning import mapfile
    from tools.mapbuild import MapRun, build_map
    from tools.scenarios import map_task

    whole = bench_map_elites.bench_emitters(1200, "arm", seeds=(1,), settings=({"emitters": 3},))
    maps = tmp_path / "maps"
    maps.mkdir()
    cut = maps / "arm-cmame-emitters-3-seed1.npz"  # as a run cut off at its checkpoint of 800 leaves it
    build_map(cut, MapRun("arm", 800, seed=1, variation="cmame", settings={"emitters": 3}, workers=1,
                          checkpoint_every=400), lambda: map_task("arm"))
    again = bench_map_elites.bench_emitters(1200, "arm", seeds=(1,), settings=({"emitters": 3},), maps_dir=maps)
    assert again["rows"] == whole["rows"]  # continued, it is the map an uninterrupted run builds
    assert mapfile.load(cut).evaluations == 1200 and (maps / "arm-cmame-default-seed1.npz").exists()
    assert mapfile.load(cut).state["variation"]["emitters"] == 3


def test_emitter_settings_are_named_and_a_wrong_one_is_refused_before_any_map(tmp_path):
    assert bench_map_elites._setting_name({"emitters": 5, "sigma0": 0.2}) == "emitters 5, sigma0 0.2"
    assert bench_map_elites._setting_name({"learn_from": "clipped"}) == "learn_from clipped"
    assert bench_map_elites._setting_slug({"sigma0": 0.2, "optimizing": 2}) == "sigma0-0.2-optimizing-2"
    assert bench_map_elites._setting_slug({}) == "default"
    rows = tmp_path / "rows.jsonl"
    with pytest.raises(SystemExit, match="--settings: CMAImprovement has no setting sigma; its settings: emitters"):
        bench_map_elites.bench_emitters(800, "arm", seeds=(1,), settings=({"emitters": 3}, {"sigma": 0.2}),
                                        rows_file=rows)
    assert not rows.exists()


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


def test_the_emitters_page_says_what_each_test_found_and_follows_a_setting_across_budgets(tmp_path, monkeypatch):
    from tools import mapbuild

    monkeypatch.setattr(mapbuild, "code_version", lambda: {"commit": "abc1234", "changes": False})
    runs = [bench_map_elites.bench_emitters(evals, "arm", seeds=(1, 2), settings=({"emitters": 3},)) for evals in (1200, 800)]
    assert all(r["built_on"] == ["abc1234"] for run in runs for r in run["rows"])
    page = bench_map_elites.emitters_page(runs, "settings.png")
    assert "![each map's coverage, QD-score and best elite, by setting and budget](settings.png)" in page
    bench_map_elites.plot_emitters(runs, tmp_path / "settings.png")
    assert (tmp_path / "settings.png").read_bytes()[:4] == b"\x89PNG"
    assert page.index("## 800 evaluations: emitters 3") < page.index("## 1,200 evaluations: emitters 3") < page.index("## Across")
    assert "--evals 800 --seeds 1,2 --settings 'emitters=3'" in page and "built by the same run" in page
    assert page.count("; its maps built on abc1234 (4 maps); the default maps built by the same run") == 2
    across = page[page.index("## Across budgets"):]
    assert across.count("- `emitters 3` against the default") == 1
    for run in runs:
        entry = run["summary"][1]
        p = entry["p"]["coverage"]
        said = ("higher" if p["greater"] < 0.05 else "lower" if p["less"] < 0.05 else "no difference at 0.05")
        assert f"- `emitters 3`: coverage {said}" in page
        ratio = entry["coverage"]["median"] / run["summary"][0]["coverage"]["median"]
        assert f"{ratio:.2f}x at {run['evaluations']:,} (" in across


def test_the_committed_emitters_page_is_what_from_json_writes():
    import json
    from pathlib import Path

    docs = Path(__file__).resolve().parents[2] / "docs"
    runs = [json.loads(path.read_text()) for path in sorted(docs.glob("cmame-settings-hexapod*.json"))]
    assert (docs / "cmame-settings-hexapod.md").read_text() == bench_map_elites.emitters_page(
        runs, "cmame-settings-hexapod.png")
    assert (docs / "cmame-settings-hexapod.png").exists()


def test_the_optimum_bench_never_ends_below_its_start_and_repeats_with_its_seed(tmp_path):
    first = bench_map_elites.bench_optimum(60, seeds=(1,), starts=("tripod",), population=20)
    again = bench_map_elites.bench_optimum(60, seeds=(1,), starts=("tripod",), population=20)
    run = first["runs"][0]
    assert first["tripod"]["valid"] and run["best"] >= first["tripod"]["performance"]
    assert [e for e, _ in run["curve"]] == [20, 40, 60]
    assert all(a <= b for (_, a), (_, b) in zip(run["curve"], run["curve"][1:], strict=False))
    assert run["best"] == run["curve"][-1][1] and run == again["runs"][0]
    assert first["summary"]["tripod"]["median"] == run["best"]
    page = bench_map_elites.optimum_page(first, "optimum.png")
    tripod = first["tripod"]["performance"]
    assert f"| tripod | 1 | {run['best']:.2f} [{run['best']:.2f}; {run['best']:.2f}] | {run['best']:.2f} |" in page
    assert f"| the reference tripod itself | 1 | {tripod:.2f} |" in page and "| 2.09-2.3 |" in page
    assert f"{run['best'] / tripod:.2f}x the tripod's {tripod:.2f} m" in page
    bench_map_elites.plot_optimum(first, tmp_path / "optimum.png")
    assert (tmp_path / "optimum.png").stat().st_size > 0


def test_the_committed_optimum_page_is_what_from_json_writes():
    import json
    from pathlib import Path

    docs = Path(__file__).resolve().parents[2] / "docs"
    doc = json.loads((docs / "gait-optimum-hexapod.json").read_text())
    assert (docs / "gait-optimum-hexapod.md").read_text() == bench_map_elites.optimum_page(doc, "gait-optimum-hexapod.png")


def test_sigterm_saves_the_map_a_study_is_building(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    from learning import mapfile

    repo = Path(__file__).resolve().parents[2]
    maps, rows = tmp_path / "maps", tmp_path / "rows.jsonl"
    argv = [sys.executable, "bench/bench_map_elites.py", "emitters", "--task", "arm", "--evals", "2000000",
            "--seeds", "1", "--settings", "emitters=3", "--maps", str(maps), "--rows", str(rows)]
    study = subprocess.Popen(argv, cwd=repo, env=dict(os.environ, PYTHONPATH=str(repo)), stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
    lock = maps / ".arm-cmame-default-seed1.npz.lock"
    deadline = time.monotonic() + 120
    while not lock.exists() and time.monotonic() < deadline:  # the first map is being built
        assert study.poll() is None, study.stderr.read()
        time.sleep(0.1)
    time.sleep(2.0)
    study.send_signal(signal.SIGTERM)
    assert study.wait(timeout=60) == 128 + signal.SIGTERM
    saved = mapfile.load(maps / "arm-cmame-default-seed1.npz")
    assert 0 < saved.evaluations < 2_000_000 and not saved.metadata["complete"]
    err = study.stderr.read()  # saved as of its last whole batch; stopped while taking one in: its last checkpoint
    assert f"saved {saved.evaluations} evaluations" in err or ("saved" not in err and saved.evaluations % 10_000 == 0)
    assert not rows.exists()  # no map finished
