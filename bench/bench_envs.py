"""What the gymnasium environments cost over what they wrap, in the same run, interleaved, medians:

* ``adapt/Hexapod-v0`` steps/s (``gymnasium.make``, its wrappers included, and the bare env) against the
  plain HAL loop it cuts into steps (``run_episode`` on ``sim.make_robot``), the tripod on both;
* the vectorised episode env's episodes/s against ``sim.BatchSimulator.evaluate`` of the same parameters.

    MUJOCO_GL=egl .venv/bin/python bench/bench_envs.py [--episodes 64] [--repeats 5] [--duration 5]

Prints JSON. Overheads are paired per repeat (back-to-back runs) before the median, so a drifting load on a
shared machine does not land on one side only.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import gymnasium
import numpy as np

import sim
import tools.envs  # noqa: F401 - registers the environments
from controllers import run_episode, tick_schedule, tripod


def _steps(env: gymnasium.Env, controller, times: np.ndarray) -> float:
    """Seconds to step one episode (the reset before it not counted)."""
    env.reset()
    t = time.perf_counter()
    for command_time in times:
        env.step(controller(command_time))
    return time.perf_counter() - t


def bench_steps(duration: float, repeats: int) -> dict[str, float]:
    controller = tripod()
    times = tick_schedule(duration)[0]
    robot = sim.make_robot("hexapod")
    wrapped = gymnasium.make("adapt/Hexapod-v0", duration=duration)
    bare = gymnasium.make("adapt/Hexapod-v0", duration=duration).unwrapped
    plain, env, raw = [], [], []
    for _ in range(repeats + 1):  # the first round warms up and is dropped
        robot.reset()
        t = time.perf_counter()
        run_episode(robot, controller, duration)
        plain.append(time.perf_counter() - t)
        env.append(_steps(wrapped, controller, times))
        raw.append(_steps(bare, controller, times))
    plain, env, raw = plain[1:], env[1:], raw[1:]
    for closing in (robot, wrapped, bare):
        closing.close()
    n = len(times)
    return {
        "ticks_per_episode": n,
        "hal_loop_steps_per_s": n / statistics.median(plain),
        "env_steps_per_s": n / statistics.median(env),
        "bare_env_steps_per_s": n / statistics.median(raw),
        "env_overhead": statistics.median(e / p for e, p in zip(env, plain, strict=True)) - 1.0,
        "bare_env_overhead": statistics.median(e / p for e, p in zip(raw, plain, strict=True)) - 1.0,
    }


def bench_vector(episodes: int, duration: float, repeats: int, seed: int = 0) -> dict[str, float]:
    simulator = sim.BatchSimulator(robot="hexapod", controller="36", duration=duration)
    vec = gymnasium.make_vec("adapt/HexapodEpisode-v0", num_envs=episodes, vectorization_mode="vector_entry_point",
                             duration=duration)
    params = np.random.default_rng(seed).random((episodes, simulator.n_params))
    vec.reset(seed=seed)
    plain, env = [], []
    for _ in range(repeats + 1):
        t = time.perf_counter()
        simulator.evaluate(params)
        plain.append(time.perf_counter() - t)
        t = time.perf_counter()
        vec.step(params)
        env.append(time.perf_counter() - t)
    plain, env = plain[1:], env[1:]
    simulator.close()
    vec.close()
    return {
        "episodes": episodes,
        "batch_episodes_per_s": episodes / statistics.median(plain),
        "vector_env_episodes_per_s": episodes / statistics.median(env),
        "vector_env_ratio": statistics.median(p / e for e, p in zip(env, plain, strict=True)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=64, help="episodes per vectorised step")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--duration", type=float, default=5.0, help="seconds of each episode")
    args = parser.parse_args()
    results = {"duration_s": args.duration, "repeats": args.repeats,
               "steps": bench_steps(args.duration, args.repeats),
               "vector": bench_vector(args.episodes, args.duration, args.repeats)}
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
