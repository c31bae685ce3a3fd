"""Batched hexapod episodes: N parameter vectors run natively in parallel with ``mujoco.rollout``.

Controls are precomputed from the controller's target trajectory on the HAL's tick schedule
(``controllers.tick_schedule``: a command every 30 ms, held by the servos), delayed as the robot's bus
delays them (``SimModel.command_delays``), and rolled out from the settled start state with the same
warm start as ``SimWorld``. Every episode is computed alone from the same inputs, so results are
bit-identical whatever the batch size, the split into chunks or the number of threads.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, fields

import mujoco
import mujoco.rollout
import numpy as np

from controllers.episode import DEFAULT_PERIOD, Trajectory, tick_schedule
from controllers.hexapod import Hexapod24, Hexapod36, HexapodController
from hal.layouts import HEXAPOD_LEGS
from sim import hexapod
from sim.damage import DamageLike
from sim.descriptors import (
    alive,
    duty_factor,
    endpoint_index,
    orientation,
    planar_displacement,
    quat_relative,
    quat_to_rpy,
    upright,
)
from sim.model import SimModel, build
from sim.physics import PhysicsSettings
from sim.reality_gap import GapLike

CONTROLLERS: dict[str, type[HexapodController]] = {"36": Hexapod36, "24": Hexapod24}
_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass
class EpisodeBatch:
    """Per-episode results (first axis N). Displacements are in the start heading's frame (x forward)."""

    forward: np.ndarray  # (N,) m along the walking axis after the episode
    displacement: np.ndarray  # (N, 2) final body (dx, dy), m
    yaw: np.ndarray  # (N,) final yaw relative to the start, rad in (-pi, pi]
    duty_factor: np.ndarray  # (N, 6) spec 3.1
    orientation: np.ndarray  # (N, 6) spec 3.2
    endpoint: np.ndarray  # (N, 2) body (dx, dy) at 3 s, spec 3.3
    endpoint_yaw: np.ndarray  # (N,) yaw at 3 s
    contacts: np.ndarray  # (N, 6, T) bool, foot contacts at the end of each 30-ms tick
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
    def from_trajectory(cls, trajectory: Trajectory, missing_legs: tuple[int, ...] = ()) -> EpisodeBatch:
        """The same descriptors from an episode run through the HAL on a simulated robot (N = 1)."""
        s = trajectory.sensed
        poses = trajectory.poses
        k = endpoint_index(trajectory.timestamps)
        present = np.ones(HEXAPOD_LEGS, dtype=bool)
        present[list(missing_legs)] = False
        contacts = s["contacts"].T[None].astype(bool)
        return cls(
            forward=poses[-1:, 0], displacement=poses[-1:, :2], yaw=poses[-1:, 2],
            duty_factor=duty_factor(contacts, present), orientation=orientation(s["attitude"][None]),
            endpoint=poses[k:k + 1, :2], endpoint_yaw=poses[k:k + 1, 2], contacts=contacts,
            valid=alive(s["torso_touched"][-1:], s["legs_touched"][-1:], s["height"][None], s["upright"][None],
                        s["speed"][None], s["finite"].all()[None]),
        )


