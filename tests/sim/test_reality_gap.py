"""The simulated real robot: its SEED[:SEVERITY] syntax, its draws, its servos, bus and sensors."""

import argparse
import math
import threading

import mujoco
import numpy as np
import pytest

import sim
from controllers import TRIPOD_PARAMS
from hal.description import shipped
from hal.errors import AdaptError
from hal.layouts import HEXAPOD_JOINTS
from sim import reality_gap as rg
from sim.backend import ReadingNoise
from sim.emulated import MujocoPlant
from sim.servo import MX28, TICK
from tools import cli
from tools.common import REALITY_GAP


@pytest.mark.parametrize("text, expected", [("3", (3, 1.0)), ("3:1.5", (3, 1.5)), ("0:0", (0, 0.0)),
                                            (" 7:2 ", (7, 2.0)), ("3:1", (3, 1.0))])
def test_seed_and_severity_parse(text, expected):
    assert rg.parse(text) == expected


@pytest.mark.parametrize("text", ["-1", "3:-1", "x", "3:y", "3:", "3:nan", "3:inf", "3:11", "1.5", str(2**32)])
def test_bad_gaps_are_refused_on_one_line_with_the_syntax(text):
    with pytest.raises(rg.RealityGapError) as err:
        rg.parse(text)
    assert isinstance(err.value, AdaptError) and "\n" not in err.value.one_line()
    assert "SEED[:SEVERITY]" in err.value.hint
    with pytest.raises(argparse.ArgumentTypeError):
        REALITY_GAP(text)


def test_the_argparse_type_gives_what_make_robot_takes():
    assert REALITY_GAP("3") == 3 and REALITY_GAP("3:1") == 3 and REALITY_GAP("3:1.50") == "3:1.5"
    assert rg.as_gap("3:1.5") == rg.RealityGap.draw(3, 1.5) == rg.as_gap(rg.RealityGap.draw(3, 1.5))
    assert rg.as_gap(3) == rg.RealityGap.draw(3) and rg.as_gap(None) is None
    assert rg.RealityGap.draw(3, 1.5).name == "3:1.5" and rg.RealityGap.draw(3).name == "3"
    with pytest.raises(rg.RealityGapError):
        rg.as_gap(-1)


