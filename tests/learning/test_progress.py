"""Progress bars show in a terminal or a notebook; a batch job's log gets a plain line now and then."""

from __future__ import annotations

import io
import sys
import time
import types

from learning.evaluation import Evaluator
from learning.progress import ProgressLog, duration_text, interactive, progress_bar
from tests.learning.test_map_elites import _arm_driver


def test_hidden_where_nobody_watches():
    assert not sys.stderr.isatty()  # pytest captures it
    assert not interactive()
    assert progress_bar(10).disable and not progress_bar(10, show=True).disable


def test_shown_in_a_jupyter_kernel(monkeypatch):
    shell = types.SimpleNamespace(config={"IPKernelApp": {}})
    monkeypatch.setitem(sys.modules, "IPython", types.SimpleNamespace(get_ipython=lambda: shell))
    assert interactive()
    shell.config = {}  # a plain IPython console: stderr decides
    assert not interactive()


class _Clock:
    def __init__(self, step: float):
        self.now, self.step = 0.0, step

    def __call__(self) -> float:
        self.now += self.step
        return self.now


def test_a_log_line_at_most_every_interval_with_the_time_left_at_the_speed_so_far():
    out, clock = io.StringIO(), _Clock(100.0)  # 100 s pass between two looks at the clock
    log = ProgressLog(1000, "map", "evaluations", initial=200, every=250.0, stream=out, clock=clock)
    for done in (300, 400, 500, 600, 1000):  # 100, 200, 300, 400, 500 s after the start
        log.update(done, "12 cells filled")
    lines = out.getvalue().splitlines()
    # at 300 s: 300 evaluations done since the start, 500 to go, 500 s (8 min) left; the end always shows
    assert lines == ["map: 500 of 1,000 evaluations (50%), 12 cells filled; about 8 min left",
                     "map: 1,000 of 1,000 evaluations (100%), 12 cells filled"]


def test_a_line_per_update_when_every_is_zero():
    out = io.StringIO()
    log = ProgressLog(3, "sweeps", "done", every=0, stream=out, clock=_Clock(60.0))  # a job a minute
    for done in (1, 2, 3):
        log.update(done)
    assert out.getvalue().splitlines() == ["sweeps: 1 of 3 done (33%); about 2 min left",
                                           "sweeps: 2 of 3 done (67%); about 1 min left", "sweeps: 3 of 3 done (100%)"]
    assert duration_text(7199) == "120 min" and duration_text(7200 * 1.5) == "3.0 h"


def test_a_map_built_where_nobody_watches_logs_its_progress_unless_told_not_to(monkeypatch, capsys):
    clock = _Clock(400.0)  # each batch looks slower than the 5 min between lines
    monkeypatch.setattr(time, "monotonic", clock)
    task, driver = _arm_driver(initial=400, batch_size=300)
    driver.run(1000, Evaluator(task), desc="arm")
    lines = capsys.readouterr().err.splitlines()
    assert [line.split(",")[0] for line in lines] == ["arm: 300 of 1", "arm: 400 of 1", "arm: 700 of 1", "arm: 1"]
    assert lines[0].startswith("arm: 300 of 1,000 evaluations (30%), ") and "cells filled, best " in lines[0]
    assert lines[-1].startswith("arm: 1,000 of 1,000 evaluations (100%)") and "left" not in lines[-1]
    task, driver = _arm_driver(initial=400, batch_size=300)
    driver.run(1000, Evaluator(task), progress=False)
    assert capsys.readouterr().err == ""

