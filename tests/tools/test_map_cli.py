"""`adapt map new|info|plot|compare` on fake simulators (fast), plus the real arm end to end."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from learning import mapfile
from learning.archive import GridArchive
from learning.tasks import ArmTask, HexapodDutyTask, HexapodEndpointTask, HexapodOrientationTask
from tests.learning.test_tasks import FakeArm, FakeHexapod
from tools import cli, cmd_map

FAKES = {
    "arm": lambda: ArmTask(FakeArm(), bins=30),
    "hexapod-duty": lambda: HexapodDutyTask(FakeHexapod("36")),
    "hexapod-orientation": lambda: HexapodOrientationTask(FakeHexapod("36")),
    "hexapod-endpoint": lambda: HexapodEndpointTask(FakeHexapod("24"), contact_steps=FakeHexapod.steps),
}


@pytest.fixture
def fake_sim(monkeypatch):
    monkeypatch.setattr(cmd_map, "build_task", lambda name, **engine: FAKES[name]())


def _run(capsys, *argv: str) -> tuple[int, dict | str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    doc = json.loads(out) if "--json" in argv and out.strip() else out
    return code, doc, err


def _new(capsys, path, task="arm", evals=1200, *extra: str) -> dict:
    code, doc, err = _run(capsys, "map", "new", "--task", task, "--evals", str(evals), "--out", str(path),
                          "--workers", "1", "--seed", "3", "--json", *extra)
    assert code == 0, err
    return doc


def test_new_then_info_report_the_required_keys(fake_sim, capsys, tmp_path):
    path = tmp_path / "arm.npz"
    doc = _new(capsys, path)
    assert doc["evaluations"] == 1200 and doc["complete"] is True and doc["cells"] == 900
    code, info, _ = _run(capsys, "map", "info", str(path), "--json")
    assert code == 0
    for key in ("cells", "filled", "coverage", "qd_score", "best", "evaluations"):
        assert key in info
    assert info["filled"] == len(mapfile.load(path)) and info["coverage"] == info["filled"] / 900
    code, text, _ = _run(capsys, "map", "info", str(path))
    assert "coverage" in text and "qd_score" in text and "yes (1,200 of 1,200 evaluations)" in text


def test_info_on_a_checkpoint_says_how_far_its_run_has_to_go(capsys, tmp_path):
    path = mapfile.save(tmp_path / "part.npz", GridArchive([4], [0.0], [1.0], 2),
                        {"task": "arm", "evaluations": 60200, "target_evaluations": 100200, "complete": False})
    code, text, _ = _run(capsys, "map", "info", str(path))
    assert code == 0 and "no: 60,200 of 100,200 evaluations (a checkpoint: resuming its run continues it)" in text


def test_a_map_records_the_commits_that_built_it_and_what_each_did(fake_sim, capsys, tmp_path, monkeypatch):
    from tools import mapbuild

    path, commit = tmp_path / "arm.npz", {"commit": "aaaaaaa", "changes": False}
    monkeypatch.setattr(mapbuild, "code_version", lambda: dict(commit))
    _new(capsys, path, "arm", 1200)
    _new(capsys, path, "arm", 1600, "--resume")  # the same code: one stretch
    assert mapfile.load(path).metadata["code"] == [{**commit, "from": 0, "to": 1600}]
    commit.update(commit="bbbbbbb", changes=True)
    _new(capsys, path, "arm", 2000, "--resume")
    assert [(c["commit"], c["from"], c["to"]) for c in mapfile.load(path).metadata["code"]] == [
        ("aaaaaaa", 0, 1600), ("bbbbbbb", 1600, 2000)]
    code, text, _ = _run(capsys, "map", "info", str(path))
    assert "aaaaaaa (0 to 1,600), bbbbbbb with uncommitted code (1,600 to 2,000)" in text
    monkeypatch.setattr(mapbuild, "code_version", lambda: None)  # an installed package: the record stays
    _new(capsys, path, "arm", 2400, "--resume")
    assert len(mapfile.load(path).metadata["code"]) == 2
    old = tmp_path / "old.npz"  # made before maps recorded their code, then resumed
    _new(capsys, old, "arm", 1200)
    monkeypatch.setattr(mapbuild, "code_version", lambda: dict(commit))
    _new(capsys, old, "arm", 1600, "--resume")
    assert "not recorded (0 to 1,200), bbbbbbb with uncommitted code (1,200 to 1,600)" in _run(
        capsys, "map", "info", str(old))[1]


def test_a_checkout_knows_its_commit():
    from pathlib import Path

    from tools.common import code_version

    repo = Path(cmd_map.__file__).resolve().parents[1]
    if not (repo / ".git").exists():
        pytest.skip("not a git checkout")
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=repo, capture_output=True, text=True)
    assert code_version()["commit"] == head.stdout.strip()


def test_the_real_arm_builds_a_map_and_logs_its_measures(capsys, tmp_path):
    path, log = tmp_path / "arm.npz", tmp_path / "arm.jsonl"
    code, doc, err = _run(capsys, "map", "new", "--task", "arm", "--evals", "4000", "--out", str(path),
                          "--workers", "1", "--checkpoint-every", "1000", "--metrics", str(log), "--json")
    assert code == 0, err
    assert doc["evaluations"] == 4000 and doc["filled"] > 500 and doc["cells"] == 100 * 100
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["evaluations"] for r in rows] == [1200, 2000, 3200, 4000]
    assert all(b["filled"] >= a["filled"] for a, b in zip(rows, rows[1:], strict=False))
    m = mapfile.load(path)
    assert np.hypot(*m.descriptors.T).max() <= 0.62 + 1e-9  # 8 links of 7.75 cm
    assert m.metadata["robot"] == "arm" and m.metadata["complete"]


def test_an_existing_map_is_not_overwritten_and_resume_extends_it(fake_sim, capsys, tmp_path):
    path = tmp_path / "arm.npz"
    _new(capsys, path, "arm", 1200)
    code, _, err = _run(capsys, "map", "new", "--task", "arm", "--evals", "2000", "--out", str(path))
    assert code == 2 and "--resume" in err and err.count("\n") == 1
    _new(capsys, path, "arm", 2000, "--resume")
    direct = tmp_path / "direct.npz"
    _new(capsys, direct, "arm", 2000)
    a, b = mapfile.load(path), mapfile.load(direct)
    assert np.array_equal(a.cells, b.cells) and np.array_equal(a.params, b.params)
    code, _, err = _run(capsys, "map", "new", "--task", "hexapod-duty", "--evals", "2400", "--out", str(path),
                        "--resume")
    assert code == 2 and "task" in err


def test_a_map_continues_only_on_the_mujoco_it_was_started_on(monkeypatch, capsys, tmp_path):
    def on(version: str, model: str = "fake-hexapod"):
        fake = FakeHexapod("36")
        fake.engine_info, fake.model_hash = {"engine": "cpu", "mujoco": version}, model
        monkeypatch.setattr(cmd_map, "build_task", lambda name, **engine: HexapodDutyTask(fake))

    path = tmp_path / "duty.npz"
    on("4.0.1")
    _new(capsys, path, "hexapod-duty", 400, "--batch", "200")
    assert mapfile.load(path).metadata["engine"]["mujoco"] == "4.0.1"
    on("4.2.0", model="fake-hexapod-on-4.2")  # the binary model, and so its hash, differs between versions
    code, _, err = _run(capsys, "map", "new", "--task", "hexapod-duty", "--evals", "600", "--out", str(path),
                        "--resume")
    assert code == 2 and err.count("\n") == 1
    assert "engine.mujoco" in err and "'4.0.1'" in err and "pip install mujoco==4.0.1" in err
    on("4.0.1", model="another-robot")  # same MuJoCo, other model: the model changed
    code, _, err = _run(capsys, "map", "new", "--task", "hexapod-duty", "--evals", "600", "--out", str(path),
                        "--resume")
    assert code == 2 and "the robot model changed since this map was started: start a new map" in err
    on("4.0.1")
    assert _new(capsys, path, "hexapod-duty", 600, "--resume")["evaluations"] == 600
    code, doc, _ = _run(capsys, "map", "info", str(path))
    assert code == 0 and "cpu (MuJoCo 4.0.1)" in doc


def test_a_map_that_does_not_name_its_mujoco_says_either_may_have_changed(monkeypatch, capsys, tmp_path):
    path = tmp_path / "old.npz"
    monkeypatch.setattr(cmd_map, "build_task", lambda name, **engine: HexapodDutyTask(FakeHexapod("36")))
    _new(capsys, path, "hexapod-duty", 400, "--batch", "200")  # the fake's engine names no MuJoCo
    fake = FakeHexapod("36")
    fake.engine_info, fake.model_hash = {"engine": "fake", "mujoco": "4.2.0"}, "other"
    monkeypatch.setattr(cmd_map, "build_task", lambda name, **engine: HexapodDutyTask(fake))
    code, _, err = _run(capsys, "map", "new", "--task", "hexapod-duty", "--evals", "600", "--out", str(path),
                        "--resume")
    assert code == 2 and "or MuJoCo did" in err and "install that MuJoCo" in err


def test_a_cmame_map_resumed_from_the_command_line_is_the_uninterrupted_one(fake_sim, capsys, tmp_path):
    whole, half = tmp_path / "whole.npz", tmp_path / "half.npz"
    doc = _new(capsys, whole, "hexapod-duty", 1400, "--variation", "cmame", "--batch", "200")
    assert doc["variation"] == "CMAImprovement"
    _new(capsys, half, "hexapod-duty", 800, "--variation", "cmame", "--batch", "200")
    _new(capsys, half, "hexapod-duty", 1400, "--resume")
    a, b = mapfile.load(whole), mapfile.load(half)
    assert np.array_equal(a.params, b.params) and np.array_equal(a.performance, b.performance)
    assert a.state["variation_state"] == b.state["variation_state"] and a.state["variation_state"][0] is not None


def test_a_map_resumes_with_the_settings_it_began_with_under_the_operator_s_name(fake_sim, capsys, tmp_path):
    path = tmp_path / "old.npz"
    _new(capsys, path, "hexapod-duty", 800, "--variation", "cmame", "--batch", "200")
    saved = mapfile.load(path)
    state = saved.state
    state["variation"]["learn_from"] = "clipped"  # a setting whose default changed after this map began
    mapfile.save(path, saved.archive(), saved.metadata, state)
    _new(capsys, path, "hexapod-duty", 1000, "--resume", "--variation", "cmame")
    assert mapfile.load(path).state["variation"]["learn_from"] == "clipped"


def test_operator_settings_change_the_run_are_recorded_and_kept_on_resume(fake_sim, capsys, tmp_path):
    path, default = tmp_path / "wide.npz", tmp_path / "default.npz"
    _new(capsys, path, "hexapod-duty", 800, "--variation", "cmame", "--batch", "200",
         "--variation-settings", "sigma0=0.3,optimizing=2")
    _new(capsys, default, "hexapod-duty", 800, "--variation", "cmame", "--batch", "200")
    saved = mapfile.load(path).state["variation"]
    assert (saved["sigma0"], saved["optimizing"], saved["emitters"]) == (0.3, 2, 10)
    assert not np.array_equal(mapfile.load(path).params, mapfile.load(default).params)
    code, info, _ = _run(capsys, "map", "info", str(path), "--json")
    assert info["variation_settings"] == {"emitters": 10, "sigma0": 0.3, "learn_from": "drawn", "optimizing": 2}
    code, text, _ = _run(capsys, "map", "info", str(path))
    assert "CMAImprovement (emitters 10, sigma0 0.3, learn_from drawn, optimizing 2)" in text
    code, _, err = _run(capsys, "map", "new", "--task", "hexapod-duty", "--evals", "1000", "--out", str(path),
                        "--resume", "--variation-settings", "sigma0=0.1")
    assert code == 2 and "state.variation.sigma0: expected sigma0 0.1, as asked, found 0.3" in err
    assert "drop --variation-settings" in err
    _new(capsys, path, "hexapod-duty", 1000, "--resume", "--variation-settings", "sigma0=0.3")
    assert mapfile.load(path).evaluations == 1000


def test_a_hexapod_duty_map_that_names_no_operator_gets_the_measured_settings(fake_sim, capsys, tmp_path):
    def settings(name, *extra):
        _new(capsys, tmp_path / name, "hexapod-duty", 400, "--batch", "200", *extra)
        saved = mapfile.load(tmp_path / name).state["variation"]
        return saved["operator"], saved["sigma0"], saved["optimizing"]

    assert settings("default.npz") == ("CMAImprovement", 0.2, 2)
    assert settings("named.npz", "--variation", "cmame") == ("CMAImprovement", 0.1, 0)  # the operator's own
    assert settings("changed.npz", "--variation-settings", "optimizing=0") == ("CMAImprovement", 0.2, 0)
    settings("spelt.npz", "--variation", "cmame", "--variation-settings", "sigma0=0.2,optimizing=2")
    default, spelt = mapfile.load(tmp_path / "default.npz"), mapfile.load(tmp_path / "spelt.npz")
    untimed = [{k: v for k, v in m.state.items() if k != "timing"} for m in (default, spelt)]
    assert np.array_equal(default.params, spelt.params) and untimed[0] == untimed[1]  # one run, two spellings
    _new(capsys, tmp_path / "default.npz", "hexapod-duty", 600, "--resume")  # resumes with what it began with
    assert mapfile.load(tmp_path / "default.npz").state["variation"]["sigma0"] == 0.2
    _new(capsys, tmp_path / "orientation.npz", "hexapod-orientation", 400, "--batch", "200")  # measured too
    saved = mapfile.load(tmp_path / "orientation.npz").state["variation"]
    assert (saved["operator"], saved["sigma0"], saved["optimizing"]) == ("CMAImprovement", 0.2, 2)


def test_a_task_with_an_operator_of_its_own_does_not_get_the_duty_maps_settings():
    from tools.mapbuild import MapRun, _operator

    class OwnOperator(HexapodDutyTask):  # as a legged robot's duty map: the hexapod's settings, the thesis' operator
        default_variation = "thesis"

    operator = _operator(MapRun("own", 400), OwnOperator(FakeHexapod("36")))
    assert type(operator).__name__ == "DiscreteResample"


def test_a_setting_the_operator_lacks_is_refused_before_any_evaluation(fake_sim, capsys, tmp_path):
    path = tmp_path / "bad.npz"
    code, _, err = _run(capsys, "map", "new", "--task", "hexapod-duty", "--evals", "400", "--out", str(path),
                        "--variation", "isoline", "--variation-settings", "sigma0=0.2")
    assert code == 2 and "IsoLineDD has no setting sigma0; its settings: sigma_iso (default 0.01)" in err
    assert not path.exists()
    code, _, err = _run(capsys, "map", "new", "--task", "hexapod-duty", "--evals", "400", "--out", str(path),
                        "--variation", "isoline", "--variation-settings", "sigma_iso=wide")
    assert code == 2 and "IsoLineDD does not run" in err and not path.exists()
    code, _, err = _run(capsys, "map", "new", "--task", "arm", "--evals", "400", "--out", str(path),
                        "--variation-settings", "rate")
    assert code == 2 and "--variation-settings: 'rate' is not KEY=VALUE" in err and not path.exists()
    code, _, err = _run(capsys, "map", "new", "--task", "hexapod-duty", "--evals", "400", "--out", str(path),
                        "--variation-settings", "sigma_iso=0.2")  # names the default it was given to
    assert code == 2 and "hexapod-duty's default operator cmame (no --variation given)" in err
    assert "--variation cmame" not in err and not path.exists()


def test_the_operator_is_chosen_recorded_and_kept_on_resume(fake_sim, capsys, tmp_path):
    path = tmp_path / "random.npz"
    doc = _new(capsys, path, "hexapod-duty", 800, "--variation", "random", "--batch", "200")
    assert doc["variation"] == "RandomSampling"
    code, _, err = _run(capsys, "map", "new", "--task", "hexapod-duty", "--evals", "1000", "--out", str(path),
                        "--resume", "--variation", "isoline")
    assert code == 2 and "drop --variation to resume" in err and err.count("\n") == 1
    _new(capsys, path, "hexapod-duty", 1000, "--resume", "--variation", "random")
    iso = _new(capsys, tmp_path / "iso.npz", "hexapod-duty", 800, "--variation", "isoline", "--batch", "200")
    thesis = _new(capsys, tmp_path / "thesis.npz", "hexapod-duty", 800, "--batch", "200", "--variation", "thesis")
    default = _new(capsys, tmp_path / "default.npz", "hexapod-duty", 400, "--batch", "200")
    arm = _new(capsys, tmp_path / "arm.npz", "arm", 400)
    assert (iso["variation"], thesis["variation"]) == ("IsoLineDD", "DiscreteResample")
    assert (default["variation"], arm["variation"]) == ("CMAImprovement", "PolynomialMutation")
    # after the 200 random individuals, random sampling keeps drawing the thesis' values; Iso+LineDD does not
    values = np.round(np.linspace(0, 1, 21), 2)
    assert np.isin(np.round(mapfile.load(path).params, 2), values).all()
    assert not np.isin(np.round(mapfile.load(tmp_path / "iso.npz").params, 2), values).all()


def test_a_corrupt_map_gives_one_error_line(capsys, tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 truncated")
    code, _, err = _run(capsys, "map", "info", str(bad))
    assert code == 2
    assert err.startswith("error: ") and err.count("\n") == 1 and "corrupt or truncated" in err


def test_plots_for_the_three_layouts(fake_sim, capsys, tmp_path):
    for task, layout in (("arm", "heat map"), ("hexapod-endpoint", "heat map"), ("hexapod-duty", "nested grids")):
        path = tmp_path / f"{task}.npz"
        _new(capsys, path, task, 1000)
        png = tmp_path / f"{task}.png"
        code, doc, _ = _run(capsys, "map", "plot", str(path), "--out", str(png), "--json")
        assert code == 0 and doc["layout"] == layout
        assert png.read_bytes()[:4] == b"\x89PNG"


def test_a_cvt_map_over_the_task_ranges(fake_sim, capsys, tmp_path):
    path = tmp_path / "cvt.npz"
    doc = _new(capsys, path, "arm", 1200, "--cvt", "200")
    assert doc["cells"] == 200 and doc["grid"] == {"kind": "cvt", "cells": 200}
    centroids = mapfile.load(path).archive().centroids
    assert centroids.shape == (200, 2) and np.all(np.abs(centroids) <= 0.7)
    code, doc, _ = _run(capsys, "map", "plot", str(path), "--out", str(tmp_path / "cvt.png"), "--json")
    assert code == 0 and doc["layout"] == "scatter"


def test_endpoint_info_has_the_thesis_measures(fake_sim, capsys, tmp_path):
    path = tmp_path / "endpoint.npz"
    doc = _new(capsys, path, "hexapod-endpoint", 1000)
    assert doc["sparseness_cm"] > 0 and 0 <= doc["orientation_error_deg"] <= 180
    assert mapfile.load(path).extras["contacts"].shape[1:] == (6, FakeHexapod.steps)


def test_compare_counts_shared_cells_and_refuses_other_grids(fake_sim, capsys, tmp_path):
    a, b, other = tmp_path / "a.npz", tmp_path / "b.npz", tmp_path / "duty.npz"
    _new(capsys, a, "arm", 800)
    _new(capsys, b, "arm", 2000)
    code, doc, _ = _run(capsys, "map", "compare", str(a), str(b), "--json")
    assert code == 0
    ma, mb = mapfile.load(a), mapfile.load(b)
    assert doc["common_cells"] == len(np.intersect1d(ma.cells, mb.cells))
    assert doc["only_a"] + doc["common_cells"] == len(ma)
    assert doc["a_better"] == 0  # b continues a's run: an elite never gets worse
    _new(capsys, other, "hexapod-duty", 400)
    code, _, err = _run(capsys, "map", "compare", str(a), str(other))
    assert code == 2 and "different grids" in err


@pytest.mark.slow
def test_real_hexapod_map_on_two_processes_matches_the_in_process_run(tmp_path):
    runs = {}
    for workers in ("1", "2"):
        path = tmp_path / f"duty{workers}.npz"
        cmd = [sys.executable, "-m", "tools.cli", "map", "new", "--task", "hexapod-duty", "--evals", "300",
               "--batch", "50", "--out", str(path), "--workers", workers, "--json"]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        assert proc.returncode == 0, proc.stderr
        runs[workers] = mapfile.load(path)
    a, b = runs["1"], runs["2"]
    assert a.evaluations == 300 and len(a) > 20
    assert np.array_equal(a.cells, b.cells) and np.array_equal(a.performance, b.performance)
    assert a.metadata["model_hash"] == b.metadata["model_hash"] and a.metadata["controller"] == "36"


@pytest.mark.dask
@pytest.mark.slow
def test_dask_local_cluster_from_the_command_line_matches_one_worker(capsys, tmp_path):
    pytest.importorskip("distributed")
    maps = {}
    for name, where in (("dask", ["--dask", "local:2"]), ("one", ["--workers", "1"])):
        path = tmp_path / f"{name}.npz"
        code, doc, err = _run(capsys, "map", "new", "--task", "arm", "--evals", "2000", "--out", str(path),
                              *where, "--json")
        assert code == 0, err
        maps[name] = mapfile.load(path)
    assert doc["evaluated_on"] == "in-process"
    assert np.array_equal(maps["dask"].params, maps["one"].params)
