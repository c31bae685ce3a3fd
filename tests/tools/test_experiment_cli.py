"""`adapt experiment`: the protocol file, a small protocol end to end on the simulated hexapod (its maps, its
units on real robots, resuming after a crash, the report), and the report's statistics on made-up runs."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest

from learning import mapfile
from learning.metrics import summary
from tools import cli
from tools import protocol as protocols
from tools.protocol_analysis import (
    DAMAGED,
    _adaptation_section,
    _maps_section,
    _sources_section,
    maps_against_budget,
    maps_at_common_budget,
)
from tools.protocol_report import _adapted_maps, _multiplicity, _righting, discussion, write_report

SMOKE = Path(__file__).resolve().parents[2] / "bench" / "protocol" / "smoke.toml"
SHIPPED = SMOKE.with_name("hexapod.toml")


def _run(capsys, *argv: str) -> tuple[int, dict, str]:
    code = cli.main([*argv, "--json"])
    out, err = capsys.readouterr()
    return code, json.loads(out) if out.strip() else {}, err


def _config(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "p.toml"
    path.write_text(text)
    return path


# --- the file -------------------------------------------------------------------------------------


def test_the_shipped_protocol_is_the_thesis_design():
    p = protocols.load(SHIPPED)
    assert p.out == SHIPPED.parents[2] / "docs" / "protocol"
    assert p.adaptation.conditions == ("C1", "C2", "C3", "C4", "C5", "C6")
    duty = p.sources[0]
    assert (duty.task, duty.variation) == ("hexapod-duty", "thesis") and len(duty.seeds) >= 3  # thesis: 8 maps
    assert p.adaptation.runs == 5  # per map and condition, as the thesis
    orientation = p.sources[-1]  # thesis Fig. 4.9: C1 and C3 also from body-orientation maps
    assert (orientation.task, orientation.conditions) == ("hexapod-orientation", ("C1", "C3"))
    assert set(p.adaptation.seeds) <= set(p.maps.seeds) and len(p.maps.seeds) >= 3
    assert p.adaptation.baseline_trials == 20
    assert [protocols.condition_name("hexapod", c) for c in p.adaptation.conditions] == [
        "C1", "C2:0", "C3:0", "C4:0", "C5:0,3", "C6:0"]


def test_the_gpu_protocol_builds_its_maps_on_the_warp_engine():
    p, base = protocols.load(SHIPPED.with_name("hexapod-gpu.toml")), protocols.load(SHIPPED)
    assert p.maps.engine_options() == {"engine": "warp", "device": None, "worlds": None}
    assert p.maps.evaluations >= 1_000_000 and p.adaptation == base.adaptation
    assert p.base == SHIPPED and p.shared == p.out != base.out  # its own maps, paired with hexapod.toml's robots
    assert (p.maps.task, p.maps.variations, p.maps.seeds) == (base.maps.task, base.maps.variations, base.maps.seeds)


@pytest.mark.parametrize("text, message", [
    ("[maps]\nseed = [1]\n", "maps.seed: expected one of .*did you mean 'seeds'"),
    ("[adaptation]\nruns = 'five'\n", "adaptation.runs: expected a whole number, found 'five'"),
    ("[adaptation]\nruns = 0\n", "adaptation.runs: expected a whole number >= 1"),
    ("[adaptation]\nvariations = ['isoline']\n", "adaptation.variations: expected one of the maps' variations"),
    ("[descriptor]\ntask = 'hexapod-duty'\n", "descriptor.task: expected another map task of the hexapod"),
    ("[descriptor]\ntask = 'arm'\n", "descriptor.task: expected another map task of the hexapod"),
    ("[descriptor]\ntask = 'hexapod-endpoint'\n", "descriptor.task: expected a map task whose performance is forward"),
    ("[descriptor]\ntask = 'hexapod-orientation'\nconditions = ['C8']\n", "descriptor.conditions: expected a damage"),
    ("[maps]\nvariations = ['cma']\n", "expected one of thesis, isoline, random, cmame"),
    ("[adaptation]\nconditions = ['C9']\n", "adaptation.conditions: expected a damage condition"),
    ("[maps]\ntask = 'quadruped'\n", "maps.task: expected one of"),
    ("[adaptation]\nseeds = [7]\n", "adaptation.seeds: expected seeds of the maps"),
    ("[maps]\nengine = 'gpu'\n", "maps.engine: expected cpu or warp"),
    ("[adaptation]\nnoise = -1.0\n", "adaptation.noise: expected a variance >= 0"),
    ("[maps]\nworlds = 64\n", "maps.worlds: expected nothing on the cpu engine"),
    ("colour = 1\n", "colour: expected one of name, seed, out"),
    ("[maps\n", "is not valid TOML"),
    ("[maps]\nvariations = ['x']\n[maps.operators]\nx = { operator = 'cma' }\n",
     "maps.operators.x.operator: expected one of thesis, isoline, random, cmame"),
    ("[maps.operators]\nwide = { operator = 'cmame', sigma0 = 0.2 }\n",
     "maps.operators.wide: expected a label that maps.variations uses"),
    ("[maps]\nvariations = ['cmame']\n[maps.operators]\ncmame = { operator = 'cmame' }\n",
     "maps.operators.cmame: expected a label of letters"),
    ("[maps]\nvariations = ['wide']\n[maps.operators]\nwide = { operator = 'cmame', sigma0 = [0.2] }\n",
     "maps.operators.wide.sigma0: expected a number or a string"),
])
def test_a_wrong_protocol_file_is_one_line_that_names_the_key(tmp_path, capsys, text, message):
    code, _, err = _run(capsys, "experiment", "run", str(_config(tmp_path, text)))
    assert code == 2
    assert len(err.strip().splitlines()) <= 2
    assert re.search(message, err), err


def test_a_missing_protocol_file_says_so(tmp_path, capsys):
    code, _, err = _run(capsys, "experiment", "status", str(tmp_path / "nope.toml"))
    assert code == 2 and "cannot read the protocol" in err


# --- a small protocol end to end ------------------------------------------------------------------


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """The smoke protocol run once (three 60-evaluation maps; 2 conditions x 2 runs from the thesis-operator
    map and 1 x 2 from the body-orientation map; in two processes)."""
    out = tmp_path_factory.mktemp("smoke")
    code = cli.main(["experiment", "run", str(SMOKE), "--out", str(out), "--workers", "2", "--no-progress"])
    assert code == 0
    return out


def _lines(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]


def test_every_unit_runs_each_method_with_its_own_budget(smoke):
    runs = [r for r in _lines(smoke) if "hexapod-duty" in r["map"]]
    assert sorted((r["condition"], r["run"]) for r in runs) == [("C1", 0), ("C1", 1), ("C4:2", 0), ("C4:2", 1)]
    for r in runs:
        m = r["methods"]
        assert m["best"]["trials"] == 1 and m["random"]["trials"] == 2 and m["zero_prior"]["trials"] == 2
        assert 1 <= m["ite"]["trials"] <= 3
        assert m["ite"]["log"][0][0] == m["best"]["log"][0][0]  # IT&E starts from the map's best elite
        assert r["oracle"]["measured"] == 3
        assert r["gap"].endswith(":1")
    # one real robot per map and run, whatever the condition; the conditions differ only in the damage
    robots = {(r["run"], r["condition"]): r["robot"] for r in runs}
    assert robots[(0, "C1")] == robots[(0, "C4:2")] != robots[(1, "C1")]


def _pairs(runs: list[dict]) -> dict:
    return {(r["condition"], r["run"]): (r["robot"], r["seed"]) for r in runs}


def test_every_source_adapts_on_the_same_robots_with_the_same_trial_seeds(smoke):
    runs = protocols.results(protocols.load(SMOKE, smoke))
    duty = [r for r in runs if r["source"] == "hexapod-duty/thesis"]
    orientation = [r for r in runs if r["source"] == "hexapod-orientation/thesis"]
    assert [(r["condition"], r["run"]) for r in orientation] == [("C4:2", 0), ("C4:2", 1)]
    assert all("hexapod-orientation-thesis-seed1" in r["map"] for r in orientation)
    assert _pairs(orientation).items() <= _pairs(duty).items()
    assert orientation[0]["methods"]["ite"]["log"] != duty[-2]["methods"]["ite"]["log"]  # other maps, other gaits
    # a second operator of [adaptation] is one more source, paired the same way, with keys of its own
    both = protocols.load(_config(smoke, SMOKE.read_text().replace('variations = ["thesis"]',
                                                                   'variations = ["thesis", "random"]')), smoke)
    every = protocols.units(both)
    random_units = [u for u in every if u.source == "hexapod-duty/random"]
    assert len(every) == 10 and len({u.key for u in every}) == 10
    assert {(u.condition, u.run): (u.robot, u.seed) for u in random_units} == _pairs(duty)


def test_a_rerun_does_nothing_and_a_crash_loses_only_the_unit_being_written(smoke, tmp_path, capsys):
    out = tmp_path / "copy"
    shutil.copytree(smoke, out)
    code, doc, _ = _run(capsys, "experiment", "run", str(SMOKE), "--out", str(out), "--workers", "1")
    assert code == 0 and doc["ran"] == 0 and doc["already"] == 6
    assert all(not m["ran"] for m in doc["maps"])
    lines = (out / "runs.jsonl").read_text().splitlines()
    lost = json.loads(lines[-1])
    (out / "runs.jsonl").write_text("\n".join(lines[:-1]) + "\n" + lines[-1][: len(lines[-1]) // 2])  # torn line
    code, doc, _ = _run(capsys, "experiment", "run", str(SMOKE), "--out", str(out), "--workers", "1")
    assert code == 0 and doc["ran"] == 1
    again = [r for r in protocols.results(protocols.load(SMOKE, out)) if r["key"] == lost["key"]]
    assert len(again) == 1
    for field in ("methods", "oracle", "robot", "seed"):  # the same seed gives the same unit
        assert again[0][field] == lost[field]


def test_status_times_the_units_left_by_the_latest_finished_ones(smoke, tmp_path, monkeypatch):
    out = tmp_path / "copy"
    shutil.copytree(smoke, out)
    lines = _lines(out)[:4]  # 2 of the 6 units left; the first two ran slowly (beside another job, say)
    for doc, wall in zip(lines, (600.0, 500.0, 12.0, 10.0), strict=True):
        doc["wall_s"] = wall
    (out / "runs.jsonl").write_text("".join(json.dumps(d) + "\n" for d in lines))
    monkeypatch.setattr(protocols, "RECENT_UNITS", 2)
    doc = protocols.status(protocols.load(SMOKE, out))
    assert (doc["done"], doc["units"]) == (4, 6)
    assert doc["unit_wall_s"] == 11.0 and doc["eta_s"] == 22.0
    assert doc["maps_eta_s"] == 0  # every map is built
    # grown to 80 evaluations: the first map's latest step ran 10 evaluations/s, the others are not timed yet
    bigger = protocols.load(_config(tmp_path, SMOKE.read_text().replace("evaluations = 60", "evaluations = 80")),
                            out)
    curves = [bigger.metrics_path(variation, seed, task) for task, variation, seed, _ in bigger.builds]
    steps = [{"evaluations": 20, "seconds": 30.0}, {"evaluations": 40, "seconds": 32.0},
             {"evaluations": 60, "seconds": 9.0}]
    curves[0].write_text("".join(json.dumps(p) + "\n" for p in steps[:2]) + '{"evaluat')  # a torn last line
    for path in curves[1:]:
        path.write_text(json.dumps(steps[2]) + "\n")
    doc = protocols.status(bigger)
    assert [m["target"] - m["evaluations"] for m in doc["maps"]] == [20, 20, 20]
    assert doc["maps"][0]["evaluations_per_s"] == 10.0 and np.isnan(doc["maps"][1]["evaluations_per_s"])
    assert doc["maps_eta_s"] == 6.0


def test_status_counts_the_sweeps_the_units_left_need(smoke, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(smoke, out)
    kept = [d for d in _lines(out) if d["condition"] == "C1"]  # the C4:2 units left, on both maps
    (out / "runs.jsonl").write_text("".join(json.dumps(d) + "\n" for d in kept))
    doc = protocols.status(protocols.load(SMOKE, out))
    assert (doc["sweeps_done"], doc["sweeps"]) == (2, 2)
    sorted((out / "sweeps").iterdir())[0].unlink()
    assert protocols.status(protocols.load(SMOKE, out))["sweeps_done"] == 1
    assert protocols.status(protocols.load(SMOKE, smoke))["sweeps"] == 0  # no unit left: no sweep needed


def test_status_counts_the_units_and_a_changed_setting_makes_them_new(smoke, tmp_path, capsys):
    code, doc, _ = _run(capsys, "experiment", "status", str(SMOKE), "--out", str(smoke))
    assert code == 0 and doc["done"] == doc["units"] == 6 and doc["eta_s"] == 0
    changed = _config(tmp_path, SMOKE.read_text().replace("oracle_top = 3", "oracle_top = 4"))
    plan = protocols.load(changed, smoke)
    assert protocols.results(plan) == [] and len(protocols.units(plan)) == 6
    noisier = _config(tmp_path, SMOKE.read_text().replace("settle = 0.2", "settle = 0.2\nnoise = 0.00025"))
    assert protocols.results(protocols.load(noisier, smoke)) == []
    explicit_default = _config(tmp_path, SMOKE.read_text().replace("settle = 0.2", "settle = 0.2\nnoise = 0.0"))
    assert len(protocols.results(protocols.load(explicit_default, smoke))) == 6
    lying = _config(tmp_path, SMOKE.read_text().replace("settle = 0.2", "settle = 0.2\nright_capsized = false"))
    assert protocols.results(protocols.load(lying, smoke)) == []  # trials that leave a capsized robot lying
    assert "right_capsized" not in protocols.units(protocols.load(lying, smoke))[0].settings  # keys as before


def test_the_report_is_written_from_the_data_and_regenerates_identically(smoke, capsys):
    code, doc, _ = _run(capsys, "experiment", "report", str(SMOKE), "--out", str(smoke))
    assert code == 0
    names = {Path(f).name for f in doc["report"]}
    assert {"report.json", "report.md", "maps-curves.png", "trials.png", "performance.png", "sources.png"} <= names
    first = (smoke / "report.md").read_text()
    report = json.loads((smoke / "report.json").read_text())
    assert report["adaptation"]["runs"] == 4 and report["adaptation"]["order"] == ["C1", "C4:2"]  # one of five: no pool
    orientation = report["sources"]["sources"]["hexapod-orientation/thesis"]
    assert orientation["order"] == ["C4:2"] and orientation["conditions"]["C4:2"]["paired"] == 2
    assert orientation["maps"]["evaluations"]["n"] == 1
    assert "### IT&E from other maps" in first and "`hexapod-orientation/thesis`" in first
    assert report["thesis"]["trials"]["C1"] == [3.0, 2.0, 5.0]
    assert "| C1 |" in first and "3 [2; 5]" in first and "## Discussion" in first
    assert f"MuJoCo {mujoco.__version__}, learning simulator dt 2 ms euler" in first  # what the data ran on
    _run(capsys, "experiment", "report", str(SMOKE), "--out", str(smoke))
    assert (smoke / "report.md").read_text() == first


def test_maps_stage_resumes_a_map_to_a_larger_budget(smoke, tmp_path, capsys):
    out = tmp_path / "grow"
    shutil.copytree(smoke, out)
    bigger = _config(tmp_path, SMOKE.read_text().replace("evaluations = 60", "evaluations = 80"))
    code, doc, err = _run(capsys, "experiment", "run", str(bigger), "--out", str(out), "--workers", "1",
                          "--only", "maps")
    assert code == 0, err
    assert [m["evaluations"] for m in doc["maps"]] == [80, 80, 80]
    assert protocols.results(protocols.load(bigger, out)) == []  # the units of the old maps are stale
    code, doc, _ = _run(capsys, "experiment", "report", str(bigger), "--out", str(out))
    page = (out / "report.md").read_text()
    assert code == 0 and "No adaptation run has finished yet" in page and "| `thesis` | 1 |" in page
    assert "trials.png" not in page and "### Trials" not in page  # no empty tables, no figures never drawn


def test_maps_stage_checks_every_map_can_continue_before_it_builds_any(smoke, tmp_path, capsys):
    out = tmp_path / "upgraded"
    shutil.copytree(smoke, out)
    bigger = _config(tmp_path, SMOKE.read_text().replace("evaluations = 60", "evaluations = 80"))
    plan = protocols.load(bigger, out)
    last = plan.map_path(*[(v, s, t) for t, v, s, _ in plan.builds][-1])
    with np.load(last) as saved:
        arrays = dict(saved)
    header = json.loads(str(arrays["header"]))
    header["metadata"]["engine"]["mujoco"] = "0.0.1"  # as if made before an upgrade
    arrays["header"] = np.array(json.dumps(header))
    with open(last, "wb") as f:
        np.savez(f, **arrays)
    code, _, err = _run(capsys, "experiment", "run", str(bigger), "--out", str(out), "--workers", "1",
                        "--only", "maps")
    assert code == 2 and last.name in err and "pip install mujoco==0.0.1" in err and err.count("\n") == 1
    assert [mapfile.load(plan.map_path(v, s, t)).evaluations for t, v, s, _ in plan.builds] == [60, 60, 60]


def test_an_operator_label_builds_its_maps_with_its_settings_and_keeps_them(tmp_path, capsys):
    text = SMOKE.read_text().split("[descriptor]")[0]  # the duty maps alone
    text = text.replace('variations = ["thesis", "random"]', 'variations = ["thesis", "wide"]')
    text = text.replace("evaluations = 60", "evaluations = 40") + '[maps.operators]\nwide = { operator = "cmame", sigma0 = 0.3 }\n'
    config, out = _config(tmp_path, text), tmp_path / "out"
    code, doc, err = _run(capsys, "experiment", "run", str(config), "--out", str(out), "--workers", "1", "--only", "maps")
    assert code == 0, err
    wide = mapfile.load(out / "maps" / "hexapod-duty-wide-seed1.npz")
    assert (wide.state["variation"]["operator"], wide.state["variation"]["sigma0"]) == ("CMAImprovement", 0.3)
    code, _, err = _run(capsys, "experiment", "report", str(config), "--out", str(out))
    assert code == 0 and "`wide` is `cmame` with sigma0 0.3" in (out / "report.md").read_text()
    changed = text.replace("sigma0 = 0.3", "sigma0 = 0.2").replace("evaluations = 40", "evaluations = 60")
    code, _, err = _run(capsys, "experiment", "run", str(_config(tmp_path, changed)), "--out", str(out), "--workers",
                        "1", "--only", "maps")
    assert code == 2 and "state.variation.sigma0: expected sigma0 0.2, as asked, found 0.3" in err
    assert mapfile.load(out / "maps" / "hexapod-duty-thesis-seed1.npz").evaluations == 40  # none built further
    wrong = text.replace("sigma0 = 0.3", "sigma = 0.3")
    code, _, err = _run(capsys, "experiment", "run", str(_config(tmp_path, wrong)), "--out", str(tmp_path / "new"),
                        "--workers", "1", "--only", "maps")
    assert code == 2 and "maps.operators.wide" in err and "CMAImprovement has no setting sigma" in err
    assert not (tmp_path / "new" / "maps").exists() or not any((tmp_path / "new" / "maps").iterdir())


def _variant(smoke: Path, tmp_path: Path, text: str) -> Path:
    """A variant of the smoke protocol whose base holds the module's maps."""
    (tmp_path / "base.toml").write_text(f"out = {str(smoke)!r}\n" + SMOKE.read_text())
    return _config(tmp_path, 'base = "base.toml"\n' + text)


