"""Validation of TBR-Evolution, its baselines and T-Resilience, scaled down to what two cores can run.

Three parts, each writing its numbers to ``<out>/transferability-results.json`` and its figures to
``<out>/transferability-*.png``:

A. simulation only, same evaluation budget: MAP-Elites (endpoint map) vs TBR-Evolution (no robot) vs
   novelty search vs NS with local competition vs the per-target "nearest" / "orientation" NSGA-II
   controls: controllers, sparseness and orientation error as curves (thesis Figs. 3.7 and 3.15);
B. against the reality-gap robot: TBR with transferability vs without; the 30-region selection of each
   repertoire run "for real" (HAL episodes), median endpoint error, controllers per transfer;
C. T-Resilience vs IT&E (the duty-factor map of ``sim/maps/hexapod-duty.npz``) per hexapod damage
   condition: tests on the robot and the 5-s forward displacement recovered.

Run all of it (about 20 minutes on one core); the results file and the page written from it,
``<out>/transferability-report.md``, land in ``--out``::

    .venv/bin/python bench/tbr_validation.py --parts A B C --out docs

Rewrite the page (``tools/transferability_report.py``) from stored results without running anything::

    .venv/bin/python bench/tbr_validation.py --from-json docs/transferability-results.json

Every run is seeded (``--seed``); the same command gives the same numbers.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import sim
from controllers import Hexapod24
from controllers.episode import tick_schedule
from learning import mapfile
from learning.archive import Elites
from learning.experiments import recover_on_robot
from learning.map_elites import MapElites
from learning.metrics import mean_orientation_error, sparseness
from learning.per_target import (
    REFERENCE_TARGET,
    kmeans_targets,
    per_target_controls,
    transferability_reference,
)
from learning.reality_check import reality_check
from learning.repertoire import Repertoire
from learning.t_resilience import TResilience, TResilienceConfig
from learning.tasks import ENDPOINT_SECONDS, HexapodEndpointTask
from learning.tbr import Snapshot, TBRConfig, TBREvolution, run_variant
from learning.transferability import RobotEpisodes
from sim.damage import parse as parse_damage
from tools.common import run_provenance, to_jsonable
from tools.plots import draw_repertoire, figure, grouped_boxes, plot_transferability_map, save
from tools.scenarios import Walk, scenario
from tools.transferability_report import (
    A_MEASURES,
    A_NAMES,
    C_DAMAGED,
    C_METHODS,
    a_curve,
    a_values,
    c_distance,
    c_groups,
    tables,
    write_report,
)

DEFAULT_LEGS = scenario("hexapod").default_legs


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def simulator(nthread: int, controller: str = "24", duration: float = ENDPOINT_SECONDS) -> sim.BatchSimulator:
    return sim.BatchSimulator(robot="hexapod", controller=controller, duration=duration, nthread=nthread)


def curve(history: list[Snapshot]) -> dict[str, list[float]]:
    return {"evaluations": [h.evaluations for h in history], "controllers": [h.controllers for h in history],
            "sparseness_cm": [h.sparseness_cm for h in history],
            "orientation_error_deg": [h.orientation_error_deg for h in history]}


def final(rep: Repertoire) -> dict[str, Any]:
    s = rep.summary()
    return {"controllers": s["controllers"], "sparseness_cm": s["sparseness_cm"],
            "orientation_error_deg": s["orientation_error_deg"]}


# --- A: simulation only -----------------------------------------------------------------------------------


def map_elites_endpoint(evals: int, seed: int, nthread: int) -> tuple[Repertoire, dict[str, list]]:
    """The endpoint map of MAP-Elites (spec 3.3) as a repertoire, measured after every batch."""
    sim24 = simulator(nthread)
    task = HexapodEndpointTask(sim24, contact_steps=len(tick_schedule(sim24.duration, sim24.period)[1]))
    driver = MapElites(task.archive(), task.variation(), seed=seed, batch_size=task.batch_size,
                       initial=task.initial_batch)
    points: dict[str, list] = {"evaluations": [], "controllers": [], "sparseness_cm": [], "orientation_error_deg": []}

    def record(d: MapElites, _result: Any) -> None:
        a = d.archive
        e, yaw = a.descriptors[a.filled], a.extras["yaw"][a.filled]
        points["evaluations"].append(d.evaluations)
        points["controllers"].append(int(a.filled_count))
        points["sparseness_cm"].append(100 * sparseness(e))
        points["orientation_error_deg"].append(mean_orientation_error(e, yaw))

    archive = driver.run(evals, task.evaluate, callbacks=[record], progress=False)
    f = archive.filled
    rep = Repertoire(archive.params[f], archive.descriptors[f], archive.extras["yaw"][f], np.zeros(int(f.sum())),
                     {}, {"algorithm": "map-elites", "evaluations": evals})
    return rep, points


def part_a(args: argparse.Namespace, results: dict[str, Any]) -> None:
    """Every algorithm once per seed (``--seeds`` seeds from ``--seed``), each seed saved as it ends; a rerun
    with the same settings runs only the seeds still missing. The first seed's repertoires go to ``--cache``
    for the figure of the archives."""
    evals, pop = args.evals, args.pop_size
    settings = {"evaluations": evals, "pop_size": pop, "generations": evals // pop - 1, "target_pop": args.target_pop,
                "targets_count": args.targets, "settings": {k: getattr(TBRConfig(), k) for k in ("k", "rho", "tau")}}
    old = results.get("A", {})
    runs = old.get("runs", {}) if {k: old.get(k) for k in settings} == settings else {}
    out: dict[str, Any] = {**settings, "seed": args.seed, "runs": runs}
    results["A"] = out
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    for seed in range(args.seed, args.seed + args.seeds):
        if str(seed) in runs:
            continue
        start = time.perf_counter()
        runs[str(seed)] = {**_part_a_seed(args, seed, cache if seed == args.seed else None),
                           "wall_s": time.perf_counter() - start}
        save_results(results, args)
    out["runs"] = {k: runs[k] for k in sorted(runs, key=int)}
    reps = {n: Repertoire.load(cache / f"A-{n}.npz") for n in A_NAMES if (cache / f"A-{n}.npz").is_file()}
    plot_part_a(reps, out, Path(args.out))


def _part_a_seed(args: argparse.Namespace, seed: int, cache: Path | None) -> dict[str, Any]:
    """One seed of part A: every algorithm's final measures, curves and (TBR, NS, NSLC) population."""
    evals, pop = args.evals, args.pop_size
    gens = evals // pop - 1
    reps: dict[str, Repertoire] = {}
    curves: dict[str, Any] = {}
    populations: dict[str, Any] = {}
    log(f"A: seed {seed}: MAP-Elites, {evals} evaluations")
    reps["MAP-Elites"], curves["MAP-Elites"] = map_elites_endpoint(evals, seed, args.nthread)
    for name, variant in (("TBR-Evolution", "tbr-sim"), ("NS", "ns"), ("NSLC", "nslc")):
        log(f"A: seed {seed}: {name}, {gens} generations of {pop}")
        res = run_variant(variant, simulator(args.nthread), pop_size=pop, generations=gens, seed=seed,
                          record_every=max(1, gens // 15))
        reps[name], curves[name] = res.repertoire, curve(res.history)
        last = res.history[-1]
        populations[name] = {"sparseness_cm": last.population_sparseness_cm,
                             "orientation_error_deg": last.population_orientation_error_deg}
    targets = kmeans_targets(args.targets, seed=seed)
    log(f"A: seed {seed}: per-target controls, {args.targets} targets")
    ctl = per_target_controls(simulator(args.nthread), targets, evals, pop_size=args.target_pop, seed=seed,
                              record_every=5)
    reps["nearest"], reps["orientation"] = ctl.nearest, ctl.orientation
    curves["nearest"], curves["orientation"] = curve(ctl.history["nearest"]), curve(ctl.history["orientation"])
    if cache is not None:
        for name, rep in reps.items():
            rep.save(cache / f"A-{name}.npz")
    return {"final": {n: final(reps[n]) for n in A_NAMES}, "curves": curves, "populations": populations,
            "targets": targets}


def plot_part_a(reps: dict[str, Repertoire], out: dict[str, Any], where: Path) -> None:
    """The first seed's archives (when the cache has them) and the median curves over seeds."""
    if reps:
        fig, axes = figure(3, 5, 4.5, nrows=2)
        for ax, (name, rep) in zip(axes, reps.items(), strict=False):
            s = rep.summary()
            draw_repertoire(ax, rep, title=f"{name}: {s['controllers']} controllers, {s['sparseness_cm']:.2f} cm, "
                                           f"{s['orientation_error_deg']:.1f} deg")
            ax.set_xlim(-0.8, 0.8)
            ax.set_ylim(-0.6, 0.6)
        fig.suptitle(f"Repertoires of seed {out['seed']} after {out['evaluations']} evaluations (endpoints after 3 s; "
                     "solid: final orientation, dashed: desired)")
        save(fig, where / "transferability-repertoires.png", dpi=110)

    fig, axes = figure(3, 5, 4.2)
    for name in A_NAMES:
        if not a_values(out, name, "controllers"):
            continue
        for ax, key in zip(axes, A_MEASURES, strict=True):
            ax.plot(*a_curve(out, name, key), label=name)
    for ax, label in zip(axes, A_MEASURES.values(), strict=True):
        ax.set_xlabel("evaluations")
        ax.set_ylabel(f"{label}, median of {len(out['runs'])} seeds")
    axes[1].set_yscale("log")
    axes[0].legend(fontsize=8)
    save(fig, where / "transferability-curves.png", dpi=110)


# --- B: against the reality-gap robot ------------------------------------------------------------------------


def part_b(args: argparse.Namespace, results: dict[str, Any]) -> None:
    """TBR-Evolution with transferability against TBR-Evolution on the simulator alone, ``--runs`` times: run
    r is one real robot (the reality gap of seed ``100 * seed + r + 1``, part C's robots, intact) and seeds
    both searches with seed + r. Each finished run is saved at once; a rerun with the same settings continues
    after the last one."""
    pop = args.pop_size
    settings = {"evaluations": args.evals, "generations": args.evals // pop - 1, "pop_size": pop,
                "transfer_every": args.transfer_every, "seed": args.seed, "severity": args.severity}
    old = results.get("B", {})
    kept = old.get("runs", []) if {k: old.get(k) for k in settings} == settings else []
    results["B"] = out = {**settings, "runs": kept}
    reference = {"target": list(REFERENCE_TARGET), "max_error": 0.10}
    old_reference = old.get("reference", {}) if kept else {}
    same = {k: old_reference.get(k) for k in reference} == reference
    out["reference"] = {"transfers": list(args.reference_transfers), **reference, "runs": [
        r for r in old_reference.get("runs", []) if same and r["transfers"] in args.reference_transfers]}
    for run in range(len(kept), args.runs):
        robot, gap = _robot_gap(args, run)
        log(f"B: run {run} (robot {gap}): TBR with and without transferability, {settings['generations']} generations")
        start = time.perf_counter()
        row = _part_b_run(args, gap, robot, args.seed + run, Path(args.out) if run == 0 else None)
        out["runs"].append({"run": run, "gap": gap, **row, "wall_s": time.perf_counter() - start,
                            "provenance": run_provenance()})
        save_results(results, args)
    plot_part_b(out, Path(args.out))
    done = {(r["run"], r["transfers"]) for r in out["reference"]["runs"]}
    for run in range(args.runs):
        for transfers in args.reference_transfers:
            if (run, transfers) in done:
                continue
            robot, gap = _robot_gap(args, run)
            log(f"B: reference experiment, run {run} (robot {gap}), {transfers} transfers")
            start = time.perf_counter()
            ref = transferability_reference(simulator(args.nthread), _b_robot(gap, robot), np.asarray(REFERENCE_TARGET),
                                            transfers, TBRConfig(pop_size=pop, transfer_every=args.transfer_every,
                                                                 seed=args.seed + run))
            real = _b_robot(gap, robot)(ref.params)
            measured = real.endpoint if real.valid else np.full(2, np.nan)
            out["reference"]["runs"].append({
                "run": run, "gap": gap, "transfers": transfers, "generations": ref.generations,
                "evaluations": ref.evaluations, "trusted": ref.trusted, "distance_cm": 100 * ref.distance,
                "predicted_error_cm": 100 * ref.predicted_error,
                "error_cm": 100 * float(np.linalg.norm(ref.simulated - measured)),
                "real_distance_cm": 100 * float(np.linalg.norm(measured - np.asarray(REFERENCE_TARGET))),
                "wall_s": time.perf_counter() - start, "provenance": run_provenance()})
            save_results(results, args)


def _robot_gap(args: argparse.Namespace, run: int) -> tuple[int, str]:
    """Run ``run``'s robot seed and reality gap, the same in parts B and C."""
    robot = 100 * args.seed + run + 1
    return robot, f"{robot}:{args.severity:g}"


def _b_robot(gap: str, robot: int) -> RobotEpisodes:
    """Part B's real robot: the reality gap ``gap``, odometry noise seeded by ``robot``."""
    return RobotEpisodes(lambda: sim.make_robot("hexapod", reality_gap=gap, seed=robot), Hexapod24)


def _part_b_run(args: argparse.Namespace, gap: str, robot: int, seed: int, figures: Path | None) -> dict[str, Any]:
    """One robot: both repertoires, and their test regions' controllers measured on it. ``figures``: where
    the first run keeps its repertoire and transferability map."""
    pop, gens = args.pop_size, args.evals // args.pop_size - 1

    res = TBREvolution(simulator(args.nthread), TBRConfig(pop_size=pop, generations=gens,
                                                          transfer_every=args.transfer_every, seed=seed),
                       _b_robot(gap, robot)).run()
    rep_t = res.repertoire
    rep_s = run_variant("tbr-sim", simulator(args.nthread), pop_size=pop, generations=gens, seed=seed).repertoire
    check_t = reality_check(rep_t, _b_robot(gap, robot), by="transferability")
    check_s = reality_check(rep_s, _b_robot(gap, robot), by="quality")
    if figures is not None:
        rep_t.save(figures / "transferability-repertoire.npz")
        plot_transferability_map(rep_t, figures / "transferability-map.png")
    predicted_tested = -rep_t.transferability[check_t.indices]
    good = int(np.sum(rep_t.transferability > -0.15))
    return {
        "with_transferability": {
            **final(rep_t), "transfers": res.transferability.count, "tested": len(check_t.indices),
            "median_error_cm": 100 * check_t.median_error, "errors_cm": 100 * check_t.errors,
            "predicted_errors_cm": 100 * predicted_tested,
            "fraction_within_15cm": float(np.mean(check_t.errors < 0.15)),
            "predicted_within_15cm": good,
            "transfers_per_controller": res.transferability.count / good if good else None,
            "transfers_per_tested_controller": res.transferability.count / max(1, len(check_t.indices)),
            "median_transfer_error_cm": 100 * float(np.median(-res.transferability.scores())),
            "prediction_correlation": float(np.corrcoef(predicted_tested, check_t.errors)[0, 1])
            if len(check_t.errors) > 2 else None},
        "without_transferability": {
            **final(rep_s), "tested": len(check_s.indices), "median_error_cm": 100 * check_s.median_error,
            "errors_cm": 100 * check_s.errors, "fraction_within_15cm": float(np.mean(check_s.errors < 0.15))},
    }


def plot_part_b(b: dict[str, Any], where: Path) -> None:
    """The tested controllers' errors on each robot, with and without transferability."""
    runs = b["runs"]
    fig, (ax,) = figure(1, max(5.0, 1.3 * len(runs) + 2), 4)
    grouped_boxes(ax, [f"robot {r['gap'].split(':')[0]}" for r in runs],
                  {label: [np.asarray(r[key]["errors_cm"], dtype=float) for r in runs]
                   for label, key in (("with transferability", "with_transferability"),
                                      ("without", "without_transferability"))})
    ax.set_ylabel("|E_sim - E_real| (cm)")
    ax.set_title("repertoire controllers tested on the reality-gap robots", fontsize=9)
    save(fig, where / "transferability-accuracy.png", dpi=110)


# --- C: T-Resilience vs IT&E -------------------------------------------------------------------------------------


def part_c(args: argparse.Namespace, results: dict[str, Any]) -> None:
    """T-Resilience, IT&E and the self-model's best gait, ``--runs`` times per condition: run r is one real
    robot (the reality gap of seed ``100 * seed + r + 1``, the same in every condition) and seeds the methods.
    Each finished run is saved at once; a rerun with the same settings continues after the last one. A rerun
    with another ``--duty-map`` and the same T-Resilience settings keeps each run's T-Resilience (it does not
    read the map: hours of the part's time) and runs IT&E again from the new map; until then such runs wait
    in ``stale_runs``."""
    duty_map = Path(args.duty_map)
    loaded = mapfile.load(duty_map)
    ite_rep = Elites.of(loaded)
    search = {"budget": args.budget, "generations": args.tres_generations, "pop_size": args.tres_pop,
              "seed": args.seed, "severity": args.severity}
    settings = {**search, "duty_map": str(duty_map), "duty_map_elites": len(ite_rep),
                "duty_map_evaluations": loaded.evaluations}
    old = results.get("C", {})
    same_search = {k: old.get(k) for k in search} == search
    same_map = same_search and {k: old.get(k) for k in settings} == settings
    kept = old.get("runs", []) if same_map else []
    stale = [*old.get("stale_runs", []), *([] if same_map else old.get("runs", []))] if same_search else []
    for r in stale:  # where a reused T-Resilience ran, once its own run's provenance is overwritten
        r.setdefault("t_resilience_provenance", old.get("provenance"))
    waiting = {(r["condition"], r["run"]): r for r in stale}
    done = {(r["condition"], r["run"]) for r in kept}
    out: dict[str, Any] = {**settings, "runs": kept, "stale_runs": stale, "conditions": {}}
    results["C"] = out
    for cond in args.conditions:
        out["conditions"][cond] = {"legs": list(DEFAULT_LEGS.get(cond, ()))}
    for run in range(args.runs):
        gap = _robot_gap(args, run)[1] if args.severity > 0 else None
        for cond in args.conditions:
            if (cond, run) in done:
                continue
            legs = out["conditions"][cond]["legs"]
            damage = parse_damage(cond, legs=legs)
            start = time.perf_counter()
            if (reused := waiting.get((cond, run))) is not None:
                log(f"C: {cond}, run {run} (robot {gap}): IT&E from {duty_map} (T-Resilience kept)")
                row = {**reused, **_part_c_ite(damage, gap, args.seed + run, ite_rep)}
                row["wall_s"] = reused["wall_s"] - reused.get("ite_wall_s", 0.0) + row["ite_wall_s"]
                stale.remove(reused)
            else:
                log(f"C: {cond} (legs {legs}), run {run} (robot {gap}): T-Resilience, budget {args.budget}")
                row = {"condition": cond, "run": run, "gap": gap, **_part_c_run(args, damage, gap, args.seed + run),
                       **_part_c_ite(damage, gap, args.seed + run, ite_rep)}
                row["wall_s"] = time.perf_counter() - start
            out["runs"].append(row)
            save_results(results, args)
    if not stale:
        del out["stale_runs"]
    plot_part_c(out, Path(args.out))


def _part_c_run(args: argparse.Namespace, damage: Any, gap: str | None, seed: int) -> dict[str, Any]:
    """T-Resilience on the damaged robot, and its self-model's fastest gait tested once."""
    def search(budget: int) -> Any:
        cfg = TResilienceConfig(budget=budget, pop_size=args.tres_pop, generations=args.tres_generations, seed=seed)
        return TResilience(simulator(args.nthread), _c_robot(damage, gap), cfg).run()

    tres = search(args.budget)
    # what the same search gives without learning from tests: one test, at its end, of the self-model's
    # fastest gait (T^ is constant before any data)
    ref = search(1)
    return {"t_resilience": {"tests": len(tres.tests), "best_3s_m": tres.best_measured,
                             "best_5s_m": _c_robot(damage, gap, 5.0)(tres.best_params).forward,
                             "first_test_3s_m": tres.tests[0].measured, "robot_seconds": tres.robot_seconds,
                             "best_found_at_test": tres.best_test.index + 1, "curve_3s_m": tres.best_so_far(),
                             "self_model_evaluations": tres.evaluations},
            "self_model_best": {"simulated_3s_m": ref.tests[0].simulated, "measured_3s_m": ref.best_measured,
                                "measured_5s_m": _c_robot(damage, gap, 5.0)(ref.best_params).forward}}


def _part_c_ite(damage: Any, gap: str | None, seed: int, ite_rep: Elites) -> dict[str, Any]:
    """IT&E from the duty-factor map on the same damaged robot, with its wall time."""
    start = time.perf_counter()
    with sim.make_robot("hexapod", damage=damage, reality_gap=gap) as damaged:
        rec = recover_on_robot(damaged, ite_rep, Walk(), seed=seed)
    return {"ite": {"trials": rec.count, "best_5s_m": rec.best, "stopped": rec.stopped,
                    "first_trial_5s_m": rec.trials[0].measured if rec.trials else None,
                    "robot_seconds": float(sum(t.elapsed for t in rec.trials))},
            "ite_wall_s": time.perf_counter() - start}


def _c_robot(damage: Any, gap: str | None, duration: float = ENDPOINT_SECONDS) -> RobotEpisodes:
    """Part C's real robot: damaged, with the reality gap ``gap`` (none at severity 0)."""
    return RobotEpisodes(lambda: sim.make_robot("hexapod", damage=damage, reality_gap=gap), Hexapod24,
                         duration=duration)


def plot_part_c(c: dict[str, Any], where: Path) -> None:
    """Each method's 5-s distance per condition, as grouped box plots."""
    groups = {k: v for k, v in c_groups(c).items() if k != C_DAMAGED}
    fig, (ax,) = figure(1, 9.0, 4.0)
    grouped_boxes(ax, list(groups), {label: [np.asarray([v for v in (c_distance(r, m) for r in runs) if v is not None])
                                             for runs in groups.values()] for m, label in C_METHODS.items()})
    ax.set_ylabel("forward displacement in 5 s (m)")
    save(fig, where / "transferability-recovery.png", dpi=110)


def stored_seconds(part: dict[str, Any]) -> float:
    """The wall time of a resumed part's stored runs (part B's reference experiment included)."""
    runs = part["runs"] + part.get("reference", {}).get("runs", [])
    return float(sum(r["wall_s"] for r in runs))


def results_path(args: argparse.Namespace) -> Path:
    return Path(args.out) / "transferability-results.json"


def save_results(results: dict[str, Any], args: argparse.Namespace) -> None:
    """The results file, replaced whole (a crash leaves the previous one)."""
    path = results_path(args)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(to_jsonable(results), indent=1) + "\n")
    tmp.replace(path)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--parts", nargs="+", choices=("A", "B", "C"), default=["A", "B", "C"])
    p.add_argument("--out", default="docs")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--nthread", type=int, default=1)
    p.add_argument("--evals", type=int, default=6000, help="evaluation budget of each search (A, B)")
    p.add_argument("--pop-size", type=int, default=50, help="population of TBR, NS, NSLC")
    p.add_argument("--targets", type=int, default=10, help="targets of the per-target controls")
    p.add_argument("--target-pop", type=int, default=10, help="population of each per-target NSGA-II")
    p.add_argument("--transfer-every", type=int, default=6, help="generations between transfers (B)")
    p.add_argument("--reference-transfers", type=int, nargs="*", default=[2, 8, 14, 20],
                   help="transfers per controller of the reference experiment, one run each per robot (B; thesis 3.2.4)")
    p.add_argument("--conditions", nargs="+", default=["C1", "C2", "C3", "C4", "C5", "C6"])
    p.add_argument("--budget", type=int, default=25, help="T-Resilience tests on the robot (C)")
    p.add_argument("--runs", type=int, default=5, help="runs of B and per condition of C, each on its own real robot")
    p.add_argument("--severity", type=float, default=1.0, help="reality-gap severity of the robots of B and C (C: 0, none)")
    p.add_argument("--tres-pop", type=int, default=20)
    p.add_argument("--tres-generations", type=int, default=100)
    p.add_argument("--duty-map", default="sim/maps/hexapod-duty.npz")
    p.add_argument("--seeds", type=int, default=5, help="independent runs of every algorithm (A)")
    p.add_argument("--cache", default="/tmp/tbr-validation", help="the first seed's repertoires of part A, for the plot")
    p.add_argument("--tables", action="store_true", help="print the report's tables from the results and exit")
    p.add_argument("--from-json", type=Path, metavar="FILE",
                   help="run nothing: rewrite --out's transferability-report.md from a results file")
    args = p.parse_args()
    where = Path(args.out)
    where.mkdir(parents=True, exist_ok=True)
    if args.from_json:
        log(f"wrote {write_report(json.loads(args.from_json.read_text()), where)}")
        return 0
    path = results_path(args)
    results: dict[str, Any] = json.loads(path.read_text()) if path.is_file() else {}
    if args.tables:
        print(tables(results))
        return 0
    started = time.perf_counter()
    for part in args.parts:
        t0 = time.perf_counter()
        {"A": part_a, "B": part_b, "C": part_c}[part](args, results)
        results[part]["provenance"] = run_provenance()
        results.setdefault("seconds", {})[part] = (time.perf_counter() - t0 if part == "A" else  # B, C resume
                                                   stored_seconds(results[part]))
        save_results(results, args)
    log(f"done in {time.perf_counter() - started:.0f} s; wrote {path} and {write_report(json.loads(path.read_text()), where)}")
    return 0 if all(math.isfinite(v) for v in results.get("seconds", {}).values()) else 1


if __name__ == "__main__":
    sys.exit(main())