class BatchSimulator:
    """Evaluate many hexapod controllers at once. Picklable: compiled objects are rebuilt lazily in the
    process that uses them, so it can be shipped to process pools and Dask workers."""

    def __init__(self, robot: str = "hexapod", controller: str = "36", duration: float = 5.0,
                 damage: DamageLike = None, reality_gap: GapLike = None,
                 nthread: int | None = None, period: float = DEFAULT_PERIOD, physics: PhysicsSettings | None = None,
                 chunk: int = 64):
        if robot != "hexapod":
            raise ValueError("batched episodes are for the hexapod; use sim.ArmKinematics for the arm")
        if str(controller) not in CONTROLLERS:
            raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {controller!r}")
        self.robot = robot
        self.controller = str(controller)
        self.duration = float(duration)
        self.damage = damage
        self.reality_gap = reality_gap
        self.nthread = nthread
        self.period = float(period)
        self.physics = physics
        self.chunk = int(chunk)
        self._sim: SimModel | None = None
        self._runner: mujoco.rollout.Rollout | None = None
        self._datas: list[mujoco.MjData] = []

    # --- pickling and lazy compilation -----------------------------------------------------------

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state.update(_sim=None, _runner=None, _datas=[])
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
    def n_params(self) -> int:
        return CONTROLLERS[self.controller].n_params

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
        self._runner, self._datas = None, []

    # --- controls --------------------------------------------------------------------------------

    def targets(self, params: np.ndarray) -> np.ndarray:
        """Joint targets (N, ticks, 18) on the tick schedule."""
        params = np.atleast_2d(np.asarray(params, dtype=float))
        if params.shape[1] != self.n_params:
            raise ValueError(f"expected params of shape (N, {self.n_params}), got {params.shape}")
        starts, _ = tick_schedule(self.duration, self.period)
        return CONTROLLERS[self.controller].batch_trajectory(params, starts, self.sim.missing_legs)

    def controls(self, params: np.ndarray) -> np.ndarray:
        """Per-step actuator controls (N, steps, nu) of parameter rows (N, P)."""
        return self.controls_for(self.targets(params))

    def controls_for(self, targets: np.ndarray) -> np.ndarray:
        """Per-step actuator controls (N, steps, nu) for joint targets (N, ticks, 18) on the tick schedule
        (any targets, not only a controller's): each held for a tick, delayed by the bus."""
        sim = self.sim
        spt = int(round(self.period / sim.timestep))
        # Column a of the controls is actuator a, which drives joint joint_of_actuator[a].
        joint_of_actuator = np.empty(sim.model.nu, dtype=int)
        joint_of_actuator[sim.actuator_id[sim.present]] = np.flatnonzero(sim.present)
        return sim.command_delays().controls(targets[:, :, joint_of_actuator], spt, self.n_steps)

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
        out = [self._evaluate_chunk(params[i: i + self.chunk]) for i in range(0, len(params), self.chunk)]
        return EpisodeBatch.concatenate(out)

    def _evaluate_chunk(self, params: np.ndarray) -> EpisodeBatch:
        state, sensordata = self.rollout(self.controls(params))
        return self.describe(state, sensordata)

    def describe(self, state: np.ndarray, sensordata: np.ndarray) -> EpisodeBatch:
        """Descriptors, performance and validity from rollout outputs (N, steps, ...)."""
        sim = self.sim
        _, ends = tick_schedule(self.duration, self.period)
        rows = np.rint(ends / sim.timestep).astype(int) - 1  # output row s holds the state after step s + 1
        nq = sim.model.nq
        qpos = state[:, rows, 1: 1 + nq]
        qvel = state[:, rows, 1 + nq: 1 + nq + sim.model.nv]
        q0 = sim.init_state[4:8]
        yaw0 = quat_to_rpy(q0)[2]
        disp = planar_displacement(sim.init_state[1:4], np.full(len(state), yaw0), qpos[:, :, :3])
        rpy = quat_to_rpy(quat_relative(np.broadcast_to(q0, (len(state), 4)), qpos[:, :, 3:7]))
        present = sim.foot_sensor_adr >= 0
        contacts = np.zeros((len(state), HEXAPOD_LEGS, len(rows)), dtype=bool)
        contacts[:, present] = np.moveaxis(sensordata[:, rows][:, :, sim.foot_sensor_adr[present]] > 0, 2, 1)
        finite = np.isfinite(state[:, rows]).all(axis=(1, 2))
        speeds = np.where(np.isfinite(qvel), np.abs(qvel), np.inf).max(axis=2)
        k = endpoint_index(ends)
        return EpisodeBatch(
            forward=disp[:, -1, 0], displacement=disp[:, -1], yaw=rpy[:, -1, 2],
            duty_factor=duty_factor(contacts, present), orientation=orientation(rpy),
            endpoint=disp[:, k], endpoint_yaw=rpy[:, k, 2], contacts=contacts,
            valid=alive(sensordata[:, :, sim.torso_sensor_adr].max(axis=1) > 0,
                        sensordata[:, :, hexapod.leg_contact_sensors(sim.model)].max(axis=(1, 2), initial=0) > 0,
                        qpos[:, :, 2], upright(qpos[:, :, 3:7]), speeds, finite),
        )
