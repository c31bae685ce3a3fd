"""Firmware rules of the emulated servos, through the protocol (a port on an in-memory link)."""

import math

import numpy as np
import pytest

from hal import ServoError, shipped
from hal.dynamixel import DynamixelPort, EmulatedServo, MemoryTransport, PlantState, ServoChain, find_model
from hal.dynamixel.tables import RegisterError

from .conftest import FAST


def port_on(chain, protocol=2.0):
    return DynamixelPort(MemoryTransport(chain), protocol, retries=0, **FAST)


def one(model="XM430-W350", protocol=2.0, **kw):
    chain = ServoChain([EmulatedServo(find_model(model, protocol), 1, 0, baud=1_000_000, return_delay=0)], **kw)
    return chain, port_on(chain, protocol)


def test_eeprom_write_with_torque_on_is_an_access_error_and_changes_nothing():
    chain, port = one()
    port.write_register(1, "torque_enable", 1)
    with pytest.raises(ServoError, match="access") as info:
        port.write_register(1, "return_delay_time", 0)
    assert "torque off" in info.value.hint
    assert chain.servo(1).get("return_delay_time") == 0  # one() set it to 0 at build
    port.write_register(1, "torque_enable", 0)
    port.write_register(1, "id", 9)
    assert port.ping(9).model_number == 1020


def test_read_only_and_range_and_limit_errors():
    chain, port = one()
    with pytest.raises(ServoError, match="access"):
        port.write(1, 132, b"\0\0\0\0")  # present_position
    with pytest.raises(ServoError, match="data_range"):
        port.write(1, 11, b"\x11")  # operating mode 17
    port.write_register(1, "max_position_limit", 3000)
    with pytest.raises(ServoError, match="data_limit"):
        port.write_register(1, "goal_position", 3500)
    with pytest.raises(ServoError, match="data_length"):
        port.write(1, 117, b"\0\0")  # the middle of goal_position


def test_a_multi_register_write_is_checked_in_full_first():
    chain, port = one()
    with pytest.raises(ServoError):
        port.write(1, 64, bytes([1, 1, 0, 0, 5]))  # torque, led, reserved..., status return level 5
    assert chain.servo(1).get("torque_enable") == 0 and chain.servo(1).get("led") == 0


def test_status_return_level():
    chain, port = one()
    port.write_register(1, "status_return_level", 1)
    got, _ = port.exchange(port.codec.write(1, 65, b"\x01"), (1,), 11)
    assert got == {} and chain.servo(1).get("led") == 1  # applied, not answered
    assert port.read_register(1, "led") == 1  # READ still answered
    chain.servo(1).set("status_return_level", 0)
    assert port.ping(1).id == 1
    got, _ = port.exchange(port.codec.read(1, 65, 1), (1,), 12)
    assert got == {}


def test_return_delay_delays_the_reply():
    chain, port = one()
    chain.servo(1).set("return_delay_time", 254)  # 508 us
    replies = chain.receive(port.codec.ping(1))
    assert math.isclose(replies[0][0], 508e-6)


def test_overload_latches_until_reboot():
    chain, port = one()
    port.write_register(1, "torque_enable", 1)
    chain.plant.external_load[0] = 1.5
    chain.tick()
    assert chain.servo(1).get("torque_enable") == 0
    assert port.hardware_errors(1) == ("overload",)
    assert port.codec.hardware_alert(port.last_error[1])
    chain.plant.external_load[0] = 0.0
    with pytest.raises(ServoError, match="result_fail"):
        port.write_register(1, "torque_enable", 1)  # still latched: torque refused
    port.reboot(1)
    assert port.hardware_errors(1) == ()
    port.write_register(1, "torque_enable", 1)


def test_protocol1_shutdown_is_in_the_status_byte_and_cleared_by_torque():
    chain, port = one("MX-28", 1.0)
    port.write_register(1, "torque_enable", 1)
    chain.latch(1, "overheating")
    assert "overheating" in port.hardware_errors(1)
    port.write_register(1, "torque_enable", 1)
    assert port.hardware_errors(1) == ()


def test_bus_watchdog_stops_the_servo_and_refuses_goals_until_cleared():
    t = [0.0]
    chain, port = one(clock=lambda: t[0])
    port.write_register(1, "torque_enable", 1)
    port.write_register(1, "bus_watchdog", 5)  # 100 ms
    port.write_register(1, "goal_position", 3000)
    t[0] = 0.05
    chain.tick()
    t[0] = 0.2  # silence beyond the window
    chain.tick()
    reg = find_model("XM430-W350").register("bus_watchdog")
    assert port.read_register(1, reg.name) == -1
    stopped = port.read_register(1, "present_position")
    t[0] = 0.5
    assert port.read_register(1, "present_position") == stopped  # it no longer moves
    with pytest.raises(ServoError, match="data_range"):
        port.write_register(1, "goal_position", 2048)
    port.write_register(1, "bus_watchdog", 0)
    port.write_register(1, "goal_position", 2048)


