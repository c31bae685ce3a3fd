"""Testing a repertoire "for real" (thesis Fig. 3.10 right, 3.11): one controller per test region, run on
the robot, its simulated endpoint against the measured one. Apart from the algorithm because any
repertoire can be checked, whatever built it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from learning.metrics import ROI_HALF_ANGLE, ROI_MAX_ARC, arc_length, in_roi
from learning.repertoire import Repertoire
from learning.transferability import RealRobot


def evaluation_regions(endpoints: np.ndarray, angular: int = 5, radial: int = 3, min_arc: float = 0.2,
                       max_arc: float = ROI_MAX_ARC, half_angle: float = ROI_HALF_ANGLE) -> np.ndarray:
    """Region number of each endpoint among the 30 test areas of the thesis, or -1 outside them.

    The area between the +-60 degree lines and arc lengths 0.2-0.6 m is split, in front and behind,
    into ``angular`` x ``radial`` parts (5 x 3 = 15 each side is [choose]: the thesis gives only the count).
    """
    e = np.atleast_2d(np.asarray(endpoints, dtype=float))
    arc = arc_length(e)
    inside = in_roi(e, half_angle, max_arc) & (arc >= min_arc)
    signed = np.arctan2(e[:, 1], np.abs(e[:, 0]))  # -60..60 degrees, front or back alike
    a = np.clip(((signed + half_angle) / (2 * half_angle) * angular).astype(int), 0, angular - 1)
    r = np.clip(((arc - min_arc) / (max_arc - min_arc) * radial).astype(int), 0, radial - 1)
    back = (e[:, 0] < 0).astype(int)
    return np.where(inside, back * angular * radial + a * radial + r, -1)


def select_for_test(repertoire: Repertoire, by: str = "transferability") -> np.ndarray:
    """One controller per test region: the best predicted transferability (or best ``quality``) there."""
    region = evaluation_regions(repertoire.endpoints)
    key = repertoire.transferability if by == "transferability" else repertoire.quality
    chosen = []
    for r in np.unique(region[region >= 0]):
        rows = np.flatnonzero(region == r)
        chosen.append(rows[np.argmax(key[rows])])
    return np.array(chosen, dtype=int)


@dataclass
class RealityCheck:
    """Controllers of a repertoire run on the robot: simulated vs measured endpoints."""

    indices: np.ndarray
    simulated: np.ndarray
    measured: np.ndarray
    errors: np.ndarray  # m

    @property
    def median_error(self) -> float:
        ok = self.errors[np.isfinite(self.errors)]
        return float(np.median(ok)) if ok.size else math.nan


def reality_check(repertoire: Repertoire, robot: RealRobot, by: str = "transferability") -> RealityCheck:
    """Run the selected controllers on the robot and measure |E_sim - E_real| for each."""
    idx = select_for_test(repertoire, by)
    measured = []
    for i in idx:
        out = robot(repertoire.params[i])
        measured.append(out.endpoint if out.valid else np.full(2, np.nan))
    measured_a = np.array(measured).reshape(-1, 2)
    sim = repertoire.endpoints[idx]
    return RealityCheck(idx, sim, measured_a, np.linalg.norm(sim - measured_a, axis=1))
