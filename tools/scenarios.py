"""Scenarios: what belongs together for one kind of robot, registered in one place.

A ``Scenario`` names, for a robot kind, the task of an IT&E trial (its controller, score, prior and M-BOA
settings), the map tasks built on its simulator, its damage vocabulary, and how to get the robot:
simulated, emulated behind a serial port, or real from a description file. The commands and the bench
scripts ask the scenarios; the learning code below never knows which robot it is working for. A new
robot is one ``register(Scenario(...))``; a legged robot of a MuJoCo model and description of its own is
registered by ``import_scenario`` (its kind the description's, its maps ``KIND-duty``, ``KIND-orientation``,
``KIND-endpoint``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hal.errors import AdaptError, ConfigurationError
from hal.robot import Robot
from learning.archive import Elites
from learning.ite import Oracle
from learning.legged import TASKS as LEGGED_TASKS
from learning.legged import legged_task
from learning.mboa import ARM, HEXAPOD, DistanceToTarget
from learning.tasks import (
    ENDPOINT_SECONDS,
    ArmTask,
    HexapodDutyTask,
    HexapodEndpointTask,
    HexapodOrientationTask,
    MissingCapability,
    Task,
)
from learning.transferability import RobotEpisodes

Controller = Callable[[float], np.ndarray]
RobotFactory = Callable[[int], Robot]
Gap = int | str | None
"""A reality gap as the simulators take it: a seed, ``"SEED:SEVERITY"``, or None for the nominal model."""
RUN_SEED = "seed"
"""``reality_gap=RUN_SEED``: each run's simulated robot draws its reality gap from the run's own seed."""
BACKENDS = ("sim", "emulated", "hardware")


# --- the trial tasks ------------------------------------------------------------------------------


class Walk(Task):
    """Hexapod: forward displacement (m, along the start heading) after a 5-s episode of the 36-parameter gait,
    as the map measured it (``sim.BatchSimulator``'s ``forward``)."""

    name = "hexapod"
    config = HEXAPOD

    def __init__(self, duration: float = 5.0, period: float | None = None):
        self.duration = float(duration)
        self.period = self.period if period is None else float(period)

    def controller(self, params: np.ndarray) -> Controller:
        from controllers.hexapod import Hexapod36

        return Hexapod36(params)

    def check_robot(self, robot: Robot) -> None:
        if robot.odometry is None:
            raise MissingCapability(f"the {self.name} task measures the walked distance, and {robot.name} has no "
                                    "odometry", "give the robot an [odometry] section in its description, e.g. a "
                                    "marker seen by its [camera]")

    def score(self, trajectory: Any) -> float:
        """x of the final pose: the odometry is reset when the trial starts, so x is along the start heading."""
        poses = np.asarray(trajectory.poses, dtype=float)
        return float(poses[-1, 0]) if len(poses) and np.isfinite(poses[-1, 0]) else math.nan

    def prior(self, elites: Elites) -> np.ndarray:
        return elites.performance


class LeggedWalk(Walk):
    """A legged robot of its own model: the walk of ``Walk``, with the robot's periodic gait
    (``controllers.legged``) as the elites' controller."""

    def __init__(self, gait: Any, name: str, duration: float = 5.0, period: float | None = None):
        super().__init__(duration, period)
        self.gait = gait
        self.name = name

    def controller(self, params: np.ndarray) -> Controller:
        return self.gait(params)


class Reach(Task):
    """Arm: minus the distance (m) from the end effector to ``target`` at the end of a 3-s episode.

    The end effector is read from the odometry (a tracker of the end effector reporting its position in the
    arm's base frame, e.g. a marker seen by a fixed camera) or from what the robot senses
    (``robot.sense()["end_effector"]``, the simulator's reading). The arm map's descriptor is the intact
    end-effector position, so the prior is ``-|descriptor - target|``. 3 s lets the simulated arm settle
    on its posture; with a reality gap it keeps oscillating a little, which the arm's noise absorbs.
    """

    name = "arm"
    config = ARM

    def __init__(self, target: Sequence[float], duration: float = 3.0, period: float | None = None):
        self.target = np.asarray(target, dtype=float)
        self.duration = float(duration)
        self.period = self.period if period is None else float(period)

    def controller(self, params: np.ndarray) -> Controller:
        from controllers.arm import ArmPosture

        return ArmPosture(params)

    def check_robot(self, robot: Robot) -> None:
        if robot.odometry is None and "end_effector" not in robot.sense():
            raise MissingCapability(f"the {self.name} task needs the end effector's position, and {robot.name} "
                                    "reports none", "give the robot odometry that tracks the end effector, e.g. "
                                    "a marker seen by a fixed [camera]")

    def score(self, trajectory: Any) -> float:
        return -float(np.linalg.norm(end_effector(trajectory) - self.target))

    def prior(self, elites: Elites) -> np.ndarray:
        return -np.linalg.norm(elites.descriptors[:, :2] - self.target, axis=1)

    def outcome(self, trajectory: Any) -> np.ndarray:
        return end_effector(trajectory)

    def outcome_prior(self, elites: Elites) -> np.ndarray:
        return elites.descriptors[:, :2]

    def aggregator(self) -> Callable[[np.ndarray], np.ndarray]:
        return DistanceToTarget(tuple(float(v) for v in self.target))


def end_effector(trajectory: Any) -> np.ndarray:
    """Final end-effector (x, y) of an episode: the odometry's when it has one, else the sensed one (NaN:
    neither, e.g. a tracker that lost the marker)."""
    poses = np.asarray(trajectory.poses, dtype=float)
    if len(poses) and np.all(np.isfinite(poses[-1, :2])):
        return poses[-1, :2]
    sensed = trajectory.sensed.get("end_effector")
    if sensed is not None and len(sensed):
        return np.asarray(sensed, dtype=float)[-1, :2]
    return np.full(2, math.nan)


# --- scenarios ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Scenario:
    """Everything that belongs to one kind of robot.

    ``trial_task(metadata, target)`` is the IT&E task for a map with that metadata (its episode length);
    ``map_tasks`` build the map tasks on the simulator (called with no arguments for the cpu engine, with
    ``sim.BatchSimulator``'s ``engine``, ``device`` and ``worlds`` for another); ``simulated`` / ``emulated`` give the robot in
    simulation or behind a pty from ``(damage, reality_gap, seed)``; ``damage(text, legs)`` parses the
    robot's damage conditions; ``batch(damage, reality_gap, duration)`` is the batched simulator of the
    trial task's episodes (oracles); ``endpoint_simulator(duration, nthread, damage)`` and
    ``endpoint_controller`` are what TBR-Evolution and T-Resilience evolve and transfer.
    """

    kind: str
    trial_task: Callable[[Mapping[str, Any], Sequence[float] | None], Task]
    map_tasks: Mapping[str, Callable[..., Task]]
    simulated: Callable[[Any, Gap, int], Robot]
    emulated: Callable[[Any, Gap, int], Robot] | None = None
    damage: Callable[[str, Sequence[int]], Any] | None = None
    batch: Callable[[Any, Gap, float], Any] | None = None
    endpoint_simulator: Callable[[float, int | None, Any], Any] | None = None
    endpoint_controller: Callable[[np.ndarray], Controller] | None = None
    default_target: tuple[float, float] | None = None
    default_legs: Mapping[str, tuple[int, ...]] = field(default_factory=dict)
    """Legs a damage condition hits when none are named (the conditions the thesis' figures show)."""
    legs_of: Callable[[Any], Sequence[int]] = lambda damage: ()
    """The legs parsed damage hits (whether the legs were named apart or in the condition's string)."""
    imported: Any = None
    """The ``sim.ImportedRobot`` of a robot registered from its own model (``import_scenario``)."""

    def needs(self, what: str) -> Any:
        """The scenario's ``what`` (e.g. ``"batch"``), or a one-line error when this robot has none."""
        value = getattr(self, what)
        if value is None:
            raise AdaptError(f"the {self.kind} has no {what.replace('_', ' ')}",
                             f"robots with one: {', '.join(k for k, s in SCENARIOS.items() if getattr(s, what))}")
        return value


SCENARIOS: dict[str, Scenario] = {}


def register(scenario: Scenario) -> Scenario:
    """Add (or replace) a robot kind; its map tasks become known by name."""
    for name in scenario.map_tasks:
        owner = next((s.kind for s in SCENARIOS.values() if name in s.map_tasks and s.kind != scenario.kind), None)
        if owner is not None:
            raise ValueError(f"map task {name!r} already belongs to the {owner}")
    SCENARIOS[scenario.kind] = scenario
    return scenario


def scenario(kind: str) -> Scenario:
    if kind not in SCENARIOS:
        raise AdaptError(f"no robot kind {kind!r}", f"known kinds: {', '.join(SCENARIOS)}")
    return SCENARIOS[kind]


def map_task_names() -> list[str]:
    return [name for s in SCENARIOS.values() for name in s.map_tasks]


def task_scenario(name: str) -> Scenario:
    """The robot kind whose map task ``name`` is."""
    for s in SCENARIOS.values():
        if name in s.map_tasks:
            return s
    raise AdaptError(f"no map task {name!r}", f"known tasks: {', '.join(map_task_names())}")


def map_task(name: str, **engine: Any) -> Task:
    """The map task ``name`` on its robot's simulator; ``engine``: ``sim.BatchSimulator``'s engine keywords
    (``engine``, ``device``, ``worlds``; ``tools.common.engine_options`` gives them from the command line)."""
    build = task_scenario(name).map_tasks[name]
    return build() if engine.get("engine", "cpu") == "cpu" else build(**engine)


def trial_task(kind: str, metadata: Mapping[str, Any] | None = None, target: Sequence[float] | None = None,
               source: str = "map") -> Task:
    """The IT&E task of ``kind`` for a map with ``metadata`` (refused when the map is another robot's)."""
    metadata = metadata or {}
    built_for = metadata.get("robot")
    if built_for is not None and built_for != kind:
        hint = "recover the robot the map was built for"
        if built_for not in SCENARIOS:
            hint = f"the {built_for} of this map is a robot of its own model: give its --model FILE and --config ROBOT.toml"
        raise ConfigurationError(source, "metadata.robot", built_for, f"a map of the {kind}", hint)
    return scenario(kind).trial_task(metadata, target)


def robot_factory(kind: str, backend: str = "sim", damage: Any = None, reality_gap: Gap = RUN_SEED,
                  config: str | Path | None = None, port: str | None = None) -> RobotFactory:
    """``make(seed)`` for a backend. Simulated and emulated robots get ``damage`` and a reality gap (a seed,
    ``RUN_SEED`` for the run's own, None for the nominal model); hardware is what its description says."""
    if backend not in BACKENDS:
        raise AdaptError(f"no backend {backend!r}", f"one of {', '.join(BACKENDS)}")
    if backend == "hardware":
        if not config:
            raise AdaptError("a robot on hardware needs its description",
                             "give a robot description file, e.g. a copy of hal/descriptions/hexapod.toml")
        from hal.connect import open_robot

        return lambda seed: open_robot(config, port=port)
    s = scenario(kind)
    make = s.simulated if backend == "sim" else s.needs("emulated")

    def gap(seed: int) -> Gap:
        return seed if reality_gap == RUN_SEED else reality_gap  # type: ignore[return-value]

    return lambda seed: make(damage, gap(seed), seed)


def default_legs(kind: str, text: str | None) -> tuple[int, ...]:
    """The legs condition ``text`` hits when it names none (``C4`` -> the scenario's leg for C4; ``C4:2``
    and conditions without a default -> none)."""
    if not text or ":" in text:
        return ()
    return tuple(scenario(kind).default_legs.get(text.split(":")[0].upper(), ()))


def parse_damage(kind: str, text: str | None, legs: Sequence[int] = ()) -> Any:
    """The damage conditions ``text`` names for this robot (None for the intact robot)."""
    if not text:
        return None
    return scenario(kind).needs("damage")(text, legs)


def transfer_robot(kind: str, make: RobotFactory, backend: str, seed: int, duration: float) -> RobotEpisodes:
    """Transfers of endpoint controllers to the robot: one robot put back by its operator between
    episodes on hardware, a fresh one per episode in simulation."""
    controller = scenario(kind).needs("endpoint_controller")
    if backend == "hardware":
        return RobotEpisodes(make(seed), controller, duration=duration)
    return RobotEpisodes(lambda: make(seed), controller, duration=duration)


def batched_oracle(kind: str, elites: Elites, damage: Any, reality_gap: Gap, duration: float) -> Oracle:
    """Every elite measured on the damaged robot at once with the batched simulator (thesis: the oracle)."""
    simulator = scenario(kind).needs("batch")(damage, reality_gap, duration)
    try:
        return Oracle(np.asarray(simulator.evaluate(elites.params).forward, dtype=float))
    finally:
        simulator.close()


def reaches(kind: str) -> bool:
    """Whether the robot's trials reach for a target (the arm) rather than walk (the hexapod)."""
    return scenario(kind).default_target is not None


def damaged_outcomes(kind: str, elites: Elites, damage: Any, duration: float) -> np.ndarray:
    """What the damaged learning simulator gives for every elite: the hexapod's forward displacement (n,),
    the arm's end-effector position (n, 2) on its damaged kinematics."""
    if reaches(kind):
        import sim

        return np.asarray(sim.ArmKinematics(damage).evaluate(elites.params).endpoints, dtype=float)[:, :2]
    return batched_oracle(kind, elites, damage, None, duration).scores


def reach_targets(count: int, rng: np.random.Generator) -> np.ndarray:
    """Arm targets 0.2-0.55 m from the base, in the half-plane the arm faces (y > 0)."""
    radius = rng.uniform(0.2, 0.55, count)
    angle = rng.uniform(0.1 * np.pi, 0.9 * np.pi, count)
    return np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])


