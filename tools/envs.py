"""Gymnasium environments over any ``hal.Robot``, so that reinforcement-learning and black-box libraries can
drive the robots without knowing the HAL.

``RobotEnv`` steps one control tick at a time: the action is the joint targets, sent through the robot's
own ``write_positions`` (joint limits, rate limit, refusal after ``stop()``), so a real robot keeps every
safety rule. ``EpisodeEnv`` runs one whole trial per step (``controllers.run_trial``) from controller
parameters in [0, 1], and ``BatchEpisodeEnv`` evaluates N parameter vectors per step on the batched
simulators. Registered ids (``gymnasium.make`` after ``import tools.envs``, or with the module named:
``gymnasium.make("tools.envs:adapt/Hexapod-v0")``)::

    adapt/Hexapod-v0, adapt/Arm-v0                  RobotEnv on sim.make_robot(...) (its keywords pass through)
    adapt/HexapodEpisode-v0, adapt/ArmEpisode-v0    EpisodeEnv; gymnasium.make_vec(..., vectorization_mode=
                                                    "vector_entry_point") gives the BatchEpisodeEnv
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import ExitStack, contextmanager, suppress
from typing import Any

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
    from gymnasium.vector import AutoresetMode, VectorEnv
    from gymnasium.vector.utils import batch_space
except ImportError as exc:  # pragma: no cover - exercised by the test that hides gymnasium
    raise ImportError("tools.envs needs gymnasium: pip install -e '.[gym]'") from exc

from controllers.arm import ArmPosture
from controllers.episode import Trajectory, hold_pose, run_trial, tick_schedule
from controllers.hexapod import Hexapod36
from hal.robot import Robot
from learning.tasks import Task
from tools.scenarios import Walk, scenario

RobotLike = Robot | Callable[[int], Robot]
"""A robot, or ``make(seed)`` building one (``tools.scenarios.robot_factory``): then a seeded reset builds a
fresh robot, so that the seed fixes its sensor noise."""
N_PARAMS = {"hexapod": Hexapod36.n_params, "arm": ArmPosture.n_params}
"""Parameters of each shipped robot's trial controller (the 36-parameter gait, the arm's posture)."""


def task_of(kind: str, duration: float | None = None, target: Sequence[float] | None = None) -> Task:
    """The scenario's trial task (``Walk``, ``Reach``), its episode ``duration`` s where given."""
    task = scenario(kind).trial_task({}, target)
    if duration is not None:
        task.duration = float(duration)
    return task


def snapshot(robot: Robot, t: float, positions: np.ndarray, command: np.ndarray) -> Trajectory:
    """One tick's readings as a one-row ``Trajectory``: the form a task scores."""
    pose = np.full(3, np.nan)
    if robot.odometry is not None:
        p = robot.pose()
        pose = np.array([p.x, p.y, p.yaw])
    sensed = {key: np.asarray(value)[None] for key, value in robot.sense().items()}
    return Trajectory(np.array([t]), pose[None], np.asarray(positions, dtype=float)[None],
                      np.asarray(command, dtype=float)[None], sensed)


def outcome(task: Task, trajectory: Trajectory) -> np.ndarray:
    """Where an episode ended: the task's measured state (the arm's end effector), else the final pose."""
    state = task.outcome(trajectory)
    return np.array(trajectory.final_pose if state is None else state, dtype=float)


def _unbounded(size: int) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, (size,), np.float64)


