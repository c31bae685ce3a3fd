"""MAP-Elites benchmarks: archive insertion rate, framework overhead on the hexapod, and pyribs.

    python bench/bench_map_elites.py insert              # candidates/s into a 15,625-cell grid
    python bench/bench_map_elites.py variation           # each operator's time per batch of 400 offspring
    python bench/bench_map_elites.py overhead --evals 2000  # share of wall time that is not simulation
    python bench/bench_map_elites.py ribs --evals 200000    # same task, budget and operator as pyribs
    python bench/bench_map_elites.py ribs --task hexapod-duty --evals 2000
    python bench/bench_map_elites.py control --task arm --evals 100000   # MAP-Elites vs random sampling
    python bench/bench_map_elites.py operators --joints 36 --evals 15000,100000  # operators vs budget
    python bench/bench_map_elites.py emitters --evals 15000 --seeds 1,2,3,4 \
        --baseline 'docs/protocol/maps/hexapod-duty-cmame-seed{seed}.npz'  # CMA-ME's settings on the hexapod
    python bench/bench_map_elites.py optimum --evals 10000 --seeds 1,2,3 --workers 2  # distance alone, by CMA-ES
    python bench/bench_map_elites.py emitters --evals 100200 --seeds 1,2,3 --settings sigma0=0.2 \
        --baseline 'docs/protocol-million/maps/hexapod-duty-cmame-seed{seed}.npz' \
        --rows sigma0-100k.jsonl --maps sigma0-100k  # the million run's maps, on their curves; started
        # again, it skips the finished maps and continues the one it was building from its checkpoint

Machines are shared and noisy: compare the figures of one run with each other (ratios), not across runs.
``ribs`` needs the ``bench`` extra (``pip install ribs``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import numpy as np

from learning.archive import GridArchive, Replacement
from learning.evaluation import Evaluator
from learning.map_elites import MapElites, MetricsLog
from learning.metrics import archive_summary, map_summary, summary
from learning.tasks import Task
from learning.variation import DiscreteResample, IsoLineDD, named, parse_settings, settings_text
from tools.mapbuild import MapRun, build_map, new_operator
from tools.protocol_analysis import MEASURES, ratio


def bench_insert(total: int = 2_000_000, batches: tuple[int, ...] = (400, 4000, 100_000)) -> list[dict[str, Any]]:
    """Insertion rate into the duty-factor grid (5^6 cells, 36 parameters), both replacement rules,
    with descriptors rounded to 0.01 like the real ones (so many candidates share a cell)."""
    rng = np.random.default_rng(0)
    desc = np.round(rng.random((total, 6)), 2)
    perf = rng.random(total)
    rows = []
    for name, rule in (("best", Replacement()), ("thesis", Replacement.thesis())):
        for batch in batches:
            params = rng.random((batch, 36))
            archive = GridArchive.centred([5] * 6, [0] * 6, [1] * 6, 36, replacement=rule)
            start = time.perf_counter()
            for s in range(0, total, batch):
                archive.add(params[: min(batch, total - s)], desc[s:s + batch], perf[s:s + batch])
            seconds = time.perf_counter() - start
            rows.append({"rule": name, "batch": batch, "candidates_per_s": total / seconds,
                         "filled": archive.filled_count})
    return rows


def bench_variation(batch: int = 400, dim: int = 36, batches: int = 200) -> list[dict[str, Any]]:
    """Time each operator takes to make a batch of offspring (and, for CMA-ME, to learn from what the archive
    did with them: a tenth new cells, a tenth improvements): its share of a map's time beside the episodes."""
    from learning.variation import CHOICES

    rows = []
    for name in CHOICES:
        rng = np.random.default_rng(0)
        operator = named(name, DiscreteResample())  # the hexapod duty task's operator and its range
        parents = rng.random((batch * operator.parents, dim))
        start = time.perf_counter()
        for _ in range(batches):
            offspring = operator(rng, parents)
            if operator.observes:
                status = rng.choice([0, 1, 2], size=batch, p=[0.8, 0.1, 0.1])
                values = rng.random(batch)
                operator.observe(offspring, status, values, values)
        seconds = (time.perf_counter() - start) / batches
        rows.append({"operator": name, "batch": batch, "params": dim, "ms_per_batch": 1e3 * seconds,
                     "us_per_offspring": 1e6 * seconds / batch})
    return rows


def _task(name: str) -> Task:
    from tools.scenarios import map_task

    return map_task(name)


def bench_overhead(evals: int, task_name: str = "hexapod-duty", batch: int = 400) -> dict[str, Any]:
    """One in-process run: wall time vs time inside the simulator, at batch 400."""
    task = _task(task_name)
    driver = MapElites(task.archive(), task.variation(), seed=0, batch_size=batch, initial=batch)
    start = time.perf_counter()
    driver.run(evals, Evaluator(task), progress=False)
    wall = time.perf_counter() - start
    return {"task": task_name, "evaluations": evals, "batch": batch, "wall_s": wall,
            "simulate_s": driver.timing.simulate, "overhead_fraction": 1.0 - driver.timing.simulate / wall}


