"""The bus against the emulator: calibration, the fastest reads, and every injected fault."""

import dataclasses
import math
import threading
import time
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hal import ConfigurationError, CorruptPacket, MissingServo, PortNotFound, Robot, shipped
from hal.dynamixel import (
    DynamixelBus,
    DynamixelPort,
    LatencyTimerWarning,
    MemoryTransport,
    ServoChain,
    open_robot,
)
from hal.dynamixel.tables import RegisterError
from hal.dynamixel.transport import SerialTransport, port_lock, usb_latency_timer
from hal.errors import CommunicationError

from .conftest import FAST, chain_and_bus


def settle(bus, goals, timeout=2.0):
    bus.write_positions(goals)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if np.allclose(bus.read_positions(), goals, atol=3e-3):
            return
        time.sleep(0.01)
    raise AssertionError("did not reach the goals")


def test_read_modes_follow_protocol_and_models(hexapod, hexapod1):
    assert hexapod[1].read_mode == "fast" and hexapod1[1].read_mode == "bulk"
    ax = dataclasses.replace(shipped("hexapod"), joints=tuple(
        dataclasses.replace(j, model="AX-12A") for j in shipped("hexapod").joints))
    chain = ServoChain.from_description(ax, protocol=1.0, return_delay=0)
    bus = DynamixelBus(DynamixelPort(MemoryTransport(chain), 1.0, **FAST), ax.joints)
    assert bus.read_mode == "single"
    np.testing.assert_allclose(bus.read_positions(), 0.0, atol=1e-2)


@pytest.mark.parametrize("mode", ["fast", "sync", "bulk", "single"])
def test_goals_reach_the_servos_and_positions_come_back(mode):
    chain, bus = chain_and_bus(protocol=1.0 if mode == "single" else None)
    bus.read_mode = mode
    bus.set_torque(True)
    goals = np.linspace(-0.3, 0.3, 18)
    settle(bus, goals)
    ticks = [s.get("goal_position") for s in chain.servos]
    model = bus.models[0]
    np.testing.assert_allclose([model.register("goal_position").to_si(t) for t in ticks], goals, atol=2e-3)
    bus.close()


def test_calibration_sign_and_offset():
    d = shipped("arm")
    joints = list(d.joints)
    joints[0] = dataclasses.replace(joints[0], sign=-1, offset=0.5)
    d = dataclasses.replace(d, joints=tuple(joints))
    chain = ServoChain.from_description(d, return_delay=0)
    bus = DynamixelBus.from_description(d, transport=MemoryTransport(chain), **FAST)
    np.testing.assert_allclose(bus.read_positions(), 0.0, atol=2e-3)  # the emulator starts at joint zero
    assert math.isclose(chain.servos[0].model.register("present_position").to_si(
        chain.servos[0].get("present_position")), 0.5, abs_tol=2e-3)
    bus.set_torque(True)
    goals = np.zeros(8)
    goals[0] = 0.2
    settle(bus, goals)
    reg = chain.servos[0].model.register("goal_position")
    assert math.isclose(reg.to_si(chain.servos[0].get("goal_position")), 0.5 - 0.2, abs_tol=2e-3)
    state = bus.read_state()
    assert state.velocity is not None and state.temperature is not None
    bus.close()


def test_one_sync_write_per_cycle(hexapod):
    chain, bus = hexapod
    before = chain.received
    bus.write_positions(np.zeros(18))
    bus.read_positions()
    assert chain.received - before == 2  # one SYNC WRITE, one FAST SYNC READ


@pytest.mark.parametrize("fault", ["drop", "corrupt", "garbage", "delay"])
def test_a_single_fault_is_retried_away(hexapod, fault):
    chain, bus = hexapod
    {"drop": lambda: chain.faults.drop(), "corrupt": lambda: chain.faults.corrupt(),
     "garbage": lambda: chain.faults.garbage(), "delay": lambda: chain.faults.delay(0.05)}[fault]()
    np.testing.assert_allclose(bus.read_positions(), 0.0, atol=2e-3)
    assert not chain.faults._queue