class _OnRobot(gymnasium.Env):
    """What both single-robot environments share: owning the robot as ``with robot:`` would (SIGTERM acts as
    Ctrl-C, torque off on close), putting it back at its start, and torque off on any failure."""

    def __init__(self, robot: RobotLike, task: Task, settle: float, neutral: np.ndarray | None):
        self._make = None if isinstance(robot, Robot) else robot
        self._stack = ExitStack()
        self.robot = self._own(robot if self._make is None else self._make(0))
        with self._or_close():
            task.check_robot(self.robot)
        self.task = task
        self.settle = float(settle)
        n = len(self.robot.joint_names)
        self.neutral = np.zeros(n) if neutral is None else np.asarray(neutral, dtype=float)

    def _own(self, robot: Robot) -> Robot:
        self._stack.close()
        self._stack = ExitStack()
        return self._stack.enter_context(robot)

    @contextmanager
    def _or_close(self) -> Iterator[None]:
        """A construction that fails releases the robot (torque off, signal handlers restored)."""
        try:
            yield
        except BaseException:
            self.close()
            raise

    @property
    def _resettable(self) -> bool:
        """A simulated robot goes back to its start state by itself (``SimRobot.reset``)."""
        return callable(getattr(self.robot, "reset", None))

    @contextmanager
    def _safely(self) -> Iterator[None]:
        """Any exception (Ctrl-C included) leaves the servos limp, as ``with robot:`` does."""
        try:
            yield
        except BaseException:
            with suppress(Exception):  # the first failure is the one worth raising
                self.robot.stop()
            raise

    def _put_back(self, seed: int | None, settle: float) -> None:
        """A simulated robot back at its start state (a fresh one when seeded); any other robot enabled,
        held at the neutral pose for ``settle`` s and its odometry re-zeroed."""
        if seed is not None and self._make is not None:
            self.robot = self._own(self._make(seed))
        if self._resettable:
            self.robot.reset()  # type: ignore[attr-defined]
            return
        self.robot.enable()
        hold_pose(self.robot, self.neutral, settle, self.task.period)
        if self.robot.odometry is not None:
            self.robot.odometry.reset()

    def close(self) -> None:
        """Torque off and release the robot (safe to call twice)."""
        self._stack.close()


class RobotEnv(_OnRobot):
    """One control tick per step: joint targets in, joint readings (+ velocities, + odometry pose) out.

    The episode is the task's: ``duration / period`` ticks on the HAL's schedule (``tick_schedule``), each
    step sleeping on the robot's clock until its tick ends, as ``run_episode`` does; it truncates after
    the last tick. The reward is the task's score of the tick's readings, or its increase over the step
    when ``progress`` (default: the walk, whose score is the distance covered), so the rewards of an episode
    sum to its score. ``frames`` adds the camera image: the observation becomes a Dict (state, frame).
    ``with env:`` closes it however the block ends, as ``with robot:`` does.
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, robot: RobotLike, task: Task, frames: bool = False, progress: bool | None = None,
                 settle: float = 1.0, neutral: np.ndarray | None = None, render_mode: str | None = None):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        super().__init__(robot, task, settle, neutral)
        self.render_mode = render_mode
        self.frames = frames
        self.progress = isinstance(task, Walk) if progress is None else progress
        self.metadata = {**self.metadata, "render_fps": round(1.0 / task.period)}
        self._starts, self._ends = tick_schedule(task.duration, task.period)
        limits = self.robot.limits
        self.action_space = spaces.Box(limits.lower.copy(), limits.upper.copy(), dtype=np.float64)
        n = len(self.robot.joint_names)
        with self._or_close():
            self._velocities = self.robot.read_state().velocity is not None
            state = _unbounded(n * (1 + self._velocities) + 3 * (self.robot.odometry is not None))
            if frames:
                intr = self.robot.frame().intrinsics
                image = spaces.Box(0, 255, (intr.height, intr.width, 3), np.uint8)
                self.observation_space: spaces.Space = spaces.Dict({"state": state, "frame": image})
            else:
                self.observation_space = state
        self._tick: int | None = None
        self._t0 = 0.0
        self._score = 0.0

    @property
    def command_times(self) -> np.ndarray:
        """Episode time (s) of each step's command: what an open-loop controller is evaluated at."""
        return self._starts.copy()

    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        with self._safely():
            self._put_back(seed, self.settle)
            self._t0 = self.robot.clock.now()
            obs, trajectory = self._observe(0.0, np.full(len(self.robot.joint_names), np.nan))
        self._tick = 0
        self._score = self._scored(trajectory, 0.0)
        return obs, {"time": 0.0}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._tick is None or self._tick >= len(self._ends):
            raise RuntimeError("the episode is over (or never started): call reset()")
        k = self._tick
        with self._safely():
            sent = self.robot.write_positions(action)
            self.robot.clock.sleep_until(self._t0 + self._ends[k])
            t = self.robot.clock.now() - self._t0
            obs, trajectory = self._observe(t, sent)
        self._tick = k + 1
        score = self._scored(trajectory, self._score)
        reward = score - self._score if self.progress else score
        self._score = score
        info = {"time": t, "command": sent.copy(), "sensed": {key: v[0] for key, v in trajectory.sensed.items()}}
        return obs, float(reward), False, self._tick >= len(self._ends), info

    def _scored(self, trajectory: Trajectory, last: float) -> float:
        """The task's score, or ``last`` when nothing was measured (a lost marker): no NaN reaches the agent."""
        score = self.task.score(trajectory)
        return float(score) if np.isfinite(score) else last

    def _observe(self, t: float, command: np.ndarray) -> tuple[Any, Trajectory]:
        if self._velocities:
            state = self.robot.read_state()
            positions, parts = state.position, [state.position, state.velocity]
        else:
            positions = self.robot.read_positions()
            parts = [positions]
        trajectory = snapshot(self.robot, t, positions, command)
        if self.robot.odometry is not None:
            parts.append(trajectory.poses[0])
        vector = np.concatenate(parts).astype(np.float64)
        if self.frames:
            return {"state": vector, "frame": self.robot.frame().image}, trajectory
        return vector, trajectory

    def render(self) -> np.ndarray | None:
        return None if self.render_mode is None else self.robot.frame().image


