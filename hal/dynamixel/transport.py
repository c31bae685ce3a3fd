"""Byte transports under the Dynamixel bus: a serial port (pyserial), and an in-memory link to an emulator.

A transport only moves bytes; framing, retries and timeouts belong to ``hal.dynamixel.port``. Reads
take an absolute deadline on the transport's clock (``now()``: ``time.monotonic()`` seconds, or the
``hal.Clock`` an in-memory link is given) so one transaction has one time budget however many chunks
its reply arrives in, and an emulated line can run on a virtual clock.
"""

from __future__ import annotations

import bisect
import errno
import os
import select
import termios
import threading
import time
import warnings
from abc import ABC, abstractmethod
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Protocol

from hal.errors import CommunicationError, PortError, PortNotFound, PortPermissionDenied
from hal.interfaces import Clock

SYSFS_USB_SERIAL = Path("/sys/bus/usb-serial/devices")

_locks: dict[str, threading.RLock] = {}
_locks_guard = threading.Lock()


def port_lock(name: str) -> threading.RLock:
    """The one lock of a port (by resolved path), shared by every bus object that opens it."""
    key = os.path.realpath(name) if name.startswith("/") else name
    with _locks_guard:
        return _locks.setdefault(key, threading.RLock())


BITS_PER_BYTE = 10  # a byte on the line: start bit, 8 data bits, stop bit (8N1)


def wire_seconds(nbytes: int, baud: int) -> float:
    """Seconds ``nbytes`` take on a line at ``baud``."""
    return nbytes * BITS_PER_BYTE / baud


GONE_HINT = "check the USB cable, or that the emulator still runs; then open the port again"


class PortGone(CommunicationError):
    """The device behind an open port went away (adapter unplugged, emulator exited): nothing more will pass."""

    hint = GONE_HINT


class LatencyTimerWarning(UserWarning):
    """The USB serial adapter buffers replies for more than 1 ms (FTDI default: 16 ms)."""


def usb_latency_timer(port: str, sysfs: Path = SYSFS_USB_SERIAL) -> int | None:
    """The adapter's latency timer in ms, or None when the port is not a USB serial adapter."""
    path = sysfs / os.path.basename(os.path.realpath(port)) / "latency_timer"
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None


def latency_fix(port: str) -> str:
    tty = os.path.basename(os.path.realpath(port))
    return f"echo 1 | sudo tee {SYSFS_USB_SERIAL}/{tty}/latency_timer"


class Transport(ABC):
    """A half-duplex byte pipe to a chain of servos."""

    name: str = "transport"
    baud: int = 1_000_000
    latency_s: float = 0.0  # extra turnaround the adapter adds (USB latency timer)
    clock: Clock | None = None  # what deadlines are measured on; None: time.monotonic()

    def now(self) -> float:
        """Seconds on the clock that read deadlines are given in."""
        return time.monotonic() if self.clock is None else self.clock.now()

    @abstractmethod
    def write(self, data: bytes) -> None:
        """Send bytes (returns once they are handed to the driver)."""

    @abstractmethod
    def read(self, deadline: float) -> bytes:
        """Bytes that arrive before ``deadline`` (``now()`` s): returns as soon as some arrive, b"" if none."""

    @abstractmethod
    def discard_input(self) -> bytes | None:
        """Drop bytes already received (stale replies from an earlier, timed-out transaction); returns them
        where it can, so a scan can tell which servos answered late."""

    @abstractmethod
    def set_baud(self, baud: int) -> None:
        """Change the line rate."""

    @abstractmethod
    def close(self) -> None:
        """Release the port (safe to call twice)."""

    @property
    def lock(self) -> threading.RLock:
        return port_lock(self.name)


