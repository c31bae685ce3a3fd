"""The hexapod's three maps for a legged robot of any number of feet: duty factors (spec 3.1), body
orientation (spec 3.2) and 2-D endpoints (spec 3.3), with the hexapod's grids, performances, replacement
rule and variation, named after the robot (``ant-duty``...).

The simulator is a ``sim.BatchSimulator`` of an imported robot, or anything with its ``evaluate``,
``controller``, ``n_params``, ``feet``, ``model_hash``, ``damage``, ``duration`` and ``engine_info``: the
duty-factor grid has one dimension of 5 bins per foot, the parameters are the simulator's controller's.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from learning.archive import Archive, GridArchive, Replacement
from learning.tasks import HexapodDutyTask, HexapodEndpointTask, HexapodOrientationTask

TASKS = ("duty", "orientation", "endpoint")
"""The map tasks every legged robot gets, as ``{robot}-{task}``."""


class _Legged:
    """What a legged robot's map changes in the hexapod's: its name, robot, controller and feet."""

    kind = ""
    simulator: Any
    extra_fields: Any
    default_variation = "thesis"  # the operator comparison was made on the hexapod only

    def _setup(self, simulator: Any, robot: str) -> None:
        self.simulator = simulator
        self.robot = str(robot)
        self.controller = str(simulator.controller)
        self.param_dim = int(simulator.n_params)
        self.feet = int(simulator.feet)
        self.name = f"{self.robot}-{self.kind}"

    def metadata(self) -> dict[str, Any]:
        meta = super().metadata()  # type: ignore[misc]
        meta.update(robot=self.robot, feet=self.feet)
        return meta


class LeggedDutyTask(_Legged, HexapodDutyTask):
    """Spec 3.1 for any number of feet: one duty factor per foot in a 5^feet grid centred on {0, 0.25, ..., 1};
    performance the forward displacement; the thesis replacement rule."""

    kind = "duty"

    def __init__(self, simulator: Any, robot: str):
        self._setup(simulator, robot)
        self.descriptor_names = tuple(f"duty{leg}" for leg in range(self.feet))

    def archive(self) -> Archive:
        return GridArchive.centred([5] * self.feet, [0.0] * self.feet, [1.0] * self.feet, self.param_dim,
                                   extra_fields=self.extra_fields, replacement=Replacement.thesis())


class LeggedOrientationTask(_Legged, HexapodOrientationTask):
    """Spec 3.2: the body's orientation (six fractions, whatever the number of feet), the duty map's rest."""

    kind = "orientation"

    def __init__(self, simulator: Any, robot: str):
        self._setup(simulator, robot)


class LeggedEndpointTask(_Legged, HexapodEndpointTask):
    """Spec 3.3 with the robot's own controller; each elite keeps its final yaw and, with ``contact_steps``,
    its foot-contact matrix (feet x ticks)."""

    kind = "endpoint"

    def __init__(self, simulator: Any, robot: str, contact_steps: int | None = None):
        self._setup(simulator, robot)
        fields: dict[str, tuple[tuple[int, ...], Any]] = {"yaw": ((), np.float64)}
        if contact_steps:
            fields["contacts"] = ((self.feet, int(contact_steps)), np.bool_)
        self.extra_fields = fields


def legged_task(kind: str, simulator: Any, robot: str, contact_steps: int | None = None) -> Any:
    """The ``kind`` map (one of ``TASKS``) of a legged robot on ``simulator``."""
    if kind == "duty":
        return LeggedDutyTask(simulator, robot)
    if kind == "orientation":
        return LeggedOrientationTask(simulator, robot)
    if kind == "endpoint":
        return LeggedEndpointTask(simulator, robot, contact_steps)
    raise ValueError(f"legged map tasks are {', '.join(TASKS)}, got {kind!r}")
