"""Tasks: what MAP-Elites maps. A task turns parameter vectors into descriptors and performances.

The algorithms see only the :class:`Task` protocol, never the simulator: the four map tasks of the
thesis wrap a simulator object handed to them (the ``tools`` layer builds it), so the same code runs on
a fake in the tests and on MuJoCo in production. A task is picklable, so process pools and Dask workers
can each hold a copy and evaluate chunks of a batch.

The endpoint quality of the thesis (minus the orientation error, section 3.2.2.3) lives here too,
because the endpoint map and TBR-Evolution score behaviours with it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from controllers.episode import DEFAULT_PERIOD
from hal.errors import AdaptError, ConfigurationError
from learning.archive import Archive, ExtraFields, GridArchive, Replacement
from learning.mboa import MBOAConfig
from learning.variation import DiscreteResample, PolynomialMutation, Variation


@dataclass
class Evaluation:
    """Outcome of a batch: row i describes the i-th parameter vector.

    ``valid`` False marks a dead run (never archived). ``extras`` holds per-candidate fields an archive
    may store next to the elite (e.g. the final yaw). ``seconds`` is the time spent evaluating (in the
    worker), which separates simulation time from framework overhead.
    """

    descriptors: np.ndarray
    performance: np.ndarray
    valid: np.ndarray
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    seconds: float = 0.0

    def __len__(self) -> int:
        return len(self.performance)

    @classmethod
    def concat(cls, parts: Sequence[Evaluation]) -> Evaluation:
        """Join the evaluations of consecutive chunks of one batch, in order."""
        first = parts[0]
        return cls(descriptors=np.concatenate([p.descriptors for p in parts]),
                   performance=np.concatenate([p.performance for p in parts]),
                   valid=np.concatenate([p.valid for p in parts]),
                   extras={k: np.concatenate([p.extras[k] for p in parts]) for k in first.extras},
                   seconds=float(sum(p.seconds for p in parts)))


ENDPOINT_SECONDS = 3.0
"""The endpoint of a controller is read after 3 s (thesis 3.2.2.2): the endpoint map, TBR-Evolution and
T-Resilience all use it."""


class MissingCapability(AdaptError):
    """A task asked for something it does not do (a map of a trial-only task, trials of a map-only one)."""


class Task:
    """What the robot should do: the behaviours (a controller of parameters), how an episode is scored,
    and the map those behaviours fill.

    Two halves, each declared by the methods a task implements: a **map** task evaluates batches of
    parameters in simulation (``evaluate``) into descriptors and performance and says which archive and
    variation operator its map uses; a **trial** task runs one elite's controller on a ``hal.Robot`` for
    ``duration`` s (a command every ``period`` s) and scores what the robot measured, with the map's prior
    and the M-BOA settings ``config`` (IT&E). A task may do both. Asking a task for a half it lacks raises
    ``MissingCapability`` naming the task.
    """

    name: str = ""
    param_dim: int = 0
    descriptor_names: tuple[str, ...] = ()
    performance_name: str = "performance"
    qd_offset: float = 0.0
    """A lower bound on performance: the QD-score sums performance - qd_offset (spec 3.5)."""
    initial_batch: int = 400
    """How many random individuals start a run."""
    batch_size: int = 400
    extra_fields: ExtraFields = {}
    duration: float = 5.0
    """Seconds of one episode."""
    period: float = DEFAULT_PERIOD
    """Seconds between two commands."""
    config: MBOAConfig | None = None
    """The M-BOA settings of this task's trials (IT&E)."""

    def _missing(self, what: str) -> MissingCapability:
        return MissingCapability(f"the {self.name or type(self).__name__} task {what}",
                                 "use a task that does (see tools.scenarios for the tasks of each robot)")

    # --- map half -----------------------------------------------------------------------------

    def evaluate(self, params: np.ndarray) -> Evaluation:
        """Evaluate a batch (N, param_dim); deterministic per parameter vector."""
        raise self._missing("builds no map")

    def archive(self) -> Archive:
        """An empty archive of this task's map."""
        raise self._missing("builds no map")

    default_variation: str = "thesis"
    """The operator a new map of this task uses unless told (one of ``learning.variation.CHOICES``):
    the thesis' own, unless a measured comparison at equal budget found a better one."""

    default_variation_settings: dict[str, dict[str, Any]] = {}
    """By operator name: the settings ``default_variation`` gets in a new map of this task unless ``--variation``
    names an operator (none: the operator's own defaults), so that a task that inherits them but defaults to
    another operator does not pass them on; only a measured comparison changes them."""

    def variation(self) -> Variation:
        """The thesis' variation operator of this task's map (its range is the parameters')."""
        raise self._missing("builds no map")

    def metadata(self) -> dict[str, Any]:
        """What a map file records about the task (name, robot, controller, model hash...)."""
        return {"task": self.name, "descriptors": list(self.descriptor_names),
                "performance": self.performance_name, "qd_offset": self.qd_offset}

    # --- trial half ---------------------------------------------------------------------------

    def controller(self, params: np.ndarray) -> Callable[[float], np.ndarray]:
        """The open-loop controller of an elite."""
        raise self._missing("runs no trials")

    def score(self, trajectory: Any) -> float:
        """Score of an episode (a ``controllers.Trajectory``: ``poses`` from the odometry, ``sensed``); NaN
        when nothing was measured."""
        raise self._missing("runs no trials")

    def prior(self, elites: Any) -> np.ndarray:
        """What the map predicts each elite scores on the intact robot (the M-BOA prior mean)."""
        raise self._missing("has no prior from a map")

    def outcome(self, trajectory: Any) -> np.ndarray | None:
        """The state a state-based model learns (spec 7.1); ``None`` for tasks that model the score only."""
        return None

    def outcome_prior(self, elites: Any) -> np.ndarray | None:
        """The map's prediction of that state per elite (``None``: no state model)."""
        return None

    def aggregator(self) -> Callable[[np.ndarray], np.ndarray]:
        """State -> score, consistent with ``score``."""
        raise self._missing("has no state model")

    def check_robot(self, robot: Any) -> None:
        """Refuse a robot that cannot measure what ``score`` reads (e.g. no odometry), before any trial."""

    def check_map(self, elites: Any, source: str = "map") -> None:
        """Refuse a map this task cannot recover with (empty, or with elites its controller does not take:
        another controller's map, parameters out of range) before a robot is built, not mid-recovery."""
        if len(elites) == 0:
            raise ConfigurationError(source, "cells", 0, "at least one elite", "use a map with elites")
        for row, params in enumerate(elites.params):
            try:
                self.controller(params)
            except ValueError as exc:
                raise ConfigurationError(source, f"params[{row}]",
                                         f"{params.size} values in [{params.min():.4g}, {params.max():.4g}]",
                                         f"what the {self.name} controller takes ({exc})",
                                         "use a map built for this robot's controller") from None


