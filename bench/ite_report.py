"""Regenerate docs/ite-report.md: the thesis' IT&E table at a scale two cores can run.

Hexapod: per damage condition (C1-C6), ``--replicates`` scenarios; each draws its own damaged leg(s), its own
reality gap (the "real robot") and its own ``--elites``-elite subset of the shipped duty-factor map. Every elite
of the subset is measured on the damaged robot with the batched simulator (the oracle's exhaustive table);
IT&E, random search over the elites and BO with a zero prior then run on that table, the baselines with IT&E's
trial count as budget. One scenario per condition is also run end to end through the HAL (``sim.make_robot``:
odometry noise, the robot starting each trial where the last one left it).

Arm: per condition (the 14 of spec 1.3), ``--arm-runs`` targets drawn in the arm's reach; trials are scored on
the damaged arm's kinematics (the arm map is built on them); ``--arm-hal`` of them also run through the HAL
with a reality gap. Success is a measured end effector within 5 cm of the target. The state-based variant
(spec 7.1) models the end-effector position (two outputs, prior: the map's intact positions) instead of the
score.

Run: ``.venv/bin/python bench/ite_report.py`` (about 10 minutes on two cores; ``--quick`` for a smoke run). It
writes ``ite-report.json`` and the page from it; ``--from-json docs/ite-report.json`` rewrites the page from a
stored run without running anything.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import wilcoxon

import sim
from learning.archive import Elites
from learning.experiments import compare_on_table, format_spread, recover_on_robot, spread
from learning.ite import TrialResult, recover
from learning.mapfile import load
from learning.mboa import ARM, HEXAPOD
from learning.stats import compare_successes, proportion_ci
from sim.damage import ARM_CONDITIONS
from tools.common import provenance_text, run_provenance
from tools.plots import figure, save
from tools.protocol_analysis import THESIS_MAPS, THESIS_SECONDS, THESIS_TRIALS
from tools.scenarios import Reach, Walk, reach_targets

ROOT = Path(__file__).resolve().parents[1]
HEXAPOD_MAP = ROOT / "sim" / "maps" / "hexapod-duty.npz"
ARM_MAP = ROOT / "sim" / "maps" / "arm.npz"
HEXAPOD_CONDITIONS = ("C1", "C2", "C3", "C4", "C5", "C6")
SETTLE = 1.0  # s at the neutral pose between trials, counted in the robot seconds
DAMAGED = ("C2", "C3", "C4", "C5")  # the conditions the targets and the thesis' damaged figures are about
HEXAPOD_FIGURE, ARM_FIGURE = "ite-hexapod.png", "ite-arm.png"

# The original's published results (one source for every report: tools.protocol_analysis).
THESIS_UNDAMAGED = {"trials": THESIS_TRIALS["C1"], "seconds": THESIS_SECONDS["C1"]}
THESIS_REPAIRED = {"trials": THESIS_TRIALS["C6"]}  # the makeshift repair (C6)
THESIS_DAMAGED = {"trials": THESIS_TRIALS["C2-C6"], "seconds": THESIS_SECONDS["C2-C6"]}  # the five damage conditions
# What this report checks over C2-C5: at most the thesis' median trials, at least this share of the oracle.
TARGET_TRIALS = THESIS_DAMAGED["trials"][0]
TARGET_RATIO = 0.8


def hexapod_task(meta: dict[str, Any]) -> Walk:
    """Trials as long as the map's episodes."""
    return Walk(duration=float(meta.get("duration") or 5.0))


def damage_for(condition: str, rng: np.random.Generator) -> str:
    """The condition with its leg(s) drawn at random (C1 has none)."""
    if condition == "C1":
        return "C1"
    if condition == "C5":
        a, b = rng.choice(6, 2, replace=False)
        return f"C5:{a},{b}"
    return f"{condition}:{int(rng.integers(6))}"


