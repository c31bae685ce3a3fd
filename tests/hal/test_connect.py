"""Opening a physical robot from its description: dispatch on the bus type, clear errors otherwise."""

import dataclasses

import pytest

from hal import ConfigurationError, PortError, shipped
from hal.connect import open_bus, open_robot
from hal.description import OdometryConfig
from hal.dynamixel import PtyServer, ServoChain


def test_a_simulated_bus_type_points_to_the_simulator():
    desc = dataclasses.replace(shipped("arm"), bus=dataclasses.replace(shipped("arm").bus, type="mujoco"))
    with pytest.raises(ConfigurationError, match="bus.type") as info:
        open_bus(desc)
    assert "sim.make_robot" in info.value.one_line()


def test_marker_odometry_needs_a_camera_section():
    desc = dataclasses.replace(shipped("arm"), odometry=OdometryConfig())
    with pytest.raises(ConfigurationError, match="camera"):
        open_robot(desc)


def test_can_robot_on_a_missing_channel_says_so():
    arm = shipped("arm")
    joints = tuple(dataclasses.replace(j, model="AK80-9") for j in arm.joints)
    desc = dataclasses.replace(arm, bus=dataclasses.replace(arm.bus, type="can", port="can-missing"), joints=joints)
    with pytest.raises(PortError) as info:
        open_robot(desc)
    assert "can-missing" in str(info.value)


def test_the_bus_stamps_its_readings_with_the_robots_clock():
    d = shipped("arm")
    with PtyServer(ServoChain.from_description(d, return_delay=0)) as server, open_robot(d, port=server.path) as robot:
        assert robot.bus.clock is robot.clock
        before = robot.clock.now()
        assert before <= robot.read_state().timestamp <= robot.clock.now()
