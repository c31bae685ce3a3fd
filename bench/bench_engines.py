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
``--from-json FILE --page docs/engines.md`` writes the page of a stored run without running anything.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

from learning.evaluation import Evaluator, dask_cluster
from learning.map_elites import MapElites, Timing
from sim.bench import bench_batch, bench_warp
from tools import scenarios
from tools.common import markdown_table, provenance_text, run_provenance

THESIS_EVALUATIONS = 40_000_000  # per map (spec 3.1)


def bench_map(evals: int, device: str | None, worlds: int | None, seed: int = 0) -> dict:
    """MAP-Elites on the duty-factor task with batches of ``worlds`` episodes on the warp engine."""
    task = scenarios.map_task("hexapod-duty", engine="warp", device=device, worlds=worlds)
    worlds = task.simulator.warp.worlds
    driver = MapElites(task.archive(), task.variation(), seed=seed, batch_size=worlds, initial=worlds)
    started = time.perf_counter()
    driver.run(min(evals, worlds), Evaluator(task), progress=False)  # compiles and warms up
    warmup = time.perf_counter() - started
    driver.timing = Timing()
    done = driver.evaluations
    driver.run(done + evals, Evaluator(task), progress=False)
    return {"evaluations": evals, "batch": worlds, "first_batch_s": warmup,
            "evaluations_per_s": evals / driver.timing.total,
            "overhead_fraction": driver.timing.overhead_fraction(1), "filled": int(driver.archive.filled.sum()),
            **task.simulator.engine_info}


def bench_dask(evals: int, workers: tuple[int, ...] = (1, 2), seed: int = 0) -> dict:
    """MAP-Elites evaluations per second on the cpu engine with local Dask clusters of 1, 2, ... workers
    (one thread each), the same run each time after a first batch that starts the workers."""
    out = {}
    for n in workers:
        task = scenarios.map_task("hexapod-duty")
        driver = MapElites(task.archive(), task.variation(), seed=seed, batch_size=task.batch_size,
                           initial=task.initial_batch)
        with dask_cluster(task, f"local:{n}") as evaluator:
            driver.run(task.initial_batch, evaluator, progress=False)
            driver.timing = Timing()
            driver.run(task.initial_batch + evals, evaluator, progress=False)
        rate = evals / driver.timing.total
        out[str(n)] = {"evaluations_per_s": rate, "per_worker": rate / n,
                       "overhead_fraction": driver.timing.overhead_fraction(n)}
    return {"evaluations": evals, "workers": out}


