"""The two engines of batched hexapod episodes side by side, in one run: the cpu engine (``mujoco.rollout``,
1 thread and all of them, against a plain rollout), the warp engine on ``--device`` (a GPU, or Warp's CPU
device) against the cpu engine on the same random gaits (episodes per second, memory, agreement, intact
and C4), and MAP-Elites on the warp engine: its evaluations per second and the share of wall time spent
outside the engine (archive insertion, variation). One command measures a GPU machine::

    MUJOCO_GL=egl .venv/bin/python bench/bench_engines.py --device cuda --episodes 16384 --map-evals 65536 \
        --out engines-gpu.json

and, on a machine without one (slow: the CPU device steps a few thousand world-steps per second)::

    MUJOCO_GL=egl nice .venv/bin/python bench/bench_engines.py --device cpu --episodes 256 --map-evals 512

The JSON document goes to ``--out`` (and stdout); each part is written as soon as it is measured.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from learning.evaluation import Evaluator
from learning.map_elites import MapElites
from sim.bench import bench_batch, bench_warp
from tools import scenarios


def bench_map(evals: int, device: str | None, worlds: int | None, seed: int = 0) -> dict:
    """MAP-Elites on the duty-factor task with batches of ``worlds`` episodes on the warp engine."""
    task = scenarios.map_task("hexapod-duty", engine="warp", device=device, worlds=worlds)
    worlds = task.simulator.warp.worlds
    driver = MapElites(task.archive(), task.variation(), seed=seed, batch_size=worlds, initial=worlds)
    started = time.perf_counter()
    driver.run(min(evals, worlds), Evaluator(task), progress=False)  # compiles and warms up
    warmup = time.perf_counter() - started
    driver.timing.total = driver.timing.simulate = driver.timing.evaluate = 0.0
    done = driver.evaluations
    driver.run(done + evals, Evaluator(task), progress=False)
    return {"evaluations": evals, "batch": worlds, "first_batch_s": warmup,
            "evaluations_per_s": evals / driver.timing.total,
            "overhead_fraction": driver.timing.overhead_fraction(1), "filled": int(driver.archive.filled.sum()),
            **task.simulator.engine_info}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default=None, help="warp engine device: cuda, cuda:N or cpu (default: a GPU if any)")
    p.add_argument("--worlds", type=int, default=None, help="warp engine worlds (default: as many as fit)")
    p.add_argument("--episodes", type=int, default=256, help="random gaits per condition for the engines")
    p.add_argument("--cpu-episodes", type=int, default=128, help="episodes of the cpu engine's own bench")
    p.add_argument("--map-evals", type=int, default=0, help="MAP-Elites evaluations on the warp engine (0: none)")
    p.add_argument("--out", type=Path, default=None, help="JSON results file")
    args = p.parse_args()
    doc: dict = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform()}}

    def save() -> None:
        if args.out:
            args.out.write_text(json.dumps(doc, indent=1) + "\n")

    doc["cpu_engine"] = {"single_thread": bench_batch(args.cpu_episodes, nthread=1),
                         "all_threads": bench_batch(args.cpu_episodes)}
    save()
    doc["warp_engine"] = bench_warp(episodes=args.episodes, device=args.device, worlds=args.worlds)
    save()
    if args.map_evals:
        doc["map_elites"] = bench_map(args.map_evals, args.device, args.worlds)
        save()
    print(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
