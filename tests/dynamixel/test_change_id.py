"""One check for every change of a servo's id: a taken id is refused, whichever way the id register is written."""

import pytest

from hal.dynamixel.codec import BROADCAST_ID
from hal.errors import SafetyError

from .conftest import chain_and_bus


@pytest.mark.parametrize("protocol", [1.0, 2.0])
@pytest.mark.parametrize("how", ["change_id", "write_register", "by address"])
def test_an_id_another_servo_answers_to_is_refused(protocol, how):
    chain, bus = chain_and_bus(protocol=protocol)
    port, model = bus.port, bus.models[0]
    change = {"change_id": lambda: port.change_id(3, 4),
              "write_register": lambda: port.write_register(3, "id", 4),
              "by address": lambda: port.write_register(3, model.register("id").address, 4)}[how]
    with pytest.raises(SafetyError, match="cannot give servo 3 id 4: id 4 is already taken"):
        change()
    assert [s.id for s in chain.servos] == list(range(1, 19))
    bus.close()


def test_a_free_id_is_given_with_torque_off_and_confirmed():
    chain, bus = chain_and_bus()
    port = bus.port
    port.write_register(3, "torque_enable", 1)
    port.write_register(3, "id", 40)
    assert chain.servos[2].id == 40 and not chain.servos[2].torque
    assert port.model_of(40) is bus.models[2]
    port.change_id(40, 3)
    bus.close()


def test_every_servo_at_once_cannot_get_one_id():
    chain, bus = chain_and_bus()
    with pytest.raises(SafetyError, match="every servo"):
        bus.port.change_id(BROADCAST_ID, 40, bus.models[0])
    assert [s.id for s in chain.servos] == list(range(1, 19))
    bus.close()
