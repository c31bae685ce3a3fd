"""The protocol's report, computed from its data alone: ``OUT/report.json`` (every figure the page shows),
``OUT/report.md`` and its plots, with the thesis' numbers side by side.

Statistics follow the thesis (median [5th; 95th percentile] over runs and maps) and add, for every comparison
the page makes, a bootstrap 95% interval of the median and a one-sided rank test (``learning.stats``). The
discussion is written from the same numbers: a "beats" needs its test, a "matches" means the thesis' median
lies inside this project's interval.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from learning import mapfile
from learning.metrics import summary
from learning.stats import SIGNIFICANCE, compare, compare_successes, describe, finite, proportion_ci
from tools import scenarios
from tools.common import markdown_table, to_jsonable
from tools.plots import grouped_boxes
from tools.protocol import BUILD_KEYS, METHODS, Protocol, Source, curve_points, load, results

# The thesis' results this protocol reproduces (thesis ch. 4, Fig. 4.9 and its text; spec 3.1 and 4): trials
# and robot seconds of the physical hexapod as median [5th; 95th percentile] over 8 maps x 5 runs, and the
# duty-factor maps it adapted from.
THESIS_SOURCE = "Cully, Creative Adaptation through Learning, ch. 4 (Fig. 4.9c and text); spec 3.1"
THESIS_TRIALS = {"C1": (3.0, 2.0, 5.0), "C6": (3.5, 2.0, 10.0), "C2-C6": (8.0, 3.0, 16.0)}
THESIS_SECONDS = {"C1": (24.0, 16.0, 41.0), "C6": (29.0, 16.0, 82.0), "C2-C6": (66.0, 24.0, 134.0)}
THESIS_MAPS = {"maps": 8, "evaluations": 40_000_000, "coverage": 0.84, "elites": (13_122, 13_239),
               "best_m": (2.09, 2.30)}
METHOD_NAMES = {"ite": "IT&E", "best": "best elite, no adaptation", "random": "random search",
                "zero_prior": "BO, zero prior"}
MEASURES = {"coverage": "coverage", "qd_score": "QD-score", "best": "best elite"}  # what maps are compared on, in order
THESIS_ARM = {"source": "Cully, Creative Adaptation through Learning, ch. 4 (Fig. 4.9d-f); spec 1.3 and 3.4",
              "maps": 15, "evaluations": 20_000_000, "conditions": 14, "success_cm": 5.0}
DAMAGED = "C2-C6"  # the thesis' "five damage conditions"
ALL = "all"  # every condition of a reaching robot together
CURVES_FIGURE, TRIALS_FIGURE, PERFORMANCE_FIGURE = "maps-curves.png", "trials.png", "performance.png"
SOURCES_FIGURE, BASE_FIGURE = "sources.png", "base.png"


# --- data -----------------------------------------------------------------------------------------


def map_curves(protocol: Protocol) -> dict[str, list[dict[str, Any]]]:
    """Per operator, each seed's curve (evaluations, coverage, QD-score, best), one point per checkpoint."""
    curves: dict[str, list[dict[str, Any]]] = {}
    for variation in protocol.maps.variations:
        for seed in protocol.maps.seeds:
            path = protocol.metrics_path(variation, seed)
            if not path.exists():
                continue
            points = curve_points(path)
            curve = [points[e] for e in sorted(points) if e <= protocol.maps.evaluations]
            curves.setdefault(variation, []).append({
                "seed": seed, "evaluations": [p["evaluations"] for p in curve],
                "coverage": [p["coverage"] for p in curve], "qd_score": [p["qd_score"] for p in curve],
                "best": [p["best"] for p in curve]})
    return curves


def map_finals(protocol: Protocol, source: Source | None = None) -> dict[str, list[dict[str, Any]]]:
    """Per operator of ``[maps]`` (or of one source), what each seed's finished map holds (a map still being
    built is compared on the curves only: the table compares equal budgets)."""
    task, variations, seeds, evaluations = ((protocol.maps.task, protocol.maps.variations, protocol.maps.seeds,
                                             protocol.maps.evaluations) if source is None else
                                            (source.task, (source.variation,), source.seeds, source.evaluations))
    finals: dict[str, list[dict[str, Any]]] = {}
    for variation in variations:
        for seed in seeds:
            path = protocol.map_path(variation, seed, task)
            if not path.exists():
                continue
            m = mapfile.load(path)
            if m.evaluations < evaluations:
                continue
            doc = summary(m.performance, m.cell_count, float(m.metadata.get("qd_offset", 0.0) or 0.0))
            finals.setdefault(variation, []).append({"seed": seed, "evaluations": m.evaluations, **doc})
    return finals


def maps_at_common_budget(protocol: Protocol) -> tuple[dict[str, list[dict[str, Any]]], int] | None:
    """While ``[maps]`` is being built: every map as its curve has it at the largest budget all of them have
    logged, and that budget (None when they are all finished, or one has logged nothing yet)."""
    maps = [(v, seed) for v in protocol.maps.variations for seed in protocol.maps.seeds]
    if all(protocol.map_path(v, seed).exists() and mapfile.load(protocol.map_path(v, seed)).evaluations
           >= protocol.maps.evaluations for v, seed in maps):
        return None
    logged = {}
    for variation, seed in maps:
        path = protocol.metrics_path(variation, seed)
        if not path.exists():
            return None
        logged[(variation, seed)] = curve_points(path)
    common = set.intersection(*(set(points) for points in logged.values())) if logged else set()
    if not common:
        return None
    budget = max(common)
    finals: dict[str, list[dict[str, Any]]] = {}
    for (variation, seed), points in logged.items():
        doc = points[budget]
        finals.setdefault(variation, []).append({"seed": seed, **{key: doc[key] for key in (
            "evaluations", "cells", "filled", "coverage", "qd_score", "best", "mean")}})
    return finals, budget


