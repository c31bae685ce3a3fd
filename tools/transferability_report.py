"""The transferability page, ``docs/transferability-report.md``, written from ``transferability-results.json``
alone (``bench/tbr_validation.py`` runs the experiments): the tables, the statistics behind every comparison,
the findings and the thesis' numbers beside them."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

import sim
from learning.stats import SIGNIFICANCE, compare, describe
from learning.tasks import ENDPOINT_SECONDS, HexapodEndpointTask
from learning.tbr import TBRConfig
from tools.common import provenance_text

A_NAMES = ("MAP-Elites", "TBR-Evolution", "NS", "NSLC", "nearest", "orientation")
A_MEASURES = {"controllers": "controllers", "sparseness_cm": "sparseness (cm)",
              "orientation_error_deg": "orientation error (deg)"}


def a_values(a: dict[str, Any], name: str, key: str, part: str = "final") -> list[float]:
    """One measure of one algorithm (or of its population), one value per seed."""
    return [float(r[part][name][key]) for r in a["runs"].values() if name in r[part]]


def a_curve(a: dict[str, Any], name: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    """The median curve over seeds (at the first seed's evaluation counts)."""
    curves = [r["curves"][name] for r in a["runs"].values() if name in r["curves"]]
    x = np.asarray(curves[0]["evaluations"], dtype=float)
    y = np.asarray([np.interp(x, c["evaluations"], c[key]) for c in curves])
    return x, np.median(y, axis=0)


# The original's published results (spec 3.3 and 5; the per-target sparseness: thesis 3.2, Fig. 3.7).
THESIS_EVALUATIONS = 1_000_000  # per simulated repertoire
THESIS_RUNS = 40  # replicates of the MAP-Elites vs TBR-Evolution comparison (thesis 3.3.2.1)
THESIS_P = 1e-13  # its rank-sum tests of sparseness and orientation error
THESIS_ENDPOINT = {  # after 1 M evaluations, median of 40 runs
    "MAP-Elites": {"controllers": 1271, "sparseness_cm": 1.74, "orientation_error_deg": 0.06},
    "TBR-Evolution": {"controllers": 468.5, "sparseness_cm": 2.10, "orientation_error_deg": 1.83},
}
THESIS_PER_TARGET = {"targets": 100, "nearest_sparseness_cm": 3, "orientation_sparseness_cm": 4}
THESIS_REAL = {"transfers": 60, "tested": 30, "median_error_cm": 13.5, "within_15cm": 217,  # the physical run
               "controllers": 375, "reference_error_cm": 23.4, "reference_p": 0.12}  # thesis 3.2.4 (Fig. 3.11)
# The reference experiment's median accuracy (cm) and the rank-sum p against TBR-Evolution's 13.5 cm, by
# transfers per controller (thesis 3.2.4: 2 at TBR-Evolution's ratio, 8 and 14, 20).
THESIS_REFERENCE = {2: (23.4, 0.12), 8: (15.6, 0.23), 14: (10.6, 0.35), 20: (4.5, 0.06)}
THESIS_NS_QUOTE = "TBR-Evolution tends to slightly reduce the exploration abilities of NS"
CHOICES = "docs/transferability-choices.md"


def _f(v: Any, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}f}" if isinstance(v, float) else str(v)


def _span(values: list[float], digits: int = 0) -> str:
    """``low-high`` of values, one number when they agree at ``digits``."""
    lo, hi = f"{min(values):.{digits}f}", f"{max(values):.{digits}f}"
    return lo if lo == hi else f"{lo}-{hi}"


def _names(names: list[str]) -> str:
    return ", ".join(names[:-1]) + f" and {names[-1]}" if len(names) > 1 else "".join(names)


A_PAIRS = (("TBR-Evolution", "MAP-Elites"), ("TBR-Evolution", "NS"), ("TBR-Evolution", "NSLC"))


def a_test(a: dict[str, Any], x: str, y: str, key: str, part: str = "final") -> dict[str, dict[str, Any]]:
    """``x`` against ``y`` over seeds (Mann-Whitney, as the thesis' rank-sum tests), higher then lower."""
    vx, vy = a_values(a, x, key, part), a_values(a, y, key, part)
    return {side: compare(vx, vy, paired=False, alternative=side).to_json() for side in ("greater", "less")}


def table_a(a: dict[str, Any]) -> list[str]:
    seeds = len(a["runs"])
    lines = [f"Simulation only, {a['evaluations']:,} evaluations each (population {a['pop_size']}, "
             f"{a['generations']} generations), {seeds} seed{'s' * (seeds != 1)} per algorithm; median [5th; 95th "
             "percentile] over seeds:", "",
             "| algorithm | seeds | controllers | sparseness (cm) | orientation error (deg) |", "|---|---|---|---|---|"]
    for name in A_NAMES:
        values = {k: describe(a_values(a, name, k)) for k in A_MEASURES}
        if values["controllers"]["n"]:
            lines.append(f"| {name} | {values['controllers']['n']} | {_m(values['controllers'], 0)} | "
                         f"{_m(values['sparseness_cm'])} | {_m(values['orientation_error_deg'])} |")
    for name in ("TBR-Evolution", "NS", "NSLC"):
        values = {k: describe(a_values(a, name, k, "populations")) for k in ("sparseness_cm", "orientation_error_deg")}
        if values["sparseness_cm"]["n"]:
            lines.append(f"| {name} population | {values['sparseness_cm']['n']} | {a['pop_size']} | "
                         f"{_m(values['sparseness_cm'])} | {_m(values['orientation_error_deg'])} |")
    for name, row in THESIS_ENDPOINT.items():
        lines.append(f"| thesis: {name} ({THESIS_EVALUATIONS / 1e6:g} M evaluations) | {THESIS_RUNS} | "
                     f"{row['controllers']:g} | {row['sparseness_cm']:g} | {row['orientation_error_deg']:g} |")
    lines += ["", f"Rank tests over seeds (Mann-Whitney, one-sided: higher, then lower; `*` below {SIGNIFICANCE:g}):", "",
              "| comparison | controllers | sparseness | orientation error |", "|---|---|---|---|"]
    for x, y in A_PAIRS:
        tests = [a_test(a, x, y, k) for k in A_MEASURES]
        lines.append(f"| {x} vs {y} | " + " | ".join(f"{_pv(t['greater'])}, {_pv(t['less'])}" for t in tests) + " |")
    return lines + [""]


