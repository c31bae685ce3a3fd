"""The ROBOTIS DynamixelSDK, unmodified, talks to the emulated servos over a pseudo-terminal."""

import time

import dynamixel_sdk as sdk
import pytest

from hal import shipped
from hal.dynamixel import PtyServer, ServoChain

OK = sdk.COMM_SUCCESS


def eventually(predicate, timeout=2.0):
    """Replies-less packets (SYNC WRITE) are applied by the emulator thread a moment later."""
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.005)
    return predicate()


def with_retries(call, *args, tries=3):
    """A descheduled emulator thread can still miss the SDK's reply timeout once: retry as an SDK user would."""
    for _ in range(tries):
        reply = call(*args)
        if reply[-2] == OK:
            break
    return reply


@pytest.fixture(autouse=True)
def patient_sdk(monkeypatch):
    """The SDK waits for a reply twice its adapter latency timer (16 ms, an FTDI's default) plus the packet's
    bytes; an emulator thread descheduled on a busy machine can take longer, which a real adapter never
    does. A 100 ms timer keeps the SDK's reply handling and checks the bytes, not the scheduler."""
    monkeypatch.setattr(sdk.port_handler, "LATENCY_TIMER", 100)


@pytest.fixture(params=[2.0, 1.0], ids=["protocol2", "protocol1"])
def sdk_port(request):
    protocol = request.param
    chain = ServoChain.from_description(shipped("hexapod"), protocol=protocol, return_delay=0)
    with PtyServer(chain) as server:
        port = sdk.PortHandler(server.path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        yield chain, port, sdk.PacketHandler(protocol)
        port.closePort()


def test_ping_read_write(sdk_port):
    chain, port, packets = sdk_port
    p2 = packets.getProtocolVersion() == 2.0
    model, result, error = packets.ping(port, 3)
    assert (result, error) == (OK, 0) and model == (30 if p2 else 29)
    torque, goal, present = (64, 116, 132) if p2 else (24, 30, 36)
    assert packets.write1ByteTxRx(port, 3, torque, 1) == (OK, 0)
    write = packets.write4ByteTxRx if p2 else packets.write2ByteTxRx
    read = packets.read4ByteTxRx if p2 else packets.read2ByteTxRx
    assert write(port, 3, goal, 2100) == (OK, 0)
    assert chain.servo(3).get("goal_position") == 2100
    value, result, error = read(port, 3, present)
    assert result == OK and error == 0 and abs(value - 2048) <= 52


def test_sync_write_then_sync_read(sdk_port):
    chain, port, packets = sdk_port
    p2 = packets.getProtocolVersion() == 2.0
    size, goal, present = (4, 116, 132) if p2 else (2, 30, 36)
    writer = sdk.GroupSyncWrite(port, packets, goal, size)
    for i in range(1, 19):
        assert writer.addParam(i, (2000 + i).to_bytes(size, "little"))
    assert writer.txPacket() == OK
    assert eventually(lambda: [s.get("goal_position") for s in chain.servos] == [2000 + i for i in range(1, 19)])
    if not p2:  # no SYNC READ on 1.0, and SDK 4.1's GroupBulkRead is broken on 1.0: read one by one
        assert [with_retries(packets.read2ByteTxRx, port, i, present) for i in range(1, 19)] == [(2048, OK, 0)] * 18
        return
    reader = sdk.GroupSyncRead(port, packets, present, size)
    for i in range(1, 19):
        assert reader.addParam(i)
    assert reader.txRxPacket() == OK
    assert all(reader.getData(i, present, size) == 2048 for i in range(1, 19))


def test_fast_sync_read_and_broadcast_ping():
    chain = ServoChain.from_description(shipped("arm"), return_delay=0)
    with PtyServer(chain) as server:
        port = sdk.PortHandler(server.path)
        assert port.openPort()
        packets = sdk.PacketHandler(2.0)
        reader = sdk.GroupSyncRead(port, packets, 132, 4)
        for i in range(1, 9):
            reader.addParam(i)
        assert reader.fastSyncRead() == OK
        assert [reader.getData(i, 132, 4) for i in range(1, 9)] == [2048] * 8
        found, result = packets.broadcastPing(port)
        assert result == OK and sorted(found) == list(range(1, 9)) and found[1][0] == 1020
        _, error = packets.write1ByteTxRx(port, 1, 64, 1)
        assert error == 0
        assert packets.write1ByteTxRx(port, 1, 8, 3)[1] == 7  # EEPROM with torque on: access error
        assert packets.reboot(port, 1) == (OK, 0)
        port.closePort()