def test_a_variant_adapts_from_its_base_maps_on_the_same_robots(smoke, tmp_path, capsys):
    variant = _variant(smoke, tmp_path, '[adaptation]\nseverity = 1.5\n[descriptor]\ntask = ""\n')
    code, doc, err = _run(capsys, "experiment", "run", str(variant), "--only", "adaptation", "--no-progress")
    assert code == 0, err
    assert doc["ran"] == 4 and not (tmp_path / "p" / "maps").exists()  # the base's maps, not a copy
    runs = protocols.results(protocols.load(variant))
    assert {r["gap"].split(":")[1] for r in runs} == {"1.5"}
    base = [r for r in _lines(smoke) if "hexapod-duty" in r["map"]]
    assert _pairs(runs) == _pairs(base)  # the same robots and trial seeds, a larger reality gap
    assert [r["map"] for r in runs] == [r["map"] for r in base]
    code, _, err = _run(capsys, "experiment", "report", str(variant))
    assert code == 0, err
    page = (tmp_path / "p" / "report.md").read_text()
    assert "A variant of" in page and "reality gap severity 1.5" in page
    assert "## Against the base protocol" in page and "severity 1.5 (base: 1)" in page
    assert (tmp_path / "p" / "base.png").exists()
    rows = json.loads((tmp_path / "p" / "report.json").read_text())["base"]["sources"]["hexapod-duty/thesis"]
    here = {(r["condition"], r["run"]): r["methods"]["ite"]["trials"] for r in runs}
    there = {(r["condition"], r["run"]): r["methods"]["ite"]["trials"] for r in base}
    for condition in ("C1", "C4:2"):
        row = rows["conditions"][condition]
        assert row["runs"] == row["paired"] == 2
        assert row["trials"]["here"]["median"] == np.median([here[(condition, k)] for k in (0, 1)])
        assert row["trials"]["base"]["median"] == np.median([there[(condition, k)] for k in (0, 1)])