B_SIDES = {"with_transferability": "with", "without_transferability": "without"}


def b_values(b: dict[str, Any], side: str, key: str) -> list[float | None]:
    """One value per robot of part B."""
    return [r[side].get(key) for r in b["runs"]]


def tested_errors(b: dict[str, Any], side: str) -> list[float]:
    """Every tested controller's |E_sim - E_real| (cm) of one side of part B, over all robots."""
    return [e for r in b["runs"] for e in r[side]["errors_cm"]]


def b_statistics(b: dict[str, Any]) -> dict[str, Any]:
    """Part B over its robots: each measure's spread per side, and paired Wilcoxon tests over the robots of
    with against without (one-sided both ways); the pooled tested controllers' errors (Mann-Whitney)."""
    out: dict[str, Any] = {}
    for key in ("median_error_cm", "fraction_within_15cm", "controllers", "orientation_error_deg"):
        w, wo = b_values(b, "with_transferability", key), b_values(b, "without_transferability", key)
        out[key] = {"with": describe(w), "without": describe(wo),
                    "tests": {side: compare(w, wo, paired=True, alternative=side).to_json() for side in ("less", "greater")}}
    for key in ("transfers", "tested", "transfers_per_controller", "prediction_correlation", "median_transfer_error_cm"):
        out[key] = describe(b_values(b, "with_transferability", key))
    pooled = {side: tested_errors(b, side) for side in B_SIDES}
    out["pooled"] = {"with": describe(pooled["with_transferability"]), "without": describe(pooled["without_transferability"]),
                     "less": compare(pooled["with_transferability"], pooled["without_transferability"], paired=False,
                                     alternative="less").to_json()}
    return out


def table_b(b: dict[str, Any]) -> list[str]:
    stats = b_statistics(b)
    rows = []
    for r in b["runs"]:
        w, wo = r["with_transferability"], r["without_transferability"]
        rows.append(f"| {r['gap']} | {w['controllers']} / {wo['controllers']} | {w['transfers']} | "
                    f"{w['tested']} / {wo['tested']} | {_f(w['median_error_cm'])} | {_f(wo['median_error_cm'])} | "
                    f"{_f(w['fraction_within_15cm'])} / {_f(wo['fraction_within_15cm'])} | "
                    f"{_f(w['transfers_per_controller'], 3)} | {_f(w['prediction_correlation'])} |")
    real = THESIS_REAL
    n = len(b["runs"])
    return [f"On {n} reality-gap robot{'s' * (n != 1)} (part C's robots, intact, severity {b['severity']:g}): per robot both "
            f"searches of {b['evaluations']:,} evaluations, with a transfer every {b['transfer_every']} generations "
            "or none, then the controllers of each repertoire's test regions measured once on the robot. `with / "
            "without`: the repertoire with transferability / without; `median [5th; 95th]` over robots.", "",
            "| robot (gap) | controllers | transfers | tested | median error with (cm) | without (cm) | within 15 cm "
            "| transfers per usable controller | predicted-measured correlation |",
            "|---|---|---|---|---|---|---|---|---|", *rows,
            f"| median over robots | {_m(stats['controllers']['with'], 0)} / {_m(stats['controllers']['without'], 0)} | "
            f"{_m(stats['transfers'], 0)} | {_m(stats['tested'], 0)} | {_m(stats['median_error_cm']['with'])} | "
            f"{_m(stats['median_error_cm']['without'])} | {_m(stats['fraction_within_15cm']['with'])} / "
            f"{_m(stats['fraction_within_15cm']['without'])} | {_m(stats['transfers_per_controller'], 3)} | "
            f"{_m(stats['prediction_correlation'])} |",
            f"| thesis (physical robot, 1 run) | {real['controllers']} / - | {real['transfers']} | {real['tested']} / - | "
            f"{real['median_error_cm']:g} | - | - | {real['transfers'] / real['within_15cm']:.2f} | - |", "",
            f"p (paired Wilcoxon over robots, with lower / higher than without): median error "
            f"{_pv(stats['median_error_cm']['tests']['less'])} / {_pv(stats['median_error_cm']['tests']['greater'])}; "
            f"controllers {_pv(stats['controllers']['tests']['less'])} / {_pv(stats['controllers']['tests']['greater'])}; "
            f"orientation error {_pv(stats['orientation_error_deg']['tests']['less'])} / "
            f"{_pv(stats['orientation_error_deg']['tests']['greater'])}. Median error of the transferred controllers "
            f"during the runs: {_m(stats['median_transfer_error_cm'])} cm.", ""]


