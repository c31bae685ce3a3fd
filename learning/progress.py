"""Progress bars on stderr that show in a terminal and in a Jupyter notebook (``tqdm.auto``), and nowhere else.

A batch job's log gets no bar (stderr is not a terminal there) but, from long work, a plain line now and then
(:class:`ProgressLog`); a notebook gets the bar, although its stderr is not a terminal either.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import IO, Any


def interactive() -> bool:
    """Whether someone watches: stderr is a terminal, or the code runs in a Jupyter kernel."""
    if sys.stderr.isatty():
        return True
    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython is not None and hasattr(ipython, "get_ipython") else None
    return shell is not None and "IPKernelApp" in getattr(shell, "config", {})


def progress_bar(total: int, desc: str | None = None, unit: str = "it", initial: int = 0,
                 show: bool | None = None) -> Any:
    """A ``tqdm.auto`` bar (a widget in a notebook), hidden unless ``show`` or, when None, ``interactive()``."""
    from tqdm.auto import tqdm

    visible = interactive() if show is None else show
    return tqdm(total=total, initial=initial, desc=desc, unit=unit, file=sys.stderr, disable=not visible,
                dynamic_ncols=True)


def duration_text(seconds: float) -> str:
    """A time as people read it: ``42 min`` or, from two hours on, ``63.5 h``."""
    return f"{seconds / 60:.0f} min" if seconds < 7200 else f"{seconds / 3600:.1f} h"


class ProgressLog:
    """Progress as plain lines, for a log where a bar would be a wall of carriage returns: at most one line
    per ``every`` seconds (0: one per update), with the time left at the speed since this log began.

    A map built for hours under ``nohup`` says how far it is, rather than nothing until it ends."""

    def __init__(self, total: int, desc: str, unit: str, initial: int = 0, every: float = 300.0,
                 stream: IO[str] | None = None, clock: Callable[[], float] | None = None):
        self.total, self.desc, self.unit, self.every = int(total), desc, unit, float(every)
        self.stream = stream if stream is not None else sys.stderr
        self.clock = clock or time.monotonic
        self._start_count = int(initial)
        self._start = self._last = self.clock()

    def update(self, done: int, note: str = "") -> None:
        """``done`` of the total are done (a count, not an increment); ``note`` adds what else is worth a look."""
        now = self.clock()
        if now - self._last < self.every and done < self.total:
            return
        self._last = now
        line = f"{self.desc}: {done:,} of {self.total:,} {self.unit} ({100 * done / max(self.total, 1):.0f}%)"
        if note:
            line += f", {note}"
        gained = done - self._start_count
        if 0 < gained and done < self.total:
            line += f"; about {duration_text((now - self._start) / gained * (self.total - done))} left"
        print(line, file=self.stream, flush=True)
