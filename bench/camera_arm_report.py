"""Regenerate docs/camera-arm-report.md: the camera-arm experiment (spec 7.4) and the worth of each of its parts.

For each of ``--poses`` camera poses (camera seeds ``--seed`` onwards) and each of ``--damages``: a simulated
arm with that damage and a reality gap, 20 targets drawn in the camera's view (a share of them near its
border), and every variant of ``tools.camera_arm.VARIANTS`` on the same arm, camera and targets: the full
method (state GP with the learned affine prior, blacklists, data kept across targets), each part taken away,
and the reward-based IT&E per target. The affine check of each camera (how far an affine map is from its
perspective over the workspace) and the GP's update time (``bench/bench_learned_prior.py``) go with them.

Run: ``nice .venv/bin/python bench/camera_arm_report.py [--poses 10] [--damages stuck4 offset3 stuck2+offset5]``.
Each finished run is appended to ``--checkpoint`` (one JSON line); a rerun with the same options skips them,
so an interrupted ablation resumes. It writes ``camera-arm-report.json``, the page and its figures;
``--from-json docs/camera-arm-report.json`` rewrites the page from stored results without running anything
(``--plots`` also redraws the figures).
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
from scipy.stats import mannwhitneyu

from learning.experiments import format_spread, spread
from learning.mboa import ARM
from tools import camera_arm
from tools.camera_arm import BORDER_BAND_PX, THESIS_SECONDS, THESIS_TARGETS, VARIANTS
from tools.plots import figure, save

ROOT = Path(__file__).resolve().parents[1]
DAMAGES = ("stuck4", "offset3", "stuck2+offset5")
"""[choose] One stuck joint, one offset joint and a combination, among the arm's 14 conditions (spec 1.3)."""
VIEW_FIGURE, TIME_FIGURE = "camera-arm-view.png", "camera-arm-time.png"
SIGNIFICANCE = 0.05
METRIC_SUCCESS = -ARM.threshold
"""Metres: the thesis' arm success (within 5 cm), checked on the simulator's ground truth."""
METRICS = (
    ("success", "targets reached (share of the run's)", "greater"),
    ("trials_per_target", "trials per target (run mean)", "less"),
    ("robot_seconds", "cumulative robot time (s)", "less"),
)
"""What each run is compared on: its per-run value, its name, and which direction is better for the full method."""


# --- running --------------------------------------------------------------------------------------


def run_key(camera_seed: int, damage: str, variant: str) -> str:
    return f"{camera_seed}|{damage}|{variant}"


def compact(run: camera_arm.CameraArmRun, setup: camera_arm.CameraArm) -> dict[str, Any]:
    """What the report keeps of a run: its totals and, per target, what the tables need."""
    width, height = setup.camera.width, setup.camera.height
    per_target = []
    for t in run.targets:
        x, y = t.target_px
        per_target.append({"trials": t.trials, "blacklisted": t.blacklisted, "best_px": t.best_px,
                           "best_m": t.best_m, "success": t.success, "robot_seconds": t.robot_seconds,
                           "border": min(x, y, width - 1 - x, height - 1 - y) <= BORDER_BAND_PX,
                           "target_px": t.target_px, "reached_px": t.reached})
    summary = run.summary()
    return {key: summary[key] for key in ("variant", "successes", "trials", "blacklisted", "robot_seconds",
                                          "thesis_claim", "learned_prior")} | {"per_target": per_target}