def reference_statistics(b: dict[str, Any]) -> dict[int, dict[str, Any]]:
    """The reference experiment per transfers per controller: its controllers' errors on the robots, against
    every tested controller of TBR-Evolution's repertoires (Mann-Whitney, one-sided both ways)."""
    ours = tested_errors(b, "with_transferability")
    out = {}
    for k in b.get("reference", {}).get("transfers", []):
        runs = [r for r in b["reference"]["runs"] if r["transfers"] == k]
        if not runs:
            continue
        errors = [r["error_cm"] for r in runs]
        out[k] = {"robots": len(runs), "error_cm": describe(errors), "trusted": sum(r["trusted"] for r in runs),
                  "distance_cm": describe([r["distance_cm"] for r in runs]),
                  "real_distance_cm": describe([r["real_distance_cm"] for r in runs]),
                  "tbr_better": compare(ours, errors, paired=False, alternative="less").to_json(),
                  "reference_better": compare(ours, errors, paired=False, alternative="greater").to_json()}
    return out


def table_reference(b: dict[str, Any]) -> list[str]:
    stats = reference_statistics(b)
    if not stats:
        return []
    ref = b["reference"]
    rows = [f"| {k} | {d['robots']} | {_m(d['error_cm'], 1)} | {d['trusted']} of {d['robots']} | "
            f"{_m(d['distance_cm'], 1)} | {_m(d['real_distance_cm'], 1)} | {_pv(d['tbr_better'])}, "
            f"{_pv(d['reference_better'])} | " + (f"{THESIS_REFERENCE[k][0]:g} (p = {THESIS_REFERENCE[k][1]:g})"
                                                   if k in THESIS_REFERENCE else "-") + " |"
            for k, d in stats.items()]
    target = ref["target"]
    return [f"The thesis' reference experiment (3.2.4) on the same robots: NSGA-II with the transferability approach "
            f"learns one controller for the target {target[0]:g} m forward, {-target[1]:g} m to the right "
            f"(distance to it, T^ and orientation error; k transfers over k x {b['transfer_every']} generations, "
            f"TBR-Evolution's frequency, population {b['pop_size']}); the controller kept is the closest to the "
            f"target among those T^ predicts within {100 * ref['max_error']:g} cm, measured once on the robot. "
            "`p`: TBR-Evolution's tested controllers (all robots) more accurate, then less accurate than the "
            "reference's (Mann-Whitney, one-sided); the thesis compares them with its 13.5 cm the same way.", "",
            "| transfers per controller | robots | error (cm) | trusted by T^ | from the target, simulated (cm) | "
            "from the target, on the robot (cm) | p | thesis (cm) |", "|---|---|---|---|---|---|---|---|", *rows, ""]


def findings_reference(b: dict[str, Any]) -> list[str]:
    stats = reference_statistics(b)
    ours = tested_errors(b, "with_transferability")
    if not stats or not ours:
        return []
    tbr = float(np.median(ours))
    ratio = float(np.median([r["with_transferability"]["transfers_per_tested_controller"] for r in b["runs"]]))
    controllers = float(np.median([r["with_transferability"]["controllers"] for r in b["runs"]]))
    parts = []
    for k, d in stats.items():
        verdict = ("TBR-Evolution's are more accurate" if d["tbr_better"]["significant"] else
                   "the reference's are more accurate" if d["reference_better"]["significant"] else
                   "no significant difference")
        p = min(d["tbr_better"]["p"], d["reference_better"]["p"])
        parts.append(f"with {k} transfer{'s' * (k != 1)} per controller {d['error_cm']['median']:.1f} cm against {tbr:.1f} cm, "
                     f"{verdict} (p = {p:.2g})")
    return ["- The reference experiment, one controller per run: " + "; ".join(parts) + ". TBR-Evolution spends "
            f"{ratio:.1f} transfers per tested controller and yields {controllers:,.0f} controllers per run (median). The thesis: "
            + ", ".join(f"{THESIS_REFERENCE[k][0]:g} cm at {k}" for k in THESIS_REFERENCE) + " against 13.5 cm."]


C_METHODS = {"t_resilience": "T-Resilience", "ite": "IT&E", "self_model_best": "self-model's best gait"}
C_DAMAGED = "C2-C6"


def c_distance(run: dict[str, Any], method: str) -> float | None:
    row = run[method]
    value = row.get("best_5s_m", row.get("measured_5s_m"))
    return None if value is None or not math.isfinite(value) else float(value)


def c_groups(c: dict[str, Any]) -> dict[str, list[dict[str, Any]]]:
    """Part C's runs per condition (in run order), and the damaged conditions pooled."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for cond in c["conditions"]:
        groups[cond] = sorted((r for r in c["runs"] if r["condition"] == cond), key=lambda r: r["run"])
    damaged = [r for cond, runs in groups.items() if cond != "C1" for r in runs]
    if len(groups) > 2 and damaged:
        groups[C_DAMAGED] = damaged
    return {k: v for k, v in groups.items() if v}


def _c_usage(runs: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """What the runs spent on the robot: T-Resilience's tests (and when it found its best), IT&E's trials,
    the robot seconds of each."""
    return {"tests": describe([r["t_resilience"]["tests"] for r in runs]),
            "found_at": describe([r["t_resilience"]["best_found_at_test"] for r in runs]),
            "tres_seconds": describe([r["t_resilience"]["robot_seconds"] for r in runs]),
            "trials": describe([r["ite"]["trials"] for r in runs]),
            "ite_seconds": describe([r["ite"]["robot_seconds"] for r in runs])}


def c_statistics(c: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per condition: each method's 5-s distance, T-Resilience's tests and IT&E's trials, and paired
    one-sided Wilcoxon tests (the same robot and seed) of T-Resilience against IT&E and against the
    self-model's best gait."""
    out = {}
    for name, runs in c_groups(c).items():
        d = {m: [c_distance(r, m) for r in runs] for m in C_METHODS}
        out[name] = {"runs": len(runs), **{m: describe(v) for m, v in d.items()}, **_c_usage(runs),
                     "vs_ite": {side: compare(d["t_resilience"], d["ite"], paired=True, alternative=side).to_json()
                                for side in ("greater", "less")},
                     "vs_self_model": {side: compare(d["t_resilience"], d["self_model_best"], paired=True,
                                                     alternative=side).to_json() for side in ("greater", "less")}}
    return out


