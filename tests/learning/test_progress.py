"""Progress bars show in a terminal or a notebook, and stay hidden in batch jobs."""

from __future__ import annotations

import sys
import types

from learning.progress import interactive, progress_bar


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
