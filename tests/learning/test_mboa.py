"""M-BOA as spec 4: decisions checked against an independent loop built on scikit-learn's GP."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern

from learning.gp import MapMean
from learning.mboa import (
    ARM,
    HEXAPOD,
    MBOA,
    UCB,
    AlphaRule,
    AnyOf,
    DistanceToTarget,
    ExpectedImprovement,
    SearchState,
    Threshold,
    TrialCap,
    learned_prior,
)


def synthetic_map(dims: int = 4, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A duty-factor-like map: jittered cell centres on a 5^dims grid, a smooth performance, 80% filled."""
    rng = np.random.default_rng(seed)
    centres = np.array(list(itertools.product(np.linspace(0, 1, 5), repeat=dims)))
    descriptors = np.clip(centres + rng.uniform(-0.1, 0.1, centres.shape), 0, 1).round(2)
    keep = rng.uniform(size=len(centres)) < 0.8
    d = descriptors[keep]
    performance = 1.5 - 2.0 * np.sum((d - 0.6) ** 2, axis=1) + 0.05 * rng.normal(size=len(d))
    return d, performance


def damaged(d: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Damage: behaviours that rely on the first dimension lose most of their performance."""
    return p - 1.6 * d[:, 0] ** 2


def test_first_trial_is_the_best_elite_of_the_map() -> None:
    d, p = synthetic_map()
    assert MBOA.from_config(HEXAPOD, d, p).ask() == int(np.argmax(p))


def test_decisions_match_an_independent_reference_loop() -> None:
    d, p = synthetic_map()
    truth = damaged(d, p)
    mboa = MBOA.from_config(HEXAPOD.with_(alpha=None, max_trials=8), d, p)
    reason = mboa.run(lambda cell: truth[cell])
    assert reason.startswith("cap")
    kernel = ConstantKernel(1.0, "fixed") * Matern(0.4, "fixed", nu=2.5)
    tried: list[int] = []
    for _ in range(8):
        if tried:
            ref = GaussianProcessRegressor(kernel, alpha=0.001, optimizer=None)
            ref.fit(d[tried], truth[tried] - p[tried])
            mean, std = ref.predict(d, return_std=True)
            ucb = p + mean + 0.05 * std
        else:
            ucb = p + 0.05
        tried.append(int(np.argmax(ucb)))
    assert [s.cell for s in mboa.history] == tried
    np.testing.assert_allclose([s.measured for s in mboa.history], truth[tried])


def test_stops_by_alpha_when_the_robot_is_intact() -> None:
    d, p = synthetic_map()
    mboa = MBOA.from_config(HEXAPOD, d, p)
    reason = mboa.run(lambda cell: p[cell])
    assert reason.startswith("alpha") and len(mboa.history) == 1
    assert mboa.best is not None and mboa.best.cell == int(np.argmax(p))


def test_alpha_rule_compares_best_measured_with_max_predicted() -> None:
    d, p = synthetic_map()
    truth = damaged(d, p)
    mboa = MBOA.from_config(HEXAPOD, d, p)
    reason = mboa.run(lambda cell: truth[cell])
    assert reason.startswith("alpha")
    score, _ = mboa.predicted_scores()
    assert mboa.best_score >= 0.9 * score.max()
    # not before: every earlier state failed the rule
    for t in range(1, len(mboa.history)):
        replay = MBOA.from_config(HEXAPOD, d, p)
        for step in mboa.history[:t]:
            replay.tell(step.cell, step.measured)
        assert replay.stop_reason() is None
    assert AlphaRule(0.9)(SearchState(0, 1.0, 1.0)) is None
    assert AlphaRule(0.9)(SearchState(3, 0.9, 1.0)) is not None
    assert AlphaRule(0.9)(SearchState(3, 0.89, 1.0)) is None


def test_trial_cap() -> None:
    d, p = synthetic_map()
    mboa = MBOA.from_config(HEXAPOD, d, p)
    reason = mboa.run(lambda cell: p[cell] - 10.0)
    assert reason == "cap: 20 trials" and len(mboa.history) == 20


def test_arm_stops_within_five_centimetres() -> None:
    rng = np.random.default_rng(2)
    ee = rng.uniform(-0.6, 0.6, (500, 2))
    target = np.array([0.3, 0.2])
    offset = np.array([0.04, -0.03])  # the damaged arm lands a few cm away from the intact positions
    prior = -np.linalg.norm(ee - target, axis=1)
    measured = -np.linalg.norm(ee + offset - target, axis=1)
    mboa = MBOA.from_config(ARM, ee, prior)
    reason = mboa.run(lambda cell: measured[cell])
    assert reason.startswith("threshold") and mboa.best_score >= -0.05
    assert ARM.kappa == 0.3 and ARM.length_scale == 0.1 and ARM.noise == 0.03 and ARM.max_trials == 20


def test_state_based_arm_model_predicts_positions() -> None:
    rng = np.random.default_rng(2)
    ee = rng.uniform(-0.6, 0.6, (500, 2))
    target = (0.3, 0.2)
    agg = DistanceToTarget(target)
    mboa = MBOA(ee, MapMean(ee, ee), length_scale=0.1, noise=0.03, acquisition=UCB(0.3), aggregator=agg,
                stopping=AnyOf((Threshold(-0.05), TrialCap(20))))
    first = mboa.ask()
    assert first == int(np.argmin(np.linalg.norm(ee - np.array(target), axis=1)))
    shift = np.array([0.1, 0.0])
    reason = mboa.run(lambda cell: ee[cell] + shift)
    assert reason.startswith("threshold")
    mean = mboa.posterior.mean()
    tried = mboa.history[0].cell
    np.testing.assert_allclose(mean[tried], ee[tried] + shift, atol=0.03)


def test_blacklisted_cells_count_as_trials_and_are_not_retried() -> None:
    d, p = synthetic_map()
    best = int(np.argmax(p))
    mboa = MBOA.from_config(HEXAPOD, d, p)
    reason = mboa.run(lambda cell: None if cell == best else p[cell] - 0.05)
    cells = [s.cell for s in mboa.history]
    assert cells[0] == best and best not in cells[1:] and mboa.history[0].measured is None
    assert reason is not None and mboa.gp.n_blacklisted == 1
    assert mboa.best is not None and mboa.best.cell != best


def test_zero_prior_breaks_ties_from_the_seed() -> None:
    d, p = synthetic_map()
    firsts = {MBOA.from_config(HEXAPOD, d, None, seed=s).ask() for s in range(6)}
    assert len(firsts) > 1
    assert MBOA.from_config(HEXAPOD, d, None, seed=4).ask() == MBOA.from_config(HEXAPOD, d, None, seed=4).ask()


def test_acquisition_and_stopping_are_swappable() -> None:
    d, p = synthetic_map()
    truth = damaged(d, p)
    greedy = MBOA(d, MapMean(d, p), length_scale=HEXAPOD.length_scale, noise=HEXAPOD.noise, acquisition=lambda score, std, best: score, stopping=TrialCap(3))
    assert greedy.run(lambda c: truth[c]) == "cap: 3 trials"
    ei = MBOA(d, MapMean(d, p), length_scale=HEXAPOD.length_scale, noise=HEXAPOD.noise, acquisition=ExpectedImprovement(), stopping=TrialCap(4))
    ei.run(lambda c: truth[c])
    assert len({s.cell for s in ei.history}) == 4


@pytest.mark.parametrize("config", [HEXAPOD, ARM])
def test_thesis_defaults(config) -> None:
    assert config.kernel == "matern52" and config.max_trials == 20
    if config is HEXAPOD:
        assert (config.length_scale, config.noise, config.kappa, config.alpha) == (0.4, 0.001, 0.05, 0.9)


def _arm_world() -> tuple[np.ndarray, np.ndarray]:
    """The shipped arm map's intact end-effector positions, and where the arm with joint 4 offset by 45
    degrees really puts them."""
    import sim
    from learning.mapfile import load

    arm_map = load(Path(__file__).resolve().parents[2] / "sim" / "maps" / "arm.npz")
    return arm_map.descriptors, sim.ArmKinematics("offset4").evaluate(arm_map.params).endpoints


def test_state_model_transfers_from_target_to_target() -> None:
    intact, damaged = _arm_world()
    stop = AnyOf((Threshold(-0.03), TrialCap(20)))
    first, second = (0.3, 0.3), (0.25, 0.35)
    mboa = MBOA(intact, MapMean(intact, intact), length_scale=0.1, noise=0.03, acquisition=UCB(0.05),
                aggregator=DistanceToTarget(first), stopping=stop)
    mboa.run(lambda c: damaged[c])
    seen = mboa.gp.n_observations
    mboa.retarget(DistanceToTarget(second))
    mboa.run(lambda c: damaged[c])
    assert mboa.gp.n_observations == seen + len(mboa.history)
    fresh = MBOA(intact, MapMean(intact, intact), length_scale=0.1, noise=0.03, acquisition=UCB(0.05),
                 aggregator=DistanceToTarget(second), stopping=stop)
    fresh.run(lambda c: damaged[c])
    assert mboa.best_score >= -0.03 and len(mboa.history) < len(fresh.history)


def test_learned_affine_prior_corrects_an_unknown_camera_frame() -> None:
    intact, damaged = _arm_world()
    angle = np.radians(25)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])

    def camera(p: np.ndarray) -> np.ndarray:  # what a camera at an unknown pose sees
        return 1.3 * p @ rot.T + np.array([0.1, -0.05])

    counts = {}
    for name, refit in [("plain", None), ("learned", learned_prior())]:
        total = 0
        for target in [(-0.2, 0.4), (0.0, 0.5), (-0.4, 0.2)]:
            mboa = MBOA(intact, MapMean(intact, intact), length_scale=0.1, noise=0.03, acquisition=UCB(0.05), refit=refit,
                        aggregator=DistanceToTarget(tuple(camera(np.array(target)))),
                        stopping=AnyOf((Threshold(-0.05), TrialCap(20))))
            mboa.run(lambda c: camera(damaged[c]))
            assert mboa.best_score >= -0.05
            total += len(mboa.history)
        counts[name] = total
    assert counts["learned"] < counts["plain"]