def _m(d: dict[str, Any], digits: int = 2) -> str:
    if not d["n"] or d["median"] is None:
        return "-"
    return f"{d['median']:.{digits}f} [{d['p5']:.{digits}f}; {d['p95']:.{digits}f}]"


def _pv(t: dict[str, Any]) -> str:
    return "-" if t["p"] is None else f"{t['p']:.2g}{' *' if t['significant'] else ''}"


def table_c(c: dict[str, Any]) -> list[str]:
    lines = [f"T-Resilience (budget {c['budget']}, population {c['pop_size']}, {c['generations']} "
             f"generations, 3-s tests) vs IT&E (map {c['duty_map']}, {c['duty_map_elites']:,} elites, "
             "5-s trials); forward displacement (m) of the returned gait in 5 s on the damaged real robot, median "
             "[5th; 95th percentile] over runs; `p`: one-sided Wilcoxon signed-rank test paired by run (the same "
             f"robot and seed), T-Resilience higher then lower, `*` below {SIGNIFICANCE:g}:", "",
             "| condition | runs | T-Resilience | IT&E | self-model's best gait | T-Res best at test | IT&E trials | "
             "p T-Res vs IT&E | p T-Res vs self-model |", "|---|---|---|---|---|---|---|---|---|"]
    for name, row in c_statistics(c).items():
        legs = c["conditions"].get(name, {}).get("legs")
        lines.append(f"| {name}{' ' + str(legs) if legs else ''} | {row['runs']} | {_m(row['t_resilience'])} | "
                     f"{_m(row['ite'])} | {_m(row['self_model_best'])} | {_m(row['found_at'], 0)} | "
                     f"{_m(row['trials'], 0)} | {_pv(row['vs_ite']['greater'])}, {_pv(row['vs_ite']['less'])} | "
                     f"{_pv(row['vs_self_model']['greater'])}, {_pv(row['vs_self_model']['less'])} |")
    return lines + [""]


def wall_time(results: dict[str, Any]) -> str:
    return "Wall time (s): " + ", ".join(f"{k} {v:.0f}" for k, v in results["seconds"].items())


def tables(results: dict[str, Any]) -> str:
    """The report's tables, in Markdown, from a results file."""
    lines: list[str] = []
    for part, table in (("A", table_a), ("B", table_b), ("C", table_c)):
        if part in results:
            lines += table(results[part])
    if "seconds" in results:
        lines.append(wall_time(results))
    return "\n".join(lines)


def _crossing(first: dict[str, list], second: dict[str, list], key: str) -> int | None:
    """Evaluations from which ``first``'s curve stays below ``second``'s (interpolated at ``first``'s points);
    None when it never gets there or is below from the start."""
    ours = np.asarray(first[key], dtype=float)
    theirs = np.interp(first["evaluations"], second["evaluations"], second[key])
    above = np.flatnonzero(ours >= theirs)
    if ours[-1] >= theirs[-1] or above.size == 0:
        return None
    return int(first["evaluations"][above[-1] + 1])


def _than(test: dict[str, dict[str, Any]], higher: str, lower: str) -> str:
    """``higher`` or ``lower`` where a one-sided test says so, else that no difference is shown; with its p."""
    for side, word in (("greater", higher), ("less", lower)):
        if test[side]["significant"]:
            return f"{word} (p = {test[side]['p']:.2g})"
    p = min(t["p"] for t in test.values() if t["p"] is not None) if any(t["p"] is not None for t in test.values()) else 1
    return f"not significantly {higher} or {lower} (p = {p:.2g})"