def select(elites: Elites, count: int, seed: int) -> tuple[Elites, np.ndarray]:
    """A seeded subset of ``count`` elites that keeps the map's best (all of them when ``count`` is 0)."""
    n = len(elites)
    if count <= 0 or count >= n:
        return elites, np.arange(n)
    best = int(np.argmax(elites.performance))
    others = np.setdiff1d(np.arange(n), [best])
    rows = np.sort(np.append(np.random.default_rng(seed).choice(others, count - 1, replace=False), best))
    return elites.subset(rows), rows


def worst_leg(params: np.ndarray, reality_gap: Gap, duration: float) -> int:
    """The hexapod leg whose removal shortens this gait's walk the most (six batched episodes)."""
    from hal.layouts import HEXAPOD_LEGS

    batch = scenario("hexapod").needs("batch")
    damage = scenario("hexapod").needs("damage")
    forward = []
    for leg in range(HEXAPOD_LEGS):
        simulator = batch(damage("C4", [leg]), reality_gap, duration)
        try:
            forward.append(float(simulator.evaluate(params[None]).forward[0]))
        finally:
            simulator.close()
    return int(np.argmin(forward))


# --- the shipped robots ---------------------------------------------------------------------------


def _sim_robot(kind: str) -> Callable[[Any, Gap, int], Robot]:
    def make(damage: Any, reality_gap: Gap, seed: int) -> Robot:
        import sim

        return sim.make_robot(kind, damage=damage, reality_gap=reality_gap, seed=seed)

    return make


