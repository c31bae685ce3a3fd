"""Dynamixel protocol 1.0 and 2.0 packets: encoding, decoding, and a resynchronising stream decoder.

Both protocols share one shape: a codec turns (id, instruction, parameters) into wire bytes and back,
and a ``StreamDecoder`` turns an arbitrary stream of bytes (garbage, partial packets, several packets
at once) into whole, checked packets. The decoder never blocks: ``feed()`` consumes what it is given
and keeps an incomplete tail for the next call, so the caller owns every timeout.

Two asymmetries of the wire are hidden here:

* protocol 2.0 stuffs ``FF FF FD`` in the instruction/parameter region (``FF FF FD FD``), computes the
  CRC over the stuffed bytes, and counts them in LEN;
* a FAST SYNC/BULK READ reply is one status packet from id 0xFE carrying one slot per servo
  (``ERR ID DATA CRC``). Its parameters are not stuffed (as the ROBOTIS SDK reads them), each inner
  slot CRC is the running CRC of the packet up to that slot, and the last one is the packet CRC.
"""

from __future__ import annotations

import struct
from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import IntEnum

from hal.errors import AdaptError

BROADCAST_ID = 0xFE


class Instruction(IntEnum):
    """Instruction codes (the same numbers in both protocols where both have them)."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    STATUS = 0x55
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A
    BULK_READ = 0x92
    BULK_WRITE = 0x93
    FAST_BULK_READ = 0x9A


class UnsupportedInstruction(AdaptError):
    """The protocol (or model) has no such instruction."""

    def __init__(self, protocol: float, instruction: str, hint: str | None = None):
        super().__init__(f"protocol {protocol:.1f} has no {instruction} instruction",
                         hint or "use protocol 2.0 servos for it, or read and write servo by servo")


@dataclass(frozen=True, slots=True)
class InstructionPacket:
    """An instruction as sent by a controller: target id, instruction code, raw parameters."""

    id: int
    instruction: int
    params: bytes = b""


@dataclass(frozen=True, slots=True)
class StatusPacket:
    """A servo's reply: its id, the raw error byte, raw parameters."""

    id: int
    error: int
    params: bytes = b""


Packet = InstructionPacket | StatusPacket


# --- checksums -------------------------------------------------------------------------------------


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


_CRC_TABLE_16: tuple[int, ...] | None = None


