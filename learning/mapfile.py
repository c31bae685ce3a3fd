"""Map files: a versioned, self-describing npz holding a map's elites, its grid and its history.

One format serves finished maps and checkpoints: a checkpoint is a map that also carries the driver's
state (evaluation count, RNG state, batch sizes, operator), so ``--resume`` continues it bit for bit and
a finished map can be extended. Files are written atomically (temporary file, fsync, rename), so a run
killed at any moment leaves the previous version intact.

Writers hold an advisory lock on ``.NAME.lock`` beside the file (:func:`writing`): a second run writing the
same file is refused at its start instead of silently overwriting the first one's map, and only regular
files are ever written (never a device, a directory or through a symbolic link). Under that lock any
temporary file left beside the map by a killed writer is stale, and the next save removes it.

Reading validates everything before allocating anything: the header's archive definition against
:data:`MAX_CELLS`, :data:`MAX_DIM` and :data:`MAX_BYTES`, then every array's dtype, shape and values. A
damaged or hostile file gives one line (:class:`InvalidMap` names the file, the key, what was found and
what was expected), never a traceback or gigabytes of memory.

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
import math
import os
import re
import stat
import threading
import uuid
import zipfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from hal.errors import MISSING, AdaptError, ConfigurationError
from learning.archive import Archive, Elites, from_definition, grid_spacing

try:
    import fcntl
except ImportError:  # no advisory locks (Windows): writers are not serialised there
    fcntl = None  # type: ignore[assignment]

MAGIC = "adapt-robotics map"
FORMAT_VERSION = 1

MAX_CELLS = 1 << 20
"""Most cells a map may have (the largest shipped map has 15 625)."""
MAX_DIM = 1024
"""Most descriptor dimensions, and most parameters per elite."""
MAX_BYTES = 1 << 30
"""Most bytes the arrays of a map file may take once decompressed, and the archive it builds in memory."""


class MapFileError(AdaptError):
    """A map file is missing, corrupt, truncated, or of a format this version cannot read."""

    hint = "rebuild it with `adapt map new`, or resume its run from a good checkpoint"


class InvalidMap(MapFileError, ConfigurationError):
    """A map file whose content breaks the format or its limits: names the file, the key, what was found
    and what was expected."""


class MapWriteError(AdaptError):
    """A map file cannot be written: the path is not a regular file, or another run is writing it."""


@dataclass(frozen=True, kw_only=True)
class Map(Elites):
    """A loaded map: its elites, with the grid they fill, the run's metadata and, for a checkpoint, the
    driver's state."""

    grid: dict[str, Any]
    """The archive definition: kind, cells, bins/low/high for a grid, replacement rule, extra fields."""
    grid_arrays: dict[str, np.ndarray]
    metadata: dict[str, Any]
    state: dict[str, Any] | None
    """The driver state when the file is a checkpoint (or a resumable finished run)."""
    format_version: int = FORMAT_VERSION
    source: str = "map"
    """The file it was read from, for error messages."""

    @property
    def cell_count(self) -> int:
        return int(self.grid["cells"])

    @property
    def evaluations(self) -> int:
        return int(self.metadata.get("evaluations", 0))

    def archive(self) -> Archive:
        """A live archive holding these elites."""
        archive = from_definition(self.grid, self.grid_arrays)
        archive.restore(self)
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
    size = 0
    try:
        if not zipfile.is_zipfile(path):  # np.load would read a bare .npy whole, whatever its header claims
            raise ValueError("not a zip archive")
        with np.load(path, allow_pickle=False) as data:
            size = sum(info.file_size for info in data.zip.infolist())  # what reading would decompress
            arrays = {name: data[name] for name in data.files} if size <= MAX_BYTES else {}
    except Exception as exc:  # zip, zlib, npy-header and I/O errors all mean the same thing here
        raise MapFileError(f"{path}: not a readable map file (corrupt or truncated: {_reason(exc)})") from exc
    if size > MAX_BYTES:
        raise InvalidMap(str(path), "arrays", f"{size} bytes decompressed", f"at most {MAX_BYTES} bytes")
    header = _header(path, arrays)
    return _build(path, header, arrays)


