"""Per-target controls ("nearest" and "orientation", thesis 3.2.2.5): a repertoire built by one NSGA-II
per target endpoint, to compare with TBR-Evolution's, which evolves all its controllers at once; and the
thesis' reference experiment on the robot (3.2.4): one controller for one target, learned with the
transferability approach."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from learning import nsga2
from learning.metrics import mean_orientation_error, roi_grid, sparseness
from learning.repertoire import Repertoire
from learning.tasks import orientation_error
from learning.tbr import EndpointSimulator, Individuals, ProgressFn, Snapshot, TBRConfig, transfer_uniform
from learning.transferability import NuSVRModel, RealRobot, Transfer, Transferability, TransferSchedule

REFERENCE_TARGET = (0.4, -0.3)
"""The reference experiment's target (thesis 3.2.4): 0.4 m forward, 0.3 m to the right."""


def kmeans_targets(n: int = 100, seed: int = 0, spacing: float = 0.01) -> np.ndarray:
    """``n`` target endpoints spread over the ROI by k-means on its grid (the per-target controls)."""
    from learning.kmeans import kmeans

    return kmeans(roi_grid(spacing), n, np.random.default_rng(seed), iterations=50, restarts=3)


@dataclass
class ControlResult:
    """The two archives of the per-target controls, and their curves."""

    targets: np.ndarray
    nearest: Repertoire
    orientation: Repertoire
    history: dict[str, list[Snapshot]]
    evaluations: int