def subset(rep: Elites, count: int, rng: np.random.Generator) -> Elites:
    if count <= 0 or count >= len(rep):
        return rep
    return rep.subset(np.sort(rng.choice(len(rep), count, replace=False)))


def hexapod_section(args: argparse.Namespace, out: Path, hexapod_map: Any) -> tuple[list[dict[str, Any]], list[str]]:
    full = Elites.of(hexapod_map)
    task = hexapod_task(hexapod_map.metadata)
    seconds = task.duration + SETTLE
    rows: list[dict[str, Any]] = []
    for ci, condition in enumerate(HEXAPOD_CONDITIONS):
        if condition not in args.conditions:
            continue
        for r in range(args.replicates):
            seed = args.seed + 1000 * ci + r
            rng = np.random.default_rng(seed)
            damage = damage_for(condition, rng)
            rep = subset(full, args.elites, rng)
            gap = seed
            t0 = time.perf_counter()
            batch = sim.BatchSimulator(damage=None if damage == "C1" else damage, reality_gap=gap,
                                       duration=task.duration, nthread=args.threads)
            try:
                table = np.asarray(batch.evaluate(rep.params).forward, dtype=float)
            finally:
                batch.close()
            cmp = compare_on_table(table, rep, task, seed=seed, episode_seconds=seconds)
            row = {"condition": condition, "damage": damage, "gap": gap, "elites": len(rep),
                   "map_best": float(rep.performance.max()), "oracle_seconds_wall": time.perf_counter() - t0,
                   **cmp.row()}
            if r < args.hal:
                with sim.make_robot("hexapod", damage=None if damage == "C1" else damage, reality_gap=gap,
                                    seed=seed) as robot:
                    hal = recover_on_robot(robot, rep, task, seed=seed, settle=SETTLE)
                row.update(hal_trials=hal.count, hal_best=hal.best, hal_ratio=cmp.ratio(hal),
                           hal_seconds=hal.robot_seconds, hal_stopped=hal.stopped)
            rows.append(row)
            print(f"hexapod {damage:8s} gap {gap:5d}: IT&E {cmp.ite.count:2d} trials {cmp.ite.best:.3f} m, "
                  f"oracle {cmp.oracle.best:.3f} m, random {cmp.random.best:.3f}, zero prior {cmp.zero_prior.best:.3f}"
                  + (f"; HAL {row['hal_trials']} trials {row['hal_best']:.3f} m" if "hal_trials" in row else ""),
                  flush=True)
    figures = [plot_hexapod(rows, out)]
    return rows, figures


def arm_section(args: argparse.Namespace, out: Path) -> tuple[list[dict[str, Any]], list[str]]:
    rep = Elites.of(load(ARM_MAP))
    rows: list[dict[str, Any]] = []
    for ci, (name, conditions) in enumerate(ARM_CONDITIONS.items()):
        endpoints = sim.ArmKinematics(conditions).evaluate(rep.params).endpoints
        targets = reach_targets(args.arm_runs, np.random.default_rng(args.seed + ci))
        for r, target in enumerate(targets):
            task = Reach(target)
            seed = args.seed + 100 * ci + r
            table = -np.linalg.norm(endpoints - target, axis=1)
            cmp = compare_on_table(table, rep, task, seed=seed, episode_seconds=task.duration + SETTLE)
            seconds = task.duration + SETTLE
            state = recover(lambda c, e=endpoints, t=table, s=seconds: TrialResult(float(t[c]), s, 0.0, e[c]),
                            rep, task, seed=seed, model="state")
            row = {"condition": name, "target": target.tolist(), **cmp.row(),
                   "state_trials": state.count, "state_success": state.best >= -0.05,
                   "success": cmp.ite.best >= -0.05, "oracle_success": cmp.oracle.best >= -0.05,
                   "random_success": cmp.random.best >= -0.05, "zero_prior_success": cmp.zero_prior.best >= -0.05}
            if r < args.arm_hal:
                with sim.make_robot("arm", damage=conditions, reality_gap=seed, seed=seed) as robot:
                    hal = recover_on_robot(robot, rep, task, seed=seed, settle=SETTLE)
                row.update(hal_trials=hal.count, hal_best=hal.best, hal_success=hal.best >= -0.05)
            rows.append(row)
        done = [x for x in rows if x["condition"] == name]
        print(f"arm {name:16s}: success {sum(x['success'] for x in done)}/{len(done)}, "
              f"trials {format_spread([x['trials'] for x in done])}", flush=True)
    return rows, [plot_arm(rows, out)]