def _emulated_robot(kind: str) -> Callable[[Any, Gap, int], Robot]:
    def make(damage: Any, reality_gap: Gap, seed: int) -> Robot:
        from sim.emulated import make_emulated_robot

        return make_emulated_robot(kind, damage=damage, reality_gap=reality_gap, seed=seed)

    return make


def _damage(kind: str) -> Callable[[str, Sequence[int]], Any]:
    def parse(text: str, legs: Sequence[int]) -> Any:
        from sim.damage import parse as parse_conditions

        return parse_conditions(text, legs=legs, robot=kind)

    return parse


def _hexapod_batch(controller: str, nthread: int | None = None) -> Callable[..., Any]:
    def make(damage: Any = None, reality_gap: Gap = None, duration: float = 5.0,
             threads: int | None = nthread, **engine: Any) -> Any:
        import sim

        return sim.BatchSimulator(robot="hexapod", controller=controller, duration=duration, damage=damage,
                                  reality_gap=reality_gap, nthread=threads, **engine)

    return make


def _hexapod_map_task(name: str) -> Callable[..., Task]:
    """On the cpu engine each simulator runs one thread: parallelism comes from the evaluator's workers,
    so that K workers use K cores and no more."""
    def build(**engine: Any) -> Task:  # nthread applies to the cpu engine only
        if name == "hexapod-endpoint":
            from controllers.episode import tick_schedule

            simulator = _hexapod_batch("24", 1)(duration=ENDPOINT_SECONDS, **engine)
            steps = len(tick_schedule(simulator.duration, simulator.period)[1])
            return HexapodEndpointTask(simulator, contact_steps=steps)
        simulator = _hexapod_batch("36", 1)(duration=5.0, **engine)
        return HexapodDutyTask(simulator) if name == "hexapod-duty" else HexapodOrientationTask(simulator)

    return build


