"""M-BOA, the Map-Based Bayesian Optimisation step of Intelligent Trial and Error (spec section 4).

Assembled from parts that each do one job and can be swapped:

- a ``GaussianProcess`` whose prior mean reads the map (``MapMean``), so before any trial the model *is* the map;
- an **aggregator** that turns the predicted outcome into the task's score (identity for a performance map;
  ``DistanceToTarget`` for a state-based GP that predicts the arm's end-effector position, spec 7.1);
- an **acquisition** over every filled cell (``UCB``: ``score + kappa * sigma``, kappa on the standard deviation);
- a **stopping rule** (``AlphaRule``: best measured >= alpha * max predicted; ``TrialCap``; ``Threshold``;
  ``AnyOf`` of several).

``refit`` (e.g. ``learned_prior()``) re-learns hyperparameters after each trial, such as an affine correction
of a prior seen through an unknown transform (spec 7.3).

``MBOA`` has an ask/tell interface: ``ask()`` returns the cell to try next, ``tell(cell, outcome)`` adds the
measurement (``None`` or NaN when the trial gave none: the cell is blacklisted), ``stop_reason()`` says whether
to stop. It never changes the map: only the posterior over its cells moves.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from learning.gp import (
    KERNELS,
    AffineMean,
    GaussianProcess,
    MapMean,
    MeanFunction,
    ZeroMean,
    learn_hyperparameters,
)

# --- aggregators ----------------------------------------------------------------------------------


class Aggregator(Protocol):
    """Predicted outcome ``(N, n_outputs)`` -> task score ``(N,)`` (higher is better)."""

    def __call__(self, outcome: np.ndarray) -> np.ndarray: ...


def first_output(outcome: np.ndarray) -> np.ndarray:
    """The score is the (single) modelled value: a performance map."""
    outcome = np.asarray(outcome, dtype=float)
    return outcome if outcome.ndim == 1 else outcome[:, 0]


@dataclass(frozen=True)
class DistanceToTarget:
    """Score of a predicted position: ``-|s - target|`` (state-based arm, spec 7.1)."""

    target: tuple[float, ...]

    def __call__(self, outcome: np.ndarray) -> np.ndarray:
        outcome = np.atleast_2d(np.asarray(outcome, dtype=float))
        return -np.linalg.norm(outcome - np.asarray(self.target), axis=1)


# --- acquisitions ---------------------------------------------------------------------------------


class Acquisition(Protocol):
    """Value of trying each cell, from its predicted score and standard deviation; the argmax is tried."""

    def __call__(self, score: np.ndarray, std: np.ndarray, best: float) -> np.ndarray: ...


@dataclass(frozen=True)
class UCB:
    """Upper confidence bound ``score + kappa * sigma`` (kappa multiplies the standard deviation)."""

    kappa: float

    def __call__(self, score: np.ndarray, std: np.ndarray, best: float) -> np.ndarray:
        return score + self.kappa * std


@dataclass(frozen=True)
class ExpectedImprovement:
    """Expected improvement over the best measured score (``xi`` trades exploration for exploitation)."""

    xi: float = 0.0

    def __call__(self, score: np.ndarray, std: np.ndarray, best: float) -> np.ndarray:
        from scipy.stats import norm

        if not np.isfinite(best):
            return score + std
        gain = score - best - self.xi
        z = np.divide(gain, std, out=np.zeros_like(gain), where=std > 0)
        return np.where(std > 0, gain * norm.cdf(z) + std * norm.pdf(z), np.maximum(gain, 0.0))


# --- stopping rules -------------------------------------------------------------------------------


@dataclass(frozen=True)
class SearchState:
    """What a stopping rule sees after a trial."""

    trials: int
    best: float  # best measured score (-inf before any valid measurement)
    max_predicted: float  # max over cells of the posterior mean score


class StoppingRule(Protocol):
    """Returns why to stop (a short phrase), or ``None`` to go on."""

    def __call__(self, state: SearchState) -> str | None: ...


@dataclass(frozen=True)
class AlphaRule:
    """Stop when the best measured score reaches ``alpha`` times the best the model still promises."""

    alpha: float

    def __call__(self, state: SearchState) -> str | None:
        if state.trials and state.best >= self.alpha * state.max_predicted:
            return f"alpha: best {state.best:.4g} >= {self.alpha:g} x max predicted {state.max_predicted:.4g}"
        return None


@dataclass(frozen=True)
class TrialCap:
    """Stop after ``max_trials`` trials."""

    max_trials: int

    def __call__(self, state: SearchState) -> str | None:
        return f"cap: {state.trials} trials" if state.trials >= self.max_trials else None


@dataclass(frozen=True)
class Threshold:
    """Stop as soon as a measured score reaches ``value`` (the arm: within 5 cm is ``-0.05``)."""

    value: float

    def __call__(self, state: SearchState) -> str | None:
        return f"threshold: best {state.best:.4g} >= {self.value:g}" if state.best >= self.value else None


@dataclass(frozen=True)
class AnyOf:
    """Stop at the first rule that says so."""

    rules: tuple[StoppingRule, ...]

    def __call__(self, state: SearchState) -> str | None:
        for rule in self.rules:
            reason = rule(state)
            if reason is not None:
                return reason
        return None


def learned_prior(length_scale: bool = False, restarts: int = 2, seed: int = 0) -> Callable[[GaussianProcess], float]:
    """A ``refit`` that learns ``m'(x) = A m(x) + b`` (and the length scale if asked) after each trial. With the
    length scale kept, ``A, b`` are solved exactly (``learning.gp.affine_fit``; ``restarts`` and ``seed`` serve
    the length scale's search only)."""

    def refit(gp: GaussianProcess) -> float:
        if not isinstance(gp.mean, AffineMean):
            gp.set_hyperparameters(mean=AffineMean(gp.mean))
        return learn_hyperparameters(gp, learn_length_scale=length_scale, restarts=restarts,
                                     seed=seed + gp.n_observations)

    return refit


# --- configuration --------------------------------------------------------------------------------


@dataclass(frozen=True)
class MBOAConfig:
    """The numbers of M-BOA; ``HEXAPOD`` and ``ARM`` are the thesis values (spec 4).

    ``alpha=None`` disables the alpha rule; ``threshold`` adds a stop on a measured score (``None``: none).
    """

    length_scale: float
    noise: float
    kappa: float
    alpha: float | None
    max_trials: int = 20
    threshold: float | None = None
    kernel: str = "matern52"

    def stopping_rule(self) -> StoppingRule:
        rules: list[StoppingRule] = []
        if self.threshold is not None:
            rules.append(Threshold(self.threshold))
        if self.alpha is not None:
            rules.append(AlphaRule(self.alpha))
        rules.append(TrialCap(self.max_trials))
        return AnyOf(tuple(rules))

    def with_(self, **changes: object) -> MBOAConfig:
        return replace(self, **changes)  # type: ignore[arg-type]


HEXAPOD = MBOAConfig(length_scale=0.4, noise=0.001, kappa=0.05, alpha=0.9, max_trials=20)
"""ITE code of 2015: rho 0.4 on the duty-factor descriptor, noise 0.001, kappa 0.05 on sigma, alpha 0.9."""

ARM = MBOAConfig(length_scale=0.1, noise=0.03, kappa=0.3, alpha=None, max_trials=20, threshold=-0.05)
"""Nature arm: rho 0.1 m on the end-effector descriptor, noise 0.03, kappa 0.3; stop within 5 cm or 20 trials."""



# --- the optimiser --------------------------------------------------------------------------------


@dataclass
class Step:
    """One trial as M-BOA saw it: the cell, what the model predicted there, what was measured."""

    cell: int
    predicted: float
    std: float
    acquisition: float
    measured: float | None  # score (None: no measurement, the cell was blacklisted)
    outcome: np.ndarray | None = field(default=None, repr=False)


class MBOA:
    """Bayesian optimisation over the filled cells of a map, with the map as the prior mean."""

    def __init__(
        self,
        descriptors: np.ndarray,
        prior: MeanFunction,
        *,
        length_scale: float,
        noise: float,
        acquisition: Acquisition,
        stopping: StoppingRule,
        kernel_name: str = "matern52",
        aggregator: Aggregator | Callable[[np.ndarray], np.ndarray] = first_output,
        seed: int | None = None,
        retry_blacklisted: bool = False,
        refit: Callable[[GaussianProcess], object] | None = None,
    ):
        self.retry_blacklisted = retry_blacklisted
        self.refit = refit
        self.descriptors = np.atleast_2d(np.asarray(descriptors, dtype=float))
        self.gp = GaussianProcess(KERNELS[kernel_name](length_scale=length_scale), noise=noise, mean=prior)
        self.posterior = self.gp.posterior(self.descriptors)
        self.acquisition = acquisition
        self.stopping = stopping
        self.aggregator = aggregator
        self.rng = np.random.default_rng(seed)
        self.history: list[Step] = []
        self.blacklisted: set[int] = set()  # cells whose trial measured nothing, kept across targets
        self._pending: tuple[int, float, float, float] | None = None

    @classmethod
    def from_config(cls, config: MBOAConfig, descriptors: np.ndarray, prior: np.ndarray | MeanFunction | None,
                    aggregator: Aggregator | Callable[[np.ndarray], np.ndarray] = first_output,
                    seed: int | None = None, refit: Callable[[GaussianProcess], object] | None = None) -> MBOA:
        """M-BOA with ``config``'s numbers; ``prior`` is the map's value per cell, a mean function, or ``None``
        for a zero prior (plain BO)."""
        descriptors = np.atleast_2d(np.asarray(descriptors, dtype=float))
        if prior is None:
            mean: MeanFunction = ZeroMean()
        elif isinstance(prior, MeanFunction):
            mean = prior
        else:
            mean = MapMean(descriptors, prior)
        return cls(descriptors, mean, kernel_name=config.kernel, length_scale=config.length_scale,
                   noise=config.noise, acquisition=UCB(config.kappa), stopping=config.stopping_rule(),
                   aggregator=aggregator, seed=seed, refit=refit)

    # --- model --------------------------------------------------------------------------------

    def predicted_scores(self) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean score and standard deviation of every cell."""
        return np.asarray(self.aggregator(self.posterior.mean()), dtype=float), self.posterior.std()

    @property
    def best(self) -> Step | None:
        """The best measured trial so far (``None`` before any valid measurement; first one on ties)."""
        best: Step | None = None
        for step in self.history:
            if step.measured is not None and (best is None or step.measured > best.measured):  # type: ignore[operator]
                best = step
        return best

    @property
    def best_score(self) -> float:
        best = self.best
        return -np.inf if best is None or best.measured is None else best.measured

    # --- ask / tell ---------------------------------------------------------------------------

    def ask(self) -> int:
        """The cell that maximises the acquisition (ties: a random one among them, from the seed).

        Blacklisted cells are skipped unless ``retry_blacklisted``: a trial that gave no measurement would
        most likely give none again, and the map's prior still rates the cell as it did before.
        """
        score, std = self.predicted_scores()
        value = np.asarray(self.acquisition(score, std, self.best_score), dtype=float).copy()
        if not self.retry_blacklisted:
            failed = sorted(self.blacklisted)
            if len(failed) < len(value):
                value[failed] = -np.inf
        top = np.flatnonzero(value == value.max())
        cell = int(top[0] if len(top) == 1 else self.rng.choice(top))
        self._pending = (cell, float(score[cell]), float(std[cell]), float(value[cell]))
        return cell

    def tell(self, cell: int, outcome: float | np.ndarray | None) -> Step:
        """Add a measurement at ``cell`` (``None`` or NaN: blacklist it); returns the logged step."""
        if self._pending is not None and self._pending[0] == cell:
            _, predicted, std, acq = self._pending
        else:
            score, sd = self.predicted_scores()
            predicted, std, acq = float(score[cell]), float(sd[cell]), float("nan")
        self._pending = None
        values = None if outcome is None else np.atleast_1d(np.asarray(outcome, dtype=float))
        if values is not None and not np.all(np.isfinite(values)):
            values = None
        if values is None:
            self.blacklisted.add(cell)
        self.gp.add(self.descriptors[cell], values)
        if self.refit is not None and values is not None:
            self.refit(self.gp)  # e.g. learn an affine correction of a misleading prior (spec 7.3)
        measured = None if values is None else float(np.asarray(self.aggregator(values[None]))[0])
        step = Step(cell, predicted, std, acq, measured, values)
        self.history.append(step)
        return step

    def state(self) -> SearchState:
        score, _ = self.predicted_scores()
        return SearchState(len(self.history), self.best_score, float(score.max()))

    def stop_reason(self) -> str | None:
        """Why the search should stop now, or ``None``."""
        return self.stopping(self.state())

    def retarget(self, aggregator: Aggregator | Callable[[np.ndarray], np.ndarray],
                 stopping: StoppingRule | None = None) -> None:
        """Start a new task on the same robot (spec 7.1): the GP keeps every observation, which describes the
        robot's state rather than the old task's score; the trial log and the best restart. Blacklisted cells
        stay so: a trial that measured nothing says so of the robot's posture, whatever the target."""
        self.aggregator = aggregator
        self.stopping = stopping or self.stopping
        self.history = []
        self._pending = None

    def run(self, evaluate: Callable[[int], float | np.ndarray | None],
            on_step: Callable[[Step], None] | None = None) -> str:
        """Ask, evaluate and tell until the stopping rule fires; returns why it stopped."""
        while True:
            cell = self.ask()
            step = self.tell(cell, evaluate(cell))
            if on_step is not None:
                on_step(step)
            reason = self.stop_reason()
            if reason is not None:
                return reason