def _crc_table_16() -> tuple[int, ...]:
    """CRC of every 16-bit word from state 0: a width-16 CRC then eats two bytes per step."""
    global _CRC_TABLE_16
    if _CRC_TABLE_16 is None:
        t = _CRC_TABLE
        _CRC_TABLE_16 = tuple(((t[hi] << 8) & 0xFF00) ^ t[(t[hi] >> 8) ^ lo] for hi in range(256) for lo in range(256))
    return _CRC_TABLE_16


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16/BUYPASS (poly 0x8005, init 0, not reflected), continued from ``crc``."""
    table = _CRC_TABLE
    words = len(data) >> 1
    if words >= 16:  # long packets: two bytes per step (the table is built on first use)
        t16 = _crc_table_16()
        for w in struct.unpack_from(f">{words}H", data):
            crc = t16[crc ^ w]
        if len(data) & 1:
            crc = ((crc << 8) & 0xFF00) ^ table[(crc >> 8) ^ data[-1]]
        return crc
    for b in data:
        crc = ((crc << 8) & 0xFF00) ^ table[(crc >> 8) ^ b]
    return crc


def checksum1(body: bytes | bytearray | memoryview) -> int:
    """Protocol 1.0 checksum of everything between the header and the checksum byte."""
    return ~sum(body) & 0xFF


_STUFF_FROM = b"\xff\xff\xfd"
_STUFF_TO = b"\xff\xff\xfd\xfd"


def stuff(region: bytes) -> bytes:
    """Insert the protocol 2.0 stuffing byte after every ``FF FF FD`` (the pattern cannot overlap)."""
    return region.replace(_STUFF_FROM, _STUFF_TO) if _STUFF_FROM in region else region


def unstuff(region: bytes) -> bytes:
    """Remove protocol 2.0 stuffing (inverse of ``stuff``)."""
    return region.replace(_STUFF_TO, _STUFF_FROM) if _STUFF_TO in region else region


# --- error bytes ------------------------------------------------------------------------------------

#: Protocol 2.0 error numbers (bits 0-6 of ERR).
ERROR_NUMBERS_2 = {
    1: "result_fail",
    2: "instruction_error",
    3: "crc_error",
    4: "data_range",
    5: "data_length",
    6: "data_limit",
    7: "access",
}
ALERT_BIT = 0x80

#: Protocol 1.0 error bits.
ERROR_BITS_1 = {
    0: "input_voltage",
    1: "angle_limit",
    2: "overheating",
    3: "range",
    4: "checksum",
    5: "overload",
    6: "instruction",
}
#: Protocol 1.0 bits that describe the servo's hardware state rather than the instruction.
HARDWARE_BITS_1 = frozenset({"input_voltage", "angle_limit", "overheating", "overload"})

#: Hardware Error Status (protocol 2.0, address 70) bits.
HARDWARE_ERROR_BITS = {
    0: "input_voltage",
    2: "overheating",
    3: "motor_encoder",
    4: "electrical_shock",
    5: "overload",
}


def bit_names(value: int, names: dict[int, str]) -> tuple[str, ...]:
    """Names of the set bits of ``value`` (unnamed bits as ``bit<n>``)."""
    return tuple(names.get(bit, f"bit{bit}") for bit in range(8) if value >> bit & 1)


def bits_of(names: Iterable[str], table: dict[int, str]) -> int:
    """Inverse of ``bit_names``: the byte with the named bits set."""
    by_name = {v: k for k, v in table.items()}
    value = 0
    for name in names:
        if name not in by_name:
            raise ValueError(f"unknown error name {name!r}; known: {', '.join(by_name)}")
        value |= 1 << by_name[name]
    return value


# --- codecs ------------------------------------------------------------------------------------------


class Codec(ABC):
    """One protocol's packet format and instruction parameter layouts."""

    protocol: float
    max_id: int
    addr_size: int  # bytes of an address (and of a length) in READ/WRITE/SYNC parameters
    broadcast_id = BROADCAST_ID
    status_overhead: int  # bytes of a status packet around its parameters (before any stuffing)
    ping_params: int  # parameter bytes of a PING reply

    def status_length(self, params: int) -> int:
        """Wire bytes of a status packet carrying ``params`` parameter bytes: what a reply costs to wait for."""
        return self.status_overhead + params

    @property
    def ping_status_length(self) -> int:
        return self.status_length(self.ping_params)

    def ping_reply_params(self, model_number: int, firmware: int) -> bytes:
        """The parameters of a servo's PING reply (protocol 2.0: model number and firmware; 1.0: none)."""
        return b"" if not self.ping_params else model_number.to_bytes(2, "little") + bytes((firmware,))

    @staticmethod
    def parse_ping_reply(params: bytes) -> tuple[int, int] | None:
        """(model number, firmware) from a PING reply's parameters; None when it carries none (protocol 1.0)."""
        if len(params) < 3:
            return None
        return params[0] | params[1] << 8, params[2]

    # framing
    @abstractmethod
    def encode_instruction(self, servo_id: int, instruction: int, params: bytes = b"") -> bytes:
        """Wire bytes of an instruction packet."""

    @abstractmethod
    def encode_status(self, servo_id: int, error: int, params: bytes = b"") -> bytes:
        """Wire bytes of a status packet."""

    @abstractmethod
    def decoder(self, status: bool = True) -> StreamDecoder:
        """A fresh stream decoder for status packets (a controller) or instructions (a servo)."""

    @abstractmethod
    def error_names(self, error: int) -> tuple[str, ...]:
        """Names of what the error byte of a status packet reports (instruction and hardware)."""

    @abstractmethod
    def instruction_errors(self, error: int) -> tuple[str, ...]:
        """Names of the error byte's complaints about the instruction itself (not hardware state)."""

    @abstractmethod
    def hardware_alert(self, error: int) -> bool:
        """Whether the error byte says a hardware fault is latched."""

    def supports(self, instruction: Instruction) -> bool:
        return instruction in self.instructions

    instructions: frozenset[Instruction]

    def _need(self, instruction: Instruction) -> None:
        if instruction not in self.instructions:
            raise UnsupportedInstruction(self.protocol, instruction.name)

    def _word(self, value: int) -> bytes:
        return value.to_bytes(self.addr_size, "little")

    # instruction builders (bytes ready for the wire)
    def ping(self, servo_id: int) -> bytes:
        return self.encode_instruction(servo_id, Instruction.PING)

    def read(self, servo_id: int, address: int, length: int) -> bytes:
        return self.encode_instruction(servo_id, Instruction.READ, self._word(address) + self._word(length))

    def write(self, servo_id: int, address: int, data: bytes) -> bytes:
        return self.encode_instruction(servo_id, Instruction.WRITE, self._word(address) + data)

    def reg_write(self, servo_id: int, address: int, data: bytes) -> bytes:
        return self.encode_instruction(servo_id, Instruction.REG_WRITE, self._word(address) + data)

    def action(self, servo_id: int = BROADCAST_ID) -> bytes:
        return self.encode_instruction(servo_id, Instruction.ACTION)

    def reboot(self, servo_id: int) -> bytes:
        self._need(Instruction.REBOOT)
        return self.encode_instruction(servo_id, Instruction.REBOOT)

    def clear(self, servo_id: int, params: bytes = b"\x01\x44\x58\x4c\x22") -> bytes:
        """CLEAR (default parameters: clear the multi-turn position)."""
        self._need(Instruction.CLEAR)
        return self.encode_instruction(servo_id, Instruction.CLEAR, params)

    @abstractmethod
    def factory_reset(self, servo_id: int, option: int = 0xFF) -> bytes:
        """FACTORY_RESET; protocol 2.0 option 0xFF all, 0x01 all but id, 0x02 all but id and baud."""

    def sync_write(self, address: int, length: int, items: Iterable[tuple[int, bytes]]) -> bytes:
        """SYNC_WRITE of ``length`` bytes at ``address`` to each (id, data)."""
        body = bytearray()
        for servo_id, data in items:
            if len(data) != length:
                raise ValueError(f"sync write of {length} bytes got {len(data)} for id {servo_id}")
            body.append(servo_id)
            body += data
        return self.sync_write_body(address, length, bytes(body))

    def sync_write_body(self, address: int, length: int, body: bytes) -> bytes:
        """SYNC_WRITE from an already interleaved ``[id data(length)]...`` body (the bus's fast path)."""
        params = self._word(address) + self._word(length) + body
        return self.encode_instruction(BROADCAST_ID, Instruction.SYNC_WRITE, params)

    def sync_read(self, address: int, length: int, ids: Sequence[int], fast: bool = False) -> bytes:
        instruction = Instruction.FAST_SYNC_READ if fast else Instruction.SYNC_READ
        self._need(instruction)
        params = self._word(address) + self._word(length) + bytes(ids)
        return self.encode_instruction(BROADCAST_ID, instruction, params)

    @abstractmethod
    def bulk_read(self, items: Sequence[tuple[int, int, int]], fast: bool = False) -> bytes:
        """BULK_READ (or FAST_BULK_READ) of (id, address, length) items."""

    def bulk_write(self, items: Iterable[tuple[int, int, bytes]]) -> bytes:
        self._need(Instruction.BULK_WRITE)
        body = bytearray()
        for servo_id, address, data in items:
            body.append(servo_id)
            body += self._word(address) + self._word(len(data))
            body += data
        return self.encode_instruction(BROADCAST_ID, Instruction.BULK_WRITE, bytes(body))

    # parameter parsers (the servo side)
    def parse_address_length(self, params: bytes) -> tuple[int, int]:
        n = self.addr_size
        if len(params) < 2 * n:
            raise ValueError("short parameters")
        return int.from_bytes(params[:n], "little"), int.from_bytes(params[n:2 * n], "little")

    def parse_write(self, params: bytes) -> tuple[int, bytes]:
        n = self.addr_size
        if len(params) <= n:
            raise ValueError("short parameters")
        return int.from_bytes(params[:n], "little"), params[n:]

    def parse_sync_write(self, params: bytes) -> tuple[int, int, dict[int, bytes]]:
        address, length = self.parse_address_length(params)
        body = params[2 * self.addr_size:]
        step = length + 1
        if length == 0 or len(body) % step:
            raise ValueError("sync write parameters do not split into whole items")
        return address, length, {body[i]: body[i + 1:i + step] for i in range(0, len(body), step)}

    def parse_sync_read(self, params: bytes) -> tuple[int, int, bytes]:
        address, length = self.parse_address_length(params)
        return address, length, params[2 * self.addr_size:]

    @abstractmethod
    def parse_bulk_read(self, params: bytes) -> list[tuple[int, int, int]]:
        """(id, address, length) items of a BULK_READ."""

    def parse_bulk_write(self, params: bytes) -> list[tuple[int, int, bytes]]:
        n = self.addr_size
        items, i = [], 0
        while i < len(params):
            if i + 1 + 2 * n > len(params):
                raise ValueError("bulk write parameters do not split into whole items")
            servo_id = params[i]
            address = int.from_bytes(params[i + 1:i + 1 + n], "little")
            length = int.from_bytes(params[i + 1 + n:i + 1 + 2 * n], "little")
            start = i + 1 + 2 * n
            if start + length > len(params):
                raise ValueError("bulk write item longer than the packet")
            items.append((servo_id, address, params[start:start + length]))
            i = start + length
        return items


