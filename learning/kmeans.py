"""k-means (Lloyd's algorithm) on a k-d tree: the centroids of CVT archives and of spread-out targets.

A k-d tree finds each point's nearest centroid in O(log k), which keeps 15,625 centroids over 300,000
samples in a few seconds where a dense distance matrix would not fit in memory.
"""

from __future__ import annotations

import numpy as np


def kmeans(points: np.ndarray, k: int, rng: np.random.Generator, iterations: int = 20,
           restarts: int = 1) -> np.ndarray:
    """``k`` centroids of ``points`` (N, d): Lloyd iterations from ``k`` distinct sample points, the
    lowest-inertia result of ``restarts`` starts. Deterministic in the state of ``rng``."""
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=float)
    if not 1 <= k <= len(points):
        raise ValueError(f"k-means needs 1 <= k <= {len(points)} points, got k = {k}")
    best, best_inertia = None, np.inf
    for _ in range(restarts):
        centroids = points[rng.choice(len(points), size=k, replace=False)].copy()
        for _ in range(iterations):
            _, nearest = cKDTree(centroids).query(points)
            counts = np.bincount(nearest, minlength=k)
            sums = np.zeros_like(centroids)
            np.add.at(sums, nearest, points)
            moved = counts > 0
            centroids[moved] = sums[moved] / counts[moved, None]
        inertia = float(np.sum(np.square(cKDTree(centroids).query(points)[0]))) if restarts > 1 else 0.0
        if best is None or inertia < best_inertia:
            best, best_inertia = centroids, inertia
    return best