def per_target_controls(simulator: EndpointSimulator, targets: np.ndarray, evaluations: int,
                        pop_size: int = 20, seed: int = 0, radius: float = 0.10,
                        breeding: nsga2.Breeding | None = None, record_every: int = 0,
                        progress: ProgressFn | None = None, dim: int = 24) -> ControlResult:
    """One NSGA-II per target minimising (distance to the target, orientation error), all in lockstep.

    ``evaluations`` is the total budget, split evenly over the targets. From each final population the
    "nearest" archive keeps the Pareto-front controller closest to its target; the "orientation"
    archive keeps the best-oriented controller within ``radius`` (10 cm, thesis) of it, when one exists.
    ``pop_size`` per target is [choose]: small, so each target gets generations.
    """
    targets = np.atleast_2d(np.asarray(targets, dtype=float))
    k = len(targets)
    generations = max(0, evaluations // (k * pop_size) - 1)
    rng = np.random.default_rng(seed)
    started = time.perf_counter()
    history: dict[str, list[Snapshot]] = {"nearest": [], "orientation": []}
    spent = [0]
    # simulated outcome of every living genotype (survivors are a mix of parents and children)
    seen: dict[bytes, tuple[np.ndarray, float, bool]] = {}

    def evaluate(genotypes: np.ndarray) -> np.ndarray:
        flat = genotypes.reshape(-1, genotypes.shape[-1])
        ind = Individuals.simulate(simulator, flat)
        spent[0] += len(flat)
        for row in range(len(flat)):
            seen[flat[row].tobytes()] = (ind.endpoint[row], float(ind.yaw[row]), bool(ind.valid[row]))
        d = np.linalg.norm(ind.endpoint.reshape(k, -1, 2) - targets[:, None, :], axis=2)
        err = orientation_error(ind.endpoint, ind.yaw).reshape(k, -1)
        big = 1e6  # invalid runs: dominated by every valid one
        bad = ~ind.valid.reshape(k, -1)
        d[bad], err[bad] = big, big
        return np.stack([-d, -err], axis=2)

    def extract(pops: np.ndarray, objs: np.ndarray) -> tuple[Individuals, Individuals]:
        flat = pops.reshape(-1, pops.shape[-1])
        rec = [seen[row.tobytes()] for row in flat]
        ind = Individuals(flat, np.array([r[0] for r in rec]).reshape(-1, 2), np.array([r[1] for r in rec]),
                          np.zeros((len(flat), 0), dtype=bool), np.array([r[2] for r in rec], dtype=bool))
        n = pops.shape[1]
        near, orient = [], []
        for i in range(k):
            rows = np.arange(i * n, (i + 1) * n)
            front = rows[nsga2.fast_non_dominated_sort(objs[i])[0]]
            front = front[ind.valid[front]]
            if front.size:
                near.append(front[np.argmin(np.linalg.norm(ind.endpoint[front] - targets[i], axis=1))])
            close = rows[ind.valid[rows] & (np.linalg.norm(ind.endpoint[rows] - targets[i], axis=1) <= radius)]
            if close.size:
                orient.append(close[np.argmin(orientation_error(ind.endpoint[close], ind.yaw[close]))])
        return ind.take(np.array(near, dtype=int)), ind.take(np.array(orient, dtype=int))

    def on_generation(g: int, pops: np.ndarray, objs: np.ndarray) -> None:
        alive = {row.tobytes() for row in pops.reshape(-1, pops.shape[-1])}
        for key in [key for key in seen if key not in alive]:
            del seen[key]
        if progress is not None:
            progress(g + 1, {"evaluations": spent[0]})
        if record_every and ((g + 1) % record_every == 0 or g + 1 == generations):
            near, orient = extract(pops, objs)
            for key, arc in (("nearest", near), ("orientation", orient)):
                history[key].append(Snapshot(g + 1, spent[0], len(arc), 100 * sparseness(arc.endpoint),
                                             mean_orientation_error(arc.endpoint, arc.yaw), 0,
                                             math.nan, math.nan, time.perf_counter() - started))

    results = nsga2.optimize_many(evaluate, k, dim, pop_size, generations, rng, breeding or nsga2.Breeding(),
                                  "crowding", on_generation)
    pops = np.stack([r.genotypes for r in results])
    objs = np.stack([r.objectives for r in results])
    near, orient = extract(pops, objs)

    def as_repertoire(arc: Individuals, kind: str) -> Repertoire:
        meta = {"algorithm": f"per-target-{kind}", "targets": k, "pop_size": pop_size, "generations": generations,
                "evaluations": spent[0], "seed": seed}
        return Repertoire(arc.params, arc.endpoint, arc.yaw, np.zeros(len(arc)), {}, meta)

    return ControlResult(targets, as_repertoire(near, "nearest"), as_repertoire(orient, "orientation"), history,
                         spent[0])


@dataclass
class Reference:
    """The reference experiment's controller: where simulation puts it, what T^ predicts for it, and the
    run that found it."""

    params: np.ndarray
    simulated: np.ndarray  # its endpoint in simulation
    distance: float  # from the target, in simulation (m)
    predicted_error: float  # -T^: the predicted |E_sim - E_real| (m)
    trusted: bool  # predicted within ``max_error``; False: no final controller was, the closest is kept
    transfers: list[Transfer]
    generations: int
    evaluations: int


def transferability_reference(simulator: EndpointSimulator, robot: RealRobot, target: np.ndarray,
                              transfers: int, config: TBRConfig | None = None, max_error: float = 0.10) -> Reference:
    """One controller for ``target`` by NSGA-II with the transferability approach (thesis 3.2.4): minimise
    the distance to the target and the orientation error, maximise T^; a transfer every
    ``config.transfer_every`` generations (TBR-Evolution's frequency), ``transfers`` of them, so the run
    lasts ``transfers x transfer_every`` generations. A transfer runs a uniformly drawn valid controller of
    parents and children, as in TBR-Evolution. The controller returned is the final population's closest
    to the target in simulation among those T^ predicts within ``max_error`` (10 cm, thesis)."""
    if transfers < 1:
        raise ValueError(f"the reference experiment needs at least one transfer, got {transfers}")
    cfg = config or TBRConfig()
    target = np.asarray(target, dtype=float)
    rng = np.random.default_rng(cfg.seed)
    model = Transferability(NuSVRModel())
    schedule = TransferSchedule(every=cfg.transfer_every, budget=transfers)
    generations = transfers * cfg.transfer_every
    spent = [0]

    def simulate(params: np.ndarray) -> Individuals:
        spent[0] += len(params)
        return Individuals.simulate(simulator, params)

    def predicted(ind: Individuals) -> np.ndarray:
        return model.predict(ind.contacts.astype(float)) if model.count else np.zeros(len(ind))

    def objectives(ind: Individuals) -> np.ndarray:
        f = np.column_stack([-np.linalg.norm(ind.endpoint - target, axis=1), predicted(ind),
                             -orientation_error(ind.endpoint, ind.yaw)])
        f[~ind.valid] = -1e6  # invalid runs: dominated by every valid one
        return f

    pop = simulate(cfg.breeding.random(cfg.pop_size, cfg.dim, rng))
    for g in range(generations):
        ranking = nsga2.rank_population(objectives(pop), pop.params, cfg.diversity)
        merged = pop.concat(simulate(nsga2.offspring(pop.params, ranking, cfg.pop_size, cfg.breeding, rng)))
        if schedule.due(g, model.count):
            transfer_uniform(merged, robot, model, rng, g)
        pop = merged.take(nsga2.select_survivors(objectives(merged), cfg.pop_size, merged.params, cfg.diversity))
    error = -predicted(pop)
    distance = np.where(pop.valid, np.linalg.norm(pop.endpoint - target, axis=1), np.inf)
    trusted = pop.valid & (error < max_error)
    pick = int(np.argmin(np.where(trusted, distance, np.inf))) if trusted.any() else int(np.argmin(distance))
    return Reference(pop.params[pick].copy(), pop.endpoint[pick].copy(), float(distance[pick]), float(error[pick]),
                     bool(trusted[pick]), model.transfers, generations, spent[0])
