"""The state-based GP across targets (spec 7.1-7.3): the exact affine prior, means that change without a refactor,
blacklists that outlive a target, and data kept from target to target."""

from __future__ import annotations

import numpy as np
import pytest

from learning.gp import AffineMean, GaussianProcess, MapMean, Matern52, affine_fit
from learning.ite import TrialResult, recover_sequence
from learning.mboa import ARM, MBOA, UCB, DistanceToTarget, TrialCap, learned_prior
from learning.tasks import Task


def _cells(n: int = 30) -> np.ndarray:
    g = np.linspace(-0.6, 0.6, n)
    return np.array(np.meshgrid(g, g)).reshape(2, -1).T


TURN = np.array([[0.6, -0.5], [0.5, 0.6]])
SHIFT = np.array([0.7, 0.4])


def _seen(x: np.ndarray) -> np.ndarray:
    """A camera's view of the arm's positions: turned, scaled, shifted, and bent a little (the damage)."""
    return x @ TURN.T + SHIFT + 0.04 * np.sin(6 * x[:, ::-1])


def test_affine_fit_maximises_the_likelihood() -> None:
    cells = _cells(12)
    base = MapMean(cells, cells)
    rng = np.random.default_rng(0)
    picks = rng.choice(len(cells), 25, replace=False)
    gp = GaussianProcess(Matern52(0.1), noise=0.03, mean=AffineMean(base))
    for i in picks:
        gp.add(cells[i], _seen(cells[i][None])[0])
    fitted = affine_fit(gp, gp.mean, base(gp.points[gp.valid]), gp.observations)
    gp.set_hyperparameters(mean=fitted)
    best = gp.log_marginal_likelihood()
    for k in range(fitted.parameters.size):
        for step in (-1e-3, 1e-3):
            theta = fitted.parameters.copy()
            theta[k] += step
            gp.set_hyperparameters(mean=fitted.with_parameters(theta))
            assert gp.log_marginal_likelihood() < best
    np.testing.assert_allclose(fitted.a, TURN, atol=0.1)


def test_too_few_trials_change_the_prior_as_little_as_they_can() -> None:
    cells = _cells(6)
    base = MapMean(cells, cells)
    gp = GaussianProcess(Matern52(0.1), noise=0.03, mean=AffineMean(base))
    x, y = cells[3], np.array([0.5, 0.5])
    gp.add(x, y)
    fitted = affine_fit(gp, gp.mean, base(gp.points), gp.observations)
    design = np.array([*x, 1.0])
    step = np.outer(design, y - x) / (design @ design)  # the least-norm step that fits the one trial
    np.testing.assert_allclose(fitted.a, np.eye(2) + step[:2].T, atol=1e-12)
    np.testing.assert_allclose(fitted.b, step[2], atol=1e-12)


def test_a_new_mean_keeps_the_factors_and_the_posterior_exact() -> None:
    cells = _cells(10)
    base = MapMean(cells, cells)
    gp = GaussianProcess(Matern52(0.2), noise=0.01, mean=AffineMean(base))
    for i in (3, 17, 40, 41, 77):
        gp.add(cells[i], _seen(cells[i][None])[0])
    gp.add(cells[60], None)  # a blacklisted point
    post = gp.posterior(cells)
    post.mean()
    version = gp.version
    new = AffineMean(base, TURN, SHIFT)
    gp.set_hyperparameters(mean=new)
    assert gp.version == version  # no refactor
    gp.add(cells[90], _seen(cells[90][None])[0])
    ref = GaussianProcess(Matern52(0.2), noise=0.01, mean=new).fit(gp.points, np.array(
        [v if v is not None else [np.nan, np.nan] for v in gp.data()]))
    mean, var = ref.predict(cells)
    np.testing.assert_allclose(post.mean(), mean, atol=1e-10)
    np.testing.assert_allclose(post.variance(), var, atol=1e-10)


def test_blacklisted_cells_stay_blacklisted_across_targets() -> None:
    cells = _cells(5)
    mboa = MBOA(cells, MapMean(cells, cells), length_scale=0.1, noise=0.03, acquisition=UCB(0.0),
                aggregator=DistanceToTarget((0.0, 0.0)), stopping=TrialCap(5))
    first = mboa.ask()
    mboa.tell(first, None)
    mboa.retarget(DistanceToTarget(tuple(cells[first])))
    assert mboa.ask() != first


class _Reach(Task):
    """A fake arm task: the state is a 2-D position, the map's descriptor its prior."""

    config = ARM.with_(threshold=-0.03)

    def __init__(self, target: tuple[float, float]):
        self.target = target

    def outcome_prior(self, elites: object) -> np.ndarray:
        return elites.descriptors  # type: ignore[attr-defined]

    def aggregator(self) -> DistanceToTarget:
        return DistanceToTarget(self.target)


class _Elites:
    def __init__(self, descriptors: np.ndarray):
        self.descriptors = descriptors


@pytest.mark.parametrize("keep", [True, False])
def test_recover_sequence_runs_every_target(keep: bool) -> None:
    cells = _cells()
    seen = _seen(cells)
    tasks = [_Reach(tuple(seen[i])) for i in (200, 230, 480)]

    def evaluate_for(task: _Reach):
        return lambda cell: TrialResult(float(task.aggregator()(seen[cell][None])[0]), 4.0, 0.0, seen[cell])

    done = []
    results = recover_sequence(evaluate_for, _Elites(cells), tasks, keep_data=keep, refit=learned_prior(),
                               on_task=lambda i, r: done.append(i))
    assert done == [0, 1, 2] and all(r.best >= -0.03 for r in results)


def test_the_second_target_needs_fewer_trials_when_the_data_are_kept() -> None:
    cells = _cells()
    seen = _seen(cells)
    tasks = [_Reach(tuple(seen[i])) for i in (200, 263)]

    def evaluate_for(task: _Reach):
        return lambda cell: TrialResult(float(task.aggregator()(seen[cell][None])[0]), 4.0, 0.0, seen[cell])

    kept = recover_sequence(evaluate_for, _Elites(cells), tasks, keep_data=True, refit=learned_prior())
    fresh = recover_sequence(evaluate_for, _Elites(cells), tasks, keep_data=False, refit=learned_prior())
    assert kept[0].count == fresh[0].count  # the same first search
    assert kept[1].best >= -0.03 and kept[1].count < fresh[1].count


def test_keeping_data_needs_the_state_model() -> None:
    with pytest.raises(ValueError, match="state model"):
        recover_sequence(lambda task: None, _Elites(_cells(3)), [], keep_data=True, model="score")

