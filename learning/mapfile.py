"""Map files: a versioned, self-describing npz holding a map's elites, its grid and its history.

One format serves finished maps and checkpoints: a checkpoint is a map that also carries the driver's
state (evaluation count, RNG state, batch sizes, operator), so ``--resume`` continues it bit for bit and
a finished map can be extended. Files are written atomically (temporary file, fsync, rename), so a run
killed at any moment leaves the previous version intact.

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
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from hal.errors import AdaptError
from learning.archive import Archive, Elites, from_definition

MAGIC = "adapt-robotics map"
FORMAT_VERSION = 1


class MapFileError(AdaptError):
    """A map file is missing, corrupt, truncated, or of a format this version cannot read."""

    hint = "rebuild it with `adapt map new`, or resume its run from a good checkpoint"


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
    path.parent.mkdir(parents=True, exist_ok=True)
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