def analyse(protocol: Protocol, runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Everything the page shows, from the maps and the finished units ``runs`` (``protocol.results``)."""
    building = maps_at_common_budget(protocol)
    finals = map_finals(protocol) if building is None else building[0]
    maps = _maps_section(finals, *protocol.adaptation.variations[:2])
    if building is not None:
        maps["budget"] = building[1]
    reference = protocol.sources[0].name
    kind = scenarios.task_scenario(protocol.maps.task).kind
    mine = [r for r in runs if r["source"] == reference]
    return {"protocol": {"name": protocol.name, "source": str(protocol.source), "kind": kind,
                         **({"base": str(protocol.base)} if protocol.base else {}),
                         "reaches": scenarios.reaches(kind), "maps": vars(protocol.maps), "adaptation": vars(protocol.adaptation)},
            "maps": maps,
            "curves": map_curves(protocol),
            "adaptation": (_reach_section(mine) if scenarios.reaches(kind) else
                           _adaptation_section(mine, protocol.adaptation.conditions)),
            "sources": _sources_section(protocol, runs),
            "base": _base_section(protocol, runs),
            "provenance": _provenance(protocol),
            "thesis": {"source": THESIS_SOURCE, "trials": THESIS_TRIALS, "seconds": THESIS_SECONDS,
                       "maps": THESIS_MAPS} if not scenarios.reaches(kind) else THESIS_ARM}


def _provenance(protocol: Protocol) -> list[dict[str, Any]]:
    path = protocol.out / "provenance.jsonl"
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _maps_section(finals: dict[str, list[dict[str, Any]]], reference: str, challenger: str | None = None) -> dict[str, Any]:
    """Per operator the final maps' spread, each operator against the reference one and each other operator
    against the challenger, the one whose maps are compared in adaptation (Mann-Whitney over seeds, one-sided
    in both directions)."""
    out: dict[str, Any] = {"operators": {}, "tests": _operator_tests(finals, reference, ())}
    for variation, maps in finals.items():
        out["operators"][variation] = {key: describe([m[key] for m in maps]) for key in
                                       ("coverage", "qd_score", "best", "mean", "filled", "evaluations")}
    if challenger is not None:
        tests = _operator_tests(finals, challenger, (reference,))
        if tests:
            out["against"] = {"operator": challenger, "tests": tests}
    return out


def _operator_tests(finals: dict[str, list[dict[str, Any]]], against: str,
                    skip: Sequence[str]) -> dict[str, dict[str, Any]]:
    base = finals.get(against, [])
    return {variation: {key: _both_ways([m[key] for m in maps], [m[key] for m in base], paired=False)
                        for key in MEASURES}
            for variation, maps in finals.items() if base and variation != against and variation not in skip}


def _both_ways(a: list[Any], b: list[Any], paired: bool) -> dict[str, dict[str, Any]]:
    """One-sided tests of ``a`` higher than ``b`` and of ``a`` lower: a difference either way is said."""
    return {side: compare(a, b, paired=paired, alternative=side).to_json() for side in ("greater", "less")}


def _value(run: dict[str, Any], method: str) -> float | None:
    best = run["methods"][method]["best"]
    return None if best is None else float(best)


def _ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a is not None and b is not None and b > 0 and math.isfinite(b) else None


def _adaptation_section(runs: list[dict[str, Any]], conditions: Sequence[str]) -> dict[str, Any]:
    """Per condition (and for the damaged ones together): IT&E's trials, robot seconds and performance, each
    method's performance against the oracle and the intact robot, and IT&E against each baseline (paired
    Wilcoxon: the same map, condition and real robot)."""
    intact = {(r["map"], r["run"]): _value(r, "ite") for r in runs if r["condition"] == "C1"}
    groups = _by_condition(runs)
    rows = {}
    for name, group in groups.items():
        row: dict[str, Any] = {"runs": len(group), "maps": len({r["map"] for r in group})}
        row["trials"] = describe([r["methods"]["ite"]["trials"] for r in group])
        row["robot_seconds"] = describe([r["methods"]["ite"]["robot_seconds"] for r in group])
        row["oracle"] = describe([r["oracle"]["best"] for r in group])
        for method in METHODS:
            values = [_value(r, method) for r in group]
            row[method] = {"best": describe(values),
                           "vs_oracle": describe([_ratio(v, r["oracle"]["best"]) for v, r in zip(values, group,
                                                                                                   strict=True)]),
                           "vs_intact": describe([_ratio(v, intact.get((r["map"], r["run"]))) for v, r in
                                                  zip(values, group, strict=True)]),
                           "trials": describe([r["methods"][method]["trials"] for r in group])}
        ite = [_value(r, "ite") for r in group]
        row["tests"] = {method: _both_ways(ite, [_value(r, method) for r in group], paired=True)
                        for method in METHODS if method != "ite"}
        rows[name] = row
    return {"order": list(rows), "conditions": rows, "runs": len(runs)}


def _distance_cm(run: dict[str, Any], method: str) -> float | None:
    """A reaching robot's best trial's distance to its target (its performance is minus the distance in m)."""
    best = _value(run, method)
    return None if best is None else -100.0 * best


def _success(run: dict[str, Any], method: str) -> bool:
    """Whether a method's best trial met the run's success threshold (the arm: within 5 cm)."""
    best = run["methods"][method]["best"]
    return best is not None and best >= run["threshold"]


def _reach_section(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Per condition and over all of them: each method's successes with their exact interval, trials and
    final distance; the estimated oracle's successes; IT&E against each baseline (exact McNemar test on the
    paired runs)."""
    rows = {}
    for name, group in _reach_groups(runs).items():
        n = len(group)
        oracle = sum(r["oracle"]["best"] is not None and r["oracle"]["best"] >= r["threshold"] for r in group)
        row: dict[str, Any] = {"runs": n, "maps": len({r["map"] for r in group}),
                               "oracle": {"successes": oracle, "ci": proportion_ci(oracle, n)}}
        for method in METHODS:
            wins = sum(_success(r, method) for r in group)
            row[method] = {"successes": wins, "ci": proportion_ci(wins, n),
                           "trials": describe([r["methods"][method]["trials"] for r in group]),
                           "distance_cm": describe([_distance_cm(r, method) for r in group])}
        ite = [_success(r, "ite") for r in group]
        row["tests"] = {m: compare_successes(ite, [_success(r, m) for r in group]).to_json()
                        for m in METHODS if m != "ite"}
        rows[name] = row
    return {"order": list(rows), "conditions": rows, "runs": len(runs)}


def _damaged(name: str) -> bool:
    return name.split(":")[0] in ("C2", "C3", "C4", "C5", "C6")


def _by_condition(runs: list[dict[str, Any]], pool_from: int = 1, pool: str = DAMAGED,
                  member: Callable[[str], bool] = _damaged) -> dict[str, list[dict[str, Any]]]:
    """The runs per condition in their order, and the ``member`` conditions pooled as ``pool`` when there
    are ``pool_from`` or more of them."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in runs:
        groups.setdefault(r["condition"], []).append(r)
    pooled = [c for c in groups if member(c)]
    if len(pooled) >= pool_from:
        groups[pool] = [r for c in pooled for r in groups[c]]
    return groups


def _reach_groups(runs: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """A reaching robot's runs per condition, and all of them together as ``all``."""
    return _by_condition(runs, 2, ALL, lambda _: True)


def _sources_section(protocol: Protocol, runs: list[dict[str, Any]]) -> dict[str, Any]:
    """IT&E from every other source against IT&E from the reference one, robot by robot (the same real robot,
    condition and trial seed): per condition the trials and the performance, with paired Wilcoxon tests of
    both, and each source's maps."""
    reference, *others = protocol.sources
    paired = {(r["robot"], r["condition"]): r for r in runs if r["source"] == reference.name}
    out: dict[str, Any] = {"reference": reference.name, "sources": {}}
    for source in others:
        mine = [r for r in runs if r["source"] == source.name]
        rows = {}
        for name, group in _by_condition(mine, pool_from=2).items():
            theirs = [paired.get((r["robot"], r["condition"])) for r in group]
            walked = [_value(r, "ite") for r in group]
            walked_ref = [None if t is None else _value(t, "ite") for t in theirs]
            trials = [r["methods"]["ite"]["trials"] for r in group]
            trials_ref = [None if t is None else t["methods"]["ite"]["trials"] for t in theirs]
            rows[name] = {"runs": len(group), "paired": sum(t is not None for t in theirs),
                          "trials": describe(trials), "reference_trials": describe(trials_ref),
                          "ite": describe(walked), "reference_ite": describe(walked_ref),
                          "vs_oracle": describe([_ratio(v, r["oracle"]["best"]) for v, r in
                                                 zip(walked, group, strict=True)]),
                          "tests": {"performance": _both_ways(walked, walked_ref, paired=True),
                                    "trials": _both_ways(trials, trials_ref, paired=True)}}
        maps = map_finals(protocol, source).get(source.variation, [])
        out["sources"][source.name] = {
            "task": source.task, "variation": source.variation, "conditions": rows, "order": list(rows),
            "maps": {key: describe([m[key] for m in maps]) for key in ("coverage", "best", "evaluations")}}
    return out


