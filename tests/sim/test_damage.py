"""Damage conditions change what their docstrings say they change, and compose."""

import math

import mujoco
import numpy as np
import pytest

import sim
from sim import hexapod
from sim.damage import ARM_CONDITIONS, C1, C2, C3, C4, C5, C6, Offset, Stuck, parse


def _geom(model, name):
    return model.geom(name)


def _tip_depth(model, leg):
    """How far below the ankle axis the tip of the leg's foot is."""
    foot = _geom(model, hexapod.foot_geom(leg))
    return foot.size[0] - foot.pos[2]


def test_c2_halves_the_tibia():
    intact, damaged = sim.build("hexapod").model, sim.build("hexapod", C2(3)).model
    assert _tip_depth(intact, 3) == pytest.approx(hexapod.TIBIA_LENGTH)
    assert _tip_depth(damaged, 3) == pytest.approx(hexapod.TIBIA_LENGTH / 2)
    assert _tip_depth(damaged, 2) == pytest.approx(hexapod.TIBIA_LENGTH)
    name = hexapod.tibia_geom(3)
    assert damaged.body_mass[_geom(damaged, name).bodyid] == pytest.approx(hexapod.TIBIA_MASS / 2)


def test_c3_removes_the_servo_torque_of_one_leg_only():
    model = sim.build("hexapod", C3(4)).model
    gains = model.actuator_gainprm[:, 0]
    assert np.all(gains[12:15] == 0) and np.all(gains[:12] > 0) and np.all(gains[15:] > 0)
    assert np.all(model.dof_damping[6 + 12: 6 + 15] > 0)  # the gearbox still resists


def test_c4_and_c5_remove_legs_and_their_servos():
    one = sim.build("hexapod", C4(0))
    two = sim.build("hexapod", C5(2, 5))
    assert one.model.nu == 15 and two.model.nu == 12
    assert one.missing_legs == (0,) and two.missing_legs == (2, 5)
    assert mujoco.mj_name2id(one.model, mujoco.mjtObj.mjOBJ_BODY, "leg0_coxa") == -1
    assert list(two.foot_sensor_adr >= 0) == [True, True, False, True, True, False]


def test_c6_replaces_the_tip_with_a_shorter_fatter_slippery_cap():
    model = sim.build("hexapod", C6(1)).model
    assert _geom(model, hexapod.foot_geom(1)).size[0] == pytest.approx(0.015)
    assert _tip_depth(model, 1) == pytest.approx(hexapod.TIBIA_LENGTH - 0.02)
    pair = model.pair("floor_leg1")
    assert pair.friction[0] == pytest.approx(0.4)
    assert model.pair("floor_leg0").friction[0] == pytest.approx(1.0)


def test_damage_composes_and_parses_from_cli_strings():
    assert parse("C4", legs=[2]) == (C4(2),)
    assert parse("C5", legs=[1, 4]) == (C5(1, 4),)
    assert parse("C3:1+C4:2") == (C3(1), C4(2))
    assert parse("stuck2+offset5") == (Stuck(2), Offset(5))
    assert parse("C1") == (C1(),)
    combined = sim.build("hexapod", [C3(1), C4(2)])
    assert combined.model.nu == 15 and combined.model.actuator_gainprm[3, 0] == 0
    assert combined.damage_name == "C3:1+C4:2"
    for bad in ("C4", "C9", "stuckx", "C5:1"):
        with pytest.raises(ValueError):
            parse(bad)
    with pytest.raises(ValueError):
        sim.build("arm", C4(1))


def test_there_are_fourteen_arm_conditions():
    assert len(ARM_CONDITIONS) == 14
    assert ARM_CONDITIONS["stuck2+offset4"] == (Stuck(2), Offset(4))
    assert {c.joint for cs in ARM_CONDITIONS.values() for c in cs} == {2, 3, 4, 5}


def _reach(damage, params):
    robot = sim.make_robot("arm", damage=damage)
    from controllers import ArmPosture, run_episode

    traj = run_episode(robot, ArmPosture(params), 3.0)
    return robot, traj


def test_stuck_joint_holds_45_degrees_whatever_the_command():
    params = np.full(8, 0.2)
    robot, traj = _reach(Stuck(3), params)
    q = robot.world.data.qpos
    assert q[3] == pytest.approx(math.pi / 4, abs=2e-3)
    assert traj.joint_positions[-1, 3] == pytest.approx(math.pi / 4, abs=2e-3)  # its reading is the stuck angle
    assert q[2] == pytest.approx(math.pi * (0.2 - 0.5), abs=5e-3)


def test_offset_joint_sits_45_degrees_off_but_reads_the_command():
    params = np.full(8, 0.6)
    robot, traj = _reach(Offset(5), params)
    command = math.pi * 0.1
    assert robot.world.data.qpos[5] == pytest.approx(command + math.pi / 4, abs=5e-3)
    assert traj.joint_positions[-1, 5] == pytest.approx(command, abs=5e-3)


@pytest.mark.parametrize("name", ["stuck4", "offset3", "offset2+stuck5"])
def test_mujoco_arm_reaches_where_the_damaged_kinematics_says(name):
    params = np.random.default_rng(3).random(8)
    robot, traj = _reach(name, params)
    expected = sim.ArmKinematics(name).evaluate(params[None]).endpoints[0]
    np.testing.assert_allclose(traj.sensed["end_effector"][-1, :2], expected, atol=5e-3)
