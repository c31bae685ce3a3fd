"""A camera at any pose around a simulated robot, rendered by MuJoCo without adding a camera to the model.

The camera-arm experiment (spec 7.4) needs a camera the robot knows nothing about: its pose is drawn from a
seed. MuJoCo's free camera (``mujoco.MjvCamera``: a point looked at, a distance, an azimuth and an elevation)
gives every pose but the roll; the roll is the rendered image turned about its centre, which is exact for a
pinhole camera whose principal point is the image centre. The render is a square large enough for the turned
image to be filled at any roll, and the model's ``vis.global.fovy`` sets its focal length.

``project`` and ``unproject`` are the ground truth of that camera (what the experiment's targets and its
report use); the robot only ever sees ``read()``'s frames.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import cv2
import mujoco
import numpy as np

from hal.errors import ConfigurationError, HardwareError
from hal.interfaces import Camera
from hal.types import CameraIntrinsics, Frame
from sim.world import SimWorld


@dataclass(frozen=True)
class CameraPose:
    """Where the camera is: it looks at ``lookat`` (m) from ``distance`` m, from the ``azimuth`` (deg, about
    +z from +x) and ``elevation`` (deg, negative: looking down), its image turned ``roll`` deg
    counter-clockwise."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float
    roll: float

    @property
    def height(self) -> float:
        """Height of the camera above the plane z = 0 (m)."""
        return self.lookat[2] + self.distance * math.sin(math.radians(-self.elevation))

    def describe(self) -> dict[str, object]:
        """The pose as the report names it: distance, height, yaw, pitch and roll."""
        return {**asdict(self), "height": self.height, "yaw": self.azimuth, "pitch": self.elevation}


@dataclass(frozen=True)
class PoseRanges:
    """[choose] Ranges the poses are drawn in, around the arm's workspace (a disc of 0.62 m about the base):
    from 2 to 2.5 m and 55 to 85 degrees below the horizon the 28-degree view holds most of it, its rim and
    the arm's far postures leaving the image; the point looked at is jittered around the workspace's
    centre, so the base is not at the image centre either."""

    distance: tuple[float, float] = (2.0, 2.5)
    elevation: tuple[float, float] = (-85.0, -55.0)
    azimuth: tuple[float, float] = (-180.0, 180.0)
    roll: tuple[float, float] = (-180.0, 180.0)
    lookat_x: tuple[float, float] = (-0.1, 0.1)
    lookat_y: tuple[float, float] = (-0.05, 0.15)


def draw_pose(seed: int, ranges: PoseRanges = PoseRanges()) -> CameraPose:
    """A camera pose drawn uniformly in ``ranges`` from ``seed``."""
    rng = np.random.default_rng(seed)

    def draw(low_high: tuple[float, float]) -> float:
        return float(rng.uniform(*low_high))

    lookat = (draw(ranges.lookat_x), draw(ranges.lookat_y), 0.0)
    return CameraPose(lookat, draw(ranges.distance), draw(ranges.azimuth), draw(ranges.elevation),
                      draw(ranges.roll))


FLAGS_OFF = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX)
"""Rendering effects left out: without them a software OpenGL renders a frame several times faster, and the
marker on a matt table is found as well."""


