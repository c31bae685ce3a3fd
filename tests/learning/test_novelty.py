"""Novelty and local competition on hand-made points."""

from __future__ import annotations

import numpy as np

from learning.novelty import local_competition, local_rank, neighbourhoods, novelty


def test_novelty_by_hand():
    pool = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [0.0, 4.0]])
    # query (0,0), itself pool row 0: neighbours 1 (d=1) and 3 (d=3 for row 2, d=4 for row 3)
    nov = novelty(np.array([[0.0, 0.0]]), pool, k=2, self_index=np.array([0]))
    assert nov[0] == (1 + 3) / 2
    # an outside query at (10, 0): nearest 3 at 7, then 1 at 9
    assert novelty(np.array([[10.0, 0.0]]), pool, k=2)[0] == 8.0


def test_self_is_excluded_but_a_copy_counts():
    pool = np.array([[0.0, 0.0], [0.0, 0.0], [2.0, 0.0]])
    idx, dist = neighbourhoods(pool[:1], pool, k=1, self_index=np.array([0]))
    assert idx[0, 0] == 1 and dist[0, 0] == 0.0


def test_small_pool_shrinks_the_neighbourhood():
    pool = np.array([[0.0, 0.0], [1.0, 1.0]])
    idx, _ = neighbourhoods(pool, pool, k=15, self_index=np.array([0, 1]))
    assert idx.shape == (2, 1)
    assert np.isinf(novelty(pool[:1], pool[:1], k=3, self_index=np.array([0])))[0]


def test_local_rank_counts_better_neighbours():
    values = np.array([5.0, 1.0, 3.0, 4.0, np.nan])
    nbrs = np.array([[1, 2], [0, 2], [3, 4]])
    # a query of value 2 is beaten by 3 only (row 0), by 5 and 3 (row 1), by 4 only (row 2)
    ranks = local_rank(np.array([2.0, 2.0, 2.0]), values, nbrs)
    assert ranks.tolist() == [1, 2, 1]  # NaN never wins


def test_local_competition_on_a_line():
    pts = np.arange(6, dtype=float)[:, None]
    quality = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    nov, rank = local_competition(pts, quality, pts, quality, k=2, self_index=np.arange(6))
    # end points have neighbours at 1 and 2 -> 1.5, interior points at 1 and 1 -> 1.0
    assert nov.tolist() == [1.5, 1, 1, 1, 1, 1.5]
    # point 0's neighbours 1, 2 both better; point 5 beats both of its neighbours
    assert rank[0] == 2 and rank[5] == 0