def base_runs(protocol: Protocol) -> list[dict[str, Any]]:
    """A variant's base protocol's finished units (none for a protocol that is not a variant)."""
    return results(load(protocol.base)) if protocol.base else []


def _cells(run: dict[str, Any]) -> list[int]:
    """The cells IT&E tried, in order."""
    return [trial[0] for trial in run["methods"]["ite"]["log"]]


def _base_maps(protocol: Protocol, base: Protocol) -> dict[str, Any]:
    """A budget variant's finished maps against the base's of the same operator and seed: coverage, QD-score,
    best and mean elite, with paired Wilcoxon tests over seeds."""
    here, there = map_finals(protocol), map_finals(base)
    out = {}
    for variation, maps in here.items():
        theirs = {m["seed"]: m for m in there.get(variation, [])}
        pairs = [(m, theirs[m["seed"]]) for m in maps if m["seed"] in theirs]
        if pairs:
            out[variation] = {"seeds": len(pairs), **{key: {
                "here": describe([a[key] for a, _ in pairs]), "base": describe([b[key] for _, b in pairs]),
                "tests": _both_ways([a[key] for a, _ in pairs], [b[key] for _, b in pairs], paired=True)}
                for key in ("coverage", "qd_score", "best", "mean")}}
    return out


def _base_section(protocol: Protocol, runs: list[dict[str, Any]]) -> dict[str, Any]:
    """A variant against its base, run by run on the same robots (the same source, map seed, run and
    condition): per source and condition IT&E's performance, share of its oracle and trials, and the best
    elite without adaptation, here and in the base, with paired Wilcoxon tests."""
    if protocol.base is None:
        return {}
    base = load(protocol.base)
    changed = {key: [getattr(base.adaptation, key), value] for key, value in vars(protocol.adaptation).items()
               if key not in ("variations", "seeds", "conditions", "runs") and getattr(base.adaptation, key) != value}
    own_maps = protocol.maps_dir is None
    if own_maps:
        changed.update({key: [getattr(base.maps, key), getattr(protocol.maps, key)] for key in BUILD_KEYS[:3]
                        if getattr(base.maps, key) != getattr(protocol.maps, key)})
    reaching = scenarios.reaches(scenarios.task_scenario(protocol.maps.task).kind)
    measures: dict[str, Callable[[dict[str, Any]], Any]] = {
        "ite": lambda r: _value(r, "ite"), "best": lambda r: _value(r, "best"),
        "trials": lambda r: r["methods"]["ite"]["trials"]}
    if reaching:  # distances in cm: lower is better
        measures.update(ite=lambda r: _distance_cm(r, "ite"), best=lambda r: _distance_cm(r, "best"))
    else:
        measures["vs_oracle"] = lambda r: _ratio(_value(r, "ite"), r["oracle"]["best"])
    theirs = {(r["source"], r["robot"], r["condition"]): r for r in results(base)}
    out: dict[str, Any] = {"base": str(protocol.base), "name": base.name, "changed": changed, "sources": {},
                           "maps": _base_maps(protocol, base) if own_maps else {}}
    for source in protocol.sources:
        rows = {}
        mine = [r for r in runs if r["source"] == source.name]
        groups = _reach_groups(mine) if reaching else _by_condition(mine, pool_from=2)
        for name, group in groups.items():
            pairs = [theirs.get((r["source"], r["robot"], r["condition"])) for r in group]
            row: dict[str, Any] = {"runs": len(group), "paired": sum(t is not None for t in pairs),
                                   "same_trials": sum(t is not None and _cells(r) == _cells(t)
                                                      for r, t in zip(group, pairs, strict=True))}
            for key, value in measures.items():
                here = [value(r) for r in group]
                there = [None if t is None else value(t) for t in pairs]
                row[key] = {"here": describe(here), "base": describe(there),
                            "tests": _both_ways(here, there, paired=True)}
            if reaching:
                both = [(_success(r, "ite"), _success(t, "ite")) for r, t in zip(group, pairs, strict=True)
                        if t is not None]
                here_won, there_won = [h for h, _ in both], [t for _, t in both]
                row["successes"] = {"here": sum(here_won), "base": sum(there_won), "tests": {
                    "greater": compare_successes(here_won, there_won).to_json(),
                    "less": compare_successes(there_won, here_won).to_json()}}
            rows[name] = row
        out["sources"][source.name] = {"order": list(rows), "conditions": rows}
    return out


# --- the page -------------------------------------------------------------------------------------


def _cell(d: dict[str, Any], digits: int = 1, scale: float = 1.0) -> str:
    if d["n"] == 0 or d["median"] is None:
        return "-"
    return (f"{scale * d['median']:.{digits}f} [{scale * d['p5']:.{digits}f}; {scale * d['p95']:.{digits}f}]")


def _ci(d: dict[str, Any], digits: int = 1, scale: float = 1.0) -> str:
    if d["n"] < 2 or d["ci_low"] is None:
        return "-"
    return f"{scale * d['ci_low']:.{digits}f}-{scale * d['ci_high']:.{digits}f}"


def _count(n: float, noun: str) -> str:
    return f"{n:g} {noun}{'' if n == 1 else 's'}"


def _thesis(table: dict[str, tuple[float, float, float]], name: str) -> str:
    key = name.split(":")[0] if name != DAMAGED else DAMAGED
    if key not in table:
        return "-"
    med, lo, hi = table[key]
    return f"{med:g} [{lo:g}; {hi:g}]"


def _p(test: dict[str, Any]) -> str:
    if test["n"] == 0 or test["p"] is None:
        return "-"
    return f"{test['p']:.2g}{' *' if test['significant'] else ''}"


def render(doc: dict[str, Any]) -> str:
    """The page, from :func:`analyse`'s document only."""
    p = doc["protocol"]
    lines = [f"# Protocol {p['name']}: damage recovery on the {p['kind']}, with statistics", "",
             f"Generated by `adapt experiment report {p['source']}` from the protocol's data (its maps and "
             "`runs.jsonl`); every number below is in `report.json`. Medians with [5th; 95th percentile] over "
             "runs and maps as the thesis reports them; `CI` is a bootstrap 95% interval of the median; `p` is "
             f"a one-sided rank test, `*` below {SIGNIFICANCE:g}. Thesis: "
             f"{THESIS_ARM['source'] if p['reaches'] else THESIS_SOURCE}.", ""]
    if p.get("base"):
        built = {k: v for k, v in doc["base"]["changed"].items() if k in BUILD_KEYS}
        lines += [f"A variant of `{p['base']}`: " + (f"on the same robots, from maps of the same seeds built with "
                                                      f"{_settings_text(built)}; the maps below are its own." if built
                                                      else "the same maps (below), other adaptation settings."), ""]
    lines += _maps_part(doc)
    if doc["adaptation"]["runs"]:
        lines += _reach_part(doc) if p["reaches"] else _adaptation_part(doc)
        lines += _sources_part(doc) + _base_part(doc)
    else:  # the tables and figures would be empty
        lines += ["## Adaptation", "", "No adaptation run has finished yet: the runs start from finished maps "
                  "(`adapt experiment status` says how far the maps are).", ""]
    lines += ["## Discussion", ""] + [f"- {s}" for s in discussion(doc)] + [""]
    lines += ["## Provenance", ""]
    seen: dict[tuple[str, str], int] = {}
    for entry in doc["provenance"]:
        key = (entry.get("stage", "run"), entry.get("text", ""))
        seen[key] = seen.get(key, 0) + 1
    for (stage, text), count in seen.items():
        lines.append(f"- {stage} ({_count(count, 'invocation')}): {text}")
    if not doc["provenance"]:
        lines.append("- no provenance recorded")
    return "\n".join(lines) + "\n"


