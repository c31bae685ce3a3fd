"""TBR-Evolution (thesis 3.2, Algorithm 1) and the novelty-search baselines that share its machinery.

A behavioural repertoire is a novelty archive of controllers, each reaching a different endpoint (the
body's (dx, dy) after 3 s), with the best orientation found there and, when a robot other than the
simulator is at hand, a good predicted transferability. One generation:

1. the offspring of the population are simulated (one batch);
2. every ``transfer_every`` generations one controller of population + archive, drawn uniformly, is run
   on the robot; transferability = -|E_sim - E_real|; the regression T^ is refitted;
3. each offspring updates the archive: added when its novelty exceeds ``rho``, otherwise it replaces the
   archived controller nearest to its endpoint when (T^ > -tau and better quality) or (better T^);
4. one NSGA-II selection over parents + offspring maximising (novelty, -Qrank, -Trank) plus the
   genotypic-diversity objective that replaces the crowding distance (the NSLC variant).

Baselines (same objectives machinery): novelty search (novelty only, archive add-only) and NS with local
competition (novelty and -Qrank, archive add-only). TBR without transferability is
``TBRConfig(transferability=False)``. A run's product is a ``learning.repertoire.Repertoire``.

The simulator is anything with ``evaluate(params (N, 24))`` returning a batch with ``endpoint`` (N, 2),
``endpoint_yaw`` (N,), ``contacts`` (N, 6, T) and ``valid`` (N,): the tools layer hands in
``sim.BatchSimulator(duration=3.0)``. The robot is a ``learning.transferability.RealRobot``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from hal.errors import ConfigurationError
from learning import nsga2
from learning.metrics import mean_orientation_error, sparseness
from learning.novelty import local_rank, neighbourhoods
from learning.repertoire import Repertoire
from learning.tasks import endpoint_quality
from learning.transferability import (
    NuSVRModel,
    RealRobot,
    Transfer,
    Transferability,
    TransferabilityModel,
    TransferSchedule,
    contact_descriptor,
    transferability_score,
)

# --- individuals ------------------------------------------------------------------------------------


class EndpointSimulator(Protocol):
    """What TBR-Evolution needs from a simulator (``sim.BatchSimulator`` with a 3 s duration fits)."""

    def evaluate(self, params: np.ndarray) -> Any: ...


@dataclass
class Individuals:
    """A set of simulated controllers as plain arrays (rows are individuals)."""

    params: np.ndarray  # (N, P)
    endpoint: np.ndarray  # (N, 2)
    yaw: np.ndarray  # (N,)
    contacts: np.ndarray  # (N, legs * T) bool, des(c)
    valid: np.ndarray  # (N,) bool

    @classmethod
    def simulate(cls, simulator: EndpointSimulator, params: np.ndarray) -> Individuals:
        batch = simulator.evaluate(params)
        valid = np.asarray(batch.valid, dtype=bool) & np.all(np.isfinite(batch.endpoint), axis=1)
        valid &= np.isfinite(np.asarray(batch.endpoint_yaw, dtype=float))
        return cls(np.asarray(params, dtype=float), np.nan_to_num(np.asarray(batch.endpoint, dtype=float)),
                   np.nan_to_num(np.asarray(batch.endpoint_yaw, dtype=float)),
                   contact_descriptor(batch.contacts).astype(bool), valid)

    @classmethod
    def empty(cls, like: Individuals) -> Individuals:
        return like.take(np.zeros(0, dtype=int))

    def __len__(self) -> int:
        return len(self.params)

    @property
    def quality(self) -> np.ndarray:
        return endpoint_quality(self.endpoint, self.yaw)

    def take(self, idx: np.ndarray) -> Individuals:
        return Individuals(self.params[idx], self.endpoint[idx], self.yaw[idx], self.contacts[idx], self.valid[idx])

    def concat(self, other: Individuals) -> Individuals:
        return Individuals(*(np.concatenate([a, b]) for a, b in zip(
            (self.params, self.endpoint, self.yaw, self.contacts, self.valid),
            (other.params, other.endpoint, other.yaw, other.contacts, other.valid), strict=True)))

    def put(self, i: int, other: Individuals, j: int) -> None:
        """Overwrite row ``i`` with row ``j`` of ``other`` (archive replacement)."""
        for mine, theirs in zip((self.params, self.endpoint, self.yaw, self.contacts, self.valid),
                                (other.params, other.endpoint, other.yaw, other.contacts, other.valid), strict=True):
            mine[i] = theirs[j]


def transfer_uniform(pool: Individuals, robot: RealRobot, transferability: Transferability,
                     rng: np.random.Generator, generation: int) -> Transfer | None:
    """Run a uniformly drawn valid controller of ``pool`` on the robot, record the transfer and refit T^
    (None when no controller is valid)."""
    candidates = np.flatnonzero(pool.valid)
    if candidates.size == 0:
        return None
    i = int(rng.choice(candidates))
    out = robot(pool.params[i])
    measured = np.asarray(out.endpoint if out.valid else np.full(2, np.nan), dtype=float)
    t = Transfer(pool.params[i].copy(), pool.contacts[i].astype(float), pool.endpoint[i].copy(), measured,
                 transferability_score(pool.endpoint[i], measured), generation, out)
    transferability.add(t)
    return t


# --- configuration ---------------------------------------------------------------------------------------

OBJECTIVES = ("novelty", "quality", "transferability")


@dataclass(frozen=True)
class TBRConfig:
    """Parameters of TBR-Evolution and of the novelty-search baselines (same machinery).

    Values the thesis does not give are marked [choose]; each is the default here and configurable.
    """

    pop_size: int = 100  # S [choose]: 1 M evaluations = 100 x 10,000 generations
    generations: int = 10_000  # G [choose] (the physical run: 3,000)
    k: int = 15  # neighbourhood size of novelty and local ranks [thesis]
    rho: float = 0.05  # novelty threshold (m) for entering the archive [choose]: about the 4 cm cell
    #   spacing of the MAP-Elites comparison map, so repertoires reach a similar density
    tau: float = 0.10  # predicted sim-to-real distance (m) below which quality decides replacements
    #   [choose], in the 10-15 cm range of the thesis (its reference runs accept T^ < 0.10 m)
    transfer_every: int = 50  # generations between transfers [thesis]
    transfers: int | None = None  # cap on transfers (None: every period until the end)
    transferability: bool = True  # False: simulation only (no robot, no Trank, T^ = 0)
    objectives: tuple[str, ...] = OBJECTIVES  # which of novelty, quality (Qrank), transferability (Trank)
    archive_replacement: bool = True  # TBR's archive management; False: add-only (NS, NSLC)
    diversity: str = "genotype"  # NSLC variant: genotypic diversity objective instead of crowding
    breeding: nsga2.Breeding = field(default_factory=nsga2.Breeding)  # [choose] SBX + polynomial
    dim: int = 24  # 24-parameter hexapod controller
    seed: int = 0

    def __post_init__(self) -> None:
        unknown = set(self.objectives) - set(OBJECTIVES)
        if unknown or "novelty" not in self.objectives:
            raise ValueError(f"objectives must include 'novelty' and be among {OBJECTIVES}, got {self.objectives}")
        if self.pop_size < 2 or self.generations < 0 or self.k < 1:
            raise ValueError("pop_size >= 2, generations >= 0 and k >= 1 are required")

    @property
    def active_objectives(self) -> tuple[str, ...]:
        if self.transferability:
            return self.objectives
        return tuple(o for o in self.objectives if o != "transferability")

    @property
    def evaluations(self) -> int:
        """Simulations of a whole run: the initial population plus one offspring batch per generation."""
        return self.pop_size * (self.generations + 1)

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in asdict(self).items() if k != "breeding"}
        d["breeding"] = self.breeding.config()
        d["objectives"] = list(self.objectives)
        return d


def novelty_search(**kw: Any) -> TBRConfig:
    """Novelty search (Lehman and Stanley 2011): novelty alone, add-only archive, no robot."""
    return TBRConfig(objectives=("novelty",), archive_replacement=False, transferability=False, **kw)


def novelty_local_competition(**kw: Any) -> TBRConfig:
    """NS with local competition: novelty and -Qrank, add-only archive, no robot."""
    return TBRConfig(objectives=("novelty", "quality"), archive_replacement=False, transferability=False, **kw)


VARIANTS: dict[str, Callable[..., TBRConfig]] = {
    "tbr": TBRConfig,
    "tbr-sim": lambda **kw: TBRConfig(transferability=False, **kw),
    "ns": novelty_search,
    "nslc": novelty_local_competition,
}


# --- the algorithm -----------------------------------------------------------------------------------------


@dataclass
class Snapshot:
    """Measures of the archive after a generation (for the curves of thesis Figs. 3.7 and 3.15)."""

    generation: int
    evaluations: int
    controllers: int
    sparseness_cm: float
    orientation_error_deg: float
    transfers: int
    population_sparseness_cm: float
    population_orientation_error_deg: float
    seconds: float


@dataclass
class TBRResult:
    repertoire: Repertoire
    population: Individuals
    archive: Individuals
    history: list[Snapshot]
    transferability: Transferability
    evaluations: int


ProgressFn = Callable[[int, dict[str, Any]], None]


class TBREvolution:
    """One run of TBR-Evolution (or of a novelty-search baseline, by configuration)."""

    def __init__(self, simulator: EndpointSimulator, config: TBRConfig | None = None,
                 robot: RealRobot | None = None, model: TransferabilityModel | None = None):
        self.simulator = simulator
        self.config = config or TBRConfig()
        if self.config.transferability and robot is None:
            raise ConfigurationError("tbr", "robot", None, "a robot to transfer to, or transferability=False",
                                     "pass --no-transferability for a simulation-only run")
        self.robot = robot
        self.rng = np.random.default_rng(self.config.seed)
        self.transfer = Transferability(model or NuSVRModel())
        self.schedule = TransferSchedule(every=self.config.transfer_every, budget=self.config.transfers)
        self.evaluations = 0

    # -- pieces ---------------------------------------------------------------------------

    def predicted(self, ind: Individuals) -> np.ndarray:
        """T^(des(c)) for each individual (0 without a robot: nothing known, nothing preferred)."""
        if not self.config.transferability or len(ind) == 0:
            return np.zeros(len(ind))
        return self.transfer.predict(ind.contacts.astype(float))

    def _simulate(self, params: np.ndarray) -> Individuals:
        self.evaluations += len(params)
        return Individuals.simulate(self.simulator, params)

    def transfer_one(self, pool: Individuals, generation: int) -> Transfer | None:
        """TransferabilityUpdate: run a uniformly drawn valid controller on the robot and refit T^."""
        return None if self.robot is None else transfer_uniform(pool, self.robot, self.transfer, self.rng, generation)

    def manage_archive(self, archive: Individuals, archive_t: np.ndarray, merged: Individuals,
                       candidates: np.ndarray, merged_t: np.ndarray) -> tuple[Individuals, np.ndarray]:
        """ArchiveManagement for ``candidates`` (rows of ``merged``), in order; returns the new archive."""
        cfg = self.config
        tau = -cfg.tau
        quality_m = merged.quality
        for i in candidates:
            if not merged.valid[i]:
                continue
            pool_e = np.concatenate([merged.endpoint[merged.valid], archive.endpoint])
            self_row = int(np.searchsorted(np.flatnonzero(merged.valid), i))
            _, dist = neighbourhoods(merged.endpoint[i:i + 1], pool_e, cfg.k, np.array([self_row]))
            nov = math.inf if dist.shape[1] == 0 else float(dist.mean())
            if nov > cfg.rho:
                archive = archive.concat(merged.take(np.array([i])))
                archive_t = np.append(archive_t, merged_t[i])
                continue
            if not cfg.archive_replacement or len(archive) == 0:
                continue
            n = int(np.argmin(((archive.endpoint - merged.endpoint[i]) ** 2).sum(axis=1)))
            q_n = float(endpoint_quality(archive.endpoint[n:n + 1], archive.yaw[n:n + 1])[0])
            if (merged_t[i] > tau and quality_m[i] > q_n) or merged_t[i] > archive_t[n]:
                archive.put(n, merged, int(i))
                archive_t[n] = merged_t[i]
        return archive, archive_t

    def objectives(self, merged: Individuals, merged_t: np.ndarray, archive: Individuals,
                   archive_t: np.ndarray) -> np.ndarray:
        """ObjectivesUpdate for every row of ``merged``: (novelty, -Qrank, -Trank) as configured, maximised."""
        cfg = self.config
        valid = np.flatnonzero(merged.valid)
        pool_e = np.concatenate([merged.endpoint[valid], archive.endpoint])
        pool_q = np.concatenate([merged.quality[valid], archive.quality])
        pool_t = np.concatenate([merged_t[valid], archive_t])
        cols = []
        self_row = np.full(len(merged), -1)
        self_row[valid] = np.arange(valid.size)
        idx, dist = neighbourhoods(merged.endpoint, pool_e, cfg.k, self_row)
        nov = dist.mean(axis=1) if dist.shape[1] else np.zeros(len(merged))
        for name in cfg.active_objectives:
            if name == "novelty":
                cols.append(nov)
            elif name == "quality":
                cols.append(-local_rank(merged.quality, pool_q, idx).astype(float))
            else:
                cols.append(-local_rank(merged_t, pool_t, idx).astype(float))
        f = np.column_stack(cols)
        # invalid runs: worst on every objective, so selection drops them first
        worst = np.array([0.0 if n == "novelty" else -float(cfg.k) - 1 for n in cfg.active_objectives])
        f[~merged.valid] = worst
        return f

    def snapshot(self, generation: int, archive: Individuals, pop: Individuals, started: float) -> Snapshot:
        return Snapshot(generation, self.evaluations, len(archive), 100 * sparseness(archive.endpoint),
                        mean_orientation_error(archive.endpoint, archive.yaw), self.transfer.count,
                        100 * sparseness(pop.endpoint[pop.valid]),
                        mean_orientation_error(pop.endpoint[pop.valid], pop.yaw[pop.valid]),
                        time.perf_counter() - started)

    # -- the loop --------------------------------------------------------------------------

    def run(self, progress: ProgressFn | None = None, record_every: int = 0) -> TBRResult:
        """Run ``config.generations`` generations; ``record_every`` > 0 keeps a snapshot that often."""
        cfg = self.config
        started = time.perf_counter()
        pop = self._simulate(cfg.breeding.random(cfg.pop_size, cfg.dim, self.rng))
        archive = Individuals.empty(pop)
        archive_t = np.zeros(0)
        pop_t = self.predicted(pop)
        archive, archive_t = self.manage_archive(archive, archive_t, pop, np.arange(len(pop)), pop_t)
        f = self.objectives(pop, pop_t, archive, archive_t)
        history: list[Snapshot] = []
        if record_every:
            history.append(self.snapshot(0, archive, pop, started))
        for g in range(cfg.generations):
            ranking = nsga2.rank_population(f, pop.params, cfg.diversity)
            children = self._simulate(nsga2.offspring(pop.params, ranking, cfg.pop_size, cfg.breeding, self.rng))
            merged = pop.concat(children)
            if cfg.transferability and self.schedule.due(g, self.transfer.count):
                self.transfer_one(merged.concat(archive), g)
                archive_t = self.predicted(archive)
            merged_t = self.predicted(merged)
            archive, archive_t = self.manage_archive(archive, archive_t, merged,
                                                     np.arange(len(pop), len(merged)), merged_t)
            f_all = self.objectives(merged, merged_t, archive, archive_t)
            keep = nsga2.select_survivors(f_all, cfg.pop_size, merged.params, cfg.diversity)
            pop, f = merged.take(keep), f_all[keep]
            if record_every and ((g + 1) % record_every == 0 or g + 1 == cfg.generations):
                history.append(self.snapshot(g + 1, archive, pop, started))
            if progress is not None:
                progress(g + 1, {"archive": len(archive), "transfers": self.transfer.count,
                                 "evaluations": self.evaluations})
        archive_t = self.predicted(archive)
        return TBRResult(self._repertoire(archive, archive_t, started), pop, archive, history,
                         self.transfer, self.evaluations)

    def _repertoire(self, archive: Individuals, archive_t: np.ndarray, started: float) -> Repertoire:
        ts = self.transfer.transfers
        transfers = {}
        if ts:
            transfers = {"params": np.array([t.params for t in ts]),
                         "simulated": np.array([t.simulated for t in ts]),
                         "measured": np.array([t.measured for t in ts]),
                         "score": np.array([t.score for t in ts]),
                         "generation": np.array([t.generation for t in ts])}
        meta = {"algorithm": "tbr" if self.config.archive_replacement else "novelty-search", "seed": self.config.seed,
                "config": self.config.to_dict(), "evaluations": self.evaluations,
                "model": type(self.transfer.model).__name__, "seconds": time.perf_counter() - started}
        return Repertoire(archive.params.copy(), archive.endpoint.copy(), archive.yaw.copy(),
                          np.asarray(archive_t, dtype=float).copy(), transfers, meta)


def run_variant(name: str, simulator: EndpointSimulator, robot: RealRobot | None = None,
                progress: ProgressFn | None = None, record_every: int = 0, **config: Any) -> TBRResult:
    """Run TBR-Evolution (``tbr``, ``tbr-sim``) or a baseline (``ns``, ``nslc``) by name."""
    try:
        make = VARIANTS[name]
    except KeyError:
        raise ValueError(f"unknown variant {name!r}; choose one of {sorted(VARIANTS)}") from None
    return TBREvolution(simulator, make(**config), robot).run(progress, record_every)