class Protocol2(Codec):
    """Protocol 2.0: 4-byte header, 16-bit LEN, CRC-16, byte stuffing."""

    protocol = 2.0
    max_id = 252
    addr_size = 2
    instructions = frozenset(Instruction) - {Instruction.STATUS}
    header = b"\xff\xff\xfd\x00"
    status_overhead = 11  # header (4), ID, LEN (2), INST, ERR, CRC (2)
    ping_params = 3
    fast_slot_overhead = 4  # ERR, ID and CRC (2) around each servo's data in a FAST read reply

    def fast_status_length(self, count: int, length: int) -> int:
        """Wire bytes of a FAST read reply with ``count`` slots of ``length`` data bytes.

        Header, ID, LEN (2) and INST, then the slots: the last slot's CRC is the packet's.
        """
        return len(self.header) + 1 + 2 + 1 + count * (length + self.fast_slot_overhead)

    def encode_instruction(self, servo_id: int, instruction: int, params: bytes = b"") -> bytes:
        return self._frame(servo_id, stuff(bytes((instruction,)) + params))

    def encode_status(self, servo_id: int, error: int, params: bytes = b"") -> bytes:
        return self._frame(servo_id, stuff(bytes((Instruction.STATUS, error)) + params))

    def _frame(self, servo_id: int, region: bytes) -> bytes:
        packet = bytearray(self.header)
        packet.append(servo_id)
        packet += (len(region) + 2).to_bytes(2, "little")
        packet += region
        packet += crc16(packet).to_bytes(2, "little")
        return bytes(packet)

    def encode_fast_status(self, slots: Sequence[tuple[int, int, bytes]]) -> bytes:
        """A FAST SYNC/BULK READ reply from (id, error, data) slots."""
        if not slots:
            raise ValueError("a fast read reply needs at least one slot")
        size = sum(len(d) + self.fast_slot_overhead for _, _, d in slots)
        packet = bytearray(self.header)
        packet.append(BROADCAST_ID)
        packet += (size + 1).to_bytes(2, "little")
        packet.append(Instruction.STATUS)
        crc, start = 0, 0
        for servo_id, error, data in slots:
            packet.append(error)
            packet.append(servo_id)
            packet += data
            crc = crc16(memoryview(packet)[start:], crc)  # running CRC, previous slot's CRC included
            start = len(packet) + 2
            packet += crc.to_bytes(2, "little")
            crc = crc16(packet[-2:], crc)
        return bytes(packet)

    @staticmethod
    def parse_fast_status(packet: StatusPacket, length: int) -> list[tuple[int, int, bytes]]:
        """(id, error, data) slots of a FAST SYNC READ reply with ``length`` data bytes per servo."""
        buf = bytes((packet.error,)) + packet.params + b"\0\0"
        step = length + Protocol2.fast_slot_overhead
        if len(buf) % step:
            raise ValueError(f"fast read reply of {len(buf)} bytes does not split into {step}-byte slots")
        return [(buf[i + 1], buf[i], buf[i + 2:i + 2 + length]) for i in range(0, len(buf), step)]

    def decoder(self, status: bool = True) -> StreamDecoder:
        return Decoder2(status)

    def error_names(self, error: int) -> tuple[str, ...]:
        names = self.instruction_errors(error)
        return names + ("alert",) if error & ALERT_BIT else names

    def instruction_errors(self, error: int) -> tuple[str, ...]:
        number = error & 0x7F
        if not number:
            return ()
        return (ERROR_NUMBERS_2.get(number, f"error{number}"),)

    def hardware_alert(self, error: int) -> bool:
        return bool(error & ALERT_BIT)

    def factory_reset(self, servo_id: int, option: int = 0xFF) -> bytes:
        return self.encode_instruction(servo_id, Instruction.FACTORY_RESET, bytes((option,)))

    def bulk_read(self, items: Sequence[tuple[int, int, int]], fast: bool = False) -> bytes:
        instruction = Instruction.FAST_BULK_READ if fast else Instruction.BULK_READ
        body = bytearray()
        for servo_id, address, length in items:
            body.append(servo_id)
            body += struct.pack("<HH", address, length)
        return self.encode_instruction(BROADCAST_ID, instruction, bytes(body))

    def parse_bulk_read(self, params: bytes) -> list[tuple[int, int, int]]:
        if not params or len(params) % 5:
            raise ValueError("bulk read parameters do not split into 5-byte items")
        return [(params[i], *struct.unpack_from("<HH", params, i + 1)) for i in range(0, len(params), 5)]