def bench_ribs(evals: int, task_name: str = "arm", batch: int = 400, seed: int = 0) -> list[dict[str, Any]]:
    """The same task, budget, batch and operator (Iso+LineDD 0.01 / 0.2 after ``batch`` random
    individuals) in this package and in pyribs (GridArchive + IsoLineEmitter + Scheduler). Overhead per
    evaluation is wall time minus time inside the task's evaluate, divided by the evaluations."""
    task = _task(task_name)
    grid = task.archive()
    assert isinstance(grid, GridArchive)
    rows = []

    # this package (the plain better-wins rule, as pyribs has no other); tqdm imported before the clock
    import tqdm  # noqa: F401

    archive = GridArchive(grid.bins, grid.low, grid.high, task.param_dim)
    driver = MapElites(archive, IsoLineDD(), seed=seed, batch_size=batch, initial=batch)
    start = time.perf_counter()
    driver.run(evals, Evaluator(task), progress=False)
    wall = time.perf_counter() - start
    rows.append(_row("adapt", archive_summary(archive, task.qd_offset), evals, wall, driver.timing.simulate))

    # pyribs, after a throwaway run that compiles its numba kernels (seconds, once per machine)
    _ribs_run(task, grid, batch, 2 * batch, seed)
    rows.append(_ribs_run(task, grid, batch, evals, seed))
    return rows


def _ribs_run(task: Task, grid: GridArchive, batch: int, evals: int, seed: int) -> dict[str, Any]:
    from ribs.archives import GridArchive as RibsGrid
    from ribs.emitters import IsoLineEmitter
    from ribs.schedulers import Scheduler

    rng = np.random.default_rng(seed)
    ribs_archive = RibsGrid(solution_dim=task.param_dim, dims=grid.bins.tolist(),
                            ranges=list(zip(grid.low.tolist(), grid.high.tolist(), strict=True)),
                            qd_score_offset=task.qd_offset, seed=seed)
    emitter = IsoLineEmitter(ribs_archive, iso_sigma=0.01, line_sigma=0.2, batch_size=batch,
                             initial_solutions=rng.uniform(0, 1, (batch, task.param_dim)),
                             bounds=[(0.0, 1.0)] * task.param_dim, seed=seed)
    scheduler = Scheduler(ribs_archive, [emitter])
    simulate = 0.0
    done = 0
    start = time.perf_counter()
    while done < evals:
        solutions = scheduler.ask()
        t = time.perf_counter()
        ev = task.evaluate(solutions)
        simulate += time.perf_counter() - t
        objective = np.where(ev.valid, ev.performance, np.nan)
        keep = np.isfinite(objective)
        if not keep.all():  # pyribs has no validity flag: give dead runs the worst score where the archive is
            objective = np.where(keep, objective, task.qd_offset - 1.0)
        scheduler.tell(objective, ev.descriptors)
        done += len(solutions)
    wall = time.perf_counter() - start
    elites = ribs_archive.data(["objective"])["objective"]
    return _row("pyribs", summary(elites, ribs_archive.cells, task.qd_offset), done, wall, simulate)


def bench_control(evals: int, task_name: str = "hexapod-duty", every: int = 10_000, seed: int = 1) -> list[dict[str, Any]]:
    """The thesis' control experiment, scaled down: MAP-Elites against random sampling (the same driver
    with every evaluation in its random phase) at the same budget, measured every ``every`` evaluations."""
    task = _task(task_name)
    rows = []
    for name, initial in (("map-elites", task.initial_batch), ("random", evals)):
        driver = MapElites(task.archive(), task.variation(), seed=seed, batch_size=task.batch_size, initial=initial)
        log = MetricsLog(every, task.qd_offset)
        driver.run(evals, Evaluator(task), callbacks=[log], progress=False)
        rows += [{"method": name, **{k: r[k] for k in ("evaluations", "filled", "coverage", "qd_score", "best", "mean")}}
                 for r in log.rows]
    return rows


class PlanarArm:
    """Forward kinematics of a planar arm of ``joints`` equal links of total length 1 (angles in
    [-pi/2, pi/2] from params in [0, 1]): the arm of Fontaine et al. 2020 at any dimension."""

    damage = None

    def __init__(self, joints: int):
        self.joints = int(joints)
        self.model_hash = f"planar-arm-{self.joints}"

    def evaluate(self, params: np.ndarray) -> np.ndarray:
        """The robot arm's kinematics (any joint count), its links scaled to 1 / ``joints`` each."""
        from controllers.arm import arm_angles
        from sim.arm import LINK_LENGTH, forward_kinematics

        return forward_kinematics(arm_angles(params)) / (self.joints * LINK_LENGTH)


