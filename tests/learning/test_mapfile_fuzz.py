"""Malformed map files, generated: whatever a header or an array holds, reading the map, rebuilding its
archive and resuming its run give the project's one-line errors (``hal.errors.AdaptError``), nothing else."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hal.errors import AdaptError
from learning import mapfile
from learning.archive import CVTArchive, GridArchive, Replacement
from learning.map_elites import MapElites
from learning.tasks import Evaluation
from learning.variation import IsoLineDD, PolynomialMutation


def _checkpoint(kind: str) -> dict[str, np.ndarray]:
    """The members of a valid checkpoint: a small grid (or CVT) with an extra field and a driver state."""
    extra = {"yaw": ((), np.float64), "contacts": ((2, 3), np.bool_)}
    if kind == "grid":
        archive = GridArchive([4, 3], [0, 0], [1, 1], 3, extra_fields=extra, replacement=Replacement.thesis())
        variation = PolynomialMutation()
    else:
        archive = CVTArchive.build(12, [0, 0], [1, 1], 3, seed=0, samples=200, iterations=2, extra_fields=extra)
        variation = IsoLineDD()
    driver = MapElites(archive, variation, seed=1, batch_size=8, initial=8)
    rng = np.random.default_rng(0)
    for _ in range(3):
        params = driver.ask()
        n = len(params)
        extras = {"yaw": rng.normal(size=n), "contacts": rng.random((n, 2, 3)) > 0.5}
        driver.tell(params, Evaluation(rng.random((n, 2)), rng.normal(size=n), np.ones(n, bool), extras))
    meta = {"task": "fuzz", "evaluations": driver.evaluations, "qd_offset": -1.0, "duration": 2.0}
    with tempfile.TemporaryDirectory() as tmp:
        path = mapfile.save(Path(tmp) / "m.npz", archive, meta, driver.state())
        with np.load(path) as data:
            return {k: data[k] for k in data.files}


BASES = {kind: _checkpoint(kind) for kind in ("grid", "cvt")}

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.integers(min_value=-(2**70), max_value=2**70)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4),
    max_leaves=12,
)

HEADER_PATHS = [
    (), ("magic",), ("format_version",), ("grid",), ("metadata",), ("state",),
    *[("grid", k) for k in ("kind", "cells", "descriptor_dim", "param_dim", "bins", "low", "high",
                            "replacement", "extra_fields")],
    ("grid", "bins", 0), ("grid", "low", 1), ("grid", "replacement", "margin"),
    ("grid", "replacement", "prefer_centre"), ("grid", "extra_fields", "contacts"),
    ("grid", "extra_fields", "contacts", 0), ("grid", "extra_fields", "contacts", 1), ("grid", "extra_fields", "new"),
    *[("metadata", k) for k in ("task", "evaluations", "qd_offset", "duration", "descriptors", "complete", "seed")],
    *[("state", k) for k in ("seed", "batch_size", "initial", "evaluations", "batches", "invalid", "rng",
                             "variation", "timing")],
    ("state", "rng", "state"), ("state", "rng", "state", "state"), ("state", "rng", "bit_generator"),
    ("state", "variation", "operator"), ("state", "variation", "eta"), ("state", "variation", "rate"),
    ("state", "variation", "low"), ("state", "variation", "high"), ("state", "variation", "values"),
    ("state", "variation", "parents"), ("state", "timing", "total"),
]

ARRAYS = ["header", "cells", "descriptors", "performance", "params", "extra.yaw", "extra.contacts", "grid.centroids"]

dtypes = st.sampled_from([np.bool_, np.int8, np.int64, np.uint8, np.float32, np.float64, np.complex128, "<U3"])
arrays = dtypes.flatmap(lambda dt: hnp.arrays(dt, hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=6)))

header_edit = st.tuples(st.just("header"), st.sampled_from(HEADER_PATHS), st.booleans(), json_values)
array_edit = st.tuples(st.just("array"), st.sampled_from(ARRAYS), st.booleans(), arrays)
value_edit = st.tuples(st.just("value"), st.sampled_from(["descriptors", "performance", "params", "extra.yaw",
                                                          "grid.centroids"]),
                       st.integers(0, 40), st.floats(allow_nan=True, allow_infinity=True))
edits = st.lists(st.one_of(header_edit, header_edit, array_edit, value_edit), min_size=1, max_size=3)


def _apply(members: dict[str, np.ndarray], edit: tuple) -> None:
    what, where, delete, value = edit
    if what == "value":  # one element of an array, same shape: NaN, infinity, huge or negative values
        if where in members and members[where].size and members[where].dtype.kind == "f":
            members[where] = members[where].copy()
            members[where].flat[delete % members[where].size] = value
        return
    if what == "array":
        if delete:
            members.pop(where, None)
        else:
            members[where] = value
        return
    try:
        header = json.loads(str(members["header"][()]))
    except (KeyError, ValueError, TypeError):
        return
    if not where:
        header = None if delete else value
    else:
        node = header
        for step in where[:-1]:
            try:
                node = node[step]
            except (KeyError, IndexError, TypeError):
                return
        try:
            if delete:
                del node[where[-1]]
            else:
                node[where[-1]] = value
        except (KeyError, IndexError, TypeError):
            return
    members["header"] = np.array(json.dumps(header))


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(sorted(BASES)), changes=edits)
def test_malformed_maps_give_one_line_errors_only(kind, changes):
    members = dict(BASES[kind])
    for change in changes:
        _apply(members, change)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.npz"
        np.savez(path, **members)
        try:
            m = mapfile.load(path)
            archive = m.archive()
            assert archive.filled_count == len(m)
            if m.state is not None:
                driver = MapElites.from_map(m)
                batch = driver.ask(4)
                assert batch.shape == (4, archive.param_dim) and np.all(np.isfinite(batch))
        except AdaptError as exc:
            assert "\n" not in exc.one_line()