class EpisodeEnv(_OnRobot):
    """One whole trial per step, for black-box optimisers: controller parameters in [0, 1]^P (clipped there)
    in, the task's score out, terminated at once.

    Each step is ``controllers.run_trial`` of ``task.controller(params)``: a simulated robot starts from
    its start state, any other robot first holds the neutral pose for ``settle`` s. The observation is
    where the episode ended (``outcome``: the final pose, or the arm's end effector); ``self.trial`` keeps
    the last trial (its trajectory included).
    """

    def __init__(self, robot: RobotLike, task: Task, n_params: int, settle: float = 1.0,
                 neutral: np.ndarray | None = None):
        super().__init__(robot, task, settle, neutral)
        self.action_space = spaces.Box(0.0, 1.0, (int(n_params),), np.float64)
        with self._or_close():
            self.observation_space = _unbounded(self._start_outcome().size)
        self.trial = None

    def _start_outcome(self) -> np.ndarray:
        robot = self.robot
        positions = robot.read_positions()
        return outcome(self.task, snapshot(robot, 0.0, positions, positions))

    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        with self._safely():
            self._put_back(seed, 0.0)  # each step settles for itself
            return self._start_outcome(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        params = np.clip(np.asarray(action, dtype=float), 0.0, 1.0)
        controller = self.task.controller(params)
        with self._safely():
            if self._resettable:
                self.robot.reset()  # type: ignore[attr-defined]
            self.trial = run_trial(self.robot, controller, self.task.duration, self.task.period,
                                   0.0 if self._resettable else self.settle, self.neutral)
        trajectory = self.trial.trajectory
        return (outcome(self.task, trajectory), float(self.task.score(trajectory)), True, False,
                {"robot_seconds": self.trial.robot_seconds})


class _HexapodBatch:
    """The walk on ``sim.BatchSimulator``: the outcome is the final pose (x, y, yaw), the reward ``forward``."""

    outcome_size = 3

    def __init__(self, task: Task, damage: Any, reality_gap: Any, **simulator: Any):
        import sim

        self.simulator = sim.BatchSimulator(robot="hexapod", controller="36", duration=task.duration,
                                            damage=damage, reality_gap=reality_gap, **simulator)
        self.n_params = self.simulator.n_params

    def start(self, n: int) -> np.ndarray:
        return np.zeros((n, self.outcome_size))

    def evaluate(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        batch = self.simulator.evaluate(params)
        return np.column_stack([batch.displacement, batch.yaw]), batch.forward, {"valid": batch.valid}

    def close(self) -> None:
        self.simulator.close()


class _ArmBatch:
    """The reach on ``sim.ArmKinematics`` (postures without dynamics): the outcome is the end effector."""

    outcome_size = 2
    n_params = ArmPosture.n_params

    def __init__(self, task: Task, damage: Any, reality_gap: Any):
        import sim

        if reality_gap is not None:
            raise ValueError("the arm's batched episodes are kinematic and have no reality gap; "
                             "use EpisodeEnv on sim.make_robot('arm', reality_gap=...)")
        self.kinematics = sim.ArmKinematics(damage)
        self.score = task.aggregator()

    def start(self, n: int) -> np.ndarray:
        return self.kinematics.evaluate(np.full((n, self.n_params), 0.5)).endpoints

    def evaluate(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        endpoints = self.kinematics.evaluate(params).endpoints
        return endpoints, self.score(endpoints), {}

    def close(self) -> None:
        pass


BATCHED = {"hexapod": _HexapodBatch, "arm": _ArmBatch}


class BatchEpisodeEnv(VectorEnv):
    """``num_envs`` whole episodes per step on the batched simulators (the hexapod on ``sim.BatchSimulator``,
    the arm on ``sim.ArmKinematics``): ``EpisodeEnv`` vectorised without the HAL.

    Every episode starts from the start state and is independent of the last, so there is nothing to reset
    between steps (autoreset disabled; each step terminates every episode). Keywords beyond damage and
    reality gap go to ``sim.BatchSimulator`` (e.g. ``nthread``).
    """

    metadata = {"autoreset_mode": AutoresetMode.DISABLED}

    def __init__(self, num_envs: int, kind: str = "hexapod", damage: Any = None, reality_gap: Any = None,
                 duration: float | None = None, target: Sequence[float] | None = None, **simulator: Any):
        if kind not in BATCHED:
            raise ValueError(f"batched episodes exist for {', '.join(BATCHED)}, not {kind!r}")
        self.num_envs = int(num_envs)
        self.task = task_of(kind, duration, target)
        self.backend = BATCHED[kind](self.task, damage, reality_gap, **simulator)
        self.single_action_space = spaces.Box(0.0, 1.0, (self.backend.n_params,), np.float64)
        self.single_observation_space = _unbounded(self.backend.outcome_size)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        return self.backend.start(self.num_envs), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        params = np.clip(np.asarray(actions, dtype=float).reshape(self.num_envs, -1), 0.0, 1.0)
        outcomes, rewards, extra = self.backend.evaluate(params)
        everyone = np.ones(self.num_envs, dtype=bool)
        info: dict[str, Any] = {}
        for name, value in extra.items():  # with gymnasium's masks: every episode reports every key
            info[name], info[f"_{name}"] = value, everyone.copy()
        return outcomes, np.asarray(rewards, dtype=float), everyone, np.zeros(self.num_envs, dtype=bool), info

    def close_extras(self, **kwargs: Any) -> None:
        self.backend.close()


# --- the shipped robots ---------------------------------------------------------------------------


def _simulated(kind: str, robot: Mapping[str, Any]) -> Callable[[int], Robot]:
    def make(seed: int) -> Robot:
        import sim

        return sim.make_robot(kind, seed=seed, **robot)

    return make


def sim_env(kind: str, duration: float | None = None, target: Sequence[float] | None = None,
            frames: bool = False, render_mode: str | None = None, **robot: Any) -> RobotEnv:
    """``RobotEnv`` on ``sim.make_robot(kind, **robot)`` (damage, reality_gap, physics...) with its trial task."""
    return RobotEnv(_simulated(kind, robot), task_of(kind, duration, target), frames=frames,
                    render_mode=render_mode)


def sim_episode_env(kind: str, duration: float | None = None, target: Sequence[float] | None = None,
                    **robot: Any) -> EpisodeEnv:
    """``EpisodeEnv`` on ``sim.make_robot(kind, **robot)`` with its trial task and controller."""
    return EpisodeEnv(_simulated(kind, robot), task_of(kind, duration, target), N_PARAMS[kind])


for _kind, _name in (("hexapod", "Hexapod"), ("arm", "Arm")):
    gymnasium.register(f"adapt/{_name}-v0", entry_point="tools.envs:sim_env", kwargs={"kind": _kind})
    gymnasium.register(f"adapt/{_name}Episode-v0", entry_point="tools.envs:sim_episode_env",
                       vector_entry_point="tools.envs:BatchEpisodeEnv", kwargs={"kind": _kind})