@pytest.mark.parametrize("mode", ["sync", "single"])
def test_faults_on_one_servo_of_a_per_servo_read(mode):
    chain, bus = chain_and_bus(protocol=1.0 if mode == "single" else None)
    bus.read_mode = mode
    chain.faults.drop(2, ids=[5])
    chain.faults.corrupt(1, ids=[6])
    chain.faults.garbage(b"\xff\xff\x07", count=3)
    assert bus.read_state().position.shape == (18,)
    bus.close()


def test_persistent_drops_name_the_silent_servo(hexapod):
    chain, bus = hexapod
    chain.remove(7)
    with pytest.raises(MissingServo, match="servo id 7 does not answer"):
        bus.read_positions()
    chain.restore(7)
    bus.read_positions()


def test_several_removed_ids_are_all_named(hexapod1):
    chain, bus = hexapod1
    chain.remove(3)
    chain.remove(12)
    with pytest.raises(MissingServo) as info:
        bus.read_state()
    assert info.value.servo_id == 3 and "12" in info.value.hint
    chain.restore(3)
    chain.restore(12)


def test_persistent_corruption_is_a_corrupt_packet_error(hexapod):
    chain, bus = hexapod
    chain.faults.corrupt_rate = 1.0
    with pytest.raises(CorruptPacket):
        bus.port.read_register(1, "present_position", bus.models[0])
    chain.faults.corrupt_rate = 0.0


def test_a_delay_beyond_the_timeout_times_out_then_recovers(hexapod):
    chain, bus = hexapod
    chain.faults.delay(0.2, count=bus.port.retries + 1)
    t0 = time.monotonic()
    with pytest.raises(MissingServo):
        bus.port.ping(1)
    assert time.monotonic() - t0 < 0.5  # bounded retries, short timeouts
    time.sleep(0.25)
    assert bus.port.ping(1).id == 1  # the late replies were flushed, not taken for the answer


def test_latched_overload_shows_in_the_state_and_recovers(hexapod):
    chain, bus = hexapod
    bus.set_torque(True)
    chain.latch(4, "overload")
    state = bus.read_state()
    assert state.errors[3] == ("overload",) and all(not e for i, e in enumerate(state.errors) if i != 3)
    assert bus.recover("leg1_hip") == ("overload",)
    assert bus.read_state().errors[3] == ()
    assert chain.servo(4).torque


def test_goals_beyond_the_servo_range_are_refused_before_sending(hexapod):
    chain, bus = hexapod
    before = chain.received
    with pytest.raises(RegisterError, match="leg0_hip"):
        bus.write_positions(np.full(18, 1e4))
    with pytest.raises(RegisterError, match="not a number"):
        bus.write_positions(np.full(18, np.nan))
    assert chain.received == before


def test_close_turns_torque_off_and_is_idempotent(hexapod):
    chain, bus = hexapod
    bus.set_torque(True)
    bus.set_torque(False, ["leg0_knee"])
    assert [s.torque for s in chain.servos[:3]] == [True, False, True]
    bus.close()
    bus.close()
    assert not any(s.torque for s in chain.servos)


def test_close_confirms_torque_off_when_the_sync_write_is_lost(hexapod):
    chain, bus = hexapod
    bus.set_torque(True)
    send = bus.port.send
    bus.port.send = lambda packet: None  # the torque-off SYNC WRITE never reaches the chain
    chain.remove(5)  # and one servo no longer answers at all
    with pytest.raises(CommunicationError, match=r"torque off not confirmed on servo\(s\) 5: servo id 5 does not"):
        bus.close()
    bus.port.send = send
    assert not any(s.torque for s in chain.servos if s.id != 5)


