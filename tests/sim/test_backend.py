"""The HAL on MuJoCo: one world behind bus, clock, odometry and camera."""

import cv2
import numpy as np
import pytest

import sim
from controllers import TRIPOD_PARAMS, Hexapod36
from controllers.episode import run_trial
from hal.errors import RobotStopped
from hal.layouts import ARM_JOINTS, HEXAPOD_JOINTS
from sim.markers import ARM_MARKER_ID, HEXAPOD_MARKER_ID
from tests.sim.capsize import turn_over


@pytest.fixture
def robot():
    r = sim.make_robot("hexapod")
    yield r
    r.close()


def test_robot_has_the_layout_joints_and_the_description_limits(robot):
    assert robot.joint_names == HEXAPOD_JOINTS
    assert robot.kind == "hexapod"
    np.testing.assert_allclose(robot.limits.upper[:3], [np.pi / 8, np.pi / 4, np.pi / 4])
    arm = sim.make_robot("arm")
    assert arm.joint_names == ARM_JOINTS and arm.odometry is None


def test_clock_advances_the_physics_in_whole_steps(robot):
    dt = robot.world.timestep
    assert robot.clock.now() == 0.0
    robot.clock.sleep_until(0.03)
    assert robot.world.steps == round(0.03 / dt) and robot.clock.now() == pytest.approx(0.03)
    robot.clock.sleep_until(0.025)  # the past: nothing happens
    assert robot.world.steps == round(0.03 / dt)
    robot.clock.sleep(0.1)
    assert robot.world.steps == round(0.13 / dt)


def test_bus_drives_and_reads_the_joints(robot):
    goal = np.zeros(18)
    goal[1] = 0.3
    robot.write_positions(goal)
    robot.clock.sleep_until(1.0)
    state = robot.read_state()
    assert state.timestamp == pytest.approx(1.0)
    assert 0.2 < state.position[1] < 0.3  # a P servo sags below its goal under the body's weight
    assert state.velocity.shape == (18,) and state.effort.shape == (18,)
    assert robot.world.positions(["leg0_knee"])[0] == pytest.approx(state.position[1])
    robot.world.set_targets({"leg0_knee": -0.2})
    robot.world.step_to(2.0)
    assert robot.world.positions(["leg0_knee"])[0] == pytest.approx(-0.2, abs=0.05)


def test_torque_off_makes_the_robot_collapse_and_stop_refuses_commands(robot):
    robot.clock.sleep_until(0.5)
    height = robot.world.body_pose()[0][2]
    robot.stop()
    robot.clock.sleep_until(2.0)
    assert robot.world.body_pose()[0][2] < height - 0.02
    with pytest.raises(RobotStopped):
        robot.write_positions(np.zeros(18))
    robot.reset()
    assert robot.clock.now() == 0.0 and robot.world.body_pose()[0][2] == pytest.approx(height, abs=1e-3)


def test_odometry_is_ground_truth_without_a_reality_gap(robot):
    robot.odometry.reset()
    pose = robot.pose()
    assert (pose.x, pose.y, pose.yaw) == (0.0, 0.0, 0.0)
    assert not pose.covariance.any()


def test_removed_leg_reads_zero_and_reports_missing():
    r = sim.make_robot("hexapod", damage="C4:2")
    state = r.read_state()
    assert state.errors[6:9] == (("missing",),) * 3 and state.errors[0] == ()
    r.write_positions(np.full(18, 0.2))
    r.clock.sleep_until(0.5)
    assert np.all(r.read_positions()[6:9] == 0.0)
    assert r.world.present_joints == tuple(n for n in HEXAPOD_JOINTS if not n.startswith("leg2"))


@pytest.mark.parametrize("kind, marker", [("hexapod", HEXAPOD_MARKER_ID), ("arm", ARM_MARKER_ID)])
def test_camera_sees_the_marker(kind, marker):
    r = sim.make_robot(kind)
    frame = r.frame()
    assert frame.image.shape == (480, 640, 3) and frame.image.dtype == np.uint8
    assert frame.intrinsics.fx > 0
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    _, ids, _ = detector.detectMarkers(cv2.cvtColor(frame.image, cv2.COLOR_RGB2GRAY))
    assert ids is not None and marker in ids.ravel()
    r.close()


def test_a_robot_set_back_on_its_feet_stands_where_it_started_and_its_clock_runs_on(robot):
    robot.clock.sleep_until(0.5)
    start_height = robot.world.body_pose()[0][2]
    assert not robot.capsized()
    robot.write_positions(np.full(18, 0.2))
    turn_over(robot)
    assert robot.capsized() and robot.sense()["upright"] < -0.9
    now, ctrl = robot.clock.now(), robot.world.data.ctrl.copy()
    robot.right()
    assert not robot.capsized() and robot.clock.now() == now  # the session's time goes on
    np.testing.assert_array_equal(robot.world.data.ctrl, ctrl)  # the servos keep their targets
    assert not robot.sense()["torso_touched"]
    robot.write_positions(np.zeros(18))
    robot.clock.sleep(1.0)
    assert robot.sense()["upright"] > 0.99
    assert robot.world.body_pose()[0][2] == pytest.approx(start_height, abs=0.01)


def test_a_fixed_base_arm_never_lies_capsized():
    with sim.make_robot("arm") as arm:
        assert not arm.capsized()


@pytest.mark.parametrize("right", [True, False])
def test_a_trial_sets_a_capsized_robot_back_on_its_feet_before_the_gait_runs(robot, right):
    """A hexapod on its back scores about nothing with any gait: without righting, one gait that flips the
    robot spoils every later trial of the session (IT&E's and the baselines' alike)."""
    turn_over(robot)
    trial = run_trial(robot, Hexapod36(TRIPOD_PARAMS), 3.0, right=right)
    forward = trial.trajectory.final_pose[0]
    assert trial.righted == right and robot.capsized() != right
    assert forward > 0.3 if right else abs(forward) < 0.05
    if right:  # standing now: nothing to do
        assert not run_trial(robot, Hexapod36(TRIPOD_PARAMS), 0.3).righted
