"""Emulated Dynamixel servos: control-table memory and firmware rules behind the real protocol.

``ServoChain`` is a daisy chain of ``EmulatedServo`` objects sharing one line. It speaks through the
project's codec (``receive(bytes) -> reply chunks``), so it can sit behind a ``MemoryTransport`` for fast
in-process tests or behind a pseudo-terminal (``PtyServer``) where plain ``serial.Serial(path)``, the
project's bus and the ROBOTIS SDK all talk to it.

Firmware rules it keeps:

* read-only registers and EEPROM writes with torque on (protocol 2.0) are refused with an access
  error; out-of-range values with a data range error, goals outside the position limits with a data
  limit error; writes are checked in full before any byte changes;
* status return level (PING only / + READ / all) and return delay are honoured per servo;
* hardware errors (overload, overheating, ...) latch, cut torque when the Shutdown register says so,
  set Alert on every status packet, and clear only with REBOOT (protocol 1.0 has none: re-enabling
  torque once the cause is gone clears them);
* the bus watchdog (protocol 2.0, address 98) stops a servo that hears nothing for its window; the
  register then reads -1 and goal writes are refused until 0 is written;
* a servo answers only at its own baud rate (the pseudo-terminal reports the rate the client set);
  the axes of one housing (2XL430-W250) share it: a baud write to one moves both.

Mechanics are a ``Plant`` (``hal.dynamixel.plant``); faults come from ``Faults``.
"""

from __future__ import annotations

import fcntl
import math
import os
import random
import select
import termios
import threading
import time
import tty
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from hal.description import RobotDescription
from hal.dynamixel.codec import (
    ALERT_BIT,
    BROADCAST_ID,
    ERROR_BITS_1,
    HARDWARE_ERROR_BITS,
    Codec,
    Instruction,
    InstructionPacket,
    Protocol2,
    bits_of,
    codec_for,
)
from hal.dynamixel.plant import KinematicPlant, Plant, PlantState
from hal.dynamixel.tables import SHIPPED, Model, Register, same_baud
from hal.dynamixel.transport import wire_seconds
from hal.errors import AdaptError, ConfigurationError

# firmware error kinds -> protocol 2.0 error numbers and protocol 1.0 bits
_ERRORS_2 = {"result_fail": 1, "instruction": 2, "crc": 3, "range": 4, "length": 5, "limit": 6, "access": 7}
_ERRORS_1 = {"instruction": 1 << 6, "crc": 1 << 4}  # anything else is the range bit
_RANGE_BIT_1 = 1 << 3
_GROUP_INSTRUCTIONS = frozenset({Instruction.SYNC_WRITE, Instruction.BULK_WRITE, Instruction.SYNC_READ,
                                 Instruction.FAST_SYNC_READ, Instruction.BULK_READ, Instruction.FAST_BULK_READ})
HARDWARE_ERRORS = tuple(HARDWARE_ERROR_BITS.values())
AMBIENT_C = 25.0


