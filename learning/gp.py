"""Gaussian processes for trial-and-error learning on a behaviour-performance map.

The GP models the *difference* between what a trial measures and what a prior mean predicts (for IT&E the
prior is the map itself), so its parts are:

- a **kernel** (``Matern52``, ``SquaredExponential``) on the descriptors, signal variance ``variance``;
- a **mean function** (``ZeroMean``, ``ConstantMean``, ``MapMean`` that reads the map, ``AffineMean`` for a
  learned correction of a misleading prior);
- observations added one at a time: each one extends the Cholesky factor of ``K + noise I`` by one row
  (``O(t^2)``), so the posterior never needs a refit while the kernel stays fixed;
- **several outputs** (a state vector such as an end-effector position) sharing one kernel matrix: the mean is a
  vector per point, the variance one number;
- a **blacklist** of points whose trial gave no measurement: the mean uses the valid data only, the variance uses
  valid and blacklisted points, so the region counts as explored without inventing a value there.

Prediction over a fixed candidate set (all the cells of a map) goes through ``CandidatePosterior``: it keeps
``V = L^-1 k(X, x_cells)`` and extends it by one row per new observation, which is what makes one M-BOA
iteration over 15,625 cells take about a millisecond.
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from scipy.linalg import cho_solve, solve_triangular
from scipy.optimize import minimize
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist
from threadpoolctl import ThreadpoolController

_LOG_2PI = float(np.log(2.0 * np.pi))
_BLAS = ThreadpoolController()
_F = TypeVar("_F", bound=Callable[..., Any])


def _serial_blas(func: _F) -> _F:
    """Run ``func`` with one BLAS thread: the GP's matrices are small (t <= a few dozen rows), and a
    multithreaded BLAS on shared cores made a 15 x 15 triangular solve 30 times slower (2.9 ms vs 0.1 ms)."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with _BLAS.limit(limits=1, user_api="blas"):
            return func(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


# --- kernels --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Kernel(ABC):
    """A stationary kernel ``variance * f(|x - x'| / length_scale)`` (isotropic, or one length scale per
    dimension when ``length_scale`` is a sequence)."""

    length_scale: float | tuple[float, ...] = 1.0
    variance: float = 1.0

    def __post_init__(self) -> None:
        scale = np.asarray(self.length_scale, dtype=float)
        if np.any(scale <= 0) or self.variance <= 0:
            raise ValueError(f"length_scale and variance must be positive, got {self.length_scale}, {self.variance}")

    def distance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Euclidean distance between the rows of ``a`` and ``b``, after scaling by the length scale."""
        scale = np.asarray(self.length_scale, dtype=float)
        return cdist(np.atleast_2d(a) / scale, np.atleast_2d(b) / scale)

    def __call__(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Kernel matrix between the rows of ``a`` (n x d) and ``b`` (m x d)."""
        return self.variance * self.profile(self.distance(a, b))

    def diag(self, a: np.ndarray) -> np.ndarray:
        """``k(x, x)`` for every row (stationary: the signal variance)."""
        return np.full(np.atleast_2d(a).shape[0], float(self.variance))

    @abstractmethod
    def profile(self, r: np.ndarray) -> np.ndarray:
        """The kernel as a function of the scaled distance, 1 at 0."""

    def with_length_scale(self, length_scale: float | tuple[float, ...]) -> Kernel:
        return type(self)(length_scale=length_scale, variance=self.variance)


@dataclass(frozen=True)
class Matern52(Kernel):
    """Matern nu = 5/2: twice differentiable, the kernel of IT&E (rho = 0.4 on the duty-factor map)."""

    def profile(self, r: np.ndarray) -> np.ndarray:
        s = np.sqrt(5.0) * r
        return (1.0 + s + s * s / 3.0) * np.exp(-s)


@dataclass(frozen=True)
class SquaredExponential(Kernel):
    """Squared exponential ``exp(-r^2 / 2)``: infinitely smooth, the usual alternative."""

    def profile(self, r: np.ndarray) -> np.ndarray:
        return np.exp(-0.5 * r * r)


KERNELS: dict[str, type[Kernel]] = {"matern52": Matern52, "se": SquaredExponential}


# --- mean functions -------------------------------------------------------------------------------


class MeanFunction(ABC):
    """Prior mean ``m(x)``: what the GP predicts before any trial. Returns ``(n, n_outputs)``."""

    n_outputs: int = 1

    @abstractmethod
    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Prior mean at the rows of ``x``, shape ``(n, n_outputs)``."""


class ZeroMean(MeanFunction):
    """No prior knowledge: plain Bayesian optimisation (the baseline IT&E is compared with)."""

    def __init__(self, n_outputs: int = 1):
        self.n_outputs = n_outputs

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return np.zeros((np.atleast_2d(x).shape[0], self.n_outputs))


class ConstantMean(MeanFunction):
    """The same prior value (one per output) everywhere."""

    def __init__(self, value: float | Sequence[float]):
        self.value = np.atleast_1d(np.asarray(value, dtype=float))
        self.n_outputs = self.value.size

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return np.tile(self.value, (np.atleast_2d(x).shape[0], 1))


class MapMean(MeanFunction):
    """The map as a prior: at ``x``, the value stored for the elite whose descriptor is nearest.

    At the descriptors of the map (the only points M-BOA ever asks about) this is the elite's own value; the
    nearest-neighbour rule only decides what happens between elites.
    """

    def __init__(self, descriptors: np.ndarray, values: np.ndarray):
        self.descriptors = np.atleast_2d(np.asarray(descriptors, dtype=float))
        values = np.asarray(values, dtype=float)
        self.values = values.reshape(len(self.descriptors), -1)
        self.n_outputs = self.values.shape[1]
        self._tree = cKDTree(self.descriptors)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        _, index = self._tree.query(np.atleast_2d(x), k=1)
        return self.values[index]


class AffineMean(MeanFunction):
    """``m'(x) = A m(x) + b``: a learned correction of a prior that is rotated, scaled or shifted (spec 7.3)."""

    def __init__(self, base: MeanFunction, a: np.ndarray | float | None = None, b: np.ndarray | float | None = None):
        self.base = base
        self.n_outputs = base.n_outputs
        m = self.n_outputs
        self.a = np.eye(m) if a is None else np.asarray(a, dtype=float).reshape(m, m)
        self.b = np.zeros(m) if b is None else np.asarray(b, dtype=float).reshape(m)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.base(x) @ self.a.T + self.b

    @property
    def parameters(self) -> np.ndarray:
        """``A`` (row-major) then ``b``, as one flat vector."""
        return np.concatenate([self.a.ravel(), self.b])

    def with_parameters(self, theta: np.ndarray) -> AffineMean:
        m = self.n_outputs
        return AffineMean(self.base, theta[: m * m], theta[m * m:])


# --- incremental Cholesky -------------------------------------------------------------------------


class _Factor:
    """Lower Cholesky factor of ``k(X, X) + noise I`` over a growing point set, extended one row at a time."""

    def __init__(self, capacity: int = 32):
        self.size = 0
        self._l = np.zeros((capacity, capacity))
        self.members: list[int] = []  # indices into the GP's point list

    @property
    def lower(self) -> np.ndarray:
        return self._l[: self.size, : self.size]

    def extend(self, cross: np.ndarray, self_cov: float, member: int) -> np.ndarray:
        """Add one point with ``cross = k(X, x)`` against the current points; returns the new row of L."""
        t = self.size
        if t == self._l.shape[0]:
            grown = np.zeros((2 * t, 2 * t))
            grown[:t, :t] = self._l[:t, :t]
            self._l = grown
        row = solve_triangular(self.lower, cross, lower=True, check_finite=False) if t else np.zeros(0)
        pivot = self_cov - float(row @ row)
        if pivot <= 0:
            raise np.linalg.LinAlgError("kernel matrix is not positive definite (repeated point without noise?)")
        self._l[t, :t] = row
        self._l[t, t] = np.sqrt(pivot)
        self.size = t + 1
        self.members.append(member)
        return self._l[t, : t + 1]

    def copy(self) -> _Factor:
        other = _Factor(self._l.shape[0])
        other._l[:] = self._l
        other.size = self.size
        other.members = list(self.members)
        return other


# --- the GP ---------------------------------------------------------------------------------------


class GaussianProcess:
    """GP regression on the residuals from a prior mean, with fixed kernel and noise between refits.

    ``add(x, y)`` appends one observation (``y`` a number, or a vector for several outputs); ``add(x, None)``
    (or a non-finite ``y``) blacklists ``x``. ``predict`` gives the posterior mean and variance anywhere;
    ``posterior(X)`` gives a cached, incrementally updated posterior over a fixed candidate set.
    """

    def __init__(self, kernel: Kernel, noise: float = 1e-3, mean: MeanFunction | None = None):
        if noise < 0:
            raise ValueError(f"noise must be >= 0, got {noise}")
        self.kernel = kernel
        self.noise = float(noise)
        self.mean = mean or ZeroMean()
        self.n_outputs = self.mean.n_outputs
        self._x: list[np.ndarray] = []
        self._valid: list[bool] = []
        self._y: list[np.ndarray] = []  # valid observations, in order
        self._residual: list[np.ndarray] = []
        self._factor_d = _Factor()  # valid points: the mean
        self._factor_db: _Factor | None = None  # valid + blacklisted points: the variance (None: no blacklist)
        self._beta = np.zeros((0, self.n_outputs))  # L_D^-1 (Y - M)
        self.version = 0  # bumped whenever kernel or noise change, or the data are refactored (caches rebuild)
        self.mean_version = 0  # bumped when only the prior mean changes (caches keep the kernel's work)

    # --- data ---------------------------------------------------------------------------------

    @property
    def n_observations(self) -> int:
        """Valid observations (blacklisted points not counted)."""
        return self._factor_d.size

    @property
    def n_blacklisted(self) -> int:
        return len(self._x) - self._factor_d.size

    @property
    def points(self) -> np.ndarray:
        """Every point added, valid and blacklisted, in order."""
        return np.array(self._x) if self._x else np.zeros((0, 0))

    @property
    def valid(self) -> np.ndarray:
        return np.array(self._valid, dtype=bool)

    @property
    def observations(self) -> np.ndarray:
        """The valid observations, ``(t, n_outputs)``."""
        return np.array(self._y).reshape(len(self._y), self.n_outputs)

    @_serial_blas
    def add(self, x: np.ndarray, y: float | np.ndarray | None) -> None:
        """Add one observation; ``None`` or a non-finite value puts ``x`` in the blacklist instead."""
        x = np.asarray(x, dtype=float).ravel()
        values = None if y is None else np.asarray(y, dtype=float).ravel()
        if values is not None and values.size != self.n_outputs:
            raise ValueError(f"expected {self.n_outputs} output value(s), got {values.size}")
        valid = values is not None and bool(np.all(np.isfinite(values)))
        index = len(self._x)
        cross_all = self.kernel(np.array(self._x), x[None])[:, 0] if index else np.zeros(0)
        self._x.append(x)
        self._valid.append(valid)
        self_cov = float(self.kernel.diag(x[None])[0]) + self.noise
        if not valid and self._factor_db is None:
            self._factor_db = self._factor_d.copy()
        if self._factor_db is not None:
            self._factor_db.extend(cross_all[self._factor_db.members], self_cov, index)
        if valid:
            assert values is not None
            row = self._factor_d.extend(cross_all[self._factor_d.members], self_cov, index)
            residual = values - self.mean(x[None])[0]
            self._y.append(values)
            self._residual.append(residual)
            beta_new = (residual - row[:-1] @ self._beta) / row[-1]
            self._beta = np.vstack([self._beta, beta_new[None]])

    def fit(self, x: np.ndarray, y: np.ndarray) -> GaussianProcess:
        """Replace the data with ``(x, y)`` in one batch (a NaN row of ``y`` blacklists its point)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        y = np.asarray(y, dtype=float).reshape(len(x), -1)
        self._refactor(x, [None if not np.all(np.isfinite(v)) else v for v in y])
        return self

    def set_hyperparameters(self, kernel: Kernel | None = None, noise: float | None = None,
                            mean: MeanFunction | None = None) -> None:
        """Change the kernel, noise or prior mean and refactor the data in one batch.

        A new mean alone keeps the Cholesky factors (they depend on the kernel and the noise only): the
        residuals and their weights are recomputed in ``O(t^2)``, which is what makes learning a prior's
        affine correction after every trial cheap over a large map.
        """
        kernel_same = kernel is None or kernel == self.kernel
        noise_same = noise is None or float(noise) == self.noise
        if kernel_same and noise_same:
            if mean is not None:
                self._set_mean(mean)
            return
        self.kernel = kernel or self.kernel
        self.noise = self.noise if noise is None else float(noise)
        self.mean = mean or self.mean
        self._refactor(self.points, self.data())

    @_serial_blas
    def _set_mean(self, mean: MeanFunction) -> None:
        self.mean = mean
        self.mean_version += 1
        if not self.n_observations:
            return
        residual = self.observations - mean(self.points[self.valid])
        self._residual = [r for r in residual]
        self._beta = solve_triangular(self._factor_d.lower, residual, lower=True, check_finite=False)

    def data(self) -> list[np.ndarray | None]:
        """Every observation in order, ``None`` for a blacklisted point."""
        it = iter(self._y)
        return [next(it) if v else None for v in self._valid]

    @_serial_blas
    def _refactor(self, x: np.ndarray, ys: Sequence[np.ndarray | None]) -> None:
        """Batch Cholesky of the whole data set (used after a hyperparameter change)."""
        self._x = [row for row in x]
        self._valid = [v is not None for v in ys]
        self._y = [np.asarray(v, dtype=float).ravel() for v in ys if v is not None]
        self.version += 1
        valid_idx = np.flatnonzero(self._valid)
        self._factor_d = self._batch_factor(x, valid_idx)
        self._factor_db = None if len(valid_idx) == len(x) else self._batch_factor(x, np.arange(len(x)))
        mean = self.mean(x[valid_idx]) if len(valid_idx) else np.zeros((0, self.n_outputs))
        residual = np.array(self._y).reshape(-1, self.n_outputs) - mean
        self._residual = [r for r in residual]
        self._beta = solve_triangular(self._factor_d.lower, residual, lower=True) if len(valid_idx) else np.zeros((0, self.n_outputs))

    def _batch_factor(self, x: np.ndarray, members: np.ndarray) -> _Factor:
        factor = _Factor(max(32, len(members)))
        if len(members):
            pts = x[members]
            k = self.kernel(pts, pts) + self.noise * np.eye(len(members))
            factor._l[: len(members), : len(members)] = np.linalg.cholesky(k)
        factor.size = len(members)
        factor.members = [int(i) for i in members]
        return factor

    # --- prediction ---------------------------------------------------------------------------

    def posterior(self, candidates: np.ndarray) -> CandidatePosterior:
        """A posterior over a fixed candidate set that follows this GP as observations arrive."""
        return CandidatePosterior(self, candidates)

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean (``(n,)``, or ``(n, n_outputs)`` with several outputs) and variance ``(n,)``."""
        post = CandidatePosterior(self, x)
        return post.mean(), post.variance()

    def alpha(self) -> np.ndarray:
        """``K_D^-1 (Y - M)``, ``(t, n_outputs)``: the weights of the posterior mean."""
        if not self.n_observations:
            return np.zeros((0, self.n_outputs))
        return cho_solve((self._factor_d.lower, True), np.array(self._residual), check_finite=False)

    def log_marginal_likelihood(self) -> float:
        """``log p(Y | X)`` of the valid data under the current kernel, noise and mean, summed over outputs."""
        t = self.n_observations
        if not t:
            return 0.0
        log_det = 2.0 * float(np.sum(np.log(np.diag(self._factor_d.lower))))
        fit = float(np.sum(self._beta * self._beta))
        return -0.5 * fit - 0.5 * self.n_outputs * log_det - 0.5 * self.n_outputs * t * _LOG_2PI


class _Rows:
    """A growing stack of rows of width ``n`` (the rows of ``V``), without copying on every append."""

    def __init__(self, n: int, capacity: int = 16):
        self._data = np.empty((capacity, n))
        self.size = 0

    @property
    def rows(self) -> np.ndarray:
        return self._data[: self.size]

    def append(self, row: np.ndarray) -> None:
        if self.size == len(self._data):
            grown = np.empty((2 * self.size, self._data.shape[1]))
            grown[: self.size] = self._data
            self._data = grown
        self._data[self.size] = row
        self.size += 1


class CandidatePosterior:
    """Posterior mean and variance over a fixed candidate set (e.g. every cell of a map), kept up to date.

    With ``V = L^-1 k(X, C)``, ``mu(C) = m(C) + V^T beta`` and ``sigma2(C) = k(C, C) - sum(V^2)``; a new
    observation adds one row to ``V`` (``O(t N)``) and to the running sums behind the mean and the variance, so
    the GP never recomputes the candidates' kernel block.
    """

    def __init__(self, gp: GaussianProcess, candidates: np.ndarray):
        self.gp = gp
        self.candidates = np.atleast_2d(np.asarray(candidates, dtype=float))
        self._version = -1
        self._rebuild()

    def _rebuild(self) -> None:
        gp = self.gp
        self._version = gp.version
        self._mean_version = gp.mean_version
        self._base: tuple[MeanFunction, np.ndarray] | None = None  # an affine mean's base, at the candidates
        self._prior = self._prior_of(gp.mean)
        self._kdiag = gp.kernel.diag(self.candidates)
        n = len(self.candidates)
        self._cross: dict[int, np.ndarray] = {}  # point index -> k(C, x_point)
        self._v_d = _Rows(n)
        self._v_db: _Rows | None = None
        # running sums over the rows of V: the posterior costs O(N) per new observation, not O(t N)
        self._mean_sum = np.zeros((n, gp.n_outputs))
        self._sq_d = np.zeros(n)
        self._sq_db = np.zeros(n)

    def _prior_of(self, mean: MeanFunction) -> np.ndarray:
        """The prior at the candidates; an affine correction reuses its base's values (``O(N)``)."""
        if not isinstance(mean, AffineMean):
            return mean(self.candidates)
        if self._base is None or self._base[0] is not mean.base:
            self._base = (mean.base, mean.base(self.candidates))
        return self._base[1] @ mean.a.T + mean.b

    def _cross_of(self, point: int) -> np.ndarray:
        if point not in self._cross:
            self._cross[point] = self.gp.kernel(self.candidates, self.gp._x[point][None])[:, 0]
        return self._cross[point]

    def _extend(self, v: _Rows, factor: _Factor) -> np.ndarray:
        """Forward substitution of the factor's new rows into ``v``; returns the new rows of ``V``."""
        start = v.size
        chol = factor.lower
        for i in range(start, factor.size):
            v.append((self._cross_of(factor.members[i]) - chol[i, :i] @ v.rows[:i]) / chol[i, i])
        return v.rows[start:]

    @_serial_blas
    def _sync(self) -> None:
        gp = self.gp
        if self._version != gp.version:
            self._rebuild()
        start = self._v_d.size
        new = self._extend(self._v_d, gp._factor_d)
        if self._mean_version != gp.mean_version:  # every residual changed: the kernel's rows V still hold
            self._mean_version = gp.mean_version
            self._prior = self._prior_of(gp.mean)
            self._mean_sum = self._v_d.rows.T @ gp._beta
        elif len(new):
            self._mean_sum += new.T @ gp._beta[start:]
        if len(new):
            self._sq_d += np.einsum("ij,ij->j", new, new)
        if gp._factor_db is not None:
            if self._v_db is None:
                self._v_db = _Rows(len(self.candidates))
            new = self._extend(self._v_db, gp._factor_db)
            if len(new):
                self._sq_db += np.einsum("ij,ij->j", new, new)

    def mean(self) -> np.ndarray:
        """Posterior mean per candidate: ``(N,)``, or ``(N, n_outputs)`` with several outputs."""
        self._sync()
        mu = self._prior + self._mean_sum
        return mu[:, 0] if self.gp.n_outputs == 1 else mu

    def variance(self) -> np.ndarray:
        """Posterior variance per candidate (valid and blacklisted points count), clamped at 0."""
        self._sync()
        sq = self._sq_d if self._v_db is None else self._sq_db
        return np.maximum(self._kdiag - sq, 0.0)

    def std(self) -> np.ndarray:
        return np.sqrt(self.variance())


# --- hyperparameters ------------------------------------------------------------------------------


@_serial_blas
def learn_hyperparameters(gp: GaussianProcess, learn_length_scale: bool = True, learn_affine_prior: bool = True,
                          restarts: int = 5, seed: int = 0,
                          length_scale_bounds: tuple[float, float] = (1e-2, 10.0)) -> float:
    """Maximise the log marginal likelihood over the length scale and an affine correction of the prior.

    Spec 7.3: the prior becomes ``A m(x) + b`` (starting from ``A = I, b = 0``) and ``A, b`` are learned with
    the kernel's length scale after each trial; L-BFGS-B from the current values and ``restarts`` random
    starts. The length scale learned is isotropic (an ARD kernel comes back with one scale, the best).
    With the length scale kept, the likelihood is quadratic in ``A, b`` and its maximum is solved exactly
    (``affine_fit``). Updates ``gp`` in place and returns the best log likelihood.
    """
    rng = np.random.default_rng(seed)
    base = gp.mean.base if isinstance(gp.mean, AffineMean) else gp.mean
    affine = gp.mean if isinstance(gp.mean, AffineMean) else AffineMean(base)
    if gp.n_observations == 0:
        return 0.0
    x_valid = gp.points[gp.valid]
    y = gp.observations
    base_valid = base(x_valid)
    if learn_affine_prior and not learn_length_scale:
        gp.set_hyperparameters(mean=affine_fit(gp, affine, base_valid, y))
        return gp.log_marginal_likelihood()
    n_affine = affine.parameters.size if learn_affine_prior else 0
    log_bounds = np.log(length_scale_bounds)

    def unpack(theta: np.ndarray) -> tuple[float, np.ndarray]:
        ls = float(np.exp(theta[0])) if learn_length_scale else float(np.mean(gp.kernel.length_scale))
        ab = theta[1:] if learn_length_scale else theta
        return ls, ab

    def negative_lml(theta: np.ndarray) -> float:
        ls, ab = unpack(theta)
        mean = affine.with_parameters(ab) if learn_affine_prior else affine
        m = base_valid @ mean.a.T + mean.b
        k = gp.kernel.with_length_scale(ls)(x_valid, x_valid) + gp.noise * np.eye(len(x_valid))
        try:
            chol = np.linalg.cholesky(k)
        except np.linalg.LinAlgError:
            return 1e25
        beta = solve_triangular(chol, y - m, lower=True)
        return float(0.5 * np.sum(beta * beta) + y.shape[1] * np.sum(np.log(np.diag(chol))))

    start = []
    if learn_length_scale:
        start.append([np.log(float(np.mean(gp.kernel.length_scale)))])
    if learn_affine_prior:
        start.append(affine.parameters)
    theta0 = np.concatenate(start) if start else np.zeros(0)
    if theta0.size == 0:
        return gp.log_marginal_likelihood()
    bounds = ([tuple(log_bounds)] if learn_length_scale else []) + [(None, None)] * n_affine
    best_theta, best_value = theta0, negative_lml(theta0)
    for attempt in range(restarts + 1):
        guess = theta0.copy()
        if attempt:
            if learn_length_scale:
                guess[0] = rng.uniform(*log_bounds)
            if learn_affine_prior:
                guess[-n_affine:] = affine.parameters + rng.normal(0.0, 0.5, n_affine)
        result = minimize(negative_lml, guess, method="L-BFGS-B", bounds=bounds)
        if result.fun < best_value:
            best_theta, best_value = result.x, float(result.fun)
    ls, ab = unpack(best_theta)
    gp.set_hyperparameters(
        kernel=gp.kernel.with_length_scale(ls) if learn_length_scale else None,
        mean=affine.with_parameters(ab) if learn_affine_prior else None,
    )
    return gp.log_marginal_likelihood()


AFFINE_RCOND = 1e-6
"""Singular values of the whitened design below this fraction of the largest count as undetermined."""


def affine_fit(gp: GaussianProcess, affine: AffineMean, base_valid: np.ndarray, y: np.ndarray) -> AffineMean:
    """The ``A m(x) + b`` of highest likelihood under ``gp``'s kernel and noise: generalised least squares of
    the valid data ``y`` on ``[m(x) 1]``, weighted by ``(K + noise I)^-1`` (the log determinant does not
    depend on the mean). Directions the data leave open (fewer trials than parameters per output, collinear
    ones) keep ``affine``'s current values: the smallest change, which is where a gradient method started
    there would stop."""
    chol = gp._factor_d.lower
    design = np.column_stack([base_valid, np.ones(len(base_valid))])
    start = np.vstack([affine.a.T, affine.b[None]])
    whitened = solve_triangular(chol, design, lower=True, check_finite=False)
    residual = solve_triangular(chol, y - design @ start, lower=True, check_finite=False)
    theta = start + np.linalg.lstsq(whitened, residual, rcond=AFFINE_RCOND)[0]
    m = affine.n_outputs
    return AffineMean(affine.base, theta[:m].T, theta[m])