@pytest.mark.parametrize("value", ["-1", "3:-1", "3:x"])
def test_the_command_line_refuses_a_bad_gap_on_one_line(capsys, value):
    assert cli.main(["sim", "run", "--duration", "0.1", "--reality-gap", value]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--reality-gap" in err and "SEED[:SEVERITY]" in err


def _model_bytes(model: mujoco.MjModel) -> bytes:
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return buffer.tobytes()


def test_severity_zero_is_the_learning_model_at_reference_physics():
    real = sim.build("hexapod", "C3:1", reality_gap="3:0")
    nominal = sim.build("hexapod", "C3:1", physics=sim.REFERENCE)
    assert real.physics == sim.REFERENCE and _model_bytes(real.model) == _model_bytes(nominal.model)
    assert real.latency_steps == 0 and real.gap.jitter == 0 and real.gap.joint_sigma == 0
    robot = sim.make_robot("hexapod", reality_gap="3:0", seed=1)
    robot.write_positions(np.full(18, 0.1))
    assert np.all(robot.world.targets() == 0.1)  # no delay
    robot.clock.sleep_until(0.1)
    np.testing.assert_array_equal(robot.read_positions(), robot.world.positions())  # no noise
    assert robot.pose().covariance.sum() == 0.0


def test_the_real_robot_runs_the_reference_physics_unless_told_otherwise():
    assert sim.build("hexapod", reality_gap=1).physics == sim.REFERENCE
    assert sim.build("hexapod").physics == sim.FAST
    assert sim.build("hexapod", reality_gap=1, physics=sim.FAST).physics == sim.FAST


def test_a_seed_gives_one_robot_and_severity_scales_every_magnitude():
    a, b = rg.RealityGap.draw(3), rg.RealityGap.draw(3)
    assert a == b and a != rg.RealityGap.draw(4)
    assert sim.build("hexapod", reality_gap=3).model_hash == sim.build("hexapod", reality_gap="3:1").model_hash
    twice = rg.RealityGap.draw(3, 2.0)
    for name in ("servo_gain", "servo_torque", "servo_speed", "mass_scales"):  # factors: logs double
        np.testing.assert_allclose(np.log(getattr(twice, name)), 2 * np.log(getattr(a, name)))
    for name in ("servo_deadband", "servo_backlash", "com_offset"):  # amounts double
        np.testing.assert_allclose(getattr(twice, name), 2 * np.array(getattr(a, name)))
    for name in ("latency", "jitter", "slope", "joint_sigma", "odometry_position_sigma"):
        assert getattr(twice, name) == pytest.approx(2 * getattr(a, name))
    assert math.log(twice.floor_timeconst) == pytest.approx(2 * math.log(a.floor_timeconst))


def test_draws_lie_within_their_documented_ranges():
    for seed in range(20):
        g = rg.RealityGap.draw(seed)
        for name, (lo, hi) in [("servo_gain", rg.GAIN_RANGE), ("servo_torque", rg.TORQUE_RANGE),
                               ("servo_speed", rg.SPEED_RANGE), ("mass_scales", rg.MASS_RANGE),
                               ("servo_deadband", rg.DEADBAND_RANGE), ("servo_backlash", rg.BACKLASH_RANGE)]:
            values = np.array(getattr(g, name))
            assert np.all((values >= lo) & (values <= hi)), name
        assert rg.FRICTION_RANGE[0] <= g.friction_scale <= rg.FRICTION_RANGE[1]
        assert rg.LATENCY_RANGE[0] <= g.latency <= rg.LATENCY_RANGE[1] and g.jitter == rg.JITTER
        assert 0 <= g.slope <= rg.SLOPE and max(map(abs, g.com_offset)) <= rg.COM_OFFSET


def test_every_servo_of_the_real_robot_differs_from_the_others_and_from_the_datasheet():
    nominal = sim.build("hexapod").model
    real = sim.build("hexapod", reality_gap=3)
    m, gap = real.model, real.gap
    kp = m.actuator_gainprm[:, 0]
    assert len(np.unique(kp)) == 18 and np.all(nominal.actuator_gainprm[:, 0] == MX28.kp)
    for i in range(18):
        servo = gap.servo(i, MX28)
        dof = real.dof_adr[i]
        assert kp[i] == pytest.approx(servo.kp) and m.actuator_biasprm[i, 1] == pytest.approx(-servo.kp)
        assert m.actuator_forcerange[i, 1] == pytest.approx(servo.stall_torque)
        assert m.dof_damping[dof] == pytest.approx(servo.back_emf)
        assert m.dof_frictionloss[dof] == pytest.approx(servo.kp * servo.deadband)
        play = m.jnt_range[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{HEXAPOD_JOINTS[i]}_backlash")]
        assert play[1] == pytest.approx(gap.servo_backlash[i] * MX28.datasheet_backlash / 2)
    assert len(np.unique(m.actuator_forcerange[:, 1])) == 18 and len(np.unique(m.dof_damping[real.dof_adr])) == 18
    assert m.nq == nominal.nq + 18  # one play hinge per servo


def test_body_and_floor_are_perturbed_and_damage_keeps_the_others_draws():
    nominal = sim.build("hexapod", physics=sim.REFERENCE).model
    real = sim.build("hexapod", reality_gap=3)
    m, gap = real.model, real.gap
    assert m.body_mass.sum() != pytest.approx(nominal.body_mass.sum(), abs=1e-6)
    assert m.pair("floor_leg0").friction[0] == pytest.approx(gap.friction_scale)
    np.testing.assert_allclose(m.pair_solref[0], [0.02 * gap.floor_timeconst, gap.floor_dampratio])
    assert np.linalg.norm(m.opt.gravity) == pytest.approx(9.81)
    assert math.acos(-m.opt.gravity[2] / 9.81) == pytest.approx(gap.slope)
    torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso")
    np.testing.assert_allclose(m.body_ipos[torso, :2], gap.com_offset, atol=1e-9)
    damaged = sim.build("hexapod", "C4:0", reality_gap=3)  # a removed leg shifts no other part's draws
    np.testing.assert_allclose(damaged.model.actuator_gainprm[:, 0], m.actuator_gainprm[3:, 0])
    unpowered = sim.build("hexapod", "C3:0", reality_gap=3).model  # damage applies to the varied servos
    assert np.all(unpowered.actuator_gainprm[:3, 0] == 0) and np.all(unpowered.actuator_gainprm[3:, 0] == m.actuator_gainprm[3:, 0])


def test_commands_reach_the_servos_after_the_latency_and_a_jitter_per_command():
    robot = sim.make_robot("hexapod", reality_gap=4)
    world = robot.world
    gap, dt = world.sim.gap, world.timestep
    per_tick, n = int(round(0.03 / dt)), 40
    acting = []  # the target the servos act on, step by step
    for k in range(n):  # one command per 30-ms tick, each a new value
        robot.write_positions(np.full(18, 0.001 * (k + 1)))
        for _ in range(per_tick):
            world.step()
            acting.append(world.targets()[0])
    acting = np.array(acting)
    arrived = np.array([np.flatnonzero(np.isclose(acting, 0.001 * (k + 1)))[0] for k in range(n - 3)])
    sent = np.arange(n - 3) * per_tick
    delays = (arrived - sent) * dt
    assert delays.min() >= gap.latency - dt and delays.max() <= gap.latency + gap.jitter + dt
    assert len(np.unique(arrived - sent)) > 3  # the delay changes from command to command
    batched = world.sim.command_delays().arrivals(np.arange(n) * per_tick)[: n - 3]  # the batch's view of the bus
    np.testing.assert_array_equal(batched, arrived)


def test_command_delays_keep_the_order_and_deliver_a_transaction_at_once():
    delays = rg.CommandDelays(0.002, latency=0.01, jitter=0.05, seed=1)
    sent = np.arange(300)  # a command every step: later ones may not overtake earlier ones
    arrive = delays.arrivals(sent)
    assert np.all(np.diff(arrive) >= 0) and np.all(arrive >= sent + 5)
    one_by_one = rg.CommandDelays(0.002, latency=0.01, jitter=0.05, seed=1)
    np.testing.assert_array_equal([one_by_one.arrival(int(s)) for s in sent], arrive)
    servo_by_servo = rg.CommandDelays(0.002, latency=0.01, jitter=0.05, seed=1)  # a sync write, as emulated
    assert [servo_by_servo.arrival(0) for _ in range(18)] == [arrive[0]] * 18
    assert servo_by_servo.arrival(1) == arrive[1]
    np.testing.assert_array_equal(delays.arrivals(np.repeat(sent[:5], 3)), np.repeat(arrive[:5], 3))


def test_joint_readings_are_noisy_on_the_real_robot_only():
    real = sim.make_robot("hexapod", reality_gap=4, seed=1)
    learning = sim.make_robot("hexapod", seed=1)
    errors = []
    for _ in range(300):
        real.world.step()
        learning.world.step()
        errors.append(real.read_positions() - real.world.positions())
        np.testing.assert_array_equal(learning.read_positions(), learning.world.positions())
    errors = np.array(errors)
    assert real.world.sim.gap.joint_sigma == TICK and errors.std() == pytest.approx(TICK, rel=0.1)
    assert np.all(errors != 0)
    # An encoder sampled at one instant: reads within a step agree, state and positions alike.
    np.testing.assert_array_equal(real.read_state().position, real.read_positions())
    damaged = sim.make_robot("hexapod", "C4:2", reality_gap=4, seed=1)
    damaged.world.step()
    assert np.all(damaged.read_positions()[6:9] == 0.0)  # a removed leg's servos still read 0
    poses = np.array([[p.x, p.y, p.yaw] for p in (real.pose() for _ in range(300))])
    np.testing.assert_allclose(poses.std(axis=0), [0.01, 0.01, 0.01], rtol=0.2)


def test_the_emulated_servos_read_the_same_noise_as_the_hal_bus():
    robot = sim.make_robot("hexapod", reality_gap=4, seed=1)
    world = robot.world
    joints = shipped("hexapod").joints
    plant = MujocoPlant(world, joints, threading.RLock(), ReadingNoise(world.sim.gap.joint_sigma, seed=1))
    quiet = MujocoPlant(world, joints, threading.RLock())
    for _ in range(3):
        world.step()
        noisy, exact = plant.present(range(18)), quiet.present(range(18))
        hal = robot.read_positions()
        for i, joint in enumerate(joints):
            assert joint.to_joint(noisy[i].position) == pytest.approx(hal[i], abs=1e-12)
            assert joint.to_joint(exact[i].position) == pytest.approx(world.positions([joint.name])[0], abs=1e-12)


def test_the_real_robot_walks_less_far_than_the_learning_model():
    learning = sim.BatchSimulator(nthread=2).evaluate(TRIPOD_PARAMS[None])
    real = sim.BatchSimulator(reality_gap=1, nthread=2).evaluate(TRIPOD_PARAMS[None])
    assert real.valid[0] and 0.3 * learning.forward[0] < real.forward[0] < learning.forward[0]
