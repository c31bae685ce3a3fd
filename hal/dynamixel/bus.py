"""``DynamixelBus``: the ``hal.ServoBus`` of a Dynamixel chain, in calibrated SI joint units.

Goals go out in one SYNC WRITE per register layout (one for a chain of one model family). Positions
and state come back with the fastest read the protocol and the models allow: FAST SYNC READ (one
reply packet for the whole chain), SYNC READ (one packet per servo), BULK READ (protocol 1.0 MX), or
one READ per servo. The instruction packets of the reads never change, so they are built once.
Calibration is the description's: ``joint = sign * (servo angle - offset)`` (``JointConfig``).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hal.description import JointConfig, RobotDescription
from hal.dynamixel.port import DynamixelPort, SlotReply
from hal.dynamixel.tables import SHIPPED, Model, Register, RegisterError
from hal.dynamixel.transport import SerialTransport, Transport
from hal.errors import (
    ConfigurationError,
    CorruptPacket,
    HardwareError,
    MissingServo,
    TorqueOffNotConfirmed,
)
from hal.interfaces import Clock, ServoBus, WallClock
from hal.robot import Robot
from hal.types import JointState

READ_MODES = ("auto", "fast", "sync", "bulk", "single")
_STRUCT = {("unsigned", 1): "B", ("unsigned", 2): "H", ("unsigned", 4): "I",
           ("signed", 1): "b", ("signed", 2): "h", ("signed", 4): "i"}


@dataclass
class _WriteGroup:
    """Joints whose register for one quantity has the same layout: one SYNC WRITE."""

    register: Register
    members: list[int]
    ids: list[int]
    packer: struct.Struct


@dataclass
class _ReadGroup:
    """Joints read with one group read of the same block."""

    address: int
    length: int
    members: list[int]
    ids: list[int]


class DynamixelBus(ServoBus):
    """Joints on one Dynamixel line, calibrated by their ``JointConfig``."""

    def __init__(self, port: DynamixelPort, joints: Sequence[JointConfig], read_mode: str = "auto",
                 torque_off_on_close: bool = True, source: str = "dynamixel bus", clock: Clock | None = None):
        self.port = port
        self.clock = clock or WallClock()  # stamps JointState: give the Robot's clock
        self.joints = tuple(joints)
        self._names = tuple(j.name for j in self.joints)
        self.models: tuple[Model, ...] = tuple(self._model(j, i, source) for i, j in enumerate(self.joints))
        self.ids = tuple(j.id for j in self.joints)
        if read_mode not in READ_MODES:
            raise ConfigurationError(source, "read_mode", read_mode, " or ".join(READ_MODES))
        self.read_mode = self._auto_mode() if read_mode == "auto" else read_mode
        self.torque_off_on_close = torque_off_on_close
        self._goal = self._write_groups("goal_position")
        self._torque = self._write_groups("torque_enable")
        self._state_names = [
            ("present_position", "present_velocity", m.effort_register.name, "present_temperature")
            for m in self.models
        ]
        self._positions = self._read_groups([("present_position",)] * len(self.joints))
        self._position_decoders = [(m.register("present_position"), j) for m, j in zip(self.models, self.joints,
                                                                                          strict=True)]
        self._state = self._read_groups(self._state_names)
        self.errors: list[int] = [0] * len(self.joints)  # latest status error byte per joint
        self._closed = False

    def _model(self, joint: JointConfig, i: int, source: str) -> Model:
        try:
            return self.port.catalogue.find(joint.model, self.port.protocol)
        except RegisterError as exc:
            raise ConfigurationError(source, f"joints[{i}].model", joint.model,
                                     f"a model this bus can drive on protocol {self.port.protocol:.1f}",
                                     exc.one_line()) from None

    @classmethod
    def from_description(cls, description: RobotDescription, port: str | None = None,
                         transport: Transport | None = None, read_mode: str = "auto", clock: Clock | None = None,
                         **port_options: float) -> DynamixelBus:
        """The bus of a robot description; ``port`` overrides its ``bus.port``.

        ``transport`` replaces the serial port entirely (e.g. a ``MemoryTransport`` to an emulator).
        ``port_options`` go to ``DynamixelPort`` (``margin``, ``return_delay``).
        """
        cls.check_description(description)
        bus_cfg = description.bus
        if transport is None:
            path = port or bus_cfg.port
            if not path:
                raise ConfigurationError(description.source, "bus.port", None, "a serial port",
                                         "set bus.port in the description, or name the port when opening it")
            transport = SerialTransport(path, bus_cfg.baud)
        try:
            link = DynamixelPort(transport, bus_cfg.protocol, retries=bus_cfg.retries,
                                 catalogue=SHIPPED.with_models(description.models), **port_options)
            return cls(link, description.joints, read_mode=read_mode, source=description.source, clock=clock)
        except BaseException:
            transport.close()
            raise

    @staticmethod
    def check_description(description: RobotDescription) -> None:
        """Refuse a description this bus cannot drive (another bus type, a model unknown on its protocol)
        before anything is opened."""
        bus_cfg = description.bus
        if bus_cfg.type != "dynamixel":
            raise ConfigurationError(description.source, "bus.type", bus_cfg.type, '"dynamixel"')
        catalogue = SHIPPED.with_models(description.models)
        for i, j in enumerate(description.joints):
            try:
                catalogue.find(j.model, bus_cfg.protocol)
            except RegisterError as exc:
                raise ConfigurationError(description.source, f"joints[{i}].model", j.model,
                                         f"a model for protocol {bus_cfg.protocol:.1f}", exc.one_line()) from None

    # -- layout ---------------------------------------------------------------------------------
    def _auto_mode(self) -> str:
        if self.port.protocol >= 2.0:
            return "fast" if all(m.fast_read for m in self.models) else "sync"
        return "bulk" if all(m.bulk_read for m in self.models) else "single"

    def _write_groups(self, name: str) -> list[_WriteGroup]:
        groups: dict[Register, _WriteGroup] = {}
        for i, (j, m) in enumerate(zip(self.joints, self.models, strict=True)):
            reg = m.register(name)
            g = groups.get(reg)
            if g is None:
                g = groups[reg] = _WriteGroup(reg, [], [], struct.Struct("<"))
            g.members.append(i)
            g.ids.append(j.id)
        for g in groups.values():
            code = _STRUCT[(g.register.encoding, g.register.size)]
            g.packer = struct.Struct("<" + ("B" + code) * len(g.ids))
        return list(groups.values())

    def _read_groups(self, names: list[tuple[str, ...]]) -> list[_ReadGroup]:
        groups: dict[tuple[int, int], _ReadGroup] = {}
        for i, (j, m) in enumerate(zip(self.joints, self.models, strict=True)):
            span = m.span(names[i])
            g = groups.setdefault(span, _ReadGroup(span[0], span[1], [], []))
            g.members.append(i)
            g.ids.append(j.id)
        return list(groups.values())

    # -- ServoBus -------------------------------------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        return self._names

    def write_positions(self, goals: np.ndarray) -> None:
        goals = np.asarray(goals, dtype=float)
        if goals.shape != (len(self.joints),):
            raise ValueError(f"expected {len(self.joints)} goals, got shape {goals.shape}")
        if not np.isfinite(goals).all():
            i = int(np.argmax(~np.isfinite(goals)))
            raise RegisterError(f"joint {self._names[i]}: goal {goals[i]} is not a number", "send finite angles")
        codec = self.port.codec
        packets = []
        for g in self._goal:
            angles = np.array([self.joints[i].to_servo(goals[i]) for i in g.members])
            raw = g.register.from_si(angles)
            lo, hi = g.register.bounds
            outside = (raw < lo) | (raw > hi)
            if outside.any():
                k = int(np.argmax(outside))
                raise RegisterError(
                    f"joint {self._names[g.members[k]]}: goal {goals[g.members[k]]:.4f} rad is beyond the servo's "
                    f"range ({lo}..{hi} ticks)", "check the joint's offset and limits in the description")
            values = [v for pair in zip(g.ids, raw.tolist(), strict=True) for v in pair]
            packets.append(codec.sync_write_body(g.register.address, g.register.size, g.packer.pack(*values)))
        for packet in packets:  # every group checked before any is sent
            self.port.send(packet)

    def set_torque(self, enabled: bool, joints: Sequence[str] | None = None) -> None:
        selected = set(range(len(self.joints))) if joints is None else {self._index(n) for n in joints}
        codec = self.port.codec
        for g in self._torque:
            items = [(self.ids[i], g.register.encode(int(enabled))) for i in g.members if i in selected]
            if items:
                self.port.send(codec.sync_write(g.register.address, g.register.size, items))

    def _index(self, name: str) -> int:
        try:
            return self._names.index(name)
        except ValueError:
            raise ConfigurationError("dynamixel bus", "joint", name, "one of " + ", ".join(self._names)) from None

    def read_positions(self) -> np.ndarray:
        replies = self._read(self._positions)
        out = np.empty(len(self.joints))
        for i, (reg, joint) in enumerate(self._position_decoders):
            out[i] = joint.to_joint(reg.to_si(reg.decode(replies[i].data)))
        return out

    def read_state(self) -> JointState:
        replies = self._read(self._state)
        stamp = self.clock.now()
        n = len(self.joints)
        pos, vel, eff, temp = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        errors: list[tuple[str, ...]] = []
        start = {i: g.address for g in self._state for i in g.members}
        for i in range(n):
            data, m, j = replies[i].data, self.models[i], self.joints[i]
            p_name, v_name, e_name, t_name = self._state_names[i]
            values = []
            for name in (p_name, v_name, e_name, t_name):
                reg = m.register(name)
                values.append(reg.decode(data[reg.address - start[i]:reg.end - start[i]]))
            pos[i] = j.to_joint(m.register(p_name).to_si(values[0]))
            vel[i] = j.sign * m.register(v_name).to_si(values[1])
            eff[i] = j.sign * values[2] * m.effort_per_unit
            temp[i] = m.register(t_name).to_si(values[3])
            errors.append(self._hardware_errors(i, replies[i].error))
        return JointState(stamp, pos, vel, eff, temp, tuple(errors))

    def _hardware_errors(self, i: int, error: int) -> tuple[str, ...]:
        codec = self.port.codec
        if not codec.hardware_alert(error):
            return ()
        if self.port.protocol >= 2.0:
            return self.port.hardware_errors(self.ids[i], self.models[i]) or ("alert",)
        return tuple(n for n in codec.error_names(error) if n not in codec.instruction_errors(error))

    def _read(self, groups: list[_ReadGroup]) -> dict[int, SlotReply]:
        """Every member of every group, retried for the missing ones, diagnosed when they stay missing."""
        out: dict[int, SlotReply] = {}
        port = self.port
        for g in groups:
            index = dict(zip(g.ids, g.members, strict=True))
            missing = list(g.ids)
            corrupt = False
            for _ in range(port.retries + 1):
                got, bad = self._read_once(g.address, g.length, missing)
                corrupt |= bad
                for servo_id, reply in got.items():
                    if servo_id in index:
                        out[index[servo_id]] = reply
                        self.errors[index[servo_id]] = reply.error
                missing = [i for i in missing if i not in got]
                if not missing:
                    break
            else:
                self._diagnose(missing, corrupt)
            for servo_id in g.ids:
                if out[index[servo_id]].error:
                    port.check_status(servo_id, out[index[servo_id]].error, "a group read")
        return out

    def _read_once(self, address: int, length: int, ids: list[int]) -> tuple[dict[int, SlotReply], bool]:
        port = self.port
        if self.read_mode != "single":
            return port.group_read(address, length, ids, self.read_mode)
        got: dict[int, SlotReply] = {}
        bad = False
        codec = port.codec
        rx = codec.status_length(length)
        for servo_id in ids:
            replies, corrupt = port.exchange(codec.read(servo_id, address, length), (servo_id,), rx)
            bad |= corrupt
            if servo_id in replies and len(replies[servo_id].params) == length:
                r = replies[servo_id]
                got[servo_id] = SlotReply(servo_id, r.error, r.params)
        return got, bad

    def _diagnose(self, missing: list[int], corrupt: bool) -> None:
        """Name what is wrong with servos that never delivered a reply."""
        port, codec = self.port, self.port.codec
        silent = []
        for servo_id in missing:
            got, _ = port.exchange(codec.ping(servo_id), (servo_id,), codec.ping_status_length)
            if servo_id not in got:
                silent.append(servo_id)
        if silent:
            others = f"; ids {', '.join(map(str, silent[1:]))} are silent too" if len(silent) > 1 else ""
            raise MissingServo(silent[0], port.name, MissingServo.hint + others)
        raise CorruptPacket(f"servos {', '.join(map(str, missing))} on {port.name}: "
                            f"{'corrupt' if corrupt else 'no'} replies to reads after {port.retries + 1} tries, "
                            "yet they answer PING")

    # -- maintenance ------------------------------------------------------------------------------
    def recover(self, joint: str) -> tuple[str, ...]:
        """Clear a joint's latched hardware error and re-enable its torque; returns what was latched."""
        i = self._index(joint)
        return self.port.recover(self.ids[i], self.models[i])

    @property
    def latency_timer_ms(self) -> int | None:
        return getattr(self.port.transport, "latency_timer_ms", None)

    def close(self) -> None:
        """Torque off on every joint, confirmed servo by servo, then release the port.

        Every servo is tried even when the line fails (an error in the torque-off SYNC WRITE must not
        leave the others powered); what could not be confirmed is raised once the port is released.
        """
        if self._closed:
            return
        self._closed = True
        failures: list[tuple[int, HardwareError]] = []
        try:
            if self.torque_off_on_close:
                try:
                    self.set_torque(False)
                except HardwareError:
                    pass  # each servo is read back below
                failures = self._confirm_torque_off()
        finally:
            self.port.close()
        if failures:
            raise TorqueOffNotConfirmed(self.port.name, failures)

    def _confirm_torque_off(self) -> list[tuple[int, HardwareError]]:
        """A SYNC WRITE gets no reply, so read each servo's torque back and write it off again where a lost
        packet left it on. Returns the servos that could not be confirmed, with why; each costs at most
        the port's bounded retries, so closing never hangs and the others are still turned off."""
        return self.port.torque_off(zip(self.ids, self.models, strict=True))


def open_robot(description: RobotDescription, port: str | None = None) -> Robot:
    """``hal.connect.open_robot`` for a description of a Dynamixel robot (``port`` overrides its port).

    Refuses a description of another bus, so this name never opens something else.
    """
    DynamixelBus.check_description(description)
    from hal.connect import open_robot as open_physical  # imported here: it brings in the camera's OpenCV

    return open_physical(description, port)
