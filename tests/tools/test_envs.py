"""Gymnasium environments over hal.Robot: the checker, the robot's safety underneath, rewards, seeds, and the
episode-level and batched environments against the simulators they run on."""

from __future__ import annotations

import importlib
import sys
import warnings
from dataclasses import replace

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import sim  # noqa: E402
import tools.envs as envs  # noqa: E402
from controllers import TRIPOD_PARAMS, run_episode, tick_schedule, tripod  # noqa: E402
from hal.description import SafetyConfig, shipped  # noqa: E402
from hal.interfaces import Odometry  # noqa: E402
from hal.robot import Robot  # noqa: E402
from hal.testing import EmulatedChain  # noqa: E402
from hal.types import Pose2D  # noqa: E402
from tools.scenarios import ARM_TARGET, Walk  # noqa: E402

# What the checker says of every robot: joint readings and poses have no natural bound, and joint limits
# are the action space, in radians rather than [-1, 1].
EXPECTED_WARNINGS = ("infinity", "symmetric and normalized")


class StillOdometry(Odometry):
    """A tracker that sees the robot standing at the origin, counting its resets."""

    def __init__(self) -> None:
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def pose(self) -> Pose2D:
        return Pose2D(0.0, 0.0, 0.0, 0.0)


def _emulated_hexapod(max_step: float | None = None) -> tuple[EmulatedChain, Robot, StillOdometry]:
    """The hexapod's servos behind the real protocol on a virtual clock: the hardware path."""
    description = shipped("hexapod")
    description = replace(description, safety=SafetyConfig(on_limit="clip", max_step=max_step))
    chain = EmulatedChain(description)
    odometry = StillOdometry()
    robot = Robot.from_description(description, chain.bus(), clock=chain.clock, odometry=odometry)
    return chain, robot, odometry


def _servo_goals(chain: EmulatedChain) -> np.ndarray:
    """The goals the servos hold (rad, calibrated), read from the emulated mechanics."""
    return np.array([float(j.to_joint(chain.plant.goal[i])) for i, j in enumerate(chain.description.joints)])


def test_without_gymnasium_the_import_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)
    monkeypatch.delitem(sys.modules, "tools.envs")
    with pytest.raises(ImportError) as err:
        importlib.import_module("tools.envs")
    message = str(err.value)
    assert "pip install -e '.[gym]'" in message and "\n" not in message


@pytest.mark.parametrize("env_id", ["adapt/Hexapod-v0", "adapt/Arm-v0", "adapt/HexapodEpisode-v0",
                                    "adapt/ArmEpisode-v0"])
def test_registered_envs_pass_the_env_checker(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(env_id, duration=0.3)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=env_id != "adapt/Arm-v0")
    env.close()
    unexpected = [str(w.message) for w in caught if not any(e in str(w.message) for e in EXPECTED_WARNINGS)]
    assert unexpected == []


def test_the_tripod_walks_forward_and_the_rewards_sum_to_the_hal_loops_score():
    """The env is the HAL loop cut into steps: the same ticks, the same readings, and the per-step increases
    of the forward displacement add up to the walk's score of ``run_episode``."""
    env = gymnasium.make("adapt/Hexapod-v0", duration=2.0)
    obs, _ = env.reset(seed=0)
    controller = tripod()
    rewards = []
    for t in env.unwrapped.command_times:
        obs, reward, terminated, truncated, _ = env.step(controller(t))
        rewards.append(reward)
        assert not terminated
    assert truncated
    env.close()
    trajectory = run_episode(sim.make_robot("hexapod"), controller, 2.0)
    assert sum(rewards) > 0.1
    assert sum(rewards) == pytest.approx(Walk(2.0).score(trajectory), abs=1e-12)
    np.testing.assert_array_equal(obs[-3:], trajectory.final_pose)
    np.testing.assert_array_equal(obs[:18], trajectory.joint_positions[-1])


def test_damage_and_reality_gap_reach_the_robot():
    env = gymnasium.make("adapt/Hexapod-v0", damage="C4:2", reality_gap=3, duration=0.3)
    obs, _ = env.reset(seed=1)
    robot = env.unwrapped.robot
    assert robot.world.sim.missing_legs == (2,) and robot.world.sim.gap is not None
    leg2 = [i for i, name in enumerate(robot.joint_names) if name.startswith("leg2_")]
    assert robot.read_state().errors[leg2[0]] == ("missing",)
    obs, *_ = env.step(np.zeros(18))
    np.testing.assert_array_equal(obs[leg2], 0.0)  # no leg, no reading (noise included)
    assert np.all(obs[[i for i in range(18) if i not in leg2]] != 0.0)  # the others read noisy angles
    env.close()


