"""Throughput measurements shared by ``adapt sim bench`` and ``bench/bench_sim.py``.

The baseline is a plain ``mujoco.rollout`` over the same model with the controls already computed;
the framework's overhead is what ``BatchSimulator.evaluate`` adds to it (computing the controls from
the parameters, descriptors and validity). Runs are interleaved and the medians compared, because the
machines these run on are shared and noisy.
"""

from __future__ import annotations

import os
import statistics
import time

import mujoco
import mujoco.rollout
import numpy as np

from sim.arm import ArmKinematics
from sim.batch import BatchSimulator


def bench_batch(episodes: int = 128, repeats: int = 3, nthread: int | None = None, duration: float = 5.0,
                seed: int = 0) -> dict[str, float]:
    """Episodes per second of ``evaluate`` and of the plain rollout baseline, interleaved."""
    nthread = nthread or os.cpu_count() or 1
    sim = BatchSimulator(duration=duration, nthread=nthread, chunk=episodes)
    params = np.random.default_rng(seed).random((episodes, sim.n_params))
    sim.evaluate(params[:2])  # compile, start the thread pool
    model = sim.sim.model
    controls = sim.controls(params)
    init = np.broadcast_to(sim.sim.init_state, (episodes, len(sim.sim.init_state)))
    warm = np.broadcast_to(sim.sim.init_warmstart, (episodes, model.nv))
    datas = [mujoco.MjData(model) for _ in range(nthread)]
    framework, baseline, parts = [], [], []
    with mujoco.rollout.Rollout(nthread=nthread if nthread > 1 else 0) as runner:
        for _ in range(repeats):
            t = time.perf_counter()
            runner.rollout([model] * episodes, datas, init, controls, initial_warmstart=warm)
            baseline.append(time.perf_counter() - t)
            t = time.perf_counter()
            sim.evaluate(params)
            framework.append(time.perf_counter() - t)
            # The same work split into its parts: what the framework adds around the rollout.
            t0 = time.perf_counter()
            c = sim.controls(params)
            t1 = time.perf_counter()
            out = sim.rollout(c)
            t2 = time.perf_counter()
            sim.describe(*out)
            parts.append((t1 - t0 + time.perf_counter() - t2) / (t2 - t1))
    sim.close()
    t_frame, t_base = statistics.median(framework), statistics.median(baseline)
    steps = episodes * sim.n_steps
    return {
        "episodes": episodes,
        "threads": nthread,
        "duration_s": duration,
        "timestep_s": model.opt.timestep,
        "episodes_per_s": episodes / t_frame,
        "baseline_episodes_per_s": episodes / t_base,
        # Paired ratio per repeat (back-to-back runs), then the median: robust to a drifting load.
        "overhead": statistics.median(f / b for f, b in zip(framework, baseline, strict=True)) - 1.0,
        "overhead_parts": statistics.median(parts),
        "steps_per_s": steps / t_frame,
        "us_per_step_per_core": 1e6 * t_base * nthread / steps,
    }


def bench_arm(n: int = 200_000, repeats: int = 5, seed: int = 0) -> dict[str, float]:
    """Arm kinematics evaluations per second (a damaged arm, so the damage path is included)."""
    kin = ArmKinematics("stuck2+offset5")
    params = np.random.default_rng(seed).random((n, 8))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        kin.evaluate(params)
        times.append(time.perf_counter() - t)
    return {"arm_evaluations": n, "arm_evaluations_per_s": n / statistics.median(times)}
