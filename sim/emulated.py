"""The emulated serial robot: MuJoCo behind Dynamixel servos on a pseudo-terminal.

``make_emulated_robot`` builds the same simulated world as ``sim.make_robot`` (damage, reality gap, sensor
noise), puts a servo emulator in front of it and serves that on a pty; the robot's bus is the unmodified
``hal.dynamixel.DynamixelBus`` opened on the pty's path. So every command goes through the real protocol:
goal-position writes (sync write, ticks) drive the simulated actuators, present-position reads (fast/sync
read) come from the simulated joints' encoders. Learning code cannot tell it from hardware, except that time
is simulated: ``sleep_until`` steps the physics.

Determinism: a sync write has no reply, so before stepping the physics the clock pings a servo; the reply
comes after every earlier instruction has been handled, so goals always reach the actuators before the steps
they belong to, as on ``sim.make_robot``. A lock keeps the emulator's idle ticks out of the physics steps.

What differs from ``sim.make_robot``: goals and readings are quantised to the servos' ticks (0.088 degrees on
MX-28 and XM430), and servos boot with torque off, as real ones do (``robot.enable()`` first).
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from hal.description import JointConfig, RobotDescription, shipped
from hal.dynamixel import DynamixelBus, PlantState, PtyServer, ServoChain
from hal.interfaces import Clock
from hal.robot import JointLimits, Robot
from sim import arm, hexapod
from sim.backend import ReadingNoise, SimCamera, sensors
from sim.damage import DamageLike
from sim.model import build
from sim.physics import PhysicsSettings
from sim.reality_gap import GapLike
from sim.world import SimWorld

LOAD_CEILING = 0.99
"""Loads are reported as actuator force over its force limit, kept below the emulator's overload threshold
(1.0): MuJoCo's actuators saturate at the limit every time a leg pushes hard, where a servo's own overload
detection would not trip on such short peaks."""


class MujocoPlant:
    """The ``hal.dynamixel.Plant`` of a ``SimWorld``: joints by chain index, angles in the servo frame, read
    through ``noise`` (before the servos quantise them)."""

    def __init__(self, world: SimWorld, joints: Sequence[JointConfig], lock: threading.RLock,
                 noise: ReadingNoise | None = None):
        self.world = world
        self.joints = tuple(joints)
        self.names = tuple(j.name for j in self.joints)
        self.lock = lock
        self.noise = noise or ReadingNoise()
        self._layout = np.array([world.joint_names.index(n) for n in self.names])
        act = world.sim.actuator_id[self._layout]
        limits = np.where(act >= 0, world.model.actuator_forcerange[np.maximum(act, 0), 1], 1.0)
        self._force_limit = np.where(limits > 0, limits, 1.0)

    def advance(self, t: float) -> None:
        """Nothing to do: the robot's clock steps the physics (see the module docstring)."""

    def set_goals(self, goals: Mapping[int, float]) -> None:
        with self.lock:
            self.world.set_targets({self.names[i]: float(self.joints[i].to_joint(g)) for i, g in goals.items()})

    def set_torque(self, enabled: Mapping[int, bool]) -> None:
        with self.lock:
            for i, on in enabled.items():
                self.world.set_torque(bool(on), [self.names[i]])

    def present(self, indices: Iterable[int]) -> dict[int, PlantState]:
        with self.lock:
            position = self.noise(self.world, self.world.positions(self.names), self._layout)
            velocity = self.world.velocities(self.names)
            effort = self.world.efforts(self.names)
        out = {}
        for i in indices:
            j = self.joints[i]
            load = float(np.clip(j.sign * effort[i] / self._force_limit[i], -LOAD_CEILING, LOAD_CEILING))
            out[i] = PlantState(float(j.to_servo(position[i])), float(j.sign * velocity[i]), load)
        return out


class EmulatedClock(Clock):
    """Simulated time whose ``sleep_until`` first waits for the emulator to handle every instruction sent."""

    def __init__(self, world: SimWorld, bus: DynamixelBus, lock: threading.RLock):
        self.world = world
        self.bus = bus
        self.lock = lock
        self._barrier_id = bus.ids[0]

    def now(self) -> float:
        return self.world.time

    def sleep_until(self, t: float) -> None:
        self.bus.port.ping(self._barrier_id)
        with self.lock:
            self.world.step_to(t)


class EmulatedRobot(Robot):
    """A ``Robot`` on a Dynamixel bus whose servos are emulated over a simulated world."""

    world: SimWorld
    server: PtyServer
    _lock: threading.RLock

    def sense(self) -> dict[str, np.ndarray | float | bool]:
        """Simulation-only readings (foot contacts, attitude, end effector), as ``SimRobot.sense``."""
        with self._lock:
            return self.world.sense()

    def capsized(self) -> bool:
        """Whether the robot lies turned over, as ``SimRobot.capsized``."""
        with self._lock:
            return self.world.capsized()

    def right(self) -> None:
        """Back on its feet, as ``SimRobot.right``: the servos' control tables are left as they are."""
        with self._lock:
            self.world.right()

    def close(self) -> None:
        try:
            super().close()
        finally:
            self.server.stop()
            self.world.close()


def make_emulated_robot(robot: str = "hexapod", damage: DamageLike = None,
                        reality_gap: GapLike = None, seed: int = 0,
                        description: RobotDescription | None = None, camera: str | None = None,
                        physics: PhysicsSettings | None = None, link: str | None = None) -> EmulatedRobot:
    """The robot of ``sim.make_robot(robot, damage, reality_gap, seed)``, reached through a serial port.

    ``description`` defaults to the shipped one (its ids, models, protocol and baud are emulated); ``link``
    makes a symlink to the pty (e.g. ``/tmp/hexapod``) for other programs to open (refused when the path
    is taken, see ``PtyServer``).
    """
    description = description or shipped(robot)
    world = SimWorld(build(robot, damage, reality_gap, physics))
    odometry, noise = sensors(world, seed)
    lock = threading.RLock()
    plant = MujocoPlant(world, description.joints, lock, noise)
    chain = ServoChain.from_description(description, plant=plant)
    plant.set_torque({i: False for i in range(len(description.joints))})  # servos boot limp
    server = None
    try:
        server = PtyServer(chain, link=link).start()
        bus = DynamixelBus.from_description(description, port=server.path)
    except BaseException:  # e.g. a link path that is taken: nothing may stay open
        if server is not None:
            server.stop()
        world.close()
        raise
    clock = EmulatedClock(world, bus, lock)
    bus.clock = clock
    cam = SimCamera(world, camera or (hexapod.OVERHEAD_CAMERA if robot == "hexapod" else arm.OVERHEAD_CAMERA))
    result = EmulatedRobot(bus, JointLimits.from_description(description), clock=clock, odometry=odometry,
                           camera=cam, on_limit=description.safety.on_limit, max_step=description.safety.max_step,
                           name=description.name, kind=description.kind)
    result.world = world
    result.server = server
    result._lock = lock
    return result
