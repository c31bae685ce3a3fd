"""Run any controller on any ``hal.Robot``: the control loop that is the same on hardware and in MuJoCo."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hal.robot import Robot

DEFAULT_PERIOD = 0.03  # s between commands, as on the original robot
_EPS = 1e-9


def tick_schedule(duration: float, period: float = DEFAULT_PERIOD) -> tuple[np.ndarray, np.ndarray]:
    """(command times, sample times): command k is sent at k * period and the robot is sampled at the
    end of its tick, min((k + 1) period, duration). The batched simulator uses the same schedule."""
    if duration <= 0 or period <= 0:
        raise ValueError("duration and period must be positive")
    n = math.ceil(duration / period - _EPS)
    k = np.arange(n)
    return k * period, np.minimum((k + 1) * period, duration)


@dataclass
class Trajectory:
    """What an episode recorded, one row per control tick (at the end of the tick).

    ``poses`` are (x, y, yaw) relative to the pose at the start (odometry reset there), NaN without
    odometry. ``sensed`` holds, stacked over ticks, what ``robot.sense()`` reports (simulated robots: foot
    contacts, attitude, validity flags, end effector; empty on robots that sense nothing more).
    """

    timestamps: np.ndarray
    poses: np.ndarray
    joint_positions: np.ndarray
    commands: np.ndarray
    sensed: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def final_pose(self) -> np.ndarray:
        return self.poses[-1]


def run_episode(robot: Robot, controller: Callable[[float], np.ndarray], duration: float,
                period: float = DEFAULT_PERIOD, on_tick: Callable[[int, float], None] | None = None) -> Trajectory:
    """Send ``controller(t)`` every ``period`` s for ``duration`` s through the robot's safety layer.

    The controller sees time from the episode's start and is evaluated at the scheduled tick times (not
    at the clock's jittery readings), so the same parameters give the same commands in every world.
    ``on_tick(k, t)`` is called after each tick's readings (e.g. to grab video frames).
    """
    starts, ends = tick_schedule(duration, period)
    clock = robot.clock
    t0 = clock.now()
    if robot.odometry is not None:
        robot.odometry.reset()
    n = len(robot.joint_names)
    times = np.empty(len(starts))
    poses = np.full((len(starts), 3), np.nan)
    positions = np.empty((len(starts), n))
    commands = np.empty((len(starts), n))
    sensed: list[dict] = []
    for k, (start, end) in enumerate(zip(starts, ends, strict=True)):
        commands[k] = robot.write_positions(controller(float(start)))
        clock.sleep_until(t0 + end)
        times[k] = clock.now() - t0
        positions[k] = robot.read_positions()
        if robot.odometry is not None:
            p = robot.pose()
            poses[k] = (p.x, p.y, p.yaw)
        sensed.append(robot.sense())
        if on_tick is not None:
            on_tick(k, float(times[k]))
    stacked = {key: np.array([s[key] for s in sensed]) for key in (sensed[0] if sensed else {})}
    return Trajectory(times, poses, positions, commands, stacked)


def hold_pose(robot: Robot, pose: np.ndarray, seconds: float, period: float = DEFAULT_PERIOD) -> None:
    """Command ``pose`` every ``period`` for ``seconds`` of robot time (nothing for ``seconds <= 0``).

    The ticks are counted before the first one: a clock that moves in whole simulation steps may stop a
    rounding error short of ``now + seconds`` (3.2 + 0.2 s is 3.4000000000000004), and a loop that waited
    for the clock to pass that end would command the pose for ever."""
    if seconds <= 0:
        return
    clock = robot.clock
    start = clock.now()
    for k in range(1, math.ceil(seconds / period - 1e-9) + 1):
        robot.write_positions(pose)
        clock.sleep_until(start + min(seconds, k * period))


@dataclass(frozen=True)
class Trial:
    """One measured trial: what the robot recorded, the robot time it took (settle + episode) and the wall time;
    then how it was run (robot clock at its start, the settle at ``neutral``, the episode's length and period)."""

    trajectory: Trajectory
    robot_seconds: float
    wall_seconds: float
    started: float = 0.0
    settle: float = 0.0
    neutral: np.ndarray | None = None
    duration: float = math.nan
    period: float = DEFAULT_PERIOD
    righted: bool = False  # the robot lay turned over and was set back on its feet before this trial


Episode = Callable[[Robot, Callable[[float], np.ndarray], float, float], Any]
TrialObserver = Callable[[Robot, Callable[[float], np.ndarray], Trial], None]
_observers: list[TrialObserver] = []


@contextmanager
def observing(observer: TrialObserver) -> Iterator[None]:
    """Call ``observer(robot, controller, trial)`` after every ``run_trial`` in the block, whoever runs it:
    a log records every trial of a command without each layer in between passing it down."""
    _observers.append(observer)
    try:
        yield
    finally:
        _observers.remove(observer)


def run_trial(robot: Robot, controller: Callable[[float], np.ndarray], duration: float,
              period: float = DEFAULT_PERIOD, settle: float = 1.0, neutral: np.ndarray | None = None,
              episode: Episode | None = None, right: bool = True) -> Trial:
    """The one way a controller is tried on a robot, by IT&E as by transfers: hold the neutral pose for
    ``settle`` s so that the trial starts from rest, then run the episode (its odometry reset at the start).
    ``episode(robot, controller, duration, period)`` defaults to ``run_episode``.

    A robot that can tell it lies turned over (a simulated one: ``capsized()``) is first set back on its
    feet (``right()``), as an experimenter does with the physical robot; otherwise one gait that flips it
    would leave every later trial of the session scoring about nothing. ``right=False`` leaves it lying."""
    righted = right and _capsized(robot)
    if righted:
        robot.right()  # type: ignore[attr-defined]
    clock = robot.clock
    start, wall = clock.now(), time.perf_counter()
    pose = np.zeros(len(robot.joint_names)) if neutral is None else np.asarray(neutral, dtype=float)
    hold_pose(robot, pose, settle, period)
    if robot.odometry is not None:  # whatever the episode function does, the trial is measured from here
        robot.odometry.reset()
    trajectory = (episode or run_episode)(robot, controller, duration, period)
    trial = Trial(trajectory, clock.now() - start, time.perf_counter() - wall, start, settle, pose, duration, period,
                  righted)
    for observer in tuple(_observers):
        observer(robot, controller, trial)
    return trial


def _capsized(robot: Robot) -> bool:
    """Whether the robot says it lies turned over; one that cannot tell (hardware without an attitude
    sensor) is taken to stand."""
    probe = getattr(robot, "capsized", None)
    return bool(probe()) if callable(probe) else False
