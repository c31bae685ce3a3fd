"""The transferability model, schedule and transfers (HAL episodes on a fake robot)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from hal.layouts import HEXAPOD_JOINTS
from hal.robot import JointLimits, Robot
from learning.transferability import (
    GPModel,
    NuSVRModel,
    RobotEpisodes,
    Transfer,
    Transferability,
    TransferSchedule,
    contact_descriptor,
    make_model,
    outcome_from_poses,
    transferability_score,
)
from tests.hal.fakes import FakeBus


def test_contact_descriptor_is_leg_major_flattening():
    c = np.zeros((2, 6, 3), dtype=bool)
    c[1, 2, 1] = True
    d = contact_descriptor(c)
    assert d.shape == (2, 18) and d.dtype == float
    assert np.flatnonzero(d[1]).tolist() == [2 * 3 + 1]
    with pytest.raises(ValueError):
        contact_descriptor(np.zeros(5))


def test_models_predict_a_constant_before_data():
    for name in ("svr", "gp"):
        m = make_model(name)
        assert np.all(m.predict(np.ones((3, 4))) == 0.0)
        m.fit(np.ones((1, 4)), np.array([-0.2]))
        assert np.allclose(m.predict(np.zeros((2, 4))), -0.2)
    with pytest.raises(ValueError):
        make_model("forest")


def test_linear_nu_svr_recovers_a_linear_score():
    # the score falls linearly with how long legs 0 and 3 touch the ground: a linear kernel must see it
    rng = np.random.default_rng(0)
    x = (rng.random((60, 6 * 10)) < 0.5).astype(float)
    y = -0.05 - 0.02 * x[:, :10].sum(axis=1) - 0.01 * x[:, 30:40].sum(axis=1)
    m = NuSVRModel().fit(x, y)
    xt = (rng.random((200, 60)) < 0.5).astype(float)
    yt = -0.05 - 0.02 * xt[:, :10].sum(axis=1) - 0.01 * xt[:, 30:40].sum(axis=1)
    pred = m.predict(xt)
    assert np.corrcoef(pred, yt)[0, 1] > 0.95
    assert np.median(np.abs(pred - yt)) < 0.02


def test_gp_model_interpolates_its_data():
    rng = np.random.default_rng(1)
    x = rng.random((15, 8))
    y = -np.abs(x[:, 0] - 0.5)
    m = GPModel(noise=1e-4).fit(x, y)
    assert np.max(np.abs(m.predict(x) - y)) < 0.02


def test_schedule_of_the_thesis_and_a_spread_budget():
    assert TransferSchedule(every=50).total(3000) == 60
    s = TransferSchedule.spread(25, 500)
    assert s.total(500) == 25
    done = 0
    gens = []
    for g in range(500):
        if s.due(g, done):
            gens.append(g)
            done += 1
    assert len(gens) == 25 and gens[0] == 19 and gens[-1] == 499
    assert not TransferSchedule(every=5, budget=2).due(10, 2)
    with pytest.raises(ValueError):
        TransferSchedule(every=0)


def test_outcome_is_in_the_start_frame():
    # start at (1, 1) facing +y; move 0.5 m along +y, end facing -x: in the start frame that is
    # 0.5 m forward and a quarter turn to the left
    poses = np.array([[1.0, 1.0, math.pi / 2], [1.0, 1.2, math.pi / 2], [1.0, 1.5, math.pi]])
    out = outcome_from_poses(poses, 3.0)
    assert np.allclose(out.endpoint, [0.5, 0.0])
    assert out.yaw == pytest.approx(math.pi / 2)
    assert not outcome_from_poses(np.array([[0, 0, 0], [np.nan, 0, 0]]), 3.0).valid


def test_score_is_minus_the_distance():
    assert transferability_score(np.array([0.3, 0.4]), np.zeros(2)) == pytest.approx(-0.5)
    assert math.isnan(transferability_score(np.zeros(2), np.array([np.nan, 0.0])))


def _fake_robot() -> Robot:
    bus = FakeBus(HEXAPOD_JOINTS)
    n = len(HEXAPOD_JOINTS)
    return Robot(bus, JointLimits(HEXAPOD_JOINTS, np.full(n, -2.0), np.full(n, 2.0)), clock=bus.clock)


def _fake_episode(robot, controller, duration, period):
    # drives "forward" by the first parameter, writes every target through the safety layer
    steps = int(round(duration / period))
    for _ in range(steps):
        robot.write_positions(np.zeros(len(robot.joint_names)))
    x = float(controller[0])
    return SimpleNamespace(poses=np.array([[0.0, 0.0, 0.0], [x, 0.1, 0.2]]))


def test_robot_episodes_with_a_factory_close_each_robot():
    made = []

    def factory():
        made.append(_fake_robot())
        return made[-1]

    transfers = RobotEpisodes(factory, controller=lambda p: p, episode=_fake_episode)
    out = transfers(np.array([0.4, 0.0]))
    assert np.allclose(out.endpoint, [0.4, 0.1]) and out.yaw == pytest.approx(0.2)
    transfers(np.array([0.1, 0.0]))
    assert len(made) == 2 and all(r.bus.closed for r in made) and transfers.count == 2
    assert len(made[0].bus.writes) == 100  # no settling on a fresh robot
    assert all(made[0].bus.torque.values()) is False  # torque was on for the episode, off after close


def test_robot_episodes_reuse_one_robot():
    robot = _fake_robot()
    transfers = RobotEpisodes(robot, controller=lambda p: p, episode=_fake_episode, duration=0.3, settle=0.3)
    transfers(np.array([0.2]))
    transfers(np.array([0.2]))
    # each episode: torque on, 0.3 s at neutral (10 commands of 30 ms), then the 10 ticks of the episode
    assert not robot.bus.closed and len(robot.bus.writes) == 40
    assert all(robot.bus.torque.values())
    assert RobotEpisodes(robot, controller=lambda p: p).settle == 1.0


def test_transferability_refits_and_skips_failed_measurements():
    t = Transferability(NuSVRModel())
    x1, x2 = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    t.add(Transfer(np.zeros(24), x1, np.zeros(2), np.zeros(2), -0.1, 0))
    t.add(Transfer(np.zeros(24), x2, np.zeros(2), np.zeros(2), math.nan, 1))
    assert t.count == 2 and t.model.n_samples == 1
    t.add(Transfer(np.zeros(24), x2, np.zeros(2), np.zeros(2), -0.5, 2))
    p = t.predict(np.array([x1, x2]))
    assert p[0] > p[1]