def _rollout(env, seed: int, steps: int = 5) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    controller = tripod()
    for t in env.unwrapped.command_times[:steps]:
        out.append(env.step(controller(t))[0])
    return out


def test_the_same_seed_gives_the_same_observations_on_a_noisy_robot():
    env = gymnasium.make("adapt/Hexapod-v0", reality_gap=3, duration=0.3)
    first, again, other = _rollout(env, 7), _rollout(env, 7), _rollout(env, 8)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first[-1], other[-1])  # the seed is the sensors' noise
    env.close()


def test_reset_puts_the_simulated_robot_back_at_its_start_state():
    env = gymnasium.make("adapt/Hexapod-v0", duration=0.6)
    start, _ = env.reset()
    for t in env.unwrapped.command_times[:10]:
        moved, *_ = env.step(tripod()(t))
    assert not np.allclose(moved, start)
    again, _ = env.reset()
    np.testing.assert_array_equal(again, start)
    assert env.unwrapped.robot.clock.now() == 0.0
    env.close()


def test_the_episode_truncates_at_the_tasks_length():
    env = gymnasium.make("adapt/Arm-v0")  # the reach: 3 s at the HAL's 30-ms period
    env.reset(seed=0)
    ticks = len(tick_schedule(3.0)[0])
    assert ticks == 100
    truncated = [env.step(np.zeros(8))[3] for _ in range(ticks)]
    assert truncated == [False] * (ticks - 1) + [True]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(8))
    env.close()


def test_the_arm_is_rewarded_by_its_distance_to_the_target():
    env = gymnasium.make("adapt/Arm-v0", duration=0.3)
    env.reset(seed=0)
    _, reward, *_, info = env.step(np.zeros(8))
    end = info["sensed"]["end_effector"][:2]
    assert reward == pytest.approx(-np.linalg.norm(end - np.asarray(ARM_TARGET)))
    env.close()


def test_actions_outside_the_limits_reach_the_servos_clipped_and_rate_limited():
    """On the hardware path (Dynamixel protocol to emulated servos) every action passes the Robot's safety."""
    chain, robot, odometry = _emulated_hexapod(max_step=0.05)
    env = envs.RobotEnv(robot, Walk(duration=1.0), settle=0.5)
    env.reset()
    assert robot.clock.now() == pytest.approx(0.5, abs=0.01)  # held the neutral pose (and the bus took its time)
    assert odometry.resets == 1
    np.testing.assert_allclose(_servo_goals(chain), 0.0, atol=2e-3)
    limits = robot.limits
    far = 3 * limits.upper
    tick = 2 * np.pi / 4096  # one MX-28 position tick: the goal register's resolution
    for k in range(30):
        _, _, _, _, info = env.step(far)
        goals = _servo_goals(chain)
        assert np.all(goals <= limits.upper + tick) and np.all(goals >= limits.lower - tick)
        np.testing.assert_allclose(info["command"], np.minimum(limits.upper, 0.05 * (k + 1)), atol=tick)
    np.testing.assert_allclose(_servo_goals(chain), limits.upper, atol=tick)
    env.close()
    assert not chain.plant.torque.any()


def test_close_turns_the_simulated_servos_limp():
    env = gymnasium.make("adapt/Hexapod-v0", duration=0.3)
    env.reset(seed=0)
    model = env.unwrapped.robot.world.model
    assert np.all(model.actuator_gainprm[:, 0] > 0)
    env.close()
    assert np.all(model.actuator_gainprm[:, 0] == 0)
    env.close()  # twice is fine


def test_a_refused_action_leaves_the_robot_limp():
    chain, robot, _ = _emulated_hexapod()
    env = envs.RobotEnv(robot, Walk(duration=0.3), settle=0.0)
    env.reset()
    assert chain.plant.torque.all()
    with pytest.raises(Exception, match="leg0_hip"):
        env.step(np.full(18, np.nan))
    assert robot.stopped and not chain.plant.torque.any()
    env.reset()  # enables again
    assert chain.plant.torque.all()
    env.close()


def test_a_robot_the_task_cannot_score_is_refused_and_released():
    from hal import signals
    from learning.tasks import MissingCapability

    description = shipped("hexapod")
    chain = EmulatedChain(description)
    robot = chain.robot()  # no odometry: the walk cannot be measured
    robot.enable()
    with pytest.raises(MissingCapability):
        envs.RobotEnv(robot, Walk())
    assert not chain.plant.torque.any() and signals._active is None


