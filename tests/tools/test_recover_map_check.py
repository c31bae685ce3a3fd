"""`adapt recover --map` refuses a map its controller cannot run before any robot is built."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from learning import mapfile
from learning.archive import GridArchive
from tools import cmd_recover
from tools.cli import main

ARM_MAP = Path(__file__).resolve().parents[2] / "sim" / "maps" / "arm.npz"


@pytest.fixture
def no_robot(monkeypatch):
    """Any robot built fails the test: the map must be refused first."""
    def factory(args, backend="sim"):
        def make(seed):
            raise AssertionError("a robot was built for a map that cannot run on it")
        return make

    monkeypatch.setattr(cmd_recover, "robot_factory_of", factory)


def _recover(capsys, path: Path, robot: str) -> tuple[int, str]:
    code = main(["recover", "--map", str(path), "--robot", robot, "--max-trials", "2"])
    return code, capsys.readouterr().err


def _endpoint_map(tmp_path: Path) -> Path:
    """A map of the hexapod's 24-parameter controller (another task than the 36-parameter walk)."""
    archive = GridArchive([51, 35], [-1, -0.7], [1, 0.7], 24)
    rng = np.random.default_rng(0)
    archive.add(rng.random((30, 24)), rng.uniform(-0.5, 0.5, (30, 2)), rng.normal(size=30))
    return mapfile.save(tmp_path / "endpoint.npz", archive, {"task": "hexapod-endpoint", "robot": "hexapod",
                                                             "controller": "24"})


def test_a_map_of_another_controller_is_refused(no_robot, capsys, tmp_path):
    path = _endpoint_map(tmp_path)
    code, err = _recover(capsys, path, "hexapod")
    assert code == 2 and err.count("\n") == 1
    assert f"{path}: params[0]:" in err and "36 parameters" in err


def test_parameters_out_of_the_controllers_range_are_refused(no_robot, capsys, tmp_path):
    m = mapfile.load(ARM_MAP)
    archive = m.archive()
    archive.params[m.cells[3], 2] = 1e6
    path = mapfile.save(tmp_path / "arm.npz", archive, m.metadata)
    code, err = _recover(capsys, path, "arm")
    assert code == 2 and err.count("\n") == 1 and "params[3]:" in err and "[0, 1]" in err


def test_an_empty_map_is_refused(no_robot, capsys, tmp_path):
    path = mapfile.save(tmp_path / "empty.npz", GridArchive([5, 5], [0, 0], [1, 1], 8), {"robot": "arm"})
    code, err = _recover(capsys, path, "arm")
    assert code == 2 and err.count("\n") == 1 and "at least one elite" in err
