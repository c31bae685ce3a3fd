"""Recovery experiments: repeated IT&E runs on robots, their baselines, statistics and plots.

Nothing here knows which world the robots live in: a run gets a ``make_robot(seed)`` factory (a simulated
robot with damage and a reality gap, the emulated serial robot, hardware) and, for the baselines, a table of
scores per elite (``evaluate``). What the thesis reports per condition is the median and the 5th and 95th
percentiles over runs and maps; ``spread`` computes exactly that.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hal.robot import Robot
from learning.archive import Elites
from learning.ite import (
    Episode,
    OnTrial,
    Oracle,
    Recovery,
    RobotTrials,
    random_search,
    recover,
)
from learning.mboa import MBOAConfig
from learning.stats import spread
from learning.tasks import Task


def format_spread(values: Sequence[float], digits: int = 1) -> str:
    """``median [p5; p95]`` as the thesis writes it."""
    med, lo, hi = spread(values)
    if math.isnan(med):
        return "-"
    return f"{med:.{digits}f} [{lo:.{digits}f}; {hi:.{digits}f}]"


def recover_on_robot(robot: Robot, elites: Elites, task: Task, config: MBOAConfig | None = None,
                     seed: int = 0, settle: float = 1.0, on_trial: OnTrial | None = None,
                     episode: Episode | None = None, **options: Any) -> Recovery:
    """One IT&E recovery on ``robot`` (trials through its bus, clock and odometry), torque on first;
    ``options`` go to ``learning.ite.recover`` (``model``, ``refit``, ``prior``)."""
    trials = RobotTrials(robot, elites, task, settle=settle, episode=episode)
    robot.enable()  # servos boot limp on hardware and on the emulated robot
    return recover(trials, elites, task, config=config, seed=seed, on_trial=on_trial, **options)


def repeated_recoveries(make_robot: Callable[[int], Robot], elites: Elites, task: Task, runs: int,
                        seed: int = 0, config: MBOAConfig | None = None, settle: float = 1.0,
                        on_trial: Callable[[int, Any], None] | None = None,
                        episode: Episode | None = None, **options: Any) -> list[Recovery]:
    """``runs`` recoveries, run ``r`` on a fresh ``make_robot(seed + r)``, closed afterwards."""
    results = []
    for r in range(runs):
        with make_robot(seed + r) as robot:
            log = None if on_trial is None else (lambda rec, r=r: on_trial(r, rec))
            results.append(recover_on_robot(robot, elites, task, config, seed + r, settle, log, episode,
                                            **options))
    return results


@dataclass
class Comparison:
    """One scenario (a damaged robot, a map): IT&E and the baselines at IT&E's trial budget."""

    ite: Recovery
    random: Recovery
    zero_prior: Recovery
    oracle: Oracle
    episode_seconds: float
    extras: dict[str, Any] = field(default_factory=dict)

    def ratio(self, result: Recovery) -> float:
        """Recovered performance as a fraction of the oracle's (for scores that are positive)."""
        return result.best / self.oracle.best if self.oracle.best > 0 else math.nan

    def row(self) -> dict[str, Any]:
        return {
            "trials": self.ite.count, "seconds": self.ite.count * self.episode_seconds, "stopped": self.ite.stopped,
            "ite_best": self.ite.best, "oracle_best": self.oracle.best, "random_best": self.random.best,
            "zero_prior_best": self.zero_prior.best, "zero_prior_trials": self.zero_prior.count,
            "ite_ratio": self.ratio(self.ite), "random_ratio": self.ratio(self.random),
            "zero_prior_ratio": self.ratio(self.zero_prior), **self.extras,
        }


def compare_on_table(scores: np.ndarray, elites: Elites, task: Task, seed: int = 0,
                     config: MBOAConfig | None = None, episode_seconds: float | None = None) -> Comparison:
    """IT&E, random search and zero-prior BO on a table of every elite's score on the damaged robot.

    The table is what the oracle measures exhaustively; the baselines get IT&E's trial count as budget
    (zero-prior BO: the same cap, no alpha rule, so it spends exactly that many trials).
    """
    scores = np.asarray(scores, dtype=float)
    cfg = config or task.config
    seconds = task.duration if episode_seconds is None else episode_seconds

    def table(cell: int) -> float:
        return float(scores[cell])

    ite = recover(table, elites, task, config=cfg, seed=seed, episode_seconds=seconds)
    budget = ite.count
    rnd = random_search(table, elites, budget, seed=seed, episode_seconds=seconds)
    zero = recover(table, elites, task, config=cfg.with_(alpha=None, threshold=None, max_trials=budget),
                   prior="zero", seed=seed, episode_seconds=seconds)
    return Comparison(ite, rnd, zero, Oracle(scores), seconds)