def findings_a(a: dict[str, Any]) -> list[str]:
    """Part A compared with the thesis; every figure is a median over seeds and every direction a rank test."""
    if not a["runs"]:
        return ["- No seed has finished yet."]
    med = {n: {k: float(np.median(a_values(a, n, k))) for k in A_MEASURES} for n in A_NAMES
           if a_values(a, n, "controllers")}
    err = {n: v["orientation_error_deg"] for n, v in med.items()}
    vs_ns, vs_nslc = (a_test(a, "TBR-Evolution", n, "orientation_error_deg") for n in ("NS", "NSLC"))
    lines = [f"- Orientation: TBR-Evolution ends with a median orientation error of {err['TBR-Evolution']:.1f} deg; "
             f"it is {_than(vs_ns, 'higher', 'lower')} than novelty search's ({err['NS']:.1f}) and "
             f"{_than(vs_nslc, 'higher', 'lower')} than NS with local competition's ({err['NSLC']:.1f})"
             + (": their add-only archives keep the first behaviour found at each place, where TBR-Evolution's "
                "replaces it by a better-oriented one." if vs_ns["less"]["significant"] and vs_nslc["less"]["significant"]
                else ".")]
    pops = {n: float(np.median(a_values(a, n, "orientation_error_deg", "populations"))) for n in ("NS", "NSLC")}
    lines[-1] += (f" NSLC's population is {_than(a_test(a, 'NSLC', 'NS', 'orientation_error_deg', 'populations'), 'worse', 'better')} "
                  f"oriented than NS's ({pops['NSLC']:.1f} vs {pops['NS']:.1f} deg).")
    thesis = THESIS_ENDPOINT
    x, y = a_curve(a, "MAP-Elites", "orientation_error_deg"), a_curve(a, "TBR-Evolution", "orientation_error_deg")
    crossing = _crossing({"evaluations": list(x[0]), "e": list(x[1])}, {"evaluations": list(y[0]), "e": list(y[1])}, "e")
    lines.append(
        f"- MAP-Elites against TBR-Evolution: its orientation error is "
        f"{_than(a_test(a, 'MAP-Elites', 'TBR-Evolution', 'orientation_error_deg'), 'higher', 'lower')} "
        f"({err['MAP-Elites']:.1f} vs {err['TBR-Evolution']:.1f} deg; the thesis after {THESIS_EVALUATIONS / 1e6:g} M "
        f"evaluations: {thesis['MAP-Elites']['orientation_error_deg']:g} vs "
        f"{thesis['TBR-Evolution']['orientation_error_deg']:g} over {THESIS_RUNS} runs, p = {THESIS_P:g})"
        + (f"; the median curves cross at about {crossing:,} evaluations, before which TBR-Evolution's error is the "
           "lower one." if crossing else "."))
    me, tbr = med["MAP-Elites"], med["TBR-Evolution"]
    t_me, t_tbr = thesis["MAP-Elites"], thesis["TBR-Evolution"]
    more = a_test(a, "TBR-Evolution", "MAP-Elites", "controllers")
    denser = a_test(a, "TBR-Evolution", "MAP-Elites", "sparseness_cm")
    same_order = ((tbr["controllers"] < me["controllers"]) == (t_tbr["controllers"] < t_me["controllers"])
                  and (tbr["sparseness_cm"] < me["sparseness_cm"]) == (t_tbr["sparseness_cm"] < t_me["sparseness_cm"]))
    lines.append(
        f"- Density: TBR-Evolution ends with {_than(more, 'more', 'fewer')} controllers than MAP-Elites "
        f"({tbr['controllers']:,.0f} vs {me['controllers']:,.0f}) and a sparseness "
        f"{_than(denser, 'higher', 'lower')} ({tbr['sparseness_cm']:.2f} vs {me['sparseness_cm']:.2f} cm) after "
        f"{a['evaluations']:,} evaluations ({100 * a['evaluations'] / THESIS_EVALUATIONS:g}% of the thesis budget); the "
        f"thesis found {t_tbr['controllers']:,} vs {t_me['controllers']:,} controllers and {t_tbr['sparseness_cm']:.2f} "
        f"vs {t_me['sparseness_cm']:.2f} cm"
        + (": our medians are in the same order." if same_order else
           f": our medians are in the opposite order; what sets the size of each archive is in `{CHOICES}`."))
    ns = a_test(a, "NS", "TBR-Evolution", "controllers")
    lines.append(f"- Coverage: novelty search ends with {_than(ns, 'more', 'fewer')} controllers than TBR-Evolution "
                 f"({med['NS']['controllers']:,.0f} vs {tbr['controllers']:,.0f}); the thesis observed that "
                 f"\"{THESIS_NS_QUOTE}\".")
    near, orient = med["nearest"], med["orientation"]
    lowest = orient["orientation_error_deg"] <= min(err.values())
    lines.append(
        f"- The \"orientation\" control reaches {'the lowest' if lowest else 'an'} median orientation error "
        f"({orient['orientation_error_deg']:.1f} deg) but only on its {a['targets_count']} targets; \"nearest\" ends at "
        f"{near['orientation_error_deg']:.1f} deg. Their sparseness ({near['sparseness_cm']:.1f} and "
        f"{orient['sparseness_cm']:.1f} cm) is set by their target count; the thesis' {THESIS_PER_TARGET['targets']} "
        f"targets gave {THESIS_PER_TARGET['nearest_sparseness_cm']:g} and "
        f"{THESIS_PER_TARGET['orientation_sparseness_cm']:g} cm.")
    return lines