@pytest.mark.parametrize("text, message", [
    ("[maps]\nseeds = [4]\n", r"maps.seeds: expected only how the maps are built \(evaluations, batch, engine"),
    ("[maps]\nevaluations = 60\nstep = 20\n", "maps: expected evaluations, a batch or an engine other than the base's"),
    ("[descriptor]\nseeds = [4]\n", "descriptor: expected maps that base.toml builds"),
    ('out = "."\n', "out: expected a folder other than its base's"),
])
def test_a_variant_cannot_change_its_maps(smoke, tmp_path, capsys, text, message):
    text = text.replace('"."', repr(str(smoke)))
    code, _, err = _run(capsys, "experiment", "status", str(_variant(smoke, tmp_path, text)))
    assert code == 2 and re.search(message, err), err


def test_maps_built_in_steps_grow_together_into_the_maps_built_at_once(tmp_path, capsys):
    arm = ARM.replace("seeds = [1]", "seeds = [1, 2]")
    code, once, err = _run(capsys, "experiment", "run", str(_config(tmp_path, arm)), "--out", str(tmp_path / "once"),
                           "--only", "maps")
    assert code == 0, err
    stepped = _config(tmp_path, arm.replace("checkpoint_every = 500", "checkpoint_every = 500\nstep = 500"))
    code, doc, err = _run(capsys, "experiment", "run", str(stepped), "--out", str(tmp_path / "steps"), "--only", "maps")
    assert code == 0, err
    # 400 random evaluations, then batches of 400: the steps end where batches end (800, 1200), then 1500
    assert re.findall(r"(seed\d)\.npz: building to ([\d,]+)", err) == [
        ("seed1", "800"), ("seed2", "800"), ("seed1", "1,200"), ("seed2", "1,200"), ("seed1", "1,500"),
        ("seed2", "1,500")]
    for a, b in zip(once["maps"], doc["maps"], strict=True):
        whole, grown = (mapfile.load(m["map"]) for m in (a, b))
        assert grown.evaluations == whole.evaluations == 1500
        assert np.array_equal(grown.params, whole.params) and np.array_equal(grown.performance, whole.performance)
    # stopped before a larger budget, the maps are compared where they all are, as their files have them
    larger = protocols.load(_config(tmp_path, arm.replace("evaluations = 1500", "evaluations = 3000")), tmp_path / "steps")
    finals, budget = maps_at_common_budget(larger)
    assert budget == 1500
    for m, final in zip(doc["maps"], finals["thesis"], strict=True):
        saved = mapfile.load(m["map"])
        assert final == {"seed": final["seed"], "evaluations": 1500, **summary(saved.performance, saved.cell_count,
                                                                                saved.metadata["qd_offset"])}
    assert maps_at_common_budget(protocols.load(_config(tmp_path, arm), tmp_path / "steps")) is None  # all done
    lagging = larger.metrics_path("thesis", 2)
    lagging.write_text("".join(lagging.read_text().splitlines(keepends=True)[:-1]))
    assert maps_at_common_budget(larger)[1] == 1200
    write_report(larger)
    assert "compares them at 1,200 evaluations" in (tmp_path / "steps" / "report.md").read_text()
    # an operator added to the run, its maps not started: the others are still compared, and the page says so
    joined = protocols.load(_config(tmp_path, arm.replace("evaluations = 1500", 'evaluations = 3000\n'
                                                           'variations = ["thesis", "random"]')), tmp_path / "steps")
    finals, budget = maps_at_common_budget(joined)
    assert budget == 1200 and list(finals) == ["thesis"]
    write_report(joined)
    assert "Not in the table yet: `random`" in (tmp_path / "steps" / "report.md").read_text()


