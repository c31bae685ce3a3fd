"""NSGA-II against hand-computed fronts and crowding distances, and ZDT1 converging near its front."""

from __future__ import annotations

import numpy as np
import pytest

from learning.nsga2 import (
    SBX,
    Breeding,
    crowding_distance,
    dominates,
    fast_non_dominated_sort,
    front_ranks,
    genotypic_diversity,
    optimize,
    rank_population,
    select_survivors,
    tournament,
)


def test_dominates_is_strict_on_one_objective():
    assert dominates(np.array([2, 2]), np.array([1, 2]))
    assert not dominates(np.array([2, 2]), np.array([2, 2]))
    assert not dominates(np.array([3, 0]), np.array([0, 3]))


def test_fronts_of_a_hand_drawn_set():
    # maximisation; drawn by hand:
    #   A(4,1) B(3,3) C(1,4) are mutually non-dominated; D(2,2) is dominated by B only; E(3,1) by A and B;
    #   F(1,1) by everyone above; G(2,2) equals D (neither dominates the other).
    f = np.array([[4, 1], [3, 3], [1, 4], [2, 2], [3, 1], [1, 1], [2, 2]], dtype=float)
    fronts = [sorted(fr.tolist()) for fr in fast_non_dominated_sort(f)]
    assert fronts == [[0, 1, 2], [3, 4, 6], [5]]
    assert front_ranks(f).tolist() == [0, 0, 0, 1, 1, 2, 1]


def test_sort_matches_brute_force_definition():
    rng = np.random.default_rng(3)
    f = rng.integers(0, 5, size=(40, 3)).astype(float)
    remaining = set(range(len(f)))
    expected = []
    while remaining:
        front = {i for i in remaining if not any(dominates(f[j], f[i]) for j in remaining)}
        expected.append(sorted(front))
        remaining -= front
    assert [sorted(fr.tolist()) for fr in fast_non_dominated_sort(f)] == expected


def test_crowding_distance_by_hand():
    # one front of four points on a line f2 = 4 - f1: f1 = 0, 1, 3, 4 (ranges 4 and 4)
    f = np.array([[0, 4], [1, 3], [3, 1], [4, 0]], dtype=float)
    d = crowding_distance(f)
    assert np.isinf(d[0]) and np.isinf(d[3])
    # point 1: neighbours at f1 = 0 and 3 -> 3/4 on each objective -> 1.5 ; point 2 likewise
    assert d[1] == pytest.approx(1.5)
    assert d[2] == pytest.approx(1.5)


def test_crowding_distance_order_independent_and_small_fronts_infinite():
    f = np.array([[0, 4], [3, 1], [1, 3], [4, 0], [2, 2]], dtype=float)
    d = crowding_distance(f)
    # sorted f1: 0,1,2,3,4 -> interior points each (2/4)*2 = 1.0
    assert np.allclose(d[[1, 2, 4]], 1.0)
    assert np.isinf(crowding_distance(np.array([[1.0, 2.0], [2.0, 1.0]]))).all()


def test_survivors_fill_whole_fronts_then_crowding():
    f = np.array([[4, 1], [3, 3], [1, 4], [2, 2], [3, 1], [1, 1], [2.5, 1.5]], dtype=float)
    # front 0 = {0,1,2}; front 1 = {3,4,6}, crowding inside it: 3 and 4 are extremes (inf), 6 finite
    keep = select_survivors(f, 5)
    assert sorted(keep.tolist()) == [0, 1, 2, 3, 4]


def test_genotypic_diversity_by_hand_and_as_tie_break():
    g = np.array([[0.0, 0.0], [3.0, 4.0], [0.0, 0.0]])
    # distances: 0-1: 5, 0-2: 0, 1-2: 5 -> means 2.5, 5, 2.5
    assert np.allclose(genotypic_diversity(g), [2.5, 5.0, 2.5])
    # all equal objectives: the diversity objective alone orders the population
    r = rank_population(np.zeros((3, 1)), g, diversity="genotype")
    assert r.order()[0] == 1
    with pytest.raises(ValueError):
        rank_population(np.zeros((3, 1)), None, diversity="genotype")


def test_tournament_prefers_lower_front():
    f = np.array([[1.0], [0.0]])
    r = rank_population(f)
    winners = tournament(r, 1000, np.random.default_rng(0))
    # index 0 wins every tournament it enters: it loses only the (1, 1) draws, a quarter of them
    assert abs(np.mean(winners == 1) - 0.25) < 0.05


def test_sbx_children_are_symmetric_around_their_parents():
    rng = np.random.default_rng(1)
    a, b = SBX(rate=1.0)(rng, np.full((500, 3), 0.3), np.full((500, 3), 0.7))
    assert (a >= 0).all() and (b <= 1).all()
    assert np.allclose(a + b, 1.0)  # inside the bounds, children keep the parents' mean
    assert 0 < np.mean(a != 0.3) < 1  # half the genes cross, on average
    same, _ = SBX(rate=0.0)(rng, np.zeros((5, 2)), np.ones((5, 2)))
    assert np.array_equal(same, np.zeros((5, 2)))


def test_breeding_config_names_its_operators():
    cfg = Breeding().config()
    assert cfg["crossover"]["eta"] == 10.0 and cfg["mutation"]["operator"] == "PolynomialMutation"


def zdt1(x: np.ndarray) -> np.ndarray:
    f1 = x[:, 0]
    g = 1 + 9 * x[:, 1:].mean(axis=1)
    f2 = g * (1 - np.sqrt(f1 / g))
    return np.column_stack([-f1, -f2])  # maximise the negatives


def test_zdt1_converges_near_its_front():
    rng = np.random.default_rng(42)
    res = optimize(zdt1, dim=10, pop_size=60, generations=120, rng=rng)
    f = -res.objectives[res.pareto_front()]
    # the true front is f2 = 1 - sqrt(f1) on f1 in [0, 1]
    gap = f[:, 1] - (1 - np.sqrt(f[:, 0]))
    assert np.median(gap) < 0.05
    assert f[:, 0].max() - f[:, 0].min() > 0.8  # spread along the whole front
    assert res.evaluations == 60 * 121


def test_optimize_is_reproducible():
    a = optimize(zdt1, 5, 10, 5, np.random.default_rng(7))
    b = optimize(zdt1, 5, 10, 5, np.random.default_rng(7))
    assert np.array_equal(a.genotypes, b.genotypes)
