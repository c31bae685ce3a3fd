"""Batched episodes of a legged robot: N parameter vectors run at once, on one of two engines.

The robot is the hexapod (its 36- and 24-parameter controllers, ``CONTROLLERS``) or one imported from its own
model (``sim.import_robot``: the periodic controller of its legs, ``controllers.legged``; any number of feet).

``cpu`` (the default) runs them natively in parallel with ``mujoco.rollout``; ``warp`` runs them on MuJoCo
Warp (``sim.warp_engine``: a GPU, or Warp's CPU device). Controls are computed from the controller's
target trajectory on the HAL's tick schedule (``controllers.tick_schedule``: a command every 30 ms, held by
the servos), delayed as the robot's bus delays them (``SimModel.command_delays``), and the episodes start
from the settled start state with the same warm start as ``SimWorld``. Both engines hand the descriptors
the same ``Samples`` (the body's pose, speed and foot contacts at the end of each tick, and the contacts
that make an episode invalid), so they give the same ``EpisodeBatch``; how closely their physics agree
(float64 against float32) is measured by ``bench/bench_engines.py``. On the CPU engine every episode is
computed alone from the same inputs, so results are bit-identical whatever the batch size, the split into
chunks or the number of threads.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, fields
from typing import Any

import mujoco
import mujoco.rollout
import numpy as np

from controllers.episode import DEFAULT_PERIOD, Trajectory, tick_schedule
from controllers.hexapod import Hexapod24, Hexapod36, HexapodController
from sim.damage import DamageLike
from sim.descriptors import (
    FLY_AWAY_HEIGHT,
    alive,
    duty_factor,
    endpoint_index,
    orientation,
    planar_displacement,
    quat_relative,
    quat_to_rpy,
    upright,
)
from sim.imported import ImportedRobot
from sim.model import RobotLike, SimModel, build
from sim.physics import PhysicsSettings
from sim.reality_gap import GapLike, hold
from sim.warp_engine import Samples

ENGINES = ("cpu", "warp")

CONTROLLERS: dict[str, type[HexapodController]] = {"36": Hexapod36, "24": Hexapod24}
_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass
class EpisodeBatch:
    """Per-episode results (first axis N). Displacements are in the start heading's frame (x forward)."""

    forward: np.ndarray  # (N,) m along the walking axis after the episode
    displacement: np.ndarray  # (N, 2) final body (dx, dy), m
    yaw: np.ndarray  # (N,) final yaw relative to the start, rad in (-pi, pi]
    duty_factor: np.ndarray  # (N, legs) spec 3.1
    orientation: np.ndarray  # (N, 6) spec 3.2
    endpoint: np.ndarray  # (N, 2) body (dx, dy) at 3 s, spec 3.3
    endpoint_yaw: np.ndarray  # (N,) yaw at 3 s
    contacts: np.ndarray  # (N, legs, T) bool, foot contacts at the end of each 30-ms tick
    valid: np.ndarray  # (N,) bool: not "dead" (spec 3.1)

    def __len__(self) -> int:
        return len(self.forward)

    def __getitem__(self, index: int | slice | np.ndarray) -> EpisodeBatch:
        sel = np.arange(len(self))[index]
        sel = np.atleast_1d(sel)
        return EpisodeBatch(**{f.name: getattr(self, f.name)[sel] for f in fields(self)})

    @classmethod
    def concatenate(cls, batches: list[EpisodeBatch]) -> EpisodeBatch:
        return cls(**{f.name: np.concatenate([getattr(b, f.name) for b in batches]) for f in fields(cls)})

    @classmethod
    def from_trajectory(cls, trajectory: Trajectory, missing_legs: tuple[int, ...] = (),
                        fly_away_height: float = FLY_AWAY_HEIGHT) -> EpisodeBatch:
        """The same descriptors from an episode run through the HAL on a simulated robot (N = 1);
        ``fly_away_height`` is the robot's (``SimModel.fly_away_height``)."""
        s = trajectory.sensed
        poses = trajectory.poses
        k = endpoint_index(trajectory.timestamps)
        contacts = s["contacts"].T[None].astype(bool)
        present = np.ones(contacts.shape[1], dtype=bool)
        present[list(missing_legs)] = False
        return cls(
            forward=poses[-1:, 0], displacement=poses[-1:, :2], yaw=poses[-1:, 2],
            duty_factor=duty_factor(contacts, present), orientation=orientation(s["attitude"][None]),
            endpoint=poses[k:k + 1, :2], endpoint_yaw=poses[k:k + 1, 2], contacts=contacts,
            valid=alive(s["torso_touched"][-1:], s["legs_touched"][-1:], s["height"][None], s["upright"][None],
                        s["speed"][None], s["finite"].all()[None], fly_away_height),
        )