def findings_b(b: dict[str, Any]) -> list[str]:
    """Part B over its robots, with the tests behind every difference, beside the thesis' physical run."""
    if not b["runs"]:
        return []
    stats, real = b_statistics(b), THESIS_REAL
    err, n = stats["median_error_cm"], len(b["runs"])
    closer = err["with"]["median"] < err["without"]["median"]
    p = err["tests"]["less"]["p"]
    verdict = ("closer" if err["tests"]["less"]["significant"] else
               "closer in the median, but not significantly" if closer else "not closer")
    pooled = stats["pooled"]
    lines = [
        f"- Over {n} robot{'s' * (n != 1)} the controllers chosen from the repertoire with transferability land "
        f"{err['with']['median']:.1f} cm (median of the robots' medians) from where the simulator put them, "
        f"against {err['without']['median']:.1f} cm for the repertoire evolved without transfers: {verdict} "
        f"(paired Wilcoxon over robots, one-sided, p = {p:.2g}; all {pooled['with']['n']} and "
        f"{pooled['without']['n']} tested controllers pooled, Mann-Whitney p = {pooled['less']['p']:.2g}). The "
        f"thesis: {real['median_error_cm']:g} cm with {real['transfers']} transfers on its physical robot; its "
        f"reference experiment (the transferability approach per target, at the same {real['transfers'] // real['tested']} "
        f"transfers per controller) {real['reference_error_cm']:g} cm, p = {real['reference_p']:g}.",
    ]
    errors = [np.asarray(tested_errors(b, side), dtype=float) for side in B_SIDES]
    ok_w, ok_wo = (int(np.sum(e < 15)) for e in errors)
    tested = [e.size for e in errors]
    lines.append(f"- {ok_w} of the {tested[0]} tested controllers are within 15 cm with transferability, {ok_wo} of "
                 f"{tested[1]} without. Transfers per usable controller (predicted within 15 cm): "
                 f"{_m(stats['transfers_per_controller'], 3)} over robots (thesis: {real['transfers']} / "
                 f"{real['within_15cm']} = {real['transfers'] / real['within_15cm']:.2f}).")
    r = stats["prediction_correlation"]["median"]
    if r is not None:
        strength = "weakly" if abs(r) < 0.3 else "moderately" if abs(r) < 0.6 else "well"
        lines.append(f"- The model ranks the tested controllers {strength} (correlation between predicted and measured "
                     f"error {_m(stats['prediction_correlation'])} over robots, from "
                     f"{_m(stats['transfers'], 0)} transfers; the odometry noise alone is "
                     f"{100 * sim.reality_gap.ODOMETRY_POSITION_SIGMA:g} cm and {sim.reality_gap.ODOMETRY_YAW_SIGMA:g} "
                     "rad per reading).")
    costs = []
    for key, worse, unit in (("controllers", "less", "controllers"), ("orientation_error_deg", "greater", "deg")):
        d = stats[key]
        if d["tests"][worse]["significant"]:
            costs.append(f"{'density' if key == 'controllers' else 'orientation'} ({d['with']['median']:.1f} against "
                         f"{d['without']['median']:.1f} {unit}, p = {d['tests'][worse]['p']:.2g})")
    lines.append("- With transferability the repertoire pays (paired Wilcoxon over robots) " + (
        f"in {_names(costs)}." if costs else "nothing significant in density or orientation."))
    return lines


def _winners(stats: dict[str, dict[str, Any]], key: str, side: str) -> list[str]:
    return [name for name, row in stats.items() if row[key][side]["significant"]]


def findings_c(c: dict[str, Any]) -> list[str]:
    """Part C: tests spent and distance recovered by each method, with the tests behind every difference."""
    stats = c_statistics(c)
    if not stats:
        return ["- No run has finished yet."]
    every = [r for r in c["runs"] if r["condition"] in c["conditions"]]
    all_rows = _c_usage(every)
    found = all_rows["found_at"]
    lines = [f"- Real tests used, over all {len(every)} runs: T-Resilience spends {_m(all_rows['tests'], 0)} tests "
             f"({_m(all_rows['tres_seconds'], 0)} s of robot time) and finds its best gait at test {_m(found, 0)}"
             + (", so the budget binds" if found["p95"] is not None and found["p95"] >= c["budget"] else "")
             + f"; IT&E stops after {_m(all_rows['trials'], 0)} trials ({_m(all_rows['ite_seconds'], 0)} s; the "
             "thesis' IT&E figures are in `docs/ite-report.md`)."]
    further = _winners(stats, "vs_ite", "greater")
    less = _winners(stats, "vs_ite", "less")
    tied = [k for k in stats if k not in further and k not in less]
    text = ("- Performance recovered (5 s on the damaged real robot): T-Resilience's gait walks significantly further "
            f"than IT&E's on {_names(further) or 'no condition'} and less far on {_names(less) or 'no condition'}"
            + (f"; no significant difference on {_names(tied)}" if tied else "") + ".")
    if C_DAMAGED in stats:
        row = stats[C_DAMAGED]
        p = min(row["vs_ite"]["greater"]["p"] or 1.0, row["vs_ite"]["less"]["p"] or 1.0)
        text += (f" Over the damaged conditions together ({row['runs']} runs) T-Resilience reaches "
                 f"{_m(row['t_resilience'])} m and IT&E {_m(row['ite'])} m (p = {p:.2g}).")
    lines.append(text)
    beaten = _winners(stats, "vs_self_model", "less")
    rescued = _winners(stats, "vs_self_model", "greater")
    text = "- Against the self-model's best gait, tested once: T-Resilience walks significantly further on "
    text += (f"{_names(rescued)}, where the tests on the robot are what the difference is learned from" if rescued
             else "no condition")
    text += (f", and less far on {_names(beaten)}, where the best intact gait still walks and the tests spent on "
             "early, slow populations and the transferability objective hold the search back" if beaten else
             ", and less far on none")
    if C_DAMAGED in stats:
        row = stats[C_DAMAGED]
        text += (f" (over the damaged conditions {_m(row['t_resilience'])} m against {_m(row['self_model_best'])} m, "
                 f"p = {row['vs_self_model']['greater']['p']:.2g})")
    lines.append(text + ".")
    evaluations = [r["t_resilience"]["self_model_evaluations"] for r in every]
    lines.append(
        "- The two methods search different controllers (the 24- and the 36-parameter one, spec 2.2 and 2.1) with "
        f"different budgets ({_span(evaluations)} self-model evaluations per run; a map of "
        f"{c['duty_map_evaluations']:,} evaluations): the comparison is of the procedures as specified, not of equal "
        "computation.")
    return lines