def test_timeout_grows_with_the_reply_and_the_baud(hexapod):
    port = hexapod[1].port
    short, long = port.timeout(14, 14, 1), port.timeout(14, 500, 18)
    assert long > short
    port.transport.baud = 57600
    assert port.timeout(14, 500, 18) > long
    port.transport.baud = 1_000_000  # the chain's rate, for the torque off on close


def test_one_lock_per_port_serialises_threads(hexapod):
    chain, bus = hexapod
    assert bus.port.transport.lock is port_lock(bus.port.transport.name)
    errors = []

    def work():
        try:
            for _ in range(30):
                bus.read_positions()
                bus.write_positions(np.zeros(18))
        except Exception as exc:  # noqa: BLE001 - collected for the assertion
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []


def test_missing_port_and_latency_timer(tmp_path):
    with pytest.raises(PortNotFound, match="/dev/ttyNOPE"):
        SerialTransport("/dev/ttyNOPE")
    sysfs = tmp_path / "ttyUSB9"
    sysfs.mkdir()
    (sysfs / "latency_timer").write_text("16\n")
    assert usb_latency_timer("/dev/ttyUSB9", sysfs=tmp_path) == 16
    assert usb_latency_timer("/dev/ttyS0", sysfs=tmp_path) is None


def test_latency_warning_on_open(monkeypatch):
    from hal.dynamixel import PtyServer, transport

    chain = ServoChain.from_description(shipped("arm"))
    with PtyServer(chain) as server:
        monkeypatch.setattr(transport, "usb_latency_timer", lambda port: 16)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            t = SerialTransport(server.path)
        t.close()
    assert any(issubclass(w.category, LatencyTimerWarning) and "latency_timer" in str(w.message) for w in caught)


def test_from_description_and_open_robot_over_a_pseudo_terminal():
    from hal.dynamixel import PtyServer

    d = shipped("arm")
    with PtyServer(ServoChain.from_description(d, return_delay=0)) as server:
        robot = open_robot(d, port=server.path)
        assert isinstance(robot, Robot) and robot.bus.clock is robot.clock
        with robot:
            robot.enable()
            sent = robot.write_positions(np.full(8, 3.0))  # clipped by the safety layer
            assert np.allclose(sent, np.pi / 2)
            deadline = time.monotonic() + 3
            while time.monotonic() < deadline and not np.allclose(robot.read_positions(), sent, atol=5e-3):
                time.sleep(0.02)
            assert np.allclose(robot.read_positions(), sent, atol=5e-3)
        deadline = time.monotonic() + 2  # the emulator answers from its own thread
        while time.monotonic() < deadline and any(s.torque for s in server.chain.servos):
            time.sleep(0.01)
        assert not any(s.torque for s in server.chain.servos)


def test_open_robot_refuses_a_description_of_another_bus():
    arm = shipped("arm")
    desc = dataclasses.replace(arm, bus=dataclasses.replace(arm.bus, type="can", port="can0"))
    with pytest.raises(ConfigurationError, match="bus.type"):
        open_robot(desc)


def test_open_errors_are_named():
    import errno

    import serial

    from hal import PortError, PortPermissionDenied
    from hal.dynamixel.transport import _port_error

    assert isinstance(_port_error("/dev/ttyUSB0", serial.SerialException(errno.EACCES, "Permission denied")),
                      PortPermissionDenied)
    assert "dialout" in _port_error("/dev/ttyUSB0", serial.SerialException(errno.EACCES, "x")).hint
    busy = _port_error("/dev/ttyUSB0", serial.SerialException("Could not exclusively lock port /dev/ttyUSB0"))
    assert isinstance(busy, PortError) and "in use" in str(busy)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-0.78, 0.78), min_size=18, max_size=18))
def test_goals_land_within_half_a_tick(goals):
    chain, bus = chain_and_bus()
    bus.write_positions(np.array(goals))
    reg = bus.models[0].register("goal_position")
    landed = [reg.to_si(s.get("goal_position")) for s in chain.servos]
    np.testing.assert_allclose(landed, goals, atol=reg.scale / 2 + 1e-12)
