"""SIGTERM and SIGHUP handled like Ctrl-C, so that every cleanup path (torque off first) runs.

Python's default for SIGTERM and SIGHUP is to die on the spot: no ``finally``, no ``__exit__``, and
every servo stays powered. ``kill``, ``timeout``, systemd, SLURM and a closed terminal all send one of
them. Inside ``terminate_as_interrupt()`` they raise ``Terminated``, a ``KeyboardInterrupt``, so the
code that already turns torque off and saves checkpoints on Ctrl-C does the same for them. A second
signal during that cleanup is ignored rather than allowed to cut it short. Handlers someone else
installed (and ``nohup``'s ignored SIGHUP) are left as they are.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

TERMINATING_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class Terminated(KeyboardInterrupt):
    """The process was asked to terminate (SIGTERM or SIGHUP)."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(f"terminated by {signal.Signals(signum).name}")

    @property
    def exit_code(self) -> int:
        """The shell's convention for a death by signal: 128 + the signal's number."""
        return 128 + self.signum


class _Guard:
    """The installed handler: raises once, records the signal, ignores repeats."""

    def __init__(self) -> None:
        self.received: int | None = None

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        if self.received is not None:
            return
        self.received = signum
        raise Terminated(signum)


_active: _Guard | None = None


@contextmanager
def terminate_as_interrupt() -> Iterator[_Guard | None]:
    """Within the block, SIGTERM / SIGHUP raise ``Terminated``; nested uses share the outer handler.

    Yields the guard (``guard.received`` is the signal number once one arrived), or None where
    handlers cannot be installed (outside the main thread) or another handler is in place.
    """
    global _active
    if _active is not None:
        yield _active
        return
    if threading.current_thread() is not threading.main_thread():
        yield None
        return
    guard = _Guard()
    previous = {}
    for signum in TERMINATING_SIGNALS:
        if signal.getsignal(signum) == signal.SIG_DFL:
            previous[signum] = signal.signal(signum, guard)
    if not previous:
        yield None
        return
    _active = guard
    try:
        yield guard
    finally:
        _active = None
        for signum, handler in previous.items():
            signal.signal(signum, handler)
