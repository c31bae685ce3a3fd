"""The arm's posture controller (spec 2.3): eight numbers in [0, 1] -> a fixed posture it holds."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from hal.layouts import ARM_JOINT_COUNT


def arm_angles(params: np.ndarray) -> np.ndarray:
    """Map parameters in [0, 1] to joint angles pi (a - 0.5) (any leading batch shape)."""
    return math.pi * (np.asarray(params, dtype=float) - 0.5)


class ArmPosture:
    """Constant joint targets: the arm moves to ``angles`` and holds them."""

    n_params = ARM_JOINT_COUNT
    n_joints = ARM_JOINT_COUNT

    def __init__(self, params: np.ndarray | Iterable[float]):
        p = np.asarray(params, dtype=float).reshape(-1)
        if p.size != ARM_JOINT_COUNT or not np.all(np.isfinite(p)) or p.min() < 0 or p.max() > 1:
            raise ValueError(f"ArmPosture takes {ARM_JOINT_COUNT} parameters in [0, 1]")
        self.params = p
        self.angles = arm_angles(p)

    def trajectory(self, times: np.ndarray | Iterable[float]) -> np.ndarray:
        t = np.atleast_1d(np.asarray(times, dtype=float))
        return np.broadcast_to(self.angles, (t.size, ARM_JOINT_COUNT)).copy()

    def __call__(self, t: float) -> np.ndarray:
        return self.angles.copy()