def bench_operators(evals: tuple[int, ...], joints: int = 36, seeds: tuple[int, ...] = (1, 2, 3),
                    operators: tuple[str, ...] = ("thesis", "isoline", "cmame")) -> list[dict[str, Any]]:
    """QD-score and coverage of each operator on a ``joints``-joint planar arm at each budget: which
    operator pays depends on the dimension and the budget (CMA-ME's searches learn their covariance
    over generations, so they need more of them in 36 dimensions than in 8)."""
    from learning.tasks import ArmTask

    task = ArmTask(PlanarArm(joints), bins=100, extent=1.0)
    task.param_dim = joints
    rows = []
    for budget in evals:
        for name in operators:
            for seed in seeds:
                driver = MapElites(task.archive(), named(name, task.variation()), seed=seed,
                                   initial=task.initial_batch, batch_size=task.batch_size)
                driver.run(budget, Evaluator(task), progress=False)
                s = archive_summary(driver.archive, task.qd_offset)
                rows.append({"joints": joints, "evaluations": budget, "operator": name, "seed": seed,
                             "qd_score": s["qd_score"], "coverage": s["coverage"]})
    return rows


EMITTER_SETTINGS = ({"emitters": 5}, {"emitters": 20}, {"sigma0": 0.05}, {"sigma0": 0.2})
"""CMA-ME's settings tried against its defaults (10 emitters, sigma0 0.1), one at a time."""


def bench_emitters(evals: int, task_name: str = "hexapod-duty", seeds: tuple[int, ...] = (1, 2, 3, 4),
                   settings: tuple[dict[str, Any], ...] = EMITTER_SETTINGS, baseline: str | None = None,
                   workers: int = 1, rows_file: Any = None, maps_dir: Any = None,
                   checkpoint_every: int = 10_000) -> dict[str, Any]:
    """CMA-ME with each of ``settings`` against its defaults on a map task, at one budget: each setting's maps
    (one per seed, built as ``adapt map new`` builds them), and Mann-Whitney one-sided tests of coverage,
    QD-score and best elite against the default's maps. ``baseline`` (a path with ``{seed}``) reads the
    default's maps from finished ones instead of building them, after checking their budget and settings.
    ``rows_file`` keeps each finished map's measures (a JSON line each): a run cut off and started again with
    it builds only the maps it lacks. ``maps_dir`` keeps the maps, checkpointed every ``checkpoint_every``
    evaluations, so that the map being built when a run is cut off continues from its checkpoint (else they
    live in a temporary folder)."""
    import contextlib
    import tempfile
    from pathlib import Path

    from learning import mapfile
    from learning.stats import compare, describe
    from tools.common import commit_text, run_provenance

    provenance = run_provenance()  # the code that builds the maps, not the tree hours later
    task = _task(task_name)
    default = named("cmame", task.variation())
    try:  # every setting tried before the first map is built
        for setting in settings:
            new_operator("cmame", task, setting)
    except ValueError as exc:
        raise SystemExit(f"--settings: {exc}") from None
    rows = [] if baseline is None else _baseline_rows(baseline, evals, default)
    todo = ([] if baseline is not None else [{}]) + list(settings)
    finished = _finished_rows(rows_file, task_name, evals)
    with contextlib.ExitStack() as stack:
        folder = Path(maps_dir) if maps_dir is not None else Path(stack.enter_context(tempfile.TemporaryDirectory()))
        folder.mkdir(parents=True, exist_ok=True)
        for setting in todo:
            for seed in seeds:
                name = _setting_name(setting)
                if (name, seed) in finished:
                    rows.append(finished[name, seed])
                    continue
                path = folder / f"{task_name}-cmame-{_setting_slug(setting)}-seed{seed}.npz"
                run = MapRun(task_name, evals, seed=seed, variation="cmame", settings=setting or None,
                             resume=path.exists(), checkpoint_every=checkpoint_every, workers=workers)
                built = build_map(path, run, lambda: task)
                code = mapfile.load(path).metadata.get("code")
                rows.append({"setting": name, "seed": seed,
                             **_measures(archive_summary(built.driver.archive, task.qd_offset)),
                             **({"built_on": [commit_text(c) for c in code]} if code else {})})
                print(json.dumps(rows[-1]), file=sys.stderr, flush=True)  # a long run shows each map it finishes
                if rows_file is not None:
                    with open(rows_file, "a") as out:
                        out.write(json.dumps({"task": task_name, "evaluations": evals, **rows[-1]}) + "\n")
    names = list(dict.fromkeys(r["setting"] for r in rows))
    by = {name: [r for r in rows if r["setting"] == name] for name in names}
    table = []
    for name in names:
        entry: dict[str, Any] = {"setting": name, **{k: describe([r[k] for r in by[name]]) for k in MEASURES}}
        if name != "default":
            entry["p"] = {k: {way: compare([r[k] for r in by[name]], [r[k] for r in by["default"]], paired=False,
                                           alternative=way).p for way in ("greater", "less")} for k in MEASURES}
        table.append(entry)
    return {"task": task_name, "evaluations": evals, "seeds": list(seeds), "baseline": baseline,
            "default": {"emitters": default.emitters, "sigma0": default.sigma0}, "rows": rows, "summary": table,
            "provenance": provenance}


