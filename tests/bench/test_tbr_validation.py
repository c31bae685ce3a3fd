"""Part C of the transferability validation resumes by what each of its runs depends on: T-Resilience on its
settings and robot, IT&E also on the duty-factor map."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from bench import tbr_validation
from learning import mapfile
from learning.archive import GridArchive


def _map(path: Path, elites: int) -> Path:
    archive = GridArchive.centred([elites], [0.0], [1.0], 2)
    archive.add(np.full((elites, 2), 0.5), np.linspace(0, 1, elites)[:, None], np.arange(elites, dtype=float))
    mapfile.save(path, archive, {"task": "hexapod-duty", "evaluations": 10 * elites})
    return path


@pytest.fixture
def ran(monkeypatch):
    """What part C ran, with fakes for T-Resilience and IT&E (IT&E raises KeyboardInterrupt at call
    ``ran.stop_at``)."""
    calls = Calls()

    def tres(args, damage, gap, seed):
        calls.append(("T-Resilience", seed))
        return {"t_resilience": {"seed": seed, "budget": args.budget}, "self_model_best": {}}

    def ite(damage, gap, seed, elites):
        calls.append(("IT&E", seed))
        if len(calls) == calls.stop_at:
            raise KeyboardInterrupt
        return {"ite": {"elites": len(elites)}, "ite_wall_s": 1.0}

    monkeypatch.setattr(tbr_validation, "_part_c_run", tres)
    monkeypatch.setattr(tbr_validation, "_part_c_ite", ite)
    monkeypatch.setattr(tbr_validation, "plot_part_c", lambda c, where: None)
    monkeypatch.setattr(tbr_validation, "run_provenance", lambda: {"commit": "abc1234", "changes": False})
    return calls


class Calls(list):
    stop_at = 0


def _run(tmp_path: Path, duty_map: Path, budget: int = 3) -> dict:
    """Part C as ``main`` runs it: on the results file in ``tmp_path``, provenance set once it is done."""
    args = argparse.Namespace(out=str(tmp_path), budget=budget, tres_generations=2, tres_pop=4, seed=0,
                              severity=0.0, duty_map=str(duty_map), conditions=["C1", "C2"], runs=2)
    path = tbr_validation.results_path(args)
    results = json.loads(path.read_text()) if path.is_file() else {}
    tbr_validation.part_c(args, results)
    results["C"]["provenance"] = tbr_validation.run_provenance()
    tbr_validation.save_results(results, args)
    return results["C"]


def _saved(tmp_path: Path) -> dict:
    return json.loads((tmp_path / "transferability-results.json").read_text())["C"]


def _by_run(c: dict, key: str) -> dict:
    return {(r["condition"], r["run"]): r[key] for r in c["runs"]}


def test_a_new_duty_map_reruns_only_it_e_even_across_an_interruption(ran, tmp_path):
    first = _run(tmp_path, _map(tmp_path / "old.npz", 3))
    assert [name for name, _ in ran] == ["T-Resilience", "IT&E"] * 4
    ran.clear()
    assert _run(tmp_path, tmp_path / "old.npz")["runs"] == first["runs"] and not ran  # all done: nothing runs

    new = _map(tmp_path / "new.npz", 5)
    ran.stop_at = 2  # cut off in the second run it redoes
    with pytest.raises(KeyboardInterrupt):
        _run(tmp_path, new)
    assert (len(_saved(tmp_path)["runs"]), len(_saved(tmp_path)["stale_runs"])) == (1, 3)
    ran.stop_at, ran[:] = 0, []
    done = _run(tmp_path, new)
    assert [name for name, _ in ran] == ["IT&E"] * 3 and "stale_runs" not in done
    assert _by_run(done, "t_resilience") == _by_run(first, "t_resilience")
    assert all(ite == {"elites": 5} for ite in _by_run(done, "ite").values())
    assert all(p == {"commit": "abc1234", "changes": False} for p in _by_run(done, "t_resilience_provenance").values())


def test_other_t_resilience_settings_rerun_everything(ran, tmp_path):
    duty_map = _map(tmp_path / "map.npz", 3)
    _run(tmp_path, duty_map)
    ran.clear()
    again = _run(tmp_path, duty_map, budget=4)
    assert [name for name, _ in ran] == ["T-Resilience", "IT&E"] * 4
    assert all(t["budget"] == 4 for t in _by_run(again, "t_resilience").values())
    assert not any("t_resilience_provenance" in r for r in again["runs"])