def _provenance_text(results: dict[str, Any]) -> str:
    """Where each part's numbers come from, as its stored provenance says."""
    parts, older = [], []
    for part in "ABC":
        p = results.get(part, {}).get("provenance")
        runs: dict[str, list[str]] = {}  # the runs of a resumed part, by what they ran on
        b = results.get(part, {}) if part == "B" else {}
        for r in b.get("runs", []):
            if isinstance(r.get("provenance"), dict):
                runs.setdefault(provenance_text(r["provenance"]), []).append(f"run {r['run']}")
        for text in dict.fromkeys(provenance_text(r["provenance"]) for r in b.get("reference", {}).get("runs", [])
                                  if isinstance(r.get("provenance"), dict)):
            runs.setdefault(text, []).append("the reference experiment")
        if len(runs) > 1:
            parts.append(f"part {part} ran on " + "; ".join(f"{text} ({', '.join(labels)})"
                                                         for text, labels in runs.items()))
        elif isinstance(p, dict):
            kept = dict.fromkeys(provenance_text(r["t_resilience_provenance"]) for r in
                                 (results[part]["runs"] if part == "C" else [])
                                 if isinstance(r.get("t_resilience_provenance"), dict))
            parts.append(f"part {part} ran on {provenance_text(p)}" + (
                f" (its T-Resilience runs, kept when the duty-factor map changed, on {'; '.join(kept)})" if kept else ""))
        elif part in results and "provenance" in results:
            older.append(part)
    if older:
        parts.append(f"part{'s' * (len(older) > 1)} {', '.join(older)} come{'s' * (len(older) == 1)} from an earlier "
                     f"run: {results['provenance']}")
    return "; ".join(parts)


def _command(results: dict[str, Any]) -> str:
    """The command that reruns the stored parts with the stored settings."""
    a, b, c = results.get("A", {}), results.get("B", {}), results.get("C", {})
    flags = [("--evals", a.get("evaluations") or b.get("evaluations")), ("--pop-size", a.get("pop_size")),
             ("--targets", a.get("targets_count")), ("--target-pop", a.get("target_pop")),
             ("--seeds", len(a["runs"]) if a.get("runs") else None),
             ("--transfer-every", b.get("transfer_every")),
             ("--budget", c.get("budget")), ("--tres-pop", c.get("pop_size")),
             ("--runs", max(len(b.get("runs", [])), 1 + max((r["run"] for r in c.get("runs", [])), default=-1)) or None),
             ("--severity", c.get("severity", b.get("severity"))),
             ("--tres-generations", c.get("generations")), ("--seed", a.get("seed", b.get("seed", c.get("seed"))))]
    parts = " ".join(p for p in "ABC" if p in results)
    return (f".venv/bin/python bench/tbr_validation.py --parts {parts} --out docs "
            + " ".join(f"{flag} {value}" for flag, value in flags if value is not None))


def _legs(conditions: dict[str, Any]) -> str:
    groups: dict[str, list[str]] = {}
    for cond, row in conditions.items():
        if row["legs"]:
            legs = row["legs"]
            key = f"leg {legs[0]}" if len(legs) == 1 else "legs " + _names([str(x) for x in legs])
            groups.setdefault(key, []).append(cond)
    return "; ".join(f"{key} for {_names(conds)}" for key, conds in groups.items())


def setup(results: dict[str, Any]) -> list[str]:
    """What ran, from the results and from the code's definitions of the methods."""
    lines = [f"- Robot: the MuJoCo hexapod (`sim/`), 24-parameter controller (spec 2.2), endpoint = body "
             f"displacement after {ENDPOINT_SECONDS:g} s in the start frame, quality = minus the orientation error "
             "(`learning.tasks.endpoint_quality`).",
             "- Measures (`learning.metrics`, spec 3.5): sparseness = mean distance from a grid over the region of "
             "interest to the nearest controller; orientation error = mean over the controllers inside the region."]
    if "A" in results:
        a = results["A"]
        cfg = a.get("settings") or {k: getattr(TBRConfig(), k) for k in ("k", "rho", "tau")}
        task = HexapodEndpointTask
        span = np.subtract(task.high, task.low)
        lines += [
            f"- TBR-Evolution, NS, NSLC: population {a['pop_size']}, {a['generations']} generations "
            f"({a['evaluations']:,} evaluations), k = {cfg['k']}, novelty threshold rho = {cfg['rho']:g} m, "
            f"tau = {cfg['tau']:g} m, NSGA-II with the genotypic-diversity objective and `nsga2.Breeding`'s "
            "variation (SBX and polynomial mutation).",
            f"- MAP-Elites: the endpoint map of spec 3.3 ({task.bins[0]} x {task.bins[1]} cells over {span[0]:g} m x "
            f"{span[1]:g} m, {task.initial_batch} random then batches of {task.batch_size}), same "
            f"{a['evaluations']:,} evaluations.",
            f"- Per-target controls: {a['targets_count']} k-means targets in the region of interest (thesis: "
            f"{THESIS_PER_TARGET['targets']}), one NSGA-II each minimising (distance to target, orientation error)"
            + (f", population {a['target_pop']}" if "target_pop" in a else "")
            + f", the {a['evaluations']:,} evaluations split evenly; \"nearest\" keeps the Pareto-front controller "
            "closest to each target, \"orientation\" the best-oriented one near it (`per_target.per_target_controls`)."]
    if "B" in results:
        b = results["B"]
        lines.append(f"- The \"real\" robots of part B: `sim.make_robot(\"hexapod\", reality_gap=\"SEED:{b['severity']:g}\")` "
                     "with SEED = 100 x seed + run + 1, part C's robots undamaged (friction, masses, servo gains, "
                     "backlash, latency and odometry noise perturbed, `sim.RealityGap`), driven through the HAL "
                     "(`controllers.run_episode`), one episode per transfer. Run r seeds both searches with seed + r.")
    if "C" in results:
        c = results["C"]
        robot = (f"the reality-gap robot of seed 100 x seed + run + 1 at severity {c['severity']:g} "
                 "(one robot per run, the same in every condition)" if c["severity"] > 0 else "no reality gap")
        lines.append(
            f"- Part C: damage on the MuJoCo hexapod (`sim.damage`), {_legs(c['conditions'])}, {robot}. "
            f"T-Resilience: self-model = the intact batched simulator, population {c['pop_size']}, {c['generations']} "
            f"generations, {c['budget']} tests of {ENDPOINT_SECONDS:g} s on the damaged robot. IT&E: the duty-factor "
            f"map `{c['duty_map']}` ({c['duty_map_elites']:,} elites) with the thesis M-BOA settings "
            "(`learning.mboa.HEXAPOD`), 5-s trials. Both returned gaits are then measured for 5 s on the damaged "
            "robot. Run r seeds both methods with seed + r.")
    return lines


