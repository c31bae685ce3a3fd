"""Byte transports under the Dynamixel bus: a serial port (pyserial), and an in-memory link to an emulator.

A transport only moves bytes; framing, retries and timeouts belong to ``hal.dynamixel.port``. Reads
take an absolute deadline (``time.monotonic()`` seconds) so one transaction has one time budget however
many chunks its reply arrives in.
"""

from __future__ import annotations

import bisect
import errno
import os
import select
import threading
import time
import warnings
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Protocol

from hal.errors import CommunicationError, PortError, PortNotFound, PortPermissionDenied

SYSFS_USB_SERIAL = Path("/sys/bus/usb-serial/devices")

_locks: dict[str, threading.RLock] = {}
_locks_guard = threading.Lock()


def port_lock(name: str) -> threading.RLock:
    """The one lock of a port (by resolved path), shared by every bus object that opens it."""
    key = os.path.realpath(name) if name.startswith("/") else name
    with _locks_guard:
        return _locks.setdefault(key, threading.RLock())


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

    @abstractmethod
    def write(self, data: bytes) -> None:
        """Send bytes (returns once they are handed to the driver)."""

    @abstractmethod
    def read(self, deadline: float) -> bytes:
        """Bytes that arrive before ``deadline`` (monotonic s): returns as soon as some arrive, b"" if none."""

    @abstractmethod
    def discard_input(self) -> None:
        """Drop bytes already received (stale replies from an earlier, timed-out transaction)."""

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

    def write(self, data: bytes) -> None:
        try:
            self._serial.write(data)
        except Exception as exc:  # serial.SerialException, SerialTimeoutException, OSError
            raise CommunicationError(f"{self.name}: write failed: {exc}",
                                     "check that the adapter is still plugged in") from None

    def read(self, deadline: float) -> bytes:
        remaining = deadline - time.monotonic()
        try:
            ready, _, _ = select.select([self._fd], [], [], max(0.0, remaining))
            if not ready:
                return b""
            data = os.read(self._fd, 4096)
        except BlockingIOError:
            return b""
        except OSError as exc:
            raise CommunicationError(f"{self.name}: read failed: {exc}",
                                     "check that the adapter (or the emulator) is still there") from None
        if not data:
            raise CommunicationError(f"{self.name}: the port was closed at the other end",
                                     "check that the adapter (or the emulator) is still there")
        return data

    def discard_input(self) -> None:
        self._serial.reset_input_buffer()

    def set_baud(self, baud: int) -> None:
        try:
            self._serial.baudrate = baud
        except (ValueError, OSError) as exc:
            raise PortError(f"{self.name}: cannot set {baud} baud: {exc}",
                            "choose a rate the adapter supports") from None
        self.baud = baud

    def close(self) -> None:
        """Drain what is still queued for the wire (torque-off packets), then close."""
        if self._serial.is_open:
            try:
                self._serial.flush()
            except Exception:  # noqa: BLE001 - a vanished adapter still has to be released
                pass
            self._serial.close()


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
    """An in-process link to a ``Responder``: no serial port, no thread; replies keep their delays."""

    def __init__(self, responder: Responder, baud: int = 1_000_000, name: str | None = None):
        self.responder = responder
        self.baud = baud
        self.name = name or f"memory:{id(self):x}"
        self._pending: list[tuple[float, bytes]] = []
        self.written = 0  # bytes sent, for tests and benchmarks

    def write(self, data: bytes) -> None:
        self.written += len(data)
        t = time.monotonic()
        for delay, chunk in self.responder.receive(bytes(data), self.baud):
            t += delay
            bisect.insort(self._pending, (t, chunk))  # a held-back reply lets later ones pass

    def read(self, deadline: float) -> bytes:
        pending = self._pending
        if not pending:
            remaining = deadline - time.monotonic()
            if remaining > 0:
                time.sleep(remaining)
            return b""
        now = time.monotonic()
        if pending[0][0] > now:
            wait = min(pending[0][0], deadline) - now
            if wait > 0:
                time.sleep(wait)
            now = time.monotonic()
        out = bytearray()
        while pending and pending[0][0] <= now:
            out += pending.pop(0)[1]
        return bytes(out)

    def discard_input(self) -> None:
        now = time.monotonic()
        while self._pending and self._pending[0][0] <= now:
            self._pending.pop(0)

    def set_baud(self, baud: int) -> None:
        self.baud = baud

    def close(self) -> None:
        self._pending.clear()
