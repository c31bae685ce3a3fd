"""Reading a map checks its header and arrays against the limits before allocating anything for it."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from hal.errors import ConfigurationError
from learning import mapfile
from learning.archive import GridArchive
from tests.learning.test_mapfile import _edit_header, _rewrite, _saved


def _grid(edit):
    return _edit_header(lambda h: edit(h["grid"]))


def test_a_header_naming_a_huge_grid_allocates_nothing(tmp_path):
    path = _saved(tmp_path)
    _rewrite(path, _grid(lambda g: g.update(bins=[1500, 1500], cells=1500 * 1500)))
    tracemalloc.start()
    try:
        with pytest.raises(mapfile.InvalidMap, match="grid.cells: expected 1..1048576 cells, found 2250000"):
            mapfile.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 16 << 20


def test_an_archive_over_the_memory_limit_is_refused(tmp_path):
    path = _saved(tmp_path)
    _rewrite(path, _grid(lambda g: g.update(bins=[1000, 1000], cells=10**6, param_dim=200)))
    with pytest.raises(mapfile.InvalidMap, match="at most 1024 MiB") as info:
        mapfile.load(path)
    assert isinstance(info.value, ConfigurationError) and info.value.key == "grid.cells"


def test_arrays_that_decompress_past_the_limit_are_not_read(tmp_path, monkeypatch):
    path = _saved(tmp_path)
    _rewrite(path, lambda a: a.update(padding=np.zeros(1 << 18)))  # 2 MiB of zeros, a few KiB compressed
    monkeypatch.setattr(mapfile, "MAX_BYTES", 1 << 20)
    with pytest.raises(mapfile.InvalidMap, match="arrays: expected at most 1048576 bytes"):
        mapfile.load(path)


@pytest.mark.parametrize("change, key", [
    (_grid(lambda g: g.update(bins=[5, True])), "grid.bins"),
    (_grid(lambda g: g.update(bins=[5, 5, 5], cells=125)), "grid.bins"),
    (_grid(lambda g: g.update(low=[math.nan, 0.0])), "grid.low"),
    (_grid(lambda g: g.update(high=g["low"])), "grid.high"),
    (_grid(lambda g: g.update(low=[-1e308, 0.0], high=[1e308, 1.0])), "grid.high"),  # span overflows
    (_grid(lambda g: g.update(cells=24)), "grid.cells"),
    (_grid(lambda g: g.update(param_dim=10**9)), "grid.param_dim"),
    (_grid(lambda g: g.update(descriptor_dim="2")), "grid.descriptor_dim"),
    (_grid(lambda g: g["extra_fields"].update(contacts=[[2, 4], "O"])), "grid.extra_fields.contacts"),
    (_grid(lambda g: g["extra_fields"].update(contacts=[[0, 10**30], "|b1"])), "grid.extra_fields.contacts"),
    (_grid(lambda g: g.update(replacement={"margin": "wide"})), "grid.replacement"),
    (_edit_header(lambda h: h["metadata"].update(evaluations="many")), "metadata.evaluations"),
    (_edit_header(lambda h: h["metadata"].update(duration=-5.0)), "metadata.duration"),
    (_edit_header(lambda h: h["metadata"].update(qd_offset=math.inf)), "metadata.qd_offset"),
    (lambda a: a.update(params=np.where(np.arange(a["params"].size).reshape(a["params"].shape) == 7, np.nan,
                                        a["params"])), "params"),
    (lambda a: a.update(descriptors=np.full_like(a["descriptors"], np.inf)), "descriptors"),
    (lambda a: a.update(params=a["params"].astype("<U8")), "params"),
    (lambda a: a.update(cells=a["cells"].astype(float)), "cells"),
    (lambda a: a.update(**{"extra.contacts": a["extra.contacts"].astype("<U1")}), "extra.contacts"),
    (lambda a: a.update(**{"extra.contacts": a["extra.contacts"].astype(float)}), "extra.contacts"),
])
def test_malformed_headers_and_arrays_name_the_key(tmp_path, change, key):
    path = _saved(tmp_path)
    _rewrite(path, change)
    with pytest.raises(mapfile.InvalidMap) as info:
        mapfile.load(path)
    error = info.value
    assert isinstance(error, ConfigurationError) and isinstance(error, mapfile.MapFileError)
    assert error.key == key and error.source == str(path) and "\n" not in error.one_line()


def test_a_valid_map_names_its_file_for_later_errors(tmp_path):
    path = _saved(tmp_path)
    m = mapfile.load(path)
    assert m.source == str(path) and isinstance(m.archive(), GridArchive)