# --- the thesis quality of an endpoint ---------------------------------------------------------------


def desired_yaw(endpoints: np.ndarray) -> np.ndarray:
    """Heading at the endpoint of the circle through the start, centred on the lateral axis (x forward,
    y left), that reaches it: twice the endpoint's bearing (inscribed angle), 0 for straight lines."""
    endpoints = np.asarray(endpoints, dtype=float)
    return 2.0 * np.arctan2(endpoints[..., 1], endpoints[..., 0])


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles into [-pi, pi)."""
    return (np.asarray(angle, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def orientation_error(endpoints: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """|theta| = |alpha - beta| in radians, in [0, pi] (thesis section 3.2.2.3, Fig. 3.3B): alpha the
    final yaw relative to the start, beta the tangent of the circular trajectory at the endpoint."""
    return np.abs(wrap_angle(np.asarray(yaw, dtype=float) - desired_yaw(endpoints)))


def endpoint_quality(endpoints: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """The thesis quality score: minus the orientation error (radians)."""
    return -orientation_error(endpoints, yaw)


# --- the simulator contracts the map tasks wrap -------------------------------------------------------


class EpisodeSimulator(Protocol):
    """The batched simulator of a legged robot (``sim.BatchSimulator``): its ``evaluate`` returns arrays
    ``forward (N,)``, ``duty_factor (N, legs)`` (6 for the hexapod), ``orientation (N, 6)``, ``endpoint (N, 2)``
    (3 s), ``endpoint_yaw (N,)``, ``contacts (N, legs, T)``, ``valid (N,)``. ``controller`` names the controller it
    runs, ``model_hash`` the compiled model (maps record it, and refuse to resume on another),
    ``engine_info`` which engine runs the episodes and where (``{"engine": "cpu", ...}``; maps record it)."""

    controller: str
    model_hash: str
    damage: Any
    duration: float
    engine_info: dict[str, Any]

    def evaluate(self, params: np.ndarray) -> Any: ...


class ArmSimulator(Protocol):
    """The arm's forward kinematics: ``evaluate(params (N, 8))`` gives the end-effector (N, 2)."""

    model_hash: str
    damage: Any

    def evaluate(self, params: np.ndarray) -> Any: ...


