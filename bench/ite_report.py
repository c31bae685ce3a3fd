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

Run: ``.venv/bin/python bench/ite_report.py`` (about 10 minutes on two cores; ``--quick`` for a smoke run).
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

import sim
from learning.experiments import compare_on_table, format_spread, recover_on_robot, spread
from learning.ite import Reach, Repertoire, TrialResult, Walk, recover
from learning.mapfile import load
from learning.mboa import ARM, HEXAPOD
from sim.damage import ARM_CONDITIONS

ROOT = Path(__file__).resolve().parents[1]
HEXAPOD_MAP = ROOT / "sim" / "maps" / "hexapod-duty.npz"
ARM_MAP = ROOT / "sim" / "maps" / "arm.npz"
HEXAPOD_CONDITIONS = ("C1", "C2", "C3", "C4", "C5", "C6")
SETTLE = 1.0  # s at the neutral pose between trials, counted in the robot seconds
NOTES = """## Discussion (of the run of 2026-12-15 on the shipped map at 90,200 evaluations)

- **Hexapod, against the targets.** Median 3 trials over C2-C5 (target <= 8) and 88% of the oracle (target
  >= 80%); every run stopped by the alpha rule, none by the cap. Per condition, C5 (two legs missing) falls
  short: 69% [35; 97] of the oracle in 4 [3; 7] trials; C4 (one leg missing) is at 84%. IT&E beats random search
  over the elites and BO with a zero prior at the same budget in every condition (22% and 23% of the oracle over
  C2-C5): the map's prior is what makes a handful of trials enough.
- **Why fewer trials than the thesis (3 vs 8).** The map is young (4,222 elites, best 1.15 m, against about
  13,000 elites and 2.2 m for the original maps), so few cells promise much more than the first trials measure,
  and the alpha rule (best >= 0.9 x max predicted) trips early. The 300-elite subsets are not the reason: on the
  whole map (`--elites 0 --conditions C4 C5 --replicates 2 --hal 0 --no-arm`, 9 minutes) C4 took 2 and 1 trials
  (78% and 93% of the oracle), C5 6 and 2 trials (55% and 96%). The numbers say M-BOA works as specified on
  this map, not that the thesis' figures are reproduced: that needs a map of the original's size and quality.
- **Through the HAL.** The end-to-end runs on `sim.make_robot` (odometry noise, each trial starting where the
  previous one left the robot) take as many trials as the table runs (2.5 [1.4; 4.3] over C2-C5) and reach 80%
  [66; 98] of the oracle: the oracle is measured from the settled start pose, a trial from wherever the last one
  ended, and the damaged robot is sensitive to that.
- **Trial-to-trial noise.** The damaged hexapod's contact dynamics are chaotic: a one-tick (0.088 degree) change
  of the goals changed the 5-s displacement of a damaged tripod gait by about 40 cm
  (`tests/learning/test_ite_emulated.py` compares the emulated robot with the simulated one at the servos'
  resolution for that reason). A single trial is one sample of a wide distribution, which the 0.001 noise of
  the thesis' GP does not model.
- **Arm.** 41 of the 140 targets cannot be reached within 5 cm by any elite of the map on the damaged arm (the
  oracle fails); IT&E succeeds in 78 of the 99 others (79%), median 18 trials, often at the cap. Random search
  (6/140) and BO with a zero prior (14/140) at IT&E's budget show how much of the speed comes from the map. The
  state-based variant (spec 7.1, modelling the end-effector position) does about as well (76/140). Through the
  HAL with a reality gap the arm succeeds less often (11/28): with latency and backlash the simulated arm keeps
  oscillating about 2 cm (up to 6 cm) around its posture, so what a trial measures differs from the kinematics.
""".splitlines()
THESIS = {  # physical hexapod, median [5th; 95th] (spec 4)
    "C1": "3 [2; 5] trials, 24 [16; 41] s", "C6": "3.5 [2; 10] trials",
    "damaged": "8 [3; 16] trials, 66 [24; 134] s over the five damage conditions",
}


def damage_for(condition: str, rng: np.random.Generator) -> str:
    """The condition with its leg(s) drawn at random (C1 has none)."""
    if condition == "C1":
        return "C1"
    if condition == "C5":
        a, b = rng.choice(6, 2, replace=False)
        return f"C5:{a},{b}"
    return f"{condition}:{int(rng.integers(6))}"


