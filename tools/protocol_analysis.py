"""The protocol's numbers, computed from its data alone: the document ``report.json`` holds, with the
thesis' numbers it is compared with.

Statistics follow the thesis (median [5th; 95th percentile] over runs and maps) and add, for every comparison
the report makes, a bootstrap 95% interval of the median and a one-sided rank test (``learning.stats``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from learning import mapfile
from learning.metrics import map_summary
from learning.stats import compare, compare_successes, describe, proportion_ci
from tools import scenarios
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
BUDGET_ROWS = 5  # the maps are also compared at the logged budgets nearest each fifth of the reference's largest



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
            doc = map_summary(m)
            finals.setdefault(variation, []).append({"seed": seed, "evaluations": m.evaluations, **doc})
    return finals


def maps_at_common_budget(protocol: Protocol) -> tuple[dict[str, list[dict[str, Any]]], int] | None:
    """While ``[maps]`` is being built: every map as its curve has it at the largest budget all of them have
    logged, and that budget (None when they are all finished, or none has logged anything yet). An operator
    with a map that has logged nothing yet (one added to a long run) is left out rather than holding the
    others at no budget at all."""
    maps = [(v, seed) for v in protocol.maps.variations for seed in protocol.maps.seeds]
    if all(protocol.map_path(v, seed).exists() and mapfile.load(protocol.map_path(v, seed)).evaluations
           >= protocol.maps.evaluations for v, seed in maps):
        return None
    logged = {}
    for variation, seed in maps:
        path = protocol.metrics_path(variation, seed)
        logged[(variation, seed)] = curve_points(path) if path.exists() else {}
    waiting = {v for (v, _), points in logged.items() if not points}
    logged = {key: points for key, points in logged.items() if key[0] not in waiting}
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


def maps_against_budget(curves: dict[str, list[dict[str, Any]]], reference: str, seeds: int,
                        shown: int) -> list[dict[str, Any]]:
    """The maps' comparison at other budgets, from their curves: at the logged budgets nearest each fifth of the
    largest one all the reference operator's maps have logged (``shown``, the maps table's own, left out),
    every operator whose ``seeds`` maps have all logged that budget, tested against the reference as the maps
    table is (a budget no other operator has reached is left out). Whether a lead grows, holds or closes with the
    budget is then a row per budget, each with its test."""
    logged = {variation: set.intersection(*(set(c["evaluations"]) for c in maps)) if len(maps) == seeds else set()
              for variation, maps in curves.items()}
    points = sorted(logged.get(reference, ()))
    if not points:
        return []
    targets = [points[-1] * i / BUDGET_ROWS for i in range(1, BUDGET_ROWS + 1)]
    budgets = sorted({min(points, key=lambda e, t=t: (abs(e - t), e)) for t in targets} - {shown})
    out = []
    for budget in budgets:
        finals = {variation: [{"seed": c["seed"], **{key: c[key][c["evaluations"].index(budget)] for key in MEASURES}}
                              for c in maps]
                  for variation, maps in curves.items() if budget in logged[variation]}
        if len(finals) < 2:
            continue
        out.append({"evaluations": budget,
                    "operators": {variation: {key: describe([m[key] for m in maps]) for key in MEASURES}
                                  for variation, maps in finals.items()},
                    "tests": _operator_tests(finals, reference, ())})
    return out


def analyse(protocol: Protocol, runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Everything the page shows, from the maps and the finished units ``runs`` (``protocol.results``)."""
    building = maps_at_common_budget(protocol)
    finals = map_finals(protocol) if building is None else building[0]
    maps = _maps_section(finals, *protocol.adaptation.variations[:2])
    if building is not None:
        maps["budget"] = building[1]
        maps["waiting"] = [v for v in protocol.maps.variations if v not in finals]
    curves = map_curves(protocol)
    maps["budgets"] = maps_against_budget(curves, protocol.adaptation.variations[0], len(protocol.maps.seeds),
                                          building[1] if building else protocol.maps.evaluations)
    reference = protocol.sources[0].name
    kind = scenarios.task_scenario(protocol.maps.task).kind
    mine = [r for r in runs if r["source"] == reference]
    return {"protocol": {"name": protocol.name, "source": str(protocol.source), "kind": kind,
                         **({"base": str(protocol.base)} if protocol.base else {}),
                         "reaches": scenarios.reaches(kind), "maps": vars(protocol.maps), "adaptation": vars(protocol.adaptation)},
            "maps": maps,
            "curves": curves,
            "adaptation": (_reach_section(mine) if scenarios.reaches(kind) else
                           _adaptation_section(mine, protocol.adaptation.conditions)),
            "sources": _sources_section(protocol, runs),
            **({"sources_against": _sources_section(protocol, runs, second=True)}
               if len(protocol.adaptation.variations) > 2 else {}),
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


def method_best(run: dict[str, Any], method: str) -> float | None:
    """A run's performance under one method (None where it has none)."""
    best = run["methods"][method]["best"]
    return None if best is None else float(best)


def ratio(a: float | None, b: float | None) -> float | None:
    """a / b, or None where either is missing or b is not a positive number."""
    return a / b if a is not None and b is not None and b > 0 and math.isfinite(b) else None


def _adaptation_section(runs: list[dict[str, Any]], conditions: Sequence[str]) -> dict[str, Any]:
    """Per condition (and for the damaged ones together): IT&E's trials, robot seconds and performance, each
    method's performance against the oracle and the intact robot, and IT&E against each baseline (paired
    Wilcoxon: the same map, condition and real robot)."""
    intact = {(r["map"], r["run"]): method_best(r, "ite") for r in runs if r["condition"] == "C1"}
    groups = _by_condition(runs)
    rows = {}
    for name, group in groups.items():
        row: dict[str, Any] = {"runs": len(group), "maps": len({r["map"] for r in group})}
        row["trials"] = describe([r["methods"]["ite"]["trials"] for r in group])
        row["robot_seconds"] = describe([r["methods"]["ite"]["robot_seconds"] for r in group])
        row["oracle"] = describe([r["oracle"]["best"] for r in group])
        for method in METHODS:
            values = [method_best(r, method) for r in group]
            row[method] = {"best": describe(values),
                           "vs_oracle": describe([ratio(v, r["oracle"]["best"]) for v, r in zip(values, group,
                                                                                                   strict=True)]),
                           "vs_intact": describe([ratio(v, intact.get((r["map"], r["run"]))) for v, r in
                                                  zip(values, group, strict=True)]),
                           "trials": describe([r["methods"][method]["trials"] for r in group])}
        ite = [method_best(r, "ite") for r in group]
        row["tests"] = {method: _both_ways(ite, [method_best(r, method) for r in group], paired=True)
                        for method in METHODS if method != "ite"}
        rows[name] = row
    righted = {method: _righted_runs(runs, method) for method in METHODS}
    return {"order": list(rows), "conditions": rows, "runs": len(runs), "righted": righted}


def _distance_cm(run: dict[str, Any], method: str) -> float | None:
    """A reaching robot's best trial's distance to its target (its performance is minus the distance in m)."""
    best = method_best(run, method)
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


DAMAGE_CONDITIONS = ("C2", "C3", "C4", "C5", "C6")  # sim.damage.HEXAPOD_CONDITIONS[1:]; importing sim loads MuJoCo


def _damaged(name: str) -> bool:
    return name.split(":")[0] in DAMAGE_CONDITIONS


def _all_five(conditions: list[str]) -> bool:
    """Whether ``conditions`` are the thesis' five damage conditions, each once: only then is their pool the
    ``C2-C6`` that the thesis' figures describe (one damaged condition pooled alone would be read as five)."""
    return sorted(c.split(":")[0] for c in conditions) == list(DAMAGE_CONDITIONS)


def _by_condition(runs: list[dict[str, Any]], pool: str = DAMAGED, member: Callable[[str], bool] = _damaged,
                  complete: Callable[[list[str]], bool] = _all_five) -> dict[str, list[dict[str, Any]]]:
    """The runs per condition in their order, and the ``member`` conditions pooled as ``pool`` when they are
    ``complete``."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in runs:
        groups.setdefault(r["condition"], []).append(r)
    pooled = [c for c in groups if member(c)]
    if complete(pooled):
        groups[pool] = [r for c in pooled for r in groups[c]]
    return groups


def _reach_groups(runs: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """A reaching robot's runs per condition, and all of them together as ``all`` when there are two or more."""
    return _by_condition(runs, ALL, lambda _: True, lambda conditions: len(conditions) >= 2)


def _sources_section(protocol: Protocol, runs: list[dict[str, Any]], second: bool = False) -> dict[str, Any]:
    """IT&E from every other source against IT&E from the reference one, robot by robot (the same real robot,
    condition and trial seed): per condition the trials and the performance, with paired Wilcoxon tests of
    both, and each source's maps. ``second``: the other operators of ``[adaptation]`` against its second
    one instead (the first has them in the reference's section)."""
    reference, *others = protocol.sources[1:len(protocol.adaptation.variations)] if second else protocol.sources
    paired = {(r["robot"], r["condition"]): r for r in runs if r["source"] == reference.name}
    out: dict[str, Any] = {"reference": reference.name, "sources": {}}
    for source in others:
        mine = [r for r in runs if r["source"] == source.name]
        rows = {}
        for name, group in _by_condition(mine).items():
            theirs = [paired.get((r["robot"], r["condition"])) for r in group]
            walked = [method_best(r, "ite") for r in group]
            walked_ref = [None if t is None else method_best(t, "ite") for t in theirs]
            trials = [r["methods"]["ite"]["trials"] for r in group]
            trials_ref = [None if t is None else t["methods"]["ite"]["trials"] for t in theirs]
            rows[name] = {"runs": len(group), "paired": sum(t is not None for t in theirs),
                          "righted": _righted_runs(group), "reference_righted": _righted_runs(t for t in theirs if t),
                          "trials": describe(trials), "reference_trials": describe(trials_ref),
                          "ite": describe(walked), "reference_ite": describe(walked_ref),
                          "vs_oracle": describe([ratio(v, r["oracle"]["best"]) for v, r in
                                                 zip(walked, group, strict=True)]),
                          "tests": {"performance": _both_ways(walked, walked_ref, paired=True),
                                    "trials": _both_ways(trials, trials_ref, paired=True)}}
        maps = map_finals(protocol, source).get(source.variation, [])
        out["sources"][source.name] = {
            "task": source.task, "variation": source.variation, "conditions": rows, "order": list(rows),
            "maps": {key: describe([m[key] for m in maps]) for key in ("coverage", "best", "evaluations")}}
    return out


def _righted_runs(runs: Iterable[dict[str, Any]], method: str = "ite") -> int:
    """How many of ``runs`` set ``method``'s robot back on its feet at least once."""
    return sum(bool(r["methods"][method].get("righted")) for r in runs)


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


RESOLVED_DIGITS = 6  # a run and its rerun on other code or another MuJoCo differ by ~1e-7 m: noise, not an effect


def _resolved(value: float | None) -> float | None:
    """A measure to the digits a paired test may read: below them the same run on other code differs by
    numerical noise alone, which a signed-rank test would otherwise call a consistent difference."""
    return None if value is None else round(value, RESOLVED_DIGITS)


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
        "ite": lambda r: method_best(r, "ite"), "best": lambda r: method_best(r, "best"),
        "trials": lambda r: r["methods"]["ite"]["trials"]}
    if reaching:  # distances in cm: lower is better
        measures.update(ite=lambda r: _distance_cm(r, "ite"), best=lambda r: _distance_cm(r, "best"))
    else:
        measures["vs_oracle"] = lambda r: ratio(method_best(r, "ite"), r["oracle"]["best"])
    theirs = {(r["source"], r["robot"], r["condition"]): r for r in results(base)}
    out: dict[str, Any] = {"base": str(protocol.base), "name": base.name, "changed": changed, "sources": {},
                           "maps": _base_maps(protocol, base) if own_maps else {}}
    for source in protocol.sources:
        rows = {}
        mine = [r for r in runs if r["source"] == source.name]
        groups = _reach_groups(mine) if reaching else _by_condition(mine)
        for name, group in groups.items():
            pairs = [theirs.get((r["source"], r["robot"], r["condition"])) for r in group]
            row: dict[str, Any] = {"runs": len(group), "paired": sum(t is not None for t in pairs),
                                   "same_trials": sum(t is not None and _cells(r) == _cells(t)
                                                      for r, t in zip(group, pairs, strict=True))}
            for key, value in measures.items():
                here = [_resolved(value(r)) for r in group]
                there = [None if t is None else _resolved(value(t)) for t in pairs]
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