def _maps_part(doc: dict[str, Any]) -> list[str]:
    maps, plan = doc["maps"], doc["protocol"]["maps"]
    thesis = THESIS_ARM if doc["protocol"]["reaches"] else THESIS_MAPS
    unit = "" if doc["protocol"]["reaches"] else " (m)"
    against = maps.get("against")
    also = f" and against `{against['operator']}`, the other one adapted from" if against else ""
    lines = ["## Maps", "",
             f"{_count(len(plan['seeds']), 'independent map')} per operator of the {plan['task']} task, {plan['evaluations']:,} evaluations "
             f"each (thesis: {thesis['maps']} maps of about {thesis['evaluations']:,}). Median [5th; 95th "
             f"percentile] over seeds; `p` tests each operator against the adapted-from one{also} (Mann-Whitney, "
             "one-sided: higher, then lower).", ""]
    if maps.get("budget"):
        lines += [f"The maps are still being built: the table compares them at {maps['budget']:,} evaluations, "
                  "the largest budget every map has reached (from their curves).", ""]
    rows = []
    for variation, d in maps["operators"].items():
        row = [f"`{variation}`", str(d["evaluations"]["n"]), _cell(d["coverage"], 1, 100), _cell(d["qd_score"], 0),
               _cell(d["best"], 2), _cell(d["mean"], 2), _p_cell(maps["tests"].get(variation))]
        rows.append(row + ([_p_cell(against["tests"].get(variation), "-")] if against else []))
    if not doc["protocol"]["reaches"]:
        lo, hi = THESIS_MAPS["best_m"]
        rows.append(["the thesis' maps", str(THESIS_MAPS["maps"]), f"~{100 * THESIS_MAPS['coverage']:.0f}", "-",
                     f"{lo:g}-{hi:g}", "-", "-"] + (["-"] if against else []))
    lines.append(markdown_table(["operator", "maps", "coverage %", "QD-score", f"best{unit}", f"mean{unit}",
                                 "p coverage / QD / best (higher, lower)"]
                                + ([f"p against `{against['operator']}`"] if against else []), rows))
    smallest = min((d["evaluations"]["n"] for d in maps["operators"].values()), default=0)
    if smallest and smallest <= 3:
        lines += ["", f"With {_count(smallest, 'finished map')} per operator a one-sided Mann-Whitney test cannot go below "
                  f"p = {1 / math.comb(2 * smallest, smallest):.2g}: a difference between operators needs more seeds "
                  "to be shown."]
    lines += ["", f"![coverage, QD-score and best elite against evaluations]({CURVES_FIGURE})", ""]
    return lines


def _p_cell(tests: dict[str, Any] | None, missing: str = "reference") -> str:
    return " / ".join(_p(tests[k]["greater"]) + ", " + _p(tests[k]["less"]) for k in
                      MEASURES) if tests else missing


def _adaptation_part(doc: dict[str, Any]) -> list[str]:
    a, plan = doc["adaptation"], doc["protocol"]["adaptation"]
    rows_t, rows_p, rows_b = [], [], []
    for name in a["order"]:
        r = a["conditions"][name]
        rows_t.append([name, f"{r['runs']} ({_count(r['maps'], 'map')})", _cell(r["trials"]), _ci(r["trials"]),
                       _thesis(THESIS_TRIALS, name), _cell(r["robot_seconds"], 0), _thesis(THESIS_SECONDS, name)])
        rows_p.append([name, _cell(r["oracle"], 2),
                       _cell(r["ite"]["best"], 2), _cell(r["ite"]["vs_oracle"], 0, 100), _ci(r["ite"]["vs_oracle"], 0, 100),
                       _cell(r["ite"]["vs_intact"], 0, 100)])
        rows_b.append([name] + [f"{_cell(r[m]['vs_oracle'], 0, 100)} ({_cell(r[m]['trials'], 0)})" for m in METHODS]
                      + [_p(r["tests"][m]["greater"]) for m in METHODS if m != "ite"])
    lines = ["## Adaptation", "",
             f"{a['runs']} runs: {_adapted_maps(doc)}, {plan['runs']} runs per map and "
             f"condition, each on its own real robot (reality gap severity {plan['severity']:g}; one robot per map "
             "and run, damaged in each condition). "
             + (f"The GP's noise variance is {plan['noise']:g} (the thesis': 0.001). " if plan.get("noise") else "")
             + "Trials are 5-s episodes through the HAL after "
             f"{plan['settle']:g} s at the neutral pose. The oracle is estimated: the {plan['oracle_top']} elites the "
             "damaged learning simulator ranks first, measured on the run's real robot. "
             f"{DAMAGED} pools the damaged conditions, the thesis' five. A condition names its legs (C4:0: leg 0 "
             "missing; C5:0,3: legs 0 and 3); the thesis' text does not say which legs it damaged.", "",
             "### Trials and robot time (IT&E)", "",
             markdown_table(["condition", "runs", "trials", "CI", "thesis trials", "robot s", "thesis robot s"], rows_t),
             "", f"![IT&E trials per condition]({TRIALS_FIGURE})", "",
             "### Performance after adaptation (IT&E)", "",
             markdown_table(["condition", "oracle (m)", "IT&E (m)", "% of oracle", "CI", "% of intact"], rows_p),
             "", "`% of intact`: against IT&E on the intact robot in the same map and run (C1).", "",
             "### IT&E against the baselines, each with its own budget", "",
             f"% of the oracle (trials). Budgets: the map's best elite 1 trial, random search and BO with a zero "
             f"prior {plan['baseline_trials']} trials each; IT&E stops by its own rule. `p`: IT&E's performance "
             "higher than the baseline's (Wilcoxon signed-rank, paired by map, condition and robot).", "",
             markdown_table(["condition"] + [METHOD_NAMES[m] for m in METHODS]
                            + [f"p vs {METHOD_NAMES[m]}" for m in METHODS if m != "ite"], rows_b),
             "", f"![performance per condition and method]({PERFORMANCE_FIGURE})", ""]
    return lines


def _adapted_maps(doc: dict[str, Any]) -> str:
    """Which maps the robot adapts from: all of the first operator's, or the seeds ``[adaptation]`` names."""
    plan = doc["protocol"]
    seeds, operator = plan["adaptation"]["seeds"], plan["adaptation"]["variations"][0]
    if not seeds or sorted(seeds) == sorted(plan["maps"]["seeds"]):
        return f"every map of the `{operator}` operator"
    return f"the `{operator}` operator's maps of {_count(len(seeds), 'seed')} ({', '.join(map(str, seeds))})"


def _rate(d: dict[str, Any], n: int) -> str:
    lo, hi = d["ci"]
    return "-" if not n else f"{d['successes']}/{n} ({100 * lo:.0f}-{100 * hi:.0f}%)"


