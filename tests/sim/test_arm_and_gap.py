"""Arm kinematics against MuJoCo, and the real robot still walking."""

import math

import mujoco
import numpy as np

import sim


def test_kinematics_match_the_mujoco_arm_to_a_micrometre():
    model = sim.build("arm").model
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    kin = sim.ArmKinematics()
    for angles in rng.uniform(-math.pi / 2, math.pi / 2, (50, 8)):
        data.qpos[:] = angles
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.site("end_effector").xpos[:2], kin.forward(angles), atol=1e-6)


def test_zero_pose_lies_along_plus_y():
    np.testing.assert_allclose(sim.ArmKinematics().forward(np.zeros(8)), [0.0, 0.62], atol=1e-12)
    np.testing.assert_allclose(sim.forward_kinematics(np.r_[math.pi / 2, np.zeros(7)]), [-0.62, 0.0], atol=1e-12)


def test_evaluate_is_vectorised_and_applies_damage():
    params = np.random.default_rng(1).random((1000, 8))
    ends, angles = sim.ArmKinematics().evaluate(params)
    assert ends.shape == (1000, 2) and angles.shape == (1000, 8)
    np.testing.assert_allclose(angles, math.pi * (params - 0.5))
    damaged = sim.ArmKinematics("stuck2+offset5").evaluate(params)
    assert np.all(damaged.angles[:, 2] == math.pi / 4)
    np.testing.assert_allclose(damaged.angles[:, 5], angles[:, 5] + math.pi / 4)
    np.testing.assert_array_equal(damaged.angles[:, [0, 1, 3, 4, 6, 7]], angles[:, [0, 1, 3, 4, 6, 7]])
    assert np.all(np.linalg.norm(ends, axis=1) <= 0.62 + 1e-12)
    assert sim.ArmKinematics().model_hash != sim.ArmKinematics("stuck2").model_hash


def test_the_real_robot_still_walks_but_differently(tripod_episode):
    from controllers import TRIPOD_PARAMS

    real = sim.BatchSimulator(reality_gap=2, nthread=2).evaluate(TRIPOD_PARAMS[None])
    assert real.valid[0] and real.forward[0] > 0.8
    assert not np.array_equal(real.contacts, tripod_episode.contacts)
