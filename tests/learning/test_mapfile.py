"""Map files: round trips, metadata, atomic writes, and one clear error for every kind of bad file."""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from learning import mapfile
from learning.archive import CVTArchive, GridArchive, Replacement
from learning.mapfile import MapFileError


def _archive() -> GridArchive:
    archive = GridArchive.centred([5, 5], [0, 0], [1, 1], param_dim=3, replacement=Replacement.thesis(),
                                  extra_fields={"contacts": ((2, 4), bool)})
    rng = np.random.default_rng(0)
    archive.add(rng.random((60, 3)), rng.random((60, 2)), rng.normal(size=60),
                {"contacts": rng.random((60, 2, 4)) > 0.5})
    return archive


def _saved(tmp_path, **kwargs):
    return mapfile.save(tmp_path / "m.npz", _archive(), {"task": "test", "evaluations": 60, "seed": 3}, **kwargs)


def test_round_trip_keeps_every_elite_field_and_the_metadata(tmp_path):
    archive = _archive()
    path = mapfile.save(tmp_path / "m.npz", archive, {"task": "test", "evaluations": 60, "seed": 3})
    m = mapfile.load(path)
    assert len(m) == archive.filled_count and m.cell_count == 25
    assert np.array_equal(m.cells, archive.filled_cells())
    assert np.array_equal(m.params, archive.params[archive.filled])
    assert np.array_equal(m.descriptors, archive.descriptors[archive.filled])
    assert np.array_equal(m.performance, archive.performance[archive.filled])
    assert np.array_equal(m.extras["contacts"], archive.extras["contacts"][archive.filled])
    assert m.extras["contacts"].dtype == bool
    assert m.metadata["task"] == "test" and m.evaluations == 60 and m.metadata["seed"] == 3
    assert "package_version" in m.metadata and m.format_version == mapfile.FORMAT_VERSION
    assert m.grid["kind"] == "grid" and m.grid["bins"] == [5, 5]
    assert m.grid["replacement"] == {"margin": 0.05, "prefer_centre": True}
    assert m.state is None
    rebuilt = m.archive()
    for name in ("filled", "performance", "params", "descriptors"):
        assert np.array_equal(getattr(rebuilt, name), getattr(archive, name))


def test_cvt_maps_keep_their_centroids(tmp_path):
    archive = CVTArchive.build(30, [0, 0, 0], [1, 1, 1], param_dim=2, seed=1, samples=1000, iterations=5)
    archive.add(np.ones((10, 2)), np.random.default_rng(1).random((10, 3)), np.arange(10.0))
    m = mapfile.load(mapfile.save(tmp_path / "c.npz", archive, {"task": "cvt"}))
    assert np.array_equal(m.archive().centroids, archive.centroids)
    assert np.array_equal(m.archive().performance, archive.performance)


def test_saving_is_atomic(tmp_path, monkeypatch):
    path = _saved(tmp_path)
    before = path.read_bytes()
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask  # an ordinary file, not a private temporary

    def crash(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", crash)
    with pytest.raises(OSError):
        mapfile.save(path, _archive(), {"task": "other"})
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]


def _one_line(exc: MapFileError) -> str:
    text = exc.one_line()
    assert "\n" not in text
    return text


def test_missing_garbage_and_truncated_files_give_one_clear_line(tmp_path):
    with pytest.raises(MapFileError, match="no such map file"):
        mapfile.load(tmp_path / "absent.npz")
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"\x00\x01 this is not a zip file" * 50)
    with pytest.raises(MapFileError, match="corrupt or truncated") as info:
        mapfile.load(garbage)
    _one_line(info.value)
    data = _saved(tmp_path).read_bytes()
    for cut in (len(data) // 3, len(data) - 10):
        truncated = tmp_path / f"cut{cut}.npz"
        truncated.write_bytes(data[:cut])
        with pytest.raises(MapFileError, match="corrupt or truncated") as info:
            mapfile.load(truncated)
        assert str(truncated) in _one_line(info.value)


def _rewrite(path, change) -> None:
    """Rewrite one npz member (header JSON or an array) to make a crafted bad file."""
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    change(arrays)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.write_bytes(buf.getvalue())


def _edit_header(edit):
    def change(arrays):
        header = json.loads(str(arrays["header"][()]))
        edit(header)
        arrays["header"] = np.array(json.dumps(header))
    return change


@pytest.mark.parametrize("change, message", [
    (_edit_header(lambda h: h.update(format_version=99)), "version 99 is newer"),
    (_edit_header(lambda h: h.update(format_version="one")), "invalid map format version"),
    (_edit_header(lambda h: h.update(magic="something else")), "wrong magic"),
    (lambda a: a.pop("header"), "no header"),
    (lambda a: a.update(header=np.array("{not json")), "corrupt map header"),
    (lambda a: a.pop("params"), "params: expected an array, found nothing"),
    (lambda a: a.update(params=a["params"][:, :2]), r"params: expected shape \(\d+, 3\), found \(\d+, 2\)"),
    (lambda a: a.update(cells=a["cells"] + 100), "cell numbers"),
    (lambda a: a.update(performance=np.full_like(a["performance"], np.nan)), "performance: expected finite values"),
    (lambda a: a.pop("extra.contacts"), "extra.contacts: expected an array, found nothing"),
    (_edit_header(lambda h: h["grid"].update(kind="hexagons")), "grid.kind: expected 'grid' or 'cvt', found 'hexagons'"),
])
def test_inconsistent_or_unknown_files_are_refused(tmp_path, change, message):
    path = _saved(tmp_path)
    _rewrite(path, change)
    with pytest.raises(MapFileError, match=message) as info:
        mapfile.load(path)
    _one_line(info.value)


def test_a_plain_npz_is_not_a_map(tmp_path):
    path = tmp_path / "plain.npz"
    np.savez(path, x=np.arange(3))
    with pytest.raises(MapFileError, match="no header"):
        mapfile.load(path)
    assert zipfile.is_zipfile(path)


SHIPPED = sorted((Path(__file__).resolve().parents[2] / "sim" / "maps").glob("*.npz"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_maps_load_and_describe_themselves(path):
    m = mapfile.load(path)
    assert len(m) > 0 and m.evaluations > 0
    for key in ("task", "controller", "seed", "package_version", "evaluations"):
        assert key in m.metadata
    assert m.state is not None  # resumable
