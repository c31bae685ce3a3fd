"""Variation operators: how MAP-Elites makes offspring from elites.

Every operator works on a batch (rows are individuals), draws all its random numbers from the generator
it is handed (so the driver alone owns the randomness), and keeps parameters inside ``[low, high]``.
``sample`` draws the random individuals that start a run from the same space the operator moves in.
``parents`` says how many elites one offspring needs (the iso-line operator needs two).

Most operators are stateless. An adaptive one (``observes``: the CMA-ME emitters) also hears, after each
insertion, what the archive did with its offspring (:meth:`Variation.observe`), and keeps what it learnt
in :meth:`Variation.state`, which the driver saves in its checkpoints beside the operator's config.
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from learning.cmaes import CMAES

THESIS_VALUES = np.round(np.linspace(0.0, 1.0, 21), 2)
"""The 21 values {0, 0.05, ..., 1} every gene of the original hexapod maps takes (spec 2.1)."""


class Variation(ABC):
    """An operator: ``sample`` for the first random individuals, ``__call__`` for offspring."""

    parents: int = 1
    low: float = 0.0
    high: float = 1.0
    observes: bool = False
    """True for an operator that adapts to what the archive did with its offspring (see ``observe``)."""

    def sample(self, rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
        """``n`` random individuals of ``dim`` parameters, uniform in ``[low, high]``."""
        return rng.uniform(self.low, self.high, size=(n, dim))

    @abstractmethod
    def __call__(self, rng: np.random.Generator, parents: np.ndarray) -> np.ndarray:
        """Offspring (n, P) from parents (n * self.parents, P); for two-parent operators rows 0..n-1
        are the first parents and rows n..2n-1 the second."""

    def check(self, dim: int) -> None:
        """Raise ValueError unless the operator makes finite individuals of ``dim`` parameters inside
        ``[low, high]``: an operator rebuilt from a file may hold anything, and should fail here rather
        than in the middle of a run."""
        op = copy.deepcopy(self)  # an adaptive operator changes as it runs: try a copy
        rng = np.random.default_rng(0)
        parents = op.parents
        if not isinstance(parents, int) or isinstance(parents, bool) or not 1 <= parents <= 8:
            raise ValueError(f"parents must be 1..8, got {parents!r}")
        try:
            with np.errstate(all="ignore"):
                low, high = float(op.low), float(op.high)
                first = np.asarray(op.sample(rng, 2 * parents, dim), dtype=float)
                children = np.asarray(op(rng, first), dtype=float)
        except Exception as exc:  # whatever a malformed field makes numpy raise
            raise ValueError(f"{type(self).__name__} does not run ({type(exc).__name__}: {exc})") from None
        if not (math.isfinite(low) and math.isfinite(high) and low <= high):
            raise ValueError(f"needs finite low <= high, got [{low}, {high}]")
        for what, out, rows in (("samples", first, 2 * parents), ("offspring", children, 2)):
            if out.shape != (rows, dim) or not np.all((out >= low) & (out <= high)):
                raise ValueError(f"{type(self).__name__} makes {what} outside [{low}, {high}] (or of the wrong shape)")

    def config(self) -> dict[str, Any]:
        """What reproduces the operator, for a map's metadata (not what it learnt: see ``state``)."""
        out: dict[str, Any] = {"operator": type(self).__name__}
        for name, value in vars(self).items():
            if not name.startswith("_"):
                out[name] = value.tolist() if isinstance(value, np.ndarray) else value
        return out

    def observe(self, offspring: np.ndarray, status: np.ndarray, gain: np.ndarray, performance: np.ndarray) -> None:
        """What the archive did with the offspring of the last call: each one's insertion status
        (``learning.archive``: NEW, IMPROVED, REJECTED), its ``gain`` (for an offspring that filled a cell,
        its performance; for one that replaced an elite, by how much it beat it) and its ``performance``
        (NaN for an invalid one). Only operators that ``observe`` use it; the others ignore it."""
        return None

    def state(self) -> Any:
        """What the operator learnt while running, as JSON (None for a stateless operator)."""
        return None

    def restore(self, state: Any, dim: int) -> None:
        """Take back a :meth:`state` (ValueError when it is not one for ``dim`` parameters)."""
        if state is not None:
            raise ValueError(f"{type(self).__name__} keeps no state, found {type(state).__name__}")


