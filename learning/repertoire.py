"""The repertoire file: a behavioural repertoire as a map file (``learning.mapfile``), so repertoires from
TBR-Evolution, from the per-target controls and MAP-Elites endpoint maps are read, plotted and tested alike."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hal.errors import ConfigurationError
from learning import mapfile
from learning.archive import CVTArchive, Elites
from learning.metrics import mean_orientation_error, sparseness
from learning.tasks import endpoint_quality, orientation_error

REPERTOIRE_KIND = "repertoire"
REPERTOIRE_VERSION = 1
"""Version of the repertoire conventions inside the map-file format (metadata ``repertoire_version``)."""


@dataclass
class Repertoire:
    """The product of a run: controllers with their simulated endpoint, yaw, quality and predicted T^."""

    params: np.ndarray  # (N, P)
    endpoints: np.ndarray  # (N, 2) simulated, m
    yaw: np.ndarray  # (N,) simulated final heading, rad
    transferability: np.ndarray  # (N,) predicted T^ = -distance (m); 0 everywhere without a robot
    transfers: dict[str, np.ndarray] = field(default_factory=dict)  # params, simulated, measured, score, generation
    metadata: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.params)

    @property
    def quality(self) -> np.ndarray:
        return endpoint_quality(self.endpoints, self.yaw)

    @property
    def orientation_error(self) -> np.ndarray:
        return orientation_error(self.endpoints, self.yaw)

    def save(self, path: str | Path) -> Path:
        """Write a map file (``learning.mapfile``, atomic): one Voronoi cell per controller, centred on
        its endpoint; extras ``yaw`` and ``transferability``; the transfers in the metadata."""
        n = len(self)
        centroids = self.endpoints if n else np.zeros((1, 2))
        archive = CVTArchive(centroids, self.params.shape[1] if self.params.ndim == 2 else 24,
                             extra_fields={"yaw": ((), np.float64), "transferability": ((), np.float64)})
        archive.restore(Elites(self.endpoints, self.quality, self.params,
                               extras={"yaw": self.yaw, "transferability": self.transferability}))
        meta = {**self.metadata, "kind": REPERTOIRE_KIND, "repertoire_version": REPERTOIRE_VERSION,
                "task": "hexapod-endpoint", "descriptors": ["x", "y"], "seed": self.metadata.get("seed"),
                "performance": "minus orientation error (rad)", "qd_offset": -math.pi,
                "transfers": {k: np.asarray(v).tolist() for k, v in self.transfers.items()}}
        return mapfile.save(path, archive, meta)

    @classmethod
    def load(cls, path: str | Path) -> Repertoire:
        """Read a repertoire, or any endpoint map with a ``yaw`` extra (a MAP-Elites endpoint map)."""
        m = mapfile.load(path)
        return cls.from_map(m, str(path))

    @classmethod
    def from_map(cls, m: mapfile.Map, source: str = "map") -> Repertoire:
        if m.descriptors.shape[1:] != (2,) or "yaw" not in m.extras:
            raise ConfigurationError(source, "descriptors", m.grid.get("kind"),
                                     "a repertoire or an endpoint map (2-D descriptors with a yaw extra)",
                                     "build one with `adapt tbr` or the hexapod-endpoint map task")
        meta = dict(m.metadata)
        if int(meta.get("repertoire_version", 0)) > REPERTOIRE_VERSION:
            raise ConfigurationError(source, "repertoire_version", meta.get("repertoire_version"),
                                     f"version <= {REPERTOIRE_VERSION}", "upgrade adapt-robotics")
        transfers = {k: np.asarray(v) for k, v in (meta.pop("transfers", None) or {}).items()}
        t = m.extras.get("transferability", np.zeros(len(m)))
        return cls(m.params, m.descriptors, m.extras["yaw"], t, transfers, meta)

    def summary(self) -> dict[str, Any]:
        """Counts and the thesis measures of a repertoire."""
        n_transfers = len(self.transfers.get("score", []))
        good = int(np.sum(self.transferability > -0.15)) if n_transfers else None
        return {
            "controllers": len(self),
            "sparseness_cm": 100 * sparseness(self.endpoints),
            "orientation_error_deg": mean_orientation_error(self.endpoints, self.yaw),
            "transfers": n_transfers,
            "predicted_within_15cm": good,
            "transfers_per_controller": (n_transfers / good) if good else None,
        }
