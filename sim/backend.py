"""The HAL on MuJoCo: bus, clock, odometry and camera over one ``SimWorld``, and ``make_robot``.

On the "real robot" (a reality gap) the sensors are noisy: joint readings and odometry poses get white
Gaussian noise, seeded by the robot's seed, so repeated trials differ as on hardware.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hal.description import RobotDescription, shipped
from hal.interfaces import Camera, Clock, Odometry, ServoBus
from hal.robot import Robot
from hal.types import CameraIntrinsics, Frame, JointState, Pose2D
from sim import arm, hexapod
from sim.damage import DamageLike
from sim.descriptors import planar_displacement
from sim.imported import ImportedRobot, import_robot
from sim.model import RobotLike, build
from sim.physics import PhysicsSettings
from sim.reality_gap import GapLike
from sim.world import SimWorld


class ReadingNoise:
    """White Gaussian noise (rad) on joint readings: one draw per joint and physics step, so that every read
    within a step, by the HAL bus or by the emulated servos, sees the same value (an encoder sampled at that
    instant). None at ``sigma`` 0; the joints of a removed leg read 0."""

    def __init__(self, sigma: float = 0.0, seed: int = 0):
        self.sigma = float(sigma)
        self.seed = int(seed)
        self._drawn: tuple[int, np.ndarray] | None = None

    def __call__(self, world: SimWorld, values: np.ndarray, joints: np.ndarray | None = None) -> np.ndarray:
        """``values`` read from ``joints`` (indices in the world's layout; all of them by default)."""
        if self.sigma <= 0:
            return values
        joints = np.arange(len(world.joint_names)) if joints is None else np.asarray(joints)
        if self._drawn is None or self._drawn[0] != world.steps:
            rng = np.random.default_rng([self.seed, 0x7EAD, world.steps])
            self._drawn = (world.steps, self.sigma * rng.standard_normal(len(world.joint_names)))
        return np.where(world.sim.present[joints], values + self._drawn[1][joints], values)


class SimServoBus(ServoBus):
    """Servo bus whose joints are the world's actuators, read through ``noise``."""

    def __init__(self, world: SimWorld, noise: ReadingNoise | None = None):
        self.world = world
        self.noise = noise or ReadingNoise()
        missing = ~world.sim.present
        self._errors = tuple(("missing",) if m else () for m in missing)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.world.joint_names

    def read_state(self) -> JointState:
        w = self.world
        return JointState(timestamp=w.time, position=self.read_positions(), velocity=w.velocities(),
                          effort=w.efforts(), errors=self._errors)

    def read_positions(self) -> np.ndarray:
        return self.noise(self.world, self.world.positions())

    def write_positions(self, goals: np.ndarray) -> None:
        self.world.set_targets(np.asarray(goals, dtype=float))

    def set_torque(self, enabled: bool, joints: Sequence[str] | None = None) -> None:
        self.world.set_torque(enabled, joints)

    def close(self) -> None:
        self.world.set_torque(False)


class SimClock(Clock):
    """Simulated time: ``sleep_until`` advances the physics."""

    def __init__(self, world: SimWorld):
        self.world = world

    def now(self) -> float:
        return self.world.time

    def sleep_until(self, t: float) -> None:
        self.world.step_to(t)


class SimOdometry(Odometry):
    """Ground-truth planar pose, plus white Gaussian noise when sigmas are given."""

    def __init__(self, world: SimWorld, position_sigma: float = 0.0, yaw_sigma: float = 0.0, seed: int = 0):
        self.world = world
        self.position_sigma = position_sigma
        self.yaw_sigma = yaw_sigma
        self._rng = np.random.default_rng(seed)
        self._origin = np.zeros(3)
        self.reset()

    def reset(self) -> None:
        self._origin = self.world.planar_pose()

    def pose(self) -> Pose2D:
        pose = self.world.planar_pose()
        xy = planar_displacement(self._origin, self._origin[2], pose[None])[0]
        rel = np.array([xy[0], xy[1], np.angle(np.exp(1j * (pose[2] - self._origin[2])))])
        sig = np.array([self.position_sigma, self.position_sigma, self.yaw_sigma])
        if sig.any():
            rel = rel + self._rng.normal(0.0, 1.0, 3) * sig
        return Pose2D(float(rel[0]), float(rel[1]), float(rel[2]), self.world.time, np.diag(sig**2))


class SimCamera(Camera):
    """Offscreen MuJoCo rendering from a named model camera (needs an OpenGL backend, e.g. MUJOCO_GL=egl)."""

    def __init__(self, world: SimWorld, camera: str, width: int = 640, height: int = 480):
        self.world = world
        self.camera = camera
        self.width = width
        self.height = height
        cam_id = world.model.camera(camera).id
        fovy = np.deg2rad(world.model.cam_fovy[cam_id])
        f = 0.5 * height / np.tan(fovy / 2)
        self._intrinsics = CameraIntrinsics(width, height, f, f, width / 2, height / 2)

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intrinsics

    def read(self) -> Frame:
        image = self.world.render(self.camera, self.width, self.height)
        return Frame(image=image, timestamp=self.world.time, intrinsics=self._intrinsics)


class SimRobot(Robot):
    """A ``Robot`` living in a ``SimWorld``; adds ``world``, ``sense()`` and ``reset()``."""

    world: SimWorld

    def sense(self) -> dict[str, np.ndarray | float | bool]:
        """Simulation-only readings (foot contacts, attitude, validity); see ``SimWorld.sense``."""
        return self.world.sense()

    def capsized(self) -> bool:
        """Whether the robot lies turned over (``SimWorld.capsized``): a hexapod on its back cannot walk."""
        return self.world.capsized()

    def right(self) -> None:
        """Back on its feet at the settled start pose, the clock running on (``SimWorld.right``)."""
        self.world.right()

    def reset(self) -> None:
        """Back to the settled start pose at time 0, commands accepted, odometry re-zeroed."""
        self.world.reset()
        self.enable()
        if self.odometry is not None:
            self.odometry.reset()


def sensors(world: SimWorld, seed: int) -> tuple[SimOdometry | None, ReadingNoise]:
    """The world's odometry (a legged robot's: its free-floating body's pose) and joint-reading noise, as
    noisy as its reality gap says."""
    gap = world.sim.gap
    odometry = None
    if world.sim.legged:
        odometry = SimOdometry(world, gap.odometry_position_sigma if gap else 0.0,
                               gap.odometry_yaw_sigma if gap else 0.0, seed)
    return odometry, ReadingNoise(gap.joint_sigma if gap else 0.0, seed)


def make_robot(robot: RobotLike = "hexapod", damage: DamageLike = None, reality_gap: GapLike = None,
               seed: int = 0, camera: str | None = None, physics: PhysicsSettings | None = None, *,
               model: str | Path | None = None, description: str | Path | RobotDescription | None = None) -> SimRobot:
    """A simulated robot behind the HAL: bus, clock, odometry and camera share one MuJoCo world.

    ``robot`` is a shipped robot (``"hexapod"``, ``"arm"``) or an imported one (``sim.import_robot``);
    ``model`` (an MJCF or URDF file) with ``description`` (its robot description: a file or a shipped
    name) imports one here, ``description`` alone when it names its model. ``reality_gap`` (a seed,
    ``"SEED:SEVERITY"`` or a ``sim.RealityGap``) turns it into the "real robot" stand-in (see
    ``sim.reality_gap``); ``seed`` seeds its sensor noise. The camera defaults to the overhead view (which
    sees the hexapod's marker), on an imported robot to the tracking one.
    """
    if model is not None or description is not None:
        robot = import_robot(model, description)
    world = SimWorld(build(robot, damage, reality_gap, physics))
    odometry, noise = sensors(world, seed)
    if isinstance(robot, ImportedRobot):
        desc, default_camera = robot.description, hexapod.TRACKING_CAMERA
    else:
        desc, default_camera = shipped(robot), (hexapod.OVERHEAD_CAMERA if robot == "hexapod" else arm.OVERHEAD_CAMERA)
    cam = SimCamera(world, camera or default_camera)
    bus = SimServoBus(world, noise)
    sim_robot = SimRobot.from_description(desc, bus, SimClock(world), odometry, cam)
    sim_robot.world = world
    return sim_robot