class _HexapodTask(Task):
    """Shared by the three hexapod maps: the simulator, its controller, and the metadata."""

    controller = "36"

    def __init__(self, simulator: EpisodeSimulator):
        found = str(simulator.controller)
        if found != self.controller:
            raise ValueError(f"{self.name} needs the {self.controller}-parameter controller, "
                             f"the simulator runs the {found}-parameter one")
        self.simulator = simulator
        self.param_dim = int(self.controller)

    def metadata(self) -> dict[str, Any]:
        meta = super().metadata()
        meta.update(robot="hexapod", controller=self.controller, model_hash=str(self.simulator.model_hash),
                    damage=_plain(self.simulator.damage), duration=self.simulator.duration,
                    engine=dict(self.simulator.engine_info))
        return meta

    def variation(self) -> Variation:
        return DiscreteResample()


class HexapodDutyTask(_HexapodTask):
    """The map of IT&E (spec 3.1): per-leg duty factor (rounded to 0.01) in a 5^6 grid centred on
    {0, 0.25, ..., 1}; performance the forward displacement in 5 s; the thesis replacement rule."""

    name = "hexapod-duty"
    descriptor_names = tuple(f"duty{leg}" for leg in range(6))
    performance_name = "forward displacement (m)"
    qd_offset = -3.0
    """Metres: no valid 5-s gait moves backwards that far (the fastest forward ones reach about 2.3)."""
    initial_batch = 200
    batch_size = 400
    default_variation = "cmame"
    """CMA-ME's emitters beat Iso+LineDD, which beat the thesis' operator, on coverage and QD-score over 5 seeds
    at 15,000 evaluations (docs/protocol/report.md); ``--variation thesis`` builds the thesis' maps."""
    default_variation_settings = {"cmame": {"sigma0": 0.2, "optimizing": 2}}
    """At 100,200 evaluations these maps' best elites walk further than the default CMA-ME's, with coverage not
    detectably different, and IT&E adapts further from them on C1-C6 than from CMA-ME's or the thesis'
    operator's maps of the same budget (docs/protocol-tuned/report.md). ``optimizing 2`` without the wider step
    adapts further still on every condition but C5 (two legs lost), where its maps hold fewer good gaits and IT&E
    walks less far than from either CMA-ME's (the same page); ``--variation cmame`` alone builds CMA-ME with its
    own defaults."""

    def _descriptors(self, episodes: Any) -> np.ndarray:
        return np.round(np.asarray(episodes.duty_factor, dtype=float), 2)

    def evaluate(self, params: np.ndarray) -> Evaluation:
        episodes = self.simulator.evaluate(np.asarray(params, dtype=float))
        return Evaluation(descriptors=self._descriptors(episodes),
                          performance=np.asarray(episodes.forward, dtype=float),
                          valid=np.asarray(episodes.valid, dtype=bool))

    def archive(self) -> Archive:
        return GridArchive.centred([5] * 6, [0.0] * 6, [1.0] * 6, self.param_dim,
                                   extra_fields=self.extra_fields, replacement=Replacement.thesis())


class HexapodOrientationTask(HexapodDutyTask):
    """Body-orientation map (spec 3.2): fractions of time roll, pitch, yaw exceed +-0.005 pi, 5 bins
    each; same performance, grid and rule as the duty-factor map."""

    name = "hexapod-orientation"
    descriptor_names = ("roll+", "roll-", "pitch+", "pitch-", "yaw+", "yaw-")
    default_variation = "cmame"
    """With the duty map's settings (sigma0 0.2, optimizing 2), inherited: at 15,000 evaluations, 4 seeds each,
    its orientation maps fill more cells with further best elites than the thesis' operator's, and IT&E walks
    further from them on C1 and C3 (docs/protocol-orientation/report.md); ``--variation thesis`` builds the
    thesis' maps."""

    def _descriptors(self, episodes: Any) -> np.ndarray:
        return np.round(np.asarray(episodes.orientation, dtype=float), 2)


