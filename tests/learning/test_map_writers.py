"""Writing map files: one writer per file (an advisory lock beside it), regular files only, and no
temporary file outliving a killed writer."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from learning import mapfile
from learning.archive import GridArchive

REPO = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(REPO))


def _archive(value: float = 1.0) -> GridArchive:
    archive = GridArchive([4], [0.0], [1.0], 2)
    archive.add(np.full((1, 2), 0.5), [[0.3]], [value])
    return archive


def _script(body: str, *argv: object) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-c", body, *map(str, argv)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, cwd=REPO, env=ENV)


@contextmanager
def _written_elsewhere(path: Path) -> Iterator[subprocess.Popen[str]]:
    """Another process writing ``path``: it holds the file until the block ends."""
    proc = _script("import sys\nfrom learning import mapfile\nwith mapfile.writing(sys.argv[1]):\n"
                   "    print('holding', flush=True)\n    sys.stdin.readline()\n", path)
    try:
        assert proc.stdout.readline().strip() == "holding"
        yield proc
    finally:
        proc.stdin.close()
        assert proc.wait(timeout=30) == 0


def test_a_second_writer_is_refused_while_another_process_writes(tmp_path):
    path = mapfile.save(tmp_path / "m.npz", _archive(1.0), {"task": "first"})
    with _written_elsewhere(path) as other:
        with pytest.raises(mapfile.MapWriteError, match=f"being written by another run \\(process {other.pid}\\)") as info:
            mapfile.save(path, _archive(2.0), {"task": "second"})
        assert "\n" not in info.value.one_line() and info.value.hint
    assert mapfile.load(path).metadata["task"] == "first"
    mapfile.save(path, _archive(2.0), {"task": "second"})  # released with its holder
    assert mapfile.load(path).metadata["task"] == "second"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]  # the lock file goes with its holder


def test_one_process_may_nest_its_writes(tmp_path):
    path = tmp_path / "run.npz"
    with mapfile.writing(path), mapfile.writing(tmp_path / "." / "run.npz"):
        mapfile.save(path, _archive(), {"task": "run"})
        assert (tmp_path / ".run.npz.lock").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]


@pytest.mark.parametrize("kind", ["fifo", "directory", "symlink"])
def test_only_regular_files_are_written(tmp_path, kind):
    path = tmp_path / "out.npz"
    target = tmp_path / "target.npz"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "directory":
        path.mkdir()
    else:
        mapfile.save(target, _archive(), {"task": "target"})
        path.symlink_to(target)
    before = os.lstat(path)
    with pytest.raises(mapfile.MapWriteError, match="not a regular file") as info:
        mapfile.save(path, _archive(), {"task": "new"})
    assert str(path) in str(info.value) and "\n" not in info.value.one_line()
    after = os.lstat(path)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)
    assert not (tmp_path / ".out.npz.lock").exists()  # refused before anything was created
    if kind == "symlink":
        assert mapfile.load(target).metadata["task"] == "target"


def test_a_temporary_left_by_a_killed_writer_is_removed_by_the_next_save(tmp_path):
    path = tmp_path / "m.npz"
    writer = _script("import sys, time\nimport numpy as np\nfrom learning import mapfile\n"
                     "from learning.archive import GridArchive\n"
                     "def stuck(f, **arrays):\n    f.write(b'partial'); f.flush(); print('writing', flush=True)\n"
                     "    time.sleep(60)\n"
                     "np.savez_compressed = stuck\n"
                     "mapfile.save(sys.argv[1], GridArchive([4], [0.0], [1.0], 2), {})\n", path)
    try:
        assert writer.stdout.readline().strip() == "writing"
    finally:
        writer.send_signal(signal.SIGKILL)
        writer.wait(timeout=30)
    left = [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    assert len(left) == 1 and left[0].startswith(".m.npz.")
    unrelated = [tmp_path / ".other.npz.12.0badc0de.tmp", tmp_path / "m.npz.notes.tmp"]
    for p in unrelated:
        p.write_text("not ours")
    mapfile.save(path, _archive(), {"task": "after"})
    assert mapfile.load(path).metadata["task"] == "after"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["m.npz", *(p.name for p in unrelated)])