def subset(rep: Repertoire, count: int, rng: np.random.Generator) -> Repertoire:
    if count <= 0 or count >= len(rep):
        return rep
    return rep.subset(np.sort(rng.choice(len(rep), count, replace=False)))


def hexapod_section(args: argparse.Namespace, out: Path, hexapod_map: Any) -> tuple[list[dict[str, Any]], list[str]]:
    full = Repertoire.of(hexapod_map)
    meta = hexapod_map.metadata
    task = Walk(duration=float(meta.get("duration") or 5.0))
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


def arm_targets(count: int, rng: np.random.Generator) -> np.ndarray:
    """Targets 0.2-0.55 m from the base, in the half-plane the arm faces (y > 0)."""
    radius = rng.uniform(0.2, 0.55, count)
    angle = rng.uniform(0.1 * np.pi, 0.9 * np.pi, count)
    return np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])


def arm_section(args: argparse.Namespace, out: Path) -> tuple[list[dict[str, Any]], list[str]]:
    rep = Repertoire.of(load(ARM_MAP))
    rows: list[dict[str, Any]] = []
    for ci, (name, conditions) in enumerate(ARM_CONDITIONS.items()):
        endpoints = sim.ArmKinematics(conditions).evaluate(rep.params).endpoints
        targets = arm_targets(args.arm_runs, np.random.default_rng(args.seed + ci))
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


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_hexapod(rows: list[dict[str, Any]], out: Path) -> str:
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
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
    ax1.axhline(8, ls=":", color="k", label="thesis target (median <= 8)")
    ax1.set_ylabel("trials to stop")
    ax1.legend(fontsize=8)
    ax2.set_xticks(range(len(conds)), conds)
    ax2.axhline(0.8, ls=":", color="k")
    ax2.set_ylabel("best found / oracle (median [5th; 95th])")
    ax2.legend(fontsize=8)
    fig.suptitle("Hexapod: IT&E trials and recovered performance, same budget for the baselines")
    fig.tight_layout()
    path = out / "ite-hexapod.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def plot_arm(rows: list[dict[str, Any]], out: Path) -> str:
    plt = _plt()
    names = list(ARM_CONDITIONS)
    fig, ax = plt.subplots(figsize=(11, 4))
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
    fig.tight_layout()
    path = out / "ite-arm.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def _pct(values: list[float]) -> str:
    med, lo, hi = spread(values)
    return "-" if math.isnan(med) else f"{100 * med:.0f}% [{100 * lo:.0f}; {100 * hi:.0f}]"


def hexapod_table(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["| condition | runs | IT&E trials | robot seconds | IT&E / oracle | random / oracle | "
             "zero-prior BO / oracle | oracle (m) | HAL runs: trials, IT&E / oracle |",
             "|---|---|---|---|---|---|---|---|---|"]
    groups = [(c, [r for r in rows if r["condition"] == c]) for c in HEXAPOD_CONDITIONS]
    groups.append(("C2-C5", [r for r in rows if r["condition"] in ("C2", "C3", "C4", "C5")]))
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
            "replicates": args.replicates, "elites": args.elites, "hal": args.hal, "arm_runs": args.arm_runs,
            "arm_hal": args.arm_hal, "seed": args.seed, "bench_line": args.bench_line}