def page(doc: dict) -> str:
    """The engines page, written from a stored run."""
    cpu, warp = doc["cpu_engine"], doc["warp_engine"]
    one, every = cpu["single_thread"], cpu["all_threads"]
    rows = [[name, f"{c['warp_episodes_per_s']:.1f}", f"{c['cpu_episodes_per_s']:.1f}", f"{c['spearman_forward']:.4f}",
             f"{100 * c['median_endpoint_diff_m']:.2g}", f"{c['median_duty_diff']:.2f}",
             f"{c['valid_agreement']:.3f}", "yes" if c["agrees"] else "no"]
            for name, c in warp["conditions"].items()]
    limits = warp["thresholds"]
    text = [
        "# Engines of the batched episodes: cpu (mujoco.rollout) and warp (MuJoCo Warp)", "",
        f"Measured on {doc['machine']['cpus']} CPUs ({doc['machine']['platform']}) by "
        + ("; then ".join(f"`{r['command']}` ({provenance_text(r['provenance'])})" for r in doc["runs"])
           if doc.get("runs") else "`bench/bench_engines.py` (its command line was not stored)")
        + ". `.venv/bin/python bench/bench_engines.py --from-json FILE --page docs/engines.md` rewrites this page.",
        "",
        "## cpu engine against a plain `mujoco.rollout` of the same controls", "",
        markdown_table(["threads", "episodes/s", "plain rollout/s", "ratio", "controls + descriptors"],
              [[str(r["threads"]), f"{r['episodes_per_s']:.1f}", f"{r['baseline_episodes_per_s']:.1f}",
                f"{1 / (1 + r['overhead']):.3f}", f"{100 * r['overhead_parts']:.1f}%"] for r in (one, every)]), "",
        f"## warp engine on {warp['device']} ({warp['worlds']} worlds) against the cpu engine", "",
        f"{warp['episodes']} random 5-s gaits per condition; the cpu engine on {warp['cpu_threads']} threads. "
        f"Agreement required: rank correlation of the forward displacement >= {limits['spearman_forward']}, "
        f"median 3-s endpoint difference <= {100 * limits['median_endpoint_diff_m']:g} cm, median largest "
        f"duty-factor difference <= {limits['median_duty_diff']}, validity agreeing on >= "
        f"{100 * limits['valid_agreement']:g}% of the gaits.", "",
        markdown_table(["damage", "warp eps/s", "cpu eps/s", "rank corr", "endpoint cm", "duty", "valid", "agrees"], rows), "",
        f"Memory: {next(iter(warp['conditions'].values()))['memory_mb_per_1000_worlds']:.0f} MB per 1,000 worlds.",
    ]
    if "dask" in doc:
        d = doc["dask"]
        text += ["", "## MAP-Elites on local Dask workers (cpu engine)", "",
                 markdown_table(["workers", "evaluations/s", "per worker", "outside the simulator"],
                                [[n, f"{w['evaluations_per_s']:.1f}", f"{w['per_worker']:.1f}",
                                  f"{100 * w['overhead_fraction']:.1f}%"] for n, w in d["workers"].items()]),
                 "", f"{d['evaluations']:,} evaluations per row, after the first batch."]
    if "map_elites" in doc:
        m = doc["map_elites"]
        hours = THESIS_EVALUATIONS / m["evaluations_per_s"] / 3600
        text += ["", "## MAP-Elites on the warp engine", "",
                 f"{m['evaluations']:,} evaluations in batches of {m['batch']:,} on {m['device']}: "
                 f"{m['evaluations_per_s']:.1f} evaluations/s, {100 * m['overhead_fraction']:.2f}% of the wall time "
                 f"outside the engine (archive insertion, variation); a {THESIS_EVALUATIONS / 1e6:g} M-evaluation "
                 f"map (the thesis' budget) would take {hours:,.1f} hours at this rate on this device."]
    return "\n".join(text) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default=None, help="warp engine device: cuda, cuda:N or cpu (default: a GPU if any)")
    p.add_argument("--worlds", type=int, default=None, help="warp engine worlds (default: as many as fit)")
    p.add_argument("--episodes", type=int, default=256, help="random gaits per condition for the engines")
    p.add_argument("--cpu-episodes", type=int, default=128, help="episodes of the cpu engine's own bench")
    p.add_argument("--map-evals", type=int, default=0, help="MAP-Elites evaluations on the warp engine (0: none)")
    p.add_argument("--dask-evals", type=int, default=0,
                   help="MAP-Elites evaluations on local Dask clusters of 1 and 2 workers (0: none)")
    p.add_argument("--parts", nargs="+", choices=("cpu", "warp"), default=["cpu", "warp"],
                   help="the engines to measure (MAP-Elites and Dask: --map-evals, --dask-evals)")
    p.add_argument("--out", type=Path, default=None, help="JSON results file (parts not run now are kept)")
    p.add_argument("--from-json", type=Path, metavar="FILE", help="run nothing: write --page from a stored run")
    p.add_argument("--page", type=Path, default=None, help="markdown page written from the results")
    args = p.parse_args()
    if args.from_json:
        (args.page or Path("docs/engines.md")).write_text(page(json.loads(args.from_json.read_text())))
        return
    doc: dict = json.loads(args.out.read_text()) if args.out and args.out.is_file() else {}
    doc["machine"] = {"cpus": os.cpu_count(), "platform": platform.platform()}
    # Parts measured earlier stay (those run now replace theirs); each run says what it measured.
    doc.setdefault("runs", []).append({"command": "bench/bench_engines.py " + " ".join(sys.argv[1:]),
                                       "provenance": run_provenance()})

    def save() -> None:
        if args.out:
            args.out.write_text(json.dumps(doc, indent=1) + "\n")

    if "cpu" in args.parts:
        doc["cpu_engine"] = {"single_thread": bench_batch(args.cpu_episodes, nthread=1),
                             "all_threads": bench_batch(args.cpu_episodes)}
        save()
    if "warp" in args.parts:
        doc["warp_engine"] = bench_warp(episodes=args.episodes, device=args.device, worlds=args.worlds)
        save()
    if args.dask_evals:
        doc["dask"] = bench_dask(args.dask_evals)
        save()
    if args.map_evals:
        doc["map_elites"] = bench_map(args.map_evals, args.device, args.worlds)
        save()
    if args.page:
        args.page.write_text(page(doc))
    print(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