class HexapodEndpointTask(_HexapodTask):
    """2-D endpoint map (spec 3.3): body displacement after 3 s in 51 x 35 cells over 2 m x 1.4 m
    around the start; performance minus the orientation error (rad); the 24-parameter controller.
    Each elite keeps its final yaw (for the orientation arrows) and, with ``contacts``, its
    foot-contact matrix (the descriptor TBR-Evolution's transferability model reads)."""

    name = "hexapod-endpoint"
    controller = "24"
    descriptor_names = ("x", "y")
    performance_name = "minus orientation error (rad)"
    qd_offset = -np.pi
    initial_batch = 200
    batch_size = 400
    bins = (51, 35)
    low = (-1.0, -0.7)
    high = (1.0, 0.7)

    def __init__(self, simulator: EpisodeSimulator, contact_steps: int | None = None):
        super().__init__(simulator)
        fields: dict[str, tuple[tuple[int, ...], Any]] = {"yaw": ((), np.float64)}
        if contact_steps:
            fields["contacts"] = ((6, int(contact_steps)), np.bool_)
        self.extra_fields = fields

    def evaluate(self, params: np.ndarray) -> Evaluation:
        episodes = self.simulator.evaluate(np.asarray(params, dtype=float))
        endpoint = np.asarray(episodes.endpoint, dtype=float)
        yaw = np.asarray(episodes.endpoint_yaw, dtype=float)
        extras = {"yaw": yaw}
        if "contacts" in self.extra_fields:
            extras["contacts"] = np.asarray(episodes.contacts, dtype=bool)
        return Evaluation(descriptors=endpoint, performance=endpoint_quality(endpoint, yaw),
                          valid=np.asarray(episodes.valid, dtype=bool), extras=extras)

    def archive(self) -> Archive:
        return GridArchive(self.bins, self.low, self.high, self.param_dim, extra_fields=self.extra_fields)

    def variation(self) -> Variation:
        """[choose] The thesis does not name this map's operator: polynomial mutation (eta 10) of one
        gene in 24 on average, the arm map's operator scaled to the longer genome."""
        return PolynomialMutation(eta=10.0, rate=1.0 / self.param_dim)


class ArmTask(Task):
    """Arm map (spec 3.4): end-effector (x, y); performance minus the variance of the 8 normalised joint
    angles (smooth postures); polynomial mutation eta 10, rate 1/8; 400 random first.

    Grid [choose]: ``bins`` x ``bins`` cells over [-0.7, 0.7]^2 (default 100: 1.4-cm cells, finer than
    the 5-cm success radius of the arm experiments at a fraction of the 200 x 200 map's size)."""

    name = "arm"
    param_dim = 8
    descriptor_names = ("x", "y")
    performance_name = "minus joint-angle variance"
    qd_offset = -0.25
    """The variance of numbers in [0, 1] is at most 1/4."""
    initial_batch = 400
    batch_size = 400

    def __init__(self, kinematics: ArmSimulator, bins: int = 100, extent: float = 0.7):
        self.kinematics = kinematics
        self.bins = int(bins)
        self.extent = float(extent)

    def evaluate(self, params: np.ndarray) -> Evaluation:
        params = np.asarray(params, dtype=float)
        endpoints = _arm_endpoints(self.kinematics.evaluate(params))
        return Evaluation(descriptors=endpoints, performance=-np.var(params, axis=1),
                          valid=np.isfinite(endpoints).all(axis=1))

    def archive(self) -> Archive:
        return GridArchive([self.bins] * 2, [-self.extent] * 2, [self.extent] * 2, self.param_dim)

    def variation(self) -> Variation:
        return PolynomialMutation(eta=10.0, rate=1.0 / 8.0)

    def metadata(self) -> dict[str, Any]:
        meta = super().metadata()
        meta.update(robot="arm", controller="arm-8", model_hash=str(self.kinematics.model_hash),
                    damage=_plain(self.kinematics.damage))
        return meta


def _arm_endpoints(result: Any) -> np.ndarray:
    """The end-effector positions, whether the kinematics returns them alone, first in a tuple, or as
    an ``endpoints`` attribute."""
    if isinstance(result, tuple):
        result = result[0]
    result = getattr(result, "endpoints", result)
    return np.asarray(result, dtype=float).reshape(-1, 2)


def _plain(value: Any) -> Any:
    """A JSON-able rendering of a damage or similar description."""
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return str(value)
