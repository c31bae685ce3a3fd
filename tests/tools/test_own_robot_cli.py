"""A robot this project did not write, gymnasium's ant, through the CLI with no code of the user's: its model
and the shipped description simulate it (`sim run`), map it (`map new --task duty`) and recover it after a
leg is removed (`recover --damage remove:LEG`); what cannot work is refused on one line."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from learning import logs, mapfile
from tools import cmd_map, scenarios
from tools.cli import main

gymnasium = pytest.importorskip("gymnasium")
ANT_XML = str(Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / "ant.xml")
ANT_TOML = Path(__file__).resolve().parents[2] / "hal" / "descriptions" / "ant.toml"
SHORT = 1.5  # s: map episodes short enough for a test


@pytest.fixture(autouse=True)
def registry(monkeypatch: pytest.MonkeyPatch) -> None:
    """Robots registered by a command stay in that test."""
    monkeypatch.setattr(scenarios, "SCENARIOS", dict(scenarios.SCENARIOS))


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def ant_map(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small duty-factor map of the ant (short episodes), built by `adapt map new`."""
    saved = dict(scenarios.SCENARIOS)
    build_task = cmd_map.build_task

    def short(name: str, **engine: object) -> object:
        task = scenarios.map_task(name, **engine)
        task.simulator.duration = SHORT
        return task

    cmd_map.build_task = short
    out = tmp_path_factory.mktemp("ant") / "ant-duty.npz"
    try:
        assert main(["map", "new", "--model", ANT_XML, "--config", str(ANT_TOML), "--task", "duty", "--evals", "300",
                     "--batch", "100", "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    finally:
        cmd_map.build_task = build_task
        scenarios.SCENARIOS.clear()
        scenarios.SCENARIOS.update(saved)
    return out


def test_sim_run_walks_the_ant_from_its_model_and_description(capsys):
    code, out, err = run_cli(capsys, "sim", "run", "--model", ANT_XML, "--config", "ant", "--gait", "random",
                             "--seed", "3", "--duration", "3", "--json")
    assert code == 0
    doc = json.loads(out)
    assert doc["robot"] == "ant" and len(doc["params"]) == 24 and len(doc["duty_factor"]) == 4
    assert doc["valid"] and np.hypot(*doc["displacement"]) > 0.1
    assert "note: ant: replaced the motor actuators of hip_1" in err  # said once, on stderr


def test_a_map_of_the_ant_is_built_and_read_back(ant_map, capsys):
    m = mapfile.load(ant_map)
    assert m.metadata["task"] == "ant-duty" and m.metadata["robot"] == "ant" and m.metadata["feet"] == 4
    assert m.metadata["controller"] == "periodic" and m.params.shape[1] == 24 and m.descriptors.shape[1] == 4
    assert m.grid["bins"] == [5, 5, 5, 5] and len(m) > 30 and m.performance.max() > 0.2
    code, out, _ = run_cli(capsys, "map", "info", str(ant_map), "--json")
    assert code == 0 and json.loads(out)["cells"] == 625


def test_recovery_after_a_leg_is_removed_runs_and_is_logged(ant_map, tmp_path, capsys):
    log = tmp_path / "trials.npz"
    code, out, err = run_cli(capsys, "recover", "--model", ANT_XML, "--config", str(ANT_TOML), "--map", str(ant_map),
                             "--damage", "remove:front_left", "--max-trials", "6", "--settle", "0", "--log", str(log),
                             "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["robot"] == "ant" and doc["damage"] == "remove:front_left" and doc["legs"] == [0]
    (run,) = doc["runs"]
    assert 1 <= run["trials"] <= 6 and len(logs.load(log)) == run["trials"]
    first = run["log"][0]
    assert first["measured"] < first["predicted"]  # the map's best gait fails on three legs
    assert run["best"] >= first["measured"]


def test_a_description_naming_its_model_needs_no_model_file(ant_map, capsys):
    code, out, _ = run_cli(capsys, "recover", "--config", "ant", "--map", str(ant_map), "--damage", "weak:hip_2=0.2",
                           "--max-trials", "1", "--settle", "0", "--no-reality-gap", "--json")
    assert code == 0 and json.loads(out)["legs"] == [1]


def _edited(tmp_path: Path, old: str, new: str) -> str:
    path = tmp_path / "robot.toml"
    path.write_text(ANT_TOML.read_text().replace(old, new))
    return str(path)


@pytest.mark.parametrize("argv, message", [
    (["sim", "run", "--model", "nowhere.xml", "--config", "ant"], "model file nowhere.xml does not exist"),
    (["sim", "run", "--model", ANT_XML], "--model needs the robot's description"),
    (["sim", "run", "--config", "ant", "--damage", "remove:middle"], "no leg or body 'middle'"),
    (["sim", "run", "--config", "ant", "--gait", "tripod"], "random or a FILE for the ant"),
    (["map", "new", "--task", "duty", "--evals", "10", "--out", "{tmp}/m.npz"], "--task duty maps a robot of your own"),
    (["map", "new", "--config", "ant", "--task", "hexapod-duty", "--evals", "10", "--out", "{tmp}/m.npz"],
     "--task hexapod-duty is a shipped robot's map"),
    (["sim", "run", "--config", ('"hip_1"', '"hip_9"')], "joint hip_9 of .* is not in the model"),
    (["sim", "run", "--config", ("foot = \"left_ankle_geom\"", "foot = \"left_toe\"")],
     "leg front_left's foot 'left_toe' is neither a geom nor a body"),
    (["sim", "run", "--config", ("kind = \"ant\"", "kind = \"hexapod\"")], "hexapod is the shipped robot's"),
])
def test_what_cannot_work_is_refused_on_one_line(argv, message, tmp_path, capsys):
    argv = [_edited(tmp_path, *a) if isinstance(a, tuple) else a.format(tmp=tmp_path) for a in argv]
    code, _, err = run_cli(capsys, *argv)
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert code == 2 and len(errors) == 1, err
    assert re.search(message, errors[0]), errors[0]
