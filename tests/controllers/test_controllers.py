"""The controllers of spec 2.1-2.3 and the HAL episode loop."""

import math

import numpy as np
import pytest

from controllers import (
    TRIPOD_PARAMS,
    ArmPosture,
    Hexapod24,
    Hexapod36,
    periodic_signal,
    run_episode,
    tick_schedule,
)
from controllers.episode import hold_pose
from controllers.hexapod import sample_index
from hal.description import shipped
from hal.robot import Robot
from tests.hal.fakes import FakeBus, FakeClock


def test_signal_is_a_smoothed_square_wave_of_the_duty_cycle():
    out = periodic_signal(np.array(0.8), np.array(0.0), np.array(0.5))
    assert out.shape == (100,)
    # Far from the edges the 21-tap kernel only sees the plateau.
    np.testing.assert_allclose(out[12:38], 0.8)
    np.testing.assert_allclose(out[62:88], -0.8)
    # Circular smoothing keeps the mean: +a for 30 samples, -a for 70.
    np.testing.assert_allclose(periodic_signal(np.array(1.0), np.array(0.0), np.array(0.3)).mean(), -0.4)
    # The edge is smoothed with sigma = 3 samples: half way at the switch.
    assert abs(out[50] + out[49]) < 1e-12 and out[44] > 0.7 and out[55] < -0.7


def test_signal_kernel_is_the_spec_gaussian():
    impulse = periodic_signal(np.array(1.0), np.array(0.0), np.array(0.01))  # +1 at sample 0 only
    j = np.arange(-10, 11)
    w = np.exp(-(j**2) / 18.0)
    w /= w.sum()
    expected = -np.ones(100)
    expected[j % 100] += 2 * w
    np.testing.assert_allclose(impulse, expected, atol=1e-12)


def test_phase_shifts_by_floor_100p_samples():
    base = periodic_signal(np.array(1.0), np.array(0.0), np.array(0.4))
    shifted = periodic_signal(np.array(1.0), np.array(0.257), np.array(0.4))
    np.testing.assert_array_equal(shifted, np.roll(base, -25))


def test_time_reads_sample_floor_100t_mod_100():
    assert sample_index(0.29) == 29  # 100 * 0.29 is 28.999999999999996 in floating point
    assert list(sample_index(np.array([0.0, 0.03, 0.999, 1.0, 2.57]))) == [0, 3, 99, 0, 57]


def test_36_parameter_targets_follow_the_spec_scaling():
    rng = np.random.default_rng(1)
    params = rng.random(36)
    ctrl = Hexapod36(params)
    t = np.arange(0, 1, 0.01)
    traj = ctrl.trajectory(t)
    assert traj.shape == (100, 18)
    p = params.reshape(6, 6)
    for leg in range(6):
        hip = math.pi / 8 * periodic_signal(p[leg, 0], p[leg, 1], p[leg, 2])
        knee = math.pi / 4 * periodic_signal(p[leg, 3], p[leg, 4], p[leg, 5])
        np.testing.assert_allclose(traj[:, 3 * leg], hip, atol=1e-15)
        np.testing.assert_allclose(traj[:, 3 * leg + 1], knee, atol=1e-15)
        np.testing.assert_array_equal(traj[:, 3 * leg + 2], -traj[:, 3 * leg + 1])
    assert np.all(np.abs(traj[:, 0::3]) <= math.pi / 8 + 1e-12)
    assert np.all(np.abs(traj[:, 1::3]) <= math.pi / 4 + 1e-12)


def test_24_parameter_targets_follow_the_spec_formula():
    params = np.random.default_rng(2).random(24)
    t = np.linspace(0, 3, 301)
    traj = Hexapod24(params).trajectory(t)
    p = params.reshape(6, 4)
    for leg in range(6):
        hip = math.pi / 8 * p[leg, 0] * np.tanh(4 * np.sin(2 * np.pi * (t + p[leg, 1])))
        knee = math.pi / 4 * p[leg, 2] * np.tanh(4 * np.sin(2 * np.pi * (t + p[leg, 3])))
        np.testing.assert_allclose(traj[:, 3 * leg], hip, atol=1e-12)
        np.testing.assert_allclose(traj[:, 3 * leg + 1], knee, atol=1e-12)
        np.testing.assert_allclose(traj[:, 3 * leg + 2], -knee, atol=1e-12)


