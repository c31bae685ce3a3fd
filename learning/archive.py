"""Archives of elites: the best solution found so far in each cell of a behaviour space.

Two kinds share one storage and one insertion routine and differ only in how a descriptor finds its
cell: :class:`GridArchive` (an N-dimensional grid, the MAP-Elites map of the thesis) and
:class:`CVTArchive` (a centroidal Voronoi tessellation, which scales to many descriptor dimensions).

State is plain arrays (one row per cell, ``filled`` says which rows hold an elite) so an archive is
cheap to save, to restore bit for bit, and to insert into in batches.

Batch semantics: a batch behaves exactly as if its candidates arrived one at a time, in order. The
status of each candidate (:data:`NEW`, :data:`IMPROVED`, :data:`REJECTED`) is the one it would get
at its turn. This matters for the thesis rule, whose comparisons are not transitive, and it makes the
result independent of how the candidates were split into batches.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

REJECTED, IMPROVED, NEW = 0, 1, 2
"""Insertion statuses (the pyribs convention: 0 not added, 1 improved an elite, 2 filled a new cell)."""

THESIS_MARGIN = 0.05
"""Metres of forward displacement below which two gaits count as equally fast (spec 3.1)."""


@dataclass(frozen=True)
class Replacement:
    """When a newcomer replaces the elite of its cell.

    It replaces it when it is better by more than ``margin``; with ``prefer_centre``, also when the two
    are within ``margin`` of each other and the newcomer's descriptor is closer to the cell's centre.
    The default (margin 0, no centre preference) is plain MAP-Elites: strictly better wins.
    """

    margin: float = 0.0
    prefer_centre: bool = False

    @classmethod
    def thesis(cls, margin: float = THESIS_MARGIN) -> Replacement:
        """The rule of the original hexapod maps (spec 3.1)."""
        return cls(margin=margin, prefer_centre=True)

    def beats(self, perf_new: np.ndarray, dist_new: np.ndarray | None, perf_old: np.ndarray,
              dist_old: np.ndarray | None) -> np.ndarray:
        diff = perf_new - perf_old
        wins = diff > self.margin
        if self.prefer_centre:
            wins |= (np.abs(diff) <= self.margin) & (dist_new < dist_old)
        return wins


@dataclass(frozen=True)
class AddResult:
    """What :meth:`Archive.add` did with each candidate: its status and its cell (-1 when invalid)."""

    status: np.ndarray
    cells: np.ndarray

    @property
    def new(self) -> int:
        return int(np.count_nonzero(self.status == NEW))

    @property
    def improved(self) -> int:
        return int(np.count_nonzero(self.status == IMPROVED))

    @property
    def added(self) -> int:
        return int(np.count_nonzero(self.status != REJECTED))


@dataclass(frozen=True)
class Elites:
    """A set of elites as compact arrays: row i is the elite of cell ``cells[i]`` (its parameters, its
    descriptor, its performance and its extra fields). The one type for what an archive holds, what a map
    file loads (``mapfile.Map``), and what IT&E and the baselines search over."""

    descriptors: np.ndarray
    performance: np.ndarray
    params: np.ndarray
    cells: np.ndarray = None  # type: ignore[assignment]  # None: rows 0..N-1
    extras: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.cells is None:
            object.__setattr__(self, "cells", np.arange(len(self.performance), dtype=np.int64))

    def __len__(self) -> int:
        return len(self.cells)

    @classmethod
    def of(cls, source: Any) -> Elites:
        """The elites of an archive (its filled cells), or ``source`` itself when it is a set of elites."""
        if isinstance(source, Elites):
            return source
        if callable(getattr(source, "elites", None)):
            return source.elites()
        raise TypeError(f"expected elites or an archive, got {type(source).__name__}")

    def subset(self, rows: np.ndarray) -> Elites:
        """The elites at ``rows`` (e.g. a smaller map for an exhaustive oracle on few cores)."""
        rows = np.asarray(rows, dtype=np.int64)
        return Elites(self.descriptors[rows], self.performance[rows], self.params[rows], self.cells[rows],
                      {k: v[rows] for k, v in self.extras.items()})


ExtraFields = Mapping[str, tuple[Sequence[int], Any]]
"""Per-elite extra fields: name -> (shape of one elite's value, dtype), e.g. ``{"contacts": ((6, 100), bool)}``."""


class Archive(ABC):
    """Storage, insertion, sampling and export shared by every archive kind."""

    kind: str = ""

    def __init__(self, cells: int, descriptor_dim: int, param_dim: int, *,
                 extra_fields: ExtraFields | None = None, replacement: Replacement | None = None):
        if cells < 1 or descriptor_dim < 1 or param_dim < 1:
            raise ValueError("an archive needs at least one cell, one descriptor and one parameter")
        self.cells = int(cells)
        self.descriptor_dim = int(descriptor_dim)
        self.param_dim = int(param_dim)
        self.replacement = replacement or Replacement()
        self.extra_fields = {name: (tuple(int(s) for s in shape), np.dtype(dtype))
                             for name, (shape, dtype) in (extra_fields or {}).items()}
        self.filled = np.zeros(self.cells, dtype=bool)
        self.performance = np.full(self.cells, -np.inf)
        self.descriptors = np.zeros((self.cells, self.descriptor_dim))
        self.params = np.zeros((self.cells, self.param_dim))
        self.extras = {name: np.zeros((self.cells, *shape), dtype=dtype)
                       for name, (shape, dtype) in self.extra_fields.items()}
        self._centre_sq = np.full(self.cells, np.inf)
        self._ones = np.ones(self.descriptor_dim)

    # --- the two things an archive kind defines ---------------------------------------------------

    @abstractmethod
    def locate(self, descriptors: np.ndarray, distance: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """Cell of each descriptor (N, D) -> (N,) int64 and, if asked, a monotone measure of its distance
        to the cell's centre (the squared distance: it is only ever compared)."""

    def index(self, descriptors: np.ndarray) -> np.ndarray:
        """Cell of each descriptor (N, D) -> (N,) int64."""
        return self.locate(descriptors)[0]

    @abstractmethod
    def centres(self, cells: np.ndarray) -> np.ndarray:
        """Centre (descriptor space) of each cell: (N,) -> (N, D)."""

    @abstractmethod
    def definition(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """What rebuilds an empty copy: a JSON-able dict and named arrays (see :func:`from_definition`)."""

    # --- insertion ----------------------------------------------------------------------------------

    def add(self, params: np.ndarray, descriptors: np.ndarray, performance: np.ndarray,
            extras: Mapping[str, np.ndarray] | None = None, valid: np.ndarray | None = None) -> AddResult:
        """Insert a batch of candidates; returns each one's status and cell.

        Candidates that are not ``valid`` or have a non-finite performance or descriptor are rejected
        with cell -1. Missing extra fields are an error: an elite must never carry stale extras.
        """
        params = np.asarray(params, dtype=float).reshape(-1, self.param_dim)
        descriptors = np.asarray(descriptors, dtype=float).reshape(-1, self.descriptor_dim)
        performance = np.asarray(performance, dtype=float).reshape(-1)
        n = len(performance)
        if len(params) != n or len(descriptors) != n:
            raise ValueError(f"batch sizes differ: {len(params)} params, {len(descriptors)} descriptors, "
                             f"{n} performances")
        extras = {name: np.asarray(value) for name, value in (extras or {}).items()}
        if extras.keys() != self.extra_fields.keys():
            raise ValueError(f"extra fields {sorted(extras)} given, archive stores {sorted(self.extra_fields)}")
        # a row sum is finite only if every entry is (NaN and inf propagate): cheaper than all(axis=1)
        ok = np.isfinite(performance) & np.isfinite(descriptors @ self._ones)
        if valid is not None:
            ok &= np.asarray(valid, dtype=bool).reshape(-1)
        cand = np.flatnonzero(ok)
        if cand.size < n:  # work on the valid candidates only
            if cand.size == 0:
                return AddResult(np.zeros(n, dtype=np.int8), np.full(n, -1, dtype=np.int64))
            params, descriptors, performance = params[cand], descriptors[cand], performance[cand]
            extras = {name: value[cand] for name, value in extras.items()}
        cand_cells, dist = self.locate(descriptors, self.replacement.prefer_centre)
        cand_status = np.zeros(cand.size, dtype=np.int8)
        for i in _arrival_levels(cand_cells):
            c = cand_cells[i]
            empty = ~self.filled[c]
            wins = empty | self.replacement.beats(performance[i], None if dist is None else dist[i],
                                                  self.performance[c],
                                                  None if dist is None else self._centre_sq[c])
            cand_status[i] = np.where(empty, NEW, np.where(wins, IMPROVED, REJECTED))
            i, c = i[wins], c[wins]
            self.filled[c] = True
            self.performance[c] = performance[i]
            self.descriptors[c] = descriptors[i]
            self.params[c] = params[i]
            if dist is not None:
                self._centre_sq[c] = dist[i]
            for name, store in self.extras.items():
                store[c] = extras[name][i]
        if cand.size == n:
            return AddResult(cand_status, cand_cells)
        status = np.zeros(n, dtype=np.int8)
        cells = np.full(n, -1, dtype=np.int64)
        status[cand] = cand_status
        cells[cand] = cand_cells
        return AddResult(status, cells)

    # --- reading --------------------------------------------------------------------------------------

    @property
    def filled_count(self) -> int:
        return int(np.count_nonzero(self.filled))

    def __len__(self) -> int:
        return self.filled_count

    def filled_cells(self) -> np.ndarray:
        return np.flatnonzero(self.filled)

    def elites(self) -> Elites:
        """The filled cells as compact arrays (copies)."""
        cells = self.filled_cells()
        return Elites(cells=cells, params=self.params[cells].copy(), descriptors=self.descriptors[cells].copy(),
                      performance=self.performance[cells].copy(),
                      extras={k: v[cells].copy() for k, v in self.extras.items()})

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` cells drawn uniformly, with replacement, among the filled ones."""
        filled = self.filled_cells()
        if filled.size == 0:
            raise ValueError("cannot sample from an empty archive")
        return filled[rng.integers(filled.size, size=n)]

    def restore(self, elites: Elites) -> None:
        """Put back elites read from a file (replacing the content)."""
        self.filled[:] = False
        self.performance[:] = -np.inf
        self._centre_sq[:] = np.inf
        c = np.asarray(elites.cells, dtype=np.int64)
        self.filled[c] = True
        self.performance[c] = elites.performance
        self.descriptors[c] = elites.descriptors
        self.params[c] = elites.params
        for name, store in self.extras.items():
            store[c] = elites.extras[name]
        if self.replacement.prefer_centre and c.size:
            self._centre_sq[c] = self.locate(elites.descriptors, True)[1]

    def _base_definition(self) -> dict[str, Any]:
        return {"kind": self.kind, "cells": self.cells, "descriptor_dim": self.descriptor_dim,
                "param_dim": self.param_dim,
                "replacement": {"margin": self.replacement.margin,
                                "prefer_centre": self.replacement.prefer_centre},
                "extra_fields": {k: [list(shape), dtype.str] for k, (shape, dtype) in self.extra_fields.items()}}


def _arrival_levels(cells: np.ndarray) -> list[np.ndarray]:
    """Split candidate positions into rounds holding at most one candidate per cell, in arrival order.

    Round k holds the k-th arrival at each cell, so applying the rounds one after the other, each fully
    vectorised, gives exactly the result of inserting the candidates one at a time.
    """
    m = cells.size
    # cell-major, arrival-minor: unique keys, so the (faster) unstable sort keeps arrival order
    order = np.argsort(cells * m + np.arange(m))
    sorted_cells = cells[order]
    first = np.ones(m, dtype=bool)
    np.not_equal(sorted_cells[1:], sorted_cells[:-1], out=first[1:])
    if first.all():  # no two candidates share a cell: one round
        return [order]
    # the first arrival at each cell makes round 0; the (usually few) later arrivals the next rounds
    position = np.arange(m)
    rank = position - np.maximum.accumulate(np.where(first, position, 0))
    later = ~first
    rest, rest_rank = order[later], rank[later]
    if rest_rank.max() == 1:
        return [order[first], rest]
    by_rank = np.argsort(rest_rank.astype(np.uint16) if rest_rank.max() < 2**16 else rest_rank, kind="stable")
    bounds = np.cumsum(np.bincount(rest_rank)[1:])[:-1]
    return [order[first], *np.split(rest[by_rank], bounds)]


def grid_spacing(bins: np.ndarray, low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bins per unit and bin widths of a grid; ValueError where floating point cannot hold them (a span
    that overflows, a bin narrower than the smallest float, an infinite or nan bound), since every cell
    would then be computed from inf or nan."""
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        scale = np.asarray(bins, dtype=float) / (np.asarray(high, dtype=float) - np.asarray(low, dtype=float))
        width = 1.0 / scale
    if not (np.all(np.isfinite(scale)) and np.all(scale > 0) and np.all(np.isfinite(width))):
        raise ValueError(f"grid bounds low={np.asarray(low).tolist()}, high={np.asarray(high).tolist()} are too far "
                         "apart or too close for floating-point cells: give finite bounds of ordinary size")
    return scale, width


class GridArchive(Archive):
    """An N-dimensional grid: ``bins[i]`` equal bins over ``[low[i], high[i]]`` in dimension i.

    Descriptors outside the range fall into the edge cells. Cells are numbered in C order.
    """

    kind = "grid"

    def __init__(self, bins: Sequence[int], low: Sequence[float], high: Sequence[float], param_dim: int, *,
                 extra_fields: ExtraFields | None = None, replacement: Replacement | None = None):
        self.bins = np.asarray(bins, dtype=np.int64).reshape(-1)
        self.low = np.asarray(low, dtype=float).reshape(-1)
        self.high = np.asarray(high, dtype=float).reshape(-1)
        if not len(self.bins) == len(self.low) == len(self.high):
            raise ValueError("bins, low and high must have one entry per descriptor dimension")
        if np.any(self.bins < 1) or np.any(self.high <= self.low):
            raise ValueError("every dimension needs at least one bin and high > low")
        scale, width = grid_spacing(self.bins, self.low, self.high)
        super().__init__(int(np.prod(self.bins)), len(self.bins), param_dim, extra_fields=extra_fields,
                         replacement=replacement)
        self._scale = scale
        self._width = width
        self._first_centre = self.low + 0.5 * self._width
        self._last = (self.bins - 1).astype(float)
        self._strides = np.array([int(np.prod(self.bins[i + 1:])) for i in range(len(self.bins))], dtype=np.int64)
        self._strides_f = self._strides.astype(float)

    @classmethod
    def centred(cls, bins: Sequence[int], first: Sequence[float], last: Sequence[float], param_dim: int,
                **kwargs: Any) -> GridArchive:
        """A grid whose bin centres run from ``first`` to ``last`` (e.g. 5 bins centred on 0, 0.25, ..., 1:
        the cell of d is round(4 d), as in the duty-factor map)."""
        bins_a = np.asarray(bins, dtype=float)
        first_a, last_a = np.asarray(first, dtype=float), np.asarray(last, dtype=float)
        half = np.where(bins_a > 1, (last_a - first_a) / np.maximum(bins_a - 1, 1) / 2, 0.5)
        return cls(bins, first_a - half, last_a + half, param_dim, **kwargs)

    def _bins(self, descriptors: np.ndarray) -> np.ndarray:
        """Per-dimension bins as whole floats: clipped in floating point (huge values cannot overflow
        an integer), then floored."""
        x = (np.asarray(descriptors, dtype=float) - self.low) * self._scale
        np.maximum(x, 0.0, out=x)
        np.minimum(x, self._last, out=x)
        return np.floor(x, out=x)

    def grid_index(self, descriptors: np.ndarray) -> np.ndarray:
        """Per-dimension bin of each descriptor: (N, D) int64."""
        return self._bins(descriptors).astype(np.int64)

    def locate(self, descriptors: np.ndarray, distance: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        bins = self._bins(descriptors)
        cells = (bins @ self._strides_f).astype(np.int64)  # exact: cell numbers are far below 2^53
        if not distance:
            return cells, None
        offset = descriptors - self._first_centre - bins * self._width
        return cells, np.einsum("ij,ij->i", offset, offset)

    def unravel(self, cells: np.ndarray) -> np.ndarray:
        """Per-dimension bins of flat cell numbers: (N,) -> (N, D)."""
        return np.stack(np.unravel_index(np.asarray(cells, dtype=np.int64), tuple(self.bins)), axis=-1)

    def centres(self, cells: np.ndarray) -> np.ndarray:
        return self.low + (self.unravel(cells) + 0.5) / self._scale

    def definition(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        spec = self._base_definition()
        spec.update(bins=self.bins.tolist(), low=self.low.tolist(), high=self.high.tolist())
        return spec, {}


class CVTArchive(Archive):
    """Cells are the Voronoi regions of fixed centroids (Vassiliades et al. 2018, CVT-MAP-Elites)."""

    kind = "cvt"

    def __init__(self, centroids: np.ndarray, param_dim: int, *, extra_fields: ExtraFields | None = None,
                 replacement: Replacement | None = None):
        from scipy.spatial import cKDTree

        self.centroids = np.asarray(centroids, dtype=float)
        if self.centroids.ndim != 2:
            raise ValueError("centroids must be a (cells, descriptor_dim) array")
        super().__init__(len(self.centroids), self.centroids.shape[1], param_dim, extra_fields=extra_fields,
                         replacement=replacement)
        self._tree = cKDTree(self.centroids)

    @classmethod
    def build(cls, cells: int, low: Sequence[float], high: Sequence[float], param_dim: int, *, seed: int = 0,
              samples: int | None = None, iterations: int = 20, **kwargs: Any) -> CVTArchive:
        """Centroids by k-means over uniform samples of the box ``[low, high]`` (deterministic in seed)."""
        from learning.kmeans import kmeans

        rng = np.random.default_rng(seed)
        low_a, high_a = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
        points = rng.uniform(low_a, high_a, size=(samples or 20 * cells, len(low_a)))
        return cls(kmeans(points, cells, rng, iterations), param_dim, **kwargs)

    def locate(self, descriptors: np.ndarray, distance: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        dist, nearest = self._tree.query(np.asarray(descriptors, dtype=float))
        return np.asarray(nearest, dtype=np.int64), (np.square(dist) if distance else None)

    def centres(self, cells: np.ndarray) -> np.ndarray:
        return self.centroids[np.asarray(cells, dtype=np.int64)]

    def definition(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        return self._base_definition(), {"centroids": self.centroids}


def from_definition(spec: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Archive:
    """An empty archive from what :meth:`Archive.definition` returned (raises KeyError/ValueError if malformed)."""
    rep = spec.get("replacement", {})
    kwargs: dict[str, Any] = {
        "extra_fields": {k: (tuple(shape), np.dtype(dt)) for k, (shape, dt) in spec.get("extra_fields", {}).items()},
        "replacement": Replacement(float(rep.get("margin", 0.0)), bool(rep.get("prefer_centre", False))),
    }
    kind = spec["kind"]
    if kind == GridArchive.kind:
        return GridArchive(spec["bins"], spec["low"], spec["high"], int(spec["param_dim"]), **kwargs)
    if kind == CVTArchive.kind:
        return CVTArchive(arrays["centroids"], int(spec["param_dim"]), **kwargs)
    raise ValueError(f"unknown archive kind {kind!r}")
