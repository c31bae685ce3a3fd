"""Time one M-BOA iteration (GP update + UCB over every cell) on a full 15,625-cell duty-factor-sized map.

Run: ``.venv/bin/python bench/bench_mboa.py [--cells-per-dim 5] [--dims 6] [--trials 20] [--seed 0]``.
Target: <= 10 ms per iteration.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time

import numpy as np

from learning.mboa import HEXAPOD, MBOA


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells-per-dim", type=int, default=5)
    parser.add_argument("--dims", type=int, default=6)
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    centres = np.array(list(itertools.product(np.linspace(0, 1, args.cells_per_dim), repeat=args.dims)))
    descriptors = np.clip(centres + rng.uniform(-0.12, 0.12, centres.shape), 0, 1).round(2)
    performance = rng.uniform(0, 2.2, len(descriptors))
    truth = performance - rng.uniform(0, 1.5, len(descriptors))
    start = time.perf_counter()
    mboa = MBOA.from_config(HEXAPOD.with_(alpha=None, max_trials=args.trials), descriptors, performance)
    setup = time.perf_counter() - start
    cell = mboa.ask()
    times, cpu = [], []
    for _ in range(args.trials):
        t0, c0 = time.perf_counter(), time.process_time()
        mboa.tell(cell, truth[cell])  # GP update
        cell = mboa.ask()  # posterior over every cell + acquisition + argmax
        mboa.stop_reason()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    ms, cpu_ms = np.array(times) * 1e3, np.array(cpu) * 1e3
    result = {"cells": len(descriptors), "trials": args.trials, "setup_ms": setup * 1e3,
              "median_ms": float(np.median(ms)), "max_ms": float(ms.max()), "mean_ms": float(ms.mean()),
              "cpu_median_ms": float(np.median(cpu_ms)), "cpu_max_ms": float(cpu_ms.max())}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{result['cells']} cells, {args.trials} iterations: wall median {result['median_ms']:.2f} ms, "
              f"max {result['max_ms']:.2f} ms; CPU median {result['cpu_median_ms']:.2f} ms, max "
              f"{result['cpu_max_ms']:.2f} ms per iteration (setup {result['setup_ms']:.1f} ms); target <= 10 ms")


if __name__ == "__main__":
    main()