def test_steps_go_up_to_the_budget():
    assert protocols.build_goals(0, 1000) == [1000]
    assert protocols.build_goals(300, 1000) == [300, 600, 900, 1000]


ARM = """
name = "arm-smoke"
seed = 2
[maps]
task = "arm"
seeds = [1]
evaluations = 1500
checkpoint_every = 500
[adaptation]
conditions = ["stuck2", "offset2+stuck5"]
runs = 2
baseline_trials = 3
oracle_top = 3
max_trials = 4
settle = 0.2
"""


def test_a_budget_variant_builds_its_base_maps_further_and_adapts_on_the_same_robots(tmp_path, capsys):
    (tmp_path / "base.toml").write_text(ARM)
    code, _, err = _run(capsys, "experiment", "run", str(tmp_path / "base.toml"), "--no-progress")
    assert code == 0, err
    variant = _config(tmp_path, 'base = "base.toml"\n[maps]\nevaluations = 3000\n[adaptation]\nruns = 1\n')
    code, doc, err = _run(capsys, "experiment", "run", str(variant), "--no-progress")
    assert code == 0, err
    assert [m["evaluations"] for m in doc["maps"]] == [3000] and doc["ran"] == 2
    assert doc["maps"][0]["map"] == str(tmp_path / "p" / "maps" / "arm-thesis-seed1.npz")  # its own folder
    assert mapfile.load(tmp_path / "base" / "maps" / "arm-thesis-seed1.npz").evaluations == 1500  # untouched
    base, runs = (protocols.results(protocols.load(tmp_path / f)) for f in ("base.toml", "p.toml"))
    assert {(r["condition"], r["robot"], tuple(r["target"])) for r in runs} == {
        (r["condition"], r["robot"], tuple(r["target"])) for r in base if r["run"] == 0}
    code, _, err = _run(capsys, "experiment", "report", str(variant))
    assert code == 0, err
    page = (tmp_path / "p" / "report.md").read_text()
    assert "maps of the same seeds built with evaluations 3,000 (base: 1,500); the maps below are its own" in page and "evaluations 3,000 (base: 1,500)" in page
    row = json.loads((tmp_path / "p" / "report.json").read_text())["base"]["sources"]["arm/thesis"]["conditions"]["all"]
    theirs = {(r["condition"], r["robot"]): r for r in base}
    assert row["paired"] == 2 and row["successes"] == {
        "here": sum(r["methods"]["ite"]["best"] >= -0.05 for r in runs),
        "base": sum(theirs[(r["condition"], r["robot"])]["methods"]["ite"]["best"] >= -0.05 for r in runs),
        "tests": row["successes"]["tests"]}
    assert row["ite"]["here"]["median"] == pytest.approx(np.median([-100 * r["methods"]["ite"]["best"] for r in runs]))
    maps = json.loads((tmp_path / "p" / "report.json").read_text())["base"]["maps"]["thesis"]
    grown, first = (mapfile.load(tmp_path / f / "maps" / "arm-thesis-seed1.npz") for f in ("p", "base"))
    assert maps["seeds"] == 1 and maps["coverage"]["here"]["median"] == len(grown.performance) / grown.cell_count
    assert maps["coverage"]["base"]["median"] == len(first.performance) / first.cell_count < len(grown.performance) / grown.cell_count
    assert any(line.startswith("- all, `arm/thesis` maps, evaluations 3,000 (base: 1,500): IT&E succeeds")
               for line in page.splitlines())


