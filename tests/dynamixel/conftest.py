"""An emulated chain on an in-memory link, with the bus or port on top."""

import pytest

from hal import shipped
from hal.dynamixel import DynamixelBus, DynamixelPort, MemoryTransport, ServoChain

FAST = {"margin": 0.003}  # in-memory replies are immediate: time out quickly


def chain_and_bus(robot: str = "hexapod", protocol: float | None = None, return_delay: int = 0, **kw):
    d = shipped(robot)
    chain = ServoChain.from_description(d, protocol=protocol, return_delay=return_delay, **kw)
    port = DynamixelPort(MemoryTransport(chain), protocol or d.bus.protocol, retries=d.bus.retries, **FAST)
    return chain, DynamixelBus(port, d.joints)


@pytest.fixture
def hexapod():
    chain, bus = chain_and_bus()
    yield chain, bus
    bus.close()


@pytest.fixture
def hexapod1():
    chain, bus = chain_and_bus(protocol=1.0)
    yield chain, bus
    bus.close()
