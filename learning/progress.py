"""Progress bars on stderr that show in a terminal and in a Jupyter notebook (``tqdm.auto``), and nowhere else.

A batch job's log gets no bar (stderr is not a terminal there); a notebook does, although its stderr is not
a terminal either.
"""

from __future__ import annotations

import sys
from typing import Any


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