@dataclass
class DiscreteResample(Variation):
    """Each gene is redrawn uniformly among ``values`` with probability ``rate`` (the thesis operator:
    21 values, rate 0.05, no crossover). Initial individuals are drawn from ``values`` too."""

    values: np.ndarray = field(default_factory=lambda: THESIS_VALUES.copy())
    rate: float = 0.05

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values, dtype=float)
        self.low, self.high = float(self.values.min()), float(self.values.max())

    def sample(self, rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
        return self.values[rng.integers(len(self.values), size=(n, dim))]

    def __call__(self, rng: np.random.Generator, parents: np.ndarray) -> np.ndarray:
        out = np.array(parents, dtype=float)
        redraw = rng.random(out.shape) < self.rate
        out[redraw] = self.values[rng.integers(len(self.values), size=int(redraw.sum()))]
        return out


@dataclass
class PolynomialMutation(Variation):
    """Polynomial mutation (Deb): each gene with probability ``rate`` moves by
    delta = (2u)^(1/(eta+1)) - 1 if u < 0.5 else 1 - (2(1-u))^(1/(eta+1)), scaled by the range and
    clipped to it (the arm map's operator: eta 10, rate 1/8)."""

    eta: float = 10.0
    rate: float = 1.0 / 8.0
    low: float = 0.0
    high: float = 1.0

    def __call__(self, rng: np.random.Generator, parents: np.ndarray) -> np.ndarray:
        out = np.array(parents, dtype=float)
        mutate = rng.random(out.shape) < self.rate
        u = rng.random(out.shape)
        out += np.where(mutate, polynomial_delta(u, self.eta), 0.0) * (self.high - self.low)
        return np.clip(out, self.low, self.high)


def polynomial_delta(u: np.ndarray, eta: float) -> np.ndarray:
    """The polynomial-mutation step for uniform draws ``u`` in [0, 1): in (-1, 1), concentrated near 0."""
    u = np.asarray(u, dtype=float)
    power = 1.0 / (eta + 1.0)
    low = np.power(2.0 * np.minimum(u, 0.5), power) - 1.0
    high = 1.0 - np.power(2.0 * (1.0 - np.maximum(u, 0.5)), power)
    return np.where(u < 0.5, low, high)


@dataclass
class GaussianMutation(Variation):
    """Adds N(0, sigma^2) to each gene with probability ``rate``, clipped to the range."""

    sigma: float = 0.1
    rate: float = 1.0
    low: float = 0.0
    high: float = 1.0

    def __call__(self, rng: np.random.Generator, parents: np.ndarray) -> np.ndarray:
        out = np.array(parents, dtype=float)
        mutate = rng.random(out.shape) < self.rate
        out += np.where(mutate, rng.normal(0.0, self.sigma, size=out.shape), 0.0)
        return np.clip(out, self.low, self.high)


@dataclass
class IsoLineDD(Variation):
    """Iso+LineDD (Vassiliades & Mouret 2018): x + sigma_iso N(0, I) + sigma_line N(0, 1) (y - x),
    for two elites x and y: it moves along the line joining elites, which are correlated in good
    regions, plus isotropic noise."""

    sigma_iso: float = 0.01
    sigma_line: float = 0.2
    low: float = 0.0
    high: float = 1.0
    parents: int = 2

    def __call__(self, rng: np.random.Generator, parents: np.ndarray) -> np.ndarray:
        parents = np.asarray(parents, dtype=float)
        n = len(parents) // 2
        x, y = parents[:n], parents[n:2 * n]
        iso = rng.normal(0.0, self.sigma_iso, size=x.shape)
        line = rng.normal(0.0, self.sigma_line, size=(n, 1))
        return np.clip(x + iso + line * (y - x), self.low, self.high)


@dataclass
class RandomSampling(Variation):
    """No variation at all: every offspring is a fresh random individual, drawn from ``values`` when
    given (the thesis' 21 values) or uniformly in ``[low, high]``. MAP-Elites with this operator is the
    random-sampling control of spec 3.1: what the archive alone makes of random search."""

    values: np.ndarray | None = None
    low: float = 0.0
    high: float = 1.0

    def __post_init__(self) -> None:
        if self.values is not None:
            self.values = np.asarray(self.values, dtype=float)
            self.low, self.high = float(self.values.min()), float(self.values.max())

    def sample(self, rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
        if self.values is None:
            return super().sample(rng, n, dim)
        return self.values[rng.integers(len(self.values), size=(n, dim))]

    def __call__(self, rng: np.random.Generator, parents: np.ndarray) -> np.ndarray:
        parents = np.asarray(parents)
        return self.sample(rng, len(parents), parents.shape[1])


LEARN_FROM = ("drawn", "clipped")
"""What a CMA-ME search may learn from: the points it drew, or those points clipped to the range."""


@dataclass
class CMAImprovement(Variation):
    """CMA-ME's improvement emitters (Fontaine et al. 2020, "Covariance Matrix Adaptation for the Rapid
    Illumination of Behavior Space"): ``emitters`` CMA-ES searches share each batch. Each starts at an elite
    with step ``sigma0`` (a share of the range), ranks its offspring by what they did to the archive
    (those that filled a cell first, by performance, then those that replaced an elite, by their gain) and
    moves towards the ones the archive took; one whose offspring were all rejected, or whose search is worn
    out, starts again at another elite. Where isotropic operators step blindly, each search learns which
    directions of the parameter space still pay.

    The archive sees each offspring clipped to ``[low, high]``; ``learn_from`` says what its search learns
    from. ``"drawn"``: the point it sampled, so that each search stays a true Gaussian model of where to
    look, on the landscape f(clip(x)) (flat beyond the range, where an offspring clipped onto a known point
    gains nothing and is not chosen). ``"clipped"``: the point the archive saw, which squeezes the
    covariance against the range's edges. A fifth of a hexapod duty map's parameters lie on an edge, and
    almost every offspring of a search started there has a clipped coordinate. Maps saved before this
    setting existed learnt from clipped points, and resume so.

    The last ``optimizing`` of the searches are the paper's optimizing emitters: they rank their valid
    offspring by performance alone, whatever the archive did with them, and move towards the better half,
    so that a few searches climb towards the fastest gaits while the others fill and improve the map."""

    emitters: int = 10
    sigma0: float = 0.1
    low: float = 0.0
    high: float = 1.0
    learn_from: str = "drawn"
    optimizing: int = 0
    observes = True

    def __post_init__(self) -> None:
        if not isinstance(self.emitters, int) or isinstance(self.emitters, bool) or self.emitters < 1:
            raise ValueError(f"emitters must be an integer >= 1, got {self.emitters!r}")
        if (not isinstance(self.optimizing, int) or isinstance(self.optimizing, bool)
                or not 0 <= self.optimizing <= self.emitters):
            raise ValueError(f"optimizing must be an integer from 0 to emitters ({self.emitters}), "
                             f"got {self.optimizing!r}")
        if not (0.0 < float(self.sigma0) < math.inf):
            raise ValueError(f"sigma0 must be > 0, got {self.sigma0!r}")
        if self.learn_from not in LEARN_FROM:
            raise ValueError(f"learn_from must be one of {', '.join(LEARN_FROM)}, got {self.learn_from!r}")
        self._searches: list[CMAES | None] = [None] * self.emitters
        self._shares: list[slice] = []
        self._drawn: np.ndarray | None = None

    def __call__(self, rng: np.random.Generator, parents: np.ndarray) -> np.ndarray:
        """One offspring per parent row; the rows are the elites a search (re)starts from."""
        parents = np.asarray(parents, dtype=float)
        n, dim = parents.shape
        bounds = np.linspace(0, n, self.emitters + 1).round().astype(int)
        self._shares = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        out = np.empty_like(parents)
        scale = float(self.sigma0) * (self.high - self.low)
        for i, share in enumerate(self._shares):
            if share.stop == share.start:
                continue
            if self._searches[i] is None:
                self._searches[i] = CMAES.start(parents[share.start], scale)
            out[share] = self._searches[i].sample(rng, share.stop - share.start)
        self._drawn = out
        return np.clip(out, self.low, self.high)

    def observe(self, offspring: np.ndarray, status: np.ndarray, gain: np.ndarray, performance: np.ndarray) -> None:
        shares, self._shares = self._shares, []
        drawn, self._drawn = self._drawn, None
        if sum(s.stop - s.start for s in shares) != len(offspring):
            return  # the random first batches, which no search made
        if self.learn_from == "drawn":
            offspring = drawn
        for i, share in enumerate(shares):
            search = self._searches[i]
            if search is None or share.stop == share.start:
                continue
            if i >= self.emitters - self.optimizing:
                valid = share.start + np.flatnonzero(np.isfinite(performance[share]))
                # the better half of the valid offspring, best first (at least the best one)
                chosen = valid[np.argsort(-performance[valid], kind="stable")][: max(1, (share.stop - share.start) // 2)]
            else:
                taken = share.start + np.flatnonzero(status[share] != 0)
                # best first: every new cell (status NEW = 2) before every improvement (1), each by its gain
                chosen = taken[np.lexsort((-gain[taken], -status[taken].astype(int)))]
            if chosen.size == 0:
                self._searches[i] = None
                continue
            search.update(offspring[chosen])
            if search.worn_out():
                self._searches[i] = None

    def state(self) -> Any:
        return [None if s is None else s.state() for s in self._searches]

    def restore(self, state: Any, dim: int) -> None:
        if not isinstance(state, list) or len(state) != self.emitters:
            raise ValueError(f"expected the states of {self.emitters} searches, found {type(state).__name__}")
        self._searches = [None if s is None else CMAES.from_state(s, dim) for s in state]


OPERATORS: dict[str, type[Variation]] = {cls.__name__: cls for cls in (
    DiscreteResample, PolynomialMutation, GaussianMutation, IsoLineDD, RandomSampling, CMAImprovement)}

CHOICES = ("thesis", "isoline", "random", "cmame")
"""The operators a map run can name: the thesis' operator of the task, Iso+LineDD over the same range,
the random-sampling control, and CMA-ME's improvement emitters over the same range."""


def named(name: str, task_operator: Variation, settings: dict[str, Any] | None = None) -> Variation:
    """The operator of :data:`CHOICES` called ``name``, over ``task_operator``'s range (and its discrete
    values, for random sampling), with ``settings`` changed from its defaults (see :func:`with_settings`)."""
    low, high = float(task_operator.low), float(task_operator.high)
    if name == "thesis":
        operator = task_operator
    elif name == "isoline":
        operator = IsoLineDD(low=low, high=high)
    elif name == "random":
        operator = RandomSampling(values=getattr(task_operator, "values", None), low=low, high=high)
    elif name == "cmame":
        operator = CMAImprovement(low=low, high=high)
    else:
        raise ValueError(f"unknown operator {name!r}; choose one of {', '.join(CHOICES)}")
    return with_settings(operator, settings) if settings else operator


RANGE_FIELDS = ("low", "high", "values", "parents")
"""What the task fixes (the parameter range and values) or the operator's kind does (its parents): not a setting."""


def settings_of(operator: Variation) -> dict[str, Any]:
    """The settings a user may change on ``operator``, with their values (e.g. CMA-ME's emitters, sigma0)."""
    return {f.name: getattr(operator, f.name) for f in fields(operator)  # type: ignore[arg-type]
            if f.init and f.name not in RANGE_FIELDS}


def with_settings(operator: Variation, settings: dict[str, Any]) -> Variation:
    """A copy of ``operator`` with ``settings`` changed; a ValueError names a setting it lacks (and those it
    has) or a value it refuses."""
    known = settings_of(operator)
    unknown = [key for key in settings if key not in known]
    if unknown:
        have = ", ".join(f"{k} (default {v})" for k, v in known.items()) or "none"
        raise ValueError(f"{type(operator).__name__} has no setting {', '.join(unknown)}; its settings: {have}")
    try:
        return replace(operator, **settings)  # type: ignore[type-var]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{type(operator).__name__}: {exc}") from None


def settings_text(settings: dict[str, Any]) -> str:
    """``sigma0 0.2, optimizing 2``: settings as the pages, ``adapt map info`` and the benches name them."""
    return ", ".join(f"{k} {v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else f"{k} {v}"
                     for k, v in settings.items())


def parse_settings(text: str) -> dict[str, Any]:
    """``emitters=5,sigma0=0.2`` as an operator's keyword arguments: whole numbers as integers, other
    numbers as floats, anything else as text (ValueError for an item that is not KEY=VALUE)."""
    out: dict[str, Any] = {}
    for item in (part.strip() for part in text.split(",")):
        key, sep, value = (s.strip() for s in item.partition("="))
        if not item:
            continue
        if not sep or not key or not value or "=" in value:
            raise ValueError(f"{item!r} is not KEY=VALUE (e.g. sigma0=0.2)")
        out[key] = _value(value)
    return out


def _value(text: str) -> Any:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def from_config(config: dict[str, Any]) -> Variation:
    """The operator :meth:`Variation.config` described (ValueError when it describes none)."""
    try:
        kwargs = dict(config)
        cls = OPERATORS[kwargs.pop("operator")]
        if cls is DiscreteResample or (cls is RandomSampling and kwargs.get("values") is not None):
            kwargs.pop("low", None)
            kwargs.pop("high", None)
        if cls is CMAImprovement:
            kwargs.setdefault("learn_from", "clipped")  # saved before the setting existed: how those maps learnt
        return cls(**kwargs)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"not an operator configuration ({type(exc).__name__}: {exc})") from None

