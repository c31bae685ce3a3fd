"""Transactions on one Dynamixel line: ping, read, write, sync/bulk reads, reboot; registers by name.

``DynamixelPort`` is the layer the bring-up tools use and ``DynamixelBus`` is built on. Every
transaction holds the port's lock, discards stale input, sends one instruction and collects the
expected status packets until a deadline computed from the baud rate (bytes on the wire, one
return delay per reply, the USB latency timer, a margin). Failed exchanges are retried a bounded
number of times; what finally fails is named: ``MissingServo`` (nothing came back from that id),
``CorruptPacket`` (something came back, but not a valid reply), ``ServoError`` (the servo refused).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

from hal.dynamixel.codec import (
    BROADCAST_ID,
    HARDWARE_ERROR_BITS,
    Codec,
    Protocol2,
    StatusPacket,
    bit_names,
    codec_for,
)
from hal.dynamixel.tables import SHIPPED, Catalogue, Model, Register, RegisterError
from hal.dynamixel.transport import PortGone, SerialTransport, Transport, wire_seconds
from hal.errors import CommunicationError, CorruptPacket, HardwareError, MissingServo, SafetyError, ServoError

SCAN_MARGIN = 0.004  # s: id-by-id scans wait less than transactions with servos known to be there
SCAN_RETRY_TIME = 1.0  # s: after its first pass and first retry, a scan starts no retry round after this

#: The fix for each complaint a status packet can carry (both protocols' names).
ERROR_HINTS = {
    "access": "the register is read-only, or is in EEPROM and torque is on: turn torque off on servo {id} first",
    "data_range": "the value is outside what the register accepts: keep within the range its control table gives",
    "range": "the value or address is outside what the servo accepts: keep within its control table's ranges",
    "data_limit": "the goal is outside the servo's limits (min/max_position_limit): move within them",
    "data_length": "the data length does not match the register: write whole registers",
    "instruction_error": "the servo does not know this instruction: check the protocol and the firmware",
    "instruction": "the servo does not know this instruction: check the protocol and the firmware",
    "crc_error": "the servo received a corrupted packet: check cabling and termination",
    "checksum": "the servo received a corrupted packet: check cabling and termination",
    "result_fail": "the servo cannot do it now (a latched hardware error refuses torque): "
                   "remove the cause, then reboot servo {id}",
}


@dataclass(frozen=True)
class PingReply:
    """Who answered a PING."""

    id: int
    model_number: int | None  # None on protocol 1.0 (PING carries no data there)
    firmware: int | None
    model: Model | None

    @property
    def model_name(self) -> str:
        if self.model is not None:
            return self.model.label
        return "unknown" if self.model_number is None else f"model {self.model_number}"


class ScanResult(list[PingReply]):
    """The servos a scan found, in id order, and what got in the way.

    ``corrupt`` counts replies that failed their checks; ``rounds`` the retry rounds spent on them;
    ``unresolved`` names ids that gave a corrupt or late reply but never a valid one. ``complete`` is
    False when corruption outlasted the retries (on a broadcast PING a corrupt reply's id is unknown,
    so it cannot be named): a servo may then be missing from the list.
    """

    def __init__(self, found: list[PingReply], corrupt: int = 0, rounds: int = 0,
                 unresolved: Sequence[int] = (), complete: bool = True):
        super().__init__(found)
        self.corrupt = corrupt
        self.rounds = rounds
        self.unresolved = tuple(unresolved)
        self.complete = complete and not self.unresolved


class SlotReply(NamedTuple):
    """One servo's share of a group read."""

    id: int
    error: int
    data: bytes