def _reach_part(doc: dict[str, Any]) -> list[str]:
    a, plan = doc["adaptation"], doc["protocol"]["adaptation"]
    rows = []
    for name in a["order"]:
        r = a["conditions"][name]
        rows.append([name, f"{r['runs']} ({_count(r['maps'], 'map')})", _rate(r["oracle"], r["runs"])]
                    + [_rate(r[m], r["runs"]) for m in METHODS]
                    + [_cell(r["ite"]["trials"], 0), _cell(r["ite"]["distance_cm"])]
                    + [_p(r["tests"][m]) for m in METHODS if m != "ite"])
    return ["## Adaptation", "",
            f"{a['runs']} runs: {_adapted_maps(doc)}, {plan['runs']} targets per map "
            f"and condition (0.2-0.55 m from the base, drawn from the map's seed and the run), each run on its own "
            f"real robot (reality gap severity {plan['severity']:g}; one robot per map and run, damaged in each "
            f"condition). Trials are episodes through the HAL after {plan['settle']:g} s at the neutral pose. A run "
            f"succeeds when a trial ends within {THESIS_ARM['success_cm']:g} cm of the target (the thesis' "
            f"criterion); IT&E stops there or after its trial cap. Budgets: the elite the map puts nearest the "
            f"target 1 trial, random search and BO with a zero prior {plan['baseline_trials']} trials each. The "
            f"oracle is estimated: the {plan['oracle_top']} elites the damaged kinematics put nearest the target, "
            "tried on the run's real robot. Successes with their exact (Clopper-Pearson) 95% interval; `p`: IT&E "
            "succeeds more often than the baseline (exact one-sided McNemar test on the paired runs).", "",
            markdown_table(["condition", "runs", "oracle"] + [METHOD_NAMES[m] for m in METHODS]
                           + ["IT&E trials", "IT&E distance (cm)"]
                           + [f"p vs {METHOD_NAMES[m]}" for m in METHODS if m != "ite"], rows),
            "", f"![IT&E trials per condition]({TRIALS_FIGURE})", "",
            f"![successes per condition and method]({PERFORMANCE_FIGURE})", ""]


def _sources_part(doc: dict[str, Any]) -> list[str]:
    sources = doc["sources"]
    if not sources["sources"]:
        return []
    rows = []
    for name, src in sources["sources"].items():
        m = src["maps"]
        maps = (f"{m['evaluations']['n']}: {_cell(m['coverage'], 1, 100)}%, {_cell(m['best'], 2)} m"
                if m["evaluations"]["n"] else "-")
        for condition in src["order"]:
            r = src["conditions"][condition]
            t = r["tests"]
            rows.append([f"`{name}`", maps, condition, f"{r['runs']} ({r['paired']})", _cell(r["trials"]),
                         _cell(r["reference_trials"]), _cell(r["ite"], 2), _cell(r["reference_ite"], 2),
                         _cell(r["vs_oracle"], 0, 100), f"{_p(t['performance']['greater'])}, {_p(t['performance']['less'])}",
                         f"{_p(t['trials']['less'])}, {_p(t['trials']['greater'])}"])
    reference = sources["reference"]
    if not rows:
        return ["### IT&E from other maps", "", f"No run from {', '.join(f'`{n}`' for n in sources['sources'])} has "
                "finished yet.", ""]
    orientation = any(src["task"].endswith("-orientation") for src in sources["sources"].values())
    return ["### IT&E from other maps", "",
            f"IT&E from each other source against IT&E from the `{reference}` maps above, on the same real robots "
            "(the same map seed, run, condition and trial seed; `runs (paired)`). Maps: how many, their coverage "
            "and best elite. `% of oracle` is against the source's own estimated oracle (its top elites on the "
            "damaged simulator, measured on the robot). `p`: Wilcoxon signed-rank, one-sided; performance "
            f"higher, then lower than from `{reference}`; trials fewer, then more."
            + (" The thesis shows its body-orientation runs (C1 and C3, 8 maps x 5 runs) in Fig. 4.9b without "
               "numbers in its text." if orientation else ""), "",
            markdown_table(["source", "maps (coverage, best)", "condition", "runs (paired)", "trials",
                            f"trials from `{reference}`", "IT&E (m)", f"IT&E from `{reference}` (m)", "% of oracle",
                            "p further, less far", "p fewer, more trials"], rows),
            "", f"![IT&E per condition and source]({SOURCES_FIGURE})", ""]


def _settings_text(changed: dict[str, list[Any]]) -> str:
    def shown(key: str, value: Any) -> str:
        if (key == "noise" and not value) or (key == "batch" and value is None):
            return "the task's"  # 0 keeps the task's GP noise, None its batch size
        if isinstance(value, bool) or not isinstance(value, int | float):
            return str(value)
        return f"{value:g}" if isinstance(value, float) else f"{value:,}"

    return ", ".join(f"{key} {shown(key, b)} (base: {shown(key, a)})" for key, (a, b) in changed.items()) \
        or "the base's settings"


def _base_part(doc: dict[str, Any]) -> list[str]:
    base = doc.get("base")
    if not base:
        return []
    if doc["protocol"]["reaches"]:
        return _base_reach_part(base)
    rows = []
    for name, src in base["sources"].items():
        for condition in src["order"]:
            r = src["conditions"][condition]
            rows.append([f"`{name}`", condition, f"{r['runs']} ({r['paired']}, {r['same_trials']})",
                         _cell(r["ite"]["here"], 2),
                         _cell(r["ite"]["base"], 2),
                         f"{_p(r['ite']['tests']['greater'])}, {_p(r['ite']['tests']['less'])}",
                         _cell(r["vs_oracle"]["here"], 0, 100), _cell(r["vs_oracle"]["base"], 0, 100),
                         _cell(r["trials"]["here"]), _cell(r["trials"]["base"]),
                         f"{_p(r['trials']['tests']['less'])}, {_p(r['trials']['tests']['greater'])}",
                         _cell(r["best"]["here"], 2), _cell(r["best"]["base"], 2),
                         f"{_p(r['best']['tests']['greater'])}, {_p(r['best']['tests']['less'])}"])
    lines = _base_intro(base, "higher, then lower here than in the base (trials: fewer, then more)")
    if not rows:
        return lines + ["No run has finished yet.", ""]
    return lines + [markdown_table(["source", "condition", "runs (paired, same trials)", "IT&E (m)", "base (m)", "p",
                                    "% of oracle", "base", "trials", "base", "p", "best elite (m)", "base (m)",
                                    "p"], rows), "", f"![IT&E here and in the base, per condition]({BASE_FIGURE})", ""]


def _base_intro(base: dict[str, Any], sides: str) -> list[str]:
    lines = ["## Against the base protocol", ""]
    if base.get("maps"):
        rows = [[f"`{variation}`", str(d["seeds"])]
                + [f"{scale * d[key]['here']['median']:.4g} / {scale * d[key]['base']['median']:.4g}"
                   f" ({_p(d[key]['tests']['greater'])}, {_p(d[key]['tests']['less'])})"
                   for key, scale in (("coverage", 100), ("qd_score", 1), ("best", 1), ("mean", 1))]
                for variation, d in base["maps"].items()]
        lines += [f"The maps here against the base's of the same seed, with {_settings_text(base['changed'])}: medians "
                  "here / in the base, `p`: Wilcoxon signed-rank over seeds, one-sided; higher, then lower here.", "",
                  markdown_table(["operator", "seeds", "coverage %", "QD-score", "best", "mean"], rows), ""]
    return lines + [
        f"Every run here against its run in `{base['base']}` ({base['name']}): the same source, map seed, "
        f"condition and robot seed, with {_settings_text(base['changed'])}. `runs (paired, same trials)`: "
        "the runs, those with a run in the base, and those where IT&E tried the same elites in the same "
        f"order as there. `p`: Wilcoxon signed-rank, one-sided; {sides}.", ""]


