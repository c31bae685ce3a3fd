"""The safety layer: limits, rate limits, emergency stop, torque off on every way out."""

import math

import numpy as np
import pytest

from hal import JointLimitError, Robot, RobotStopped, shipped
from hal.errors import CommunicationError, SafetyError
from hal.interfaces import WallClock
from hal.robot import JointLimits
from tests.hal.fakes import FakeBus, FakeCamera, FakeClock, FakeOdometry

NAMES = ("a", "b", "c")
LIMITS = JointLimits(NAMES, np.array([-1.0, -0.5, 0.0]), np.array([1.0, 0.5, 2.0]))


def make(on_limit="clip", max_step=None, **kw):
    bus = FakeBus(NAMES, **kw)
    clock = bus.clock
    return Robot(bus, LIMITS, clock=clock, odometry=FakeOdometry(clock), on_limit=on_limit, max_step=max_step), bus


def test_targets_inside_limits_pass_unchanged():
    robot, bus = make()
    sent = robot.write_positions(np.array([0.3, -0.2, 1.5]))
    np.testing.assert_array_equal(sent, [0.3, -0.2, 1.5])
    np.testing.assert_array_equal(bus.writes[-1], [0.3, -0.2, 1.5])


def test_clip_policy_clips_each_joint_to_its_own_limits():
    robot, bus = make("clip")
    robot.write_positions(np.array([5.0, -5.0, -1.0]))
    np.testing.assert_array_equal(bus.writes[-1], [1.0, -0.5, 0.0])


def test_refuse_policy_raises_naming_the_joint_and_sends_nothing():
    robot, bus = make("refuse")
    with pytest.raises(JointLimitError, match=r"joint b: target -0\.6000"):
        robot.write_positions(np.array([0.0, -0.6, 1.0]))
    assert bus.writes == []


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_targets_are_refused_even_when_clipping(bad):
    robot, bus = make("clip")
    with pytest.raises(JointLimitError):
        robot.write_positions(np.array([0.0, bad, 1.0]))
    assert bus.writes == []


def test_wrong_number_of_targets_is_an_error():
    robot, _ = make()
    with pytest.raises(ValueError, match="expected 3 joint targets"):
        robot.write_positions(np.zeros(4))


def test_max_step_limits_motion_per_command_towards_the_target():
    robot, bus = make(max_step=0.25)
    robot.write_positions(np.array([0.0, 0.0, 0.0]))
    robot.write_positions(np.array([1.0, -0.5, 0.1]))
    np.testing.assert_allclose(bus.writes[-1], [0.25, -0.25, 0.1])
    robot.write_positions(np.array([1.0, -0.5, 0.1]))
    np.testing.assert_allclose(bus.writes[-1], [0.5, -0.5, 0.1])


def test_max_step_applies_from_the_first_command_after_enable():
    robot, bus = make(max_step=0.05)
    robot.enable()
    robot.write_positions(np.array([0.6, 0.0, 0.0]))
    np.testing.assert_allclose(bus.writes[-1], [0.05, 0.0, 0.0])


def test_max_step_after_enable_starts_from_where_the_joints_were_moved_to():
    robot, bus = make(max_step=0.05)
    robot.enable()
    robot.write_positions(np.zeros(3))
    robot.disable()
    bus.positions = np.array([0.4, -0.3, 1.0])  # moved by hand while limp
    robot.enable()
    robot.write_positions(np.array([0.4, 0.0, 1.0]))
    np.testing.assert_allclose(bus.writes[-1], [0.4, -0.25, 1.0])


def test_max_step_refuses_when_the_joints_cannot_be_measured():
    robot, bus = make(max_step=0.05)
    bus.positions = np.array([0.0, np.nan, 0.0])
    with pytest.raises(SafetyError, match="joint b reads nan"):
        robot.write_positions(np.zeros(3))
    assert bus.writes == []