class SerialTransport(Transport):
    """A serial port through pyserial, read with ``select`` so a read costs no reconfiguration."""

    def __init__(self, port: str, baud: int = 1_000_000, exclusive: bool = True, warn_latency: bool = True):
        import serial

        self.name = port
        self.baud = baud
        if not os.path.exists(port):
            raise PortNotFound(port)
        try:
            self._serial = serial.Serial(port, baudrate=baud, timeout=0, write_timeout=1.0, exclusive=exclusive)
        except serial.SerialException as exc:
            raise _port_error(port, exc) from None
        except OSError as exc:  # pragma: no cover - pyserial wraps most of these
            raise _port_error(port, exc) from None
        self._fd = self._serial.fileno()
        self.latency_timer_ms = usb_latency_timer(port)
        self.latency_s = (self.latency_timer_ms or 0) / 1000.0
        if warn_latency and self.latency_timer_ms is not None and self.latency_timer_ms > 1:
            warnings.warn(LatencyTimerWarning(
                f"{port}: USB latency timer is {self.latency_timer_ms} ms, adding that much to every reply "
                f"(fix: `{latency_fix(port)}`)"), stacklevel=2)

    @contextmanager
    def _io(self, what: str) -> Iterator[None]:
        """The one translation of this port's OS and termios failures into a ``CommunicationError``."""
        try:
            yield
        except (OSError, termios.error) as exc:  # serial.SerialException is an OSError
            raise self._failure(what, exc) from None

    def _failure(self, what: str, exc: BaseException | None) -> CommunicationError:
        """What failed, as one line; ``exc`` None is an end of file (the far end of a pseudo-terminal closed)."""
        code = _gone_errno(exc)
        if exc is None or code is not None:
            why = "end of file" if code is None else errno.errorcode.get(code, str(code))
            return PortGone(f"{self.name}: the port went away ({why} on {what})")
        return CommunicationError(f"{self.name}: {what} failed: {exc}", GONE_HINT)

    def write(self, data: bytes) -> None:
        with self._io("write"):
            self._serial.write(data)

    def read(self, deadline: float) -> bytes:
        remaining = deadline - time.monotonic()
        with self._io("read"):
            try:
                ready, _, _ = select.select([self._fd], [], [], max(0.0, remaining))
                if not ready:
                    return b""
                data = os.read(self._fd, 4096)
            except BlockingIOError:
                return b""
        if not data:
            raise self._failure("read", None)
        return data

    def discard_input(self) -> bytes:
        with self._io("discarding input"):
            stale = b""
            if select.select([self._fd], [], [], 0)[0]:
                try:
                    stale = os.read(self._fd, 4096)
                except BlockingIOError:
                    pass
            self._serial.reset_input_buffer()
        return stale

    def set_baud(self, baud: int) -> None:
        try:
            self._serial.baudrate = baud
        except (ValueError, OSError, termios.error) as exc:
            if _gone_errno(exc) is not None:
                raise self._failure("setting the baud rate", exc) from None
            raise PortError(f"{self.name}: cannot set {baud} baud: {exc}",
                            "choose a rate the adapter supports") from None
        self.baud = baud

    def close(self) -> None:
        """Drain what is still queued for the wire (torque-off packets), then close; never raises."""
        if self._serial.is_open:
            for step in (self._serial.flush, self._serial.close):
                try:
                    step()
                except (OSError, termios.error):  # a vanished adapter still has to be released
                    pass


#: errno values that mean the device is gone (adapter unplugged, emulator exited)
GONE_ERRNOS = frozenset({errno.EIO, errno.ENXIO, errno.ENODEV})


def _gone_errno(exc: BaseException | None) -> int | None:
    """The errno saying the device is gone, from ``exc`` or what it wraps (pyserial wraps OSError and termios)."""
    while exc is not None:
        code = exc.args[0] if isinstance(exc, termios.error) and exc.args else getattr(exc, "errno", None)
        if code in GONE_ERRNOS:
            return code
        exc = exc.__cause__ or exc.__context__
    return None


def _port_error(port: str, exc: Exception) -> PortError:
    err = getattr(exc, "errno", None)
    text = str(exc)
    if err == errno.EACCES or "Permission denied" in text:
        return PortPermissionDenied(port)
    if err == errno.ENOENT or "No such file" in text:
        return PortNotFound(port)
    if err == errno.EBUSY or "exclusively lock" in text or "busy" in text.lower():
        return PortError(f"port {port} is in use by another program",
                         f"close it first (`fuser {port}` names it)")
    return PortError(f"cannot open {port}: {text}", "check the device name and the adapter")


class Responder(Protocol):
    """What sits at the far end of a ``MemoryTransport`` (the servo emulator)."""

    def receive(self, data: bytes, baud: int | None = None) -> list[tuple[float, bytes]]:
        """Consume instruction bytes; return reply chunks, each after a delay (s) from the previous."""
        ...


class MemoryTransport(Transport):
    """An in-process link to a ``Responder``: no serial port, no thread; replies keep their delays.

    With a ``clock`` (give the emulator the same one), replies are due and waits end on that clock: a
    virtual clock (``hal.testing.VirtualClock``) makes timeouts and return delays cost no wall time.
    """

    def __init__(self, responder: Responder, baud: int = 1_000_000, name: str | None = None,
                 clock: Clock | None = None):
        self.responder = responder
        self.baud = baud
        self.name = name or f"memory:{id(self):x}"
        self.clock = clock
        self._pending: list[tuple[float, bytes]] = []
        self.written = 0  # bytes sent, for tests and benchmarks

    def _wait_until(self, t: float) -> None:
        if self.clock is not None:
            self.clock.sleep_until(t)
            return
        remaining = t - time.monotonic()
        if remaining > 0:
            time.sleep(remaining)

    def write(self, data: bytes) -> None:
        self.written += len(data)
        t = self.now()
        for delay, chunk in self.responder.receive(bytes(data), self.baud):
            t += delay
            bisect.insort(self._pending, (t, chunk))  # a held-back reply lets later ones pass

    def read(self, deadline: float) -> bytes:
        pending = self._pending
        if not pending:
            self._wait_until(deadline)
            return b""
        if pending[0][0] > self.now():
            self._wait_until(min(pending[0][0], deadline))
        now = self.now()
        out = bytearray()
        while pending and pending[0][0] <= now:
            out += pending.pop(0)[1]
        return bytes(out)

    def discard_input(self) -> bytes:
        now = self.now()
        stale = bytearray()
        while self._pending and self._pending[0][0] <= now:
            stale += self._pending.pop(0)[1]
        return bytes(stale)

    def set_baud(self, baud: int) -> None:
        self.baud = baud

    def close(self) -> None:
        self._pending.clear()
