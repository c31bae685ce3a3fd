"""Mocked hardware for tests of robot code: an emulated Dynamixel chain on a virtual clock, and its faults.

``EmulatedChain`` puts the servos of a robot description behind the real protocol (``ServoChain``) and
gives the bus, the ``Robot`` and the emulator one clock. On a ``VirtualClock`` time passes only when code
waits: ``robot.clock.sleep(1.0)`` returns at once with the servos one second further along, and so do
reply timeouts, return delays and reboots. A test then runs deterministically, in a fraction of the
motion's real duration. ``FaultInjector`` is the one place to break the line: lost, corrupt or late
replies, a servo gone from the chain, a latched hardware error.

``tools.pytest_plugin`` (installed with the package) wraps these in pytest fixtures.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from hal.description import RobotDescription, resolve_description
from hal.dynamixel.bus import DynamixelBus
from hal.dynamixel.emulator import HARDWARE_ERRORS, Faults, PtyServer, ServoChain
from hal.dynamixel.plant import KinematicPlant
from hal.dynamixel.transport import MemoryTransport
from hal.errors import AdaptError, ConfigurationError
from hal.interfaces import Clock, WallClock
from hal.robot import Robot

Joint = str | int
"""A joint by name, or its servo by id."""


def description_of(spec: RobotDescription | str | Path) -> RobotDescription:
    """A description as it is, else ``resolve_description`` of a file or a shipped robot's name."""
    return spec if isinstance(spec, RobotDescription) else resolve_description(spec)


class VirtualClock(Clock):
    """Time that passes only when someone waits: ``sleep_until(t)`` jumps to ``t`` at once.

    Calling the clock returns ``now()``, so the emulator (which takes a time function) can share it.
    """

    def __init__(self, start: float = 0.0):
        self._t = float(start)
        self._lock = threading.Lock()

    def now(self) -> float:
        return self._t

    def sleep_until(self, t: float) -> None:
        with self._lock:
            if t > self._t:
                self._t = float(t)

    def advance(self, seconds: float) -> None:
        """Let ``seconds`` pass (as a sleep of that long would)."""
        if seconds < 0:
            raise ValueError("a clock cannot go back")
        self.sleep_until(self._t + seconds)

    def __call__(self) -> float:
        return self._t


class FaultInjector:
    """Faults on an emulated chain, joints named as in the description (or servos by id).

    Reply faults (``drop``, ``corrupt``, ``delay``, ``garbage``) hit the next ``count`` status packets of
    the named joints, or of any servo when none are named. A FAST SYNC READ (the bus's read of a whole
    protocol 2.0 chain of X-series servos) comes back as one packet that belongs to no single servo: only
    a fault that names no joints reaches it.
    """

    def __init__(self, chain: ServoChain, description: RobotDescription):
        self.chain = chain
        self.description = description
        self.faults: Faults = chain.faults

    def servo_id(self, joint: Joint) -> int:
        """The servo id of a joint name (an id is returned as it is, once checked)."""
        ids = {j.name: j.id for j in self.description.joints}
        if isinstance(joint, str):
            if joint not in ids:
                raise ConfigurationError(self.description.source, "joint", joint, "one of " + ", ".join(ids))
            return ids[joint]
        if joint not in ids.values():
            raise ConfigurationError(self.description.source, "servo id", joint,
                                     "one of " + ", ".join(str(i) for i in ids.values()))
        return int(joint)

    def _ids(self, joints: Iterable[Joint] | Joint | None) -> list[int] | None:
        if joints is None:
            return None
        if isinstance(joints, (str, int)):
            joints = [joints]
        return [self.servo_id(j) for j in joints]

    def drop(self, count: int = 1, joints: Iterable[Joint] | Joint | None = None) -> None:
        """Lose the next ``count`` replies: the bus times out and retries."""
        self.faults.drop(count, self._ids(joints))

    def corrupt(self, count: int = 1, joints: Iterable[Joint] | Joint | None = None) -> None:
        """Break the checksum of the next ``count`` replies."""
        self.faults.corrupt(count, self._ids(joints))

    def delay(self, seconds: float, count: int = 1, joints: Iterable[Joint] | Joint | None = None) -> None:
        """Hold the next ``count`` replies back by ``seconds`` (past the bus's timeout, they count as lost)."""
        self.faults.delay(seconds, count, self._ids(joints))

    def garbage(self, count: int = 1, data: bytes = b"\xff\x00\xfd\xff\x13\x37") -> None:
        """Put noise on the line before each of the next ``count`` replies."""
        self.faults.garbage(data, count)

    def random(self, drop: float = 0.0, corrupt: float = 0.0, garbage: float = 0.0) -> None:
        """Fractions of all later replies that are lost, corrupted or preceded by noise (seeded by the chain)."""
        for name, value in (("drop", drop), ("corrupt", corrupt), ("garbage", garbage)):
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be a fraction in [0, 1], got {value}")
        self.faults.drop_rate, self.faults.corrupt_rate, self.faults.garbage_rate = drop, corrupt, garbage

    def remove(self, joint: Joint) -> None:
        """Take a joint's servo off the chain (a cut cable): it hears and answers nothing until ``restore``."""
        self.chain.remove(self.servo_id(joint))

    def restore(self, joint: Joint) -> None:
        self.chain.restore(self.servo_id(joint))

    def latch(self, joint: Joint, error: str = "overload") -> None:
        """Latch a hardware error on a joint's servo, as its firmware would: torque cut, Alert set, cleared
        only by a reboot (``DynamixelBus.recover``)."""
        if error not in HARDWARE_ERRORS:
            raise AdaptError(f"no hardware error named {error!r}", "choose one of " + ", ".join(HARDWARE_ERRORS))
        self.chain.latch(self.servo_id(joint), error)

    def clear(self) -> None:
        """No more faults: pending one-shot faults and random rates dropped, removed servos back on the chain."""
        self.faults.clear()
        self.random()
        self.chain.removed.clear()


