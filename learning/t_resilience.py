"""T-Resilience (Koos, Cully and Mouret, IJRR 2013; thesis 4.2): damage recovery without diagnosis.

The self-model is the simulator of the *intact* robot and is never updated. A few tests on the damaged
robot teach the search which simulated behaviours still work: each test stores the controller's
descriptor (its foot-contact matrix in the self-model) with the sim-to-real gap of its performance, and a
regression T^ predicts that gap for every other controller. NSGA-II then looks for controllers that walk
fast in the self-model *and* are predicted to transfer:

    maximise ( simulated performance, T^(des(c)) )  + the genotypic-diversity objective

and the answer is the best controller measured on the robot. Every test is one HAL episode, so the
damaged robot can be simulated, emulated on a serial port or real.

Choices the original work does not pin down are marked [choose] where they are defined.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from learning import nsga2
from learning.transferability import (
    Outcome,
    RealRobot,
    Transfer,
    Transferability,
    TransferSchedule,
    contact_descriptor,
    make_model,
)

SELECTIONS = ("expected", "front", "random")


class SelfModel(Protocol):
    """The intact robot's simulator: ``evaluate(params)`` with ``forward`` (N,), ``contacts`` (N, 6, T),
    ``valid`` (N,) (``sim.BatchSimulator`` of the undamaged hexapod)."""

    def evaluate(self, params: np.ndarray) -> Any: ...


@dataclass(frozen=True)
class TResilienceConfig:
    """Parameters of a recovery; [choose] marks values the original work does not give."""

    budget: int = 25  # tests on the damaged robot [paper]
    pop_size: int = 50  # [choose]
    generations: int = 250  # [choose]: 10 generations between two tests with the default budget
    selection: str = "expected"  # which controller is tested [choose]:
    #   "expected": the untested one with the best sim performance + T^ (a pessimistic estimate of its
    #   real performance; before any test, the best simulated gait), "front": uniform on the first
    #   Pareto front, "random": uniform on the population
    model: str = "svr"  # regression of the gap [choose]: nu-SVR (linear), as TBR-Evolution, or "gp"
    diversity: str = "crowding"  # [choose]: crowding distance; "genotype" adds the diversity objective
    #   of TBR-Evolution, which with two objectives and a small population leaves almost everyone
    #   non-dominated and weakened both pressures on the test problem of tests/learning
    breeding: nsga2.Breeding = field(default_factory=nsga2.Breeding)  # [choose]
    dim: int = 24  # the 24-parameter controller
    seed: int = 0

    def __post_init__(self) -> None:
        if self.selection not in SELECTIONS:
            raise ValueError(f"selection must be one of {SELECTIONS}, got {self.selection!r}")
        if self.budget < 1 or self.generations < 1 or self.pop_size < 2:
            raise ValueError("budget >= 1, generations >= 1 and pop_size >= 2 are required")

    @property
    def schedule(self) -> TransferSchedule:
        """The budget spread evenly over the run, the last test at the last generation."""
        return TransferSchedule.spread(self.budget, self.generations)

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in asdict(self).items() if k != "breeding"}
        d["breeding"] = self.breeding.config()
        return d


@dataclass
class Test:
    """One test on the damaged robot."""

    index: int
    generation: int
    params: np.ndarray
    simulated: float  # self-model performance (m)
    measured: float  # robot performance (m), NaN when nothing was measured
    predicted_gap: float  # T^ before the test (m, <= 0 when learned)
    seconds: float  # robot time of the episode


@dataclass
class TResilienceResult:
    best_params: np.ndarray
    best_measured: float
    tests: list[Test]
    evaluations: int
    config: TResilienceConfig
    seconds: float

    @property
    def best_test(self) -> Test:
        ok = [t for t in self.tests if np.isfinite(t.measured)]
        return max(ok, key=lambda t: t.measured)

    def best_so_far(self) -> np.ndarray:
        """Best measured performance after each test (the recovery curve)."""
        m = np.array([t.measured if np.isfinite(t.measured) else -np.inf for t in self.tests])
        return np.maximum.accumulate(m)

    @property
    def robot_seconds(self) -> float:
        return float(sum(t.seconds for t in self.tests))

    def summary(self) -> dict[str, Any]:
        best = self.best_test
        return {"tests": len(self.tests), "best_measured": self.best_measured, "best_test": best.index,
                "best_simulated": best.simulated, "robot_seconds": self.robot_seconds,
                "evaluations": self.evaluations, "seconds": self.seconds}


OnTest = Callable[[Test], None]


class TResilience:
    """One recovery: ``run()`` spends the budget of tests and returns the best controller measured."""

    def __init__(self, self_model: SelfModel, robot: RealRobot, config: TResilienceConfig | None = None):
        self.self_model = self_model
        self.robot = robot
        self.config = config or TResilienceConfig()
        self.rng = np.random.default_rng(self.config.seed)
        self.transfer = Transferability(make_model(self.config.model))
        self.evaluations = 0
        self._tested: set[bytes] = set()

    def _simulate(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(performance, descriptors, valid) in the self-model."""
        self.evaluations += len(params)
        b = self.self_model.evaluate(params)
        perf = np.asarray(b.forward, dtype=float)
        valid = np.asarray(b.valid, dtype=bool) & np.isfinite(perf)
        return np.nan_to_num(perf), contact_descriptor(b.contacts), valid

    def choose(self, params: np.ndarray, perf: np.ndarray, predicted: np.ndarray, valid: np.ndarray,
               objectives: np.ndarray) -> int | None:
        """The controller to test next among valid, untested rows ([choose], see ``selection``)."""
        fresh = np.array([valid[i] and params[i].tobytes() not in self._tested for i in range(len(params))])
        rows = np.flatnonzero(fresh)
        if rows.size == 0:
            return None
        sel = self.config.selection
        if sel == "expected":
            return int(rows[np.argmax(perf[rows] + predicted[rows])])
        if sel == "front":
            front = np.intersect1d(nsga2.fast_non_dominated_sort(objectives)[0], rows)
            rows = front if front.size else rows
        return int(self.rng.choice(rows))

    def run(self, on_test: OnTest | None = None, progress: Callable[[int, dict[str, Any]], None] | None = None
            ) -> TResilienceResult:
        cfg = self.config
        started = time.perf_counter()
        schedule = cfg.schedule
        pop = cfg.breeding.random(cfg.pop_size, cfg.dim, self.rng)
        perf, desc, valid = self._simulate(pop)
        tests: list[Test] = []
        f = self._objectives(perf, self.transfer.predict(desc), valid)
        for g in range(cfg.generations):
            ranking = nsga2.rank_population(f, pop, cfg.diversity)
            children = nsga2.offspring(pop, ranking, cfg.pop_size, cfg.breeding, self.rng)
            c_perf, c_desc, c_valid = self._simulate(children)
            pop = np.concatenate([pop, children])
            perf, desc, valid = (np.concatenate([perf, c_perf]), np.concatenate([desc, c_desc]),
                                 np.concatenate([valid, c_valid]))
            predicted = self.transfer.predict(desc)
            if schedule.due(g, len(tests)):
                i = self.choose(pop, perf, predicted, valid, self._objectives(perf, predicted, valid))
                if i is not None:
                    tests.append(self._test(len(tests), g, pop[i], perf[i], desc[i], predicted[i]))
                    if on_test is not None:
                        on_test(tests[-1])
                    predicted = self.transfer.predict(desc)
            f_all = self._objectives(perf, predicted, valid)
            keep = nsga2.select_survivors(f_all, cfg.pop_size, pop, cfg.diversity)
            pop, perf, desc, valid, f = pop[keep], perf[keep], desc[keep], valid[keep], f_all[keep]
            if progress is not None:
                progress(g + 1, {"tests": len(tests), "evaluations": self.evaluations})
        measured = [t.measured if np.isfinite(t.measured) else -np.inf for t in tests]
        if not tests or not np.isfinite(max(measured)):
            raise RuntimeError("no test on the robot gave a measurement")
        best = tests[int(np.argmax(measured))]
        return TResilienceResult(best.params.copy(), best.measured, tests, self.evaluations, cfg,
                                 time.perf_counter() - started)

    def _objectives(self, perf: np.ndarray, predicted: np.ndarray, valid: np.ndarray) -> np.ndarray:
        f = np.column_stack([perf, predicted])
        f[~valid] = -1e6  # invalid in the self-model: dominated by every valid controller
        return f

    def _test(self, index: int, generation: int, params: np.ndarray, simulated: float, descriptor: np.ndarray,
              predicted: float) -> Test:
        self._tested.add(params.tobytes())
        out: Outcome = self.robot(params)
        measured = out.forward if out.valid else math.nan
        gap = -abs(simulated - measured) if np.isfinite(measured) else math.nan
        self.transfer.add(Transfer(params.copy(), descriptor, np.array([simulated]), np.array([measured]), gap,
                                   generation, out))
        return Test(index, generation, params.copy(), float(simulated), float(measured), float(predicted),
                    float(out.duration))
