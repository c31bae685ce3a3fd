"""Intelligent Trial and Error on any ``hal.Robot``: trials, the recovery loop and its baselines.

A **trial** runs one elite's controller on the robot for the task's episode length, measures the task's score
from the robot's odometry (forward displacement for the hexapod; minus the end-effector distance to the target for
the arm), then brings the robot back to its neutral pose and lets it settle. Because a trial only talks to the
``Robot`` (bus, clock, odometry), the same code runs on the simulator, on the emulated serial robot and on
hardware.

The **recovery loop** (``recover``) is M-BOA (``learning.mboa``) with the map as prior, one trial per iteration,
logging each trial (cell, predicted, measured, elapsed). The baselines it is compared with share the same
``evaluate(cell) -> score`` shape: ``random_search`` over the map's elites, ``recover(..., prior="zero")`` (BO
without the map), and ``oracle`` (every elite measured on the damaged robot).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from controllers.episode import Episode, run_trial
from hal.robot import Robot
from learning.archive import Elites
from learning.gp import GaussianProcess, MapMean, ZeroMean
from learning.mboa import MBOA, MBOAConfig, Step
from learning.tasks import Task

# --- trials on a robot ----------------------------------------------------------------------------


@dataclass(frozen=True)
class TrialResult:
    """One trial as IT&E scores it: the score, the robot time it took (settle + episode) and the wall time."""

    score: float
    robot_seconds: float
    wall_seconds: float
    outcome: np.ndarray | None = None  # the measured state of a state-based task (e.g. end-effector position)
    righted: bool = False  # the robot lay turned over and was set back on its feet first (``run_trial``)


class RobotTrials:
    """``evaluate(cell)`` on a ``Robot``: settle at the neutral pose, run the elite, score what the robot measured.

    Each trial is ``controllers.run_trial``: ``settle`` robot seconds at ``neutral`` (zeros: the calibrated
    neutral pose), then the task's episode with the odometry reset at its start, so the score is measured in
    the robot's current frame. ``episode(robot, controller, duration, period)`` defaults to
    ``controllers.run_episode`` and returns a trajectory the task scores. A simulated robot that turned over
    is set back on its feet before the next trial unless ``right_capsized`` is False.
    """

    def __init__(self, robot: Robot, elites: Elites, task: Task, settle: float = 1.0,
                 neutral: np.ndarray | None = None, episode: Episode | None = None, right_capsized: bool = True):
        task.check_robot(robot)
        self.robot = robot
        self.elites = elites
        self.task = task
        self.settle = settle
        self.neutral = neutral
        self._episode = episode
        self.right_capsized = right_capsized
        self.results: list[TrialResult] = []

    def __call__(self, cell: int) -> TrialResult:
        controller = self.task.controller(self.elites.params[cell])
        trial = run_trial(self.robot, controller, self.task.duration, self.task.period, self.settle, self.neutral,
                          self._episode, self.right_capsized)
        result = TrialResult(self.task.score(trial.trajectory), trial.robot_seconds, trial.wall_seconds,
                             self.task.outcome(trial.trajectory), trial.righted)
        self.results.append(result)
        return result


# --- the recovery loop ----------------------------------------------------------------------------


@dataclass
class TrialRecord:
    """One line of the recovery log."""

    trial: int
    cell: int
    predicted: float
    std: float
    measured: float | None
    elapsed: float  # robot seconds of this trial (episode + return to neutral + settle)
    wall: float  # wall-clock seconds
    righted: bool = False  # the robot lay turned over and was set back on its feet first


@dataclass
class Recovery:
    """What a recovery did: every trial, the behaviour it returns, and why it stopped."""

    method: str
    trials: list[TrialRecord] = field(default_factory=list)
    best_cell: int | None = None
    best: float = -math.inf
    stopped: str = ""

    @property
    def count(self) -> int:
        return len(self.trials)

    @property
    def robot_seconds(self) -> float:
        return float(sum(t.elapsed for t in self.trials))

    def summary(self) -> dict[str, Any]:
        """The JSON document of a run: ``trials`` is the count; the log is under ``log``."""
        return {"method": self.method, "trials": self.count, "best": self.best, "best_cell": self.best_cell,
                "stopped": self.stopped, "robot_seconds": self.robot_seconds,
                "log": [asdict(t) for t in self.trials]}


Evaluate = Callable[[int], "float | TrialResult"]
OnTrial = Callable[[TrialRecord], None]


def measure(evaluate: Evaluate, cell: int, episode_seconds: float | None = None) -> TrialResult:
    """Run one trial; a plain score (a batched simulator, a table) is timed here and counted as
    ``episode_seconds`` of robot time."""
    wall = time.perf_counter()
    value = evaluate(cell)
    if isinstance(value, TrialResult):
        return value
    robot = math.nan if episode_seconds is None else episode_seconds
    return TrialResult(float(value), robot, time.perf_counter() - wall)


def _log(result: Recovery, step: Step, trial: TrialResult, on_trial: OnTrial | None) -> None:
    record = TrialRecord(len(result.trials) + 1, step.cell, step.predicted, step.std, step.measured,
                         trial.robot_seconds, trial.wall_seconds, trial.righted)
    result.trials.append(record)
    if on_trial is not None:
        on_trial(record)


def recover(evaluate: Evaluate, elites: Elites, task: Task | None = None, config: MBOAConfig | None = None,
            prior: str | np.ndarray = "map", seed: int = 0, on_trial: OnTrial | None = None,
            episode_seconds: float | None = None, model: str = "score",
            refit: Callable[[GaussianProcess], object] | None = None) -> Recovery:
    """IT&E: M-BOA over the map's elites until its stopping rule fires; returns the best tested behaviour.

    ``prior`` is ``"map"`` (the task's prior from the map: IT&E), ``"zero"`` (plain BO, the baseline) or an
    array of prior scores. ``config`` defaults to the task's thesis values. ``episode_seconds`` is the robot
    time counted per trial when ``evaluate`` returns a bare score. ``model="state"`` makes the GP learn the
    task's state (its ``outcome``, e.g. the end-effector position, with the map's prediction of it as prior)
    and score it with the task's aggregator (spec 7.1); ``refit`` re-learns hyperparameters after each trial
    (e.g. ``learning.mboa.learned_prior()``, spec 7.3).
    """
    mboa, method = build_mboa(elites, task, config, prior, seed, model, refit)
    return search(mboa, evaluate, method, model, episode_seconds, on_trial)


def build_mboa(elites: Elites, task: Task | None = None, config: MBOAConfig | None = None,
               prior: str | np.ndarray = "map", seed: int = 0, model: str = "score",
               refit: Callable[[GaussianProcess], object] | None = None) -> tuple[MBOA, str]:
    """The M-BOA of ``recover`` (same arguments) and the name of the method it runs."""
    if model not in ("score", "state"):
        raise ValueError(f"model must be 'score' or 'state', got {model!r}")
    if config is None:
        if task is None or task.config is None:
            raise ValueError("recover needs a config, or a task that has one")
        config = task.config
    if isinstance(prior, str):
        if prior not in ("map", "zero"):
            raise ValueError(f"prior must be 'map', 'zero' or an array, got {prior!r}")
        if prior == "map" and task is None:
            raise ValueError("a map prior needs the task that scores the map")
        method = "it&e" if prior == "map" else "bo-zero-prior"
    else:
        method = "bo-custom-prior"
    if model == "state":
        if task is None or task.outcome_prior(elites) is None:
            raise ValueError("a state model needs a task with an outcome prior (e.g. Reach)")
        states = np.asarray(task.outcome_prior(elites), dtype=float)
        mean: Any = ZeroMean(states.shape[1]) if prior == "zero" else MapMean(elites.descriptors, states)
        mboa = MBOA.from_config(config, elites.descriptors, mean, aggregator=task.aggregator(), seed=seed,
                                refit=refit)
        return mboa, method + "-state"
    if isinstance(prior, str):
        values = None if prior == "zero" else task.prior(elites)  # type: ignore[union-attr]
    else:
        values = np.asarray(prior, dtype=float)
    return MBOA.from_config(config, elites.descriptors, values, seed=seed, refit=refit), method


def search(mboa: MBOA, evaluate: Evaluate, method: str, model: str = "score",
           episode_seconds: float | None = None, on_trial: OnTrial | None = None) -> Recovery:
    """Run ``mboa`` on the robot's trials until it stops; what the GP is told is the trial's score, or its
    outcome with ``model="state"``."""
    result = Recovery(method)
    trials: list[TrialResult] = []

    def run_trial(cell: int) -> float | np.ndarray | None:
        trials.append(measure(evaluate, cell, episode_seconds))
        return trials[-1].score if model == "score" else trials[-1].outcome

    reason = mboa.run(run_trial, on_step=lambda step: _log(result, step, trials[-1], on_trial))
    best = mboa.best
    result.best_cell = None if best is None else best.cell
    result.best = mboa.best_score
    result.stopped = reason
    return result


def recover_sequence(evaluate_for: Callable[[Task], Evaluate], elites: Elites, tasks: Sequence[Task],
                     keep_data: bool = True, config: MBOAConfig | None = None, prior: str | np.ndarray = "map",
                     seed: int = 0, on_trial: Callable[[int, TrialRecord], None] | None = None,
                     episode_seconds: float | None = None, model: str = "state",
                     refit: Callable[[GaussianProcess], object] | None = None,
                     on_task: Callable[[int, Recovery], None] | None = None) -> list[Recovery]:
    """One recovery per task on the same robot, in order (e.g. successive targets of the arm, spec 7.1).

    With ``keep_data`` the state model goes from task to task (``MBOA.retarget``): what the trials measured
    describes the robot, so each task starts from the corrected model. Without it every task starts from the
    map (``recover`` per task). ``evaluate_for(task)`` gives that task's trials; ``on_trial(task index,
    record)`` follows the trials and ``on_task(task index, recovery)`` the tasks.
    """
    if keep_data and model != "state":
        raise ValueError("data describe the robot only with the state model: keep_data needs model='state'")
    results: list[Recovery] = []
    mboa: MBOA | None = None
    for index, task in enumerate(tasks):
        if mboa is not None and keep_data:
            mboa.retarget(task.aggregator())
        else:
            mboa, method = build_mboa(elites, task, config, prior, seed + index, model, refit)
        log = None if on_trial is None else (lambda record, i=index: on_trial(i, record))
        results.append(search(mboa, evaluate_for(task), method, model, episode_seconds, log))
        if on_task is not None:
            on_task(index, results[-1])
    return results


def random_search(evaluate: Evaluate, elites: Elites, budget: int, seed: int = 0,
                  on_trial: OnTrial | None = None, episode_seconds: float | None = None) -> Recovery:
    """Baseline: ``budget`` elites drawn uniformly without replacement; returns the best measured one."""
    rng = np.random.default_rng(seed)
    cells = rng.choice(len(elites), size=min(budget, len(elites)), replace=False)
    return try_cells(evaluate, cells, "random", on_trial, episode_seconds)


def try_cells(evaluate: Evaluate, cells: Sequence[int], method: str, on_trial: OnTrial | None = None,
              episode_seconds: float | None = None) -> Recovery:
    """Trials of the given elites in order, no learning: the best measured one (the baselines' loop; one
    cell, the map's best, is the "no adaptation" baseline)."""
    result = Recovery(method)
    for cell in cells:
        trial = measure(evaluate, int(cell), episode_seconds)
        measured = trial.score if math.isfinite(trial.score) else None
        _log(result, Step(int(cell), math.nan, math.nan, math.nan, measured), trial, on_trial)
        if measured is not None and measured > result.best:
            result.best, result.best_cell = measured, int(cell)
    result.stopped = f"budget: {result.count} trials"
    return result


@dataclass(frozen=True)
class Oracle:
    """Every elite measured on the damaged robot: the best the map could possibly offer."""

    scores: np.ndarray  # (N,), NaN where the trial measured nothing

    @property
    def best_cell(self) -> int:
        return int(np.nanargmax(self.scores))

    @property
    def best(self) -> float:
        return float(np.nanmax(self.scores))


def oracle(evaluate_all: Callable[[np.ndarray], np.ndarray] | Evaluate, elites: Elites,
           batched: bool = False) -> Oracle:
    """Measure every elite; ``batched`` when ``evaluate_all`` takes all cell indices at once (batch simulator)."""
    cells = np.arange(len(elites))
    if batched:
        scores = np.asarray(evaluate_all(cells), dtype=float)  # type: ignore[arg-type]
    else:
        scores = np.array([measure(evaluate_all, int(c)).score for c in cells])  # type: ignore[arg-type]
    return Oracle(scores)
