"""Robots imported from a MuJoCo model of their own (``sim.import_robot``): gymnasium's ant, which this project
did not write, and a small URDF quadruped. The HAL, the batched simulator, damage and the reality gap work
on them as on the shipped robots."""

from __future__ import annotations

import dataclasses
import pickle
import re

import mujoco
import numpy as np
import pytest

import sim
from controllers import run_episode
from hal.description import shipped
from sim.damage import DamageError, parse_model
from tests.sim import quadruped


@pytest.fixture(scope="module")
def ant() -> sim.ImportedRobot:
    pytest.importorskip("gymnasium")
    return sim.import_robot(description="ant")


@pytest.fixture(scope="module")
def quad(tmp_path_factory) -> sim.ImportedRobot:
    return sim.import_robot(description=quadruped.write(tmp_path_factory.mktemp("quad")))


def test_the_ant_gets_position_servos_within_its_description_limits(ant):
    assert any("replaced the motor actuators" in note for note in ant.notes)
    built = sim.build(ant)
    model, desc = built.model, shipped("ant")
    assert model.nu == len(desc.joints) and model.opt.timestep == sim.FAST.timestep
    for joint in desc.joints:
        act = model.actuator(joint.name)
        assert act.trnid[0] == model.joint(joint.name).id
        assert model.actuator_gaintype[act.id] == mujoco.mjtGain.mjGAIN_FIXED
        assert model.actuator_biastype[act.id] == mujoco.mjtBias.mjBIAS_AFFINE
        kp = -act.biasprm[1]
        assert kp == 300.0 and act.gainprm[0] == joint.sign * kp and act.biasprm[0] == pytest.approx(kp * joint.offset)
        np.testing.assert_array_equal(act.ctrlrange, joint.limits)  # commands are the description's angles
        low, high = model.joint(joint.name).range  # the model's own range holds the calibrated limits
        assert low - 1e-9 <= min(joint.to_servo(v) for v in joint.limits)
        assert max(joint.to_servo(v) for v in joint.limits) <= high + 1e-9
    assert built.foot_sensor_adr.shape == (4,) and (built.foot_sensor_adr >= 0).all()
    assert len(built.leg_sensor_adr) == 6 and built.torso_sensor_adr >= 0
    assert built.fly_away_height > 0.9  # its body rests near 0.5 m: the hexapod's 0.5-m ceiling would kill it


def test_the_ant_reads_and_is_commanded_in_its_calibrated_angles(ant):
    robot = sim.make_robot(ant)
    with robot:
        assert robot.joint_names == shipped("ant").joint_names
        np.testing.assert_allclose(robot.read_positions(), 0.0, atol=0.03)  # settled at the neutral pose
        target = np.where(np.char.startswith(np.array(robot.joint_names), "ankle"), 0.2, 0.0)
        robot.write_positions(target)
        robot.clock.sleep_until(1.0)
        np.testing.assert_allclose(robot.read_positions(), target, atol=0.03)
        world = robot.world
        ankle_2 = world.sim.qpos_adr[robot.joint_names.index("ankle_2")]
        assert world.data.qpos[ankle_2] == pytest.approx(-0.2 - np.radians(50), abs=0.03)  # sign -1, offset -50 deg
        assert robot.odometry is not None and robot.camera is not None and robot.frame().image.shape == (480, 640, 3)
        assert robot.sense()["contacts"].shape == (4,)


def test_the_periodic_gait_walks_the_ant_and_its_episodes_describe_four_feet(ant):
    simulator = sim.BatchSimulator(ant, duration=3.0, nthread=2)
    assert simulator.controller == "periodic" and simulator.n_params == 24 and simulator.feet == 4
    episodes = simulator.evaluate(np.random.default_rng(0).random((24, 24)))
    assert episodes.duty_factor.shape == (24, 4) and episodes.contacts.shape == (24, 4, 100)
    assert episodes.orientation.shape == (24, 6) and episodes.endpoint.shape == (24, 2)
    assert episodes.valid.mean() > 0.8
    assert episodes.forward[episodes.valid].max() > 0.3  # some gait walks forward