class BatchSimulator:
    """Evaluate many controllers of a legged robot at once: the hexapod's (``controller`` ``"36"`` or
    ``"24"``), or the periodic gait (``"periodic"``) of a robot imported from its model (``robot`` a
    ``sim.import_robot(...)``). Picklable: compiled objects are rebuilt lazily in the process that uses
    them, so it can be shipped to process pools and Dask workers.

    ``engine`` ``cpu``: ``nthread`` threads, ``chunk`` episodes per rollout call. ``warp``: ``device``
    (``cuda``, ``cuda:N`` or ``cpu``; default a GPU where Warp sees one) with ``worlds`` episodes per
    launch (default: as many as fit, up to 16,384 on a GPU; 256 on the CPU device)."""

    def __init__(self, robot: RobotLike = "hexapod", controller: str | None = None, duration: float = 5.0,
                 damage: DamageLike = None, reality_gap: GapLike = None,
                 nthread: int | None = None, period: float = DEFAULT_PERIOD, physics: PhysicsSettings | None = None,
                 chunk: int = 64, engine: str = "cpu", device: str | None = None, worlds: int | None = None):
        imported = isinstance(robot, ImportedRobot)
        if not imported and robot != "hexapod":
            raise ValueError("batched episodes are for legged robots (the hexapod, or one from sim.import_robot); "
                             "use sim.ArmKinematics for the arm")
        controller = str(controller if controller is not None else ("periodic" if imported else "36"))
        known = ("periodic",) if imported else tuple(CONTROLLERS)
        if controller not in known:
            raise ValueError(f"controller must be one of {', '.join(known)}, got {controller!r}")
        if imported:
            robot.gait  # noqa: B018 -- refuse a robot without legs now, not in a worker
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
        if engine == "cpu" and (device is not None or worlds is not None):
            raise ValueError("device and worlds are the warp engine's; the cpu engine takes nthread and chunk")
        self.robot = robot
        self.controller = controller
        self.duration = float(duration)
        self.damage = damage
        self.reality_gap = reality_gap
        self.nthread = nthread
        self.period = float(period)
        self.physics = physics
        self.chunk = int(chunk)
        self.engine = engine
        self.device = device
        self.worlds = worlds
        self._sim: SimModel | None = None
        self._runner: mujoco.rollout.Rollout | None = None
        self._datas: list[mujoco.MjData] = []
        self._warp: Any = None

    # --- pickling and lazy compilation -----------------------------------------------------------

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state.update(_sim=None, _runner=None, _datas=[], _warp=None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)

    @property
    def sim(self) -> SimModel:
        if self._sim is None:
            self._sim = build(self.robot, self.damage, self.reality_gap, self.physics)
            steps = self.period / self._sim.timestep
            if abs(steps - round(steps)) > 1e-9:
                raise ValueError(f"period {self.period} s is not a whole number of {self._sim.timestep} s steps")
        return self._sim

    @property
    def model_hash(self) -> str:
        """Short hash of the compiled model, damage, reality gap and episode settings (for map metadata)."""
        extra = f"{self.sim.model_hash}|{self.controller}|{self.duration}|{self.period}"
        return hashlib.sha256(extra.encode()).hexdigest()[:12]

    @property
    def gait(self) -> Any:
        """The controller family whose ``batch_trajectory`` gives the targets (a class for the hexapod)."""
        if isinstance(self.robot, ImportedRobot):
            return self.robot.gait
        return CONTROLLERS[self.controller]

    @property
    def n_params(self) -> int:
        return self.gait.n_params

    @property
    def feet(self) -> int:
        """How many feet the duty factors cover (6 on the hexapod)."""
        return len(self.robot.legs) if isinstance(self.robot, ImportedRobot) else len(self.sim.foot_sensor_adr)

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.sim.timestep))

    def _threads(self) -> int:
        return self.nthread if self.nthread is not None else (os.cpu_count() or 1)

    def _ensure_runner(self) -> None:
        if self._runner is None:
            n = self._threads()
            self._runner = mujoco.rollout.Rollout(nthread=n if n > 1 else 0)
            self._datas = [mujoco.MjData(self.sim.model) for _ in range(max(1, n))]

    def close(self) -> None:
        if self._runner is not None:
            self._runner.close()
        self._runner, self._datas, self._warp = None, [], None

    @property
    def warp(self) -> Any:
        """The ``sim.warp_engine.WarpEngine`` of the warp engine (built on first use)."""
        if self.engine != "warp":
            raise ValueError("this simulator runs the cpu engine")
        if self._warp is None:
            from sim.warp_engine import WarpEngine

            self._warp = WarpEngine(self.sim, self.sim.leg_sensor_adr, self.n_steps, self._sample_rows(),
                                    device=self.device, worlds=self.worlds)
        return self._warp

    @property
    def engine_info(self) -> dict[str, Any]:
        """Which engine runs the episodes, where, and on which MuJoCo (maps record it: a map continues bit for
        bit only on the MuJoCo it was started on)."""
        if self.engine == "cpu":
            return {"engine": "cpu", "threads": self._threads(), "mujoco": mujoco.__version__}
        return {"engine": "warp", "device": self.warp.device, "worlds": self.warp.worlds,
                "mujoco": mujoco.__version__, "mujoco_warp": self.warp.mjw.__version__}

    # --- controls --------------------------------------------------------------------------------

    def targets(self, params: np.ndarray) -> np.ndarray:
        """Joint targets (N, ticks, joints) on the tick schedule."""
        params = np.atleast_2d(np.asarray(params, dtype=float))
        if params.shape[1] != self.n_params:
            raise ValueError(f"expected params of shape (N, {self.n_params}), got {params.shape}")
        starts, _ = tick_schedule(self.duration, self.period)
        return self.gait.batch_trajectory(params, starts, self.sim.missing_legs)

    def controls(self, params: np.ndarray) -> np.ndarray:
        """Per-step actuator controls (N, steps, nu) of parameter rows (N, P)."""
        return self.controls_for(self.targets(params))

    def controls_for(self, targets: np.ndarray) -> np.ndarray:
        """Per-step actuator controls (N, steps, nu) for joint targets (N, ticks, joints) on the tick schedule
        (any targets, not only a controller's): each held for a tick, delayed by the bus."""
        return hold(*self._commands(targets))

    def _commands(self, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The commands (N, ticks, nu) in actuator order, and the command each physics step holds
        (steps,), -1 before the first has arrived. Actuators no joint of the robot's names (a model's own,
        on joints its description leaves out) get 0."""
        sim = self.sim
        # Column a of the commands is actuator a, which drives joint joint_of_actuator[a].
        driven = sim.present & (sim.actuator_id >= 0)
        joint_of_actuator = np.full(sim.model.nu, -1, dtype=int)
        joint_of_actuator[sim.actuator_id[driven]] = np.flatnonzero(driven)
        spt = int(round(self.period / sim.timestep))
        held = sim.command_delays().held(targets.shape[1], spt, self.n_steps)
        commands = targets[:, :, joint_of_actuator]
        commands[:, :, joint_of_actuator < 0] = 0.0
        return commands, held

    def _sample_rows(self) -> np.ndarray:
        """Physics steps after which the descriptors sample the episode: the end of every tick."""
        _, ends = tick_schedule(self.duration, self.period)
        return np.rint(ends / self.sim.timestep).astype(int) - 1  # step s's output holds the state after it

    # --- rollouts --------------------------------------------------------------------------------

    def rollout(self, controls: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Run precomputed controls (N, steps, nu) from the start state: (states, sensordata) per step."""
        sim = self.sim
        self._ensure_runner()
        n = controls.shape[0]
        nstate = mujoco.mj_stateSize(sim.model, _STATE)
        state = np.empty((n, self.n_steps, nstate))
        sensordata = np.empty((n, self.n_steps, sim.model.nsensordata))
        init = np.broadcast_to(sim.init_state, (n, nstate))
        warm = np.broadcast_to(sim.init_warmstart, (n, sim.model.nv))
        assert self._runner is not None
        self._runner.rollout([sim.model] * n, self._datas, init, controls, control_spec=mujoco.mjtState.mjSTATE_CTRL,
                             initial_warmstart=warm, state=state, sensordata=sensordata)
        return state, sensordata

    def evaluate(self, params: np.ndarray) -> EpisodeBatch:
        """Episodes for parameter rows (N, P) in [0, 1]."""
        params = np.atleast_2d(np.asarray(params, dtype=float))
        if self.engine == "warp":  # the engine splits the batch into chunks of the worlds it holds
            commands, held = self._commands(self.targets(params))
            return self.describe_samples(self.warp.run(commands, held))
        out = [self._evaluate_chunk(params[i: i + self.chunk]) for i in range(0, len(params), self.chunk)]
        return EpisodeBatch.concatenate(out)

    def _evaluate_chunk(self, params: np.ndarray) -> EpisodeBatch:
        state, sensordata = self.rollout(self.controls(params))
        return self.describe(state, sensordata)

    def describe(self, state: np.ndarray, sensordata: np.ndarray) -> EpisodeBatch:
        """Descriptors, performance and validity from CPU rollout outputs (N, steps, ...)."""
        sim = self.sim
        rows = self._sample_rows()
        nq = sim.model.nq
        root = 1 + sim.root_qpos_adr
        qvel = state[:, rows, 1 + nq: 1 + nq + sim.model.nv]
        feet = np.zeros((len(state), len(rows), len(sim.foot_sensor_adr)))
        present = sim.foot_sensor_adr >= 0
        feet[:, :, present] = sensordata[:, rows][:, :, sim.foot_sensor_adr[present]]
        return self.describe_samples(Samples(
            pose=state[:, rows, root: root + 7], speed=np.where(np.isfinite(qvel), np.abs(qvel), np.inf).max(axis=2),
            feet=feet, finite=np.isfinite(state[:, rows]).all(axis=(1, 2)),
            torso_touched=sensordata[:, :, sim.torso_sensor_adr].max(axis=1) > 0,
            legs_touched=sensordata[:, :, sim.leg_sensor_adr].max(axis=(1, 2), initial=0) > 0))

    def describe_samples(self, samples: Samples) -> EpisodeBatch:
        """Descriptors, performance and validity from the samples of either engine."""
        sim = self.sim
        n = len(samples.pose)
        _, ends = tick_schedule(self.duration, self.period)
        root = 1 + sim.root_qpos_adr
        q0 = sim.init_state[root + 3: root + 7]
        yaw0 = quat_to_rpy(q0)[2]
        pose = samples.pose
        disp = planar_displacement(sim.init_state[root: root + 3], np.full(n, yaw0), pose[:, :, :3])
        rpy = quat_to_rpy(quat_relative(np.broadcast_to(q0, (n, 4)), pose[:, :, 3:7]))
        present = sim.foot_sensor_adr >= 0
        contacts = np.moveaxis(samples.feet > 0, 2, 1) & present[None, :, None]
        k = endpoint_index(ends)
        return EpisodeBatch(
            forward=disp[:, -1, 0], displacement=disp[:, -1], yaw=rpy[:, -1, 2],
            duty_factor=duty_factor(contacts, present), orientation=orientation(rpy),
            endpoint=disp[:, k], endpoint_yaw=rpy[:, k, 2], contacts=contacts,
            valid=alive(samples.torso_touched, samples.legs_touched, pose[:, :, 2], upright(pose[:, :, 3:7]),
                        samples.speed, samples.finite, sim.fly_away_height),
        )
