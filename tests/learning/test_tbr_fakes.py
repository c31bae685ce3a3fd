"""An analytic stand-in for the batched hexapod simulator and a reality-gap robot, for fast tests.

Each controller drives the body along a circle: speed and turn rate come from the 24 parameters, the
final heading follows the circle plus an offset some parameters add (so orientation can be improved),
and each leg touches the ground for longer the larger its knee amplitude. The robot that
is "not the simulator" lands short by an amount proportional to how long leg 0 touches the ground:
a gap a linear model on the contact matrix can learn.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from learning.transferability import Outcome

DURATION = 3.0
STEPS = 100


@dataclass
class Batch:
    forward: np.ndarray
    endpoint: np.ndarray
    endpoint_yaw: np.ndarray
    contacts: np.ndarray
    valid: np.ndarray


def motion(params: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = np.atleast_2d(params).reshape(-1, 6, 4)
    a1, f1, a2, f2 = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    drive = a1 * a2 * np.cos(2 * np.pi * (f1 - f2))  # per leg, in [-1, 1]
    speed = 0.25 * drive.sum(axis=1) / 3.0  # m/s
    turn = 0.5 * (drive[:, :3].sum(axis=1) - drive[:, 3:].sum(axis=1)) / 3.0  # rad/s
    offset = 2.0 * (a1[:, 0] - a1[:, 5]) * (f1[:, 2] - 0.5)  # heading error the search can remove
    return speed, turn, offset


def contacts(params: np.ndarray) -> np.ndarray:
    p = np.atleast_2d(params).reshape(-1, 6, 4)
    t = np.arange(STEPS) * 0.03
    # the larger the knee amplitude, the longer the foot stays down (duty factor 0 to 1)
    return np.sin(2 * np.pi * (t[None, None, :] + p[..., 3:4])) > 1 - 2 * p[..., 2:3]


def arc(speed: np.ndarray, turn: np.ndarray, duration: float = DURATION) -> np.ndarray:
    th = turn * duration
    small = np.abs(turn) < 1e-9
    safe = np.where(small, 1.0, turn)
    x = np.where(small, speed * duration, speed / safe * np.sin(th))
    y = np.where(small, 0.0, speed / safe * (1 - np.cos(th)))
    return np.column_stack([x, y])


class FakeEndpointSim:
    """``evaluate(params) -> Batch`` like ``sim.BatchSimulator(duration=3.0)``; counts evaluations."""

    def __init__(self) -> None:
        self.evaluations = 0

    def evaluate(self, params: np.ndarray) -> Batch:
        params = np.atleast_2d(params)
        self.evaluations += len(params)
        speed, turn, offset = motion(params)
        end = arc(speed, turn)
        yaw = turn * DURATION + offset
        valid = ~((params[:, 0] > 0.97) & (params[:, 2] > 0.97))  # a "dead" corner of the space
        return Batch(end[:, 0], end, yaw, contacts(params), valid)


class FakeGapRobot:
    """The reality-gap robot: simulated endpoint shortened by leg 0's duty factor."""

    def __init__(self, gap: float = 0.25) -> None:
        self.gap = gap
        self.runs = 0
        self._sim = FakeEndpointSim()

    def error_of(self, params: np.ndarray) -> np.ndarray:
        return self.gap * contacts(params)[:, 0].mean(axis=1)

    def __call__(self, params: np.ndarray) -> Outcome:
        self.runs += 1
        b = self._sim.evaluate(params[None])
        end = b.endpoint[0] - np.array([self.error_of(params[None])[0], 0.0])
        return Outcome(end, float(b.endpoint_yaw[0]), DURATION)


class FakeDamagedRobot:
    """A damaged robot: leg 0 drags, so the more it touches the ground the less the body advances."""

    def __init__(self, drag: float = 1.2) -> None:
        self.drag = drag
        self.runs = 0
        self._sim = FakeEndpointSim()

    def forward(self, params: np.ndarray) -> np.ndarray:
        b = self._sim.evaluate(np.atleast_2d(params))
        return b.endpoint[:, 0] - self.drag * contacts(params)[:, 0].mean(axis=1)

    def __call__(self, params: np.ndarray) -> Outcome:
        self.runs += 1
        return Outcome(np.array([self.forward(params)[0], 0.0]), 0.0, DURATION)
