"""Map measures: hand-computed summaries, the region of interest, sparseness and orientation error."""

from __future__ import annotations

import numpy as np
import pytest

from learning.archive import GridArchive
from learning.metrics import (
    arc_length,
    archive_summary,
    in_roi,
    mean_orientation_error,
    roi_grid,
    sparseness,
    summary,
)


def test_summary_by_hand():
    s = summary(np.array([1.0, -0.5, 2.0]), cells=10, qd_offset=-1.0)
    assert s == {"cells": 10, "filled": 3, "coverage": 0.3, "qd_score": 2.0 + 0.5 + 3.0, "best": 2.0,
                 "mean": pytest.approx(2.5 / 3)}
    # terms below the offset count 0, never negative
    assert summary(np.array([-3.0, 1.0]), cells=4, qd_offset=-1.0)["qd_score"] == 2.0
    empty = summary(np.array([]), cells=5)
    assert empty["filled"] == 0 and empty["best"] is None and empty["qd_score"] == 0.0


def test_archive_summary_reads_the_filled_cells():
    archive = GridArchive([2], [0], [1], param_dim=1)
    archive.add([[0.0], [0.0]], [[0.2], [0.7]], [0.5, 1.5])
    assert archive_summary(archive) == summary(np.array([0.5, 1.5]), 2)


def test_arc_length_and_the_region_of_interest():
    # on the axis the arc is the distance; at 45 degrees the quarter circle of radius r through (r, r)
    assert arc_length(np.array([[0.3, 0.0], [-0.2, 0.0]])) == pytest.approx([0.3, 0.2])
    assert arc_length(np.array([[0.2, 0.2]])) == pytest.approx([np.pi / 2 * 0.2])
    points = np.array([
        [0.5, 0.0],    # ahead, 0.5 m: in
        [-0.5, 0.0],   # behind: in (front and back sectors)
        [0.7, 0.0],    # too far
        [0.0, 0.3],    # sideways: outside the 60-degree sectors
        [0.2, 0.3],    # 56 degrees off the axis, arc 0.36 * 0.98/0.83: in
        [0.3, 0.4],    # 53 degrees, chord 0.5, arc 0.58: in
        [0.32, 0.42],  # 53 degrees, arc 0.62: out
    ])
    assert in_roi(points).tolist() == [True, True, False, False, True, True, False]


def test_sparseness_is_the_mean_distance_from_the_roi_grid():
    grid = roi_grid(0.01)
    assert np.all(in_roi(grid))
    assert len(grid) > 1000
    one = np.array([[0.0, 0.0]])
    assert sparseness(one, grid) == pytest.approx(np.hypot(grid[:, 0], grid[:, 1]).mean())
    # the grid's own points leave nothing uncovered
    assert sparseness(grid, grid) == 0.0
    assert sparseness(np.empty((0, 2))) == float("inf")


def test_mean_orientation_error_counts_only_the_roi_in_degrees():
    endpoints = np.array([[0.3, 0.0], [0.2, 0.2], [0.0, 0.5]])  # the last is outside the ROI
    yaw = np.array([np.deg2rad(10), np.pi / 2 - np.deg2rad(30), 0.0])
    assert mean_orientation_error(endpoints, yaw) == pytest.approx(20.0)
    assert np.isnan(mean_orientation_error(np.array([[0.0, 0.5]]), np.zeros(1)))
