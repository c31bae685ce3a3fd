"""Plain data exchanged through the HAL.

Units, everywhere in the project above the vendor layers:

=============  ======================================================
quantity       unit
=============  ======================================================
angle          rad (joint angles, yaw); 0 = the calibrated neutral pose
angular speed  rad/s
torque         N m
length         m (poses, marker sizes, link lengths)
time           s, as returned by the robot's ``Clock`` (not wall time)
temperature    degrees Celsius
voltage        V
=============  ======================================================

Raw ticks and register values exist only below ``hal.ServoBus`` (e.g. in ``hal.dynamixel``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class JointState:
    """One reading of every joint of a bus, in the bus's joint order.

    Fields the hardware cannot measure are ``None``. ``errors`` holds, per joint, the names of the
    faults the actuator reports (empty when healthy).
    """

    timestamp: float
    position: np.ndarray
    velocity: np.ndarray | None = None
    effort: np.ndarray | None = None
    temperature: np.ndarray | None = None
    errors: tuple[tuple[str, ...], ...] | None = None


def _default_covariance() -> np.ndarray:
    return np.zeros((3, 3))


@dataclass(frozen=True)
class Pose2D:
    """Planar pose relative to the odometry's reset point: x forward, y left, yaw counter-clockwise."""

    x: float
    y: float
    yaw: float
    timestamp: float
    covariance: np.ndarray = field(default_factory=_default_covariance)

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels, plus OpenCV distortion coefficients."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Frame:
    """One camera image (H x W x 3, uint8, RGB) with its capture time."""

    image: np.ndarray
    timestamp: float
    intrinsics: CameraIntrinsics