class EmulatedServo:
    """One servo: a control table in memory and the rules its firmware applies to it."""

    def __init__(self, model: Model, servo_id: int, index: int, baud: int | None = None,
                 return_delay: int | None = None):
        self.model = model
        self.index = index  # position in the chain, the plant's key
        self._regs: dict[str, Register] = {}
        effort = model.effort_register
        self._sensed = (model.register("present_position"), model.register("present_velocity"), effort,
                        model.stall_current if effort.unit == "A" else 1.0)
        self._moving = model.register("moving").address
        self.watchdog_address = model.register("bus_watchdog").address if model.has("bus_watchdog") else None
        self.memory = bytearray(model.table_size)
        self.factory(keep_id=False, keep_baud=False)
        self.set("id", servo_id)
        if baud is not None:
            self.set("baud_rate", model.baud_code(baud))
        if return_delay is not None:
            self.set("return_delay_time", return_delay)
        self.hardware_errors = 0  # latched bits, protocol 2.0 layout
        self.temperature = AMBIENT_C
        self.pending: tuple[int, bytes] | None = None  # REG_WRITE waiting for ACTION
        self.watchdog_tripped = False
        self.last_heard = 0.0
        self.booting_until = 0.0
        self._eeprom_torque_rule = model.protocol >= 2.0
        self.partners: list[EmulatedServo] = []  # the other axes of its housing

    @classmethod
    def housing(cls, model: Model, first_index: int, ids: Sequence[int] | None = None, baud: int | None = None,
                return_delay: int | None = None) -> list[EmulatedServo]:
        """The ``model.axes`` servos of one housing (factory ids 1, 2, ... unless ``ids``), sharing their baud."""
        ids = list(ids) if ids is not None else list(range(1, model.axes + 1))
        if len(ids) != model.axes:
            raise ConfigurationError("emulator", f"{model.name} ids", ids, f"{model.axes} ids, one per axis")
        axes = [cls(model, i, first_index + k, baud=baud, return_delay=return_delay) for k, i in enumerate(ids)]
        for s in axes:
            s.partners = [o for o in axes if o is not s]
        return axes

    # -- raw access (no rules) -----------------------------------------------------------------
    def _reg(self, name: str) -> Register:
        reg = self._regs.get(name)
        if reg is None:
            reg = self._regs[name] = self.model.register(name)
        return reg

    def get(self, name: str) -> int:
        reg = self._reg(name)
        return reg.decode(self.memory[reg.address:reg.address + reg.size])

    def set(self, name: str, value: int) -> None:
        self._put(self._reg(name), value)

    def _put(self, reg: Register, value: int) -> None:
        if reg.encoding == "sign10":
            value = abs(value) | (0x400 if value < 0 else 0)
        self.memory[reg.address:reg.address + reg.size] = int(value).to_bytes(
            reg.size, "little", signed=reg.encoding == "signed")

    def has(self, name: str) -> bool:
        return self.model.has(name)

    def _byte(self, name: str) -> int:
        return self.memory[self._reg(name).address]

    @property
    def id(self) -> int:
        return self._byte("id")

    @property
    def baud(self) -> int | None:
        return self.model.baud_codes.get(self._byte("baud_rate"))

    @property
    def torque(self) -> bool:
        return bool(self._byte("torque_enable"))

    @property
    def return_delay_s(self) -> float:
        return self._byte("return_delay_time") * 2e-6

    @property
    def status_return_level(self) -> int:
        return self._byte("status_return_level")

    def factory(self, keep_id: bool = True, keep_baud: bool = True) -> None:
        """Factory defaults (EEPROM and RAM), optionally keeping id and baud."""
        saved = {k: self.get(k) for k, keep in (("id", keep_id), ("baud_rate", keep_baud)) if keep}
        self.memory[:] = bytes(len(self.memory))
        for name, value in self.model.defaults.items():
            self.set(name, value)
        self.set("model_number", self.model.number)
        self.set("firmware_version", self.model.firmware)
        for k, v in saved.items():
            self.set(k, v)

    def reset_ram(self) -> None:
        """Power-on state of the RAM area (what a REBOOT does), EEPROM kept."""
        first_ram = self.model.register("torque_enable").address
        eeprom = bytes(self.memory[:first_ram])
        position = self.memory[self.model.register("present_position").address:]
        self.factory()
        self.memory[:first_ram] = eeprom
        self.memory[self.model.register("present_position").address:] = position
        self.set("goal_position", self.get("present_position"))
        self.hardware_errors = 0
        self.watchdog_tripped = False
        self.pending = None

    # -- state from the plant -------------------------------------------------------------------
    def sense(self, state: PlantState) -> bool:
        """Present position, velocity and load registers from the plant; True when an overload latched."""
        position, velocity, effort, per_load = self._sensed
        self._put(position, _clamp(position, state.position))
        self._put(velocity, _clamp(velocity, state.velocity))
        self._put(effort, _clamp(effort, state.load * per_load))
        self.memory[self._moving] = abs(state.velocity) > 1e-3
        return abs(state.load) >= 1.0 and self.latch("overload")

    def heat(self, state: PlantState, dt: float) -> bool:
        """Thermal model over ``dt``; True when overheating just latched."""
        if dt > 0:
            target = AMBIENT_C + 45.0 * min(abs(state.load), 2.0)
            self.temperature += (target - self.temperature) * (1 - math.exp(-dt / 60.0))
        self.set("present_temperature", int(round(self.temperature)))
        self.set("present_input_voltage", int(round(self.model.voltage * 10)))  # its recommended supply
        return self.temperature >= self.get("temperature_limit") and self.latch("overheating")

    def latch(self, error: str) -> bool:
        """Latch a hardware error; returns True when it is new. Torque is cut if Shutdown says so."""
        bit = bits_of([error], HARDWARE_ERROR_BITS)
        if self.hardware_errors & bit:
            return False
        self.hardware_errors |= bit
        if self.has("hardware_error_status"):
            self.set("hardware_error_status", self.hardware_errors)
        if self.get("shutdown") & self._shutdown_bit(error):
            self.set("torque_enable", 0)
        return True

    def _shutdown_bit(self, error: str) -> int:
        table = HARDWARE_ERROR_BITS if self.model.protocol >= 2.0 else ERROR_BITS_1
        return bits_of([error], table) if error in table.values() else 0

    def status_error(self, kind: str | None) -> int:
        """The status packet error byte for an instruction outcome ``kind`` (None: success)."""
        if self.model.protocol >= 2.0:
            value = _ERRORS_2[kind] if kind else 0
            return value | (ALERT_BIT if self.hardware_errors else 0)
        value = (_ERRORS_1.get(kind, _RANGE_BIT_1) if kind else 0)
        for bit, name in HARDWARE_ERROR_BITS.items():
            if self.hardware_errors >> bit & 1 and name in ERROR_BITS_1.values():
                value |= bits_of([name], ERROR_BITS_1)
        return value

    # -- instructions ---------------------------------------------------------------------------
    def read(self, address: int, length: int) -> tuple[str | None, bytes]:
        if length == 0 or address + length > len(self.memory):
            return "range", b""
        return None, bytes(self.memory[address:address + length])

    def check_write(self, address: int, data: bytes) -> str | None:
        """Why a write would be refused (None when it is fine); nothing is changed."""
        end = address + len(data)
        if not data or end > len(self.memory):
            return "range"
        covered = []
        a = address
        while a < end:
            reg = self.model.at(a)
            if reg is None:
                inside = any(r.address < a < r.end for r in self.model.registers)
                return "length" if inside else "access"
            if reg.end > end:
                return "length"
            covered.append(reg)
            a = reg.end
        for reg in covered:
            value = reg.decode(data[reg.address - address:reg.end - address])
            if not reg.writable:
                return "access"
            if reg.eeprom and self._eeprom_torque_rule and self.torque:
                return "access"
            if reg.eeprom and not self._eeprom_torque_rule and self.has("lock") and self.get("lock"):
                return "access"
            lo, hi = reg.bounds
            if not lo <= value <= hi:
                return "range"
            if reg.name.startswith("goal_") and self.watchdog_tripped:
                return "range"
            if reg.name == "goal_position" and self._position_limited() and not (
                    self.get("min_position_limit") <= value <= self.get("max_position_limit")):
                return "limit"
            if reg.name == "torque_enable" and value and self.hardware_errors and self.model.protocol >= 2.0:
                return "result_fail"
        return None

    def _position_limited(self) -> bool:
        if self.model.protocol >= 2.0:
            return self.get("operating_mode") in (3,)
        return True

    def write(self, address: int, data: bytes) -> tuple[str | None, dict[str, int]]:
        """Apply a write after checking it in full; returns (error, changed registers by name)."""
        error = self.check_write(address, data)
        if error:
            return error, {}
        changed = {}
        a = address
        while a < address + len(data):
            reg = self.model.at(a)
            assert reg is not None  # check_write walked the same registers
            changed[reg.name] = reg.decode(data[a - address:reg.end - address])
            a = reg.end
        self.memory[address:address + len(data)] = data
        if "bus_watchdog" in changed and changed["bus_watchdog"] == 0:
            self.watchdog_tripped = False
        if changed.get("torque_enable") and self.model.protocol < 2.0:
            self.hardware_errors = 0  # protocol 1.0: re-enabling torque clears the shutdown
        if "baud_rate" in changed:
            for other in self.partners:
                other.set("baud_rate", changed["baud_rate"])
        return None, changed