# --- plots and tables -----------------------------------------------------------------------------


def plot_hexapod(rows: list[dict[str, Any]], out: Path) -> str:
    fig, (ax1, ax2) = figure(2, 5.5, 4)
    conds = list(HEXAPOD_CONDITIONS)
    for i, c in enumerate(conds):
        rs = [r for r in rows if r["condition"] == c]
        ax1.scatter(np.full(len(rs), i) + np.random.default_rng(i).uniform(-0.12, 0.12, len(rs)),
                    [r["trials"] for r in rs], s=14, color="C0")
        for k, (key, color) in enumerate([("ite_ratio", "C0"), ("zero_prior_ratio", "C1"), ("random_ratio", "C2")]):
            vals = [r[key] for r in rs if math.isfinite(r[key])]
            if vals:
                med, lo, hi = spread(vals)
                ax2.errorbar(i + (k - 1) * 0.22, med, yerr=[[med - lo], [hi - med]], fmt="o", color=color,
                             label={"ite_ratio": "IT&E", "zero_prior_ratio": "BO, zero prior",
                                    "random_ratio": "random elites"}[key] if i == 0 else None)
    ax1.set_xticks(range(len(conds)), conds)
    ax1.axhline(TARGET_TRIALS, ls=":", color="k", label=f"target (median <= {TARGET_TRIALS:g}, the thesis' median)")
    ax1.set_ylabel("trials to stop")
    ax1.legend(fontsize=8)
    ax2.set_xticks(range(len(conds)), conds)
    ax2.axhline(TARGET_RATIO, ls=":", color="k")
    ax2.set_ylabel("best found / oracle (median [5th; 95th])")
    ax2.legend(fontsize=8)
    fig.suptitle("Hexapod: IT&E trials and recovered performance, same budget for the baselines")
    return save(fig, out / HEXAPOD_FIGURE, dpi=110).name


def plot_arm(rows: list[dict[str, Any]], out: Path) -> str:
    names = list(ARM_CONDITIONS)
    fig, (ax,) = figure(1, 11, 4)
    width = 0.16
    for k, (key, label) in enumerate([("success", "IT&E"), ("state_success", "state-based IT&E"),
                                      ("zero_prior_success", "BO, zero prior"), ("random_success", "random elites"),
                                      ("oracle_success", "oracle")]):
        rate = [np.mean([r[key] for r in rows if r["condition"] == n]) for n in names]
        ax.bar(np.arange(len(names)) + (k - 2) * width, rate, width, label=label)
    ax.set_xticks(range(len(names)), names, rotation=35, ha="right", fontsize=8)
    ax.set_ylabel("success rate (within 5 cm)")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8, ncol=5)
    ax.set_title("Arm: success within 5 cm, 14 damage conditions (baselines at IT&E's budget)")
    return save(fig, out / ARM_FIGURE, dpi=110).name


def _pct(values: list[float]) -> str:
    med, lo, hi = spread(values)
    return "-" if math.isnan(med) else f"{100 * med:.0f}% [{100 * lo:.0f}; {100 * hi:.0f}]"