def test_the_arm_reaches_for_the_same_target_in_every_condition_and_succeeds_within_5_cm(tmp_path, capsys):
    shipped = protocols.load(SHIPPED.with_name("arm.toml"))
    assert len(shipped.adaptation.conditions) == 14  # the thesis' 14 arm conditions
    assert shipped.out == SHIPPED.parents[2] / "docs" / "protocol-arm"
    config = _config(tmp_path, ARM)
    code, doc, err = _run(capsys, "experiment", "run", str(config), "--out", str(tmp_path / "out"), "--workers", "1",
                          "--no-progress")
    assert code == 0, err
    runs = protocols.results(protocols.load(config, tmp_path / "out"))
    assert len(runs) == 4 and all(r["threshold"] == -0.05 for r in runs)
    targets = {(r["condition"], r["run"]): tuple(r["target"]) for r in runs}
    assert targets[("stuck2", 0)] == targets[("offset2+stuck5", 0)]  # the same target on the same robot
    assert targets[("stuck2", 0)] != targets[("stuck2", 1)]
    for r in runs:
        assert 0.2 <= np.hypot(*r["target"]) <= 0.55
        assert r["methods"]["best"]["trials"] == 1 and r["methods"]["random"]["trials"] == 3
        assert r["oracle"]["measured"] == 3 and r["oracle"]["best"] <= 0  # minus a distance
    code, _, err = _run(capsys, "experiment", "report", str(config), "--out", str(tmp_path / "out"))
    assert code == 0, err
    page = (tmp_path / "out" / "report.md").read_text()
    assert "damage recovery on the arm" in page and "within 5 cm of the target" in page
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    row = report["adaptation"]["conditions"]["all"]
    assert row["runs"] == 4 and row["ite"]["successes"] == sum(r["methods"]["ite"]["best"] >= -0.05 for r in runs)
    assert row["tests"]["random"]["test"] == "mcnemar"


# --- the report's statistics on made-up runs ------------------------------------------------------


def test_provenance_names_each_configuration_once_with_the_commits_that_ran_it():
    from tools.common import run_provenance
    from tools.protocol_report import _provenance_lines

    here = {**run_provenance(), "changes": False}
    older = {**here, "mujoco": "3.3.0"}
    entries = [{"stage": "maps", **here, "commit": c} for c in ("aaa", "bbb", "aaa")] + [{"stage": "maps", **older}]
    lines = _provenance_lines(entries)
    assert len(lines) == 2
    assert lines[0].startswith("- maps (3 invocations, commits aaa, bbb): MuJoCo ")
    assert "MuJoCo 3.3.0" in lines[1] and "1 invocation, commit" in lines[1]
    dirty = _provenance_lines([{"stage": "maps", **here, "changes": True}])
    assert "(with uncommitted code)" in dirty[0]
    assert _provenance_lines([]) == ["- no provenance recorded"]


def _unit(condition: str, run: int, ite: float, others: float, oracle: float = 1.0) -> dict:
    method = {"trials": 2, "robot_seconds": 12.0, "best": others, "log": []}
    return {"map": "m.npz", "run": run, "condition": condition, "oracle": {"best": oracle},
            "methods": {"ite": {**method, "best": ite, "trials": 4}, "best": method, "random": method,
                        "zero_prior": method}}


