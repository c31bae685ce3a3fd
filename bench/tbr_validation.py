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

Run all of it (about 20 minutes on one core)::

    .venv/bin/python bench/tbr_validation.py --parts A B C --out docs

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

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import sim  # noqa: E402
from controllers import Hexapod24  # noqa: E402
from controllers.episode import tick_schedule  # noqa: E402
from learning import mapfile  # noqa: E402
from learning.experiments import recover_on_robot  # noqa: E402
from learning.ite import Repertoire as MapRepertoire  # noqa: E402
from learning.ite import Walk  # noqa: E402
from learning.map_elites import MapElites  # noqa: E402
from learning.metrics import mean_orientation_error, sparseness  # noqa: E402
from learning.t_resilience import TResilience, TResilienceConfig  # noqa: E402
from learning.tasks import HexapodEndpointTask  # noqa: E402
from learning.tbr import (  # noqa: E402
    Repertoire,
    Snapshot,
    TBRConfig,
    TBREvolution,
    kmeans_targets,
    per_target_controls,
    reality_check,
    run_variant,
)
from learning.transferability import RobotEpisodes  # noqa: E402
from tools.cmd_tbr import DEFAULT_LEGS, draw_repertoire, plot_transferability_map  # noqa: E402
from tools.common import to_jsonable  # noqa: E402

ENDPOINT_SECONDS = 3.0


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


ALGORITHMS_A = ("MAP-Elites", "TBR-Evolution", "NS", "NSLC", "per-target")