def test_motion_follows_the_plant_at_its_speed_on_a_simulated_clock():
    t = [0.0]
    chain, port = one(clock=lambda: t[0])
    chain.plant.speed = 1.0
    port.write_register(1, "torque_enable", 1)
    port.write_register(1, "goal_position", 2048 + 1024)  # +pi/2
    t[0] = 0.5
    reg = find_model("XM430-W350").register("present_position")
    assert math.isclose(reg.to_si(port.read_register(1, reg.name)), 0.5, abs_tol=2e-3)
    t[0] = 3.0
    assert port.read_register(1, reg.name) == 3072
    assert port.read_register(1, "moving") == 0


class RecordingPlant:
    """A stand-in for a physics plant: records what the emulator asks, answers fixed states."""

    def __init__(self, n):
        self.goals, self.torque, self.times = {}, {}, []
        self.state = {i: PlantState(0.25, -0.5, 0.1) for i in range(n)}

    def advance(self, t):
        self.times.append(t)

    def set_goals(self, goals):
        self.goals.update(goals)

    def set_torque(self, enabled):
        self.torque.update(enabled)

    def present(self, indices):
        return {i: self.state[i] for i in indices}


def test_a_custom_plant_receives_goals_and_answers_reads():
    d = shipped("arm")
    plant = RecordingPlant(len(d.joints))
    chain = ServoChain.from_description(d, plant=plant, return_delay=0, clock=lambda: 42.0)
    port = port_on(chain)
    port.write_register(3, "torque_enable", 1)
    port.write_register(3, "goal_position", 2048 + 512)
    assert plant.torque[2] is True and math.isclose(plant.goals[2], math.pi / 4)
    m = find_model("XM430-W350")
    assert math.isclose(m.register("present_position").to_si(port.read_register(5, "present_position")), 0.25,
                        abs_tol=2e-3)
    assert port.read_register(5, "present_velocity") == m.register("present_velocity").from_si(-0.5)
    assert port.read_register(5, "present_current") == round(0.1 * m.stall_current / 0.00269)
    assert plant.times and set(plant.times) == {42.0}


def test_the_arm_has_no_protocol1_firmware():
    with pytest.raises(RegisterError, match="XM430-W350 speaks protocol 2.0 only"):
        ServoChain.from_description(shipped("arm"), protocol=1.0)


def test_hexapod_on_protocol1_uses_the_mx28_1_firmware():
    chain = ServoChain.from_description(shipped("hexapod"), protocol=1.0)
    assert {s.model.number for s in chain.servos} == {29}
    assert [s.id for s in chain.servos] == list(range(1, 19))
    assert {s.get("baud_rate") for s in chain.servos} == {1}  # 1 Mbps


def test_servos_answer_only_at_their_baud():
    chain, port = one()
    assert chain.receive(port.codec.ping(1), baud=57600) == []
    assert chain.receive(port.codec.ping(1), baud=1_000_000)


def test_reg_write_waits_for_action_and_factory_reset_restores_defaults():
    chain, port = one()
    port.reg_write(1, 65, b"\x01")
    assert chain.servo(1).get("led") == 0 and port.read_register(1, "registered_instruction") == 1
    port.action()
    assert chain.servo(1).get("led") == 1
    port.write_register(1, "id", 7)
    port.factory_reset(7, 0x02)  # keep id and baud
    assert port.read_register(7, "return_delay_time") == 250


def test_sync_and_bulk_and_fast_reads():
    chain = ServoChain.from_description(shipped("arm"), return_delay=0)
    port = port_on(chain)
    for mode in ("sync", "fast", "bulk"):
        got, bad = port.group_read(132, 4, [1, 2, 3], mode)
        assert sorted(got) == [1, 2, 3] and not bad
        assert all(int.from_bytes(r.data, "little") == 2048 for r in got.values())
    port.bulk_write([(1, 65, b"\x01"), (2, 65, b"\x01")])
    assert [s.get("led") for s in chain.servos[:3]] == [1, 1, 0]


def test_instruction_unknown_to_the_protocol():
    chain, port = one("MX-28", 1.0)
    (reply,) = port.codec.decoder().feed(chain.receive(port.codec.encode_instruction(1, 0x08))[0][1])
    assert "instruction" in port.codec.error_names(reply.error)


def test_kinematic_plant_holds_without_torque():
    from hal.dynamixel import KinematicPlant

    plant = KinematicPlant(2, speed=1.0)
    plant.set_goals({0: 1.0, 1: 1.0})
    plant.set_torque({0: True})
    plant.advance(0.0)
    plant.advance(0.25)
    np.testing.assert_allclose(plant.position, [0.25, 0.0])