FIVE = ("C2:0", "C3:0", "C4:0", "C5:0,3", "C6:0")  # the thesis' five damage conditions


def test_damaged_conditions_are_pooled_as_the_thesis_five_only_when_all_five_ran():
    def order(conditions: tuple[str, ...]) -> list[str]:
        return _adaptation_section([_unit(c, r, 0.5, 0.3) for c in conditions for r in range(3)], conditions)["order"]

    assert order(("C1", *FIVE)) == ["C1", *FIVE, DAMAGED]
    assert order(("C1", "C3:0")) == ["C1", "C3:0"]  # C3 alone is not the thesis' C2-C6 (8 trials)
    assert order(FIVE[:4]) == list(FIVE[:4])
    assert order(("C2:0", "C3:0", "C4:0", "C4:2", "C5:0,3", "C6:0"))[-1] != DAMAGED  # C4 twice: not the five


def test_a_baseline_is_beaten_only_with_a_significant_test():
    clear = [_unit("C1", r, 1.0, 0.5) for r in range(8)] + [_unit(c, r, 0.8 + 0.01 * r, 0.3) for c in FIVE for r in range(8)]
    section = _adaptation_section(clear, ["C1", *FIVE])
    damaged = section["conditions"][DAMAGED]
    assert all(t["greater"]["significant"] and not t["less"]["significant"] for t in damaged["tests"].values())
    assert damaged["ite"]["vs_intact"]["median"] == pytest.approx(0.835)
    doc = {"maps": {"operators": {}, "tests": {}, "budgets": []}, "protocol": {"reaches": False, "adaptation": {"variations": ["thesis"]}},
           "adaptation": section, "sources": {"reference": "hexapod-duty/thesis", "sources": {}}}
    assert any(line.startswith(f"{DAMAGED}: IT&E beats best elite") for line in discussion(_json(doc)))

    tied = [_unit("C4:0", r, 0.5 + 0.01 * (-1) ** r, 0.5) for r in range(8)]
    doc["adaptation"] = _adaptation_section(tied, ["C4:0"])
    lines = discussion(_json(doc))
    assert any("beats no baseline" in line for line in lines)
    assert not any("does worse" in line for line in lines)

    beaten = [_unit("C4:0", r, 0.3 + 0.01 * r, 0.6) for r in range(8)]
    doc["adaptation"] = _adaptation_section(beaten, ["C4:0"])
    assert any(line.startswith("C4:0: IT&E does worse than best elite") for line in discussion(_json(doc)))


def test_the_report_says_how_often_a_robot_that_turned_over_was_set_back_on_its_feet():
    runs = [_unit("C1", r, 1.0, 0.5) for r in range(4)]
    runs[1]["methods"]["random"] = {**runs[1]["methods"]["random"], "righted": 2}
    section = _adaptation_section(runs, ["C1"])
    assert section["righted"] == {"ite": 0, "best": 0, "random": 1, "zero_prior": 0}  # runs, not trials
    assert _righting({"right_capsized": True}, section).endswith("(runs that needed it, of 4 per method: random search 1).")
    assert "stays on its back" in _righting({"right_capsized": False}, section)


def test_every_operator_is_tested_against_the_thesis_and_against_the_one_compared_in_adaptation():
    def maps(coverage, best=0.5):
        return [{"seed": s, "coverage": coverage + 0.001 * s, "qd_score": 100 * coverage + s, "best": best,
                 "mean": 0.2, "filled": 10, "evaluations": 1000} for s in range(8)]
    finals = {"thesis": maps(0.2), "isoline": maps(0.5), "cmame": maps(0.4, best=0.6)}
    section = _maps_section(finals, "thesis", "isoline")
    assert set(section["tests"]) == {"isoline", "cmame"}
    assert section["against"]["operator"] == "isoline" and set(section["against"]["tests"]) == {"cmame"}
    doc = {"maps": {**section, "budgets": []}, "protocol": {"reaches": True, "adaptation": {"variations": ["thesis", "isoline"]}},
           "adaptation": {"conditions": {}, "order": []}, "sources": {"reference": "x", "sources": {}}}
    lines = discussion(_json(doc))
    assert "Operator `isoline` beats `thesis` on coverage, QD-score (Mann-Whitney over seeds)." in lines
    assert "Operator `cmame` beats `thesis` on coverage, QD-score, best elite (Mann-Whitney over seeds)." in lines
    assert ("Operator `cmame` beats `isoline` on best elite and is worse on coverage, QD-score "
            "(Mann-Whitney over seeds).") in lines
    assert "against" not in _maps_section(finals, "thesis")


def test_maps_are_also_compared_at_the_budgets_nearest_each_fifth_from_their_curves():
    from scipy.stats import mannwhitneyu

    logged = [1000, 2200, 3000, 4200, 5000, 6200, 7000, 8200, 9000, 10200, 11000, 12200, 13000, 14200, 15000]

    def curves(scale, seeds=(1, 2, 3, 4), until=15000):
        points = [e for e in logged if e <= until]
        return [{"seed": s, "evaluations": points, "coverage": [scale * (e / 15000) * (1 + 0.01 * s) for e in points],
                 "qd_score": [scale * e * (1 + 0.01 * s) for e in points], "best": [0.5 + 0.01 * s] * len(points)}
                for s in seeds]

    data = {"isoline": curves(0.3), "random": curves(0.15), "late": curves(0.5, until=5000),
            "partial": curves(0.9, seeds=(1, 2, 3))}
    budgets = maps_against_budget(data, "isoline", 4, shown=15000)
    # fifths of 15,000 are 3,000, 6,000, 9,000, 12,000 and 15,000, the maps table's own budget
    assert [b["evaluations"] for b in budgets] == [3000, 6200, 9000, 12200]
    assert [list(b["operators"]) for b in budgets] == [["isoline", "random", "late"]] + [["isoline", "random"]] * 3
    at = budgets[1]
    i = logged.index(6200)
    lower = mannwhitneyu([c["coverage"][i] for c in data["random"]], [c["coverage"][i] for c in data["isoline"]],
                         alternative="less").pvalue
    assert at["tests"]["random"]["coverage"]["less"]["p"] == pytest.approx(lower)
    assert at["tests"]["random"]["coverage"]["less"]["significant"] and "isoline" not in at["tests"]
    assert at["operators"]["random"]["coverage"]["median"] == pytest.approx(0.15 * 6200 / 15000 * 1.025)
    doc = _json({"maps": {"operators": {}, "tests": {}, "budgets": budgets}, "adaptation": _adaptation_section([], []),
                 "protocol": {"reaches": False, "adaptation": {"variations": ["isoline"]}},
                 "sources": {"reference": "x", "sources": {}}})
    lines = discussion(doc)
    assert ("From 3,000 to 12,200 evaluations, `random` against `isoline` (ratio of medians): coverage 0.50x to "
            "0.50x, QD-score 0.50x to 0.50x, best elite 1.00x to 1.00x.") in lines
    assert not any("`late` against" in line for line in lines)  # met at one budget only: no trend to tell
    assert maps_against_budget(data, "partial", 4, shown=15000) == []  # the reference's maps have not all logged
    assert maps_against_budget({"isoline": data["isoline"]}, "isoline", 4, shown=15000) == []  # nothing to compare