def _arm_map(engine: str = "cpu", **_: Any) -> Task:
    import sim

    if engine != "cpu":
        raise AdaptError("the arm's map is built on its forward kinematics, which no physics engine runs",
                         "drop --engine")
    return ArmTask(sim.ArmKinematics())


def _hexapod_legs(damage: Any) -> list[int]:
    from sim.damage import damaged_legs

    return list(damaged_legs(damage or ()))


def _endpoint_controller(params: np.ndarray) -> Controller:
    from controllers.hexapod import Hexapod24

    return Hexapod24(params)


ARM_TARGET = (0.35, 0.35)
"""[choose] A point 0.49 m from the arm's base, inside its 0.62 m reach."""

register(Scenario(
    kind="hexapod",
    trial_task=lambda metadata, target: Walk(duration=float(metadata.get("duration") or 5.0)),
    map_tasks={name: _hexapod_map_task(name) for name in ("hexapod-duty", "hexapod-orientation", "hexapod-endpoint")},
    simulated=_sim_robot("hexapod"),
    emulated=_emulated_robot("hexapod"),
    damage=_damage("hexapod"),
    legs_of=_hexapod_legs,
    batch=lambda damage, reality_gap, duration: _hexapod_batch("36")(damage, reality_gap, duration),
    endpoint_simulator=lambda duration, nthread, damage: _hexapod_batch("24")(damage, None, duration, nthread),
    endpoint_controller=_endpoint_controller,
    default_legs={"C2": (0,), "C3": (0,), "C4": (0,), "C6": (0,), "C5": (0, 3)},
))