class PlacedCamera(Camera):
    """A ``hal.Camera`` at ``pose`` in ``world``: frames of ``width`` x ``height`` pixels, stamped with the
    world's time. The focal length is the model's (``vis.global.fovy`` over the square render)."""

    def __init__(self, world: SimWorld, pose: CameraPose, width: int = 576, height: int = 432):
        model = world.model
        side = min(int(model.vis.global_.offwidth), int(model.vis.global_.offheight))
        if math.hypot(width - 1, height - 1) > side - 1:
            raise ConfigurationError("camera", "size", f"{width} x {height}",
                                     f"an image whose diagonal fits the {side}-pixel render",
                                     "choose a smaller image")
        self.world = world
        self.pose = pose
        self.width, self.height, self.side = int(width), int(height), side
        self._free = mujoco.MjvCamera()
        self._free.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._free.lookat[:] = pose.lookat
        self._free.distance = pose.distance
        self._free.azimuth = pose.azimuth
        self._free.elevation = pose.elevation
        self._renderer: mujoco.Renderer | None = mujoco.Renderer(model, height=side, width=side)
        for flag in FLAGS_OFF:
            self._renderer.scene.flags[flag] = 0
        self._renderer.update_scene(world.data, camera=self._free)
        eyes = [self._renderer.scene.camera[i] for i in range(2)]
        # the scene's two eyes sit half the interpupillary distance either side: a mono render is between them
        self.position = np.mean([np.array(e.pos, dtype=float) for e in eyes], axis=0)
        forward = np.array(eyes[0].forward, dtype=float)
        forward /= np.linalg.norm(forward)
        up = np.array(eyes[0].up, dtype=float)
        up -= (up @ forward) * forward  # the scene stores single precision: make the frame orthonormal again
        up /= np.linalg.norm(up)
        self.rotation = np.stack([np.cross(forward, up), -up, forward])  # world -> camera (x right, y down)
        f = 0.5 * side / math.tan(math.radians(float(model.vis.global_.fovy)) / 2)
        self.focal = f
        self._intrinsics = CameraIntrinsics(self.width, self.height, f, f, (self.width - 1) / 2,
                                            (self.height - 1) / 2)
        angle = math.radians(pose.roll)
        self._turn = np.array([[math.cos(angle), math.sin(angle)], [-math.sin(angle), math.cos(angle)]])
        centre_out = np.array([(self.width - 1) / 2, (self.height - 1) / 2])
        self._centre_in = np.full(2, (side - 1) / 2)
        self._centre_out = centre_out
        self._warp = np.column_stack([self._turn, centre_out - self._turn @ self._centre_in])

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intrinsics

    def read(self) -> Frame:
        if self._renderer is None:
            raise HardwareError("the placed camera is closed", "make a new PlacedCamera")
        self._renderer.update_scene(self.world.data, camera=self._free)
        image = cv2.warpAffine(self._renderer.render(), self._warp, (self.width, self.height),
                               flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return Frame(image=image, timestamp=self.world.time, intrinsics=self._intrinsics)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) where world points (N, 3) appear (NaN for points behind the camera)."""
        local = (np.atleast_2d(np.asarray(points, dtype=float)) - self.position) @ self.rotation.T
        with np.errstate(divide="ignore", invalid="ignore"):
            unturned = self.focal * local[:, :2] / local[:, 2:3]
        pixels = self._centre_out + unturned @ self._turn.T
        pixels[local[:, 2] <= 0] = np.nan
        return pixels

    def unproject(self, pixels: np.ndarray, z: float) -> np.ndarray:
        """The world points (N, 3) on the plane at height ``z`` that appear at ``pixels`` (N, 2)."""
        unturned = (np.atleast_2d(np.asarray(pixels, dtype=float)) - self._centre_out) @ self._turn
        rays = np.column_stack([unturned / self.focal, np.ones(len(unturned))]) @ self.rotation
        scale = (z - self.position[2]) / rays[:, 2]
        return self.position + scale[:, None] * rays

    def in_image(self, pixels: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Which pixels lie at least ``margin`` pixels inside the image."""
        p = np.atleast_2d(np.asarray(pixels, dtype=float))
        ok = np.isfinite(p).all(axis=1)
        inside = np.zeros(len(p), dtype=bool)
        inside[ok] = ((p[ok, 0] >= margin) & (p[ok, 0] <= self.width - 1 - margin)
                      & (p[ok, 1] >= margin) & (p[ok, 1] <= self.height - 1 - margin))
        return inside

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def marker_height(world: SimWorld, geom: str = "marker") -> float:
    """Height (m) of a marker's face: the plane its centre moves in on a planar robot."""
    index = world.model.geom(geom).id
    return float(world.data.geom_xpos[index][2] + world.model.geom_size[index][2])
