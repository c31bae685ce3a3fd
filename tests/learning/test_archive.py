"""Grid and CVT archives: cells, batch insertion statuses, the thesis replacement rule, extras, sampling."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from learning.archive import (
    IMPROVED,
    NEW,
    REJECTED,
    CVTArchive,
    GridArchive,
    Replacement,
    from_definition,
)


def _grid(**kwargs) -> GridArchive:
    return GridArchive([3, 4], [0.0, 0.0], [3.0, 2.0], param_dim=2, **kwargs)


def test_grid_cells_are_c_ordered_and_clip_at_the_edges():
    archive = _grid()
    d = np.array([[0.5, 0.2], [2.9, 1.9], [1.0, 0.5], [-5.0, 9.0], [1.2, 1.3], [1e300, -1e300], [-0.4, 0.0]])
    # bins are 1.0 wide in x and 0.5 wide in y; cell = 4 * ix + iy
    assert archive.index(d).tolist() == [0, 11, 5, 3, 6, 8, 0]
    assert archive.centres(np.array([6])).tolist() == [[1.5, 1.25]]
    assert archive.unravel(np.array([11])).tolist() == [[2, 3]]


@pytest.mark.parametrize("low, high", [([-1e308], [1e308]), ([0.0], [5e-324]), ([0.0], [np.inf]),
                                       ([np.nan], [1.0])])
def test_grid_refuses_bounds_its_cell_arithmetic_cannot_hold(low, high):
    # a span that overflows, a width below the smallest float, an infinite or missing bound: cells would be
    # computed from inf or nan, so the archive (and a map file that holds such bounds) is refused
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="grid bounds"):
            GridArchive([4], low, high, param_dim=1)


def test_centred_grid_puts_cell_k_around_k_over_4():
    archive = GridArchive.centred([5, 5], [0, 0], [1, 1], param_dim=1)
    d = np.array([[0.0, 0.12], [0.13, 0.37], [0.38, 0.62], [0.63, 0.87], [0.88, 1.0]])
    assert archive.grid_index(d).tolist() == [[0, 0], [1, 1], [2, 2], [3, 3], [4, 4]]
    assert archive.centres(np.array([0, 24])).tolist() == [[0.0, 0.0], [1.0, 1.0]]


def test_a_batch_acts_like_one_candidate_at_a_time():
    archive = _grid()
    same_cell = np.array([[0.5, 0.2]] * 4)
    result = archive.add(np.arange(8.0).reshape(4, 2), same_cell, np.array([1.0, 2.0, 1.5, 2.0]))
    assert result.status.tolist() == [NEW, IMPROVED, REJECTED, REJECTED]  # a tie does not replace
    assert archive.performance[0] == 2.0 and archive.params[0].tolist() == [2.0, 3.0]
    result = archive.add(np.zeros((2, 2)), np.array([[0.5, 0.2], [2.5, 0.2]]), np.array([1.0, -3.0]))
    assert result.status.tolist() == [REJECTED, NEW]
    assert archive.filled_count == 2 and result.new == 1 and result.added == 1


_CENTROIDS = np.random.default_rng(1).random((9, 2)) * [3, 2]


@pytest.mark.parametrize("kind", ["grid", "cvt"])
@pytest.mark.parametrize("rule", [Replacement(), Replacement(margin=0.2), Replacement.thesis(0.3)])
def test_batch_insertion_equals_sequential_insertion(rule, kind):
    rng = np.random.default_rng(7)
    n = 600
    params, desc, perf = rng.random((n, 2)), rng.random((n, 2)) * [3, 2], rng.normal(size=n)

    def make():
        return _grid(replacement=rule) if kind == "grid" else CVTArchive(_CENTROIDS, 2, replacement=rule)

    batched, sequential = make(), make()
    status = batched.add(params, desc, perf).status
    one_by_one = [sequential.add(params[i:i + 1], desc[i:i + 1], perf[i:i + 1]).status[0] for i in range(n)]
    assert status.tolist() == one_by_one
    for name in ("filled", "performance", "descriptors", "params"):
        assert np.array_equal(getattr(batched, name), getattr(sequential, name))


def test_thesis_rule_margin_and_distance_to_centre():
    # one cell per unit square, centre (0.5, 0.5); the occupant is 0.1 from the centre
    def occupied() -> GridArchive:
        archive = GridArchive([1, 1], [0, 0], [1, 1], param_dim=1, replacement=Replacement.thesis())
        archive.add([[0.0]], [[0.6, 0.5]], [1.0])
        return archive

    closer, further = [0.55, 0.5], [0.8, 0.5]
    cases = [  # (performance, descriptor, replaces?)
        (1.04, closer, True),    # within 0.05 and closer
        (1.04, further, False),  # within 0.05 but further
        (1.06, further, True),   # better by more than 0.05
        (0.97, closer, True),    # slightly worse but within 0.05 and closer
        (0.94, closer, False),   # worse by more than 0.05
    ]
    for perf, desc, replaces in cases:
        archive = occupied()
        status = archive.add([[1.0]], [desc], [perf]).status[0]
        assert status == (IMPROVED if replaces else REJECTED), (perf, desc)
        assert archive.performance[0] == (perf if replaces else 1.0)
    exact = GridArchive([1, 1], [0, 0], [1, 1], param_dim=1, replacement=Replacement.thesis())
    exact.add([[0.0], [0.0]], [closer, further], [0.0, 0.05])
    assert exact.performance[0] == 0.0  # better by exactly the margin counts as "within"


def test_thesis_rule_depends_on_arrival_order():
    # not transitive: A (1.00, 0.1 off), B (1.04, 0.3 off), C (0.98, 0.0 off)
    a, b, c = ([0.6, 0.5], 1.00), ([0.8, 0.5], 1.04), ([0.5, 0.5], 0.98)

    def final(order):
        archive = GridArchive([1, 1], [0, 0], [1, 1], param_dim=1, replacement=Replacement.thesis())
        archive.add(np.zeros((3, 1)), [x[0] for x in order], [x[1] for x in order])
        return archive.performance[0]

    assert final([a, b, c]) == 0.98  # B does not beat A (not better by 0.05, further); C beats A
    assert final([b, a, c]) == 0.98  # A beats B (closer, within), C beats A
    assert final([c, b, a]) == 1.00  # B beats C by 0.06, then A beats B (closer, within)
    assert final([b, c, a]) == 1.00  # C is 0.06 below B: rejected; A beats B


def test_invalid_and_non_finite_candidates_are_rejected_without_a_cell():
    archive = _grid()
    result = archive.add(np.zeros((4, 2)), [[0.5, 0.2], [np.nan, 0.0], [0.5, 0.2], [1.5, 0.2]],
                         [np.nan, 1.0, 2.0, 3.0], valid=[True, True, True, False])
    assert result.status.tolist() == [REJECTED, REJECTED, NEW, REJECTED]
    assert result.cells.tolist() == [-1, -1, 0, -1]
    assert archive.filled_count == 1


def test_extra_fields_travel_with_their_elite():
    archive = _grid(extra_fields={"contacts": ((2, 3), bool), "yaw": ((), float)})
    contacts = np.zeros((3, 2, 3), dtype=bool)
    contacts[1, 0, 2] = True
    archive.add(np.zeros((3, 2)), [[0.5, 0.2]] * 3, [1.0, 3.0, 2.0],
                {"contacts": contacts, "yaw": np.array([0.1, 0.2, 0.3])})
    assert archive.extras["contacts"][0].tolist() == [[False, False, True], [False, False, False]]
    assert archive.extras["yaw"][0] == 0.2
    assert archive.extras["contacts"].dtype == bool
    with pytest.raises(ValueError, match="extra fields"):
        archive.add(np.zeros((1, 2)), [[0.5, 0.2]], [1.0])


def test_sampling_is_uniform_over_filled_cells():
    archive = _grid()
    archive.add(np.zeros((3, 2)), [[0.5, 0.2], [1.5, 1.2], [2.5, 1.8]], [0.0, 5.0, -2.0])
    cells = archive.sample(np.random.default_rng(0), 30_000)
    assert set(np.unique(cells)) == set(archive.filled_cells())
    counts = np.bincount(cells, minlength=archive.cells)[archive.filled_cells()]
    assert np.all(np.abs(counts / 30_000 - 1 / 3) < 0.015)
    with pytest.raises(ValueError):
        _grid().sample(np.random.default_rng(0), 1)


def test_elites_restore_into_an_identical_archive():
    archive = _grid(extra_fields={"yaw": ((), float)}, replacement=Replacement.thesis())
    rng = np.random.default_rng(3)
    archive.add(rng.random((50, 2)), rng.random((50, 2)) * [3, 2], rng.random(50), {"yaw": rng.random(50)})
    copy = from_definition(*archive.definition())
    copy.restore(archive.elites())
    for name in ("filled", "performance", "descriptors", "params"):
        assert np.array_equal(getattr(copy, name), getattr(archive, name))
    # and it goes on behaving the same (centre distances are restored too)
    more = rng.random((40, 2)), rng.random((40, 2)) * [3, 2], rng.random(40), {"yaw": rng.random(40)}
    assert np.array_equal(copy.add(*more).status, archive.add(*more).status)


def test_cvt_archive_uses_the_nearest_centroid_and_is_seeded():
    a = CVTArchive.build(50, [0, 0], [1, 1], param_dim=3, seed=4, samples=2000, iterations=10)
    b = CVTArchive.build(50, [0, 0], [1, 1], param_dim=3, seed=4, samples=2000, iterations=10)
    assert np.array_equal(a.centroids, b.centroids)
    points = np.random.default_rng(5).random((300, 2))
    brute = np.argmin(((points[:, None, :] - a.centroids[None]) ** 2).sum(-1), axis=1)
    assert np.array_equal(a.index(points), brute)
    result = a.add(np.zeros((300, 3)), points, np.ones(300))
    assert a.filled_count == len(np.unique(brute)) == result.new
    assert np.array_equal(from_definition(*a.definition()).centroids, a.centroids)