def hexapod_table(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["| condition | runs | IT&E trials | robot seconds | IT&E / oracle | random / oracle | "
             "zero-prior BO / oracle | oracle (m) | HAL runs: trials, IT&E / oracle |",
             "|---|---|---|---|---|---|---|---|---|"]
    groups = [(c, [r for r in rows if r["condition"] == c]) for c in HEXAPOD_CONDITIONS]
    groups.append(("C2-C5", [r for r in rows if r["condition"] in DAMAGED]))
    for name, rs in groups:
        hal = [r for r in rs if "hal_trials" in r]
        hal_text = (f"{format_spread([r['hal_trials'] for r in hal])}, {_pct([r['hal_ratio'] for r in hal])}"
                    if hal else "-")
        lines.append(
            f"| {name} | {len(rs)} | {format_spread([r['trials'] for r in rs])} | "
            f"{format_spread([r['seconds'] for r in rs], 0)} | {_pct([r['ite_ratio'] for r in rs])} | "
            f"{_pct([r['random_ratio'] for r in rs])} | {_pct([r['zero_prior_ratio'] for r in rs])} | "
            f"{format_spread([r['oracle_best'] for r in rs], 2)} | {hal_text} |")
    return lines


def arm_table(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["| condition | runs | oracle success | IT&E success (where the oracle succeeds) | IT&E trials | "
             "robot seconds | best distance (cm) | random success | zero-prior BO success | "
             "state-based IT&E: success, trials | HAL runs: success, trials |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    groups = [(n, [r for r in rows if r["condition"] == n]) for n in ARM_CONDITIONS]
    groups.append(("all", rows))
    for name, rs in groups:
        hal = [r for r in rs if "hal_trials" in r]
        hal_text = (f"{sum(r['hal_success'] for r in hal)}/{len(hal)}, "
                    f"{format_spread([r['hal_trials'] for r in hal])}" if hal else "-")
        feasible = [r for r in rs if r["oracle_success"]]
        lines.append(
            f"| {name} | {len(rs)} | {len(feasible)}/{len(rs)} | {sum(r['success'] for r in rs)}/{len(rs)} "
            f"({sum(r['success'] for r in feasible)}/{len(feasible)}) | "
            f"{format_spread([r['trials'] for r in rs])} | {format_spread([r['seconds'] for r in rs], 0)} | "
            f"{format_spread([-100 * r['ite_best'] for r in rs])} | {sum(r['random_success'] for r in rs)}/{len(rs)} | "
            f"{sum(r['zero_prior_success'] for r in rs)}/{len(rs)} | "
            f"{sum(r['state_success'] for r in rs)}/{len(rs)}, {format_spread([r['state_trials'] for r in rs])} | "
            f"{hal_text} |")
    return lines


def map_info(args: argparse.Namespace, full: Any) -> dict[str, Any]:
    """What the report says about the run and the hexapod map (kept in the JSON so it can be re-rendered)."""
    meta = full.metadata
    return {"map": args.map_label, "map_written": meta.get("written", "undated"), "map_elites": len(full),
            "map_evaluations": meta.get("evaluations"), "map_best": float(full.performance.max()),
            "episode_s": hexapod_task(meta).duration,
            "replicates": args.replicates, "elites": args.elites, "hal": args.hal, "arm_runs": args.arm_runs,
            "arm_hal": args.arm_hal, "seed": args.seed, "bench_line": args.bench_line,
            "provenance": args.provenance}


def _n(x: float) -> str:
    """A median as the prose writes it: one decimal at most."""
    return f"{round(x, 1):g}"


def _ref(values: tuple[float, float, float]) -> str:
    """A thesis figure, ``median [5th; 95th]``."""
    return "{:g} [{:g}; {:g}]".format(*values)


def _than(value: float, reference: float, fewer: str, more: str) -> str:
    return "as many as" if round(value, 1) == round(reference, 1) else fewer if value < reference else more


def _median(rows: list[dict[str, Any]], key: str) -> float:
    return spread([r[key] for r in rows])[0]


def _paired_test(rows: list[dict[str, Any]]) -> str:
    """IT&E against each baseline on the same scenarios: one-sided Wilcoxon signed-rank tests."""
    ite = np.array([r["ite_ratio"] for r in rows])
    ps = [wilcoxon(ite, [r[key] for r in rows], alternative="greater").pvalue
          if np.any(ite != np.array([r[key] for r in rows])) else 1.0 for key in ("random_ratio", "zero_prior_ratio")]
    return (f"IT&E above each, one-sided Wilcoxon signed-rank over the {len(rows)} scenarios: p = {ps[0]:.2g} and "
            f"{ps[1]:.2g}")


def hexapod_findings(info: dict[str, Any], hexa: list[dict[str, Any]]) -> list[str]:
    """The hexapod's findings: every figure, and the direction of every comparison, from the rows."""
    damaged = [r for r in hexa if r["condition"] in DAMAGED]
    if not damaged:
        return []
    conditions = [c for c in HEXAPOD_CONDITIONS if any(r["condition"] == c for r in hexa)]
    by = {c: [r for r in hexa if r["condition"] == c] for c in conditions}
    trials, ratio = _median(damaged, "trials"), _median(damaged, "ite_ratio")
    alpha = sum(r["stopped"].startswith("alpha") for r in hexa)
    capped = sum(r["stopped"].startswith("cap") for r in hexa)
    short = [f"{c} ({_pct([r['ite_ratio'] for r in by[c]])} of the oracle in "
             f"{format_spread([r['trials'] for r in by[c]])} trials)"
             for c in conditions if _median(by[c], "ite_ratio") < TARGET_RATIO]
    behind = [c for c in conditions
              if _median(by[c], "ite_ratio") <= max(_median(by[c], "random_ratio"), _median(by[c], "zero_prior_ratio"))]
    target = ("Below the performance target: " + "; ".join(short) + "." if short else
              "Every condition reaches the performance target.")
    where = ("every condition" if not behind else
             f"{len(conditions) - len(behind)} of the {len(conditions)} conditions (not in {', '.join(behind)})")
    lines = [
        f"- **Hexapod, against the targets.** Median {_n(trials)} trials over C2-C5 (target <= {TARGET_TRIALS:g}) "
        f"and {100 * ratio:.0f}% of the oracle (target >= {100 * TARGET_RATIO:.0f}%); of the {len(hexa)} runs, "
        f"{alpha} stopped by the alpha rule and {capped} at the {HEXAPOD.max_trials}-trial cap. {target} "
        f"IT&E beats random search over the elites and BO with a zero prior at the same budget in {where}; over "
        f"C2-C5 they reach {100 * _median(damaged, 'random_ratio'):.0f}% and "
        f"{100 * _median(damaged, 'zero_prior_ratio'):.0f}% of the oracle ({_paired_test(damaged)})"
        + (": the map's prior is what makes a handful of trials enough." if not behind else "."),
    ]
    thesis = THESIS_DAMAGED["trials"]
    smaller = info["map_elites"] < THESIS_MAPS["elites"][0] and info["map_best"] < THESIS_MAPS["best_m"][0]
    lines.append(
        f"- **Trials against the thesis.** {_n(trials)} trials over C2-C5, "
        f"{_than(trials, thesis[0], 'fewer than', 'more than')} the thesis' {_ref(thesis)} on the physical robot. "
        f"The map has {info['map_elites']:,} elites, best {info['map_best']:.2f} m, against "
        "{:,}-{:,} elites and {:.2f}-{:.2f} m for the original maps".format(*THESIS_MAPS["elites"],
                                                                        *THESIS_MAPS["best_m"])
        + (f": with fewer and slower elites, fewer cells promise much more than the first trials measure, and "
           f"the alpha rule (best >= {HEXAPOD.alpha} x max predicted) trips early. The numbers say that M-BOA "
           "works as specified on this map, not that the thesis' figures are reproduced: that needs a map of "
           "the original's size and quality." if smaller and trials < thesis[0] else ".")
        + (f" Whether the {info['elites']}-elite subsets play a part shows on the whole map (`--elites 0 --conditions C4 C5 "
           "--hal 0 --no-arm`)." if info["elites"] else ""))
    hal = [r for r in damaged if "hal_trials" in r]
    if hal:
        hal_ratio, table_ratio = _median(hal, "hal_ratio"), _median(hal, "ite_ratio")
        lines.append(
            "- **Through the HAL.** The end-to-end runs on `sim.make_robot` (odometry noise, each trial starting "
            f"where the previous one left the robot) take {format_spread([r['hal_trials'] for r in hal])} trials "
            f"over C2-C5, {_than(_median(hal, 'hal_trials'), _median(hal, 'trials'), 'fewer than', 'more than')} "
            f"the same scenarios on the table ({format_spread([r['trials'] for r in hal])}), and reach "
            f"{_pct([r['hal_ratio'] for r in hal])} of the oracle against {_pct([r['ite_ratio'] for r in hal])}"
            + (": the oracle is measured from the settled start pose, a trial from wherever the last one ended, "
               "and the damaged robot is sensitive to that." if hal_ratio < table_ratio else "."))
    lines.append(
        "- **Trial-to-trial noise.** The damaged hexapod's contact dynamics are chaotic: a change of the goals by "
        "one servo tick can move a damaged gait's displacement by centimetres (`tests/learning/test_ite_emulated.py` "
        "compares the emulated robot with the simulated one at the servos' resolution for that reason). A single "
        f"trial is one sample of a wide distribution, which the {HEXAPOD.noise:g} noise of the thesis' GP does "
        "not model.")
    return lines


def _rate_ci(successes: int, n: int) -> str:
    lo, hi = proportion_ci(successes, n)
    return f"95% CI {100 * lo:.0f}-{100 * hi:.0f}%"


def _successes_verdict(arm: list[dict[str, Any]]) -> str:
    """Whether IT&E succeeds more often than each baseline, by an exact McNemar test over the paired runs."""
    parts = []
    for key, name in (("random_success", "random search"), ("zero_prior_success", "BO with a zero prior")):
        test = compare_successes([r["success"] for r in arm], [r[key] for r in arm])
        verdict = "more often than" if test.significant else "not significantly more often than"
        parts.append(f"IT&E succeeds {verdict} {name} (exact McNemar, p = {test.p:.2g})")
    return "; ".join(parts) + "."


def arm_findings(arm: list[dict[str, Any]]) -> list[str]:
    """The arm's findings, from the rows."""
    if not arm:
        return []
    n = len(arm)
    radius = -100 * ARM.threshold
    feasible = [r for r in arm if r["oracle_success"]]
    ite = sum(r["success"] for r in arm)
    reached = sum(r["success"] for r in feasible)
    capped = sum(r["stopped"].startswith("cap") for r in arm)
    random, zero, state = (sum(r[k] for r in arm) for k in ("random_success", "zero_prior_success", "state_success"))
    hal = [r for r in arm if "hal_trials" in r]
    hal_success, table_success = sum(r["hal_success"] for r in hal), sum(r["success"] for r in hal)
    text = (
        f"- **Arm.** {n - len(feasible)} of the {n} targets cannot be reached within {radius:g} cm by any elite of "
        f"the map on the damaged arm (the oracle fails); IT&E succeeds in {reached} of the {len(feasible)} others "
        f"({100 * reached / max(1, len(feasible)):.0f}%), median {_n(_median(arm, 'trials'))} trials, {capped} of "
        f"the {n} runs ending at the {ARM.max_trials}-trial cap. IT&E succeeds in {ite}/{n} "
        f"({_rate_ci(ite, n)}), random search in {random}/{n} ({_rate_ci(random, n)}) and BO with a zero prior "
        f"in {zero}/{n} ({_rate_ci(zero, n)}) at IT&E's budget; "
        + _successes_verdict(arm) + " "
        + f"The state-based variant (spec 7.1, modelling the end-effector position) succeeds in {state}/{n}, "
        f"IT&E in {ite}/{n}.")
    if hal:
        text += (f" Through the HAL with a reality gap the arm succeeds in {hal_success}/{len(hal)} runs, against "
                 f"{table_success}/{len(hal)} for the same targets on the kinematics"
                 + (": with latency and backlash the simulated arm does not hold its posture still, so what a "
                    "trial measures differs from the kinematics the map was built on." if hal_success < table_success
                    else "."))
    return [text]


def render(saved: dict[str, Any]) -> str:
    """The page for a results file (``{"info", "hexapod", "arm"}``): tables, figures and findings all computed
    from it, so that it is rewritten, never edited, when the numbers change."""
    info, hexa, arm = saved["info"], saved["hexapod"], saved["arm"]
    maps = THESIS_MAPS
    episode = info.get("episode_s", Walk().duration)  # runs before it was stored used the default
    text = [
        "# Intelligent Trial and Error: the thesis table in simulation",
        "",
        "Regenerate with `.venv/bin/python bench/ite_report.py "
        f"--map {info['map']} --replicates {info['replicates']} --elites {info['elites']} --hal {info['hal']} "
        f"--arm-runs {info['arm_runs']} --arm-hal {info['arm_hal']} --seed {info['seed']}` "
        f"({info['elapsed'] / 60:.0f} min on two shared cores); the raw rows are in `docs/ite-report.json`, and "
        "`.venv/bin/python bench/ite_report.py --from-json docs/ite-report.json` rewrites this page from them "
        "(`--plots` also redraws the figures).",
        "",
        "## Setup",
        "",
        f"- Hexapod map: `{info['map']}`{info.get('map_source', '')} (written {info['map_written']}): "
        f"{info['map_elites']} elites, {info['map_evaluations']} evaluations, best {info['map_best']:.2f} m in "
        f"{episode:g} s (the original maps: "
        f"{maps['elites'][0]:,}-{maps['elites'][1]:,} elites, {maps['best_m'][0]:.2f}-{maps['best_m'][1]:.2f} m, "
        f"from about {maps['evaluations'] / 1e6:g} M evaluations each).",
        *([f"- Ran on {provenance_text(info['provenance'])}."] if "provenance" in info else []),
        "- Each hexapod scenario draws its damaged leg(s), a reality gap (`sim.RealityGap`: the real robot's finer "
        "physics, servos varied around the MX-28 model, bus delays, sensor noise, body and floor perturbations) "
        f"and a subset of {info['elites']} elites of the map, so that the oracle "
        "(every elite measured on the damaged robot with the batched simulator) fits two cores. IT&E and the "
        "baselines run on that table; the baselines get IT&E's trial count as their budget (random search: "
        "elites drawn without replacement; BO with a zero prior: same kernel, noise and kappa, no alpha rule).",
        f"- {info['hal']} scenario(s) per condition also ran end to end on `sim.make_robot` (HAL episodes with "
        "odometry noise, each trial starting where the previous one left the robot): the `HAL runs` column.",
        f"- M-BOA: the thesis values, hexapod rho {HEXAPOD.length_scale}, noise {HEXAPOD.noise}, "
        f"kappa {HEXAPOD.kappa}, alpha {HEXAPOD.alpha}, at most {HEXAPOD.max_trials} trials; arm rho "
        f"{ARM.length_scale}, noise {ARM.noise}, kappa {ARM.kappa}, stop within {-100 * ARM.threshold:g} cm or "
        f"{ARM.max_trials} trials.",
        f"- Robot seconds: {SETTLE:g} s at the neutral pose plus the episode ({episode:g} s "
        f"hexapod, {Reach(np.zeros(2)).duration:g} s arm) per trial.",
        "- Statistics: median [5th; 95th percentile] over scenarios.",
        "",
        "## Hexapod",
        "",
        *hexapod_table(hexa),
        "",
        f"![hexapod]({HEXAPOD_FIGURE})",
        "",
        f"Thesis (physical robot, spec 4): undamaged {_ref(THESIS_UNDAMAGED['trials'])} trials, "
        f"{_ref(THESIS_UNDAMAGED['seconds'])} s; makeshift repair {_ref(THESIS_REPAIRED['trials'])} trials; "
        f"{_ref(THESIS_DAMAGED['trials'])} trials, {_ref(THESIS_DAMAGED['seconds'])} s over the five damage "
        "conditions.",
        "",
    ]
    if arm:
        text += [f"## Arm ({len({r['condition'] for r in arm})} conditions)", "",
                 "One map, the baselines at IT&E's own trial count; `docs/protocol-arm/report.md` runs the same "
                 "conditions from several maps on reality-gap arms through the HAL, each baseline with its own "
                 "budget. This table adds state-based IT&E.", "", *arm_table(arm), "", f"![arm]({ARM_FIGURE})", ""]
    findings = hexapod_findings(info, hexa) + arm_findings(arm)
    if findings:
        text += ["## Discussion", "", *findings, ""]
    text += ["## M-BOA iteration time", "",
             f"`{info['bench_line']}` (bench/bench_mboa.py: one GP update and UCB over a full map).", ""]
    return "\n".join(text)


def write_report(saved: dict[str, Any], out: Path) -> Path:
    path = out / "ite-report.md"
    path.write_text(render(saved))
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=5, help="hexapod scenarios per condition")
    parser.add_argument("--elites", type=int, default=200, help="elites per hexapod scenario (0: all)")
    parser.add_argument("--hal", type=int, default=1, help="hexapod scenarios per condition also run on the HAL")
    parser.add_argument("--arm-runs", type=int, default=10, help="targets per arm condition")
    parser.add_argument("--arm-hal", type=int, default=2, help="arm targets per condition also run on the HAL")
    parser.add_argument("--map", default=str(HEXAPOD_MAP), help="hexapod duty-factor map")
    parser.add_argument("--map-label", default=None, help="how the report names the map (default: its path)")
    parser.add_argument("--conditions", nargs="+", default=list(HEXAPOD_CONDITIONS), choices=HEXAPOD_CONDITIONS,
                        help="hexapod conditions to run")
    parser.add_argument("--no-arm", action="store_true", help="skip the arm section")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=str(ROOT / "docs"))
    parser.add_argument("--quick", action="store_true", help="smoke run: 1 replicate, 40 elites, 2 arm targets")
    parser.add_argument("--from-json", type=Path, metavar="FILE",
                        help="run nothing: rewrite --out's page from a results file of an earlier run")
    parser.add_argument("--plots", action="store_true", help="with --from-json, also redraw the figures")
    args = parser.parse_args()
    out = Path(args.out)
    if args.from_json:
        saved = json.loads(args.from_json.read_text())
        if args.plots:
            plot_hexapod(saved["hexapod"], out)
            plot_arm(saved["arm"], out)
        print(f"wrote {write_report(saved, out)}")
        return
    if args.map_label is None:
        args.map_label = ("sim/maps/hexapod-duty.npz" if Path(args.map).resolve() == HEXAPOD_MAP.resolve()
                          else Path(args.map).name)
    if args.quick:
        args.replicates, args.elites, args.arm_runs, args.arm_hal = 1, 40, 2, 1
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    args.provenance = run_provenance()  # the code the run starts on: commits made while it runs are not its
    args.bench_line = subprocess.run([sys.executable, str(ROOT / "bench" / "bench_mboa.py")], capture_output=True,
                                     text=True, check=True).stdout.strip()
    hexapod_map = load(args.map)  # once: a map still being built is replaced on disk as it grows
    arm = [] if args.no_arm else arm_section(args, out)[0]
    hexa = hexapod_section(args, out, hexapod_map)[0]
    info = map_info(args, hexapod_map)
    info["elapsed"] = time.perf_counter() - start
    saved = {"info": info, "hexapod": hexa, "arm": arm}
    (out / "ite-report.json").write_text(json.dumps(saved, indent=1, default=float) + "\n")
    print(f"wrote {write_report(saved, out)}")


if __name__ == "__main__":
    main()
