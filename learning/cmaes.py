"""A compact CMA-ES (Hansen's covariance matrix adaptation evolution strategy), the search inside the
CMA-ME emitters of :class:`learning.variation.CMAImprovement`.

It is written for that use rather than taken from a general library: the caller ranks the offspring
itself (by what they did to the archive, not by a fitness), the number of parents changes from one
generation to the next (only the offspring the archive took), and the whole state must be plain JSON so
that a map's checkpoint resumes the run bit for bit. The update is the standard (mu/mu_w, lambda) one
with rank-one and rank-mu covariance updates and cumulative step-size adaptation (Hansen, "The CMA
Evolution Strategy: A Tutorial", 2016), its learning rates computed from each generation's parents.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

MAX_CONDITION = 1e14
"""Condition number of the covariance beyond which the search is worn out and should restart."""


@dataclass
class CMAES:
    """One CMA-ES search in ``dim`` dimensions from ``mean`` with step size ``sigma``."""

    mean: np.ndarray
    sigma: float
    cov: np.ndarray
    path_sigma: np.ndarray
    path_c: np.ndarray
    generation: int = 0

    @classmethod
    def start(cls, mean: np.ndarray, sigma: float) -> CMAES:
        """A fresh search: identity covariance, empty evolution paths."""
        mean = np.array(mean, dtype=float)
        dim = mean.size
        return cls(mean, float(sigma), np.eye(dim), np.zeros(dim), np.zeros(dim))

    @property
    def dim(self) -> int:
        return self.mean.size

    def _eigen(self) -> tuple[np.ndarray, np.ndarray]:
        """The covariance's eigenvectors (columns) and the square roots of its eigenvalues."""
        values, vectors = np.linalg.eigh(self.cov)
        return vectors, np.sqrt(np.maximum(values, 0.0))

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` points from N(mean, sigma^2 cov), shape (n, dim)."""
        vectors, scales = self._eigen()
        z = rng.standard_normal((n, self.dim))
        return self.mean + self.sigma * (z * scales) @ vectors.T

    def update(self, parents: np.ndarray) -> None:
        """One generation from ``parents``, the chosen offspring best first (at least one)."""
        parents = np.asarray(parents, dtype=float).reshape(-1, self.dim)
        mu, n = len(parents), self.dim
        if mu == 0:
            raise ValueError("a CMA-ES update needs at least one parent")
        weights = math.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
        weights /= weights.sum()
        mueff = 1.0 / float(np.sum(weights ** 2))
        c_sigma = (mueff + 2.0) / (n + mueff + 5.0)
        d_sigma = 1.0 + 2.0 * max(0.0, math.sqrt((mueff - 1.0) / (n + 1.0)) - 1.0) + c_sigma
        c_c = (4.0 + mueff / n) / (n + 4.0 + 2.0 * mueff / n)
        c_1 = 2.0 / ((n + 1.3) ** 2 + mueff)
        c_mu = min(1.0 - c_1, 2.0 * (mueff - 2.0 + 1.0 / mueff) / ((n + 2.0) ** 2 + mueff))
        chi_n = math.sqrt(n) * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n))

        steps = (parents - self.mean) / self.sigma
        step = weights @ steps
        vectors, scales = self._eigen()
        whitened = vectors @ ((vectors.T @ step) / np.maximum(scales, 1e-300))  # cov^(-1/2) step
        self.generation += 1
        self.mean = self.mean + self.sigma * step
        self.path_sigma = (1.0 - c_sigma) * self.path_sigma + math.sqrt(c_sigma * (2.0 - c_sigma) * mueff) * whitened
        norm = float(np.linalg.norm(self.path_sigma))
        stalled = norm / math.sqrt(1.0 - (1.0 - c_sigma) ** (2 * self.generation)) >= (1.4 + 2.0 / (n + 1.0)) * chi_n
        h_sigma = 0.0 if stalled else 1.0
        self.path_c = (1.0 - c_c) * self.path_c + h_sigma * math.sqrt(c_c * (2.0 - c_c) * mueff) * step
        rank_mu = (steps * weights[:, None]).T @ steps
        decay = 1.0 - c_1 - c_mu + (1.0 - h_sigma) * c_1 * c_c * (2.0 - c_c)
        cov = decay * self.cov + c_1 * np.outer(self.path_c, self.path_c) + c_mu * rank_mu
        self.cov = (cov + cov.T) / 2.0  # keep it exactly symmetric against rounding
        self.sigma *= math.exp(min(1.0, (c_sigma / d_sigma) * (norm / chi_n - 1.0)))

    def worn_out(self, tolerance: float = 1e-12) -> bool:
        """True when the search can no longer move (its steps below ``tolerance``) or its covariance is
        degenerate: time to restart it."""
        values = np.linalg.eigvalsh(self.cov)
        if not np.all(np.isfinite(values)) or values[0] <= 0.0 or not math.isfinite(self.sigma):
            return True
        return self.sigma * math.sqrt(values[-1]) < tolerance or values[-1] / values[0] > MAX_CONDITION

    # --- state, for checkpoints -------------------------------------------------------------------

    def state(self) -> dict[str, Any]:
        """The search as plain JSON (floats survive a JSON round trip exactly)."""
        return {"mean": self.mean.tolist(), "sigma": self.sigma, "cov": self.cov.tolist(),
                "path_sigma": self.path_sigma.tolist(), "path_c": self.path_c.tolist(),
                "generation": self.generation}

    @classmethod
    def from_state(cls, state: dict[str, Any], dim: int) -> CMAES:
        """The search :meth:`state` described; ValueError when it is not one of ``dim`` dimensions."""
        try:
            mean = np.asarray(state["mean"], dtype=float)
            cov = np.asarray(state["cov"], dtype=float)
            search = cls(mean, float(state["sigma"]), cov, np.asarray(state["path_sigma"], dtype=float),
                         np.asarray(state["path_c"], dtype=float), int(state["generation"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"not a CMA-ES state ({type(exc).__name__}: {exc})") from None
        shapes = (search.mean.shape, search.path_sigma.shape, search.path_c.shape, search.cov.shape)
        if shapes != ((dim,), (dim,), (dim,), (dim, dim)) or search.generation < 0 or not (search.sigma > 0):
            raise ValueError(f"not a CMA-ES state of {dim} dimensions")
        return search