def _base_reach_part(base: dict[str, Any]) -> list[str]:
    """A reaching robot's variant against its base: IT&E's successes (exact McNemar), final distance and
    trials, and the map's nearest elite without adaptation."""
    rows = []
    for name, src in base["sources"].items():
        for condition in src["order"]:
            r = src["conditions"][condition]
            won = r["successes"]
            rows.append([f"`{name}`", condition, f"{r['runs']} ({r['paired']}, {r['same_trials']})",
                         f"{won['here']}", f"{won['base']}",
                         f"{_p(won['tests']['greater'])}, {_p(won['tests']['less'])}",
                         _cell(r["ite"]["here"]), _cell(r["ite"]["base"]),
                         f"{_p(r['ite']['tests']['less'])}, {_p(r['ite']['tests']['greater'])}",
                         _cell(r["trials"]["here"], 0), _cell(r["trials"]["base"], 0),
                         f"{_p(r['trials']['tests']['less'])}, {_p(r['trials']['tests']['greater'])}",
                         _cell(r["best"]["here"]), _cell(r["best"]["base"]),
                         f"{_p(r['best']['tests']['less'])}, {_p(r['best']['tests']['greater'])}"])
    lines = _base_intro(base, "closer, then farther here than in the base (trials: fewer, then more); successes: "
                        f"IT&E within {THESIS_ARM['success_cm']:g} cm on the paired runs, exact McNemar, more, then fewer here")
    if not rows:
        return lines + ["No run has finished yet.", ""]
    return lines + [markdown_table(["source", "condition", "runs (paired, same trials)", "IT&E successes", "base", "p",
                                    "IT&E distance (cm)", "base", "p", "trials", "base", "p",
                                    "nearest elite, no adaptation (cm)", "base", "p"], rows), "",
                    f"![IT&E here and in the base, per condition]({BASE_FIGURE})", ""]


def discussion(doc: dict[str, Any]) -> list[str]:
    """Where the project matches, beats or falls short of the thesis, from the numbers alone."""
    out = []
    maps = doc["maps"]["operators"]
    reference = doc["protocol"]["adaptation"]["variations"][0]
    if reference in maps and not doc["protocol"]["reaches"]:
        cov = maps[reference]["coverage"]["median"]
        best = maps[reference]["best"]["median"]
        evaluations = maps[reference]["evaluations"]["median"]
        out.append(f"Maps fall short of the thesis': {100 * cov:.0f}% coverage and a {best:.2f} m best elite after "
                   f"{evaluations:,.0f} evaluations, against about {100 * THESIS_MAPS['coverage']:.0f}% and "
                   f"{THESIS_MAPS['best_m'][0]:g}-{THESIS_MAPS['best_m'][1]:g} m after about "
                   f"{THESIS_MAPS['evaluations']:,}: the budget is {THESIS_MAPS['evaluations'] / max(evaluations, 1):,.0f}x "
                   "smaller.")
    against = doc["maps"].get("against", {"operator": None, "tests": {}})
    out += [_operator_verdict(variation, reference, tests) for variation, tests in doc["maps"]["tests"].items()]
    out += [_operator_verdict(variation, against["operator"], tests) for variation, tests in against["tests"].items()]
    out += _reach_discussion(doc) if doc["protocol"]["reaches"] else _walk_discussion(doc)
    return out + _sources_discussion(doc) + _base_discussion(doc)


def _operator_verdict(variation: str, reference: str, tests: dict[str, Any]) -> str:
    better = ", ".join(MEASURES[k] for k, t in tests.items() if t["greater"]["significant"])
    worse = ", ".join(MEASURES[k] for k, t in tests.items() if t["less"]["significant"])
    verdict = (f"beats `{reference}` on {better} and is worse on {worse}" if better and worse else
               f"beats `{reference}` on {better}" if better else
               f"is worse than `{reference}` on {worse}" if worse else
               f"shows no significant difference from `{reference}`")
    return f"Operator `{variation}` {verdict} (Mann-Whitney over seeds)."


def _reach_discussion(doc: dict[str, Any]) -> list[str]:
    """A reaching robot: how often IT&E and each baseline succeed, and which differences a test supports."""
    a = doc["adaptation"]
    name = ALL if ALL in a["conditions"] else (a["order"][0] if a["order"] else None)
    if name is None:
        return []
    r = a["conditions"][name]
    n = r["runs"]
    out = [f"{name}: IT&E succeeds in {_rate(r['ite'], n)} of the runs within "
           f"{_count(r['ite']['trials']['median'], 'trial')} (median), the estimated oracle in "
           f"{_rate(r['oracle'], n)}; the thesis' physical arm was tested on {THESIS_ARM['conditions']} conditions "
           f"with {THESIS_ARM['maps']} maps each, success within {THESIS_ARM['success_cm']:g} cm."]
    out.append(_verdict(name, r["tests"], "succeeds significantly more often than", "",
                        "not significantly more often than") + " (exact McNemar).")
    return out


def _direction(tests: dict[str, dict[str, Any]], higher: str, lower: str, neither: str) -> str:
    """Which way a two-way pair of one-sided tests says a difference goes, in words."""
    return higher if tests["greater"]["significant"] else lower if tests["less"]["significant"] else neither


def _smaller_p(tests: dict[str, dict[str, Any]]) -> float:
    """The smaller p of a two-way pair of one-sided tests (1 where a side has none)."""
    return min(tests["greater"]["p"] or 1.0, tests["less"]["p"] or 1.0)


def _verdict(name: str, tests: dict[str, dict[str, Any]], claim: str, strength: str, otherwise: str) -> str:
    """"NAME: IT&E <claim> the baselines its one-sided test supports <strength>; <otherwise> the rest"."""
    beaten = [METHOD_NAMES[m] for m, t in tests.items() if t["significant"]]
    rest = [METHOD_NAMES[m] for m, t in tests.items() if not t["significant"] and t["n"] > 0]
    text = f"{name}: IT&E {claim} {', '.join(beaten) or 'no baseline'}{strength}"
    return text + (f"; {otherwise} {', '.join(rest)}" if rest else "")


def _walk_discussion(doc: dict[str, Any]) -> list[str]:
    """The hexapod: trials against the thesis' physical robot, the share of the oracle, the baselines."""
    out = []
    conditions = doc["adaptation"]["conditions"]
    for name in ("C1", DAMAGED):
        key = next((c for c in doc["adaptation"]["order"] if c.split(":")[0] == name or c == name), None)
        if key is None:
            continue
        r = conditions[key]
        thesis = THESIS_TRIALS[name][0]
        lo, hi = r["trials"]["ci_low"], r["trials"]["ci_high"]
        if lo is None:
            continue
        where = "matches" if lo <= thesis <= hi else ("needs fewer trials than" if hi < thesis else
                                                      "needs more trials than")
        out.append(f"{key}: IT&E {where} the thesis' physical robot: median {_count(r['trials']['median'], 'trial')} "
                   f"(95% CI {lo:g}-{hi:g}) against {thesis:g}.")
    if DAMAGED in conditions:
        r = conditions[DAMAGED]["ite"]
        parts = []
        if r["vs_oracle"]["median"] is not None:
            parts.append(f"{100 * r['vs_oracle']['median']:.0f}% of the estimated oracle (95% CI "
                         f"{_ci(r['vs_oracle'], 0, 100)}%)")
        if r["vs_intact"]["median"] is not None:
            parts.append(f"{100 * r['vs_intact']['median']:.0f}% of what it walked on the intact robot")
        if parts:
            out.append(f"{DAMAGED}: IT&E recovers {' and '.join(parts)}.")
    for name in doc["adaptation"]["order"]:
        worse = [f"{METHOD_NAMES[m]} (p = {t['less']['p']:.2g})" for m, t in conditions[name]["tests"].items()
                 if t["less"]["significant"]]
        if worse:
            out.append(f"{name}: IT&E does worse than {', '.join(worse)}.")
    for name in doc["adaptation"]["order"]:
        if name == DAMAGED or len(doc["adaptation"]["order"]) <= 2:
            tests = {m: t["greater"] for m, t in conditions[name]["tests"].items()}
            out.append(_verdict(name, tests, "beats", " significantly", "no significant difference from") + ".")
    return out


