"""A port that goes away mid-session (emulator killed, adapter unplugged): one error, every servo still tried."""

import traceback

import pytest

from hal import Robot, shipped
from hal.dynamixel import DynamixelBus, DynamixelPort, PtyServer, ServoChain
from hal.dynamixel.transport import SerialTransport
from hal.errors import CommunicationError

from .conftest import chain_and_bus


@pytest.fixture
def server():
    chain = ServoChain.from_description(shipped("hexapod"), return_delay=0)
    server = PtyServer(chain).start()
    yield server
    server.stop()


@pytest.mark.parametrize("step", ["ping", "scan", "write", "set_baud"])
def test_every_operation_on_a_vanished_port_is_one_communication_error(server, step):
    port = DynamixelPort.open(server.path)
    assert port.ping(1).id == 1
    server.stop()
    action = {"ping": lambda: port.ping(1), "scan": port.scan, "set_baud": lambda: port.set_baud(57600),
              "write": lambda: port.write_register(1, "led", 1)}[step]
    with pytest.raises(CommunicationError, match="the port went away") as info:
        action()
    assert info.value.__suppress_context__ and "emulator still runs" in info.value.hint
    port.close()  # releasing a vanished port does not raise
    port.close()


def test_closing_the_bus_of_a_vanished_port_tries_every_servo_then_releases_and_reports(server):
    d = shipped("hexapod")
    bus = DynamixelBus(DynamixelPort(SerialTransport(server.path, d.bus.baud), d.bus.protocol), d.joints)
    bus.set_torque(True)
    tried = []
    read_register = bus.port.read_register

    def recording(servo_id, *args, **kw):
        tried.append(servo_id)
        return read_register(servo_id, *args, **kw)

    bus.port.read_register = recording
    server.stop()
    with pytest.raises(CommunicationError, match=r"torque off not confirmed on servo\(s\) 1, 2, .*, 18: .*went away"):
        bus.close()
    assert tried == list(range(1, 19)) and not bus.port.transport._serial.is_open
    bus.close()  # once is enough


def test_closing_a_robot_on_a_vanished_port_is_one_error_and_releases_the_port(server):
    d = shipped("hexapod")
    bus = DynamixelBus(DynamixelPort(SerialTransport(server.path, d.bus.baud), d.bus.protocol), d.joints)
    robot = Robot.from_description(d, bus)
    robot.enable()
    server.stop()
    with pytest.raises(CommunicationError, match="the port went away") as info:
        robot.close()
    shown = "".join(traceback.format_exception(info.value))
    assert "During handling" not in shown and "torque off not confirmed" not in shown
    assert not bus.port.transport._serial.is_open


def test_a_failed_torque_off_write_still_turns_every_servo_off_one_by_one():
    chain, bus = chain_and_bus()
    bus.set_torque(True)

    def broken(packet):
        raise CommunicationError("the torque-off SYNC WRITE failed")

    bus.port.send = broken
    bus.close()  # each servo confirmed off: nothing to report
    assert not any(s.torque for s in chain.servos)