class Protocol1(Codec):
    """Protocol 1.0: 2-byte header, 8-bit LEN, one's-complement checksum, error bit field."""

    protocol = 1.0
    max_id = 253
    addr_size = 1
    status_overhead = 6  # header (2), ID, LEN, ERR, checksum
    ping_params = 0
    instructions = frozenset({
        Instruction.PING, Instruction.READ, Instruction.WRITE, Instruction.REG_WRITE, Instruction.ACTION,
        Instruction.FACTORY_RESET, Instruction.SYNC_WRITE, Instruction.BULK_READ,
    })

    def _frame(self, servo_id: int, first: int, params: bytes) -> bytes:
        if len(params) > 253:
            raise ValueError(f"protocol 1.0 packets carry at most 253 parameter bytes, got {len(params)}")
        body = bytes((servo_id, len(params) + 2, first)) + params
        return b"\xff\xff" + body + bytes((checksum1(body),))

    def encode_instruction(self, servo_id: int, instruction: int, params: bytes = b"") -> bytes:
        return self._frame(servo_id, instruction, params)

    def encode_status(self, servo_id: int, error: int, params: bytes = b"") -> bytes:
        return self._frame(servo_id, error, params)

    def decoder(self, status: bool = True) -> StreamDecoder:
        return Decoder1(status)

    def error_names(self, error: int) -> tuple[str, ...]:
        return bit_names(error, ERROR_BITS_1)

    def instruction_errors(self, error: int) -> tuple[str, ...]:
        return tuple(n for n in bit_names(error, ERROR_BITS_1) if n not in HARDWARE_BITS_1)

    def hardware_alert(self, error: int) -> bool:
        return any(n in HARDWARE_BITS_1 for n in bit_names(error, ERROR_BITS_1))

    def factory_reset(self, servo_id: int, option: int = 0xFF) -> bytes:
        return self.encode_instruction(servo_id, Instruction.FACTORY_RESET)

    def bulk_read(self, items: Sequence[tuple[int, int, int]], fast: bool = False) -> bytes:
        if fast:
            raise UnsupportedInstruction(self.protocol, "FAST_BULK_READ")
        body = bytearray(b"\x00")
        for servo_id, address, length in items:
            body += bytes((length, servo_id, address))
        return self.encode_instruction(BROADCAST_ID, Instruction.BULK_READ, bytes(body))

    def parse_bulk_read(self, params: bytes) -> list[tuple[int, int, int]]:
        body = params[1:]
        if not params or params[0] != 0 or not body or len(body) % 3:
            raise ValueError("bulk read parameters are 00 then [length id address]...")
        return [(body[i + 1], body[i + 2], body[i]) for i in range(0, len(body), 3)]