def report(results: dict[str, Any]) -> str:
    """The page for a results file: tables, figures and findings computed from it, so that it is rewritten,
    never edited, when the numbers change. Method notes that name no measured figure live in ``CHOICES``."""
    a = results.get("A", {})
    evals = a.get("evaluations") or results.get("B", {}).get("evaluations")
    text = ["# Transferability: TBR-Evolution and T-Resilience, validated at a two-core scale", "",
            "What was measured, how to reproduce it, and how it compares with the thesis (\"Creative Adaptation "
            "through Learning\", chapters 3.2 and 4.2; spec sections 5 and 6). The original experiments ran "
            f"{THESIS_EVALUATIONS / 1e6:g} M evaluations per repertoire on a cluster"
            + (f"; the searches here ran {evals:,}, about 1/{THESIS_EVALUATIONS / evals:.0f} of that, so the numbers "
               "are to be read as trends, not as replications" if evals else "")
            + f". The choices the thesis leaves open, and why, are in `{CHOICES}`.", "",
            "Rerun the experiments (the figures and `transferability-results.json` land in `docs/`), then rewrite "
            "this page from the stored results without running anything:", "",
            f"    {_command(results)}",
            "    .venv/bin/python bench/tbr_validation.py --from-json docs/transferability-results.json", ""]
    note = "Every search is seeded and the simulator is deterministic, so the same command on the same code gives " \
           "the same numbers."
    if _provenance_text(results):
        note += f" Provenance: {_provenance_text(results)}."
    if "seconds" in results:
        note += f" The stored run took about {sum(results['seconds'].values()) / 60:.0f} minutes."
    text += [note, "", "## Set-up", "", *setup(results), ""]
    if "A" in results:
        text += ["## A. Simulation only: MAP-Elites vs TBR-Evolution vs NS vs NSLC vs the per-target controls", "",
                 *table_a(a), "![repertoires](transferability-repertoires.png)", "",
                 "![curves](transferability-curves.png)", "",
                 f"*Figures: the archives of seed {a['seed']} after {a['evaluations']:,} evaluations (as thesis Figs. 3.4, 3.5, 3.14: dots "
                 "are endpoints, solid lines the final orientation, dashed the desired one) and the "
                 "median curves over seeds of controllers, sparseness and orientation error against evaluations (as Figs. 3.7 "
                 "and 3.15).*", "",
                 *findings_a(a), ""]
    if "B" in results:
        b = results["B"]
        text += ["## B. Against reality-gap robots: TBR with vs without transferability", "", *table_b(b),
                 "![transferability map](transferability-map.png) ![accuracy](transferability-accuracy.png)", "",
                 "*Left: transferability map of the first robot (as Fig. 3.10, centre): "
                 "for each point, the predicted |E_sim - E_real| of the nearest controller; squares are the transferred "
                 "controllers. Right: per robot, the errors of the controllers selected in the test regions "
                 "(`reality_check.evaluation_regions`; best T^ per region with transferability, best quality per "
                 "region without), each run once on the robot through the HAL.*", "",
                 *findings_b(b), ""]
        if reference_statistics(b):
            text += [*table_reference(b), *findings_reference(b), ""]
    if "C" in results:
        text += ["## C. T-Resilience vs IT&E per damage condition", "", *table_c(results["C"]),
                 "![T-Resilience, IT&E and the self-model's best gait per condition](transferability-recovery.png)", "",
                 "*Distances are forward displacement (m) in 5 s on the damaged robot. \"Self-model's best gait\": the "
                 "same T-Resilience search given a single test at its end (before any test T^ is constant, so the "
                 "test is the self-model's fastest gait): what the search gives without learning from the robot. "
                 "IT&E: the thesis' M-BOA settings.*", "", *findings_c(results["C"]), ""]
    if "seconds" in results:
        text += [wall_time(results) + ".", ""]
    return "\n".join(text)


def write_report(results: dict[str, Any], where: Path) -> Path:
    path = where / "transferability-report.md"
    path.write_text(report(results))
    return path
