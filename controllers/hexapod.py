"""The two periodic open-loop hexapod controllers of the original work (spec 2.1 and 2.2).

Both are pure functions of (parameters, time): ``ctrl(t)`` gives the 18 joint targets (rad, in
``hal.layouts.HEXAPOD_JOINTS`` order) and ``trajectory(times)`` the whole target array at once, which
the batched simulator precomputes. Joint 2 (knee) positive presses the foot down; joint 3 (ankle) is
driven with the opposite sign so that the tibia keeps its attitude (see ``sim.hexapod``). The signal of
spec 2.1 is ``controllers.periodic``'s, shared with the legged robots' controller (``controllers.legged``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterable

import numpy as np

from controllers.periodic import SAMPLES_PER_PERIOD, check_params, periodic_signal, sample_index
from hal.layouts import HEXAPOD_LEGS

HIP_AMPLITUDE = math.pi / 8
LEG_AMPLITUDE = math.pi / 4

# Reference "handmade" tripod gait, per leg (a0, p0, d0, a1, p1, d1): legs {0, 2, 4} and {1, 3, 5}
# alternate; left and right hips run in antiphase because their yaw axes point the same way (+z).
TRIPOD_PARAMS = np.array([
    1, 0, 0.5, 0.25, 0.25, 0.5,
    1, 0.5, 0.5, 0.25, 0.75, 0.5,
    1, 0, 0.5, 0.25, 0.25, 0.5,
    1, 0, 0.5, 0.25, 0.75, 0.5,
    1, 0.5, 0.5, 0.25, 0.25, 0.5,
    1, 0, 0.5, 0.25, 0.75, 0.5,
], dtype=float)


def _legs_mask(missing_legs: Iterable[int]) -> np.ndarray:
    present = np.ones(HEXAPOD_LEGS, dtype=bool)
    for leg in missing_legs:
        if not 0 <= leg < HEXAPOD_LEGS:
            raise ValueError(f"leg must be 0..{HEXAPOD_LEGS - 1}, got {leg}")
        present[leg] = False
    return present


class HexapodController(ABC):
    """Shared behaviour: 18 targets per time, legs listed in ``missing_legs`` held at 0 (not driven).

    ``batch_trajectory`` computes many parameter vectors at once with element-wise arithmetic only, so
    a row's targets are bit-identical whether it is computed alone or in any batch.
    """

    n_params: int = 0
    n_joints = 3 * HEXAPOD_LEGS
    period = 1.0

    def __init__(self, params: np.ndarray | Iterable[float], missing_legs: Iterable[int] = ()):
        self.params = check_params(np.ravel(params), self.n_params, type(self).__name__)[0]
        self.missing_legs = tuple(sorted(set(missing_legs)))
        self.present = _legs_mask(self.missing_legs)

    @classmethod
    @abstractmethod
    def _leg_targets(cls, params: np.ndarray, times: np.ndarray) -> np.ndarray:
        """(N, T, 6, 2): hip and knee target per leg for parameter rows (N, P) (the ankle is minus the knee)."""

    @classmethod
    def batch_trajectory(cls, params: np.ndarray, times: np.ndarray | Iterable[float],
                         missing_legs: Iterable[int] = ()) -> np.ndarray:
        """Joint targets (N, T, 18) for parameter rows (N, P) at the given times (s)."""
        p = check_params(params, cls.n_params, cls.__name__)
        t = np.atleast_1d(np.asarray(times, dtype=float))
        hk = cls._leg_targets(p, t)
        out = np.empty((p.shape[0], t.size, HEXAPOD_LEGS, 3))
        out[..., 0] = hk[..., 0]
        out[..., 1] = hk[..., 1]
        out[..., 2] = -hk[..., 1]
        out[:, :, ~_legs_mask(missing_legs), :] = 0.0
        return out.reshape(p.shape[0], t.size, 3 * HEXAPOD_LEGS)

    def trajectory(self, times: np.ndarray | Iterable[float]) -> np.ndarray:
        """Joint targets (T, 18) at the given times (s)."""
        return self.batch_trajectory(self.params[None], times, self.missing_legs)[0]

    def __call__(self, t: float) -> np.ndarray:
        return self.trajectory([t])[0]

    def __repr__(self) -> str:
        return f"{type(self).__name__}({np.array2string(self.params, precision=3, separator=', ')})"


class Hexapod36(HexapodController):
    """Spec 2.1: per leg (a0, p0, d0) for the hip and (a1, p1, d1) for knee and ankle, 100-sample signals."""

    n_params = 36

    @staticmethod
    def samples(params: np.ndarray) -> np.ndarray:
        """(N, 6, 2, 100): one period of the hip and knee targets (rad) of each leg."""
        p = np.asarray(params, dtype=float).reshape(-1, HEXAPOD_LEGS, 2, 3)
        out = periodic_signal(p[..., 0], p[..., 1], p[..., 2])
        out[:, :, 0] *= HIP_AMPLITUDE
        out[:, :, 1] *= LEG_AMPLITUDE
        return out

    @classmethod
    def _leg_targets(cls, params: np.ndarray, times: np.ndarray) -> np.ndarray:
        return np.moveaxis(cls.samples(params)[..., sample_index(times)], -1, 1)


class Hexapod24(HexapodController):
    """Spec 2.2: per leg (alpha1, phi1, alpha2, phi2); gamma = alpha tanh(4 sin(2 pi (t + phi)))."""

    n_params = 24

    @classmethod
    def _leg_targets(cls, params: np.ndarray, times: np.ndarray) -> np.ndarray:
        p = params.reshape(-1, 1, HEXAPOD_LEGS, 2, 2)
        phase = times[None, :, None, None] + p[..., 1]
        gamma = p[..., 0] * np.tanh(4 * np.sin(2 * np.pi * phase))
        return gamma * np.array([HIP_AMPLITUDE, LEG_AMPLITUDE])


def tripod() -> Hexapod36:
    """The reference tripod gait."""
    return Hexapod36(TRIPOD_PARAMS)


__all__ = [
    "HIP_AMPLITUDE", "LEG_AMPLITUDE", "SAMPLES_PER_PERIOD", "TRIPOD_PARAMS", "Hexapod24", "Hexapod36",
    "HexapodController", "periodic_signal", "sample_index", "tripod",
]