PROTOCOL_1 = Protocol1()
PROTOCOL_2 = Protocol2()


def codec_for(protocol: float) -> Codec:
    """The codec of protocol 1.0 or 2.0."""
    if float(protocol) == 1.0:
        return PROTOCOL_1
    if float(protocol) == 2.0:
        return PROTOCOL_2
    raise ValueError(f"Dynamixel protocol must be 1.0 or 2.0, got {protocol!r}")


# --- stream decoders ----------------------------------------------------------------------------------


class StreamDecoder(ABC):
    """Bytes in, whole checked packets out; never waits, never loses a valid packet after garbage.

    ``discarded`` counts bytes dropped while hunting for a header and ``rejected`` counts candidate
    packets that failed their checks: a caller that timed out uses them to tell "nothing came" from
    "something corrupt came".
    """

    def __init__(self, status: bool = True):
        self.status = status
        self.buffer = bytearray()
        self.discarded = 0
        self.rejected = 0

    def reset(self) -> None:
        self.buffer.clear()
        self.discarded = 0
        self.rejected = 0

    @property
    def pending(self) -> int:
        """Bytes held back as the start of a packet not yet complete."""
        return len(self.buffer)

    def feed(self, data: bytes) -> list[Packet]:
        """Consume ``data``; return every packet completed by it, in order."""
        if data:
            self.buffer += data
        out: list[Packet] = []
        while True:
            result = self._next()
            if result is None:
                return out
            out.append(result)

    header: bytes

    def _next(self) -> Packet | None:
        """Take one packet off the buffer (None when the buffer holds no complete one)."""
        buf = self.buffer
        while True:
            start = buf.find(self.header)
            if start < 0:
                keep = next((k for k in range(len(self.header) - 1, 0, -1) if buf.endswith(self.header[:k])), 0)
                self._drop(len(buf) - keep)
                return None
            if start:
                self._drop(start)
            verdict, total = self._check(0)
            if verdict == "ok":
                return self._take(total)
            if verdict == "bad":
                self.rejected += 1
                self._drop(1)
                continue
            # a plausible start, still incomplete: if a whole valid packet follows, this one was garbage
            pos = buf.find(self.header, 1)
            while pos >= 0 and self._check(pos)[0] != "ok":
                pos = buf.find(self.header, pos + 1)
            if pos < 0:
                return None
            self.rejected += 1
            self._drop(pos)

    @abstractmethod
    def _check(self, pos: int) -> tuple[str, int]:
        """("ok" | "bad" | "wait", total length) of a candidate packet starting at ``pos``."""

    @abstractmethod
    def _take(self, total: int) -> Packet:
        """Remove the checked packet of ``total`` bytes from the buffer and return it."""

    def _drop(self, count: int) -> None:
        del self.buffer[:count]
        self.discarded += count