def _clamp(reg: Register, si: float) -> int:
    lo, hi = reg.bounds
    raw = reg.from_si(si)
    return lo if raw < lo else hi if raw > hi else raw


@dataclass
class _OneShot:
    kind: str  # "drop" | "corrupt" | "garbage" | "delay"
    count: int
    ids: frozenset[int] | None
    data: bytes = b""
    seconds: float = 0.0


@dataclass
class Faults:
    """Faults applied to the chain's replies: one-shot (next N replies) or random (rates per reply).

    A "reply" is one status packet (a FAST SYNC READ reply counts once, with id 0xFE).
    """

    drop_rate: float = 0.0
    corrupt_rate: float = 0.0
    garbage_rate: float = 0.0
    seed: int | None = None
    _queue: list[_OneShot] = field(default_factory=list)
    _rng: random.Random = field(default_factory=random.Random)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    def _add(self, kind: str, count: int, ids: Iterable[int] | None, **kw: object) -> None:
        self._queue.append(_OneShot(kind, count, frozenset(ids) if ids is not None else None, **kw))

    def drop(self, count: int = 1, ids: Iterable[int] | None = None) -> None:
        """Swallow the next ``count`` replies (of the given ids)."""
        self._add("drop", count, ids)

    def corrupt(self, count: int = 1, ids: Iterable[int] | None = None) -> None:
        """Flip the CRC (checksum) of the next ``count`` replies."""
        self._add("corrupt", count, ids)

    def garbage(self, data: bytes = b"\xff\x00\xfd\xff\x13\x37", count: int = 1) -> None:
        """Put ``data`` on the line before each of the next ``count`` replies."""
        self._add("garbage", count, None, data=data)

    def delay(self, seconds: float, count: int = 1, ids: Iterable[int] | None = None) -> None:
        """Hold the next ``count`` replies back by ``seconds``."""
        self._add("delay", count, ids, seconds=seconds)

    def clear(self) -> None:
        self._queue.clear()

    def apply(self, servo_id: int, packet: bytes) -> tuple[float, bytes | None]:
        """(extra delay, bytes to send or None) for one reply."""
        delay = 0.0
        out: bytes | None = packet
        for shot in list(self._queue):
            if shot.ids is not None and servo_id not in shot.ids:
                continue
            if shot.kind == "drop":
                out = None
            elif shot.kind == "corrupt" and out is not None:
                out = out[:-1] + bytes(((out[-1] ^ 0x5A),))
            elif shot.kind == "garbage" and out is not None:
                out = shot.data + out
            elif shot.kind == "delay":
                delay += shot.seconds
            shot.count -= 1
            if shot.count <= 0:
                self._queue.remove(shot)
        rng = self._rng
        if out is not None and self.drop_rate and rng.random() < self.drop_rate:
            out = None
        if out is not None and self.corrupt_rate and rng.random() < self.corrupt_rate:
            out = out[:-1] + bytes(((out[-1] ^ 0x5A),))
        if out is not None and self.garbage_rate and rng.random() < self.garbage_rate:
            out = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 8))) + out
        return delay, out


