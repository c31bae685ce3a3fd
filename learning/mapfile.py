"""Map files: a versioned, self-describing npz holding a map's elites, its grid and its history.

One format serves finished maps and checkpoints: a checkpoint is a map that also carries the driver's
state (evaluation count, RNG state, batch sizes, operator), so ``--resume`` continues it bit for bit and
a finished map can be extended. Files are written atomically (temporary file, fsync, rename), so a run
killed at any moment leaves the previous version intact.

Writers hold an advisory lock on ``.NAME.lock`` beside the file (:func:`writing`): a second run writing the
same file is refused at its start instead of silently overwriting the first one's map, and only regular
files are ever written (never a device, a directory or through a symbolic link). Under that lock any
temporary file left beside the map by a killed writer is stale, and the next save removes it.

Loading::

    m = load("sim/maps/hexapod-duty.npz")
    m.descriptors, m.performance, m.params    # one row per filled cell
    m.extras["yaw"], m.cells, m.metadata["task"], m.grid["bins"]
    archive = m.archive()                     # a live archive with the same content

Layout (format 1): ``header`` is a JSON string (magic, format_version, archive definition, metadata,
driver state); arrays ``cells``, ``descriptors``, ``performance``, ``params``, ``extra.<name>`` and
``grid.<name>`` (e.g. the CVT centroids).
"""

from __future__ import annotations

import json
import os
import re
import stat
import threading
import uuid
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from hal.errors import AdaptError
from learning.archive import Archive, Elites, from_definition

try:
    import fcntl
except ImportError:  # no advisory locks (Windows): writers are not serialised there
    fcntl = None  # type: ignore[assignment]

MAGIC = "adapt-robotics map"
FORMAT_VERSION = 1


class MapFileError(AdaptError):
    """A map file is missing, corrupt, truncated, or of a format this version cannot read."""

    hint = "rebuild it with `adapt map new`, or resume its run from a good checkpoint"


class MapWriteError(AdaptError):
    """A map file cannot be written: the path is not a regular file, or another run is writing it."""


@dataclass(frozen=True)
class Map:
    """A loaded map: the filled cells as compact arrays (row i is the elite of cell ``cells[i]``)."""

    cells: np.ndarray
    descriptors: np.ndarray
    performance: np.ndarray
    params: np.ndarray
    extras: dict[str, np.ndarray]
    grid: dict[str, Any]
    """The archive definition: kind, cells, bins/low/high for a grid, replacement rule, extra fields."""
    grid_arrays: dict[str, np.ndarray]
    metadata: dict[str, Any]
    state: dict[str, Any] | None
    """The driver state when the file is a checkpoint (or a resumable finished run)."""
    format_version: int = FORMAT_VERSION

    def __len__(self) -> int:
        return len(self.cells)

    @property
    def cell_count(self) -> int:
        return int(self.grid["cells"])

    @property
    def evaluations(self) -> int:
        return int(self.metadata.get("evaluations", 0))

    def archive(self) -> Archive:
        """A live archive holding these elites."""
        archive = from_definition(self.grid, self.grid_arrays)
        archive.restore(Elites(self.cells, self.params, self.descriptors, self.performance, self.extras))
        return archive


def package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("adapt-robotics")
    except PackageNotFoundError:
        return "unknown"


def save(path: str | os.PathLike[str], archive: Archive, metadata: Mapping[str, Any],
         state: Mapping[str, Any] | None = None) -> Path:
    """Write ``archive`` with ``metadata`` (and the driver ``state`` for a checkpoint), atomically."""
    path = Path(path)
    definition, grid_arrays = archive.definition()
    elites = archive.elites()
    meta = {"package_version": package_version(),
            "written": datetime.now(timezone.utc).isoformat(timespec="seconds"), **dict(metadata)}
    header = {"magic": MAGIC, "format_version": FORMAT_VERSION, "grid": definition, "metadata": meta,
              "state": None if state is None else dict(state)}
    arrays: dict[str, np.ndarray] = {
        "header": np.array(json.dumps(header, default=_json_default)),
        "cells": elites.cells, "descriptors": elites.descriptors, "performance": elites.performance,
        "params": elites.params,
    }
    arrays.update({f"extra.{k}": v for k, v in elites.extras.items()})
    arrays.update({f"grid.{k}": v for k, v in grid_arrays.items()})
    with writing(path):
        _remove_stale_temporaries(path)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
        try:
            with open(tmp, "xb") as f:  # a new file with the umask's permissions (mkstemp's are 0600)
                np.savez_compressed(f, **arrays)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        _fsync_dir(path.parent)
    return path