def _sources_discussion(doc: dict[str, Any]) -> list[str]:
    """IT&E from each other source against the reference source, where the paired tests say so."""
    out = []
    reaching = doc["protocol"]["reaches"]
    unit, scale = (" cm", -100.0) if reaching else (" m", 1.0)
    reference = doc["sources"]["reference"]
    for name, src in doc["sources"]["sources"].items():
        for condition in src["order"]:
            r = src["conditions"][condition]
            t = r["tests"]
            if r["ite"]["median"] is None or r["reference_ite"]["median"] is None:
                continue
            better, worse = ("ends nearer the target than", "ends farther from the target than") if reaching else (
                "walks further than", "walks less far than")
            further = (better if t["performance"]["greater"]["significant"] else
                       worse if t["performance"]["less"]["significant"] else
                       "shows no significant difference from IT&E")
            trials = ("; it needs fewer trials" if t["trials"]["less"]["significant"] else
                      "; it needs more trials" if t["trials"]["greater"]["significant"] else "")
            if further == "shows no significant difference from IT&E" and not trials and condition != DAMAGED \
                    and len(src["order"]) > 2:
                continue  # a condition without a difference: the table has it, the pooled line sums it up
            p = _smaller_p(t["performance"])
            out.append(f"{condition}: IT&E from `{name}` maps {further} from `{reference}` (median "
                       f"{scale * r['ite']['median']:.2f}{unit} against {scale * r['reference_ite']['median']:.2f}{unit} over "
                       f"{_count(r['paired'], 'paired run')}, p = {p:.2g}){trials}.")
    return out


def _base_discussion(doc: dict[str, Any]) -> list[str]:
    """What the variant's setting changes: its own maps against the base's, then IT&E from the
    pooled conditions' paired tests."""
    base = doc.get("base")
    if not base:
        return []
    out = []
    for variation, d in base.get("maps", {}).items():
        verdicts = []
        for key in MEASURES:
            t = d[key]["tests"]
            verdict = _direction(t, "higher", "lower", "n.s.")
            verdicts.append(f"{MEASURES[key]} {verdict} (p = {_smaller_p(t):.2g})")
        out.append(f"Maps `{variation}` with {_settings_text(base['changed'])}, {_count(d['seeds'], 'seed')}: "
                   + ", ".join(verdicts) + " (Wilcoxon over seeds).")
    if doc["protocol"]["reaches"]:
        return out + _base_reach_discussion(base)
    for name, src in base["sources"].items():
        r = src["conditions"].get(DAMAGED)
        if r is None or not r["paired"]:
            continue

        def said(d: dict[str, Any], where: str) -> str:
            t = d["tests"]
            p = _smaller_p(t)
            verdict = _direction(t, "walks further than", "walks less far than", "walks as far as")
            return f"{verdict} {where} ({d['here']['median']:.2f} against {d['base']['median']:.2f} m, p = {p:.2g})"

        ite = said(r["ite"], "on the base's robots")
        best = said(r["best"], "there")
        oracle, t = r["vs_oracle"], r["vs_oracle"]["tests"]
        share = _direction(t, "a larger share", "a smaller share", "no significantly different share")
        out.append(f"{DAMAGED}, `{name}` maps, {_settings_text(base['changed'])}: IT&E {ite}, over "
                   f"{_count(r['paired'], 'paired run')} ({r['same_trials']} with the same trials), "
                   f"and reaches {share} of its oracle "
                   f"({100 * oracle['here']['median']:.0f}% against {100 * oracle['base']['median']:.0f}%, p = "
                   f"{_smaller_p(t):.2g}); the best elite without adaptation "
                   f"{best}.")
    return out


def _paired_medians(d: dict[str, Any], unit: str, low: str, high: str, digits: int = 1) -> str:
    """"HERE against BASE UNIT (VERDICT, p = P)": the medians of a paired measure and which way its test
    goes (``low`` where here is significantly lower, ``high`` where higher)."""
    t = d["tests"]
    verdict = _direction(t, high, low, "n.s.")
    return f"{d['here']['median']:.{digits}f} against {d['base']['median']:.{digits}f}{unit} ({verdict}, p = {_smaller_p(t):.2g})"


def _base_reach_discussion(base: dict[str, Any]) -> list[str]:
    """A reaching robot's variant: how often IT&E succeeds here and in the base, how close and in how many
    trials, from the paired tests over all conditions."""
    out = []
    for name, src in base["sources"].items():
        r = src["conditions"].get(ALL)
        if r is None or not r["paired"]:
            continue
        won, t = r["successes"], r["successes"]["tests"]
        often = _direction(t, "more often than", "less often than", "about as often as")
        out.append(f"{ALL}, `{name}` maps, {_settings_text(base['changed'])}: IT&E succeeds {often} on the base's "
                   f"robots ({won['here']} against {won['base']} of {_count(r['paired'], 'paired run')}, exact "
                   f"McNemar p = {min(t['greater']['p'], t['less']['p']):.2g}; {r['same_trials']} with the same "
                   f"trials); it ends {_paired_medians(r['ite'], ' cm', 'closer', 'farther')} from its target after "
                   f"{_paired_medians(r['trials'], ' trials', 'fewer', 'more', 0)}; the nearest elite without adaptation ends "
                   f"{_paired_medians(r['best'], ' cm', 'closer', 'farther')} away.")
    return out


# --- figures --------------------------------------------------------------------------------------


def _figure(ncols: int, width: float = 4.2, height: float = 3.6) -> tuple[Any, Any, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, ncols, figsize=(width * ncols, height), squeeze=False)
    return plt, fig, axes[0]