Reply = tuple[float, bytes]


class ServoChain:
    """Servos on one line: decodes instructions, applies them, produces replies with their delays."""

    def __init__(self, servos: Sequence[EmulatedServo], plant: Plant | None = None,
                 clock: Callable[[], float] = time.monotonic, faults: Faults | None = None,
                 boot_time: float = 0.05, thermal_period: float = 0.05):
        if not servos:
            raise ValueError("a chain needs at least one servo")
        protocols = {s.model.protocol for s in servos}
        if len(protocols) != 1:
            raise ConfigurationError("emulator", "models", sorted(protocols), "servos of one protocol")
        self.servos = list(servos)
        self.codec: Codec = codec_for(protocols.pop())
        self.plant: Plant = plant if plant is not None else KinematicPlant(len(servos))
        self.clock = clock
        self.faults = faults or Faults()
        self.boot_time = boot_time
        self.thermal_period = thermal_period
        self.removed: set[int] = set()
        self.lock = threading.RLock()
        self._decoder = self.codec.decoder(status=False)
        self._time: float | None = None
        self.received = 0  # instruction packets decoded
        now = clock()
        for s in self.servos:
            s.last_heard = now
        self._advance(now)
        for s in self.servos:
            s.set("goal_position", s.get("present_position"))

    @classmethod
    def from_description(cls, description: RobotDescription, protocol: float | None = None,
                         plant: Plant | None = None, return_delay: int | None = None,
                         clock: Callable[[], float] = time.monotonic, faults: Faults | None = None,
                         boot_time: float = 0.05) -> ServoChain:
        """The chain of a robot description: its models (with the protocol's firmware, its own models
        included), ids and baud.

        Joints start at their calibrated zero; ``return_delay`` (register units of 2 us) overrides
        the factory default of 250 (500 us). Consecutive joints of a model with several axes are the
        axes of one housing (two 2XL430-W250 joints: one servo with two ids).
        """
        protocol = float(protocol if protocol is not None else description.bus.protocol)
        catalogue = SHIPPED.with_models(description.models)
        models = [catalogue.find(j.model, protocol) for j in description.joints]
        servos: list[EmulatedServo] = []
        while len(servos) < len(models):
            i, model = len(servos), models[len(servos)]
            count = 1
            while count < model.axes and i + count < len(models) and models[i + count] is model:
                count += 1
            ids = [j.id for j in description.joints[i:i + count]]
            if count == model.axes:
                servos += EmulatedServo.housing(model, i, ids, baud=description.bus.baud, return_delay=return_delay)
            else:
                servos += [EmulatedServo(model, ids[0], i, baud=description.bus.baud, return_delay=return_delay)]
        if plant is None:
            plant = KinematicPlant(len(servos), initial=[float(j.to_servo(0.0)) for j in description.joints])
        return cls(servos, plant=plant, clock=clock, faults=faults, boot_time=boot_time)

    # -- lookup and faults ----------------------------------------------------------------------
    def servo(self, servo_id: int) -> EmulatedServo:
        for s in self.servos:
            if s.id == servo_id:
                return s
        raise KeyError(f"no emulated servo with id {servo_id}")

    def remove(self, servo_id: int) -> None:
        """Take a servo off the line (it hears and answers nothing) until ``restore``."""
        self.removed.add(self.servo(servo_id).index)

    def restore(self, servo_id: int) -> None:
        self.removed.discard(self.servo(servo_id).index)

    def latch(self, servo_id: int, error: str = "overload") -> None:
        """Latch a hardware error on a servo, as if its firmware had detected it."""
        with self.lock:
            s = self.servo(servo_id)
            s.latch(error)
            self.plant.set_torque({s.index: s.torque})

    # -- time -----------------------------------------------------------------------------------
    def tick(self, now: float | None = None) -> None:
        """Advance mechanics, sensing of every servo, thermal model and watchdogs to ``now`` (default: the clock)."""
        with self.lock:
            self._advance(self.clock() if now is None else now, full=True)

    def _advance(self, now: float, full: bool = False) -> None:
        """Plant to ``now``; every ``thermal_period``: all servos sensed, heated, watchdogs checked.

        Between those, servos are sensed only when read (``_fresh``): a SYNC WRITE costs no sensing.
        """
        self.plant.advance(now)
        if not full and self._time is not None and now - self._time < self.thermal_period:
            self._watchdogs(now)
            return
        dt = 0.0 if self._time is None else now - self._time
        self._time = now
        states = self.plant.present(range(len(self.servos)))
        for s in self.servos:
            state = states[s.index]
            if s.sense(state) | s.heat(state, dt):
                self.plant.set_torque({s.index: s.torque})
        self._watchdogs(now)

    def _fresh(self, servos: Iterable[EmulatedServo]) -> None:
        """Present registers of the servos about to be read, from the plant."""
        servos = list(servos)
        states = self.plant.present([s.index for s in servos])
        for s in servos:
            if s.sense(states[s.index]):
                self.plant.set_torque({s.index: s.torque})

    def _watchdogs(self, now: float) -> None:
        for s in self.servos:
            if s.watchdog_address is None or s.watchdog_tripped:
                continue
            units = s.memory[s.watchdog_address]  # 1..127 x 20 ms; 0 off (-1, tripped, reads 255)
            if 0 < units < 128 and now - s.last_heard > units * 0.02 and s.torque:
                self._fresh([s])
                s.watchdog_tripped = True
                s.set("bus_watchdog", -1)
                s.set("goal_position", s.get("present_position"))
                self.plant.set_goals({s.index: s.model.register("present_position").to_si(s.get("present_position"))})

    # -- the line -------------------------------------------------------------------------------
    def receive(self, data: bytes, baud: int | None = None) -> list[Reply]:
        """Consume instruction bytes heard at ``baud`` (None: any); return (delay, bytes) replies."""
        with self.lock:
            packets = self._decoder.feed(data)
            if not packets:
                return []
            now = self.clock()
            self._advance(now)
            replies: list[Reply] = []
            for packet in packets:
                self.received += 1
                hears: dict[int | None, bool] = {}  # by servo baud: few distinct values
                listening = []
                for s in self.servos:
                    if s.index in self.removed or now < s.booting_until:
                        continue
                    rate = s.baud
                    if rate not in hears:
                        hears[rate] = baud is None or rate is None or same_baud(rate, baud)
                    if hears[rate]:
                        listening.append(s)
                replies += self._handle(packet, listening, now)
            return replies

    def _reply(self, s: EmulatedServo, kind: str | None, params: bytes = b"", level: int = 2,
               servo_id: int | None = None) -> list[Reply]:
        """A status packet from ``s`` if its status return level allows (PING 0, READ 1, others 2).

        ``servo_id`` is the id the reply carries when a write just changed it (the one addressed).
        """
        if s.status_return_level < level:
            return []
        servo_id = s.id if servo_id is None else servo_id
        packet = self.codec.encode_status(servo_id, s.status_error(kind), params)
        delay, out = self.faults.apply(servo_id, packet)
        return [] if out is None else [(s.return_delay_s + delay, out)]

    def _handle(self, p: InstructionPacket, listening: list[EmulatedServo], now: float) -> list[Reply]:
        """Run one instruction on the servos it addresses (every listening one for the broadcast id)."""
        broadcast = p.id == BROADCAST_ID
        targets = listening if broadcast else [s for s in listening if s.id == p.id]
        for s in targets:
            s.last_heard = now
        if p.instruction in _GROUP_INSTRUCTIONS and not broadcast:
            return []  # SYNC and BULK instructions are only heard on the broadcast id
        if p.instruction not in self.codec.instructions:
            return [] if broadcast else [r for s in targets for r in self._reply(s, "instruction")]
        handler = self._HANDLERS.get(p.instruction)
        if handler is None or not targets:
            return []
        try:
            return handler(self, p, targets, now)
        except ValueError:  # parameters too short, or not splitting into items
            return [] if broadcast else self._reply(targets[0], "length")

    def _acknowledge(self, p: InstructionPacket, s: EmulatedServo, kind: str | None = None) -> list[Reply]:
        """The status packet of an instruction addressed to one servo (none for the broadcast id)."""
        return [] if p.id == BROADCAST_ID else self._reply(s, kind)

    # -- one handler per instruction: (packet, servos addressed, now) -> replies -------------------
    def _ping(self, p: InstructionPacket, targets: list[EmulatedServo], now: float) -> list[Reply]:
        if p.id == BROADCAST_ID and self.codec.protocol < 2.0:
            return []  # protocol 1.0: every servo would answer at once
        return [r for s in sorted(targets, key=lambda s: s.id) for r in self._pong(s)]

    def _pong(self, s: EmulatedServo) -> list[Reply]:
        return self._reply(s, None, self.codec.ping_reply_params(s.model.number, s.model.firmware), level=0)

    def _read(self, p: InstructionPacket, targets: list[EmulatedServo], now: float) -> list[Reply]:
        if p.id == BROADCAST_ID:
            return []
        address, length = self.codec.parse_address_length(p.params)
        s = targets[0]
        self._fresh([s])
        error, data = s.read(address, length)
        return self._reply(s, error, data, level=1)

    def _write(self, p: InstructionPacket, targets: list[EmulatedServo], now: float) -> list[Reply]:
        address, data = self.codec.parse_write(p.params)
        return self._answer_writes(p, targets, lambda s: self._write_now(s, address, data))

    def _reg_write(self, p: InstructionPacket, targets: list[EmulatedServo], now: float) -> list[Reply]:
        address, data = self.codec.parse_write(p.params)
        return self._answer_writes(p, targets, lambda s: self._register(s, address, data))

    def _action(self, p: InstructionPacket, targets: list[EmulatedServo], now: float) -> list[Reply]:
        for s in targets:
            if s.pending is not None:
                self._write_now(s, *s.pending)
                s.pending = None
                s.set("registered_instruction", 0)
        return self._acknowledge(p, targets[0])

    def _factory_reset(self, p: InstructionPacket, targets: list[EmulatedServo], now: float) -> list[Reply]:
        option = p.params[0] if p.params else 0xFF
        out = self._acknowledge(p, targets[0])  # sent under the settings it was received with
        for s in targets:
            s.factory(keep_id=option in (0x01, 0x02), keep_baud=option == 0x02)
            self._apply(s, {"torque_enable": 0})
        return out

    def _reboot(self, p: InstructionPacket, targets: list[EmulatedServo], now: float) -> list[Reply]:
        out = self._acknowledge(p, targets[0])
        for s in targets:
            s.reset_ram()
            s.booting_until = now + self.boot_time
            self._apply(s, {"torque_enable": 0, "goal_position": s.get("goal_position")})
        return out

    def _clear(self, p: InstructionPacket, targets: list[EmulatedServo], now: float) -> list[Reply]:
        return self._acknowledge(p, targets[0], "result_fail" if targets[0].torque else None)

    def _sync_write(self, p: InstructionPacket, targets: list[EmulatedServo], now: float) -> list[Reply]:
        address, _, items = self.codec.parse_sync_write(p.params)
        self._write_each(targets, [(servo_id, address, data) for servo_id, data in items.items()])
        return []

    def _bulk_write(self, p: InstructionPacket, targets: list[EmulatedServo], now: float) -> list[Reply]:
        self._write_each(targets, self.codec.parse_bulk_write(p.params))
        return []

    def _sync_read(self, p: InstructionPacket, targets: list[EmulatedServo], now: float) -> list[Reply]:
        address, length, ids = self.codec.parse_sync_read(p.params)
        return self._read_each(p, targets, [(servo_id, address, length) for servo_id in ids])

    def _bulk_read(self, p: InstructionPacket, targets: list[EmulatedServo], now: float) -> list[Reply]:
        return self._read_each(p, targets, self.codec.parse_bulk_read(p.params))

    _HANDLERS: ClassVar[dict[int, Callable[..., list[Reply]]]] = {
        Instruction.PING: _ping,
        Instruction.READ: _read,
        Instruction.WRITE: _write,
        Instruction.REG_WRITE: _reg_write,
        Instruction.ACTION: _action,
        Instruction.FACTORY_RESET: _factory_reset,
        Instruction.REBOOT: _reboot,
        Instruction.CLEAR: _clear,
        Instruction.SYNC_WRITE: _sync_write,
        Instruction.BULK_WRITE: _bulk_write,
        Instruction.SYNC_READ: _sync_read,
        Instruction.FAST_SYNC_READ: _sync_read,
        Instruction.BULK_READ: _bulk_read,
        Instruction.FAST_BULK_READ: _bulk_read,
    }

    # -- what the handlers share ------------------------------------------------------------------
    def _answer_writes(self, p: InstructionPacket, targets: list[EmulatedServo],
                       apply: Callable[[EmulatedServo], str | None]) -> list[Reply]:
        """Apply a (REG_)WRITE to each servo; each answers under the id and return level it was sent under."""
        out = []
        for s in targets:
            addressed, answers = s.id, s.status_return_level >= 2
            error = apply(s)
            if p.id != BROADCAST_ID and answers:
                out += self._reply(s, error, level=0, servo_id=addressed)
        return out

    def _write_now(self, s: EmulatedServo, address: int, data: bytes) -> str | None:
        """A write applied to the servo and the plant; returns why it was refused (None: it was not)."""
        error, changed = s.write(address, data)
        self._apply(s, changed)
        return error

    def _register(self, s: EmulatedServo, address: int, data: bytes) -> str | None:
        """A REG_WRITE: checked now, held until ACTION."""
        error = s.check_write(address, data)
        if not error:
            s.pending = (address, data)
            s.set("registered_instruction", 1)
        return error

    def _write_each(self, targets: list[EmulatedServo], items: Iterable[tuple[int, int, bytes]]) -> None:
        """The (id, address, data) items of a SYNC/BULK WRITE, each to the servo of that id (no replies)."""
        by_id = {s.id: s for s in targets}
        for servo_id, address, data in items:
            if servo_id in by_id:
                self._write_now(by_id[servo_id], address, data)

    def _read_each(self, p: InstructionPacket, targets: list[EmulatedServo],
                   items: list[tuple[int, int, int]]) -> list[Reply]:
        """Replies to the (id, address, length) items of a group read: one per servo, or one FAST packet."""
        by_id = {s.id: s for s in targets}
        self._fresh(by_id[i] for i, _, _ in items if i in by_id)
        if p.instruction in (Instruction.FAST_SYNC_READ, Instruction.FAST_BULK_READ):
            return self._fast(items, by_id)
        out: list[Reply] = []
        for servo_id, address, length in items:
            s = by_id.get(servo_id)
            if s is not None:
                error, data = s.read(address, length)
                out += self._reply(s, error, data or bytes(length), level=1)
        return out

    def _apply(self, s: EmulatedServo, changed: dict[str, int]) -> None:
        """Tell the plant what a write changed."""
        if "torque_enable" in changed:
            self.plant.set_torque({s.index: bool(changed["torque_enable"]) and s.torque})
        if "goal_position" in changed:
            reg = s.model.register("goal_position")
            self.plant.set_goals({s.index: float(reg.to_si(changed["goal_position"]))})

    def _fast(self, items: list[tuple[int, int, int]], by_id: dict[int, EmulatedServo]) -> list[Reply]:
        """One FAST read reply; a missing servo leaves its slot out, so the packet comes up short."""
        assert isinstance(self.codec, Protocol2)
        slots, full, delay = [], True, 0.0
        for servo_id, address, length in items:
            s = by_id.get(servo_id)
            if s is None or s.status_return_level < 1:
                full = False
                continue
            error, data = s.read(address, length)
            slots.append((s.id, s.status_error(error), data or bytes(length)))
            delay = delay or s.return_delay_s
        if not slots:
            return []
        packet = self.codec.encode_fast_status(slots)
        if not full:  # the header announced every slot: truncate to what the present servos sent
            expected = sum(length + 4 for _, _, length in items) + 1
            packet = packet[:5] + expected.to_bytes(2, "little") + packet[7:]
        extra, out = self.faults.apply(BROADCAST_ID, packet)
        return [] if out is None else [(delay + extra, out)]


