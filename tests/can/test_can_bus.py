"""MIT CAN protocol: hand-checked frames, round trips, and the bus against emulated actuators."""

import itertools
import time

import can
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hal import CommunicationError, MissingServo, PortError, Robot, TorqueOffNotConfirmed
from hal.can import MODELS, CanServoBus, MitEmulator, open_can
from hal.can.mit import (
    MitCommand,
    MitRanges,
    MitState,
    decode_command,
    decode_state,
    encode_command,
    encode_state,
)
from hal.description import JointConfig
from hal.robot import JointLimits
from tests.hal.fakes import FakeClock

AK = MODELS["AK80-9"].ranges
_channels = itertools.count()


def test_full_scale_command_frame_by_hand():
    # p = +p_max -> 0xFFFF; v = -v_max -> 0; kp = kp_max -> 0xFFF; kd = 0 -> 0; t = 0 -> 2048 (0x800)
    frame = encode_command(MitCommand(12.5, -50.0, 500.0, 0.0, 0.0), AK)
    assert frame.hex(" ") == "ff ff 00 0f ff 00 08 00"


def test_reply_frame_by_hand():
    data = bytes([7, 0x80, 0x00, 0x7F, 0xF8, 0x00])
    s = decode_state(data, AK)
    assert s.motor_id == 7
    assert s.position == pytest.approx(12.5 * (2 * 0x8000 / 65535 - 1))
    assert s.velocity == pytest.approx(50.0 * (2 * 0x7FF / 4095 - 1))
    assert s.torque == pytest.approx(18.0 * (2 * 0x800 / 4095 - 1))


@given(
    st.floats(-12.5, 12.5), st.floats(-50, 50), st.floats(0, 500), st.floats(0, 5), st.floats(-18, 18),
)
def test_command_round_trip_within_one_quantum(p, v, kp, kd, t):
    back = decode_command(encode_command(MitCommand(p, v, kp, kd, t), AK), AK)
    assert abs(back.position - p) <= 25 / 65535
    assert abs(back.velocity - v) <= 100 / 4095
    assert abs(back.kp - kp) <= 500 / 4095
    assert abs(back.kd - kd) <= 5 / 4095
    assert abs(back.torque - t) <= 36 / 4095


@given(st.integers(1, 127), st.floats(-20, 20), st.floats(-60, 60), st.floats(-30, 30))
def test_state_round_trip_clamps_to_the_range(i, p, v, t):
    r = MitRanges(12.5, 50.0, 18.0)
    back = decode_state(encode_state(MitState(i, p, v, t), r), r)
    assert back.motor_id == i
    assert abs(back.position - np.clip(p, -12.5, 12.5)) <= 25 / 65535
    assert abs(back.torque - np.clip(t, -18, 18)) <= 36 / 4095


JOINTS = [
    JointConfig("shoulder", 1, "AK80-9", sign=1, offset=0.0, limits=(-2.0, 2.0)),
    JointConfig("elbow", 2, "AK60-6", sign=-1, offset=0.3, limits=(-2.0, 2.0)),
]


@pytest.fixture
def chain():
    channel = f"adapt-test-{next(_channels)}"
    host = can.Bus(interface="virtual", channel=channel)
    motors = can.Bus(interface="virtual", channel=channel)
    with MitEmulator(motors, {j.id: MODELS[j.model] for j in JOINTS}) as emulator:
        bus = CanServoBus(host, JOINTS, timeout=0.05, retries=2, channel=channel)
        yield bus, emulator
        bus.close()
    motors.shutdown()


def test_position_commands_move_the_joints_with_calibration(chain):
    bus, emulator = chain
    bus.set_torque(True)
    goal = np.array([0.5, -0.4])
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        bus.write_positions(goal)
        if np.allclose(bus.read_positions(), goal, atol=0.02):
            break
        time.sleep(0.01)
    np.testing.assert_allclose(bus.read_positions(), goal, atol=0.02)
    # elbow: servo angle = -1 * joint + 0.3
    assert emulator.motors[2].position == pytest.approx(0.4 + 0.3, abs=0.02)