def run_all(args: argparse.Namespace, checkpoint: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]], float]:
    """Every run (those in the checkpoint read back), every camera's affine check, and the wall seconds of the
    runs made now."""
    done: dict[str, dict[str, Any]] = {}
    if checkpoint.exists():
        for line in checkpoint.read_text().splitlines():
            if line.strip():
                row = json.loads(line)
                done[row["key"]] = row
    runs, cameras, wall = [], [], 0.0
    elites = camera_arm.load_elites()
    checkpoint.parent.mkdir(parents=True, exist_ok=True)
    for p in range(args.poses):
        camera_seed = args.seed + p
        for d, damage in enumerate(args.damages):
            seed = args.seed + 1000 * d + p  # the targets, the reality gap and M-BOA's ties
            for variant in args.variants:
                key = run_key(camera_seed, damage, variant)
                if key in done:
                    runs.append(done[key])
                    continue
                t0 = time.perf_counter()
                setup = camera_arm.camera_arm(damage, camera_seed, seed, seed, elites=elites)
                try:
                    targets = camera_arm.draw_targets(setup, args.targets, seed)
                    result, _ = camera_arm.run_targets(setup, targets, variant, seed=seed)
                    row = {"key": key, "camera_seed": camera_seed, "damage": damage, "gap": seed,
                           **compact(result, setup), "wall_seconds": time.perf_counter() - t0}
                finally:
                    setup.close()
                with checkpoint.open("a") as f:
                    f.write(json.dumps(row, default=float) + "\n")
                runs.append(row)
                wall += row["wall_seconds"]
                print(f"camera {camera_seed} {damage:15s} {variant:12s}: {row['successes']:2d}/{args.targets} "
                      f"reached, {row['trials']:3d} trials ({row['blacklisted']} without the marker), "
                      f"{row['robot_seconds']:.0f} s robot, {row['wall_seconds']:.0f} s wall", flush=True)
        setup = camera_arm.camera_arm(None, camera_seed, None, elites=elites)
        try:
            cameras.append({"camera_seed": camera_seed, "pose": setup.camera.pose.describe(),
                            **camera_arm.affine_check(setup)})
        finally:
            setup.close()
    return runs, cameras, wall


def figure_key(info: dict[str, Any]) -> str:
    """The run the view shows: the full method on the first camera and the first damage."""
    return run_key(info["seed"], info["damages"][0], "full")


def draw_view(saved: dict[str, Any], out: Path) -> Path | None:
    """The camera's view (the damaged arm at rest) with the stored run's targets and reached points."""
    run = next((r for r in saved["runs"] if r["key"] == figure_key(saved["info"])), None)
    if run is None:
        return None
    rows = targets_of(run)
    setup = camera_arm.camera_arm(run["damage"], run["camera_seed"], run["gap"], run["gap"])
    try:
        return camera_arm.plot_view(setup, setup.camera.read().image, [t["target_px"] for t in rows],
                                    [t["reached_px"] for t in rows], [t["success"] for t in rows], run["trials"],
                                    run["robot_seconds"], saved["info"]["tolerance"], out / VIEW_FIGURE)
    finally:
        setup.close()


def bench_timing() -> dict[str, Any]:
    line = subprocess.run([sys.executable, str(ROOT / "bench" / "bench_learned_prior.py"), "--json"],
                          capture_output=True, text=True, check=True).stdout
    return json.loads(line)


# --- statistics -----------------------------------------------------------------------------------


def targets_of(run: dict[str, Any]) -> list[dict[str, Any]]:
    """A run's targets, one dict each, whether stored as rows (the checkpoint) or as columns (the results)."""
    stored = run["per_target"]
    if isinstance(stored, list):
        return stored
    return [dict(zip(stored, values, strict=True)) for values in zip(*stored.values(), strict=True)]