_held: dict[str, tuple[int | None, int]] = {}
"""The map locks this process holds: lock file -> (its descriptor, how many ``writing`` blocks use it)."""
_held_guard = threading.Lock()


@contextmanager
def writing(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Hold the right to write map file ``path`` until the block ends.

    Refused (:class:`MapWriteError`) when ``path`` exists and is not a regular file, or when another
    process holds it: ``adapt map new`` holds it for its whole run, so a second run on the same file fails
    at its start instead of losing its work. Nested blocks of one process share the lock, so
    :func:`save` inside a run's block goes on and a lone :func:`save` takes the lock for its write.
    """
    path = Path(path)
    _require_regular(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        lock = path.parent.resolve() / f".{path.name}.lock"
    except OSError as exc:
        raise MapWriteError(f"cannot write {path}: {exc.strerror}", "choose a path in a writable directory") from None
    key = str(lock)
    with _held_guard:
        fd, depth = _held.get(key) or (_acquire(lock, path), 0)
        _held[key] = (fd, depth + 1)
    try:
        _require_regular(path)  # again: it may have been replaced before we held the lock
        yield path
    finally:
        with _held_guard:
            fd, depth = _held.pop(key)
            if depth > 1:
                _held[key] = (fd, depth - 1)
            elif fd is not None:
                Path(lock).unlink(missing_ok=True)  # while still holding it: see _acquire
                os.close(fd)


def _acquire(lock: Path, path: Path) -> int | None:
    """Lock ``lock`` (an exclusive, non-blocking ``flock``) and write our process id into it.

    The holder removes the lock file on release, so a lock taken on a file that has meanwhile been
    removed (or replaced) is worthless: take it again on the file now at that path.
    """
    if fcntl is None:
        return None
    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    while True:
        try:
            fd = os.open(lock, flags, 0o666)
        except OSError as exc:
            raise MapWriteError(f"cannot write {path}: {exc.strerror} ({lock})",
                                "choose a path in a writable directory") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode("ascii", "replace").strip()
            os.close(fd)
            raise MapWriteError(f"{path} is being written by another run" + (f" (process {holder})" if holder else ""),
                                "wait for that run to end, or write to another file") from None
        except BaseException:
            os.close(fd)
            raise
        mine = os.fstat(fd)
        try:
            current = os.stat(lock, follow_symlinks=False)
            same = (current.st_dev, current.st_ino) == (mine.st_dev, mine.st_ino)
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd
        os.close(fd)


def _require_regular(path: Path) -> None:
    """Refuse a path that exists and is not a regular file: the rename that saves a map would replace a
    device node or a link (rather than write where the link points), or fail on a directory."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    except OSError as exc:
        raise MapWriteError(f"cannot write {path}: {exc.strerror}", "choose another path") from None
    if stat.S_ISREG(mode):
        return
    if stat.S_ISLNK(mode):
        raise MapWriteError(f"{path} is a symbolic link (to {os.readlink(path)}), not a regular file",
                            "write to the file it points to, or choose another path")
    kinds = {stat.S_ISDIR: "a directory", stat.S_ISCHR: "a character device", stat.S_ISBLK: "a block device",
             stat.S_ISFIFO: "a named pipe", stat.S_ISSOCK: "a socket"}
    kind = next((name for test, name in kinds.items() if test(mode)), "a special file")
    raise MapWriteError(f"{path} is {kind}, not a regular file: map files are written only to regular files",
                        "choose a path to a regular file, or to one that does not exist")


def _remove_stale_temporaries(path: Path) -> None:
    """Remove the temporary files a killed writer left beside ``path``: the caller holds the lock, so no
    other writer has one in flight (without locks, a writer's temporary could be live: keep them)."""
    if fcntl is None:
        return
    pattern = re.compile(rf"\.{re.escape(path.name)}\.\d+\.[0-9a-f]{{8}}\.tmp")
    try:
        names = os.listdir(path.parent)
    except OSError:
        return
    for name in names:
        if pattern.fullmatch(name):
            (path.parent / name).unlink(missing_ok=True)


def load(path: str | os.PathLike[str]) -> Map:
    """Read and validate a map file; any defect raises :class:`MapFileError` with one clear line."""
    path = Path(path)
    if not path.is_file():
        raise MapFileError(f"{path}: no such map file", "check the path, or build one with `adapt map new`")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except Exception as exc:  # zip, zlib, npy-header and I/O errors all mean the same thing here
        raise MapFileError(f"{path}: not a readable map file (corrupt or truncated: {_reason(exc)})") from exc
    header = _header(path, arrays)
    return _build(path, header, arrays)


def _header(path: Path, arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
    if "header" not in arrays:
        raise MapFileError(f"{path}: not a map file (no header)")
    try:
        header = json.loads(str(arrays["header"][()]))
    except (ValueError, TypeError) as exc:
        raise MapFileError(f"{path}: corrupt map header ({_reason(exc)})") from exc
    if not isinstance(header, dict) or header.get("magic") != MAGIC:
        raise MapFileError(f"{path}: not a map file (wrong magic)")
    version = header.get("format_version")
    if not isinstance(version, int) or version < 1:
        raise MapFileError(f"{path}: invalid map format version {version!r}")
    if version > FORMAT_VERSION:
        raise MapFileError(f"{path}: map format version {version} is newer than this program reads "
                           f"(up to {FORMAT_VERSION})", "upgrade adapt-robotics")
    return header


def _build(path: Path, header: dict[str, Any], arrays: Mapping[str, np.ndarray]) -> Map:
    def fail(what: str) -> MapFileError:
        return MapFileError(f"{path}: inconsistent map file: {what}")

    for key in ("cells", "descriptors", "performance", "params"):
        if key not in arrays:
            raise fail(f"array {key!r} missing")
    grid = header.get("grid")
    metadata = header.get("metadata")
    if not isinstance(grid, dict) or not isinstance(metadata, dict):
        raise fail("grid or metadata missing from the header")
    grid_arrays = {k[len("grid."):]: v for k, v in arrays.items() if k.startswith("grid.")}
    try:
        empty = from_definition(grid, grid_arrays)
    except (KeyError, ValueError, TypeError) as exc:
        raise fail(f"bad grid definition ({_reason(exc)})") from exc
    cells = arrays["cells"]
    n = len(cells) if cells.ndim == 1 else -1
    if n < 0 or not np.issubdtype(cells.dtype, np.integer):
        raise fail("cells must be a 1-D integer array")
    if n and (cells.min() < 0 or cells.max() >= empty.cells or len(np.unique(cells)) != n):
        raise fail(f"cell numbers must be distinct and within 0..{empty.cells - 1}")
    shapes = {"descriptors": (n, empty.descriptor_dim), "performance": (n,), "params": (n, empty.param_dim)}
    extras = {}
    for name, (shape, dtype) in empty.extra_fields.items():
        key = f"extra.{name}"
        if key not in arrays:
            raise fail(f"extra field {name!r} missing")
        shapes[key] = (n, *shape)
        extras[name] = arrays[key].astype(dtype, copy=False)
    for key, shape in shapes.items():
        if arrays[key].shape != shape:
            raise fail(f"{key} has shape {arrays[key].shape}, expected {shape}")
    if not np.all(np.isfinite(arrays["performance"])):
        raise fail("non-finite performance")
    return Map(cells=cells.astype(np.int64), descriptors=arrays["descriptors"].astype(float),
               performance=arrays["performance"].astype(float), params=arrays["params"].astype(float),
               extras=extras, grid=grid, grid_arrays=grid_arrays, metadata=metadata,
               state=header.get("state"), format_version=header["format_version"])


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def _fsync_dir(directory: Path) -> None:
    """Make the rename durable (a no-op where directories cannot be opened, e.g. Windows)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
