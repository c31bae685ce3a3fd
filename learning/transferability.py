"""The transferability approach (Koos, Mouret and Doncieux 2013): learn, from a few runs on a robot that
is not the simulator, which simulated behaviours are reproduced there.

Pieces, each swappable:

- ``contact_descriptor``: des(c), the Boolean foot-contact matrix (legs x time steps) flattened (thesis
  3.2.2.4);
- a ``TransferabilityModel`` mapping descriptors to a transferability score: ``NuSVRModel`` (nu-SVR, linear
  kernel, libsvm defaults, as the thesis) or ``GPModel`` (the project's Gaussian process);
- ``TransferSchedule``: when a transfer is due (every T generations, within an optional budget);
- ``Transferability``: the tested controllers, their measured scores and the refitted model;
- ``RobotEpisodes``: one transfer = one HAL episode of a controller on any ``hal.Robot`` (the reality-gap
  simulated robot, the emulated serial robot, real hardware), returning the measured endpoint and yaw.

Scores follow the thesis sign: transferability = -distance (higher is better, 0 is perfect).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from controllers.episode import DEFAULT_PERIOD, run_trial
from hal.robot import Robot

# --- descriptors -----------------------------------------------------------------------------------


def contact_descriptor(contacts: np.ndarray) -> np.ndarray:
    """(N, legs, T) Boolean contacts -> (N, legs * T) floats in {0, 1}, leg-major (thesis des(c))."""
    c = np.asarray(contacts)
    if c.ndim == 2:
        c = c[None]
    if c.ndim != 3:
        raise ValueError(f"contacts must be (N, legs, T), got shape {c.shape}")
    return c.reshape(len(c), -1).astype(float)


# --- regression models -----------------------------------------------------------------------------


class TransferabilityModel(ABC):
    """Regression from behaviour descriptors to transferability; predicts a constant before it has data."""

    def __init__(self) -> None:
        self._constant: float | None = 0.0
        self.n_samples = 0

    def fit(self, x: np.ndarray, y: np.ndarray) -> TransferabilityModel:
        """Refit on all the data (x (n, d), y (n,)); with fewer than two distinct targets, predict their mean."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        y = np.asarray(y, dtype=float).ravel()
        self.n_samples = len(y)
        if len(y) == 0:
            self._constant = 0.0
        elif len(y) < 2 or np.ptp(y) == 0:
            self._constant = float(y.mean())
        else:
            self._constant = None
            self._fit(x, y)
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Predicted transferability of each row of ``x``."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if self._constant is not None:
            return np.full(len(x), self._constant)
        return np.asarray(self._predict(x), dtype=float).ravel()

    @abstractmethod
    def _fit(self, x: np.ndarray, y: np.ndarray) -> None:
        """Fit on at least two samples with distinct targets."""

    @abstractmethod
    def _predict(self, x: np.ndarray) -> np.ndarray:
        """Predict after ``_fit``."""


class NuSVRModel(TransferabilityModel):
    """nu-SVR with a linear kernel; libsvm's defaults (nu = 0.5, C = 1), as the thesis used them."""

    def __init__(self, nu: float = 0.5, c: float = 1.0, kernel: str = "linear"):
        super().__init__()
        self.nu, self.c, self.kernel = nu, c, kernel
        self._svr: Any = None

    def _fit(self, x: np.ndarray, y: np.ndarray) -> None:
        from sklearn.svm import NuSVR  # import cost paid only by runs that fit a model

        self._svr = NuSVR(nu=self.nu, C=self.c, kernel=self.kernel).fit(x, y)

    def _predict(self, x: np.ndarray) -> np.ndarray:
        return self._svr.predict(x)


class GPModel(TransferabilityModel):
    """Gaussian-process alternative: posterior mean of ``learning.gp.GaussianProcess`` with an SE kernel.

    The prior mean is the mean measured score and the signal variance the scores' variance; the length
    scale defaults to the median distance between training descriptors (for 600-dimensional contact
    vectors no fixed value fits every gait family). ``noise`` is relative to the signal variance.
    """

    def __init__(self, length_scale: float | None = None, noise: float = 0.1):
        super().__init__()
        self.length_scale, self.noise = length_scale, noise
        self._gp: Any = None

    def _fit(self, x: np.ndarray, y: np.ndarray) -> None:
        from learning.gp import ConstantMean, GaussianProcess, SquaredExponential

        scale = self.length_scale
        if scale is None:
            d = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(axis=2))
            off = d[np.triu_indices(len(x), 1)]
            scale = float(np.median(off[off > 0])) if np.any(off > 0) else 1.0
        variance = max(float(np.var(y)), 1e-9)
        kernel = SquaredExponential(length_scale=scale, variance=variance)
        self._gp = GaussianProcess(kernel, noise=self.noise * variance, mean=ConstantMean(float(y.mean())))
        self._gp.fit(x, y)

    def _predict(self, x: np.ndarray) -> np.ndarray:
        mean, _ = self._gp.predict(x)
        return np.asarray(mean).reshape(len(x), -1)[:, 0]


MODELS: dict[str, Callable[[], TransferabilityModel]] = {"svr": NuSVRModel, "gp": GPModel}


def make_model(name: str) -> TransferabilityModel:
    """A fresh model by name (``svr`` or ``gp``)."""
    try:
        return MODELS[name]()
    except KeyError:
        raise ValueError(f"unknown transferability model {name!r}; choose one of {sorted(MODELS)}") from None