def test_torque_off_on_close_and_limp_motors_ignore_goals(chain):
    bus, emulator = chain
    bus.set_torque(True)
    assert all(m.enabled for m in emulator.motors.values())
    bus.set_torque(False, ["elbow"])
    bus.write_positions(np.array([0.0, 1.0]))
    assert not emulator.motors[2].enabled
    bus.close()
    assert not any(m.enabled for m in emulator.motors.values())


def test_readings_are_stamped_by_the_clock_it_is_given(chain):
    bus, _ = chain
    clock = FakeClock()
    bus.clock = clock
    clock.t = 12.5
    assert bus.read_state().timestamp == 12.5


def test_a_silent_motor_is_named_after_bounded_retries(chain):
    bus, emulator = chain
    bus.set_torque(True)
    emulator.silence(2)
    start = time.monotonic()
    with pytest.raises(MissingServo, match="servo id 2 does not answer"):
        bus.read_state()
    assert time.monotonic() - start < 1.0  # 3 tries x 50 ms, never a hang
    # closing still turns the answering motor off, and says which one it could not confirm
    with pytest.raises(TorqueOffNotConfirmed, match=r"torque off not confirmed on motor\(s\) 2: servo id 2") as info:
        bus.close()
    assert info.value.ids == [2] and "CAN wiring" in info.value.hint
    assert not emulator.motors[1].enabled


class RefusingBus:
    """A channel whose adapter refuses every frame to one motor (as on bus-off or a full transmit queue)."""

    def __init__(self, bus: can.BusABC, refused_id: int):
        self.bus, self.refused_id, self.attempts = bus, refused_id, 0

    def send(self, message: can.Message) -> None:
        if message.arbitration_id == self.refused_id:
            self.attempts += 1
            raise can.CanOperationError("Transmit buffer full")
        self.bus.send(message)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return self.bus.recv(timeout)

    def shutdown(self) -> None:
        self.bus.shutdown()


def test_refused_frames_are_retried_then_named_and_close_still_turns_the_others_off():
    channel = f"adapt-test-{next(_channels)}"
    motors = can.Bus(interface="virtual", channel=channel)
    with MitEmulator(motors, {j.id: MODELS[j.model] for j in JOINTS}) as emulator:
        host = RefusingBus(can.Bus(interface="virtual", channel=channel), refused_id=1)
        bus = CanServoBus(host, JOINTS, timeout=0.05, retries=2, channel=channel)
        bus.set_torque(True, ["elbow"])
        with pytest.raises(CommunicationError, match=f"{channel}: the CAN adapter refused the frame for motor 1") as info:
            bus.read_state()
        assert host.attempts == 3 and "ERROR-ACTIVE" in info.value.hint  # bounded: 1 + retries
        assert emulator.motors[2].enabled
        with pytest.raises(CommunicationError, match=r"torque off not confirmed on motor\(s\) 1"):
            bus.close()
        assert not emulator.motors[2].enabled
    motors.shutdown()


def test_robot_safety_layer_on_the_can_bus(chain):
    bus, emulator = chain
    robot = Robot(bus, JointLimits(bus.joint_names, np.array([-0.5, -0.5]), np.array([0.5, 0.5])))
    with robot:
        robot.enable()
        sent = robot.write_positions(np.array([3.0, 0.0]))
        assert sent[0] == 0.5
    assert not any(m.enabled for m in emulator.motors.values())


def test_unknown_model_and_unavailable_channel_are_clear_errors():
    from hal import ConfigurationError

    with pytest.raises(ConfigurationError, match="one of AK80-9"):
        CanServoBus(can.Bus(interface="virtual", channel="x"), [JointConfig("j", 1, "XM430", limits=(-1, 1))])
    with pytest.raises(PortError):
        open_can("can-does-not-exist", "socketcan")