def by_variant(runs: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in runs:
        groups.setdefault(row["variant"], []).append(row)
    return {name: groups[name] for name in VARIANTS if name in groups}


def per_run(rows: list[dict[str, Any]], metric: str) -> list[float]:
    if metric == "success":
        return [r["successes"] / len(targets_of(r)) for r in rows]
    if metric == "trials_per_target":
        return [r["trials"] / len(targets_of(r)) for r in rows]
    return [float(r[metric]) for r in rows]


def compare(full: list[float], other: list[float], better: str) -> dict[str, Any]:
    """One-sided Mann-Whitney U tests both ways: is the full method better, or worse, than the other?"""
    worse = "less" if better == "greater" else "greater"
    u, p_better = mannwhitneyu(full, other, alternative=better)
    p_worse = float(mannwhitneyu(full, other, alternative=worse).pvalue)
    verdict = "better" if p_better < SIGNIFICANCE else "worse" if p_worse < SIGNIFICANCE else "no different"
    return {"u": float(u), "p_better": float(p_better), "p_worse": p_worse, "verdict": verdict}


def comparisons(groups: dict[str, list[dict[str, Any]]]) -> dict[str, dict[str, dict[str, Any]]]:
    full = groups.get("full")
    if not full:
        return {}
    return {name: {metric: compare(per_run(full, metric), per_run(rows, metric), better)
                   for metric, _, better in METRICS}
            for name, rows in groups.items() if name != "full"}


# --- the page -------------------------------------------------------------------------------------


def _n(x: float, digits: int = 1) -> str:
    return f"{round(x, digits):g}"


def _share(count: int, total: int) -> str:
    return f"{count}/{total}"


def _pct(values: list[float]) -> str:
    med, lo, hi = spread(values)
    return "-" if math.isnan(med) else f"{100 * med:.0f}% [{100 * lo:.0f}; {100 * hi:.0f}]"


def variant_table(groups: dict[str, list[dict[str, Any]]]) -> list[str]:
    lines = [f"| variant | runs | targets reached (px) | within {100 * METRIC_SUCCESS:g} cm (ground truth) | "
             "trials per target | trials without the marker per run | cumulative robot time (s) | "
             f"runs under {THESIS_SECONDS / 60:g} min | runs meeting the claim |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, rows in groups.items():
        targets = [t for r in rows for t in targets_of(r)]
        metric = [t["best_m"] <= METRIC_SUCCESS for t in targets if t["best_m"] is not None and math.isfinite(t["best_m"])]
        lines.append(
            f"| {VARIANTS[name].label} | {len(rows)} | {_pct(per_run(rows, 'success'))} | "
            f"{_share(sum(metric), len(targets))} | {format_spread([t['trials'] for t in targets])} | "
            f"{format_spread([r['blacklisted'] for r in rows])} | {format_spread(per_run(rows, 'robot_seconds'), 0)} | "
            f"{_share(sum(r['robot_seconds'] < THESIS_SECONDS for r in rows), len(rows))} | "
            f"{_share(sum(r['thesis_claim'] for r in rows), len(rows))} |")
    return lines


def comparison_table(groups: dict[str, list[dict[str, Any]]], tests: dict[str, Any]) -> list[str]:
    lines = ["| without | measure | full method | variant | U | p (full better) | p (full worse) | full method is |",
             "|---|---|---|---|---|---|---|---|"]
    full = groups["full"]
    for name, by_metric in tests.items():
        for metric, label, _ in METRICS:
            t = by_metric[metric]
            digits = 0 if metric == "robot_seconds" else 2
            lines.append(f"| {VARIANTS[name].label} | {label} | {format_spread(per_run(full, metric), digits)} | "
                         f"{format_spread(per_run(groups[name], metric), digits)} | {t['u']:.0f} | "
                         f"{t['p_better']:.2g} | {t['p_worse']:.2g} | {t['verdict']} |")
    return lines


def camera_table(cameras: list[dict[str, Any]]) -> list[str]:
    lines = ["| camera seed | distance (m) | height (m) | yaw (deg) | pitch (deg) | roll (deg) | affine RMS (px) | "
             "affine 95th pct (px) | affine max (px) | homography max (px) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for c in cameras:
        p = c["pose"]
        lines.append(f"| {c['camera_seed']} | {p['distance']:.2f} | {p['height']:.2f} | {p['yaw']:.0f} | "
                     f"{p['pitch']:.0f} | {p['roll']:.0f} | {c['affine_rms_px']:.1f} | {c['affine_p95_px']:.1f} | "
                     f"{c['affine_max_px']:.1f} | {c['homography_max_px']:.2g} |")
    return lines


def target_table(groups: dict[str, list[dict[str, Any]]], count: int) -> list[str]:
    """Per variant: the first target, the next four and the rest (what keeping the data buys), and border
    vs inner targets (where the marker leaves the image)."""
    lines = [f"| variant | trials, target 1 | targets 2-5 | targets 6-{count} | trials without the marker per "
             "target: border | inner | reached: border | inner |",
             "|---|---|---|---|---|---|---|---|"]
    for name, rows in groups.items():
        def trials(lo: int, hi: int, rows: list[dict[str, Any]] = rows) -> str:
            return format_spread([t["trials"] for r in rows for t in targets_of(r)[lo:hi]])

        border = [t for r in rows for t in targets_of(r) if t["border"]]
        inner = [t for r in rows for t in targets_of(r) if not t["border"]]
        lines.append(f"| {VARIANTS[name].label} | {trials(0, 1)} | {trials(1, 5)} | {trials(5, count)} | "
                     f"{_mean([t['blacklisted'] for t in border])} | {_mean([t['blacklisted'] for t in inner])} | "
                     f"{_share(sum(t['success'] for t in border), len(border))} | "
                     f"{_share(sum(t['success'] for t in inner), len(inner))} |")
    return lines


def _mean(values: list[float]) -> str:
    return f"{np.mean(values):.2f}" if values else "-"


def findings(saved: dict[str, Any], groups: dict[str, list[dict[str, Any]]], tests: dict[str, Any]) -> list[str]:
    info, cameras = saved["info"], saved["cameras"]
    text = []
    full = groups.get("full", [])
    if full:
        seconds = per_run(full, "robot_seconds")
        met = sum(r["thesis_claim"] for r in full)
        under = sum(s < THESIS_SECONDS for s in seconds)
        reached = sum(r["successes"] for r in full)
        total = sum(len(targets_of(r)) for r in full)
        verdict = ("The thesis' claim holds here" if met == len(full) else
                   "The thesis' claim holds in most runs" if 2 * met > len(full) else
                   "The thesis' claim does not hold in most runs")
        short = [r for r in full if not r["thesis_claim"] and r["robot_seconds"] < THESIS_SECONDS]
        missed = sum(len(targets_of(r)) - r["successes"] for r in short)
        text.append(
            f"- **The thesis' claim** ({THESIS_TARGETS} successive targets in under {THESIS_SECONDS / 60:g} minutes, "
            f"its abstract; spec 7.4). {verdict}: the full method reached all {THESIS_TARGETS} targets in under "
            f"{THESIS_SECONDS / 60:g} minutes of robot time in {met} of its {len(full)} runs. {under} of the "
            f"{len(full)} runs stayed under {THESIS_SECONDS / 60:g} minutes ({format_spread(seconds, 0)} s over "
            f"the {THESIS_TARGETS} targets); {len(short)} of those missed the claim by leaving {missed} target(s) "
            f"unreached in all. Over the runs, {reached} of the {total} targets were reached within "
            f"{info['tolerance']:g} px.")
    for name, by_metric in tests.items():
        parts = []
        for metric, label, _ in METRICS:
            t = by_metric[metric]
            word = {"better": "better", "worse": "worse", "no different": "not significantly different"}[t["verdict"]]
            p = t["p_better"] if t["verdict"] != "worse" else t["p_worse"]
            digits = 0 if metric == "robot_seconds" else 2
            ours, theirs = (spread(per_run(rows, metric))[0] for rows in (groups["full"], groups[name]))
            parts.append(f"{label}: {word}, median {ours:.{digits}f} against {theirs:.{digits}f} (p = {p:.2g})")
        wins = sum(by_metric[m]["verdict"] == "better" for m, _, _ in METRICS)
        lead = ("the full method is better on every measure" if wins == len(METRICS) else
                f"the full method is better on {wins} of {len(METRICS)} measures" if wins else
                "the full method is not significantly better on any measure")
        label = VARIANTS[name].label
        text.append(f"- **{label[0].upper() + label[1:]}**: {lead}; " + "; ".join(parts) + ".")
    if cameras:
        p95 = [c["affine_p95_px"] for c in cameras]
        worst = max(c["affine_max_px"] for c in cameras)
        tol = info["tolerance"]
        enough = max(p95) < tol
        text.append(
            f"- **Is an affine prior good enough for a perspective camera?** Over the {len(cameras)} cameras the best "
            f"affine map from the map's positions (m) to their pixels misses by {format_spread([c['affine_rms_px'] for c in cameras])} px "
            f"RMS (95% of the workspace in view within {format_spread(p95)} px, at worst {_n(worst)} px), where a "
            f"homography is exact to {max(c['homography_max_px'] for c in cameras):.2g} px. "
            + (f"That is below the {tol:g}-px tolerance for 95% of the workspace in every view, and smooth over the "
               f"map (it varies on the workspace's scale, not the kernel's): the GP's residual absorbs it near the "
               f"trials, so the affine prior is good enough here."
               if enough else
               f"That exceeds the {tol:g}-px tolerance somewhere in {sum(v >= tol for v in p95)} of the views: the "
               f"affine prior alone does not place the marker within tolerance there, and the GP's residual has to "
               f"make up the perspective near each target."))
    bench = info.get("bench")
    if bench:
        g, m = bench["grid"], bench["map"]
        ok = max(g["max_ms"], m["max_ms"]) <= bench["target_ms"]
        text.append(
            f"- **Update time**: one trial's GP update with the learned prior and the UCB over every cell take "
            f"{_n(g['median_ms'])} ms (at most {_n(g['max_ms'])} ms) with {g['observations']} observations over the "
            f"{g['cells']:,}-cell grid and {_n(m['median_ms'])} ms over the shipped map's {m['cells']:,} elites: "
            + ("within" if ok else "over") + f" the {bench['target_ms']:g}-ms budget. With the length scale kept, "
            "the likelihood is quadratic in the affine parameters (solved exactly, `learning.gp.affine_fit`), and "
            "a new mean keeps the kernel's Cholesky factors and the candidates' rows.")
    return text


def render(saved: dict[str, Any]) -> str:
    """The page for a results file (``{"info", "runs", "cameras"}``), written whole from it."""
    info, runs, cameras = saved["info"], saved["runs"], saved["cameras"]
    groups = by_variant(runs)
    tests = comparisons(groups)
    fig = next((r for r in runs if r["key"] == figure_key(info)), None)
    text = [
        f"# The camera arm: {info['targets']} targets seen by a camera at an unknown pose",
        "",
        "Regenerate with `nice .venv/bin/python bench/camera_arm_report.py "
        f"--poses {info['poses']} --damages {' '.join(info['damages'])} --seed {info['seed']}` "
        f"({info['elapsed'] / 60:.0f} min on two shared cores); the results are in `docs/camera-arm-report.json`, "
        "and `.venv/bin/python bench/camera_arm_report.py --from-json docs/camera-arm-report.json` rewrites this "
        "page from them (`--plots` also redraws the figures). One run on the command line: "
        f"`adapt camera-arm --damage {info['damages'][0]} --camera-seed {info['seed']} --seed {info['seed']} "
        f"--targets {info['targets']} --plot view.png`.",
        "",
        "## Setup",
        "",
        f"- Robot: the simulated 8-joint arm (`sim.make_robot`) with one of {len(info['damages'])} damage "
        f"conditions ({', '.join(info['damages'])}) and a reality gap drawn per run; the shipped arm map "
        f"({info['map_elites']:,} elites) is its repertoire. Each trial holds an elite's posture "
        f"({info['trial_seconds']:g} s of robot time with the settling at the neutral pose).",
        f"- Camera: {info['poses']} poses drawn from seeds (`sim.placed_camera.PoseRanges`: distance, height, yaw, "
        f"pitch, roll), {info['image'][0]} x {info['image'][1]} pixels; the robot is told nothing of it. The marker "
        "on the end effector is found in the trial's last frame by the project's detector "
        "(`hal.markers.MarkerInImage`: the crossing of its diagonals, in pixels).",
        f"- Targets: {info['targets']} per run, pixels where the damaged arm's kinematics put an elite's marker, "
        f"{info['border_share'] * 100:.0f}% of them within {info['border_band']:g} px of the image's border "
        f"(postures around them often leave the image). A target is reached within {info['tolerance']:g} px; the "
        "distance in metres (simulator ground truth, the target pixel back-projected onto the marker's plane) "
        "is for the record only.",
        f"- M-BOA: the thesis' arm values (rho {ARM.length_scale} m on the map's descriptor, noise {ARM.noise}, "
        f"kappa {ARM.kappa}, at most {ARM.max_trials} trials per target), the GP working in image units "
        "(`tools.camera_arm.ImageUnits`: pixels from the image's centre over its height).",
        "- Statistics: median [5th; 95th percentile]; every comparison is a one-sided Mann-Whitney U test "
        f"(`scipy.stats.mannwhitneyu`) over runs, significant below p = {SIGNIFICANCE:g}.",
        "",
        "## Why image coordinates",
        "",
        "Measurements and targets are pixels of the marker's centre. They need no calibration at all: neither the "
        "camera's pose nor its intrinsics nor the marker's size, which a position in the camera's frame would need "
        "(the first two to turn pixels into rays, the marker's size for the depth). The thesis' robot knows nothing "
        "of the camera; what relates the map (metres, the base's frame) to the image is learned: the affine prior "
        "for the camera's rotation, scale and shift, the GP for the rest (the perspective and the damage).",
        "",
        "## Variants",
        "",
        *variant_table(groups),
        "",
        f"![cumulative robot time]({TIME_FIGURE})",
        "",
        "## Comparisons with the full method",
        "",
        *(comparison_table(groups, tests) if tests else ["(the full method did not run)"]),
        "",
        "## Targets",
        "",
        *target_table(groups, info["targets"]),
        "",
        "## Cameras and the affine prior",
        "",
        *camera_table(cameras),
        "",
    ]
    if fig:
        text += [f"![camera view]({VIEW_FIGURE})", "",
                 f"*The full method on camera {fig['camera_seed']} with {fig['damage']} (the arm at rest): each circle "
                 f"a target (the {info['tolerance']:g}-px tolerance), each cross where its best trial put the "
                 f"marker; {fig['successes']} of {info['targets']} reached in {fig['trials']} trials, "
                 f"{fig['robot_seconds']:.0f} s.*", ""]
    found = findings(saved, groups, tests)
    if found:
        text += ["## Discussion", "", *found, ""]
    return "\n".join(text)


def plot_time(saved: dict[str, Any], out: Path) -> Path:
    """Cumulative robot time over the targets, per variant (median and 5th-95th percentile band)."""
    from matplotlib.ticker import MaxNLocator

    fig, (ax,) = figure(1, 7, 4)
    for k, (name, rows) in enumerate(by_variant(saved["runs"]).items()):
        curves = np.array([np.cumsum([t["robot_seconds"] for t in targets_of(r)]) for r in rows])
        x = np.arange(1, curves.shape[1] + 1)
        ax.plot(x, np.median(curves, axis=0), color=f"C{k}", label=VARIANTS[name].label)
        ax.fill_between(x, np.percentile(curves, 5, axis=0), np.percentile(curves, 95, axis=0), color=f"C{k}",
                        alpha=0.12)
    ax.axhline(THESIS_SECONDS, ls=":", color="k", label=f"the thesis: {THESIS_TARGETS} targets in "
                                                        f"{THESIS_SECONDS / 60:g} min")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("target")
    ax.set_ylabel("cumulative robot time (s)")
    ax.legend(fontsize=7)
    return save(fig, out / TIME_FIGURE, dpi=110)


def dump(saved: dict[str, Any]) -> str:
    """The results file: one line per run (a diff shows which runs changed), its targets as columns, their
    distances rounded below what the tables show."""
    def rounded(run: dict[str, Any]) -> dict[str, Any]:
        rows = targets_of(run)
        columns = {key: [t[key] for t in rows] for key in rows[0]}
        columns["best_px"] = [_round(v, 2) for v in columns["best_px"]]
        columns["best_m"] = [_round(v, 4) for v in columns["best_m"]]
        for key in ("target_px", "reached_px"):
            columns[key] = [None if v is None else [_round(c, 1) for c in v] for v in columns[key]]
        return {**run, "per_target": columns, "wall_seconds": _round(run.get("wall_seconds", 0.0), 1)}

    rest = {key: value for key, value in saved.items() if key != "runs"}
    head = json.dumps(rest, indent=1, default=float)
    runs = ",\n".join(json.dumps(rounded(r), default=float) for r in saved["runs"])
    return head[:-2] + ',\n "runs": [\n' + runs + "\n ]\n}\n"


def _round(value: float | None, digits: int) -> float | None:
    return None if value is None or not math.isfinite(value) else round(float(value), digits)


def write_report(saved: dict[str, Any], out: Path) -> Path:
    path = out / "camera-arm-report.md"
    path.write_text(render(saved))
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=10, help="camera poses (seeds --seed onwards)")
    parser.add_argument("--damages", nargs="+", default=list(DAMAGES), help="arm damage conditions")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--targets", type=int, default=THESIS_TARGETS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=str(ROOT / "docs"))
    parser.add_argument("--checkpoint", type=Path, default=ROOT / "out" / "camera-arm-runs.jsonl",
                        help="finished runs, one JSON line each; rerun to resume")
    parser.add_argument("--from-json", type=Path, metavar="FILE",
                        help="run nothing: rewrite --out's page from a results file of an earlier run")
    parser.add_argument("--plots", action="store_true", help="with --from-json, also redraw the figures")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.from_json:
        saved = json.loads(args.from_json.read_text())
        if args.plots:
            plot_time(saved, out)
            draw_view(saved, out)
        print(f"wrote {write_report(saved, out)}")
        return
    start = time.perf_counter()
    runs, cameras, wall = run_all(args, args.checkpoint)
    info = {"poses": args.poses, "damages": list(args.damages), "variants": list(args.variants),
            "targets": args.targets, "seed": args.seed, "tolerance": camera_arm.TOLERANCE_PX,
            "image": list(camera_arm.IMAGE_SIZE), "border_share": camera_arm.BORDER_SHARE,
            "border_band": BORDER_BAND_PX, "trial_seconds": camera_arm.SETTLE + camera_arm.EPISODE_SECONDS,
            "map_elites": len(camera_arm.load_elites()), "bench": bench_timing()}
    saved: dict[str, Any] = {"info": info, "runs": runs, "cameras": cameras}
    plot_time(saved, out)
    draw_view(saved, out)
    # every run's own time, whether made now or read back from the checkpoint, and the rest of this invocation
    info["elapsed"] = sum(r["wall_seconds"] for r in runs) + time.perf_counter() - start - wall
    text = dump(saved)
    (out / "camera-arm-report.json").write_text(text)
    print(f"wrote {write_report(json.loads(text), out)}")  # the page is what --from-json writes from the file


if __name__ == "__main__":
    main()
