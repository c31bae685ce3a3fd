"""How far the fast physics settings are from a fine reference: the tripod gait's distance and, over random
gaits, the rank correlation of the forward displacement, the final-position error and the duty-factor error
against ``sim.REFERENCE``.

    MUJOCO_GL=egl .venv/bin/python bench/bench_physics.py [--gaits 64] [--threads 2]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from scipy.stats import spearmanr

import sim
from controllers import TRIPOD_PARAMS

SETTINGS = {
    "FAST": sim.FAST,
    "FAST, 3 iterations": dataclasses.replace(sim.FAST, iterations=3),
    "FAST at dt 5 ms": dataclasses.replace(sim.FAST, timestep=0.005),
    "REFERENCE": sim.REFERENCE,
    "REFERENCE at dt 1 ms": dataclasses.replace(sim.REFERENCE, timestep=0.001),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--gaits", type=int, default=64, help="random 36-parameter gaits")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    params = np.vstack([TRIPOD_PARAMS, np.random.default_rng(args.seed).random((args.gaits, len(TRIPOD_PARAMS)))])
    episodes = {}
    for name, physics in SETTINGS.items():
        simulator = sim.BatchSimulator(physics=physics, nthread=args.threads)
        try:
            episodes[name] = simulator.evaluate(params)
        finally:
            simulator.close()
    ref = episodes["REFERENCE"]
    print(f"{'setting':22s} {'tripod (m)':>10s} {'Spearman':>9s} {'end error (cm)':>15s} {'duty-factor error':>18s}")
    for name, ep in episodes.items():
        rho = spearmanr(ep.forward[1:], ref.forward[1:])[0]
        end = 100 * np.linalg.norm(ep.displacement[1:] - ref.displacement[1:], axis=1).mean()
        duty = np.abs(ep.duty_factor[1:] - ref.duty_factor[1:]).mean()
        print(f"{name:22s} {ep.forward[0]:10.2f} {rho:9.3f} {end:15.1f} {duty:18.3f}")


if __name__ == "__main__":
    main()
