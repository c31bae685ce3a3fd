"""NSGA-II (Deb et al. 2002): fast non-dominated sort, crowding distance, selection and variation.

Every objective is **maximised** (the thesis writes its objectives that way: novelty, -Qrank, -Trank);
negate a column to minimise it. Populations are plain arrays, genotypes live in [lower, upper]^d.

The thesis variant (novelty search with local competition, TBR-Evolution) replaces the crowding
distance with an explicit genotypic-diversity objective: with ``diversity="genotype"`` the mean
Euclidean distance of each genotype to the others is appended as one more objective, and ties inside a
front are broken by that diversity instead of the crowding distance.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from learning.variation import PolynomialMutation, Variation

DIVERSITY_MODES = ("crowding", "genotype")


# --- sorting ---------------------------------------------------------------------------------------


def dominates(a: np.ndarray, b: np.ndarray) -> bool:
    """``a`` dominates ``b``: no worse on every objective and better on one (maximisation)."""
    return bool(np.all(a >= b) and np.any(a > b))


def domination_matrix(objectives: np.ndarray) -> np.ndarray:
    """``D[i, j]`` is True when individual i dominates individual j (all pairs at once)."""
    f = np.asarray(objectives, dtype=float)
    ge = np.all(f[:, None, :] >= f[None, :, :], axis=2)
    gt = np.any(f[:, None, :] > f[None, :, :], axis=2)
    return ge & gt


def fast_non_dominated_sort(objectives: np.ndarray) -> list[np.ndarray]:
    """Fronts of non-domination, best first, as arrays of indices (Deb's O(M N^2) bookkeeping)."""
    f = np.asarray(objectives, dtype=float)
    if f.ndim != 2:
        raise ValueError(f"objectives must be (N, M), got shape {f.shape}")
    n = f.shape[0]
    if n == 0:
        return []
    dom = domination_matrix(f)
    counts = dom.sum(axis=0)  # how many individuals dominate each one
    fronts: list[np.ndarray] = []
    current = np.flatnonzero(counts == 0)
    while current.size:
        fronts.append(current)
        counts = counts - dom[current].sum(axis=0)
        counts[current] = -1  # never selected again
        current = np.flatnonzero(counts == 0)
    return fronts


def front_ranks(objectives: np.ndarray) -> np.ndarray:
    """Front number of each individual (0 = non-dominated)."""
    ranks = np.empty(len(objectives), dtype=int)
    for r, front in enumerate(fast_non_dominated_sort(objectives)):
        ranks[front] = r
    return ranks


def crowding_distance(objectives: np.ndarray) -> np.ndarray:
    """Crowding distance inside one front: boundary points get +inf, the others the normalised cuboid side sum."""
    f = np.asarray(objectives, dtype=float)
    n, m = f.shape
    dist = np.zeros(n)
    if n <= 2:
        dist[:] = np.inf
        return dist
    for j in range(m):
        order = np.argsort(f[:, j], kind="stable")
        lo, hi = f[order[0], j], f[order[-1], j]
        dist[order[0]] = dist[order[-1]] = np.inf
        if hi == lo:
            continue
        dist[order[1:-1]] += (f[order[2:], j] - f[order[:-2], j]) / (hi - lo)
    return dist


def genotypic_diversity(genotypes: np.ndarray) -> np.ndarray:
    """Mean Euclidean distance of each genotype to all the others (the diversity objective of NSLC)."""
    g = np.asarray(genotypes, dtype=float)
    n = len(g)
    if n < 2:
        return np.zeros(n)
    d = np.sqrt(((g[:, None, :] - g[None, :, :]) ** 2).sum(axis=2))
    return d.sum(axis=1) / (n - 1)


@dataclass(frozen=True)
class Ranking:
    """Result of ranking a population: the front of each individual and the tie-break inside its front."""

    rank: np.ndarray  # (N,) front number, 0 best
    secondary: np.ndarray  # (N,) larger is better inside a front (crowding distance or diversity)

    def order(self) -> np.ndarray:
        """Indices from best to worst: by front, then by the secondary key (stable)."""
        return np.lexsort((-self.secondary, self.rank))


def rank_population(objectives: np.ndarray, genotypes: np.ndarray | None = None,
                    diversity: str = "crowding") -> Ranking:
    """Fronts and tie-break of a population; ``diversity="genotype"`` adds the diversity objective first."""
    f = np.asarray(objectives, dtype=float)
    if diversity not in DIVERSITY_MODES:
        raise ValueError(f"diversity must be one of {DIVERSITY_MODES}, got {diversity!r}")
    if diversity == "genotype":
        if genotypes is None:
            raise ValueError("diversity='genotype' needs the genotypes")
        div = genotypic_diversity(genotypes)
        f = np.column_stack([f, div])
    fronts = fast_non_dominated_sort(f)
    rank = np.empty(len(f), dtype=int)
    secondary = np.empty(len(f))
    for r, front in enumerate(fronts):
        rank[front] = r
        secondary[front] = div[front] if diversity == "genotype" else crowding_distance(f[front])
    return Ranking(rank, secondary)


def select_survivors(objectives: np.ndarray, n: int, genotypes: np.ndarray | None = None,
                     diversity: str = "crowding") -> np.ndarray:
    """Environmental selection: fill with whole fronts, truncate the last one by the tie-break key."""
    return rank_population(objectives, genotypes, diversity).order()[:n]


# --- variation ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SBX:
    """Simulated binary crossover (Deb and Agrawal 1995) of pairs of rows, children clipped to the bounds.

    A pair crosses with probability ``rate``; inside a crossing pair each gene does with probability 1/2,
    as in Deb's code. Larger ``eta`` keeps children closer to their parents.
    """

    rate: float = 0.5
    eta: float = 10.0
    low: float = 0.0
    high: float = 1.0

    def __call__(self, rng: np.random.Generator, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = np.array(a, dtype=float)
        b = np.array(b, dtype=float)
        pairs = rng.random(len(a)) < self.rate
        u = rng.random(a.shape)
        p = 1.0 / (self.eta + 1.0)
        beta = np.where(u <= 0.5, (2 * u) ** p, (1 / (2 * (1 - u))) ** p)
        use = pairs[:, None] & (rng.random(a.shape) < 0.5)
        c1 = np.where(use, 0.5 * ((1 + beta) * a + (1 - beta) * b), a)
        c2 = np.where(use, 0.5 * ((1 - beta) * a + (1 + beta) * b), b)
        return np.clip(c1, self.low, self.high), np.clip(c2, self.low, self.high)


def _default_mutation() -> Variation:
    return PolynomialMutation(eta=15.0, rate=0.1)


@dataclass(frozen=True)
class Breeding:
    """How NSGA-II makes a child: SBX crossover of two tournament winners, then a mutation operator of
    ``learning.variation`` (default polynomial, eta 15, each gene with probability 0.1: the usual
    real-coded NSGA-II settings; the thesis does not give its operator)."""

    crossover: SBX = field(default_factory=SBX)
    mutation: Variation = field(default_factory=_default_mutation)

    def random(self, n: int, dim: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` random genotypes from the space the mutation moves in."""
        return self.mutation.sample(rng, n, dim)

    def config(self) -> dict[str, Any]:
        return {"crossover": asdict(self.crossover), "mutation": self.mutation.config()}


def tournament(ranking: Ranking, n: int, rng: np.random.Generator) -> np.ndarray:
    """Binary tournaments: lower front wins, then larger secondary key, then a coin flip."""
    size = len(ranking.rank)
    a = rng.integers(size, size=n)
    b = rng.integers(size, size=n)
    ra, rb = ranking.rank[a], ranking.rank[b]
    sa, sb = ranking.secondary[a], ranking.secondary[b]
    coin = rng.random(n) < 0.5
    a_wins = (ra < rb) | ((ra == rb) & ((sa > sb) | ((sa == sb) & coin)))
    return np.where(a_wins, a, b)


def offspring(genotypes: np.ndarray, ranking: Ranking, n: int, breeding: Breeding,
              rng: np.random.Generator) -> np.ndarray:
    """``n`` children of a ranked population: tournament, crossover, mutation."""
    half = (n + 1) // 2
    p1 = genotypes[tournament(ranking, half, rng)]
    p2 = genotypes[tournament(ranking, half, rng)]
    c1, c2 = breeding.crossover(rng, p1, p2)
    children = np.concatenate([c1, c2])[:n]
    return breeding.mutation(rng, children)


# --- a plain NSGA-II loop ------------------------------------------------------------------------------


@dataclass
class NSGA2Result:
    genotypes: np.ndarray  # final population (pop_size, dim)
    objectives: np.ndarray  # (pop_size, M)
    evaluations: int

    def pareto_front(self) -> np.ndarray:
        """Indices of the non-dominated individuals of the final population."""
        return fast_non_dominated_sort(self.objectives)[0]


def optimize(evaluate: Callable[[np.ndarray], np.ndarray], dim: int, pop_size: int, generations: int,
             rng: np.random.Generator, breeding: Breeding | None = None, diversity: str = "crowding",
             on_generation: Callable[[int, np.ndarray, np.ndarray], None] | None = None) -> NSGA2Result:
    """Elitist (mu + mu) NSGA-II for objectives that depend on each individual alone.

    ``evaluate(genotypes (N, dim)) -> objectives (N, M)``, maximised. ``on_generation(g, genotypes,
    objectives)`` sees every generation's survivors (for curves and per-generation archives).
    """
    def one(g: np.ndarray) -> np.ndarray:
        return np.asarray(evaluate(g[0]), dtype=float)[None]

    def hook(g: int, pops: np.ndarray, objs: np.ndarray) -> None:
        if on_generation is not None:
            on_generation(g, pops[0], objs[0])

    return optimize_many(one, 1, dim, pop_size, generations, rng, breeding, diversity, hook)[0]


def optimize_many(evaluate: Callable[[np.ndarray], np.ndarray], problems: int, dim: int, pop_size: int,
                  generations: int, rng: np.random.Generator, breeding: Breeding | None = None,
                  diversity: str = "crowding",
                  on_generation: Callable[[int, np.ndarray, np.ndarray], None] | None = None) -> list[NSGA2Result]:
    """Independent NSGA-II runs in lockstep, so that one call evaluates every run's offspring at once.

    ``evaluate(genotypes (problems, N, dim)) -> objectives (problems, N, M)``: run ``i`` optimises its
    own objectives (one target each, for the per-target controls of TBR-Evolution). The runs share the
    random generator, so the whole set is reproducible from one seed.
    """
    breeding = breeding or Breeding()
    pops = np.stack([breeding.random(pop_size, dim, rng) for _ in range(problems)])
    objs = np.asarray(evaluate(pops), dtype=float)
    evaluations = pops.shape[1]
    for g in range(generations):
        rankings = [rank_population(objs[i], pops[i], diversity) for i in range(problems)]
        children = np.stack([offspring(pops[i], rankings[i], pop_size, breeding, rng) for i in range(problems)])
        child_objs = np.asarray(evaluate(children), dtype=float)
        evaluations += pop_size
        merged = np.concatenate([pops, children], axis=1)
        merged_objs = np.concatenate([objs, child_objs], axis=1)
        keep = [select_survivors(merged_objs[i], pop_size, merged[i], diversity) for i in range(problems)]
        pops = np.stack([merged[i][keep[i]] for i in range(problems)])
        objs = np.stack([merged_objs[i][keep[i]] for i in range(problems)])
        if on_generation is not None:
            on_generation(g, pops, objs)
    return [NSGA2Result(pops[i], objs[i], evaluations) for i in range(problems)]