def test_the_report_counts_its_tests_for_a_bonferroni_bound():
    test = {"p": 0.01, "significant": True}
    doc = {"maps": {"tests": {"a": [test, test]}}, "sources": {"x": {"greater": test, "less": {**test, "p": None}}},
           "other": {"p": 0.2}}  # a p without a test's verdict, and a test without data, are not counted
    assert _multiplicity(doc).startswith("The report makes 3 tests")
    assert _multiplicity(doc).endswith("p < 0.02.")
    assert _multiplicity({"one": test}) == ""


def test_the_adaptation_says_which_maps_it_adapts_from():
    def doc(adapted):
        return {"protocol": {"maps": {"seeds": [1, 2, 3, 4, 5]},
                             "adaptation": {"seeds": adapted, "variations": ["thesis", "isoline"]}}}
    assert _adapted_maps(doc([])) == "every map of the `thesis` operator"
    assert _adapted_maps(doc([5, 4, 3, 2, 1])) == "every map of the `thesis` operator"
    assert _adapted_maps(doc([1, 2, 3])) == "the `thesis` operator's maps of 3 seeds (1, 2, 3)"


def test_another_source_walks_further_only_with_a_significant_paired_test(tmp_path):
    config = _config(tmp_path, SMOKE.read_text().replace('conditions = ["C4:2"]', 'conditions = ["C1", "C4:2"]'))
    plan = protocols.load(config, tmp_path)

    def runs(gain: float) -> list[dict]:
        out = []
        for source in ("hexapod-duty/thesis", "hexapod-orientation/thesis"):
            for r in range(8):
                for condition in ("C1", "C4:2"):
                    unit = _unit(condition, r, 0.5 + 0.01 * r + (gain if "orientation" in source else 0), 0.2)
                    out.append({**unit, "source": source, "robot": r})
        return out

    def lines(gain: float) -> list[str]:
        return discussion(_json({"maps": {"operators": {}, "tests": {}, "budgets": []}, "adaptation": _adaptation_section([], []),
                                 "protocol": {"reaches": False, "adaptation": {"variations": ["thesis"]}},
                                 "sources": _sources_section(plan, runs(gain))}))

    section = _sources_section(plan, runs(0.1))["sources"]["hexapod-orientation/thesis"]
    assert section["order"] == ["C1", "C4:2"]  # one damaged condition: nothing pooled
    assert section["conditions"]["C4:2"]["paired"] == 8
    assert any(line.startswith("C4:2: IT&E from `hexapod-orientation/thesis` maps walks further") for line in lines(0.1))
    assert any("walks less far" in line for line in lines(-0.1))
    tied = [line for line in lines(0.0) if "hexapod-orientation" in line]
    assert len(tied) == 2 and all("no significant difference" in line for line in tied)


def test_the_sources_table_says_where_the_robot_was_set_back_on_its_feet(tmp_path):
    from tools.protocol_report import _righted_sources

    config = _config(tmp_path, SMOKE.read_text().replace('conditions = ["C4:2"]', 'conditions = ["C1", "C4:2"]'))
    plan = protocols.load(config, tmp_path)
    runs = [{**_unit(condition, r, 0.5, 0.2), "source": source, "robot": r}
            for source in ("hexapod-duty/thesis", "hexapod-orientation/thesis") for r in range(4)
            for condition in ("C1", "C4:2")]
    assert _righted_sources(_sources_section(plan, runs)) == []  # nobody turned over: nothing to say
    for r in runs:
        if r["condition"] == "C4:2" and r["robot"] < (3 if "orientation" in r["source"] else 1):
            r["methods"]["ite"] = {**r["methods"]["ite"], "righted": 2}  # twice in one run: one run
    runs[0]["methods"]["random"] = {**runs[0]["methods"]["random"], "righted": 1}  # not IT&E's: not counted
    section = _sources_section(plan, runs)
    assert section["sources"]["hexapod-orientation/thesis"]["conditions"]["C4:2"]["righted"] == 3
    assert _righted_sources(section) == [
        "Runs in which IT&E's robot turned over and was set back on its feet: `hexapod-orientation/thesis` C4:2 "
        "3 of 4 (from `hexapod-duty/thesis`: 1).", ""]


def test_with_three_operators_the_others_are_also_compared_with_the_second(tmp_path):
    text = SMOKE.read_text().replace('variations = ["thesis", "random"]', 'variations = ["thesis", "random", "isoline"]')
    plan = protocols.load(_config(tmp_path, text.replace('variations = ["thesis"]',
                                                         'variations = ["thesis", "random", "isoline"]')), tmp_path)
    gain = {"hexapod-duty/thesis": 0.0, "hexapod-duty/random": 0.2, "hexapod-duty/isoline": 0.1,
            "hexapod-orientation/thesis": 0.0}
    runs = [{**_unit(condition, r, 0.5 + 0.01 * r + g, 0.2), "source": source, "robot": r}
            for source, g in gain.items() for r in range(8) for condition in ("C1", "C4:2")]
    against = _sources_section(plan, runs, second=True)
    assert against["reference"] == "hexapod-duty/random"
    assert list(against["sources"]) == ["hexapod-duty/isoline"]  # not the first, not [descriptor]'s maps
    lines = discussion(_json({"maps": {"operators": {}, "tests": {}, "budgets": []}, "adaptation": _adaptation_section([], []),
                              "protocol": {"reaches": False, "adaptation": {"variations": ["thesis"]}},
                              "sources": _sources_section(plan, runs), "sources_against": against}))
    assert any(line.startswith("C4:2: IT&E from `hexapod-duty/isoline` maps walks further than from "
                               "`hexapod-duty/thesis`") for line in lines)
    assert any(line.startswith("C4:2: IT&E from `hexapod-duty/isoline` maps walks less far than from "
                               "`hexapod-duty/random`") for line in lines)