register(Scenario(
    kind="arm",
    trial_task=lambda metadata, target: Reach(ARM_TARGET if target is None else target),
    map_tasks={"arm": _arm_map},
    simulated=_sim_robot("arm"),
    emulated=_emulated_robot("arm"),
    damage=_damage("arm"),
    default_target=ARM_TARGET,
))


# --- a robot of its own model ----------------------------------------------------------------------


SHIPPED_KINDS = ("hexapod", "arm")


def import_scenario(model: str | Path | None, config: str | Path) -> Scenario:
    """Register the legged robot of a MuJoCo model (``model``: MJCF or URDF; None: the description's
    ``[model] file``) and its description ``config`` as the scenario of the description's kind: simulated
    robot, damage (``sim.damage.parse_model``), the three legged maps, batched oracles and the walk trials.
    ``ImportedRobot.notes`` says what the import adapted."""
    import sim

    robot = sim.import_robot(model, config)
    kind = robot.kind
    if kind in SHIPPED_KINDS:
        raise ConfigurationError(robot.description.source, "robot.kind", kind, "a kind of your robot's own",
                                 f"{kind} is the shipped robot's: write e.g. kind = \"quadruped\"")
    gait = robot.gait  # a robot without [[legs]] is refused here

    def simulated(damage: Any, reality_gap: Gap, seed: int) -> Robot:
        return sim.make_robot(robot, damage=damage, reality_gap=reality_gap, seed=seed)

    def batch(damage: Any, reality_gap: Gap, duration: float) -> Any:
        return sim.BatchSimulator(robot, duration=duration, damage=damage, reality_gap=reality_gap)

    return register(Scenario(
        kind=kind,
        trial_task=lambda metadata, target: LeggedWalk(gait, kind, duration=float(metadata.get("duration") or 5.0)),
        map_tasks={f"{kind}-{task}": _legged_map_task(robot, task) for task in LEGGED_TASKS},
        simulated=simulated,
        damage=lambda text, legs: sim.damage.parse_model(text, robot, legs),
        batch=batch,
        legs_of=_hexapod_legs,
        imported=robot,
    ))


def _legged_map_task(robot: Any, kind: str) -> Callable[..., Task]:
    """As the hexapod's: one thread per simulator on the cpu engine."""
    def build(**engine: Any) -> Task:
        import sim
        from controllers.episode import tick_schedule

        duration = ENDPOINT_SECONDS if kind == "endpoint" else 5.0
        simulator = sim.BatchSimulator(robot, duration=duration, nthread=1, **engine)
        steps = len(tick_schedule(duration, simulator.period)[1]) if kind == "endpoint" else None
        return legged_task(kind, simulator, robot.kind, steps)

    return build