class DynamixelPort:
    """One serial line (or in-memory link) speaking one protocol.

    ``catalogue`` holds the models it can name and identify (default: the shipped ones; give a robot
    description's, ``SHIPPED.with_models(description.models)``, to meet its own models too).
    """

    def __init__(self, transport: Transport, protocol: float = 2.0, retries: int = 3, margin: float = 0.015,
                 return_delay: float = 0.0005, catalogue: Catalogue | None = None):
        self.transport = transport
        self.catalogue = catalogue or SHIPPED
        self.codec: Codec = codec_for(protocol)
        self.protocol = self.codec.protocol
        self.retries = retries
        self.margin = margin  # s on top of the wire time: scheduling of the other end, adapter buffering
        self.return_delay = return_delay  # assumed per reply (the factory default is 500 us)
        self._decoder = self.codec.decoder(status=True)
        self._models: dict[int, Model] = {}
        self.last_error: dict[int, int] = {}  # latest error byte per id
        self.corrupt_replies = 0  # replies that failed their checks, since the port was opened
        self._read_packets: dict[tuple[int, int, tuple[int, ...], str], bytes] = {}

    @classmethod
    def open(cls, port: str, baud: int = 1_000_000, protocol: float = 2.0, retries: int = 3,
             margin: float = 0.015, catalogue: Catalogue | None = None) -> DynamixelPort:
        """Open a serial port (``PortNotFound`` / ``PortPermissionDenied`` name what is wrong)."""
        return cls(SerialTransport(port, baud), protocol, retries=retries, margin=margin, catalogue=catalogue)

    @property
    def name(self) -> str:
        return self.transport.name

    @property
    def baud(self) -> int:
        return self.transport.baud

    def set_baud(self, baud: int) -> None:
        self.transport.set_baud(baud)

    def close(self) -> None:
        self.transport.close()

    def __enter__(self) -> DynamixelPort:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the exchange ---------------------------------------------------------------------------
    def timeout(self, tx_bytes: int, rx_bytes: int, replies: int) -> float:
        """Seconds to wait for ``replies`` status packets totalling ``rx_bytes`` after sending ``tx_bytes``."""
        wire = wire_seconds(tx_bytes + rx_bytes, self.transport.baud)
        return wire + replies * self.return_delay + 2 * self.transport.latency_s + self.margin

    def exchange(self, packet: bytes, ids: Sequence[int], rx_bytes: int, timeout: float | None = None,
                 params: int | None = None, strays: set[int] | None = None) -> tuple[dict[int, StatusPacket], bool]:
        """Send ``packet`` and collect one status packet per id in ``ids`` (in any order).

        With ``params`` set, a reply must carry that many parameter bytes (or report an instruction
        error): the protocol has no sequence numbers, so this is what keeps a late reply to an earlier,
        timed-out request from being taken for the answer to this one. ``strays`` collects the ids of
        valid replies nobody waited for (late answers to earlier requests: those servos exist).
        Returns the packets received and whether anything corrupt or incomplete was seen.
        """
        transport, decoder = self.transport, self._decoder
        if timeout is None:
            timeout = self.timeout(len(packet), rx_bytes, len(ids))
        with transport.lock:
            stale = transport.discard_input()
            if stale and strays is not None:
                decoder.reset()
                strays.update(p.id for p in decoder.feed(stale))
            decoder.reset()
            transport.write(packet)
            deadline = transport.now() + timeout
            want = set(ids)
            got: dict[int, StatusPacket] = {}
            while want:
                data = transport.read(deadline)
                if data:
                    for p in decoder.feed(data):
                        if p.id in want and (params is None or len(p.params) == params
                                             or self.codec.instruction_errors(p.error)):
                            got[p.id] = p  # type: ignore[assignment]
                            want.discard(p.id)
                        elif strays is not None and p.id not in got:
                            strays.add(p.id)
                elif transport.now() >= deadline:
                    break
            self.corrupt_replies += decoder.rejected + bool(decoder.pending)
            return got, bool(decoder.rejected or decoder.discarded or decoder.pending)

    def send(self, packet: bytes) -> None:
        """Send an instruction that gets no reply (broadcast, SYNC/BULK WRITE)."""
        with self.transport.lock:
            self.transport.discard_input()
            self.transport.write(packet)

    def _one(self, servo_id: int, packet: bytes, rx_params: int, what: str, check: bool = True) -> StatusPacket:
        """A unicast instruction with one status reply, retried; raises what finally went wrong."""
        rx = self.codec.status_length(rx_params)
        corrupt = False
        for _ in range(self.retries + 1):
            got, bad = self.exchange(packet, (servo_id,), rx, params=rx_params)
            corrupt |= bad
            if servo_id in got:
                reply = got[servo_id]
                self.last_error[servo_id] = reply.error
                if check:
                    self.check_status(servo_id, reply.error, what)
                return reply
        raise self.no_reply(servo_id, corrupt, what)

    def no_reply(self, servo_id: int, corrupt: bool, what: str) -> CommunicationError | MissingServo:
        if corrupt:
            return CorruptPacket(f"servo {servo_id} on {self.name}: corrupt or incomplete reply to {what} "
                                 f"after {self.retries + 1} tries")
        return MissingServo(servo_id, self.name)

    def check_status(self, servo_id: int, error: int, what: str) -> None:
        """Raise ``ServoError`` when a status error byte says the servo refused the instruction."""
        errors = self.codec.instruction_errors(error)
        if errors:
            hint = ERROR_HINTS.get(errors[0], "see the servo's e-Manual").format(id=servo_id)
            raise ServoError(servo_id, errors, f"servo {servo_id} refused {what}: {', '.join(errors)}", hint)

    # -- instructions ---------------------------------------------------------------------------
    def ping(self, servo_id: int) -> PingReply:
        """PING one servo (on protocol 1.0 its model is then read from its control table)."""
        reply = self._one(servo_id, self.codec.ping(servo_id), self.codec.ping_params, "PING", check=False)
        return self.identify(self._ping_reply(reply))

    def _ping_reply(self, reply: StatusPacket) -> PingReply:
        parsed = self.codec.parse_ping_reply(reply.params)
        if parsed is None:
            return PingReply(reply.id, None, None, None)
        number, firmware = parsed
        return PingReply(reply.id, number, firmware, self.catalogue.by_number(number))

    def scan(self, ids: Sequence[int] | None = None, window: float = 0.25,
             retry_time: float = SCAN_RETRY_TIME) -> ScanResult:
        """Every servo that answers: one broadcast PING on protocol 2.0, id by id on 1.0 or for ``ids``.

        A corrupt reply must not pass for an absent servo: a broadcast PING that saw one is repeated, and
        an id that gave a corrupt or late reply is pinged again with a full-length timeout: at most
        ``retries`` more rounds, the second and later ones only within ``retry_time`` s of the first pass.
        Ids in ``ids`` that gave no reply at all get one full-length try too (a slow servo is not an absent
        one). On protocol 1.0 the model number is then read from each servo's control table.
        """
        corrupt_before = self.corrupt_replies
        if self.protocol >= 2.0 and ids is None:
            got, rounds, unresolved, complete = self._scan_broadcast(window, retry_time)
        else:
            got, rounds, unresolved, complete = self._scan_ids(ids, retry_time)
        found = [self.identify(self._ping_reply(got[i])) for i in sorted(got)]
        for p in found:
            if p.model is not None:
                self._models[p.id] = p.model
        return ScanResult(found, self.corrupt_replies - corrupt_before, rounds, unresolved, complete)

    def _scan_broadcast(self, window: float, retry_time: float
                        ) -> tuple[dict[int, StatusPacket], int, list[int], bool]:
        """Broadcast PINGs until one sees no corrupt reply (bounded); the replies of all of them."""
        packet, ids = self.codec.ping(BROADCAST_ID), range(self.codec.max_id + 1)
        got, bad = self.exchange(packet, ids, 0, timeout=window)
        retry_until, rounds = self.transport.now() + retry_time, 0
        while bad and rounds < self.retries and (not rounds or self.transport.now() < retry_until):
            replies, bad = self.exchange(packet, ids, 0, timeout=window)
            got.update(replies)
            rounds += 1
        return got, rounds, [], not bad

    def _scan_ids(self, ids: Sequence[int] | None, retry_time: float
                  ) -> tuple[dict[int, StatusPacket], int, list[int], bool]:
        """PING id by id with a short timeout, then retry what gave a corrupt or late reply (and named ids)."""
        codec = self.codec
        scanned = list(ids) if ids is not None else list(range(codec.max_id + 1))
        got: dict[int, StatusPacket] = {}
        evidence: set[int] = set()  # ids that sent something: corrupt, or valid but late
        rx = codec.ping_status_length

        def ping_each(todo: Sequence[int], timeout: float | None) -> None:
            for servo_id in todo:
                replies, bad = self.exchange(codec.ping(servo_id), (servo_id,), rx, timeout, strays=evidence)
                got.update(replies)
                if bad:
                    evidence.add(servo_id)

        ping_each(scanned, self.timeout(len(codec.ping(BROADCAST_ID)), rx, 1) - self.margin + SCAN_MARGIN)
        retry_until, rounds = self.transport.now() + retry_time, 0
        while rounds < self.retries and (not rounds or self.transport.now() < retry_until):
            todo = [i for i in scanned if i not in got and (i in evidence or (ids is not None and not rounds))]
            if not todo:
                break
            ping_each(todo, None)
            rounds += 1
        unresolved = sorted(i for i in evidence if i not in got and i in scanned)
        return got, rounds, unresolved, not unresolved

    def identify(self, p: PingReply) -> PingReply:
        """Protocol 1.0: the model number and firmware come from addresses 0 and 2, not the PING.

        A servo that answered the PING but not this read stays listed, of unknown model.
        """
        if p.model_number is not None:
            return p
        try:
            data = self.read(p.id, 0, 3)
        except PortGone:
            raise
        except HardwareError:
            return p
        number = data[0] | data[1] << 8
        return PingReply(p.id, number, data[2], self.catalogue.by_number(number))

    def read(self, servo_id: int, address: int, length: int, what: str | None = None) -> bytes:
        reply = self._one(servo_id, self.codec.read(servo_id, address, length), length,
                          what or f"READ of {length} bytes at {address}")
        if len(reply.params) != length:
            raise CorruptPacket(f"servo {servo_id} answered {len(reply.params)} bytes for a {length}-byte read")
        return reply.params

    def write(self, servo_id: int, address: int, data: bytes, what: str | None = None) -> None:
        """WRITE; to the broadcast id it is sent without waiting for replies."""
        packet = self.codec.write(servo_id, address, data)
        if servo_id == BROADCAST_ID:
            self.send(packet)
        else:
            self._one(servo_id, packet, 0, what or f"WRITE of {len(data)} bytes at {address}")

    def reg_write(self, servo_id: int, address: int, data: bytes) -> None:
        self._one(servo_id, self.codec.reg_write(servo_id, address, data), 0, "REG_WRITE")

    def action(self, servo_id: int = BROADCAST_ID) -> None:
        self.send(self.codec.action(servo_id))

    def sync_write(self, address: int, length: int, items: Sequence[tuple[int, bytes]]) -> None:
        self.send(self.codec.sync_write(address, length, items))

    def bulk_write(self, items: Sequence[tuple[int, int, bytes]]) -> None:
        self.send(self.codec.bulk_write(items))

    def reboot(self, servo_id: int, wait: float = 2.0) -> None:
        """REBOOT, then wait until the servo answers again (it is deaf while it boots)."""
        self._one(servo_id, self.codec.reboot(servo_id), 0, "REBOOT")
        deadline = self.transport.now() + wait
        while True:
            got, _ = self.exchange(self.codec.ping(servo_id), (servo_id,), self.codec.ping_status_length, timeout=0.02)
            if servo_id in got:
                return
            if self.transport.now() >= deadline:
                raise MissingServo(servo_id, self.name, "it did not come back after a reboot: check its power")

    def factory_reset(self, servo_id: int, option: int = 0x02) -> None:
        """FACTORY_RESET (default keeps id and baud on protocol 2.0)."""
        self._one(servo_id, self.codec.factory_reset(servo_id, option), 0, "FACTORY_RESET")

    def group_read(self, address: int, length: int, ids: Sequence[int], mode: str = "sync"
                   ) -> tuple[dict[int, SlotReply], bool]:
        """Read the same block from several servos in one transaction (``mode`` fast, sync or bulk).

        Returns the replies (missing ids absent) and whether anything corrupt was seen; no retries.
        """
        codec = self.codec
        key = (address, length, tuple(ids), mode)
        packet = self._read_packets.get(key)
        if packet is None:  # read instructions repeat every cycle: build each once
            if len(self._read_packets) > 256:
                self._read_packets.clear()
            if mode == "bulk":
                packet = codec.bulk_read([(i, address, length) for i in ids])
            else:
                packet = codec.sync_read(address, length, ids, fast=mode == "fast")
            self._read_packets[key] = packet
        if mode == "fast":
            assert isinstance(codec, Protocol2)
            got, bad = self.exchange(packet, (BROADCAST_ID,), codec.fast_status_length(len(ids), length))
            if BROADCAST_ID not in got:
                return {}, bad
            try:
                slots = codec.parse_fast_status(got[BROADCAST_ID], length)
            except ValueError:
                return {}, True
            return {i: SlotReply(i, e, d) for i, e, d in slots}, bad
        got, bad = self.exchange(packet, ids, codec.status_length(length) * len(ids))
        return {i: SlotReply(i, p.error, p.params) for i, p in got.items() if len(p.params) == length}, bad

    def hardware_errors(self, servo_id: int, model: Model | None = None) -> tuple[str, ...]:
        """Names of the hardware errors a servo has latched."""
        model = model or self.model_of(servo_id)
        if model.has("hardware_error_status"):
            return bit_names(self.read_register(servo_id, "hardware_error_status", model), HARDWARE_ERROR_BITS)
        self.ping(servo_id)
        error = self.last_error.get(servo_id, 0)
        return tuple(n for n in self.codec.error_names(error) if n not in self.codec.instruction_errors(error))

    # -- registers by name ------------------------------------------------------------------------
    def model_of(self, servo_id: int, name: str | None = None) -> Model:
        """The model of a servo: ``name`` if given, else what it reports (cached)."""
        if name is not None:
            model = self.catalogue.find(name, self.protocol)
            self._models[servo_id] = model
            return model
        if servo_id not in self._models:
            reply = self.ping(servo_id)
            if reply.model is None:
                raise RegisterError(f"servo {servo_id} reports {reply.model_name}, which has no control table here",
                                    "name its model, or register its table in the robot description ([[models]])")
            self._models[servo_id] = reply.model
        return self._models[servo_id]

    def register(self, servo_id: int, key: str | int, model: Model | None = None) -> Register:
        return (model or self.model_of(servo_id)).register(key)

    def read_register(self, servo_id: int, key: str | int, model: Model | None = None) -> int:
        """A register's raw value."""
        reg = self.register(servo_id, key, model)
        return reg.decode(self.read(servo_id, reg.address, reg.size, f"the read of {reg.name}"))

    def write_register(self, servo_id: int, key: str | int, value: int, model: Model | None = None) -> None:
        """Write a raw value (range-checked before anything is sent); the id register goes through ``change_id``."""
        reg = self.register(servo_id, key, model)
        if not reg.writable:
            raise RegisterError(f"{reg.name} is read-only", "choose a register its control table marks writable")
        if reg.name == "id":
            self.change_id(servo_id, value, model)
            return
        self.write(servo_id, reg.address, reg.encode(value), f"the write of {reg.name} = {value}")

    def change_id(self, servo_id: int, new_id: int, model: Model | None = None) -> None:
        """Give a servo a new id, refused when another servo answers to it: two servos on one id garble
        each other's replies and a scan shows only one. Torque is switched off first (the id is in EEPROM),
        and the servo must answer at its new id afterwards."""
        if servo_id == BROADCAST_ID:
            raise SafetyError("cannot change the id of every servo at once: they would all share it",
                              "change one servo at a time")
        model = model or self.model_of(servo_id)
        reg = model.register("id")
        reg.check(new_id)
        if new_id == servo_id:
            return
        try:
            self.ping(new_id)
        except MissingServo:
            pass
        else:
            raise SafetyError(f"cannot give servo {servo_id} id {new_id}: id {new_id} is already taken on "
                              f"{self.name}", "choose a free id (a scan lists those in use), or move that servo first")
        self.write_register(servo_id, "torque_enable", 0, model)
        self.write(servo_id, reg.address, reg.encode(new_id), f"the write of id = {new_id}")
        self._models.pop(servo_id, None)
        self._models[new_id] = model
        self.ping(new_id)

    def torque_off(self, servos: Iterable[tuple[int, Model | None]]) -> list[tuple[int, HardwareError]]:
        """Torque off on each (id, model), read back and written where it is still on; returns the servos
        that could not be reached, with why. Each costs at most the bounded retries, so the others are
        still turned off and nothing hangs."""
        failures = []
        for servo_id, model in servos:
            try:
                if self.read_register(servo_id, "torque_enable", model):
                    self.write_register(servo_id, "torque_enable", 0, model)
            except HardwareError as exc:
                failures.append((servo_id, exc))
        return failures

    def recover(self, servo_id: int, model: Model | None = None, torque: bool = True) -> tuple[str, ...]:
        """Clear a latched hardware error: reboot (2.0) or re-enable torque (1.0); returns what was latched.

        The operating mode is kept (REBOOT keeps EEPROM; it is written back if it changed anyway)
        and torque is re-enabled when ``torque``.
        """
        model = model or self.model_of(servo_id)
        latched = self.hardware_errors(servo_id, model)
        if self.protocol >= 2.0:
            mode = self.read_register(servo_id, "operating_mode", model)
            self.reboot(servo_id)
            if self.read_register(servo_id, "operating_mode", model) != mode:
                self.write_register(servo_id, "operating_mode", mode, model)
        if torque:
            self.write_register(servo_id, "torque_enable", 1, model)
        return latched
