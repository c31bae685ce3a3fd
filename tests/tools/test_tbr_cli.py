"""`adapt tbr`, `adapt tbr-plot` and `adapt t-resilience` on the analytic simulator and robots."""

from __future__ import annotations

import json

import numpy as np
import pytest

from learning.repertoire import Repertoire
from tests.learning.test_tbr_fakes import FakeDamagedRobot, FakeEndpointSim, FakeGapRobot
from tools import cmd_tbr
from tools.cli import main


@pytest.fixture
def fakes(monkeypatch):
    made = {}

    def simulator(duration, nthread, damage=None, kind="hexapod"):
        made["sim"] = FakeEndpointSim()
        return made["sim"]

    def robot(args, duration):
        made["robot"] = FakeDamagedRobot() if args.command == "t-resilience" else FakeGapRobot()
        made["args"] = args
        return made["robot"]

    monkeypatch.setattr(cmd_tbr, "_simulator", simulator)
    monkeypatch.setattr(cmd_tbr, "_transfer_robot", robot)
    return made


def test_tbr_writes_a_repertoire_and_plots(tmp_path, capsys, fakes):
    out = tmp_path / "rep.npz"
    rc = main(["tbr", "--robot", "hexapod", "--reality-gap", "3", "--generations", "12", "--pop-size", "10",
               "--transfer-every", "4", "--out", str(out), "--transferability-map", str(tmp_path / "t.png"),
               "--json"])
    assert rc == 0
    out_text, err = capsys.readouterr()
    doc = json.loads(out_text)
    assert doc["transfers"] == 3 == fakes["robot"].runs
    # nobody watches under pytest: no bar, but the log's line (always the last one)
    assert "tbr: 12 of 12 generations (100%), archive " in err and ", transfers 3, evaluations 130" in err
    assert doc["evaluations"] == 130 == fakes["sim"].evaluations
    assert fakes["args"].reality_gap == 3
    rep = Repertoire.load(out)
    assert len(rep) == doc["controllers"] and rep.metadata["variant"] == "tbr"
    assert rep.metadata["reality_gap"] == 3
    assert (tmp_path / "t.png").stat().st_size > 0
    assert len(doc["transfer_log"]) == 3


def test_simulation_only_variants_need_no_robot(tmp_path, capsys, fakes):
    for variant in ("ns", "nslc"):
        rc = main(["tbr", "--variant", variant, "--generations", "3", "--pop-size", "8",
                   "--out", str(tmp_path / f"{variant}.npz")])
        assert rc == 0
    capsys.readouterr()
    rc = main(["tbr", "--no-transferability", "--generations", "3", "--pop-size", "8",
               "--out", str(tmp_path / "sim.npz"), "--no-progress"])
    assert rc == 0 and "robot" not in fakes
    out, err = capsys.readouterr()
    assert "controllers" in out and "generations" not in err
    assert Repertoire.load(tmp_path / "sim.npz").metadata["variant"] == "tbr-sim"


def test_tbr_plot_and_bad_options(tmp_path, capsys, fakes):
    out = tmp_path / "rep.npz"
    assert main(["tbr", "--no-transferability", "--generations", "2", "--pop-size", "6", "--out", str(out),
                 "--plot", str(tmp_path / "r.png")]) == 0
    assert (tmp_path / "r.png").stat().st_size > 0
    capsys.readouterr()
    assert main(["tbr-plot", str(out), "--out", str(tmp_path / "p.png"), "--kind", "transferability",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["kind"] == "transferability"
    assert main(["tbr", "--no-transferability", "--generations", "2", "--pop-size", "1", "--out", str(out)]) == 2
    assert "error:" in capsys.readouterr().err
    assert main(["tbr-plot", str(tmp_path / "missing.npz"), "--out", str(tmp_path / "x.png")]) == 2


def test_t_resilience_reports_the_best_measured(tmp_path, capsys, fakes):
    log = tmp_path / "tres.json"
    rc = main(["t-resilience", "--robot", "hexapod", "--damage", "C4", "--budget", "5", "--generations", "10",
               "--pop-size", "8", "--out", str(log), "--plot", str(tmp_path / "c.png"), "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["tests"] == 5 == fakes["robot"].runs and len(doc["log"]) == 5
    assert doc["best_measured"] == max(t["measured"] for t in doc["log"])
    assert doc["damage"] == "C4" and fakes["args"].damage == "C4" and doc["legs"] == [0]
    assert np.isclose(doc["speed_m_per_s"], doc["best_measured"] / 3.0)
    assert json.loads(log.read_text())["tests"] == 5
    assert (tmp_path / "c.png").stat().st_size > 0