def bench_optimum(evals: int, seeds: tuple[int, ...] = (1, 2, 3), starts: tuple[str, ...] = ("tripod", "random"),
                  population: int = 40, sigma0: float = 0.1, workers: int = 1) -> dict[str, Any]:
    """How far a 36-parameter gait walks in the learning simulator when nothing but distance is sought: CMA-ES
    on the hexapod duty map's performance (forward displacement in 5 s, invalid episodes never chosen), from
    the reference tripod and from random gaits, restarted at the best point when worn out. It puts the
    maps' best elites (and the thesis' 2.09-2.3 m) beside what this robot and simulator allow."""
    from controllers import TRIPOD_PARAMS
    from learning.cmaes import CMAES
    from learning.evaluation import make_evaluator
    from tools.common import run_provenance

    provenance = run_provenance()
    task = _task("hexapod-duty")
    runs = []
    with make_evaluator(task, workers=workers) as evaluator:
        tripod = evaluator(TRIPOD_PARAMS[None].astype(float))
        for start in starts:
            for seed in seeds:
                rng = np.random.default_rng(seed)
                mean = TRIPOD_PARAMS.astype(float) if start == "tripod" else rng.uniform(0.0, 1.0, TRIPOD_PARAMS.size)
                search = CMAES.start(mean, sigma0)
                best, best_params, done, curve = -np.inf, mean, 0, []
                while done < evals:
                    drawn = search.sample(rng, min(population, evals - done))
                    if done == 0:
                        drawn[0] = mean  # the start itself: the search never ends below it
                    e = evaluator(np.clip(drawn, 0.0, 1.0))
                    done += len(drawn)
                    score = np.where(e.valid, e.performance, -np.inf)
                    order = np.argsort(-score)
                    if score[order[0]] > best:
                        best, best_params = float(score[order[0]]), np.clip(drawn[order[0]], 0.0, 1.0)
                    curve.append([done, best])
                    chosen = order[: len(order) // 2][np.isfinite(score[order[: len(order) // 2]])]
                    if chosen.size:
                        search.update(drawn[chosen])  # from the drawn points, as CMA-ME's searches learn
                    if chosen.size == 0 or search.worn_out():
                        search = CMAES.start(best_params, sigma0)
                duty = task.evaluate(best_params[None]).descriptors[0]
                runs.append({"start": start, "seed": seed, "best": best, "params": best_params.tolist(),
                             "duty": duty.tolist(), "curve": curve})
                print(json.dumps({k: runs[-1][k] for k in ("start", "seed", "best", "duty")}), file=sys.stderr, flush=True)
    from learning.stats import describe

    return {"task": "hexapod-duty", "evaluations": evals, "population": population, "sigma0": sigma0,
            "tripod": {"performance": float(tripod.performance[0]), "valid": bool(tripod.valid[0]),
                       "duty": tripod.descriptors[0].tolist()},
            "summary": {start: describe([r["best"] for r in runs if r["start"] == start]) for start in starts},
            "runs": runs, "provenance": provenance}


def optimum_page(doc: dict[str, Any], figure_name: str) -> str:
    """The page of a stored ``optimum`` run: the furthest gaits distance alone finds, beside the reference
    tripod and the thesis' maps."""
    from tools.common import markdown_table, provenance_text
    from tools.protocol_analysis import THESIS_MAPS, THESIS_SOURCE, ratio
    from tools.protocol_report import spread_cell

    tripod = doc["tripod"]["performance"]
    rows = []
    for start, d in doc["summary"].items():
        runs = [r for r in doc["runs"] if r["start"] == start]
        furthest = max(runs, key=lambda r: r["best"])
        rows.append([start, str(d["n"]), spread_cell(d, 2), f"{furthest['best']:.2f}",
                     f"{ratio(d['median'], tripod):.2f}", " ".join(f"{v:.2f}" for v in furthest["duty"])])
    rows.append(["the reference tripod itself", "1", f"{tripod:.2f}", f"{tripod:.2f}", "1",
                 " ".join(f"{v:.2f}" for v in doc["tripod"]["duty"])])
    low, high = THESIS_MAPS["best_m"]
    rows.append([f"the thesis' maps' best elites ({THESIS_MAPS['evaluations'] / 1e6:g} M evaluations)",
                 str(THESIS_MAPS["maps"]), f"{low:g}-{high:g}", "-", "-", "-"])
    lines = [f"- From `{start}`: a median {d['median']:.2f} m after {doc['evaluations']:,} evaluations, "
             f"{ratio(d['median'], tripod):.2f}x the tripod's {tripod:.2f} m and {d['median'] / high:.2f}x to "
             f"{d['median'] / low:.2f}x the thesis' best elites." for start, d in doc["summary"].items()]
    return "\n".join([
        "# How far a gait walks in the learning simulator: CMA-ES on distance alone", "",
        f"`python bench/bench_map_elites.py optimum --evals {doc['evaluations']} --seeds "
        f"{','.join(str(s) for s in sorted({r['seed'] for r in doc['runs']}))}` (run on "
        f"{provenance_text(doc['provenance'])}). CMA-ES (population {doc['population']}, step {doc['sigma0']:g} "
        "of the range, the better half of the valid offspring as parents, restarted at its best point when worn "
        f"out) on the `{doc['task']}` map's performance, the forward displacement in 5 s (an invalid episode is "
        "never chosen), from the reference tripod and from uniform random gaits; each run evaluates its start "
        "first. Median [5th; 95th percentile] over the runs; duty factors: those of each start's furthest gait, "
        "legs 0-5. The maps' own best elites are on the protocol pages (`docs/protocol*/report.md`). Thesis: "
        f"{THESIS_SOURCE}. `python bench/bench_map_elites.py optimum --from-json FILE --page PAGE` rewrites "
        "this page and its figure.", "",
        markdown_table(["start", "runs", "best (m)", "furthest (m)", "x tripod", "duty factors of the furthest"], rows),
        "", *lines, "", f"![best so far against evaluations]({figure_name})", ""])


def plot_optimum(doc: dict[str, Any], path: Any) -> None:
    """Each run's furthest gait so far against evaluations, the tripod and the thesis' best elites."""
    from tools.plots import figure, save
    from tools.protocol_analysis import THESIS_MAPS

    fig, axes = figure(1, 6.0, 3.8)
    ax = axes[0]
    colours = {}
    for r in doc["runs"]:
        x, y = np.asarray(r["curve"], dtype=float).T
        (line,) = ax.plot(x, y, color=colours.get(r["start"]), lw=1.2,
                          label=None if r["start"] in colours else f"from {r['start']}")
        colours[r["start"]] = line.get_color()
    ax.axhline(doc["tripod"]["performance"], color="0.3", ls=":", label="the reference tripod")
    ax.axhspan(*THESIS_MAPS["best_m"], color="0.8", alpha=0.5, label="thesis' best elites")
    ax.set_xlabel("evaluations")
    ax.set_ylabel("furthest so far (m in 5 s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, path, dpi=110)


def emitters_page(docs: list[dict[str, Any]], figure_name: str | None = None) -> str:
    """The page of stored ``emitters`` runs: a table per budget, what each setting's tests say, and how a
    setting tried at several budgets moves against the default (and ``figure_name``, each map's measures)."""
    from tools.common import markdown_table

    docs = sorted(docs, key=lambda d: d["evaluations"])
    first = docs[0]
    default = ", ".join(f"{k} {v:g}" for k, v in first["default"].items())
    text = [f"# CMA-ME's settings on the `{first['task']}` map", "",
            f"CMA-ME (`--variation cmame`) with one setting changed at a time, against its defaults ({default}); "
            "every map is built as `adapt map new --variation cmame --seed S` builds it. Medians [5th; 95th "
            "percentile] over the maps; ratio: the setting's median over the default's; p: one-sided Mann-Whitney "
            "tests, higher then lower, each at 0.05 uncorrected (with n maps against m, none can be below "
            "1 / C(n + m, n)). `python bench/bench_map_elites.py emitters --from-json FILE [FILE...] --page PAGE` "
            "rewrites this page" + (" and its figure." if figure_name else ".")]
    if figure_name:
        text += ["", f"![each map's coverage, QD-score and best elite, by setting and budget]({figure_name})"]
    for doc in docs:
        tried = "; ".join(e["setting"] for e in doc["summary"] if "p" in e)
        text += ["", f"## {doc['evaluations']:,} evaluations: {tried}", "", _emitters_source(doc), "",
                 markdown_table(["setting", "maps", "coverage %", "QD-score", "best elite", "ratio coverage / QD / best",
                                 "p coverage / QD / best"], [_emitters_row(doc, entry) for entry in doc["summary"]]),
                 ""]
        text += [f"- `{entry['setting']}`: " + ", ".join(_verdict(MEASURES[k], entry["p"][k]) for k in MEASURES) + "."
                 for entry in doc["summary"] if "p" in entry]
    text += _emitters_budgets(docs)
    return "\n".join(text) + "\n"


def plot_emitters(docs: list[dict[str, Any]], path: Any) -> None:
    """Each map of each stored run as a dot, the median as a bar: a column per budget, a row per measure, so
    that a setting's spread and its drift against the default between budgets show at a glance."""
    from tools.plots import figure, save

    docs = sorted(docs, key=lambda d: d["evaluations"])
    fig, axes = figure(len(docs), 3.6, 2.6, nrows=len(MEASURES))
    scale = {"coverage": 100.0}  # stored as a fraction, read as a percentage
    for column, doc in enumerate(docs):
        names = [e["setting"] for e in doc["summary"]]
        for row, (key, label) in enumerate(MEASURES.items()):
            ax = axes[row * len(docs) + column]
            for x, name in enumerate(names):
                values = np.array([r[key] for r in doc["rows"] if r["setting"] == name]) * scale.get(key, 1.0)
                offsets = np.linspace(-0.12, 0.12, len(values)) if len(values) > 1 else np.zeros(1)
                ax.plot(x + offsets, values, "o", ms=4, color="C0" if name == "default" else "C1", alpha=0.8)
                ax.plot([x - 0.25, x + 0.25], [np.median(values)] * 2, color="black", lw=1.5)
            ax.set_xticks(range(len(names)), names if row == len(MEASURES) - 1 else [""] * len(names),
                          rotation=35, ha="right", fontsize=7)
            ax.grid(alpha=0.3, axis="y")
            if column == 0:
                ax.set_ylabel(label + (" %" if key in scale else " (m)" if key == "best" else ""))
            if row == 0:
                ax.set_title(f"{doc['evaluations']:,} evaluations", fontsize=9)
    save(fig, path, dpi=100)


def _emitters_source(doc: dict[str, Any]) -> str:
    """The command line that reruns a stored run, and what it ran on."""
    from tools.common import provenance_text

    settings = ";".join(e["setting"].replace(", ", ",").replace(" ", "=") for e in doc["summary"] if "p" in e)
    seeds = ",".join(str(s) for s in doc["seeds"])
    command = (f"python bench/bench_map_elites.py emitters --evals {doc['evaluations']} --seeds {seeds} "
               f"--settings '{settings}'" + (f" --baseline '{doc['baseline']}'" if doc.get("baseline") else ""))
    ran = (f"run on {provenance_text(doc['provenance'])}" if "provenance" in doc
           else "run before the bench recorded its provenance")
    return (f"`{command}` ({ran}{_built_on(doc)}"
            f"{'' if doc.get('baseline') else '; the default maps built by the same run'}).")


def _built_on(doc: dict[str, Any]) -> str:
    """``; its maps built on 8778707 (5 maps), not recorded (4 maps)``: the code of each map the run built (a study
    resumed over sessions spans commits), where its rows say; nothing for a run whose rows never did."""
    built = [r for r in doc["rows"] if not (doc.get("baseline") and r["setting"] == "default")]
    if not any("built_on" in r for r in built):
        return ""
    counts: dict[str, int] = {}
    for r in built:
        key = " then ".join(r.get("built_on", ["not recorded"]))
        counts[key] = counts.get(key, 0) + 1
    return "; its maps built on " + ", ".join(f"{k} ({v} map{'s' * (v > 1)})" for k, v in counts.items())


def _emitters_row(doc: dict[str, Any], entry: dict[str, Any]) -> list[str]:
    from tools.protocol_report import measure_cells

    reference = next(e for e in doc["summary"] if "p" not in e)
    ratios = " / ".join(_ratio_text(entry, reference, k) for k in MEASURES)
    tests = (" / ".join(f"{entry['p'][k]['greater']:.2g}, {entry['p'][k]['less']:.2g}" for k in MEASURES)
             if "p" in entry else "reference")
    return [entry["setting"], str(entry["coverage"]["n"]), *measure_cells(entry), ratios if "p" in entry else "1", tests]


def _ratio_text(entry: dict[str, Any], reference: dict[str, Any], key: str) -> str:
    """A setting's median over the default's ("-" where the default's is not positive)."""
    r = ratio(entry[key]["median"], reference[key]["median"])
    return "-" if r is None else f"{r:.2f}"


def _verdict(measure: str, p: dict[str, float]) -> str:
    word, test = _direction(p)
    return f"{measure} {word} ({test})"


def _direction(p: dict[str, float]) -> tuple[str, str]:
    """What a pair of one-sided tests (higher, lower) says at 0.05, and the p behind it."""
    if p["greater"] < 0.05:
        return "higher", f"p {p['greater']:.2g}"
    if p["less"] < 0.05:
        return "lower", f"p {p['less']:.2g}"
    return "no difference at 0.05", f"p {min(p.values()):.2g} {'higher' if p['greater'] < p['less'] else 'lower'}"


def _emitters_budgets(docs: list[dict[str, Any]]) -> list[str]:
    """A setting measured at more than one budget: its ratios to the default at each, with their tests."""
    at: dict[str, list[tuple[dict[str, Any], ...]]] = {}
    for doc in docs:
        reference = next(e for e in doc["summary"] if "p" not in e)
        for entry in doc["summary"]:
            if "p" in entry:
                at.setdefault(entry["setting"], []).append((doc, entry, reference))
    lines = []
    for setting, seen in at.items():
        if len(seen) < 2:
            continue
        parts = []
        for key, name in MEASURES.items():
            steps = [f"{_ratio_text(e, r, key)}x at {d['evaluations']:,} ({', '.join(_direction(e['p'][key]))})"
                     for d, e, r in seen]
            parts.append(f"{name} " + ", ".join(steps))
        lines.append(f"- `{setting}` against the default (ratio of medians): " + "; ".join(parts) + ".")
    return ["", "## Across budgets", "", *lines] if lines else []


def _baseline_rows(pattern: str, evals: int, default: Any) -> list[dict[str, Any]]:
    """The measures of the maps ``pattern`` names at ``evals`` evaluations, each checked to be a default CMA-ME
    map (a map of other settings would make the comparison a different one). A map that has gone past the
    budget (a long run's checkpoint) is measured from its curve, the ``.metrics.jsonl`` beside it."""
    from pathlib import Path

    from learning import mapfile
    from learning.variation import from_config
    from tools.protocol import curve_points

    seeds = _baseline_seeds(pattern)
    if not seeds:
        raise SystemExit(f"{pattern}: no map matches")
    rows = []
    for seed in seeds:
        path = Path(pattern.format(seed=seed))
        m = mapfile.load(path)
        try:  # read back with its defaults: a map saved before a setting existed ran without it
            config = from_config((m.state or {}).get("variation", {})).config()
        except ValueError:
            config = {}
        if m.evaluations < evals or config != default.config():
            raise SystemExit(f"{path}: not a default CMA-ME map of {evals} evaluations or more")
        if m.evaluations == evals:
            measures = map_summary(m)
        else:
            curve = path.with_suffix(".metrics.jsonl")
            measures = curve_points(curve).get(evals) if curve.exists() else None
            if measures is None:
                raise SystemExit(f"{path}: a map of {m.evaluations} evaluations, and no curve beside it ({curve.name}) "
                                 f"logs its measures at {evals}; give a budget its curve logs")
        rows.append({"setting": "default", "seed": seed, **_measures(measures)})
    return rows


def _finished_rows(path: Any, task_name: str, evals: int) -> dict[tuple[str, int], dict[str, Any]]:
    """The maps an earlier run with the same rows file finished, by setting and seed. A last line cut off by a
    crash is removed (its map is built again); a map of another task or budget is refused, since mixing them
    would compare different studies."""
    from pathlib import Path

    if path is None or not Path(path).exists():
        return {}
    lines = Path(path).read_text().splitlines()
    finished = {}
    for number, line in enumerate(lines, 1):
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            if number == len(lines):  # drop it, so the next row starts a line of its own
                Path(path).write_text("".join(f"{kept}\n" for kept in lines[:-1]))
                break
            raise SystemExit(f"{path}:{number}: not a JSON line; remove it to build its map again") from None
        if (row.get("task"), row.get("evaluations")) != (task_name, evals):
            raise SystemExit(f"{path}:{number}: a map of {row.get('task')} at {row.get('evaluations')} evaluations, "
                             f"where this run builds {task_name} at {evals}: give this run another --rows file")
        finished[row["setting"], row["seed"]] = {k: row[k] for k in ("setting", "seed", *MEASURES, "built_on")
                                                 if k in row}
    return finished


def _measures(s: dict[str, Any]) -> dict[str, float]:
    return {k: float(s[k]) for k in MEASURES}


def _setting_slug(setting: dict[str, Any]) -> str:
    """A setting as a file-name word: ``sigma0-0.2-optimizing-2`` (``default`` for none)."""
    import re

    return re.sub(r"[^A-Za-z0-9.]+", "-", _setting_name(setting)).strip("-")


def _setting_name(setting: dict[str, Any]) -> str:
    return settings_text(setting) or "default"


def _baseline_seeds(pattern: str) -> list[int]:
    """The seeds of the files ``pattern`` (a path with ``{seed}`` in its file name) names."""
    import re
    from pathlib import Path

    path = Path(pattern)
    name = re.compile(re.escape(path.name).replace(re.escape("{seed}"), r"(\d+)") + "$")
    found = (name.match(p.name) for p in path.parent.glob(path.name.replace("{seed}", "*")))
    return sorted(int(m.group(1)) for m in found if m)


def _row(name: str, s: dict[str, Any], evals: int, wall: float, simulate: float) -> dict[str, Any]:
    return {"library": name, "evaluations": evals, "filled": s["filled"], "coverage": s["coverage"],
            "qd_score": s["qd_score"], "best": s["best"], "mean": s["mean"], "wall_s": wall,
            "overhead_us_per_eval": 1e6 * (wall - simulate) / evals}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("what", choices=("insert", "variation", "overhead", "ribs", "control", "operators", "emitters",
                                         "optimum"))
    parser.add_argument("--evals", default=None, help="evaluations (operators: a comma-separated list)")
    parser.add_argument("--joints", type=int, default=36, help="operators: joints of the planar arm")
    parser.add_argument("--task", default=None)
    parser.add_argument("--seeds", default="1,2,3,4", help="emitters: map seeds, comma-separated")
    parser.add_argument("--baseline", default=None, metavar="PATH",
                        help="emitters: the default's maps, a path with {seed} (else they are built); maps past "
                             "--evals are measured from their curves (.metrics.jsonl)")
    parser.add_argument("--settings", default=None, metavar="K=V[,K=V][;...]",
                        help="emitters: the settings to try, e.g. 'emitters=5;sigma0=0.2' (default: emitters 5 and "
                             "20, sigma0 0.05 and 0.2, one at a time)")
    parser.add_argument("--workers", type=int, default=1, help="emitters: local processes that evaluate")
    parser.add_argument("--rows", default=None, metavar="FILE",
                        help="emitters: append each finished map's measures here, and skip the maps it already "
                             "holds (a long study cut off continues where it stopped)")
    parser.add_argument("--maps", default=None, metavar="DIR",
                        help="emitters: keep the maps here, checkpointed every 10,000 evaluations, so that a study "
                             "cut off continues the map it was building (with --rows, the finished ones are skipped)")
    parser.add_argument("--from-json", nargs="+", default=None, metavar="FILE",
                        help="emitters, optimum: run nothing, write --page and its figure (PAGE.png) from stored "
                             "runs (emitters: one per budget)")
    parser.add_argument("--page", default=None, metavar="PAGE", help="emitters, optimum: the page --from-json writes")
    args = parser.parse_args()
    if args.what == "emitters" and args.from_json:
        from pathlib import Path

        docs = [json.loads(Path(f).read_text()) for f in args.from_json]
        page = Path(args.page or "docs/cmame-settings-hexapod.md")
        page.write_text(emitters_page(docs, page.with_suffix(".png").name))
        plot_emitters(docs, page.with_suffix(".png"))
        return
    if args.what == "emitters":
        seeds = tuple(int(s) for s in args.seeds.split(","))
        settings = EMITTER_SETTINGS if args.settings is None else tuple(parse_settings(text) for text in args.settings.split(";"))
        print(json.dumps(bench_emitters(int(args.evals or 15000), args.task or "hexapod-duty", seeds, settings,
                                        baseline=args.baseline, workers=args.workers, rows_file=args.rows,
                                        maps_dir=args.maps),
                         indent=2))
        return
    if args.what == "optimum" and args.from_json:
        from pathlib import Path

        page = Path(args.page or "docs/gait-optimum-hexapod.md")
        doc = json.loads(Path(args.from_json[0]).read_text())
        page.write_text(optimum_page(doc, page.with_suffix(".png").name))
        plot_optimum(doc, page.with_suffix(".png"))
        return
    if args.what == "optimum":
        seeds = tuple(int(s) for s in args.seeds.split(","))
        print(json.dumps(bench_optimum(int(args.evals or 10_000), seeds, workers=args.workers), indent=2))
        return
    if args.what == "operators":
        budgets = tuple(int(b) for b in (args.evals or "15000,100000").split(","))
        print(json.dumps(bench_operators(budgets, args.joints), indent=2))
        return
    args.evals = None if args.evals is None else int(args.evals)
    if args.what == "insert":
        out: Any = bench_insert()
    elif args.what == "variation":
        out = bench_variation()
    elif args.what == "overhead":
        out = bench_overhead(args.evals or 2000, args.task or "hexapod-duty")
    elif args.what == "control":
        evals = args.evals or 30_000
        out = bench_control(evals, args.task or "hexapod-duty", every=max(evals // 5, 400))
    else:
        out = bench_ribs(args.evals or 200_000, args.task or "arm")
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    from hal.signals import Terminated, terminate_as_interrupt

    try:
        with terminate_as_interrupt():  # kill, timeout, SLURM's SIGTERM save the map being built, as Ctrl-C does
            main()
    except Terminated as stop:
        sys.exit(stop.exit_code)
