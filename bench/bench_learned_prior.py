"""Time one M-BOA trial of the camera arm: the state GP's update with the learned affine prior, then the UCB over
every cell, with ``--observations`` trials already told, on the arm map's full grid (100 x 100 cells) and on the
shipped map's elites.

Run: ``.venv/bin/python bench/bench_learned_prior.py [--observations 200] [--trials 20] [--json]``.
Target: <= 50 ms per trial with 200 observations over the 10,000-cell grid.

The outcomes are a camera's view of the map's positions (a rotation, a scale and a shift) plus a smooth
damage-like displacement; one trial in twenty measures nothing (a blacklist).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from learning.gp import MapMean
from learning.mapfile import load
from learning.mboa import ARM, MBOA, DistanceToTarget, learned_prior

ROOT = Path(__file__).resolve().parents[1]
ARM_MAP = ROOT / "sim" / "maps" / "arm.npz"
TARGET_MS = 50.0
BINS = 100
EXTENT = 0.7


def grid() -> np.ndarray:
    """The centres of the arm map's 100 x 100 cells over [-0.7, 0.7]^2 (``learning.tasks.ArmTask``)."""
    edges = np.linspace(-EXTENT, EXTENT, BINS + 1)
    centres = (edges[:-1] + edges[1:]) / 2
    return np.array(np.meshgrid(centres, centres)).reshape(2, -1).T


def time_trials(descriptors: np.ndarray, observations: int, trials: int, seed: int) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    angle = rng.uniform(-np.pi, np.pi)
    turn = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    seen = descriptors @ (0.9 * turn).T + np.array([0.6, 0.5]) + 0.05 * np.sin(5 * descriptors[:, ::-1])
    lost = rng.uniform(size=len(descriptors)) < 0.05
    mboa = MBOA.from_config(ARM.with_(threshold=None, max_trials=10**6), descriptors, MapMean(descriptors, descriptors),
                            aggregator=DistanceToTarget((0.6, 0.5)), refit=learned_prior(), seed=seed)
    cells = rng.choice(len(descriptors), observations + trials, replace=False)
    for cell in cells[:observations]:
        mboa.tell(int(cell), None if lost[cell] else seen[cell])
    mboa.ask()
    wall, cpu = [], []
    for cell in cells[observations:]:
        t0, c0 = time.perf_counter(), time.process_time()
        mboa.tell(int(cell), None if lost[cell] else seen[cell])  # GP update + affine prior refit
        mboa.ask()  # posterior over every cell + UCB + argmax
        mboa.stop_reason()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    ms, cpu_ms = 1e3 * np.array(wall), 1e3 * np.array(cpu)
    return {"cells": len(descriptors), "observations": observations, "trials": trials,
            "median_ms": float(np.median(ms)), "max_ms": float(ms.max()),
            "cpu_median_ms": float(np.median(cpu_ms)), "cpu_max_ms": float(cpu_ms.max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--observations", type=int, default=200)
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    results = {"grid": time_trials(grid(), args.observations, args.trials, args.seed),
               "map": time_trials(load(ARM_MAP).descriptors, args.observations, args.trials, args.seed),
               "target_ms": TARGET_MS}
    if args.json:
        print(json.dumps(results))
        return
    for name, r in (("full grid", results["grid"]), ("shipped map", results["map"])):
        print(f"{name}: {r['cells']} cells, {r['observations']} observations: wall median {r['median_ms']:.1f} ms, "
              f"max {r['max_ms']:.1f} ms; CPU median {r['cpu_median_ms']:.1f} ms per trial (GP update with the "
              f"learned prior + UCB); target <= {TARGET_MS:g} ms")


if __name__ == "__main__":
    main()