def test_stop_cuts_torque_and_refuses_commands_until_enable():
    robot, bus = make()
    robot.enable()
    assert all(bus.torque.values())
    robot.stop()
    assert not any(bus.torque.values())
    with pytest.raises(RobotStopped):
        robot.write_positions(np.zeros(3))
    robot.enable()
    robot.write_positions(np.zeros(3))
    assert all(bus.torque.values())


def test_close_turns_torque_off_and_is_idempotent():
    robot, bus = make()
    robot.enable()
    robot.close()
    robot.close()
    assert not any(bus.torque.values())
    assert bus.closed == 1
    assert robot.odometry.closed


def test_close_on_a_vanished_port_raises_only_the_first_error_and_still_releases_every_device():
    gone = CommunicationError("/dev/ttyUSB0: the port went away")
    bus = FakeBus(NAMES, fail_on_torque=gone, fail_on_close=CommunicationError("torque off not confirmed"))
    camera, odometry = FakeCamera(bus.clock), FakeOdometry(bus.clock)
    robot = Robot(bus, LIMITS, clock=bus.clock, odometry=odometry, camera=camera)
    with pytest.raises(CommunicationError) as info:
        robot.close()
    assert info.value is gone and info.value.__context__ is None and info.value.__cause__ is None
    assert bus.closed == 1 and camera.closed == 1 and odometry.closed
    robot.close()  # closed once, even after a failure
    assert bus.closed == 1 and camera.closed == 1


def test_a_failing_device_does_not_keep_the_others_open():
    clock = FakeClock()
    bus, camera, odometry = FakeBus(NAMES, clock), FakeCamera(clock, fail_on_close=OSError("gone")), FakeOdometry(clock)
    robot = Robot(bus, LIMITS, clock=clock, odometry=odometry, camera=camera)
    robot.enable()
    with pytest.raises(OSError, match="gone"):
        robot.close()
    assert not any(bus.torque.values()) and bus.closed == 1 and odometry.closed


def test_exception_inside_with_block_turns_torque_off():
    robot, bus = make()
    with pytest.raises(RuntimeError), robot:
        robot.enable()
        raise RuntimeError("controller crashed")
    assert not any(bus.torque.values())
    assert bus.closed == 1


def test_ctrl_c_inside_with_block_turns_torque_off():
    robot, bus = make()
    with pytest.raises(KeyboardInterrupt), robot:
        robot.enable()
        robot.write_positions(np.zeros(3))
        raise KeyboardInterrupt
    assert not any(bus.torque.values())


def test_torque_off_even_when_the_bus_fails_mid_command():
    robot, bus = make(fail_on_write=OSError("cable pulled"))
    with pytest.raises(OSError), robot:
        robot.enable()
        robot.write_positions(np.zeros(3))
    assert not any(bus.torque.values())


def test_robot_refuses_a_bus_whose_joints_differ_from_the_limits():
    from hal import ConfigurationError

    with pytest.raises(ConfigurationError, match="joints"):
        Robot(FakeBus(("a", "c", "b")), LIMITS)


def test_from_description_takes_limits_and_policy_from_the_file():
    desc = shipped("hexapod")
    bus = FakeBus(desc.joint_names)
    robot = Robot.from_description(desc, bus, clock=bus.clock)
    sent = robot.write_positions(np.full(18, 10.0))
    np.testing.assert_allclose(sent[:3], [math.pi / 8, math.pi / 4, math.pi / 4])
    assert robot.name == "hexapod" and robot.kind == "hexapod"


def test_a_control_loop_runs_on_the_clock_interface():
    robot, bus = make()
    robot.odometry.reset()
    period, t = 0.03, 0.0
    while robot.clock.now() < 1.0:
        robot.write_positions(np.array([math.sin(t), 0.0, 1.0]))
        t += period
        robot.clock.sleep_until(t)
    assert len(bus.writes) == 34
    assert robot.pose().x == pytest.approx(0.1 * robot.clock.now())


def test_wall_clock_sleeps_until_the_requested_time():
    clock = WallClock()
    target = clock.now() + 0.01
    clock.sleep_until(target)
    assert clock.now() >= target
    assert isinstance(FakeClock().now(), float)