def _save(plt: Any, fig: Any, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _evaluations_label(x: float, _: Any = None) -> str:
    """An axis tick of evaluations: 0, 500k, 20M."""
    return f"{x / 1e6:g}M" if abs(x) >= 1e6 else f"{x / 1000:g}k" if x else "0"


def plot_curves(doc: dict[str, Any], path: Path) -> None:
    """Coverage, QD-score and best elite against evaluations: the median over seeds and the range."""
    plt, fig, axes = _figure(3)
    for variation, curves in doc["curves"].items():
        if not curves:
            continue
        length = min(len(c["evaluations"]) for c in curves)
        x = np.asarray(curves[0]["evaluations"][:length])
        for ax, key, scale in zip(axes, MEASURES, (100.0, 1.0, 1.0), strict=True):
            y = scale * np.asarray([c[key][:length] for c in curves], dtype=float)
            (line,) = ax.plot(x, np.median(y, axis=0), label=f"{variation} ({len(curves)} seeds)")
            ax.fill_between(x, y.min(axis=0), y.max(axis=0), color=line.get_color(), alpha=0.2)
    reaching = doc["protocol"]["reaches"]
    for ax, title in zip(axes, ("coverage (%)", "QD-score", "best elite" if reaching else "best elite (m in 5 s)"),
                         strict=True):
        ax.set_xlabel("evaluations")
        ax.xaxis.set_major_formatter(plt.FuncFormatter(_evaluations_label))
        ax.set_title(title)
        ax.grid(alpha=0.3)
    if not reaching:
        axes[0].axhline(100 * THESIS_MAPS["coverage"], color="0.5", ls="--", label="thesis (40 M evaluations)")
        axes[2].axhspan(*THESIS_MAPS["best_m"], color="0.8", alpha=0.5, label="thesis (40 M evaluations)")
    axes[0].legend(fontsize=8)
    axes[2].legend(fontsize=8)
    _save(plt, fig, path)


def plot_trials(runs: list[dict[str, Any]], order: Sequence[str], path: Path, thesis_stars: bool = True) -> None:
    """IT&E trials per condition as box plots (the thesis' Fig. 4.9c), the thesis' median as a star."""
    names = [c for c in order if c not in (DAMAGED, ALL)]
    plt, fig, axes = _figure(1, max(6.5, 0.75 * len(names)), 3.8)
    ax = axes[0]
    data = [[r["methods"]["ite"]["trials"] for r in runs if r["condition"] == c] for c in names]
    ax.boxplot(data)
    ax.set_xticks(np.arange(1, len(names) + 1), names, rotation=0 if len(names) <= 8 else 45, ha="center"
                  if len(names) <= 8 else "right")
    highest = max([max(d) for d in data if d], default=1)
    if thesis_stars:
        label = "thesis' median (C2-C5: over the five damage conditions)"
        for i, name in enumerate(names, start=1):
            thesis = THESIS_TRIALS.get(name.split(":")[0], THESIS_TRIALS[DAMAGED])
            ax.plot([i], [thesis[0]], marker="*", color="goldenrod", ms=11, ls="none", label=label)
            label = None
        highest = max(highest, THESIS_TRIALS[DAMAGED][0])
        ax.legend(fontsize=8, loc="upper left")
    ax.set_ylabel("IT&E trials")
    ax.grid(alpha=0.3, axis="y")
    ax.set_ylim(0, highest + 3)  # room for the legend above the boxes
    _save(plt, fig, path)


def plot_successes(doc: dict[str, Any], path: Path) -> None:
    """Each method's success rate per condition, with its exact 95% interval (a reaching robot)."""
    a = doc["adaptation"]
    names = [c for c in a["order"] if c != ALL]
    plt, fig, axes = _figure(1, max(9.0, 0.8 * len(names)), 4.0)
    ax = axes[0]
    width = 0.8 / len(METHODS)
    for k, method in enumerate(METHODS):
        rows = [a["conditions"][c] for c in names]
        rate = np.asarray([100 * r[method]["successes"] / r["runs"] for r in rows])
        low = rate - np.asarray([100 * r[method]["ci"][0] for r in rows])
        high = np.asarray([100 * r[method]["ci"][1] for r in rows]) - rate
        ax.bar(np.arange(len(names)) + (k - (len(METHODS) - 1) / 2) * width, rate, width * 0.9,
               yerr=[low, high], capsize=2, color=f"C{k}", alpha=0.7, label=METHOD_NAMES[method])
    oracle = [100 * a["conditions"][c]["oracle"]["successes"] / a["conditions"][c]["runs"] for c in names]
    ax.hlines(oracle, np.arange(len(names)) - 0.45, np.arange(len(names)) + 0.45, colors="0.25", linestyles="--",
              lw=1, label="estimated oracle")
    ax.set_xticks(np.arange(len(names)), names, rotation=45, ha="right")
    ax.set_ylabel(f"% of runs within {THESIS_ARM['success_cm']:g} cm")
    ax.set_ylim(0, 105)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8, ncol=2)
    _save(plt, fig, path)


def plot_performance(runs: list[dict[str, Any]], order: Sequence[str], path: Path) -> None:
    """Each method's performance as % of the oracle, per condition, as grouped box plots."""
    plt, fig, axes = _figure(1, 9.0, 4.0)
    names = [c for c in order if c != DAMAGED]
    grouped_boxes(axes[0], names, {METHOD_NAMES[m]: [100 * finite([_ratio(_value(r, m), r["oracle"]["best"]) for r
                                                                     in runs if r["condition"] == c]) for c in names]
                                    for m in METHODS})
    axes[0].set_ylabel("% of the oracle")
    _save(plt, fig, path)


def plot_sources(runs: list[dict[str, Any]], path: Path, reaching: bool = False) -> None:
    """IT&E's performance per condition from each source's maps, as grouped box plots."""
    plt, fig, axes = _figure(1, 9.0, 4.0)
    names = list(dict.fromkeys(r["condition"] for r in runs))
    sources = list(dict.fromkeys(r["source"] for r in runs))
    scale = -100.0 if reaching else 1.0
    grouped_boxes(axes[0], names, {source: [scale * finite([_value(r, "ite") for r in runs if r["condition"] == c
                                                             and r["source"] == source]) for c in names]
                                   for source in sources})
    axes[0].set_ylabel("IT&E: distance to the target (cm)" if reaching else "IT&E: forward displacement in 5 s (m)")
    _save(plt, fig, path)


def plot_base(runs: list[dict[str, Any]], base: list[dict[str, Any]], path: Path, names: tuple[str, str],
              reaching: bool = False) -> None:
    """IT&E's performance per condition here and in the base protocol (the reference source's runs), the
    boxes labelled with the two protocols' ``names``."""
    plt, fig, axes = _figure(1, 9.0, 4.0)
    source = runs[0]["source"]
    conditions = list(dict.fromkeys(r["condition"] for r in runs if r["source"] == source))
    scale = -100.0 if reaching else 1.0
    grouped_boxes(axes[0], conditions, {label: [scale * finite([_value(r, "ite") for r in group if
                                                                r["condition"] == c and r["source"] == source])
                                                for c in conditions]
                                        for label, group in zip(names, (runs, base), strict=True)})
    axes[0].set_title(f"IT&E from the {source} maps", fontsize=10)
    axes[0].set_ylabel("distance to the target (cm)" if reaching else "forward displacement in 5 s (m)")
    _save(plt, fig, path)


def write_report(protocol: Protocol) -> dict[str, Any]:
    """``report.json``, ``report.md`` and the figures in the protocol's folder."""
    runs = results(protocol)
    text = json.dumps(to_jsonable(analyse(protocol, runs)), indent=1, allow_nan=False)
    doc = json.loads(text)  # the page is written from the JSON alone
    out = protocol.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(text + "\n")
    (out / "report.md").write_text(render(doc))
    files = [str(out / "report.json"), str(out / "report.md")]
    if doc["curves"]:
        plot_curves(doc, out / CURVES_FIGURE)
        files.append(str(out / CURVES_FIGURE))
    reaching = doc["protocol"]["reaches"]
    if runs:
        reference = [r for r in runs if r["source"] == doc["sources"]["reference"]]
        plot_trials(reference, doc["adaptation"]["order"], out / TRIALS_FIGURE, thesis_stars=not reaching)
        if reaching:
            plot_successes(doc, out / PERFORMANCE_FIGURE)
        else:
            plot_performance(reference, doc["adaptation"]["order"], out / PERFORMANCE_FIGURE)
        files += [str(out / TRIALS_FIGURE), str(out / PERFORMANCE_FIGURE)]
    if doc["sources"]["sources"] and runs:
        plot_sources(runs, out / SOURCES_FIGURE, reaching)
        files.append(str(out / SOURCES_FIGURE))
    if doc["base"] and runs:
        plot_base(runs, base_runs(protocol), out / BASE_FIGURE, (protocol.name, doc["base"]["name"]), reaching)
        files.append(str(out / BASE_FIGURE))
    return {"files": files, "doc": doc}