@pytest.mark.parametrize("damage, gap", [(None, None), ("remove:front_left+weak:hip_2=0.5", 4)])
def test_hal_path_and_batched_path_agree_on_the_ant(ant, damage, gap):
    """The same model, start state, held targets and bus delays on both paths (as the hexapod's test)."""
    params = np.random.default_rng(7).random(24)
    expected = sim.BatchSimulator(ant, duration=2.0, damage=damage, reality_gap=gap, nthread=1).evaluate(params[None])
    robot = sim.make_robot(ant, damage=damage, reality_gap=gap)
    poses = []
    trajectory = run_episode(robot, ant.gait(params, robot.world.sim.missing_legs), 2.0,
                             on_tick=lambda k, t: poses.append(robot.world.planar_pose()))
    trajectory.poses = np.array(poses)
    got = sim.EpisodeBatch.from_trajectory(trajectory, robot.world.sim.missing_legs, robot.world.sim.fly_away_height)
    for name in ("forward", "displacement", "yaw", "orientation"):
        np.testing.assert_allclose(getattr(got, name), getattr(expected, name), atol=1e-9, rtol=0, err_msg=name)
    np.testing.assert_array_equal(got.contacts, expected.contacts)
    np.testing.assert_array_equal(got.valid, expected.valid)


def test_a_robot_that_cannot_stand_is_told_so(ant):
    assert sim.model.resting_contacts(sim.build(ant)) == []
    legless = "+".join(f"remove:{leg.name}" for leg in ant.legs)
    assert sim.model.resting_contacts(sim.build(ant, damage=legless)) == ["the torso touches the floor"]


def test_damage_by_the_description_s_names(ant):
    intact = sim.build(ant)
    conditions = parse_model("remove:front_left+lock:hip_2+offset:ankle_2=0.1+weak:hip_3=0+friction:back=0.25", ant)
    assert [c.name for c in conditions] == ["remove:front_left", "lock:hip_2=0", "offset:ankle_2=0.1", "weak:hip_3=0",
                                            "friction:back=0.25"]
    assert [c.legs for c in conditions] == [(0,), (1,), (1,), (2,), (2,)]
    damaged = sim.build(ant, damage=conditions)
    assert damaged.missing_legs == (0,) and damaged.foot_sensor_adr[0] == -1
    assert not damaged.present[:2].any() and damaged.present[2:].all()  # front_left's joints are gone
    assert damaged.model.neq == intact.model.neq + 1 and damaged.model.actuator("hip_2").gainprm[0] == 0
    assert damaged.model.actuator("hip_3").biasprm[1] == 0
    pair = damaged.model.pair("floor_third_ankle_geom")
    assert pair.friction[0] == pytest.approx(0.25 * intact.model.pair("floor_third_ankle_geom").friction[0])
    assert damaged.reading_offset[3] == pytest.approx(-0.1 + shipped("ant").joint("ankle_2").offset)  # sign -1
    episodes = sim.BatchSimulator(ant, duration=1.0, damage=conditions, nthread=1).evaluate(np.full((1, 24), 0.5))
    assert episodes.duty_factor[0, 0] == 0.0 and np.isfinite(episodes.forward).all()


@pytest.mark.parametrize("text, match", [
    ("remove:middle_left", "no leg or body 'middle_left'.*its legs: front_left"),
    ("remove:torso", "the torso carries the whole robot"),
    ("lock:knee_1", "no joint 'knee_1'.*hip_1, ankle_1"),
    ("weak:hip_1=1.5", "must lie in 0..1"),
    ("offset:hip_1", "offset needs a value"),
    ("friction:nowhere=0.5", "no leg or geom 'nowhere'"),
    ("C4:2", "unknown damage 'C4:2'"),
])
def test_damage_errors_are_one_line_and_name_what_the_robot_has(ant, text, match):
    with pytest.raises(DamageError) as error:
        parse_model(text, ant)
    assert re.search(match, error.value.one_line()) and "\n" not in error.value.one_line()


def test_the_reality_gap_reaches_an_imported_robot(ant):
    nominal, real = sim.build(ant), sim.build(ant, reality_gap=3)
    assert real.timestep == sim.REFERENCE.timestep and real.latency_steps > 0
    assert not np.allclose(real.model.body_mass, nominal.model.body_mass)
    assert not np.allclose(-real.model.actuator_biasprm[:, 1], -nominal.model.actuator_biasprm[:, 1])  # servo gains
    assert not np.allclose(real.model.pair_friction[:, 0], nominal.model.pair_friction[:, 0])
    robot = sim.make_robot(ant, reality_gap=3, seed=1)
    assert robot.odometry.position_sigma > 0


