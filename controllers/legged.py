"""The periodic controller of spec 2.1 for any legged robot: N legs of any number of joints, from its
description's ``[[legs]]``.

Every leg joint gets its own (amplitude, phase, duty cycle) in [0, 1], legs in the description's order and
joints from the hip out, so a robot of J leg joints takes 3 J parameters. Joint ``j`` follows
``centre_j + half_range_j * signal(a, p, d)``: the middle of its limits plus the spec's smoothed square
wave (``controllers.periodic``) scaled to half its range, so an amplitude of 1 sweeps the whole range.
Joints no leg names hold their centre; the joints of missing legs are held at 0 (not driven), as the
hexapod's are. On the hexapod's description (limits +-pi/8 and +-pi/4) a joint's signal is exactly the
36-parameter controller's for the same (a, p, d).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from controllers.periodic import check_params, periodic_signal, sample_index
from hal.description import RobotDescription


class PeriodicGait:
    """The controller family of one robot: ``batch_trajectory`` for many parameter rows at once (the
    batched simulator), ``gait(params)`` the controller of one row (a HAL trial)."""

    name = "periodic"
    period = 1.0

    def __init__(self, joint_names: Sequence[str], legs: Sequence[Sequence[int]], lower: np.ndarray,
                 upper: np.ndarray, leg_names: Sequence[str] | None = None):
        self.joint_names = tuple(joint_names)
        self.legs = tuple(tuple(int(j) for j in leg) for leg in legs)
        self.leg_names = tuple(leg_names) if leg_names is not None else tuple(f"leg{i}" for i in range(len(legs)))
        self.driven = np.array([j for leg in self.legs for j in leg], dtype=int)
        lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        self.centre = (lower + upper) / 2
        self.half_range = (upper - lower) / 2
        self.n_joints = len(self.joint_names)
        self.n_params = 3 * len(self.driven)

    @classmethod
    def from_description(cls, description: RobotDescription) -> PeriodicGait:
        index = {name: i for i, name in enumerate(description.joint_names)}
        return cls(description.joint_names, [[index[j] for j in leg.joints] for leg in description.legs],
                   description.lower, description.upper, [leg.name for leg in description.legs])

    def _present(self, missing_legs: Iterable[int]) -> np.ndarray:
        """(n_joints,) bool: False for the joints of ``missing_legs``."""
        present = np.ones(self.n_joints, dtype=bool)
        for leg in missing_legs:
            if not 0 <= leg < len(self.legs):
                raise ValueError(f"leg must be 0..{len(self.legs) - 1}, got {leg}")
            present[list(self.legs[leg])] = False
        return present

    def samples(self, params: np.ndarray) -> np.ndarray:
        """(N, J, 100): one period of every leg joint's target (rad), J the leg joints in parameter order."""
        p = np.asarray(params, dtype=float).reshape(-1, len(self.driven), 3)
        signal = periodic_signal(p[..., 0], p[..., 1], p[..., 2])
        return self.centre[self.driven, None] + self.half_range[self.driven, None] * signal

    def batch_trajectory(self, params: np.ndarray, times: np.ndarray | Iterable[float],
                         missing_legs: Iterable[int] = ()) -> np.ndarray:
        """Joint targets (N, T, n_joints) for parameter rows (N, P) at the given times (s)."""
        p = check_params(params, self.n_params, f"the {self.name} gait of {len(self.legs)} legs")
        t = np.atleast_1d(np.asarray(times, dtype=float))
        out = np.empty((p.shape[0], t.size, self.n_joints))
        out[:] = self.centre
        out[:, :, self.driven] = np.moveaxis(self.samples(p)[..., sample_index(t)], -1, 1)
        out[:, :, ~self._present(missing_legs)] = 0.0
        return out

    def __call__(self, params: np.ndarray | Iterable[float], missing_legs: Iterable[int] = ()) -> LeggedController:
        return LeggedController(self, params, missing_legs)


class LeggedController:
    """One gait of a ``PeriodicGait``: ``ctrl(t)`` gives the joint targets (rad) in the description's order."""

    def __init__(self, gait: PeriodicGait, params: np.ndarray | Iterable[float], missing_legs: Iterable[int] = ()):
        self.gait = gait
        self.params = check_params(np.ravel(params), gait.n_params, f"the {gait.name} gait")[0]
        self.missing_legs = tuple(sorted(set(missing_legs)))
        gait._present(self.missing_legs)  # refuse legs the robot does not have now, not at the first tick
        self.n_params = gait.n_params
        self.n_joints = gait.n_joints

    def trajectory(self, times: np.ndarray | Iterable[float]) -> np.ndarray:
        """Joint targets (T, n_joints) at the given times (s)."""
        return self.gait.batch_trajectory(self.params[None], times, self.missing_legs)[0]

    def __call__(self, t: float) -> np.ndarray:
        return self.trajectory([t])[0]

    def __repr__(self) -> str:
        return f"{self.gait.name}({np.array2string(self.params, precision=3, separator=', ')})"