def test_tripod_alternates_the_two_tripods():
    traj = Hexapod36(TRIPOD_PARAMS).trajectory(np.arange(0, 1, 0.01))
    knees = traj[:, 1::3]
    for a, b in [(0, 1), (2, 3), (4, 5), (0, 3)]:
        assert np.corrcoef(knees[:, a], knees[:, b])[0, 1] < -0.9
    for a, b in [(0, 2), (0, 4), (1, 3), (1, 5)]:
        assert np.corrcoef(knees[:, a], knees[:, b])[0, 1] > 0.9


@pytest.mark.parametrize("cls", [Hexapod36, Hexapod24])
def test_batched_targets_are_bit_identical_to_single_ones(cls):
    params = np.random.default_rng(3).random((50, cls.n_params))
    starts, _ = tick_schedule(5.0)
    batch = cls.batch_trajectory(params, starts)
    for i in (0, 17, 49):
        single = cls(params[i])
        np.testing.assert_array_equal(batch[i], single.trajectory(starts))
        np.testing.assert_array_equal(batch[i][40], single(starts[40]))
    np.testing.assert_array_equal(cls.batch_trajectory(params[17:18], starts)[0], batch[17])


def test_missing_legs_are_skipped():
    traj = Hexapod36(TRIPOD_PARAMS, missing_legs=(2, 4)).trajectory(np.linspace(0, 1, 50))
    assert np.all(traj[:, 6:9] == 0) and np.all(traj[:, 12:15] == 0)
    np.testing.assert_array_equal(traj[:, :6], Hexapod36(TRIPOD_PARAMS).trajectory(np.linspace(0, 1, 50))[:, :6])


@pytest.mark.parametrize("bad", [np.full(36, 1.5), np.full(35, 0.5), np.full(36, np.nan)])
def test_parameters_outside_the_unit_cube_are_refused(bad):
    with pytest.raises(ValueError):
        Hexapod36(bad)


def test_arm_posture_maps_to_pi_times_a_minus_half_and_holds():
    params = np.array([0, 0.25, 0.5, 0.75, 1, 0.5, 0.5, 0.5])
    arm = ArmPosture(params)
    np.testing.assert_allclose(arm(0.0), math.pi * (params - 0.5))
    np.testing.assert_array_equal(arm.trajectory([0, 1, 2]), np.tile(arm(3.0), (3, 1)))


def test_tick_schedule_ends_on_the_duration():
    starts, ends = tick_schedule(5.0, 0.03)
    assert len(starts) == 167 and starts[1] == pytest.approx(0.03)
    assert ends[-1] == 5.0 and ends[99] == pytest.approx(3.0)


def test_episode_runs_on_any_robot_through_the_safety_layer():
    clock = FakeClock()
    desc = shipped("hexapod")
    bus = FakeBus(desc.joint_names, clock)
    robot = Robot.from_description(desc, bus, clock)
    ctrl = Hexapod36(TRIPOD_PARAMS)
    traj = run_episode(robot, ctrl, 1.0, 0.1)
    assert traj.timestamps == pytest.approx(np.arange(1, 11) * 0.1)
    assert len(bus.writes) == 10
    np.testing.assert_allclose(bus.writes[3], ctrl(0.3))
    np.testing.assert_allclose(traj.joint_positions[3], ctrl(0.3))
    assert np.isnan(traj.poses).all()  # no odometry on this robot
    assert traj.sensed == {}


class SteppedClock(FakeClock):
    """Time in whole 1-ms steps, as the simulator's: asked for a time within a rounding error of a step, it
    stops on that step (which, as a float, may lie just below the time asked for)."""

    def __init__(self, start: float) -> None:
        super().__init__()
        self.steps = round(start / 1e-3)
        self.sleeps = 0

    def now(self) -> float:
        return self.steps * 1e-3

    def sleep_until(self, t: float) -> None:
        self.sleeps += 1
        assert self.sleeps < 10_000, "hold_pose never ends"
        self.steps = max(self.steps, math.ceil(t / 1e-3 - 1e-9))


def test_holding_a_pose_ends_on_a_clock_that_stops_a_rounding_error_short():
    clock = SteppedClock(3.2)  # 3.2 + 0.2 is 3.4000000000000004, step 3400 is 3.4: never "past the end"
    desc = shipped("arm")
    bus = FakeBus(desc.joint_names, clock)
    robot = Robot.from_description(desc, bus, clock)
    hold_pose(robot, np.zeros(len(desc.joint_names)), 0.2, 0.01)
    assert clock.steps == 3400 and len(bus.writes) == 20  # one command per 10-ms tick, then stop
    hold_pose(robot, np.zeros(len(desc.joint_names)), 0.0)
    assert len(bus.writes) == 20
