"""Measures of a map (spec 3.5): coverage, QD-score, best and mean performance, and for the 2-D endpoint
map the thesis' sparseness and orientation error over the region of interest (eq. 3.6, 3.7).

Functions take plain arrays so that archives, loaded map files and the repertoires of other algorithms
(TBR-Evolution, novelty search) are measured by the same code.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from learning.tasks import orientation_error

ROI_HALF_ANGLE = np.deg2rad(60.0)
"""The region of interest lies within 60 degrees of the forward or the backward axis (thesis Fig. 3.3C)..."""
ROI_MAX_ARC = 0.6
"""... and within 0.6 m of curvilinear abscissa along the circle that reaches the point."""


def summary(performance: np.ndarray, cells: int, qd_offset: float = 0.0) -> dict[str, Any]:
    """cells, filled, coverage, qd_score, best, mean of the elites' performances.

    The QD-score is the sum of ``performance - qd_offset`` (each term floored at 0), so that it grows
    with every filled cell; best and mean are None for an empty map.
    """
    perf = np.asarray(performance, dtype=float).reshape(-1)
    filled = int(perf.size)
    return {
        "cells": int(cells),
        "filled": filled,
        "coverage": filled / cells if cells else 0.0,
        "qd_score": float(np.maximum(perf - qd_offset, 0.0).sum()),
        "best": float(perf.max()) if filled else None,
        "mean": float(perf.mean()) if filled else None,
    }


def archive_summary(archive: Any, qd_offset: float = 0.0) -> dict[str, Any]:
    """:func:`summary` of an :class:`learning.archive.Archive`."""
    return summary(archive.performance[archive.filled], archive.cells, qd_offset)


def map_summary(m: Any) -> dict[str, Any]:
    """:func:`summary` of a :class:`learning.mapfile.Map`, with the QD-score offset its run recorded."""
    return summary(m.performance, m.cell_count, float(m.metadata.get("qd_offset", 0.0) or 0.0))


def arc_length(points: np.ndarray) -> np.ndarray:
    """Curvilinear abscissa of each point along the circle through the start, centred on the lateral
    axis, that reaches it (forwards or backwards): chord * psi / sin(psi), psi the chord's angle to the
    walking axis."""
    points = np.asarray(points, dtype=float)
    chord = np.hypot(points[..., 0], points[..., 1])
    psi = np.arctan2(np.abs(points[..., 1]), np.abs(points[..., 0]))
    ratio = np.ones_like(psi)
    bent = psi > 1e-12
    ratio[bent] = psi[bent] / np.sin(psi[bent])
    return chord * ratio


def in_roi(points: np.ndarray, half_angle: float = ROI_HALF_ANGLE, max_arc: float = ROI_MAX_ARC) -> np.ndarray:
    """Whether each endpoint lies in the thesis' region of interest (front and back sectors)."""
    points = np.asarray(points, dtype=float)
    psi = np.arctan2(np.abs(points[..., 1]), np.abs(points[..., 0]))
    return (psi <= half_angle) & (arc_length(points) < max_arc)


def roi_grid(spacing: float = 0.01, half_angle: float = ROI_HALF_ANGLE, max_arc: float = ROI_MAX_ARC) -> np.ndarray:
    """The points of a ``spacing`` grid that lie in the region of interest (G of eq. 3.6)."""
    n = int(np.floor(max_arc / spacing))
    axis = np.arange(-n, n + 1) * spacing
    xx, yy = np.meshgrid(axis, axis, indexing="ij")
    points = np.stack([xx.ravel(), yy.ravel()], axis=1)
    return points[in_roi(points, half_angle, max_arc)]


def sparseness(endpoints: np.ndarray, grid: np.ndarray | None = None) -> float:
    """Mean distance (m) from the points of the ROI grid to the nearest endpoint (eq. 3.6); inf if empty."""
    from scipy.spatial import cKDTree

    endpoints = np.asarray(endpoints, dtype=float).reshape(-1, 2)
    if len(endpoints) == 0:
        return float("inf")
    grid = roi_grid() if grid is None else grid
    distances, _ = cKDTree(endpoints).query(grid)
    return float(np.mean(distances))


def mean_orientation_error(endpoints: np.ndarray, yaw: np.ndarray) -> float:
    """Mean orientation error (degrees) of the behaviours whose endpoint lies in the ROI (eq. 3.7);
    NaN if none does."""
    endpoints = np.asarray(endpoints, dtype=float).reshape(-1, 2)
    inside = in_roi(endpoints)
    if not inside.any():
        return float("nan")
    return float(np.rad2deg(orientation_error(endpoints[inside], np.asarray(yaw, dtype=float)[inside])).mean())