def _header(path: Path, arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
    if "header" not in arrays:
        raise MapFileError(f"{path}: not a map file (no header)")
    try:
        header = json.loads(str(arrays["header"][()]))
    except (ValueError, TypeError, RecursionError) as exc:
        raise MapFileError(f"{path}: corrupt map header ({_reason(exc)})") from exc
    if not isinstance(header, dict) or header.get("magic") != MAGIC:
        raise MapFileError(f"{path}: not a map file (wrong magic)")
    version = header.get("format_version")
    if not _is_int(version) or version < 1:
        raise MapFileError(f"{path}: invalid map format version {version!r}")
    if version > FORMAT_VERSION:
        raise MapFileError(f"{path}: map format version {version} is newer than this program reads "
                           f"(up to {FORMAT_VERSION})", "upgrade adapt-robotics")
    return header


_Fail = Callable[[str, object, str], InvalidMap]


def _build(path: Path, header: dict[str, Any], arrays: Mapping[str, np.ndarray]) -> Map:
    def fail(key: str, found: object, expected: str) -> InvalidMap:
        return InvalidMap(str(path), key, found, expected)

    grid, metadata, state = (header.get(key, MISSING) for key in ("grid", "metadata", "state"))
    if not isinstance(grid, dict):
        raise fail("grid", _kind(grid), "an archive definition (a JSON object)")
    if not isinstance(metadata, dict):
        raise fail("metadata", _kind(metadata), "a JSON object")
    if state is MISSING or (state is not None and not isinstance(state, dict)):
        raise fail("state", _kind(state), "a driver state (a JSON object) or null")
    for key, (test, expected) in _METADATA.items():
        if metadata.get(key) is not None and not test(metadata[key]):
            raise fail(f"metadata.{key}", metadata[key], expected)
    grid_arrays = {k[len("grid."):]: v for k, v in arrays.items() if k.startswith("grid.")}
    cell_count, descriptor_dim, param_dim, extra_fields = _grid(fail, grid, grid_arrays)
    cells = _array(fail, arrays, "cells", "iu", (None,))
    n = len(cells)
    if n and (cells.min() < 0 or cells.max() >= cell_count or len(np.unique(cells)) != n):
        raise fail("cells", f"{n} numbers in {cells.min()}..{cells.max()}",
                   f"distinct cell numbers in 0..{cell_count - 1}")
    descriptors = _array(fail, arrays, "descriptors", "fiu", (n, descriptor_dim), finite=True)
    performance = _array(fail, arrays, "performance", "fiu", (n,), finite=True)
    params = _array(fail, arrays, "params", "fiu", (n, param_dim), finite=True)
    extras = {}
    for name, (shape, dtype) in extra_fields.items():
        value = _array(fail, arrays, f"extra.{name}", "biuf", (n, *shape))
        if not np.can_cast(value.dtype, dtype, "same_kind"):
            raise fail(f"extra.{name}", str(value.dtype), f"values of type {dtype}")
        extras[name] = value.astype(dtype, copy=False)
    return Map(cells=cells.astype(np.int64), descriptors=descriptors.astype(float),
               performance=performance.astype(float), params=params.astype(float), extras=extras, grid=grid,
               grid_arrays=grid_arrays, metadata=metadata, state=state, format_version=header["format_version"],
               source=str(path))


def _grid(fail: _Fail, grid: dict[str, Any], grid_arrays: Mapping[str, np.ndarray]
          ) -> tuple[int, int, int, dict[str, tuple[tuple[int, ...], np.dtype]]]:
    """Check an archive definition against the limits before anything is allocated for it: its cells,
    descriptor and parameter dimensions, and extra fields."""
    kind = grid.get("kind", MISSING)
    if kind not in ("grid", "cvt"):
        raise fail("grid.kind", kind, "'grid' or 'cvt'")
    dims = []
    for key in ("descriptor_dim", "param_dim"):
        value = grid.get(key, MISSING)
        if not _is_int(value) or not 1 <= value <= MAX_DIM:
            raise fail(f"grid.{key}", value, f"an integer in 1..{MAX_DIM}")
        dims.append(value)
    descriptor_dim, param_dim = dims
    if kind == "grid":
        bins = grid.get("bins", MISSING)
        if not _numbers(bins, descriptor_dim) or not all(_is_int(b) and b >= 1 for b in bins):
            raise fail("grid.bins", bins, f"{descriptor_dim} bin counts (one per descriptor), each >= 1")
        low, high = grid.get("low", MISSING), grid.get("high", MISSING)
        for key, value in (("low", low), ("high", high)):
            if not _numbers(value, descriptor_dim):
                raise fail(f"grid.{key}", value, f"{descriptor_dim} finite numbers (one per descriptor)")
        if any(h <= lo for lo, h in zip(low, high, strict=True)):
            raise fail("grid.high", high, "values above grid.low")
        try:
            grid_spacing(np.array(bins), np.array(low, dtype=float), np.array(high, dtype=float))
        except ValueError:
            raise fail("grid.high", high, "bounds of ordinary size (their bins' widths must be finite floats)") from None
        cell_count = math.prod(bins)
    else:
        centroids = _array(fail, {f"grid.{k}": v for k, v in grid_arrays.items()}, "grid.centroids", "fiu",
                           (None, descriptor_dim), finite=True)
        cell_count = len(centroids)
    if not 1 <= cell_count <= MAX_CELLS:
        raise fail("grid.cells", cell_count, f"1..{MAX_CELLS} cells")
    if grid.get("cells", MISSING) != cell_count or not _is_int(grid["cells"]):
        raise fail("grid.cells", grid.get("cells", MISSING), f"{cell_count} (what its {'bins' if kind == 'grid' else 'centroids'} make)")
    replacement = grid.get("replacement", {})
    if (not isinstance(replacement, dict) or not _numbers([replacement.get("margin", 0.0)], 1)
            or replacement.get("margin", 0.0) < 0 or not isinstance(replacement.get("prefer_centre", False), bool)):
        raise fail("grid.replacement", replacement, "{'margin': a number >= 0, 'prefer_centre': true or false}")
    extra_fields = _extra_fields(fail, grid.get("extra_fields", {}))
    per_cell = 17 + 8 * (descriptor_dim + param_dim)  # the archive's arrays (see learning.archive.Archive)
    per_cell += sum(math.prod(shape) * dtype.itemsize for shape, dtype in extra_fields.values())
    if cell_count * per_cell > MAX_BYTES:
        raise fail("grid.cells", cell_count,
                   f"an archive of at most {MAX_BYTES >> 20} MiB (this one would take {cell_count * per_cell >> 20} MiB)")
    return cell_count, descriptor_dim, param_dim, extra_fields


def _extra_fields(fail: _Fail, spec: object) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    expected = f"name -> [shape (at most 8 sizes in 0..{MAX_BYTES}), dtype of booleans or numbers]"
    if not isinstance(spec, dict):
        raise fail("grid.extra_fields", _kind(spec), expected)
    fields = {}
    for name, value in spec.items():
        key = f"grid.extra_fields.{name}"
        if not (isinstance(value, list) and len(value) == 2 and isinstance(value[0], list) and len(value[0]) <= 8
                and all(_is_int(size) and 0 <= size <= MAX_BYTES for size in value[0]) and isinstance(value[1], str)):
            raise fail(key, value, expected)
        try:
            dtype = np.dtype(value[1])
        except (TypeError, ValueError, SyntaxError):
            raise fail(key, value, expected) from None
        if dtype.kind not in "biuf":
            raise fail(key, value, expected)
        fields[name] = (tuple(value[0]), dtype)
    return fields


_KINDS = {"iu": "integers", "fiu": "numbers", "biuf": "booleans or numbers"}


def _array(fail: _Fail, arrays: Mapping[str, np.ndarray], key: str, kinds: str,
           shape: tuple[int | None, ...], finite: bool = False) -> np.ndarray:
    """``arrays[key]``, refused unless it holds ``kinds`` of values, has ``shape`` (None: any size) and,
    with ``finite``, no NaN or infinity."""
    value = arrays.get(key, MISSING)
    if value is MISSING:
        raise fail(key, MISSING, "an array")
    if value.dtype.kind not in kinds:
        raise fail(key, str(value.dtype), f"an array of {_KINDS[kinds]}")
    if value.ndim != len(shape) or any(want is not None and got != want for got, want in zip(value.shape, shape, strict=True)):
        raise fail(key, value.shape, "shape (" + ", ".join("any" if s is None else str(s) for s in shape) + ")")
    if finite and value.size and not np.all(np.isfinite(value)):
        row = int(np.flatnonzero(~np.isfinite(value.reshape(len(value), -1)).all(axis=1))[0])
        raise fail(key, f"NaN or infinity in row {row}", "finite values")
    return value


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an integer too large for a float
        return False


def _numbers(value: object, count: int) -> bool:
    """A list of ``count`` finite numbers."""
    return isinstance(value, list) and len(value) == count and all(_is_number(v) for v in value)


def _kind(value: object) -> object:
    """What to show of a value that has the wrong type: nothing, or its JSON type."""
    if value is MISSING:
        return MISSING
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(value), "a number")


_METADATA: dict[str, tuple[Callable[[Any], bool], str]] = {
    **{key: (lambda v: isinstance(v, str), "a string")
       for key in ("task", "robot", "controller", "model_hash", "performance")},
    **{key: (lambda v: _is_int(v) and v >= 0, "an integer >= 0")
       for key in ("evaluations", "target_evaluations", "batch_size", "initial", "invalid", "repertoire_version")},
    "seed": (_is_int, "an integer"),
    "qd_offset": (_is_number, "a finite number"),
    "duration": (lambda v: _is_number(v) and v > 0, "a positive number of seconds"),
    "complete": (lambda v: isinstance(v, bool), "true or false"),
    "descriptors": (lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v), "a list of names"),
}
"""The metadata the commands read, and what each must be when present (null stands for absent)."""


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