def part_a(args: argparse.Namespace, results: dict[str, Any]) -> None:
    """Each algorithm's repertoire goes to ``--cache`` so that a subset can be rerun and still be plotted."""
    evals, pop = args.evals, args.pop_size
    gens = evals // pop - 1
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    out: dict[str, Any] = results.get("A") or {}
    if not args.algorithms:  # replot what the cache and the results file hold
        evals = out.get("evaluations", evals)
    elif out.get("evaluations") != evals:
        out = {}
    out.update(evaluations=evals, pop_size=pop, generations=evals // pop - 1)
    for key in ("curves", "final", "populations"):
        out.setdefault(key, {})
    todo = args.algorithms
    if "MAP-Elites" in todo:
        log(f"A: MAP-Elites, {evals} evaluations")
        rep, out["curves"]["MAP-Elites"] = map_elites_endpoint(evals, args.seed, args.nthread)
        rep.save(cache / "A-MAP-Elites.npz")
    for name, variant in (("TBR-Evolution", "tbr-sim"), ("NS", "ns"), ("NSLC", "nslc")):
        if name not in todo:
            continue
        log(f"A: {name}, {gens} generations of {pop}")
        res = run_variant(variant, simulator(args.nthread), pop_size=pop, generations=gens, seed=args.seed,
                          record_every=max(1, gens // 15))
        res.repertoire.save(cache / f"A-{name}.npz")
        out["curves"][name] = curve(res.history)
        last = res.history[-1]
        out["populations"][name] = {"sparseness_cm": last.population_sparseness_cm,
                                    "orientation_error_deg": last.population_orientation_error_deg}
    if "per-target" in todo:
        targets = kmeans_targets(args.targets, seed=args.seed)
        log(f"A: per-target controls, {args.targets} targets")
        ctl = per_target_controls(simulator(args.nthread), targets, evals, pop_size=args.target_pop, seed=args.seed,
                                  record_every=5)
        ctl.nearest.save(cache / "A-nearest.npz")
        ctl.orientation.save(cache / "A-orientation.npz")
        out["curves"]["nearest"] = curve(ctl.history["nearest"])
        out["curves"]["orientation"] = curve(ctl.history["orientation"])
        out["targets"] = targets
    names = ("MAP-Elites", "TBR-Evolution", "NS", "NSLC", "nearest", "orientation")
    reps = {n: Repertoire.load(cache / f"A-{n}.npz") for n in names if (cache / f"A-{n}.npz").is_file()}
    out["final"] = {k: final(v) for k, v in reps.items()}
    out["curves"] = {n: out["curves"][n] for n in names if n in out["curves"]}
    results["A"] = out
    plot_part_a(reps, out, Path(args.out))


def plot_part_a(reps: dict[str, Repertoire], out: dict[str, Any], where: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(15, 9))
    for ax, (name, rep) in zip(axes.ravel(), reps.items(), strict=False):
        s = rep.summary()
        draw_repertoire(ax, rep, title=f"{name}: {s['controllers']} controllers, {s['sparseness_cm']:.2f} cm, "
                                       f"{s['orientation_error_deg']:.1f} deg")
        ax.set_xlim(-0.8, 0.8)
        ax.set_ylim(-0.6, 0.6)
    fig.suptitle(f"Repertoires after {out['evaluations']} evaluations (endpoints after 3 s; solid: final "
                 "orientation, dashed: desired)")
    fig.tight_layout()
    fig.savefig(where / "transferability-repertoires.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for name, c in out["curves"].items():
        for ax, key in zip(axes, ("controllers", "sparseness_cm", "orientation_error_deg"), strict=True):
            ax.plot(c["evaluations"], c[key], label=name)
    for ax, label in zip(axes, ("controllers", "sparseness (cm)", "orientation error (deg)"), strict=True):
        ax.set_xlabel("evaluations")
        ax.set_ylabel(label)
    axes[1].set_yscale("log")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(where / "transferability-curves.png", dpi=110)
    plt.close(fig)


# --- B: against the reality-gap robot ------------------------------------------------------------------------


def part_b(args: argparse.Namespace, results: dict[str, Any]) -> None:
    pop = args.pop_size
    gens = args.evals // pop - 1
    gap = args.reality_gap

    def real() -> RobotEpisodes:
        return RobotEpisodes(lambda: sim.make_robot("hexapod", reality_gap=gap, seed=gap), Hexapod24)

    out: dict[str, Any] = {"evaluations": args.evals, "generations": gens, "transfer_every": args.transfer_every,
                           "reality_gap": gap}
    log(f"B: TBR with transferability, {gens} generations, a transfer every {args.transfer_every}")
    robot = real()
    res = TBREvolution(simulator(args.nthread), TBRConfig(pop_size=pop, generations=gens,
                                                          transfer_every=args.transfer_every, seed=args.seed),
                       robot).run()
    rep_t = res.repertoire
    rep_t.save(Path(args.out) / "transferability-repertoire.npz")
    log("B: TBR without transferability")
    rep_s = run_variant("tbr-sim", simulator(args.nthread), pop_size=pop, generations=gens, seed=args.seed).repertoire
    log("B: testing both repertoires on the reality-gap robot")
    check_t = reality_check(rep_t, real(), by="transferability")
    check_s = reality_check(rep_s, real(), by="quality")
    predicted_tested = -rep_t.transferability[check_t.indices]
    good = int(np.sum(rep_t.transferability > -0.15))
    transfer_errors = -res.transferability.scores()
    out["with_transferability"] = {
        **final(rep_t), "transfers": res.transferability.count, "tested": len(check_t.indices),
        "median_error_cm": 100 * check_t.median_error, "errors_cm": 100 * check_t.errors,
        "predicted_errors_cm": 100 * predicted_tested,
        "fraction_within_15cm": float(np.mean(check_t.errors < 0.15)),
        "predicted_within_15cm": good,
        "transfers_per_controller": res.transferability.count / good if good else None,
        "transfers_per_tested_controller": res.transferability.count / max(1, len(check_t.indices)),
        "median_transfer_error_cm": 100 * float(np.median(transfer_errors)),
        "prediction_correlation": float(np.corrcoef(predicted_tested, check_t.errors)[0, 1])
        if len(check_t.errors) > 2 else None,
    }
    out["without_transferability"] = {
        **final(rep_s), "tested": len(check_s.indices), "median_error_cm": 100 * check_s.median_error,
        "errors_cm": 100 * check_s.errors, "fraction_within_15cm": float(np.mean(check_s.errors < 0.15)),
    }
    results["B"] = out
    plot_transferability_map(rep_t, Path(args.out) / "transferability-map.png")
    plot_part_b(check_t.errors, check_s.errors, Path(args.out))


def plot_part_b(with_t: np.ndarray, without: np.ndarray, where: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4))
    ax.boxplot([100 * with_t, 100 * without])
    ax.set_xticks([1, 2], ["with transferability", "without"])
    ax.set_ylabel("|E_sim - E_real| (cm)")
    ax.set_title("repertoire controllers tested on the reality-gap robot", fontsize=9)
    fig.tight_layout()
    fig.savefig(where / "transferability-accuracy.png", dpi=110)
    plt.close(fig)


# --- C: T-Resilience vs IT&E -------------------------------------------------------------------------------------


def part_c(args: argparse.Namespace, results: dict[str, Any]) -> None:
    from sim.damage import parse

    duty_map = Path(args.duty_map)
    loaded = mapfile.load(duty_map) if duty_map.is_file() else None
    ite_rep = MapRepertoire.of(loaded) if loaded is not None else None
    out: dict[str, Any] = {"budget": args.budget, "generations": args.tres_generations, "pop_size": args.tres_pop,
                           "duty_map": str(duty_map) if ite_rep else None,
                           "duty_map_elites": len(ite_rep) if ite_rep else None,
                           "duty_map_evaluations": loaded.evaluations if loaded is not None else None,
                           "conditions": {}}
    for cond in args.conditions:
        legs = DEFAULT_LEGS.get(cond, [])
        damage = parse(cond, legs=legs)
        log(f"C: {cond} (legs {legs}): T-Resilience, budget {args.budget}")
        robot = RobotEpisodes(lambda damage=damage: sim.make_robot("hexapod", damage=damage), Hexapod24)
        cfg = TResilienceConfig(budget=args.budget, pop_size=args.tres_pop, generations=args.tres_generations,
                                seed=args.seed)
        tres = TResilience(simulator(args.nthread), robot, cfg).run()
        five = RobotEpisodes(lambda damage=damage: sim.make_robot("hexapod", damage=damage), Hexapod24,
                             duration=5.0)(tres.best_params).forward
        first = tres.tests[0]
        # what the same search gives without learning from tests: one test, at its end, of the
        # self-model's fastest gait (T^ is constant before any data)
        ref = TResilience(simulator(args.nthread), robot, TResilienceConfig(
            budget=1, pop_size=args.tres_pop, generations=args.tres_generations, seed=args.seed)).run()
        ref_five = RobotEpisodes(lambda damage=damage: sim.make_robot("hexapod", damage=damage), Hexapod24,
                                 duration=5.0)(ref.best_params).forward
        row: dict[str, Any] = {"legs": legs, "self_model_best": {"simulated_3s_m": ref.tests[0].simulated,
                                                                   "measured_3s_m": ref.best_measured,
                                                                   "measured_5s_m": ref_five},
                               "t_resilience": {
            "tests": len(tres.tests), "best_3s_m": tres.best_measured, "best_5s_m": five,
            "first_test_3s_m": first.measured, "robot_seconds": tres.robot_seconds,
            "best_found_at_test": tres.best_test.index + 1, "curve_3s_m": tres.best_so_far()}}
        if ite_rep is not None:
            log(f"C: {cond}: IT&E on the duty-factor map")
            with sim.make_robot("hexapod", damage=damage) as damaged:
                rec = recover_on_robot(damaged, ite_rep, Walk(), seed=args.seed)
            row["ite"] = {"trials": rec.count, "best_5s_m": rec.best, "stopped": rec.stopped,
                          "first_trial_5s_m": rec.trials[0].measured if rec.trials else None,
                          "robot_seconds": float(sum(t.elapsed for t in rec.trials))}
        out["conditions"][cond] = row
    results["C"] = out


# --- tables for the report -----------------------------------------------------------------------------------


def _f(v: Any, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}f}" if isinstance(v, float) else str(v)


def tables(results: dict[str, Any]) -> str:
    """The report's tables, in Markdown, from a results file."""
    lines: list[str] = []
    if "A" in results:
        a = results["A"]
        lines += [f"Simulation only, {a['evaluations']} evaluations each (population {a['pop_size']}, "
                  f"{a['generations']} generations):", "",
                  "| algorithm | controllers | sparseness (cm) | orientation error (deg) |", "|---|---|---|---|"]
        for name, row in a["final"].items():
            lines.append(f"| {name} | {row['controllers']} | {_f(row['sparseness_cm'])} | "
                         f"{_f(row['orientation_error_deg'])} |")
        for name, row in a.get("populations", {}).items():
            lines.append(f"| {name} population | {a['pop_size']} | {_f(row['sparseness_cm'])} | "
                         f"{_f(row['orientation_error_deg'])} |")
        lines.append("")
    if "B" in results:
        b = results["B"]
        w, wo = b["with_transferability"], b["without_transferability"]
        lines += [f"Against the reality-gap robot (seed {b['reality_gap']}), {b['evaluations']} evaluations, a "
                  f"transfer every {b['transfer_every']} generations:", "",
                  "| repertoire | controllers | transfers | tested | median error (cm) | within 15 cm | "
                  "transfers per controller |", "|---|---|---|---|---|---|---|",
                  f"| with transferability | {w['controllers']} | {w['transfers']} | {w['tested']} | "
                  f"{_f(w['median_error_cm'])} | {_f(w['fraction_within_15cm'])} | "
                  f"{_f(w['transfers_per_controller'], 3)} ({w['predicted_within_15cm']} predicted within 15 cm); "
                  f"{_f(w['transfers_per_tested_controller'])} per tested |",
                  f"| without | {wo['controllers']} | 0 | {wo['tested']} | {_f(wo['median_error_cm'])} | "
                  f"{_f(wo['fraction_within_15cm'])} | - |", "",
                  f"Median error of the transferred controllers during the run: {_f(w['median_transfer_error_cm'])} cm; "
                  f"correlation of predicted and measured error on the tested ones: "
                  f"{_f(w['prediction_correlation'])}.", ""]
    if "C" in results:
        c = results["C"]
        lines += [f"T-Resilience (budget {c['budget']}, population {c['pop_size']}, {c['generations']} "
                  f"generations, 3-s tests) vs IT&E (map {c['duty_map']}, {c['duty_map_elites']} elites, "
                  "5-s trials); forward displacement of the returned gait in 5 s on the damaged robot:", "",
                  "| condition | self-model's best gait | T-Res tests | T-Res best (test no.) | IT&E trials | "
                  "IT&E best | IT&E first trial |", "|---|---|---|---|---|---|---|"]
        for cond, row in c["conditions"].items():
            t, i = row["t_resilience"], row.get("ite", {})
            ref = row.get("self_model_best", {})
            lines.append(f"| {cond} {row['legs'] or ''} | {_f(ref.get('measured_5s_m'))} | {t['tests']} | "
                         f"{_f(t['best_5s_m'])} ({t['best_found_at_test']}) | {i.get('trials', '-')} | "
                         f"{_f(i.get('best_5s_m'))} | {_f(i.get('first_trial_5s_m'))} |")
        lines.append("")
    if "seconds" in results:
        lines.append("Wall time (s): " + ", ".join(f"{k} {v:.0f}" for k, v in results["seconds"].items()))
    return "\n".join(lines)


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
    p.add_argument("--reality-gap", type=int, default=1, help="seed of the reality-gap robot (B)")
    p.add_argument("--transfer-every", type=int, default=6, help="generations between transfers (B)")
    p.add_argument("--conditions", nargs="+", default=["C1", "C2", "C3", "C4", "C5", "C6"])
    p.add_argument("--budget", type=int, default=25, help="T-Resilience tests on the robot (C)")
    p.add_argument("--tres-pop", type=int, default=20)
    p.add_argument("--tres-generations", type=int, default=100)
    p.add_argument("--duty-map", default="sim/maps/hexapod-duty.npz")
    p.add_argument("--algorithms", nargs="*", choices=ALGORITHMS_A, default=list(ALGORITHMS_A),
                   help="which searches of part A to (re)run; the others are read from --cache (none: replot)")
    p.add_argument("--cache", default="/tmp/tbr-validation", help="repertoires of part A, for the plots")
    p.add_argument("--tables", action="store_true", help="print the report's tables from the results and exit")
    args = p.parse_args()
    where = Path(args.out)
    where.mkdir(parents=True, exist_ok=True)
    path = where / "transferability-results.json"
    results: dict[str, Any] = json.loads(path.read_text()) if path.is_file() else {}
    if args.tables:
        print(tables(results))
        return 0
    started = time.perf_counter()
    for part in args.parts:
        t0 = time.perf_counter()
        {"A": part_a, "B": part_b, "C": part_c}[part](args, results)
        results.setdefault("seconds", {})[part] = time.perf_counter() - t0
        path.write_text(json.dumps(to_jsonable(results), indent=1) + "\n")
    log(f"done in {time.perf_counter() - started:.0f} s; wrote {path}")
    return 0 if all(math.isfinite(v) for v in results.get("seconds", {}).values()) else 1


if __name__ == "__main__":
    sys.exit(main())
