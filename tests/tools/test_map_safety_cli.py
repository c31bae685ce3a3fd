"""`adapt map new` refuses what would lose or damage data: a second run on the same --out, an --out that
is not a regular file, a checkpoint it cannot resume exactly (bad state, another grid), a map over the limits."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from learning import mapfile
from learning.tasks import ArmTask
from tests.learning.test_mapfile import _edit_header, _rewrite
from tests.learning.test_tasks import FakeArm
from tests.tools.test_map_cli import FAKES
from tools import cli, cmd_map

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def fake_sim(monkeypatch):
    monkeypatch.setattr(cmd_map, "build_task", lambda name, **engine: FAKES[name]())


def _map_new(capsys, out: Path, *extra: str, evals: int = 800) -> tuple[int, str, str]:
    code = cli.main(["map", "new", "--task", "arm", "--evals", str(evals), "--out", str(out), "--workers", "1",
                     "--checkpoint-every", "400", *extra])
    stdout, stderr = capsys.readouterr()
    return code, stdout, stderr


def _refused(code: int, err: str, *words: str) -> None:
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1, err
    for word in words:
        assert word in err, err


def test_a_second_run_on_the_same_out_is_refused_and_the_first_keeps_its_map(fake_sim, capsys, tmp_path):
    out = tmp_path / "arm.npz"
    first = subprocess.Popen([sys.executable, "-m", "tools.cli", "map", "new", "--task", "arm", "--evals", "10000000",
                              "--out", str(out), "--workers", "1", "--checkpoint-every", "400", "--no-progress"],
                             cwd=REPO, env=dict(os.environ, PYTHONPATH=str(REPO)), stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not out.exists() and time.monotonic() < deadline:  # its first checkpoint
            assert first.poll() is None, first.stderr.read()
            time.sleep(0.1)
        code, _, err = _map_new(capsys, out, "--force")
        _refused(code, err, str(out), "being written by another run", f"process {first.pid}")
    finally:
        first.send_signal(signal.SIGTERM)
        first.wait(timeout=60)
    assert mapfile.load(out).metadata["target_evaluations"] == 10_000_000  # the first run's map, intact


@pytest.mark.parametrize("kind", ["fifo", "symlink"])
def test_out_must_be_a_regular_file(fake_sim, capsys, tmp_path, kind):
    out = tmp_path / "out.npz"
    if kind == "fifo":
        os.mkfifo(out)
    else:
        out.symlink_to(tmp_path / "elsewhere.npz")
    code, _, err = _map_new(capsys, out, "--force")
    _refused(code, err, str(out), "not a regular file")
    assert os.path.lexists(out) and not out.is_file()  # left as it was
    assert not (tmp_path / "elsewhere.npz").exists()


@pytest.fixture
def checkpoint(fake_sim, capsys, tmp_path) -> Path:
    """A finished run of 800 evaluations (a larger --evals extends it)."""
    out = tmp_path / "arm.npz"
    code, _, err = _map_new(capsys, out, "--seed", "3", evals=800)
    assert code == 0, err
    return out


def _state(edit):
    return _edit_header(lambda h: edit(h["state"]))


@pytest.mark.parametrize("change, key", [
    (_state(lambda s: s.update(rng="garbage")), "state.rng"),
    (_state(lambda s: s["rng"]["state"].update(state="x")), "state.rng"),
    (_state(lambda s: s.update(variation={"operator": "Teleport"})), "state.variation"),
    (_state(lambda s: s["variation"].update(rate="often")), "state.variation"),
    (_state(lambda s: s["variation"].update(low=float("nan"))), "state.variation"),
    (_state(lambda s: s.update(batch_size=0)), "state.batch_size"),
    (_state(lambda s: s.update(batch_size=10**15)), "state.batch_size"),
    (_state(lambda s: s.pop("seed")), "state.seed"),
    (_state(lambda s: s.update(evaluations="many")), "state.evaluations"),
    (_state(lambda s: s.update(timing={"total": -1.0})), "state.timing"),
    (_edit_header(lambda h: h.update(state=[1, 2])), "state"),
    (lambda a: a.update(params=np.where(np.arange(a["params"].size).reshape(a["params"].shape) == 5, 7.0,
                                        a["params"])), "params"),
    (lambda a: a.update(params=np.full_like(a["params"], np.nan)), "params"),
])
def test_a_bad_checkpoint_state_is_one_line(checkpoint, capsys, change, key):
    _rewrite(checkpoint, change)
    code, _, err = _map_new(capsys, checkpoint, "--resume", evals=2000)
    _refused(code, err, str(checkpoint), f"{key}:")


def test_resume_refuses_another_grid_than_the_saved_one(checkpoint, capsys, tmp_path, monkeypatch):
    code, _, err = _map_new(capsys, checkpoint, "--resume", "--cvt", "40", evals=2000)
    _refused(code, err, "grid", "--cvt")
    cvt = tmp_path / "cvt.npz"
    assert _map_new(capsys, cvt, "--cvt", "40")[0] == 0
    code, _, err = _map_new(capsys, cvt, "--resume", "--cvt", "60", evals=2000)
    _refused(code, err, "grid", "cvt 40 cells")
    assert _map_new(capsys, cvt, "--resume", "--cvt", "40", evals=1200)[0] == 0  # the same grid resumes
    monkeypatch.setattr(cmd_map, "build_task", lambda name, **engine: ArmTask(FakeArm(), bins=20))  # the task changed
    code, _, err = _map_new(capsys, checkpoint, "--resume", evals=2000)
    _refused(code, err, "grid.bins", "[30, 30]", "[20, 20]")
    assert mapfile.load(checkpoint).evaluations == 800  # nothing was run on the wrong grid


def test_a_header_naming_a_huge_grid_is_refused_at_once(checkpoint, capsys):
    _rewrite(checkpoint, _edit_header(lambda h: h["grid"].update(bins=[4000, 4000], cells=16_000_000)))
    code = cli.main(["map", "info", str(checkpoint)])
    _, err = capsys.readouterr()
    _refused(code, err, "grid.cells", "16000000")
