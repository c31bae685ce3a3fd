"""The report pages are computed from their results files: the committed pages are what ``--from-json`` writes,
they quote the stored numbers, and no sentence about the numbers survives a change of the data."""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bench import ite_report
from tools import transferability_report

DOCS = Path(__file__).resolve().parents[2] / "docs"

# Paragraphs about the method, the thesis or the spec: they name no measured figure, so they may stay put.
FIXED = {
    "ite": ("- M-BOA: the thesis values", "- Robot seconds:", "- Statistics:", "Thesis (physical robot",
            "- **Trial-to-trial noise.**"),
    "tbr": ("- Robot:", "- Measures", "*Distances are forward displacement", "- The two methods search",
            "Rank tests over seeds", "*Left: transferability map"),
}


def _load(name: str) -> dict[str, Any]:
    return json.loads((DOCS / name).read_text())


def _ite(data: dict[str, Any]) -> str:
    return ite_report.render(data)


def _tbr(data: dict[str, Any]) -> str:
    return transferability_report.report(data)


def _scrambled(data: Any) -> Any:
    """Every stored number changed: floats scaled and shifted, integers moved, flags flipped."""
    if isinstance(data, dict):
        return {k: _scrambled(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_scrambled(v) for v in data]
    if isinstance(data, bool):
        return not data
    if isinstance(data, int):
        return data + 3
    if isinstance(data, float):
        return data * 1.37 + 0.011
    return data


def _prose(text: str) -> list[str]:
    """Paragraphs and list items that hold a figure, outside headings, tables, images and commands."""
    parts = (p.strip() for p in re.split(r"\n\s*\n|\n(?=- )", text))
    return [p for p in parts if re.search(r"\d", p) and not p.startswith(("#", "|", "![", ".venv/"))]


@pytest.mark.parametrize(("json_name", "page", "render"), [
    ("ite-report.json", "ite-report.md", _ite),
    ("transferability-results.json", "transferability-report.md", _tbr),
])
def test_the_committed_page_is_what_from_json_writes(json_name: str, page: str, render: Any) -> None:
    assert (DOCS / page).read_text() == render(_load(json_name))


@pytest.mark.parametrize(("json_name", "kind", "render"), [
    ("ite-report.json", "ite", _ite),
    ("transferability-results.json", "tbr", _tbr),
])
def test_no_sentence_about_the_numbers_survives_new_data(json_name: str, kind: str, render: Any) -> None:
    data = _load(json_name)
    changed = _scrambled(data)
    if kind == "ite":
        changed["info"]["bench_line"] = "another measurement"
    before, after = _prose(render(data)), set(_prose(render(changed)))
    survivors = [p for p in before if p in after and not p.startswith(FIXED[kind])]
    assert survivors == []


def test_ite_findings_follow_the_rows() -> None:
    data = _load("ite-report.json")
    arm = data["arm"]
    text = _ite(data)
    trials = float(np.median([r["trials"] for r in data["hexapod"] if r["condition"] in ite_report.DAMAGED]))
    assert trials < 8 and f"Median {ite_report._n(trials)} trials over C2-C5" in text
    assert "fewer than the thesis' 8 [3; 16]" in text
    assert f"{sum(not r['oracle_success'] for r in arm)} of the {len(arm)} targets cannot be reached" in text
    assert f"{data['info']['map_elites']:,} elites" in text and data["info"]["bench_line"] in text

    slow = copy.deepcopy(data)
    for row in slow["hexapod"]:
        if row["condition"] in ite_report.DAMAGED:
            row["trials"] = 12
    text = _ite(slow)
    assert "Median 12 trials over C2-C5" in text and "more than the thesis' 8 [3; 16]" in text
    assert "trips early" not in text  # the explanation of fewer trials goes with them


def test_transferability_findings_follow_the_results() -> None:
    """The findings are computed from the stored numbers: the B claim needs its rank test, the C winners
    are the conditions whose recovered distances say so."""
    data = _load("transferability-results.json")
    runs = data["B"]["runs"]
    assert f"against {runs[0]['without_transferability']['median_error_cm']:.1f} cm" in _tbr(data) or len(runs) > 1

    clear = copy.deepcopy(data)  # on 5 robots every tested controller 10x closer with transferability: significant
    clear["B"]["runs"] = [copy.deepcopy(runs[0]) for _ in range(5)]
    for k, run in enumerate(clear["B"]["runs"]):
        wo = run["without_transferability"]
        wo["median_error_cm"] += k
        run["with_transferability"].update(errors_cm=[e / 10 for e in wo["errors_cm"]],
                                           median_error_cm=wo["median_error_cm"] / 10)
    assert ": closer (paired Wilcoxon over robots, one-sided, p = 0.031" in _tbr(clear)
    few = copy.deepcopy(clear)  # one robot cannot show it, however large the difference
    few["B"]["runs"] = few["B"]["runs"][:1]
    assert "closer in the median, but not significantly (paired Wilcoxon over robots, one-sided, p = 0.5" in _tbr(few)
    same = copy.deepcopy(clear)  # the same errors: no claim
    for run in same["B"]["runs"]:
        wo = run["without_transferability"]
        run["with_transferability"].update(errors_cm=list(wo["errors_cm"]), median_error_cm=wo["median_error_cm"])
    assert ": not closer (paired Wilcoxon" in _tbr(same)

    ref = copy.deepcopy(clear)  # the reference experiment's controllers far off on every robot
    worst = max(e for r in ref["B"]["runs"] for e in r["with_transferability"]["errors_cm"])
    ref["B"]["reference"] = {"transfers": [2], "target": [0.4, -0.3], "max_error": 0.1, "runs": [
        {"run": k, "gap": f"{k + 1}:1", "transfers": 2, "trusted": True, "distance_cm": 5.0, "real_distance_cm": 20.0,
         "error_cm": 10 * worst + k} for k in range(5)]}
    text = _tbr(ref)
    assert "| 2 | 5 |" in text and "23.4 (p = 0.12)" in text
    assert f"with 2 transfers per controller {10 * worst + 2:.1f} cm" in text and "TBR-Evolution's are more accurate" in text
    for run in ref["B"]["reference"]["runs"]:
        run["error_cm"] = worst / 1000
    assert "the reference's are more accurate" in _tbr(ref)

    rows = copy.deepcopy(data)  # IT&E clearly ahead on C3 and C5, behind elsewhere, in every run
    for run in rows["C"]["runs"]:
        run["ite"]["best_5s_m"] = run["t_resilience"]["best_5s_m"] + (0.5 if run["condition"] in ("C3", "C5") else -0.5)
    text = _tbr(rows)
    assert "walks significantly further than IT&E's on C1, C2, C4 and C6 and less far on C3 and C5" in text
    one = copy.deepcopy(rows)  # one run per condition cannot show a difference
    one["C"]["runs"] = [r for r in one["C"]["runs"] if r["run"] == 0]
    assert "further than IT&E's on no condition and less far on no condition" in _tbr(one)


def _part_a(seeds: int, tbr_error: float) -> dict[str, Any]:
    """Part A results with ``seeds`` seeds: TBR-Evolution's orientation error ``tbr_error``, the others' 20
    deg, each seed a little different."""
    runs = {}
    for seed in range(seeds):
        final = {n: {"controllers": 300 + 10 * seed, "sparseness_cm": 3.0 + 0.1 * seed,
                     "orientation_error_deg": 20.0 + seed} for n in transferability_report.A_NAMES}
        final["TBR-Evolution"] = {**final["TBR-Evolution"], "orientation_error_deg": tbr_error + seed}
        curve = {"evaluations": [100, 200], "controllers": [1, 2], "sparseness_cm": [9.0, 8.0],
                 "orientation_error_deg": [30.0, 20.0]}
        runs[str(seed)] = {"final": final, "curves": {n: curve for n in transferability_report.A_NAMES},
                           "populations": {n: {"sparseness_cm": 9.0, "orientation_error_deg": 30.0 + seed}
                                           for n in ("TBR-Evolution", "NS", "NSLC")}}
    return {"evaluations": 1000, "pop_size": 10, "generations": 99, "targets_count": 3, "target_pop": 4, "seed": 0,
            "settings": {"k": 15, "rho": 0.05, "tau": 0.1}, "runs": runs}


def test_part_a_claims_a_direction_only_with_its_rank_test() -> None:
    lower = "\n".join(transferability_report.findings_a(_part_a(5, 5.0)))
    assert "it is lower (p = 0.004) than novelty search's" in lower
    assert "their add-only archives keep the first behaviour" in lower
    few = "\n".join(transferability_report.findings_a(_part_a(2, 5.0)))  # two seeds: no test can be significant
    assert "not significantly higher or lower" in few and "add-only archives" not in few
    same = "\n".join(transferability_report.findings_a(_part_a(5, 20.0)))
    assert "not significantly higher or lower (p = 0.5" in same
    assert transferability_report.table_a(_part_a(5, 5.0))[-2].startswith("| TBR-Evolution vs NSLC | ")
