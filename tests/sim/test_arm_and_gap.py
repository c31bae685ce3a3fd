"""Arm kinematics against MuJoCo, and the reality gap's draws."""

import math

import mujoco
import numpy as np
import pytest

import sim
from sim import reality_gap as rg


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


def test_reality_gap_draws_are_seeded_and_within_their_documented_ranges():
    a, b = rg.RealityGap.draw(3), rg.RealityGap.draw(3)
    assert a == b and a != rg.RealityGap.draw(4)
    assert rg.FRICTION_RANGE[0] <= a.friction_scale <= rg.FRICTION_RANGE[1]
    assert all(rg.MASS_RANGE[0] <= v <= rg.MASS_RANGE[1] for v in a.mass_scales)
    assert all(rg.GAIN_RANGE[0] <= v <= rg.GAIN_RANGE[1] for v in a.gain_scales)
    assert all(rg.BACKLASH_RANGE[0] <= v <= rg.BACKLASH_RANGE[1] for v in a.backlash)
    assert rg.LATENCY_RANGE[0] <= a.latency <= rg.LATENCY_RANGE[1]


def test_reality_gap_perturbs_the_model():
    intact = sim.build("hexapod")
    real = sim.build("hexapod", reality_gap=3)
    gap = real.gap
    assert real.model.nq == intact.model.nq + 18  # one backlash hinge per servo
    assert real.model.body_mass.sum() != pytest.approx(intact.model.body_mass.sum(), abs=1e-6)
    np.testing.assert_allclose(real.model.actuator_gainprm[:, 0], 20.0 * np.array(gap.gain_scales[:18]))
    assert real.model.pair("floor_leg0").friction[0] == pytest.approx(gap.friction_scale)
    # A removed leg leaves the other parts' draws as they were.
    damaged = sim.build("hexapod", "C4:0", reality_gap=3)
    np.testing.assert_allclose(damaged.model.actuator_gainprm[:, 0], real.model.actuator_gainprm[3:, 0])


def test_the_real_robot_still_walks_but_differently(tripod_episode):
    from controllers import TRIPOD_PARAMS

    real = sim.BatchSimulator(reality_gap=2, nthread=2).evaluate(TRIPOD_PARAMS[None])
    assert real.valid[0] and real.forward[0] > 0.8
    assert not np.array_equal(real.contacts, tripod_episode.contacts)