def test_a_urdf_gets_a_floor_a_free_base_and_servos(quad):
    assert quad.free_body == "base" and quad.lift > 0.1
    assert {"gave base a free joint: the model's base was fixed to the world", "added a floor: the model has none"} <= set(quad.notes)
    built = sim.build(quad)
    assert built.model.geom("floor").type == mujoco.mjtGeom.mjGEOM_PLANE and built.model.nu == 8
    assert built.init_state[1 + built.root_qpos_adr + 2] > 0.1  # standing on its feet
    episodes = sim.BatchSimulator(quad, duration=2.0, nthread=1).evaluate(np.random.default_rng(2).random((8, 24)))
    assert episodes.valid.any() and (episodes.duty_factor[episodes.valid] > 0).any()


def test_batched_simulators_of_imported_robots_pickle_as_a_recipe(quad):
    simulator = sim.BatchSimulator(quad, duration=1.0, nthread=1)
    params = np.random.default_rng(3).random((2, 24))
    first = simulator.evaluate(params)
    clone = pickle.loads(pickle.dumps(simulator))
    assert clone._sim is None
    again = clone.evaluate(params)
    assert all(np.array_equal(getattr(first, f.name), getattr(again, f.name)) for f in dataclasses.fields(first))


@pytest.mark.parametrize("edit, match", [
    ({"joints": [f"{j}{i}_joint" for i in range(4) for j in ("hip", "knee")][:-1] + ["ankle3_joint"]},
     "joint ankle3_joint of .* is not in the model"),
    ({"foot": "toe{i}"}, "leg leg0's foot 'toe0' is neither a geom nor a body"),
    ({"servo": False}, "joint hip0_joint has no actuator in the model and the description no \\[servo\\]"),
    ({"model": "missing.urdf"}, "model file .*missing.urdf does not exist"),
    ({"model": "nosuchpackage:robot.xml"}, "the package nosuchpackage of model nosuchpackage:robot.xml is not installed"),
    ({"model": None}, "names no MuJoCo model"),
])
def test_a_model_and_description_that_do_not_fit_are_refused_on_one_line(tmp_path, edit, match):
    path = quadruped.write(tmp_path, **edit)
    with pytest.raises(sim.ModelError, match=match) as error:
        sim.import_robot(description=path)
    assert "\n" not in error.value.one_line()


def test_limits_outside_the_model_s_range_are_refused(tmp_path):
    path = quadruped.write(tmp_path)
    path.write_text(path.read_text().replace("limits = [-0.3, 0.3]", "limits = [-0.3, 0.9]", 1))
    with pytest.raises(sim.ModelError, match="hip0_joint: limits .* outside its range"):
        sim.import_robot(description=path)


def test_the_model_s_own_position_servos_are_kept_without_a_servo_table(tmp_path):
    """An MJCF with position actuators and a floor of its own, given on the command line (``model=``)."""
    path = quadruped.write(tmp_path, servo=False)
    spec = mujoco.MjSpec.from_file(str(tmp_path / "quad.urdf"))
    spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1])
    spec.body("base").add_freejoint()
    spec.body("base").pos = [0, 0, 0.2]
    for joint in spec.joints:
        if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
            act = spec.add_actuator(target=joint.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=6.0)
    spec.compile()
    (tmp_path / "quad.xml").write_text(spec.to_xml())
    robot = sim.import_robot(tmp_path / "quad.xml", path)
    assert robot.notes == () and robot.free_body is None
    built = sim.build(robot)
    assert built.model.geom("floor").size[0] == 5  # its own floor, under the common name
    np.testing.assert_allclose(-built.model.actuator_biasprm[:, 1], 6.0)


def test_the_warp_engine_runs_an_imported_robot(ant):
    pytest.importorskip("mujoco_warp")
    params = np.random.default_rng(0).random((4, 24))
    warp = sim.BatchSimulator(ant, duration=1.0, engine="warp", device="cpu", worlds=4).evaluate(params)
    cpu = sim.BatchSimulator(ant, duration=1.0, nthread=1).evaluate(params)
    np.testing.assert_array_equal(warp.valid, cpu.valid)
    assert np.median(np.abs(warp.duty_factor - cpu.duty_factor)) <= 0.05
    assert np.median(np.abs(warp.forward - cpu.forward)) < 0.05