# --- schedule ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TransferSchedule:
    """A transfer at every generation ``g`` with ``g % every == offset``, while fewer than ``budget`` ran.

    The thesis runs one transfer every 50 generations (60 transfers over 3,000 generations).
    """

    every: int = 50
    budget: int | None = None
    offset: int = 0

    def __post_init__(self) -> None:
        if self.every < 1:
            raise ValueError(f"transfer period must be >= 1 generation, got {self.every}")

    def due(self, generation: int, done: int) -> bool:
        within = self.budget is None or done < self.budget
        return within and generation % self.every == self.offset % self.every

    @classmethod
    def spread(cls, budget: int, generations: int) -> TransferSchedule:
        """``budget`` transfers spread evenly over ``generations`` (the last one at the last generation)."""
        every = max(1, generations // max(1, budget))
        return cls(every=every, budget=budget, offset=every - 1)

    def total(self, generations: int) -> int:
        """How many transfers a run of ``generations`` generations makes."""
        n = sum(1 for g in range(generations) if g % self.every == self.offset % self.every)
        return n if self.budget is None else min(n, self.budget)


# --- transfers ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Outcome:
    """What a robot measured for one controller: displacement and yaw in the start frame."""

    endpoint: np.ndarray  # (2,) m, (dx, dy) in the start frame
    yaw: float  # rad, final heading relative to the start
    duration: float  # s actually run
    valid: bool = True

    @property
    def forward(self) -> float:
        return float(self.endpoint[0])


class RealRobot(Protocol):
    """Anything that runs one controller and measures where it went (the transfer target)."""

    def __call__(self, params: np.ndarray) -> Outcome: ...


class RobotEpisodes:
    """Transfers as HAL episodes: build the controller, run it on a ``hal.Robot``, read the odometry.

    ``robot`` is a ``hal.Robot`` reused across episodes (hardware: an operator puts it back at the start),
    or a factory returning a fresh one each time (simulated robots; it is closed after the episode).
    Torque is enabled before every episode (real and emulated servos boot limp); a reused robot first
    holds its neutral pose for ``settle`` seconds (default 1 s, as IT&E's trials), a fresh one starts at
    once (default 0 s) from the pose the batched simulator starts from.
    ``episode(robot, controller, duration, period)`` defaults to ``controllers.run_episode`` and must
    return an object with ``poses`` (T, 3): x, y, yaw relative to the odometry origin.
    """

    def __init__(self, robot: Any, controller: Callable[[np.ndarray], Any], duration: float = 3.0,
                 period: float = DEFAULT_PERIOD, episode: Callable[..., Any] | None = None,
                 settle: float | None = None):
        self.robot = robot
        self.controller = controller
        self.duration = duration
        self.period = period
        self._episode = episode
        self.fresh = not isinstance(robot, Robot)
        self.settle = (0.0 if self.fresh else 1.0) if settle is None else float(settle)
        self.count = 0

    def __call__(self, params: np.ndarray) -> Outcome:
        robot = self.robot() if self.fresh else self.robot
        try:
            robot.enable()
            trial = run_trial(robot, self.controller(np.asarray(params, dtype=float)), self.duration, self.period,
                              self.settle, episode=self._episode)
        finally:
            if self.fresh:
                robot.close()
        self.count += 1
        return outcome_from_poses(np.asarray(trial.trajectory.poses, dtype=float), self.duration)


def outcome_from_poses(poses: np.ndarray, duration: float) -> Outcome:
    """Endpoint and yaw of a pose track, expressed in the frame of its first pose."""
    if len(poses) == 0 or not np.all(np.isfinite(poses)):
        return Outcome(np.full(2, np.nan), math.nan, duration, valid=False)
    x0, y0, th0 = poses[0]
    dx, dy = poses[-1, 0] - x0, poses[-1, 1] - y0
    c, s = math.cos(th0), math.sin(th0)
    end = np.array([c * dx + s * dy, -s * dx + c * dy])
    yaw = math.atan2(math.sin(poses[-1, 2] - th0), math.cos(poses[-1, 2] - th0))
    return Outcome(end, yaw, duration)


@dataclass
class Transfer:
    """One transfer: what was run, what simulation predicted and what the robot did."""

    params: np.ndarray
    descriptor: np.ndarray
    simulated: np.ndarray  # endpoint (2,) or performance (1,) in simulation
    measured: np.ndarray  # the same on the robot
    score: float  # transferability = -|simulated - measured|
    generation: int
    outcome: Outcome | None = None


@dataclass
class Transferability:
    """The transfer data set and the regression refitted after every transfer."""

    model: TransferabilityModel = field(default_factory=NuSVRModel)
    transfers: list[Transfer] = field(default_factory=list)

    def add(self, transfer: Transfer) -> None:
        """Record a transfer and refit; transfers whose measurement failed are kept but not learned from."""
        self.transfers.append(transfer)
        ok = [t for t in self.transfers if np.isfinite(t.score)]
        if ok:
            self.model.fit(np.array([t.descriptor for t in ok]), np.array([t.score for t in ok]))

    def predict(self, descriptors: np.ndarray) -> np.ndarray:
        return self.model.predict(descriptors)

    @property
    def count(self) -> int:
        return len(self.transfers)

    def scores(self) -> np.ndarray:
        return np.array([t.score for t in self.transfers])


def transferability_score(simulated: np.ndarray, measured: np.ndarray) -> float:
    """-|simulated - measured| (Euclidean; thesis eq. 3.5), or NaN when the robot measured nothing."""
    d = np.asarray(simulated, dtype=float) - np.asarray(measured, dtype=float)
    return -float(np.linalg.norm(d)) if np.all(np.isfinite(d)) else math.nan
