"""The GP against scikit-learn's GaussianProcessRegressor with the same fixed kernel, fitted on the residuals."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern

from learning.gp import (
    AffineMean,
    ConstantMean,
    GaussianProcess,
    MapMean,
    Matern52,
    SquaredExponential,
    ZeroMean,
    learn_hyperparameters,
)

RTOL = 1e-8


def _reference(kind: str, length_scale: float, variance: float, noise: float) -> GaussianProcessRegressor:
    base = Matern(length_scale=length_scale, length_scale_bounds="fixed", nu=2.5) if kind == "matern52" else \
        RBF(length_scale=length_scale, length_scale_bounds="fixed")
    kernel = ConstantKernel(variance, constant_value_bounds="fixed") * base
    return GaussianProcessRegressor(kernel=kernel, alpha=noise, optimizer=None, normalize_y=False)


def _ours(kind: str, length_scale: float, variance: float) -> Matern52 | SquaredExponential:
    cls = Matern52 if kind == "matern52" else SquaredExponential
    return cls(length_scale=length_scale, variance=variance)


@pytest.fixture
def data() -> tuple[np.ndarray, np.ndarray, np.ndarray, MapMean]:
    rng = np.random.default_rng(3)
    cells = rng.uniform(0, 1, (300, 6))
    prior_values = np.sin(cells @ rng.normal(size=6))
    prior = MapMean(cells, prior_values)
    picks = rng.choice(len(cells), 25, replace=False)
    x = cells[picks]
    y = prior_values[picks] + 0.3 * np.cos(3 * x[:, 0]) - 0.2 + 0.01 * rng.normal(size=len(x))
    return cells, x, y, prior


@pytest.mark.parametrize("kind", ["matern52", "se"])
def test_kernel_matrix_matches_sklearn(kind: str) -> None:
    rng = np.random.default_rng(0)
    a, b = rng.uniform(0, 1, (40, 6)), rng.uniform(0, 1, (30, 6))
    ref = _reference(kind, 0.4, 1.7, 0.0).kernel
    np.testing.assert_allclose(_ours(kind, 0.4, 1.7)(a, b), ref(a, b), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("kind", ["matern52", "se"])
@pytest.mark.parametrize("noise", [1e-3, 0.03])
def test_posterior_matches_sklearn_on_residuals(data, kind: str, noise: float) -> None:
    cells, x, y, prior = data
    ref = _reference(kind, 0.4, 1.0, noise).fit(x, y - prior(x)[:, 0])
    ref_mean, ref_std = ref.predict(cells, return_std=True)
    gp = GaussianProcess(_ours(kind, 0.4, 1.0), noise=noise, mean=prior).fit(x, y)
    mean, var = gp.predict(cells)
    np.testing.assert_allclose(mean, ref_mean + prior(cells)[:, 0], rtol=RTOL, atol=1e-10)
    np.testing.assert_allclose(np.sqrt(var), ref_std, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(var, ref_std**2, rtol=RTOL, atol=1e-10)
    assert gp.log_marginal_likelihood() == pytest.approx(ref.log_marginal_likelihood_value_, rel=RTOL)


def test_incremental_updates_equal_batch_refit(data) -> None:
    cells, x, y, prior = data
    incremental = GaussianProcess(Matern52(0.4), noise=1e-3, mean=prior)
    post = incremental.posterior(cells)
    for i in range(len(x)):
        incremental.add(x[i], y[i])
        if i in (0, 7, len(x) - 1):
            batch = GaussianProcess(Matern52(0.4), noise=1e-3, mean=prior).fit(x[: i + 1], y[: i + 1])
            mean, var = batch.predict(cells)
            np.testing.assert_allclose(post.mean(), mean, rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose(post.variance(), var, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(incremental.alpha(), batch.alpha(), rtol=1e-9, atol=1e-10)
            assert incremental.log_marginal_likelihood() == pytest.approx(batch.log_marginal_likelihood(), rel=1e-10)


def test_no_data_gives_the_prior_and_the_signal_variance(data) -> None:
    cells, _, _, prior = data
    mean, var = GaussianProcess(Matern52(0.4, variance=2.0), mean=prior).predict(cells)
    np.testing.assert_array_equal(mean, prior(cells)[:, 0])
    np.testing.assert_array_equal(var, 2.0)


def test_multi_output_shares_one_kernel_matrix(data) -> None:
    cells, x, _, _ = data
    rng = np.random.default_rng(1)
    state_prior = MapMean(cells, cells[:, :2] * 0.6)
    y = state_prior(x) + 0.05 * rng.normal(size=(len(x), 2))
    ref = _reference("matern52", 0.3, 1.0, 0.03).fit(x, y - state_prior(x))
    ref_mean, ref_std = ref.predict(cells, return_std=True)
    gp = GaussianProcess(Matern52(0.3), noise=0.03, mean=state_prior).fit(x, y)
    mean, var = gp.predict(cells)
    assert mean.shape == (len(cells), 2) and var.shape == (len(cells),)
    np.testing.assert_allclose(mean, ref_mean + state_prior(cells), rtol=RTOL, atol=1e-10)
    std = ref_std if ref_std.ndim == 1 else ref_std[:, 0]
    np.testing.assert_allclose(var, std**2, rtol=RTOL, atol=1e-10)
    assert gp.log_marginal_likelihood() == pytest.approx(ref.log_marginal_likelihood_value_, rel=RTOL)


def test_blacklist_mean_uses_valid_points_variance_uses_all(data) -> None:
    cells, x, y, prior = data
    y_missing = y.copy()
    missing = np.array([2, 5, 11, 12, 20])
    y_missing[missing] = np.nan
    keep = np.setdiff1d(np.arange(len(x)), missing)
    mean_ref = _reference("matern52", 0.4, 1.0, 1e-3).fit(x[keep], (y - prior(x)[:, 0])[keep])
    var_ref = _reference("matern52", 0.4, 1.0, 1e-3).fit(x, np.zeros(len(x)))
    incremental = GaussianProcess(Matern52(0.4), noise=1e-3, mean=prior)
    post = incremental.posterior(cells)
    for xi, yi in zip(x, y_missing, strict=True):
        incremental.add(xi, None if np.isnan(yi) else yi)
    assert incremental.n_blacklisted == len(missing) and incremental.n_observations == len(keep)
    batch = GaussianProcess(Matern52(0.4), noise=1e-3, mean=prior).fit(x, y_missing)
    for mean, var in [(post.mean(), post.variance()), batch.predict(cells)]:
        np.testing.assert_allclose(mean, mean_ref.predict(cells) + prior(cells)[:, 0], rtol=RTOL, atol=1e-10)
        np.testing.assert_allclose(var, var_ref.predict(cells, return_std=True)[1] ** 2, rtol=RTOL, atol=1e-10)
    assert np.all(var >= 0)


def test_blacklist_before_any_valid_point(data) -> None:
    cells, x, _, prior = data
    gp = GaussianProcess(Matern52(0.4), mean=prior)
    gp.add(x[0], np.nan)
    mean, var = gp.predict(cells)
    np.testing.assert_array_equal(mean, prior(cells)[:, 0])
    assert var[np.argmin(np.linalg.norm(cells - x[0], axis=1))] < 0.01


def test_map_mean_reads_the_elite_values() -> None:
    cells = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    mean = MapMean(cells, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(mean(cells)[:, 0], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(mean([[0.9, 0.1]])[:, 0], [2.0])
    np.testing.assert_array_equal(ConstantMean([1.0, 2.0])(cells), [[1, 2]] * 3)
    np.testing.assert_array_equal(ZeroMean(2)(cells), np.zeros((3, 2)))


def test_changing_hyperparameters_refits_and_invalidates_caches(data) -> None:
    cells, x, y, prior = data
    gp = GaussianProcess(Matern52(0.4), noise=1e-3, mean=prior).fit(x, y)
    post = gp.posterior(cells)
    post.mean()
    gp.set_hyperparameters(kernel=Matern52(0.2), mean=AffineMean(prior, 2.0, -0.1))
    ref = GaussianProcess(Matern52(0.2), noise=1e-3, mean=AffineMean(prior, 2.0, -0.1)).fit(x, y)
    np.testing.assert_allclose(post.mean(), ref.predict(cells)[0], rtol=1e-10)


def test_learned_affine_prior_recovers_a_scaled_shifted_prior() -> None:
    rng = np.random.default_rng(5)
    cells = rng.uniform(0, 1, (400, 2))
    base = MapMean(cells, np.column_stack([np.sin(4 * cells[:, 0]), np.cos(3 * cells[:, 1])]))
    picks = rng.choice(len(cells), 30, replace=False)
    a_true, b_true = np.array([[0.0, -1.5], [1.5, 0.0]]), np.array([0.3, -0.2])
    y = base(cells[picks]) @ a_true.T + b_true + 0.01 * rng.normal(size=(30, 2))
    gp = GaussianProcess(Matern52(0.5), noise=1e-3, mean=AffineMean(base)).fit(cells[picks], y)
    before = gp.log_marginal_likelihood()
    after = learn_hyperparameters(gp, restarts=1, seed=0)
    assert after > before
    assert isinstance(gp.mean, AffineMean)
    np.testing.assert_allclose(gp.mean.a, a_true, atol=0.1)
    np.testing.assert_allclose(gp.mean.b, b_true, atol=0.1)


def test_learned_length_scale_matches_sklearn_optimiser(data) -> None:
    _, x, y, _ = data
    ref = GaussianProcessRegressor(
        ConstantKernel(1.0, constant_value_bounds="fixed") * Matern(0.4, (1e-2, 10.0), nu=2.5),
        alpha=1e-3, normalize_y=False, n_restarts_optimizer=3, random_state=0).fit(x, y)
    gp = GaussianProcess(Matern52(0.4), noise=1e-3).fit(x, y)
    lml = learn_hyperparameters(gp, learn_affine_prior=False, restarts=3, seed=0)
    assert lml == pytest.approx(ref.log_marginal_likelihood_value_, rel=1e-5)
    assert gp.kernel.length_scale == pytest.approx(ref.kernel_.k2.length_scale, rel=1e-3)


def test_rejects_wrong_output_count() -> None:
    gp = GaussianProcess(Matern52(0.4), mean=ZeroMean(2))
    with pytest.raises(ValueError, match="2 output"):
        gp.add([0.0, 0.0], 1.0)
