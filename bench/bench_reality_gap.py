"""How far the simulated real robot (``sim.RealityGap``) is from the learning simulator, measured with a map's
best gaits: what the thesis' physical robot showed is that a simulator's best gaits lose much of their
performance on the robot, and that IT&E needs a few trials even undamaged.

1. Loss: the map's ``--elites`` best gaits (by the map's performance) re-measured by the learning simulator
   (``FAST``, the nominal servo model) and by the batched real robot at every ``--severities`` for real robots
   ``--first-seed`` .. + ``--robots``: ``1 - real / simulated`` per gait and robot, its median and quartiles.
2. IT&E on the intact real robot (default severity): trials until M-BOA stops, per robot.
3. Trial-to-trial spread: the map's best gait, ``--trials`` trials in a row on one robot (each one the neutral
   pose held 1 s, then 5 s of gait, measured by the robot's odometry), per robot: the standard deviation of the
   5-s displacement, against the GP's observation noise of the thesis (variance 0.001, i.e. sigma 0.032 m).
4. Cost of a 5-s HAL episode on the real robot against the learning simulator's, interleaved in one run.

    MUJOCO_GL=egl nice .venv/bin/python bench/bench_reality_gap.py [--map sim/maps/hexapod-duty.npz]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

import sim
from controllers import Hexapod36, run_episode
from controllers.episode import run_trial
from learning.archive import Elites
from learning.experiments import recover_on_robot
from learning.mapfile import load
from tools.scenarios import Walk

MAP = Path(__file__).resolve().parents[1] / "sim" / "maps" / "hexapod-duty.npz"
GP_NOISE = 0.001  # the thesis' observation noise (a variance, in the performance's unit squared)


def _batch(params: np.ndarray, threads: int, reality_gap: object = None) -> sim.EpisodeBatch:
    simulator = sim.BatchSimulator(reality_gap=reality_gap, nthread=threads)
    try:
        return simulator.evaluate(params)
    finally:
        simulator.close()


def loss_table(params: np.ndarray, stored: np.ndarray, robots: list[int], severities: list[float],
               threads: int, map_model: str | None) -> None:
    simulated = _batch(params, threads)
    built = "on today's model" if map_model == sim.BatchSimulator().model_hash else "on another model"
    print(f"{len(params)} best gaits of the map: {np.median(stored):.3f} m in the map (built {built}), "
          f"{np.median(simulated.forward):.3f} m in today's learning simulator (medians)")
    print(f"{'severity':>8s} {'median loss':>12s} {'quartiles':>14s} {'vs the map':>11s} {'valid':>6s}  "
          "median loss per robot")
    for severity in severities:
        losses, versus_map, valid = [], [], []
        for robot in robots:
            real = _batch(params, threads, f"{robot}:{severity}")
            losses.append(1 - real.forward / simulated.forward)
            versus_map.append(1 - real.forward / stored)
            valid.append(real.valid)
        all_losses = np.concatenate(losses)
        q1, q3 = np.percentile(all_losses, [25, 75])
        per_robot = " ".join(f"{np.median(x):6.3f}" for x in losses)
        print(f"{severity:8g} {np.median(all_losses):12.3f} {q1:6.3f} .. {q3:5.3f} "
              f"{np.median(np.concatenate(versus_map)):11.3f} {np.concatenate(valid).mean():6.2f}  {per_robot}")


def ite_trials(elites: Elites, robots: list[int]) -> None:
    print("\nIT&E on the intact real robot (the map as prior, M-BOA's defaults):")
    print(f"{'robot':>5s} {'trials':>6s} {'best (m)':>9s}  stopped")
    counts = []
    for robot in robots:
        with sim.make_robot("hexapod", reality_gap=robot, seed=robot) as real:
            result = recover_on_robot(real, elites, Walk(), seed=robot, settle=1.0)
        counts.append(len(result.trials))
        print(f"{robot:5d} {len(result.trials):6d} {result.best:9.3f}  {result.stopped}")
    print(f"median {np.median(counts):g} trials, range {min(counts)} .. {max(counts)}")


def trial_spread(params: np.ndarray, robots: list[int], trials: int) -> None:
    print(f"\nThe map's best gait, {trials} trials in a row on each robot (5-s displacement, odometry / ground truth):")
    print(f"{'robot':>5s} {'mean (m)':>9s} {'std (m)':>8s} {'std, truth':>11s}")
    spreads = []
    for robot in robots:
        with sim.make_robot("hexapod", reality_gap=robot, seed=robot) as real:
            measured, truth = [], []

            def episode(r, controller, duration, period, real=real, truth=truth):
                start = real.world.planar_pose()
                trajectory = run_episode(r, controller, duration, period)
                end = real.world.planar_pose()
                c, s = math.cos(start[2]), math.sin(start[2])
                truth.append(c * (end[0] - start[0]) + s * (end[1] - start[1]))
                return trajectory

            for _ in range(trials):
                trial = run_trial(real, Hexapod36(params), 5.0, settle=1.0, episode=episode)
                measured.append(float(trial.trajectory.poses[-1, 0]))
        spreads.append(np.std(measured, ddof=1))
        print(f"{robot:5d} {np.mean(measured):9.3f} {spreads[-1]:8.4f} {np.std(truth, ddof=1):11.4f}")
    sigma = math.sqrt(GP_NOISE)
    print(f"mean std {np.mean(spreads):.4f} m; the GP noise 0.001 is a std of {sigma:.4f} m, "
          f"{sigma / np.mean(spreads):.1f} x the measured one")


def cost(params: np.ndarray, repeats: int, robot_seed: int) -> None:
    robots = {"learning simulator": sim.make_robot("hexapod"),
              "real robot": sim.make_robot("hexapod", reality_gap=robot_seed, seed=robot_seed)}
    wall: dict[str, list[float]] = {name: [] for name in robots}
    for _ in range(repeats):  # interleaved, so that the machine's load hits both alike
        for name, robot in robots.items():
            robot.reset()
            start = time.perf_counter()
            run_episode(robot, Hexapod36(params), 5.0)
            wall[name].append(time.perf_counter() - start)
    fast, real = (float(np.median(wall[name])) for name in robots)
    print(f"\nOne 5-s HAL episode (median of {repeats}): learning simulator {fast:.3f} s, real robot {real:.3f} s, "
          f"ratio {real / fast:.1f}")
    for robot in robots.values():
        robot.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--map", default=str(MAP))
    parser.add_argument("--elites", type=int, default=50, help="best gaits of the map")
    parser.add_argument("--robots", type=int, default=5, help="real robots (reality gap seeds)")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--severities", default="0,0.5,1,1.5,2")
    parser.add_argument("--trials", type=int, default=8, help="trials in a row for the spread")
    parser.add_argument("--repeats", type=int, default=5, help="episodes per robot for the cost")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--skip-ite", action="store_true")
    args = parser.parse_args()
    saved = load(args.map)
    elites = Elites.of(saved)
    best = np.argsort(elites.performance)[::-1][: args.elites]
    robots = list(range(args.first_seed, args.first_seed + args.robots))
    loss_table(elites.params[best], elites.performance[best], robots,
               [float(s) for s in args.severities.split(",")], args.threads, saved.metadata.get("model_hash"))
    if not args.skip_ite:
        ite_trials(elites, robots)
    trial_spread(elites.params[best[0]], robots, args.trials)
    cost(elites.params[best[0]], args.repeats, robots[0])


if __name__ == "__main__":
    main()
