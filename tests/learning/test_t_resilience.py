"""T-Resilience on the analytic self-model and a damaged robot whose leg 0 drags."""

from __future__ import annotations

import numpy as np
import pytest

from learning.t_resilience import TResilience, TResilienceConfig
from tests.learning.test_tbr_fakes import FakeDamagedRobot, FakeEndpointSim


def test_budget_spread_and_best_measured_returned():
    robot = FakeDamagedRobot()
    seen = []
    res = TResilience(FakeEndpointSim(), robot, TResilienceConfig(budget=5, pop_size=10, generations=20)).run(
        on_test=seen.append)
    assert robot.runs == 5 == len(res.tests) == len(seen)
    assert [t.generation for t in res.tests] == [3, 7, 11, 15, 19]
    assert res.best_measured == max(t.measured for t in res.tests)
    assert res.best_measured == pytest.approx(robot.forward(res.best_params)[0])
    assert np.all(np.diff(res.best_so_far()) >= 0)
    assert res.evaluations == 10 * 21 and res.summary()["tests"] == 5
    # the first test, before any data, is the best simulated gait of the population
    assert res.tests[0].predicted_gap == 0.0


def test_recovers_better_than_the_self_models_best_gait():
    # reference without learning from tests: the same search with a single test, at its end, of the
    # self-model's fastest gait
    gains = []
    for seed in (0, 1, 2):
        cfg = TResilienceConfig(budget=15, pop_size=30, generations=90, seed=seed)
        res = TResilience(FakeEndpointSim(), FakeDamagedRobot(), cfg).run()
        ref = TResilience(FakeEndpointSim(), FakeDamagedRobot(),
                          TResilienceConfig(budget=1, pop_size=30, generations=90, seed=seed)).run()
        gains.append(res.best_measured - ref.best_measured)
    assert min(gains) > 0 and np.mean(gains) > 0.08


def test_other_selections_and_models_run_reproducibly():
    for sel, model in (("front", "svr"), ("random", "gp")):
        cfg = TResilienceConfig(budget=3, pop_size=8, generations=6, selection=sel, model=model, seed=1)
        a = TResilience(FakeEndpointSim(), FakeDamagedRobot(), cfg).run()
        b = TResilience(FakeEndpointSim(), FakeDamagedRobot(), cfg).run()
        assert np.array_equal(a.best_params, b.best_params) and len(a.tests) == 3
    with pytest.raises(ValueError):
        TResilienceConfig(selection="best")
