"""IT&E on a Robot made of small fakes: trial mechanics, the recovery loop and its baselines."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from types import SimpleNamespace

import numpy as np
import pytest

from hal.interfaces import Clock, Odometry, ServoBus
from hal.robot import JointLimits, Robot
from hal.types import JointState, Pose2D
from learning.archive import Elites
from learning.ite import Oracle, RobotTrials, oracle, random_search, recover
from learning.mboa import HEXAPOD
from learning.tasks import Task
from learning.transferability import outcome_from_poses
from tools.scenarios import Reach

JOINTS = ("a", "b", "c")


class World:
    """A robot whose forward speed is a fixed function of its posture (0 at the neutral pose)."""

    def __init__(self, speed: Callable[[np.ndarray], float]):
        self.speed = speed
        self.t = 0.0
        self.x = 0.0
        self.goals = np.zeros(len(JOINTS))
        self.resets = 0
        self.commands: list[np.ndarray] = []

    def advance(self, t: float) -> None:
        if t > self.t:
            self.x += self.speed(self.goals) * (t - self.t)
            self.t = t


class FakeBus(ServoBus):
    def __init__(self, world: World):
        self.world = world

    @property
    def joint_names(self) -> tuple[str, ...]:
        return JOINTS

    def read_state(self) -> JointState:
        return JointState(self.world.t, self.world.goals.copy())

    def write_positions(self, goals: np.ndarray) -> None:
        self.world.goals = np.asarray(goals, dtype=float).copy()
        self.world.commands.append(self.world.goals)

    def set_torque(self, enabled: bool, joints: Sequence[str] | None = None) -> None:
        pass

    def close(self) -> None:
        pass


class FakeClock(Clock):
    def __init__(self, world: World):
        self.world = world

    def now(self) -> float:
        return self.world.t

    def sleep_until(self, t: float) -> None:
        self.world.advance(t)


class FakeOdometry(Odometry):
    def __init__(self, world: World):
        self.world = world
        self.origin = 0.0

    def reset(self) -> None:
        self.origin = self.world.x
        self.world.resets += 1

    def pose(self) -> Pose2D:
        return Pose2D(self.world.x - self.origin, 0.0, 0.0, self.world.t)


def make_robot(speed: Callable[[np.ndarray], float]) -> tuple[Robot, World]:
    world = World(speed)
    limits = JointLimits(JOINTS, np.full(3, -1.0), np.full(3, 1.0))
    return Robot(FakeBus(world), limits, clock=FakeClock(world), odometry=FakeOdometry(world)), world


def episode(robot: Robot, controller: Callable[[float], np.ndarray], duration: float, period: float):
    """The HAL control loop: command, sleep to the next tick, record the pose."""
    clock = robot.clock
    start = clock.now()
    poses = [robot.pose()]
    k = 0
    while clock.now() - start < duration - 1e-9:
        robot.write_positions(controller(clock.now() - start))
        k += 1
        clock.sleep_until(start + min(duration, k * period))
        p = robot.pose()
        poses.append((p.x, p.y, p.yaw))
    first = poses[0]
    return SimpleNamespace(poses=np.array([(first.x, first.y, first.yaw)] + poses[1:]))


class Posture(Task):
    """A held posture; its score is the forward displacement."""

    name = "posture"
    duration = 2.0
    period = 0.1
    config = HEXAPOD

    def controller(self, params: np.ndarray) -> Callable[[float], np.ndarray]:
        return lambda t: params

    def score(self, trajectory) -> float:
        return outcome_from_poses(trajectory.poses, self.duration).forward

    def prior(self, elites: Elites) -> np.ndarray:
        return elites.performance


def intact(q: np.ndarray) -> float:
    return float(0.5 * q[0] + 0.3 * q[1] + 0.2 * q[2] - 0.1 * np.sum(q**2))


def broken(q: np.ndarray) -> float:
    return intact(q) - 0.6 * max(q[0], 0.0)


@pytest.fixture
def elites() -> Elites:
    rng = np.random.default_rng(0)
    params = rng.uniform(-1, 1, (200, 3))
    perf = np.array([Posture.duration * intact(q) for q in params])
    return Elites(params.copy(), perf, params)


def test_trial_settles_at_neutral_then_runs_the_elite_and_measures(elites: Elites) -> None:
    robot, world = make_robot(broken)
    trials = RobotTrials(robot, elites, Posture(), settle=0.5, episode=episode)
    first = trials(7)
    assert first.score == pytest.approx(Posture.duration * broken(elites.params[7]), rel=1e-9)
    assert first.robot_seconds == pytest.approx(Posture.duration + 0.5)
    world.commands.clear()
    second = trials(7)  # the odometry is reset: the score does not include the first trial's distance
    np.testing.assert_array_equal(world.commands[0], 0.0)  # back to neutral before the elite runs again
    assert second.score == pytest.approx(first.score, rel=1e-9) and world.resets == 2


def test_recovery_on_a_robot_takes_the_same_decisions_as_on_a_table(elites: Elites) -> None:
    robot, _ = make_robot(broken)
    on_robot = recover(RobotTrials(robot, elites, Posture(), settle=0.2, episode=episode), elites, Posture())
    table = np.array([Posture.duration * broken(q) for q in elites.params])
    on_table = recover(lambda c: table[c], elites, Posture(), episode_seconds=2.2)
    assert [t.cell for t in on_robot.trials] == [t.cell for t in on_table.trials]
    np.testing.assert_allclose([t.measured for t in on_robot.trials], [t.measured for t in on_table.trials])
    assert on_robot.stopped == on_table.stopped and on_robot.best_cell == on_table.best_cell
    np.testing.assert_allclose([t.elapsed for t in on_robot.trials], 2.2)
    assert on_robot.trials[0].cell == int(np.argmax(elites.performance))


def test_recovery_log_and_summary(elites: Elites) -> None:
    table = np.array([Posture.duration * broken(q) for q in elites.params])
    seen = []
    result = recover(lambda c: table[c], elites, Posture(), on_trial=seen.append)
    assert seen == result.trials and [t.trial for t in seen] == list(range(1, len(seen) + 1))
    doc = result.summary()
    assert doc["trials"] == result.count and doc["best"] == max(t.measured for t in seen)
    assert doc["stopped"].startswith(("alpha", "cap")) and len(doc["log"]) == result.count


def test_failed_trial_is_blacklisted(elites: Elites) -> None:
    table = np.array([Posture.duration * broken(q) for q in elites.params])
    best = int(np.argmax(elites.performance))
    table[best] = math.nan
    result = recover(lambda c: table[c], elites, Posture())
    assert result.trials[0].measured is None and result.best_cell != best
    assert best not in [t.cell for t in result.trials[1:]]


def test_baselines_same_budget(elites: Elites) -> None:
    table = np.array([Posture.duration * broken(q) for q in elites.params])
    rnd = random_search(lambda c: table[c], elites, budget=6, seed=3)
    assert rnd.count == 6 and len({t.cell for t in rnd.trials}) == 6
    assert rnd.best == max(table[t.cell] for t in rnd.trials)
    assert random_search(lambda c: table[c], elites, 6, seed=3).best_cell == rnd.best_cell
    zero = recover(lambda c: table[c], elites, Posture(), config=HEXAPOD.with_(alpha=None, max_trials=6),
                   prior="zero", seed=1)
    assert zero.count == 6 and zero.method == "bo-zero-prior"
    best = oracle(lambda c: table[c], elites)
    assert isinstance(best, Oracle) and best.best == table.max() and best.best_cell == int(np.argmax(table))
    assert oracle(lambda cells: table[cells], elites, batched=True).best == table.max()


def test_reach_task_scores_the_end_effector() -> None:
    task = Reach((0.3, 0.2))
    poses = np.array([[0.0, 0.0, 0.0], [0.33, 0.24, 0.0]])
    assert task.score(SimpleNamespace(poses=poses, sensed={})) == pytest.approx(-0.05)
    sensed = {"end_effector": np.array([[0.0, 0.62, 0.0], [0.3, 0.25, 0.0]])}
    assert task.score(SimpleNamespace(poses=np.full((2, 3), np.nan), sensed=sensed)) == pytest.approx(-0.05)
    assert math.isnan(task.score(SimpleNamespace(poses=np.full((2, 3), np.nan), sensed={})))
    elites = Elites(np.array([[0.3, 0.2], [0.0, 0.0]]), np.zeros(2), np.full((2, 8), 0.5))
    np.testing.assert_allclose(task.prior(elites), [0.0, -math.hypot(0.3, 0.2)])
    assert task.config.threshold == -0.05


def test_state_model_recovery_matches_m_boa_on_positions() -> None:
    from learning.gp import MapMean
    from learning.ite import TrialResult
    from learning.mboa import ARM, MBOA, UCB, DistanceToTarget

    rng = np.random.default_rng(3)
    intact = rng.uniform(-0.5, 0.5, (300, 2))
    real = intact + np.array([0.06, -0.04]) + 0.02 * np.sin(5 * intact)
    rep = Elites(intact, np.zeros(300), np.full((300, 8), 0.5))
    task = Reach((0.2, 0.1))
    score = -np.linalg.norm(real - task.target, axis=1)
    result = recover(lambda c: TrialResult(float(score[c]), 4.0, 0.0, real[c]), rep, task, model="state")
    direct = MBOA(intact, MapMean(intact, intact), length_scale=ARM.length_scale, noise=ARM.noise,
                  acquisition=UCB(ARM.kappa), stopping=ARM.stopping_rule(), aggregator=DistanceToTarget((0.2, 0.1)))
    direct.run(lambda c: real[c])
    assert [t.cell for t in result.trials] == [s.cell for s in direct.history]
    assert result.method == "it&e-state" and result.best == pytest.approx(direct.best_score)
    with pytest.raises(ValueError, match="state model"):
        recover(lambda c: 0.0, rep, Posture(), model="state")
