"""`adapt demo --quick`: the whole story (undamaged gait failing, IT&E, oracle, plot) on a small subset."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from learning.archive import Elites
from tools.cli import main
from tools.cmd_demo import SHIPPED_MAP, select

pytestmark = pytest.mark.skipif(not SHIPPED_MAP.exists(), reason="the shipped hexapod map is not built yet")


@pytest.mark.slow
def test_quick_demo_json(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    plot = tmp_path / "demo.png"
    code = main(["demo", "--quick", "--json", "--plot", str(plot), "--settle", "0.2"])
    out, _ = capsys.readouterr()
    assert code == 0
    doc = json.loads(out)
    (run,) = doc["runs"]
    assert 1 <= run["trials"] <= 3 and run["stopped"].startswith(("alpha", "cap"))
    assert doc["oracle"]["evaluated"] == doc["elites"] and doc["oracle"]["best"] >= run["best"] - 0.05
    assert doc["ratio"] == pytest.approx(run["best"] / doc["oracle"]["best"])
    assert run["log"][0]["predicted"] == pytest.approx(doc["undamaged_gait"]["map"])  # first: the map's best
    assert plot.exists() and plot.stat().st_size > 1000
    assert set(doc["undamaged_gait"]) == {"map", "intact", "damaged"}


def test_subset_keeps_the_best_gait() -> None:
    rng = np.random.default_rng(0)
    rep = Elites(rng.uniform(size=(50, 6)), rng.uniform(size=50), rng.uniform(size=(50, 36)))
    sub, rows = select(rep, 10, seed=3)
    assert len(sub) == 10 and int(np.argmax(rep.performance)) in rows
    np.testing.assert_array_equal(sub.params, rep.params[rows])
    assert len(select(rep, 0, seed=3)[0]) == 50