def test_a_rerun_that_differs_from_its_base_by_numerical_noise_alone_is_not_called_different():
    from tools.protocol_analysis import _both_ways, _resolved

    base = [0.3 + 0.01 * r for r in range(20)]
    rerun = [v + 3e-7 for v in base]  # the same runs on other code: the last digits move, all one way
    assert _both_ways(rerun, base, paired=True)["greater"]["significant"]  # what the raw values would say
    resolved = _both_ways([_resolved(v) for v in rerun], [_resolved(v) for v in base], paired=True)
    assert not resolved["greater"]["significant"] and not resolved["less"]["significant"]
    shifted = [_resolved(v + 1e-3) for v in base]  # a millimetre is an effect
    assert _both_ways(shifted, [_resolved(v) for v in base], paired=True)["greater"]["significant"]


def test_a_variant_walks_less_far_than_its_base_only_with_a_significant_paired_test():
    from learning.stats import describe
    from tools.protocol_analysis import _both_ways
    from tools.protocol_report import _base_discussion

    def lines(shift: float, share: float = 0.0) -> list[str]:
        base = [0.5 + 0.01 * k for k in range(10)]
        row = {"runs": 10, "paired": 10, "same_trials": 4}
        for key, here, there in (("ite", [v + shift for v in base], base), ("best", base, base),
                                 ("trials", [3] * 10, [3] * 10), ("vs_oracle", [v + share for v in base], base)):
            row[key] = {"here": describe(here), "base": describe(there), "tests": _both_ways(here, there, paired=True)}
        section = {"changed": {"severity": [1.0, 1.5]}, "sources": {"hexapod-duty/thesis": {"order": [DAMAGED],
                                                                                               "conditions": {DAMAGED: row}}}}
        return _base_discussion(_json({"protocol": {"reaches": False}, "base": section}))

    assert lines(-0.05)[0].startswith(f"{DAMAGED}, `hexapod-duty/thesis` maps, severity 1.5 (base: 1): IT&E walks "
                                      "less far than on the base's robots")
    assert "walks further than on the base's robots" in lines(0.05)[0]
    same = lines(0.0)[0]
    assert "walks as far as on the base's robots" in same and "no significantly different share" in same
    assert "(4 with the same trials)" in same and "the best elite without adaptation walks as far as there" in same
    assert "reaches a smaller share of its oracle" in lines(-0.05, -0.1)[0]


def _json(doc: dict) -> dict:
    from tools.common import to_jsonable

    return json.loads(json.dumps(to_jsonable(doc)))


@pytest.mark.parametrize("config, folder", [("hexapod.toml", "protocol"), ("arm.toml", "protocol-arm"),
                                            ("hexapod-severity.toml", "protocol-severity"), ("hexapod-noise.toml", "protocol-noise"),
                                            ("arm-20m.toml", "protocol-arm-20m"), ("hexapod-tuned.toml", "protocol-tuned"),
                                            ("hexapod-tuned-lying.toml", "protocol-tuned-lying"),
                                            ("hexapod-righted.toml", "protocol-righted"),
                                            ("hexapod-orientation.toml", "protocol-orientation")])
def test_the_shipped_report_is_what_its_data_gives(tmp_path, monkeypatch, config, folder):
    """docs/protocol*/report.md regenerates from its folder's data with today's report code."""
    repo = SHIPPED.parents[2]
    shipped = repo / "docs" / folder
    copy = tmp_path / folder
    shutil.copytree(shipped, copy)
    monkeypatch.chdir(repo)
    write_report(protocols.load(f"bench/protocol/{config}", copy))
    assert (copy / "report.md").read_text() == (shipped / "report.md").read_text()
    assert json.loads((copy / "report.json").read_text()) == json.loads((shipped / "report.json").read_text())


def test_the_protocol_logs_a_line_per_job_where_nobody_watches(capsys):
    results = []
    protocols._run_all(None, [(pow, (2, k)) for k in range(3)], lambda i, r: results.append(r), "sweeps", None)
    lines = capsys.readouterr().err.splitlines()
    assert results == [1, 2, 4]
    assert [line.split(" done")[0] for line in lines] == ["sweeps: 1 of 3", "sweeps: 2 of 3", "sweeps: 3 of 3"]


def test_maps_apart_on_every_seed_are_said_to_be_so_when_too_few_seeds_cannot_be_significant():
    from tools.protocol_analysis import _operator_tests
    from tools.protocol_report import _operator_verdict

    def verdict(a: list[float], b: list[float], best_b: list[float] | None = None) -> str:
        def maps(coverage: list[float], best: list[float]) -> list[dict]:
            return [{"coverage": c, "qd_score": 100 * c, "best": x} for c, x in zip(coverage, best, strict=True)]
        best_a = [1.0 + 0.01 * i for i in range(len(a))]  # no ties: the exact test
        tests = _operator_tests({"a": maps(a, best_a), "b": maps(b, best_b or best_a[:len(b)])}, "a", [])
        return _operator_verdict("b", "a", tests["b"], (len(b), len(a)))

    line = verdict([0.5, 0.52, 0.55], [0.3, 0.32, 0.35], best_b=[1.1, 1.2, 1.3])
    assert line.startswith("Operator `b` shows no significant difference from `a`")  # 3 against 3: p >= 0.05
    assert ("though every map of `b` is above every map of `a` on best elite and below every map of `a` on "
            "coverage, QD-score: with 3 seeds each the smallest p a rank test can give is 0.05") in line
    assert verdict([0.5, 0.52, 0.55, 0.51, 0.53], [0.3, 0.32, 0.35, 0.31, 0.33]) == (
        "Operator `b` is worse than `a` on coverage, QD-score (Mann-Whitney over seeds).")  # 5 against 5 can be
    assert "though" not in verdict([0.5, 0.52, 0.55], [0.3, 0.6, 0.35])  # overlapping seeds: nothing to add
    assert "though" not in verdict([0.5, 0.52, 0.55, 0.6], [0.3, 0.51])  # 2 against 4, overlapping by one
    assert "with 2 and 4 seeds the smallest p a rank test can give is 0.067" in verdict([0.5, 0.52, 0.55, 0.6],
                                                                                          [0.3, 0.4])