def write_report(info: dict[str, Any], hexa: list[dict[str, Any]], arm: list[dict[str, Any]],
                 figures: list[str], out: Path) -> Path:
    damaged = [r for r in hexa if r["condition"] in ("C2", "C3", "C4", "C5")]
    med_trials = spread([r["trials"] for r in damaged])[0]
    med_ratio = spread([r["ite_ratio"] for r in damaged])[0]
    text = [
        "# Intelligent Trial and Error: the thesis table in simulation",
        "",
        "Regenerate with `.venv/bin/python bench/ite_report.py "
        f"--map {info['map']} --replicates {info['replicates']} --elites {info['elites']} --hal {info['hal']} "
        f"--arm-runs {info['arm_runs']} --seed {info['seed']}` ({info['elapsed'] / 60:.0f} min on two shared cores); "
        "the raw rows are in `docs/ite-report.json` (`--render` rewrites this page from them).",
        "",
        "## Setup",
        "",
        f"- Hexapod map: `{info['map']}`{info.get('map_source', '')} (written {info['map_written']}): "
        f"{info['map_elites']} elites, "
        f"{info['map_evaluations']} evaluations, best {info['map_best']:.2f} m in 5 s "
        "(the original maps: about 13,000 elites, 2.1-2.3 m, from 40 M evaluations).",
        f"- Each hexapod scenario draws its damaged leg(s), a reality gap (`sim.RealityGap`: friction, masses, "
        f"servo gains, backlash, latency) and a subset of {info['elites']} elites of the map, so that the oracle "
        "(every elite measured on the damaged robot with the batched simulator) fits two cores. IT&E and the "
        "baselines run on that table; the baselines get IT&E's trial count as their budget (random search: "
        "elites drawn without replacement; BO with a zero prior: same kernel, noise and kappa, no alpha rule).",
        f"- {info['hal']} scenario(s) per condition also ran end to end on `sim.make_robot` (HAL episodes with "
        "odometry noise, each trial starting where the previous one left the robot): the `HAL runs` column.",
        f"- M-BOA: the thesis values, hexapod rho {HEXAPOD.length_scale}, noise {HEXAPOD.noise}, "
        f"kappa {HEXAPOD.kappa}, alpha {HEXAPOD.alpha}, at most {HEXAPOD.max_trials} trials; arm rho "
        f"{ARM.length_scale}, noise {ARM.noise}, kappa {ARM.kappa}, stop within 5 cm or {ARM.max_trials} trials.",
        f"- Robot seconds: {SETTLE:g} s at the neutral pose plus the episode (5 s hexapod, 3 s arm) per trial.",
        "- Statistics: median [5th; 95th percentile] over scenarios.",
        "",
        "## Hexapod",
        "",
        *hexapod_table(hexa),
        "",
        f"![hexapod]({figures[0]})",
        "",
        f"Thesis (physical robot): undamaged {THESIS['C1']}; makeshift repair {THESIS['C6']}; {THESIS['damaged']}.",
        "",
        f"Against the targets: median trials over C2-C5 {med_trials:.1f} (target <= 8), median recovered "
        f"performance {100 * med_ratio:.0f}% of the oracle (target >= 80%).",
        "",
        "## Arm (14 conditions)",
        "",
        *arm_table(arm),
        "",
        f"![arm]({figures[1]})",
        "",
        *NOTES,
        "",
        "## M-BOA iteration time",
        "",
        f"`{info['bench_line']}` (bench/bench_mboa.py: GP update + UCB over a 15,625-cell map; target <= 10 ms).",
        "",
    ]
    path = out / "ite-report.md"
    path.write_text("\n".join(text) + "\n")
    (out / "ite-report.json").write_text(json.dumps({"info": info, "hexapod": hexa, "arm": arm}, indent=1,
                                                    default=float) + "\n")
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
    parser.add_argument("--render", action="store_true", help="rewrite the page and plots from --out's JSON")
    args = parser.parse_args()
    out = Path(args.out)
    if args.render:
        saved = json.loads((out / "ite-report.json").read_text())
        figures = [plot_hexapod(saved["hexapod"], out), plot_arm(saved["arm"], out)]
        print(f"wrote {write_report(saved['info'], saved['hexapod'], saved['arm'], figures, out)}")
        return
    if args.map_label is None:
        args.map_label = "sim/maps/hexapod-duty.npz" if Path(args.map) == HEXAPOD_MAP else Path(args.map).name
    if args.quick:
        args.replicates, args.elites, args.arm_runs, args.arm_hal = 1, 40, 2, 1
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    args.bench_line = subprocess.run([sys.executable, str(ROOT / "bench" / "bench_mboa.py")], capture_output=True,
                                     text=True, check=True).stdout.strip()
    hexapod_map = load(args.map)  # once: a map still being built is replaced on disk as it grows
    arm, arm_figs = ([], ["ite-arm.png"]) if args.no_arm else arm_section(args, out)
    hexa, hexa_figs = hexapod_section(args, out, hexapod_map)
    info = map_info(args, hexapod_map)
    info["elapsed"] = time.perf_counter() - start
    path = write_report(info, hexa, arm, hexa_figs + arm_figs, out)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