class Decoder2(StreamDecoder):
    """Protocol 2.0 stream decoder."""

    header = b"\xff\xff\xfd"
    max_length = 1024  # LEN above this is treated as garbage (status packets)
    max_instruction_length = 4096

    def _check(self, pos: int) -> tuple[str, int]:
        buf = self.buffer
        if len(buf) < pos + 8:
            return "wait", 0
        servo_id = buf[pos + 4]
        length = buf[pos + 5] | buf[pos + 6] << 8
        if (
            buf[pos + 3] != 0
            or (servo_id > 252 and servo_id != BROADCAST_ID)
            or length < (4 if self.status else 3)
            or length > (self.max_length if self.status else self.max_instruction_length)
            or (buf[pos + 7] != Instruction.STATUS) == self.status
        ):
            return "bad", 0
        total = 7 + length
        if len(buf) < pos + total:
            return "wait", total
        end = pos + total
        if crc16(memoryview(buf)[pos:end - 2]) != (buf[end - 2] | buf[end - 1] << 8):
            return "bad", total
        return "ok", total

    def _take(self, total: int) -> Packet:
        buf = self.buffer
        servo_id = buf[4]
        region = bytes(buf[7:total - 2])
        del buf[:total]
        if not (self.status and servo_id == BROADCAST_ID):  # fast read replies are not stuffed
            region = unstuff(region)
        if self.status:
            return StatusPacket(servo_id, region[1], region[2:])
        return InstructionPacket(servo_id, region[0], region[1:])


class Decoder1(StreamDecoder):
    """Protocol 1.0 stream decoder."""

    header = b"\xff\xff"

    def _check(self, pos: int) -> tuple[str, int]:
        buf = self.buffer
        if len(buf) < pos + 4:
            return "wait", 0
        servo_id, length = buf[pos + 2], buf[pos + 3]
        if servo_id == 0xFF or length < 2 or (self.status and servo_id == BROADCAST_ID):
            return "bad", 0
        total = 4 + length
        if len(buf) < pos + total:
            return "wait", total
        end = pos + total
        if (self.status and buf[pos + 4] & 0x80) or checksum1(memoryview(buf)[pos + 2:end - 1]) != buf[end - 1]:
            return "bad", total
        return "ok", total

    def _take(self, total: int) -> Packet:
        buf = self.buffer
        servo_id, first = buf[2], buf[4]
        params = bytes(buf[5:total - 1])
        del buf[:total]
        if self.status:
            return StatusPacket(servo_id, first, params)
        return InstructionPacket(servo_id, first, params)
