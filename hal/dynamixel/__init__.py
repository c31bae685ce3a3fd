"""Dynamixel servos: protocol 1.0/2.0 codec, control tables, serial bus, and a servo emulator.

Layers, bottom up::

    codec      packets, CRC / checksum, byte stuffing, stream decoder        (hal.dynamixel.codec)
    tables     control tables as data, unit conversions, baud codes, MODELS (hal.dynamixel.tables)
    transport  pyserial port, or an in-memory link to the emulator          (hal.dynamixel.transport)
    port       transactions with retries and timeouts, registers by name    (hal.dynamixel.port)
    bus        hal.ServoBus in calibrated SI units                          (hal.dynamixel.bus)
    emulator   emulated servo chain, fault injection, pseudo-terminal       (hal.dynamixel.emulator)
    plant      the mechanics behind the emulator (swappable)                (hal.dynamixel.plant)

Quick start::

    from hal import shipped
    from hal.dynamixel import open_robot
    with open_robot(shipped("hexapod"), port="/dev/ttyUSB0") as robot:
        robot.enable()
        print(robot.read_positions())
"""

from hal.dynamixel.bus import READ_MODES, DynamixelBus, open_robot
from hal.dynamixel.codec import (
    BROADCAST_ID,
    PROTOCOL_1,
    PROTOCOL_2,
    Codec,
    Instruction,
    InstructionPacket,
    StatusPacket,
    StreamDecoder,
    UnsupportedInstruction,
    codec_for,
    crc16,
)
from hal.dynamixel.emulator import EmulatedServo, Faults, PtyServer, ServoChain
from hal.dynamixel.plant import KinematicPlant, Plant, PlantState
from hal.dynamixel.port import DynamixelPort, PingReply
from hal.dynamixel.tables import MODELS, Model, Register, RegisterError, find_model, model_by_number
from hal.dynamixel.transport import (
    LatencyTimerWarning,
    MemoryTransport,
    SerialTransport,
    Transport,
    usb_latency_timer,
)

__all__ = [
    "BROADCAST_ID", "MODELS", "PROTOCOL_1", "PROTOCOL_2", "READ_MODES", "Codec", "DynamixelBus", "DynamixelPort",
    "EmulatedServo", "Faults", "Instruction", "InstructionPacket", "KinematicPlant", "LatencyTimerWarning",
    "MemoryTransport", "Model", "PingReply", "Plant", "PlantState", "PtyServer", "Register", "RegisterError",
    "SerialTransport", "ServoChain", "StatusPacket", "StreamDecoder", "Transport", "UnsupportedInstruction",
    "codec_for", "crc16", "find_model", "model_by_number", "open_robot", "usb_latency_timer",
]
