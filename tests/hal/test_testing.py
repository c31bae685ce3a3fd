"""hal.testing: the emulated chain's virtual clock drives the mechanics, the bus's timeouts and its waits."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hal import shipped
from hal.errors import AdaptError, ConfigurationError, MissingServo
from hal.testing import EmulatedChain, VirtualClock, description_of


def test_the_virtual_clock_moves_only_forward_and_only_when_waited_on():
    clock = VirtualClock()
    clock.sleep(0.5)
    clock.sleep_until(0.2)
    assert clock.now() == clock() == 0.5
    clock.advance(1.0)
    assert clock.now() == 1.5
    with pytest.raises(ValueError):
        clock.advance(-1.0)


def test_motion_follows_the_clock_not_the_wall():
    chain = EmulatedChain(shipped("arm"), speed=1.0)
    robot = chain.robot()
    robot.enable()
    robot.write_positions(np.full(8, 0.5))
    time.sleep(0.05)  # wall time passes: the servos do not move
    assert np.allclose(robot.read_positions(), 0.0, atol=0.01)
    robot.clock.sleep(0.25)
    assert np.allclose(chain.joint_positions(), 0.25, atol=0.01)
    robot.clock.sleep(1.0)
    assert np.allclose(robot.read_positions(), 0.5, atol=0.002)
    robot.close()


def test_a_reboot_waits_on_the_virtual_clock():
    chain = EmulatedChain(shipped("arm"))
    bus = chain.bus()
    bus.set_torque(True)
    chain.faults.latch("joint2", "overheating")
    assert bus.read_state().errors[2] == ("overheating",)
    wall = time.perf_counter()
    assert bus.recover("joint2") == ("overheating",)  # REBOOT, then pings until the servo has booted
    assert time.perf_counter() - wall < 0.05 < chain.clock.now()
    assert bus.read_state().errors[2] == ()
    bus.close()


def test_late_replies_time_out_and_are_retried():
    chain = EmulatedChain(shipped("arm"))
    bus = chain.bus()
    chain.faults.delay(1.0, count=2)  # far past the port's timeout
    assert bus.read_positions().shape == (8,)
    assert chain.clock.now() < 0.1  # two timeouts, not the second the replies were held back
    chain.faults.remove(3)
    with pytest.raises(MissingServo):
        bus.read_positions()
    chain.faults.clear()
    assert bus.read_positions().shape == (8,)
    bus.close()


def test_faults_name_joints_of_the_description():
    chain = EmulatedChain(shipped("arm"))
    with pytest.raises(ConfigurationError, match="joint: expected one of joint0"):
        chain.faults.remove("elbow")
    with pytest.raises(ConfigurationError, match="servo id"):
        chain.faults.drop(joints=[42])
    with pytest.raises(AdaptError, match="no hardware error named"):
        chain.faults.latch("joint1", "tired")
    with pytest.raises(ConfigurationError):
        chain.place(elbow=0.1)


def test_only_a_wall_clock_chain_is_served_on_a_pseudo_terminal():
    with pytest.raises(AdaptError, match="virtual clock"):
        EmulatedChain(shipped("arm")).serve()


def test_descriptions_by_name_file_or_object(tmp_path):
    arm = shipped("arm")
    path = tmp_path / "mine.toml"
    path.write_text(arm.to_toml())
    assert description_of(arm) is arm
    assert description_of("arm").joint_names == description_of(path).joint_names == arm.joint_names
