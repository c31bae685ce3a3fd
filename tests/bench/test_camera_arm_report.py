"""The camera-arm report is computed from its results file: the committed page is what ``--from-json`` writes,
and its sentences follow the numbers."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

from bench import camera_arm_report
from tests.bench.test_reports import _prose, _scrambled

DOCS = Path(__file__).resolve().parents[2] / "docs"
FIXED = ("- M-BOA: the thesis' arm values", "- Statistics:")


def _load() -> dict[str, Any]:
    return json.loads((DOCS / "camera-arm-report.json").read_text())


def test_the_committed_page_is_what_from_json_writes() -> None:
    assert (DOCS / "camera-arm-report.md").read_text() == camera_arm_report.render(_load())


def test_no_sentence_about_the_numbers_survives_new_data() -> None:
    data = _load()
    before, after = _prose(camera_arm_report.render(data)), set(_prose(camera_arm_report.render(_scrambled(data))))
    assert [p for p in before if p in after and not p.startswith(FIXED)] == []


def test_the_verdicts_follow_the_runs() -> None:
    data = copy.deepcopy(_load())
    for run in data["runs"]:
        if run["variant"] == "fresh":  # make the variant without kept data far better than the full method
            count = len(camera_arm_report.targets_of(run))
            run["successes"], run["trials"], run["robot_seconds"] = count, count, 1.0
    text = camera_arm_report.render(data)
    line = next(p for p in text.splitlines() if p.startswith("- **Without keeping data across targets**"))
    assert "cumulative robot time (s): worse" in line and "trials per target (run mean): worse" in line
    assert "better on every measure" not in line


def test_the_claim_follows_the_runs() -> None:
    data = copy.deepcopy(_load())
    for run in data["runs"]:
        if run["variant"] == "full":
            run["thesis_claim"], run["robot_seconds"] = True, 100.0
    text = camera_arm_report.render(data)
    assert "The thesis' claim holds here" in text
    for run in data["runs"]:
        run["thesis_claim"] = False
    assert "The thesis' claim does not hold in most runs" in camera_arm_report.render(data)
