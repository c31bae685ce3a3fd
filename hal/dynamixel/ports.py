"""Which serial port is the servo adapter: the ports with their USB descriptions, and the unplug diff.

``list_ports`` gives every serial port pyserial sees (device, description, hardware id, USB vendor and
product ids, serial number; the stable ``/dev/serial/by-id`` links too) plus the paths named in
``include`` (a path or a glob): pyserial does not list pseudo-terminals, so an emulator's port or its
``--link`` is only listed that way. ``wait_for_removal`` polls until a port of an earlier list is gone:
the adapter the user just unplugged.
"""

from __future__ import annotations

import glob
import os
import stat
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from serial.tools import list_ports as _pyserial


@dataclass(frozen=True)
class PortInfo:
    """One serial port as the operating system describes it."""

    device: str
    description: str = "n/a"
    hwid: str = "n/a"
    vid: int | None = None
    pid: int | None = None
    serial_number: str | None = None
    target: str | None = None  # the device a link points to

    @property
    def vid_pid(self) -> str | None:
        """``"0403:6014"`` for a USB adapter (vendor and product id, hex), None otherwise."""
        return None if self.vid is None or self.pid is None else f"{self.vid:04x}:{self.pid:04x}"

    @property
    def real_device(self) -> str:
        return self.target or self.device

    def doc(self) -> dict[str, Any]:
        return {"device": self.device, "description": self.description, "hwid": self.hwid, "vid_pid": self.vid_pid,
                "serial_number": self.serial_number, "target": self.target}


def list_ports(include: Iterable[str] = ()) -> list[PortInfo]:
    """The serial ports pyserial finds (links included) and the character devices ``include`` names."""
    found: dict[str, PortInfo] = {}
    for p in _pyserial.comports(include_links=True):
        found[p.device] = PortInfo(p.device, p.description or "n/a", p.hwid or "n/a", p.vid, p.pid,
                                   p.serial_number, _target(p.device))
    for pattern in include:
        for path in sorted(glob.glob(pattern)) if glob.has_magic(pattern) else [pattern]:
            if path not in found and _is_char_device(path):
                target = _target(path)
                real = target or path
                kind = "pseudo-terminal" if real.startswith("/dev/pts/") or "/pty" in real else "serial device"
                found[path] = PortInfo(path, kind + (f" ({target})" if target else ""), "n/a", target=target)
    return sorted(found.values(), key=lambda p: p.device)


def removed(before: Sequence[PortInfo], after: Sequence[PortInfo]) -> list[PortInfo]:
    """The ports of ``before`` that ``after`` no longer has."""
    still = {p.device for p in after}
    return [p for p in before if p.device not in still]


def wait_for_removal(before: Sequence[PortInfo], lister: Callable[[], list[PortInfo]], timeout: float,
                     poll: float = 0.2, clock: Callable[[], float] = time.monotonic,
                     sleep: Callable[[float], None] = time.sleep) -> list[PortInfo]:
    """Poll ``lister`` until a port of ``before`` is gone (returns those gone) or ``timeout`` s pass (``[]``)."""
    deadline = clock() + timeout
    while True:
        gone = removed(before, lister())
        if gone or clock() >= deadline:
            return gone
        sleep(min(poll, max(0.0, deadline - clock())))


def adapter_name(gone: Sequence[PortInfo]) -> PortInfo:
    """The port to name for an unplugged adapter: its stable ``/dev/serial/by-id`` link when there is one."""
    stable = [p for p in gone if p.device.startswith("/dev/serial/by-id/")]
    return stable[0] if stable else next((p for p in gone if p.target is None), gone[0])


def _target(path: str) -> str | None:
    try:
        return os.path.realpath(path) if os.path.islink(path) else None
    except OSError:
        return None


def _is_char_device(path: str) -> bool:
    try:
        return stat.S_ISCHR(os.stat(path).st_mode)
    except OSError:
        return False