# --- pseudo-terminal ------------------------------------------------------------------------------

_SPEEDS = {getattr(termios, name): int(name[1:]) for name in dir(termios)
           if name.startswith("B") and name[1:].isdigit()}


class PtyServer:
    """Serves a ``ServoChain`` on a pseudo-terminal: ``path`` is a serial port for any client.

    ``link`` makes a symlink to it (e.g. ``/tmp/hexapod``): an existing path is refused unless it is a
    stale link of an earlier emulator (one to a pseudo-terminal that no longer exists), and ``stop``
    removes the link only while it still points to this server. ``wire_time`` paces replies as a real
    line at the client's baud would (10 bits per byte). Use as a context manager, or
    ``start()``/``stop()`` (a thread), or ``serve_forever()`` in the calling thread.
    """

    def __init__(self, chain: ServoChain, link: str | os.PathLike[str] | None = None, tick: float = 0.01,
                 wire_time: bool = False):
        self.chain = chain
        self.tick = tick
        self.wire_time = wire_time
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        self.link = Path(link) if link is not None else None
        self._linked = False
        if self.link is not None:
            try:
                self._make_link(self.link)
            except BaseException:
                self._close_pty()
                raise
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def line_baud(self) -> int | None:
        """The rate the client configured on its end (None when it is not a standard one)."""
        try:
            return _SPEEDS.get(termios.tcgetattr(self._slave)[4])
        except termios.error:
            return None

    def serve_forever(self, duration: float | None = None) -> None:
        """Answer instructions until ``stop``/``request_stop`` (or for ``duration`` seconds)."""
        until = None if duration is None else time.monotonic() + duration
        while not self._stop.is_set() and (until is None or time.monotonic() < until):
            ready, _, _ = select.select([self._master], [], [], self.tick)
            if not ready:
                self.chain.tick()
                continue
            try:
                data = os.read(self._master, 4096)
            except OSError:
                return
            baud = self.line_baud()
            for delay, chunk in self.chain.receive(data, baud):
                if self.wire_time and baud:
                    delay += wire_seconds(len(chunk), baud)
                if delay > 0:
                    time.sleep(delay)
                os.write(self._master, chunk)

    def request_stop(self) -> None:
        """Ask ``serve_forever`` to return within one tick (safe from a signal handler)."""
        self._stop.set()

    def start(self) -> PtyServer:
        self._thread = threading.Thread(target=self.serve_forever, name=f"pty-emulator {self.path}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving, close the pseudo-terminal and remove the link."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
            self._thread = None
        self._remove_link()  # before the pty goes: until then no other emulator may take the link
        self._close_pty()

    def _close_pty(self) -> None:
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self._master = self._slave = -1

    def _make_link(self, link: Path) -> None:
        """Point ``link`` at the port, replacing nothing but a stale link of an earlier emulator.

        Replacing a file or directory would destroy data, and replacing a link to a port still served
        would take a running emulator's clients (and that emulator would remove our link on exit).
        Emulators hold a lock on the link's directory while they check and link, so two starting at
        once cannot both take the same stale link.
        """
        try:
            directory = os.open(link.parent, os.O_RDONLY)
        except OSError as exc:
            raise AdaptError(f"cannot link {link} to the emulated port: {exc.strerror} ({link.parent})",
                             "create the directory, or choose another link path") from None
        try:
            fcntl.flock(directory, fcntl.LOCK_EX)
            refused = self._link_refusal(link)
            if refused is not None:
                raise AdaptError(f"cannot link {link} to the emulated port: {refused[0]}", refused[1])
            if link.is_symlink():
                link.unlink()
            link.symlink_to(self.path)
            self._linked = True
        finally:
            os.close(directory)  # releases the lock

    def _link_refusal(self, link: Path) -> tuple[str, str] | None:
        """Why ``link`` must not be replaced (cause, fix), or None when it is absent or a stale link."""
        other = "choose another link path, or remove it if nothing needs it"
        if not link.is_symlink():
            if not link.exists():
                return None
            return ("it is a directory" if link.is_dir() else "it exists and is not a link"), other
        target = os.readlink(link)
        here, there = Path(self.path), Path(os.path.normpath(link.parent / target))
        if there.parent != here.parent or there.name.rstrip("0123456789") != here.name.rstrip("0123456789"):
            return f"it links to {target}, which is not a pseudo-terminal", other
        if there != here and link.exists():  # our own pty may reuse the number of a dead emulator's
            return (f"it links to {target}, which is still served",
                    "stop the emulator serving it, or choose another link path")
        return None

    def _remove_link(self) -> None:
        """Remove the link we made, unless someone has since pointed it elsewhere."""
        if not self._linked or self.link is None:
            return
        self._linked = False
        try:
            if os.readlink(self.link) == self.path:
                self.link.unlink()
        except OSError:
            pass

    def __enter__(self) -> PtyServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
