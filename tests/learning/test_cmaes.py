"""CMA-ES against the functions its authors benchmark it on, and CMA-ME's emitters in the MAP-Elites driver:
ranking, restarts, checkpoints, and the published result that they illuminate faster than isotropic
operators."""

from __future__ import annotations

import json

import numpy as np
import pytest

from learning import mapfile
from learning.archive import IMPROVED, NEW, REJECTED
from learning.cmaes import CMAES
from learning.evaluation import Evaluator
from learning.map_elites import MapElites, run_metadata
from learning.metrics import archive_summary
from learning.tasks import ArmTask
from learning.variation import CMAImprovement, from_config, named
from tests.learning.test_tasks import FakeArm


def _minimise(f, search: CMAES, rng, offspring: int, budget: int, target: float) -> int:
    """Evaluations until f(mean) < target (plain CMA-ES: the better half are the parents)."""
    for spent in range(offspring, budget + 1, offspring):
        x = search.sample(rng, offspring)
        search.update(x[np.argsort(f(x))[: offspring // 2]])
        if f(search.mean[None])[0] < target:
            return spent
    raise AssertionError(f"not below {target} in {budget} evaluations: {f(search.mean[None])[0]}")


def _rosenbrock(x):
    return np.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=1)


def test_cma_es_solves_rosenbrock_in_8_dimensions_within_its_published_budget():
    # Hansen's tutorial: the default (4 + 3 ln n offspring) CMA-ES solves 8-D Rosenbrock in roughly 4,000-6,000
    # evaluations; an isotropic ES needs orders of magnitude more on this curved valley
    spent = _minimise(_rosenbrock, CMAES.start(np.zeros(8), 0.5), np.random.default_rng(0), 12, 20_000, 1e-10)
    assert spent < 10_000


def test_cma_es_learns_the_shape_of_an_ill_conditioned_ellipsoid():
    scales = 10.0 ** np.linspace(0, 3, 6)  # axis ratio 1000: condition number 1e6

    def ellipsoid(x):
        return np.sum((x * scales) ** 2, axis=1)

    search = CMAES.start(np.ones(6), 1.0)
    _minimise(ellipsoid, search, np.random.default_rng(1), 10, 30_000, 1e-12)
    # the learnt covariance approximates the inverse Hessian: its axis lengths follow 1 / scales (ratio 1000;
    # about 820 here)
    lengths = np.sqrt(np.diag(search.cov))
    ratio = lengths[0] / lengths[-1]
    assert 100 < ratio < 10_000


def test_cma_es_state_survives_json_and_a_bad_one_is_refused():
    search = CMAES.start(np.zeros(4), 0.3)
    rng = np.random.default_rng(2)
    for _ in range(5):
        search.update(search.sample(rng, 8)[:3])
    clone = CMAES.from_state(json.loads(json.dumps(search.state())), 4)
    assert np.array_equal(clone.sample(np.random.default_rng(3), 5), search.sample(np.random.default_rng(3), 5))
    with pytest.raises(ValueError, match="of 5 dimensions"):
        CMAES.from_state(search.state(), 5)
    with pytest.raises(ValueError, match="not a CMA-ES state"):
        CMAES.from_state({"mean": [0.0]}, 1)


def test_a_degenerate_search_is_worn_out():
    search = CMAES.start(np.zeros(3), 1e-13)
    assert search.worn_out()
    assert not CMAES.start(np.zeros(3), 0.1).worn_out()


def _one_search(**kwargs) -> CMAImprovement:
    op = CMAImprovement(emitters=1, **kwargs)
    op(np.random.default_rng(0), np.full((6, 2), 0.5))
    return op


def test_emitters_rank_new_cells_before_improvements_by_gain():
    op = _one_search(learn_from="clipped")  # learns from the offspring it is told of
    search = op._searches[0]
    offspring = np.array([[0.1, 0.1], [0.2, 0.2], [0.3, 0.3], [0.4, 0.4], [0.5, 0.5], [0.6, 0.6]])
    status = np.array([IMPROVED, NEW, REJECTED, NEW, IMPROVED, REJECTED])
    gain = np.array([5.0, 0.1, 9.0, 0.2, 1.0, 9.0])
    expected = CMAES.from_state(search.state(), 2)
    expected.update(offspring[[3, 1, 0, 4]])  # new (0.2, 0.1), then improved (5.0, 1.0); rejected ones left out
    op.observe(offspring, status, gain, gain)
    assert np.array_equal(op._searches[0].mean, expected.mean)
    assert np.array_equal(op._searches[0].cov, expected.cov)


@pytest.mark.parametrize("learn_from", ["drawn", "clipped"])
def test_a_search_learns_from_the_points_it_drew_or_from_what_the_archive_saw(learn_from):
    # a search started on the range's edge: about half its draws lie outside and reach the archive clipped
    op = CMAImprovement(emitters=1, sigma0=0.3, learn_from=learn_from)
    parents = np.tile([0.0, 1.0, 0.5], (8, 1))
    children = op(np.random.default_rng(2), parents)
    drawn = CMAES.start(parents[0], 0.3).sample(np.random.default_rng(2), 8)
    assert np.array_equal(children, np.clip(drawn, 0.0, 1.0)) and not np.array_equal(children, drawn)
    status = np.full(8, NEW)
    gain = np.arange(8.0)
    expected = CMAES.start(parents[0], 0.3)
    expected.update((drawn if learn_from == "drawn" else children)[::-1])  # best (largest gain) first
    op.observe(children, status, gain, gain)
    assert np.array_equal(op._searches[0].mean, expected.mean)
    assert np.array_equal(op._searches[0].cov, expected.cov)


def test_a_search_whose_offspring_were_all_rejected_restarts_at_an_elite():
    op = _one_search()
    op.observe(np.zeros((6, 2)), np.full(6, REJECTED), np.zeros(6), np.zeros(6))
    assert op._searches[0] is None
    op(np.random.default_rng(1), np.tile([0.2, 0.9], (6, 1)))
    assert np.array_equal(op._searches[0].mean, [0.2, 0.9]) and op._searches[0].sigma == pytest.approx(0.1)


def test_emitters_share_the_batch_and_stay_inside_the_range():
    op = CMAImprovement(emitters=3, sigma0=0.5, low=-1.0, high=2.0)
    parents = np.random.default_rng(4).uniform(-1, 2, (10, 5))
    children = op(np.random.default_rng(5), parents)
    assert children.shape == (10, 5) and children.min() >= -1.0 and children.max() <= 2.0
    assert [s.stop - s.start for s in op._shares] == [3, 4, 3]
    # each search starts at the first elite of its share, with sigma0 of the range
    assert [s.mean.tolist() for s in op._searches] == [parents[0].tolist(), parents[3].tolist(), parents[7].tolist()]
    assert op._searches[0].sigma == pytest.approx(1.5)


def test_an_optimizing_search_climbs_on_performance_whatever_the_archive_did():
    # two searches of six offspring each: an improvement emitter, then an optimizing one
    op = CMAImprovement(emitters=2, sigma0=0.1, learn_from="clipped", optimizing=1)
    children = op(np.random.default_rng(0), np.full((12, 2), 0.5))
    optimizer = CMAES.from_state(op._searches[1].state(), 2)
    status = np.full(12, REJECTED)  # the archive took nothing: no cell was new or improved
    performance = np.array([1.0, 2, 3, 4, 5, 6, 0.3, np.nan, 0.9, 0.1, np.nan, 0.5])  # NaN: invalid episodes
    op.observe(children, status, np.zeros(12), performance)
    assert op._searches[0] is None  # the improvement emitter restarts
    optimizer.update(children[[6 + 2, 6 + 5, 6 + 0]])  # the better half of its six (three), best first
    assert np.array_equal(op._searches[1].mean, optimizer.mean) and np.array_equal(op._searches[1].cov, optimizer.cov)
    op(np.random.default_rng(1), np.full((12, 2), 0.2))
    op.observe(children, status, np.zeros(12), np.full(12, np.nan))
    assert op._searches[1] is None  # no valid offspring: it restarts at an elite too


def test_the_emitters_config_records_settings_not_what_they_learnt():
    op = named("cmame", CMAImprovement(low=-2.0, high=3.0))
    assert isinstance(op, CMAImprovement) and (op.low, op.high) == (-2.0, 3.0)
    op(np.random.default_rng(0), np.zeros((20, 3)))
    assert op.config() == {"operator": "CMAImprovement", "emitters": 10, "sigma0": 0.1, "low": -2.0, "high": 3.0,
                           "learn_from": "drawn", "optimizing": 0}
    assert from_config(op.config()).config() == op.config()
    older = {k: v for k, v in op.config().items() if k != "optimizing"}  # saved before the setting existed
    assert from_config(older).optimizing == 0
    op.check(3)
    assert op.state()[0] is not None  # check ran on a copy: the live operator is untouched
    for bad in ({"emitters": 0}, {"sigma0": -1.0}, {"learn_from": "mean"}, {"optimizing": 11}, {"optimizing": -1},
                {"optimizing": 1.5}):
        with pytest.raises(ValueError, match="not an operator configuration"):
            from_config({**op.config(), **bad})


def _arm_driver(variation: str, seed: int) -> tuple[ArmTask, MapElites]:
    task = ArmTask(FakeArm(), bins=100)
    return task, MapElites(task.archive(), named(variation, task.variation()), seed=seed,
                           initial=task.initial_batch, batch_size=task.batch_size)


def test_a_resumed_cmame_map_is_the_uninterrupted_one(tmp_path):
    task, whole = _arm_driver("cmame", 5)
    whole.run(8000, Evaluator(task), progress=False)
    _, first = _arm_driver("cmame", 5)
    first.run(4400, Evaluator(task), progress=False)
    path = mapfile.save(tmp_path / "half.npz", first.archive, run_metadata(task, first, 8000), first.state())
    resumed = MapElites.from_map(mapfile.load(path))
    resumed.run(8000, Evaluator(task), progress=False)
    for key in ("filled", "performance", "params"):
        assert np.array_equal(getattr(whole.archive, key), getattr(resumed.archive, key))
    assert resumed.state() == whole.state() | {"timing": resumed.state()["timing"]}


def test_a_resumed_map_with_optimizing_searches_is_the_uninterrupted_one(tmp_path):
    task = ArmTask(FakeArm(), bins=100)

    def run() -> MapElites:
        operator = CMAImprovement(low=task.variation().low, high=task.variation().high, optimizing=4)
        return MapElites(task.archive(), operator, seed=2, initial=task.initial_batch, batch_size=task.batch_size)

    whole, first = run(), run()
    whole.run(6000, Evaluator(task), progress=False)
    first.run(3200, Evaluator(task), progress=False)
    path = mapfile.save(tmp_path / "half.npz", first.archive, run_metadata(task, first, 6000), first.state())
    resumed = MapElites.from_map(mapfile.load(path))
    assert resumed.variation.optimizing == 4
    resumed.run(6000, Evaluator(task), progress=False)
    assert np.array_equal(whole.archive.params, resumed.archive.params)
    assert resumed.state() == whole.state() | {"timing": resumed.state()["timing"]}


def test_a_map_saved_before_learn_from_existed_resumes_learning_from_clipped_points(tmp_path):
    task = ArmTask(FakeArm(), bins=100)

    def clipped_run() -> MapElites:
        operator = CMAImprovement(low=task.variation().low, high=task.variation().high, learn_from="clipped")
        return MapElites(task.archive(), operator, seed=3, initial=task.initial_batch, batch_size=task.batch_size)

    whole, first = clipped_run(), clipped_run()
    whole.run(6000, Evaluator(task), progress=False)
    first.run(3200, Evaluator(task), progress=False)
    state = first.state()
    del state["variation"]["learn_from"]  # as the maps saved before the setting were
    path = mapfile.save(tmp_path / "old.npz", first.archive, run_metadata(task, first, 6000), state)
    resumed = MapElites.from_map(mapfile.load(path))
    assert resumed.variation.learn_from == "clipped"
    resumed.run(6000, Evaluator(task), progress=False)
    assert np.array_equal(whole.archive.params, resumed.archive.params)


def test_a_checkpoint_without_the_emitters_state_is_refused(tmp_path):
    task, driver = _arm_driver("cmame", 1)
    driver.run(1200, Evaluator(task), progress=False)
    state = driver.state()
    del state["variation_state"]
    with pytest.raises(Exception, match="variation_state"):
        MapElites.from_state(driver.archive, state)


def test_cmame_illuminates_the_arm_faster_than_the_thesis_operator_and_isoline():
    # Fontaine et al. 2020 (the planar arm): CMA-ME's improvement emitters beat MAP-Elites and
    # MAP-Elites (line) on QD-score at equal evaluations; here at 40,000 on the 8-joint arm, seeds 1-3
    # (QD-score 1401-1424 against 1336-1347 and 1156-1198)
    scores = {name: [] for name in ("thesis", "isoline", "cmame")}
    for name in scores:
        for seed in (1, 2, 3):
            task, driver = _arm_driver(name, seed)
            driver.run(40_000, Evaluator(task), progress=False)
            scores[name].append(archive_summary(driver.archive, task.qd_offset)["qd_score"])
    assert min(scores["cmame"]) > max(scores["isoline"]) > max(scores["thesis"])
