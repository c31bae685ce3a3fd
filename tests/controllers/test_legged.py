"""The periodic controller of spec 2.1 for any legged robot, from its description's legs."""

import numpy as np
import pytest

from controllers import Hexapod36, tick_schedule
from controllers.legged import PeriodicGait
from hal.description import RobotDescription, shipped
from tests.sim import quadruped


def _hexapod_with_legs() -> RobotDescription:
    from dataclasses import replace

    from hal.description import LegConfig

    d = shipped("hexapod")
    legs = tuple(LegConfig(f"leg{i}", d.joint_names[3 * i: 3 * i + 3], f"leg{i}_foot") for i in range(6))
    return replace(d, legs=legs)


def test_on_the_hexapod_s_joints_each_signal_is_the_36_parameter_controller_s():
    """Hip and knee get the same (a, p, d) as in Hexapod36 and give the same targets, bit for bit."""
    gait = PeriodicGait.from_description(_hexapod_with_legs())
    assert gait.n_params == 54
    params = np.random.default_rng(0).random((5, 36))
    per_leg = params.reshape(5, 6, 2, 3)
    legged = np.concatenate([per_leg[:, :, :1], per_leg[:, :, 1:], per_leg[:, :, 1:]], axis=2).reshape(5, 54)
    times, _ = tick_schedule(5.0)
    expected = Hexapod36.batch_trajectory(params, times)
    got = gait.batch_trajectory(legged, times)
    np.testing.assert_array_equal(got[..., 0::3], expected[..., 0::3])  # hips
    np.testing.assert_array_equal(got[..., 1::3], expected[..., 1::3])  # knees (the ankle is its own joint here)


def test_each_joint_swings_around_the_middle_of_its_limits_and_rows_batch_bit_identically():
    desc = shipped("hexapod")
    gait = PeriodicGait(desc.joint_names[:2], [[0], [1]], np.array([0.0, -1.0]), np.array([1.0, 0.0]))
    full = np.array([[1.0, 0.0, 0.5, 1.0, 0.5, 0.5], [0.0, 0.0, 0.5, 1.0, 0.0, 1.0]])
    targets = gait.batch_trajectory(full, np.linspace(0, 1, 101))
    assert targets.min() >= -1.0 and targets.max() <= 1.0
    np.testing.assert_allclose(targets[1, :, 0], 0.5)  # amplitude 0: the middle of [0, 1]
    np.testing.assert_allclose(targets[1, :, 1], 0.0, atol=1e-12)  # duty 1: always up, at the top of [-1, 0]
    np.testing.assert_array_equal(gait.batch_trajectory(full[:1], [0.3]), targets[:1, 30:31])
    controller = gait(full[0], missing_legs=[1])
    assert controller(0.3)[1] == 0.0 and controller(0.3)[0] == targets[0, 30, 0]


def test_the_quadruped_s_gait_from_its_description(tmp_path):
    from hal.description import load_description

    gait = PeriodicGait.from_description(load_description(quadruped.write(tmp_path)))
    assert gait.n_params == 24 and gait.leg_names == ("leg0", "leg1", "leg2", "leg3")
    with pytest.raises(ValueError, match="takes 24 parameters"):
        gait.batch_trajectory(np.zeros((1, 36)), [0.0])
    with pytest.raises(ValueError, match="leg must be 0..3"):
        gait(np.zeros(24), missing_legs=[4])
