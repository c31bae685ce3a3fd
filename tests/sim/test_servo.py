"""The servo model on a one-joint MuJoCo model: P gain, torque-speed curve, deadband and backlash."""

import math

import mujoco
import numpy as np
import pytest

from sim import servo
from sim.servo import MX28, TICK, Servo, backlash_joint

LIMIT = 100.0  # rad: a joint that never reaches its stops


def _one_joint(motor: Servo) -> tuple[mujoco.MjModel, mujoco.MjData]:
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.option.gravity = [0, 0, 0]
    spec.option.timestep = 0.002
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    body = spec.worldbody.add_body(name="horn")
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, 0.05, 0, 0], size=[0.01, 0, 0], mass=0.05)
    motor.add(spec, body, "j", [0, 0, 1], LIMIT)
    model = spec.compile()
    return model, mujoco.MjData(model)


def _torque(model: mujoco.MjModel, data: mujoco.MjData, goal: float, speed: float) -> float:
    """Net torque on the joint (actuator plus back-EMF) at rest position 0 and ``speed``."""
    data.qpos[:] = 0.0
    data.qvel[:] = 0.0
    data.qvel[0] = speed
    data.ctrl[0] = goal
    mujoco.mj_forward(model, data)
    return float(data.actuator_force[0] + data.qfrc_damper[0])


def test_gain_is_the_datasheet_p_gain_in_si_units():
    # 850 / 128 PWM units per tick, 885 units = stall torque: 2.5 N m x 6.64 / 885 per tick.
    assert MX28.kp == pytest.approx(2.5 * (850 / 128) / 885 / TICK)
    assert MX28.kp == pytest.approx(12.23, abs=0.01)
    assert MX28.back_emf == pytest.approx(2.5 / (55 * 2 * math.pi / 60))
    assert servo.XM430_W350.kp == pytest.approx(4.1 * (800 / 128) / 885 / TICK)


def test_torque_falls_linearly_from_stall_at_rest_to_zero_at_no_load_speed():
    model, data = _one_joint(MX28)
    far = 10.0  # rad: the P term saturates
    assert _torque(model, data, far, 0.0) == pytest.approx(MX28.stall_torque)
    assert _torque(model, data, far, MX28.no_load_speed / 2) == pytest.approx(MX28.stall_torque / 2)
    assert _torque(model, data, far, MX28.no_load_speed) == pytest.approx(0.0, abs=1e-12)
    assert _torque(model, data, -far, 0.0) == pytest.approx(-MX28.stall_torque)
    # Below saturation the servo is a spring of stiffness kp.
    assert _torque(model, data, 0.05, 0.0) == pytest.approx(MX28.kp * 0.05)


def test_an_unloaded_servo_runs_at_its_no_load_speed():
    model, data = _one_joint(MX28)
    data.ctrl[0] = 50.0
    for _ in range(500):  # 1 s
        mujoco.mj_step(model, data)
    assert data.qvel[0] == pytest.approx(MX28.no_load_speed, rel=1e-3)


def test_deadband_stops_the_servo_short_of_its_goal():
    band = 4 * TICK
    model, data = _one_joint(MX28.varied(deadband=band))
    data.ctrl[0] = 0.5 * band  # inside the band: the servo stays where it is
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert abs(data.qpos[0]) < 0.1 * band
    data.ctrl[0] = 0.2  # far: it moves, and stops within the band of the goal
    for _ in range(1000):
        mujoco.mj_step(model, data)
    assert 0.2 - 1.1 * band < data.qpos[0] < 0.2
    ideal, ideal_data = _one_joint(MX28)
    assert ideal.dof_frictionloss[0] == 0.0 and model.dof_frictionloss[0] == pytest.approx(MX28.kp * band)


def test_backlash_lets_the_output_move_by_the_play():
    play = 3 * MX28.datasheet_backlash
    pushed = []
    for motor in (MX28, MX28.varied(backlash=play)):
        model, data = _one_joint(motor)
        data.xfrc_applied[1, 5] = -0.5  # N m about z on the horn
        for _ in range(1000):
            mujoco.mj_step(model, data)
        pushed.append(float(data.qpos.sum()))  # servo joint plus play: what the encoder reads
    assert pushed[0] == pytest.approx(-0.5 / MX28.kp, rel=1e-2)
    assert pushed[1] - pushed[0] == pytest.approx(-play / 2, rel=0.05)  # the gear stop is stiff, not rigid
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body()
    MX28.varied(backlash=play).add(spec, body, "j", [0, 0, 1], 1.0)
    np.testing.assert_allclose(spec.joint(backlash_joint("j")).range, [-play / 2, play / 2])


def test_variations_scale_gain_torque_and_speed():
    varied = MX28.varied(gain=1.1, torque=0.9, speed=1.2)
    assert varied.kp == pytest.approx(MX28.kp * 1.1 * 0.9)  # a weaker motor gives less torque per tick
    assert varied.stall_torque == pytest.approx(2.25)
    assert varied.back_emf == pytest.approx(MX28.back_emf * 0.9 / 1.2)