class EmulatedChain:
    """The servos of a description, emulated in memory behind the real protocol, on one clock.

    ``clock`` defaults to a fresh ``VirtualClock``; the plant (``KinematicPlant``, joints slewing at
    ``speed`` rad/s) follows it, and so do the bus built by ``bus()``/``robot()``: timeouts, waits and
    reading stamps. ``initial`` gives joint angles (rad, calibrated) to start at instead of zero.
    ``return_delay`` is the servos' register (2 us units, default the factory's 500 us).
    """

    def __init__(self, description: RobotDescription, clock: Clock | None = None, speed: float = 6.0,
                 initial: Mapping[str, float] | None = None, protocol: float | None = None,
                 return_delay: int | None = None, seed: int | None = None):
        self.description = description
        self.clock: Clock = clock if clock is not None else VirtualClock()
        self.plant = KinematicPlant(len(description.joints), speed=speed,
                                    initial=[float(j.to_servo(0.0)) for j in description.joints])
        self.chain = ServoChain.from_description(description, protocol, plant=self.plant, return_delay=return_delay,
                                                 clock=self.clock.now, faults=Faults(seed=seed))
        self.faults = FaultInjector(self.chain, description)
        self.port: str | None = None  # the pseudo-terminal's path once served
        if initial:
            self.place(initial)

    @property
    def protocol(self) -> float:
        return self.chain.codec.protocol

    def transport(self) -> MemoryTransport:
        """A fresh in-memory link to the chain, on the chain's clock."""
        return MemoryTransport(self.chain, self.description.bus.baud, name=f"emulated:{self.description.name}",
                               clock=self.clock)

    def bus(self, **port_options: float) -> DynamixelBus:
        """The description's ``DynamixelBus`` over the chain (``port_options``: ``margin``, ``return_delay``)."""
        return DynamixelBus.from_description(self.description, transport=self.transport(), clock=self.clock,
                                             **port_options)

    def robot(self, **port_options: float) -> Robot:
        """A ``Robot`` (the description's safety rules) over ``bus()``, its clock the chain's."""
        return Robot.from_description(self.description, self.bus(**port_options), clock=self.clock)

    def place(self, angles: Mapping[str, float] | None = None, **by_name: float) -> None:
        """Put joints where they are, as if moved by hand (rad, calibrated): the start of a homing test."""
        index = {j.name: i for i, j in enumerate(self.description.joints)}
        for name, angle in {**(angles or {}), **by_name}.items():
            if name not in index:
                raise ConfigurationError(self.description.source, "joint", name, "one of " + ", ".join(index))
            i = index[name]
            servo = float(self.description.joints[i].to_servo(float(angle)))
            with self.chain.lock:
                self.plant.position[i] = self.plant.goal[i] = servo
                self.plant.velocity[i] = 0.0
        self.chain.tick()

    def joint_positions(self) -> np.ndarray:
        """Where the joints really are (rad, calibrated), read from the mechanics, not over the bus."""
        self.chain.tick()
        return np.array([float(j.to_joint(self.plant.position[i])) for i, j in enumerate(self.description.joints)])

    def serve(self) -> PtyServer:
        """Serve the chain on a pseudo-terminal (started; ``stop()`` it). Any serial client opens ``.path``.

        A serial port lives in wall time: the chain must run on a wall clock, not a virtual one.
        """
        if isinstance(self.clock, VirtualClock):
            raise AdaptError("a chain on a virtual clock cannot be served on a pseudo-terminal",
                             "build the EmulatedChain with clock=hal.WallClock()")
        server = PtyServer(self.chain).start()
        self.port = server.path
        return server


def serial_robot(description: RobotDescription, port: str, clock: Clock | None = None) -> Robot:
    """A ``Robot`` (bus only, no camera or odometry) on a serial port: real servos, or an emulator's pty."""
    from hal.connect import open_bus

    clock = clock or WallClock()
    return Robot.from_description(description, open_bus(description, port, clock), clock=clock)