def test_a_trial_on_the_hardware_path_first_holds_the_neutral_pose():
    chain, robot, odometry = _emulated_hexapod()
    env = envs.EpisodeEnv(robot, Walk(duration=0.3), n_params=36, settle=0.5)
    env.reset()
    assert chain.plant.torque.all()
    _, reward, terminated, _, info = env.step(TRIPOD_PARAMS)
    assert terminated and reward == 0.0  # the tracker sees it standing still
    assert info["robot_seconds"] == pytest.approx(0.8, abs=0.02) and odometry.resets >= 1
    env.close()
    assert not chain.plant.torque.any()


def test_camera_frames_join_the_observation():
    env = gymnasium.make("adapt/Arm-v0", duration=0.3, frames=True)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"state", "frame"} and obs["frame"].shape == (480, 640, 3)
    assert obs in env.observation_space
    env.close()


def test_the_episode_env_scores_a_trial_as_the_batched_simulator_does():
    env = gymnasium.make("adapt/HexapodEpisode-v0", duration=1.0)
    env.reset(seed=0)
    params = np.random.default_rng(3).random((2, 36))
    expected = sim.BatchSimulator(duration=1.0).evaluate(params)
    for i, p in enumerate(params):  # one step after another: each trial starts from the start state
        obs, reward, terminated, truncated, _ = env.step(p)
        assert terminated and not truncated
        assert reward == pytest.approx(expected.forward[i], abs=1e-9)
        np.testing.assert_allclose(obs, [*expected.displacement[i], expected.yaw[i]], atol=1e-9)
    env.close()


def test_the_vector_env_rewards_are_the_batched_simulators_forward():
    n = 4
    vec = gymnasium.make_vec("adapt/HexapodEpisode-v0", num_envs=n, vectorization_mode="vector_entry_point",
                             damage="C4:1", duration=1.0)
    assert isinstance(vec, envs.BatchEpisodeEnv) and vec.num_envs == n
    assert vec.single_action_space.shape == (36,) and vec.action_space.shape == (n, 36)
    obs, _ = vec.reset(seed=0)
    assert obs in vec.observation_space
    params = np.random.default_rng(5).random((n, 36))
    params[0] = TRIPOD_PARAMS
    obs, rewards, terminated, truncated, info = vec.step(params)
    expected = sim.BatchSimulator(robot="hexapod", controller="36", duration=1.0, damage="C4:1").evaluate(params)
    np.testing.assert_array_equal(rewards, expected.forward)
    np.testing.assert_array_equal(info["valid"], expected.valid)
    assert obs.shape == (n, 3) and obs in vec.observation_space
    assert rewards.shape == (n,) and terminated.all() and not truncated.any()
    vec.close()


def test_the_sync_vectorised_episode_env_agrees_with_the_batched_one():
    """Gymnasium's own vectorisation of EpisodeEnv (HAL episodes one by one) and the batched simulator."""
    params = np.random.default_rng(9).random((2, 36))
    kw = {"num_envs": 2, "duration": 0.5}
    sync = gymnasium.make_vec("adapt/HexapodEpisode-v0", vectorization_mode="sync", **kw)
    batched = gymnasium.make_vec("adapt/HexapodEpisode-v0", vectorization_mode="vector_entry_point", **kw)
    for vec in (sync, batched):
        vec.reset(seed=0)
    one, two = sync.step(params), batched.step(params)
    np.testing.assert_allclose(one[1], two[1], atol=1e-9)
    np.testing.assert_allclose(one[0], two[0], atol=1e-9)
    sync.close()
    batched.close()


def test_the_arm_vector_env_scores_postures_by_their_kinematics():
    start, _ = envs.BatchEpisodeEnv(3, "arm").reset()
    np.testing.assert_allclose(start, [[0.0, 0.62]] * 3, atol=1e-12)  # at rest: straight along +y
    vec = envs.BatchEpisodeEnv(3, "arm", damage="stuck2")
    params = np.random.default_rng(1).random((3, 8))
    obs, rewards, terminated, *_ = vec.step(params)
    endpoints = sim.ArmKinematics("stuck2").evaluate(params).endpoints
    np.testing.assert_array_equal(obs, endpoints)
    np.testing.assert_allclose(rewards, -np.linalg.norm(endpoints - np.asarray(ARM_TARGET), axis=1))
    with pytest.raises(ValueError, match="reality gap"):
        envs.BatchEpisodeEnv(3, "arm", reality_gap=1)
