"""Novelty (Lehman and Stanley 2011) and local competition over behaviour descriptors.

The neighbourhood N(c) of a query is its ``k`` nearest points (Euclidean) in a pool, usually the
population plus the novelty archive. A query that is itself in the pool is told so with ``self_index``
and is never its own neighbour; an archived copy of it, being another entry, still is (which is what
makes an already-archived behaviour less novel).
"""

from __future__ import annotations

import numpy as np


def neighbourhoods(queries: np.ndarray, pool: np.ndarray, k: int,
                   self_index: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Indices (N, k') into ``pool`` of each query's nearest points, nearest first, and their distances.

    ``self_index[i]`` is the pool row of query i (or -1 when it is not in the pool). ``k'`` is ``k``
    or fewer when the pool is smaller. Ties are broken by pool order, so results are reproducible.
    """
    q = np.atleast_2d(np.asarray(queries, dtype=float))
    p = np.atleast_2d(np.asarray(pool, dtype=float))
    d = np.sqrt(((q[:, None, :] - p[None, :, :]) ** 2).sum(axis=2))
    if self_index is not None:
        self_index = np.asarray(self_index, dtype=int)
        rows = np.flatnonzero(self_index >= 0)
        d[rows, self_index[rows]] = np.inf
    available = len(p) - (0 if self_index is None else int(np.any(self_index >= 0)))
    kk = max(0, min(k, available))
    if kk == 0:
        return np.zeros((len(q), 0), dtype=int), np.zeros((len(q), 0))
    idx = np.argsort(d, axis=1, kind="stable")[:, :kk]
    return idx, np.take_along_axis(d, idx, axis=1)


def novelty(queries: np.ndarray, pool: np.ndarray, k: int = 15,
            self_index: np.ndarray | None = None) -> np.ndarray:
    """Mean distance from each query to its ``k`` nearest neighbours in ``pool`` (thesis eq. 3.1).

    With an empty neighbourhood (a pool that holds only the query) novelty is +inf: nothing seen yet.
    """
    _, dist = neighbourhoods(queries, pool, k, self_index)
    if dist.shape[1] == 0:
        return np.full(len(dist), np.inf)
    return dist.mean(axis=1)


def local_rank(query_values: np.ndarray, pool_values: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
    """Number of neighbours that beat each query (thesis eq. 3.2, 3.3): 0 = best of its niche.

    ``neighbours`` are indices into ``pool_values`` as returned by ``neighbourhoods``. NaN values
    (unknown quality) never beat anyone.
    """
    q = np.asarray(query_values, dtype=float)
    p = np.asarray(pool_values, dtype=float)
    if neighbours.shape[1] == 0:
        return np.zeros(len(q), dtype=int)
    return (p[neighbours] > q[:, None]).sum(axis=1)


def local_competition(queries: np.ndarray, query_values: np.ndarray, pool: np.ndarray,
                      pool_values: np.ndarray, k: int = 15,
                      self_index: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Novelty and local-competition rank of each query against the same neighbourhood."""
    idx, dist = neighbourhoods(queries, pool, k, self_index)
    nov = np.full(len(idx), np.inf) if dist.shape[1] == 0 else dist.mean(axis=1)
    return nov, local_rank(query_values, pool_values, idx)
