"""Throughput measurements shared by ``adapt sim bench`` and ``bench/bench_sim.py``.

The baseline is a plain ``mujoco.rollout`` over the same model with the controls already computed;
the framework's overhead is what ``BatchSimulator.evaluate`` adds to it (computing the controls from
the parameters, descriptors and validity). Runs are interleaved and the medians compared, because the
machines these run on are shared and noisy. ``bench_warp`` runs the warp engine beside the CPU engine on
the same gaits: its episodes per second and how closely the two engines agree.
"""

from __future__ import annotations

import os
import statistics
import time

import mujoco
import mujoco.rollout
import numpy as np
from scipy.stats import spearmanr

from sim.arm import ArmKinematics
from sim.batch import BatchSimulator, EpisodeBatch

AGREEMENT = {"spearman_forward": 0.95, "median_endpoint_diff_m": 0.03, "median_duty_diff": 0.05,
             "valid_agreement": 0.97}
"""What the warp engine must keep against the CPU engine on random gaits (the first at least, the
others at most, the last at least)."""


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


def agreement(a: EpisodeBatch, b: EpisodeBatch) -> dict[str, float]:
    """How closely two engines' episodes of the same gaits agree: rank correlation of the forward
    displacement, the median distance between the 3-s endpoints, the median over gaits of the largest
    duty-factor difference of a leg, the fraction of gaits on whose validity both agree."""
    rho = spearmanr(a.forward, b.forward)[0] if len(a) > 2 else float("nan")
    return {
        "spearman_forward": float(rho),
        "median_endpoint_diff_m": float(np.median(np.linalg.norm(a.endpoint - b.endpoint, axis=1))),
        "median_duty_diff": float(np.median(np.abs(a.duty_factor - b.duty_factor).max(axis=1))),
        "max_duty_diff": float(np.abs(a.duty_factor - b.duty_factor).max()),
        "valid_agreement": float(np.mean(a.valid == b.valid)),
    }


def agrees(figures: dict[str, float]) -> bool:
    """Whether ``agreement``'s figures keep ``AGREEMENT``."""
    return (figures["spearman_forward"] >= AGREEMENT["spearman_forward"]
            and figures["median_endpoint_diff_m"] <= AGREEMENT["median_endpoint_diff_m"]
            and figures["median_duty_diff"] <= AGREEMENT["median_duty_diff"]
            and figures["valid_agreement"] >= AGREEMENT["valid_agreement"])


def bench_warp(episodes: int = 256, damages: tuple[str | None, ...] = (None, "C4:2"), device: str | None = None,
               worlds: int | None = None, nthread: int | None = None, duration: float = 5.0,
               seed: int = 0) -> dict:
    """The warp engine against the CPU engine on the same ``episodes`` random gaits for each damage: wall
    time of each (the warp engine's after a first batch that compiles its kernels), episodes per second,
    and ``agreement``. The CPU engine's figures are on ``nthread`` threads (default: the CPU count)."""
    nthread = nthread or os.cpu_count() or 1
    params = np.random.default_rng(seed).random((episodes, 36))
    doc: dict = {"episodes": episodes, "duration_s": duration, "cpu_threads": nthread, "thresholds": AGREEMENT,
                 "conditions": {}}
    for damage in damages:
        cpu = BatchSimulator(duration=duration, damage=damage, nthread=nthread, chunk=max(64, nthread))
        warp = BatchSimulator(duration=duration, damage=damage, engine="warp", device=device, worlds=worlds)
        t = time.perf_counter()
        warp.evaluate(params[:1])
        compile_s = time.perf_counter() - t
        t = time.perf_counter()
        a = cpu.evaluate(params)
        t_cpu = time.perf_counter() - t
        t = time.perf_counter()
        b = warp.evaluate(params)
        t_warp = time.perf_counter() - t
        figures = agreement(a, b)
        doc["conditions"][damage or "C1"] = {
            **figures, "agrees": agrees(figures), "cpu_episodes_per_s": episodes / t_cpu,
            "warp_episodes_per_s": episodes / t_warp, "first_batch_s": compile_s,
            "memory_mb_per_1000_worlds": warp.warp.bytes_per_world * 1000 / 2**20}
        doc.update(device=warp.warp.device, worlds=warp.warp.worlds, timestep_s=warp.sim.timestep)
        cpu.close()
    conditions = doc["conditions"].values()
    doc["episodes_per_s"] = statistics.median(c["warp_episodes_per_s"] for c in conditions)
    doc["cpu_episodes_per_s"] = statistics.median(c["cpu_episodes_per_s"] for c in conditions)
    doc["agrees"] = all(c["agrees"] for c in conditions)
    return doc
