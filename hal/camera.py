"""Cameras on OpenCV devices (USB webcams, video files, GStreamer pipelines)."""

from __future__ import annotations

import cv2
import numpy as np

from hal.errors import HardwareError, PortNotFound
from hal.interfaces import Camera, Clock, WallClock
from hal.types import CameraIntrinsics, Frame


def default_intrinsics(width: int, height: int, fov_deg: float = 60.0) -> CameraIntrinsics:
    """A pinhole guess from the horizontal field of view, for uncalibrated cameras."""
    f = 0.5 * width / np.tan(np.radians(fov_deg) / 2)
    return CameraIntrinsics(width, height, f, f, (width - 1) / 2, (height - 1) / 2)


class OpenCVCamera(Camera):
    """A ``cv2.VideoCapture`` device returning RGB frames stamped with the robot's clock.

    Pass calibrated ``intrinsics`` (e.g. from ``cv2.calibrateCamera``) for metric marker odometry;
    without them a 60-degree pinhole guess is used.
    """

    def __init__(self, device: int | str = 0, width: int = 640, height: int = 480, fps: float = 30.0,
                 intrinsics: CameraIntrinsics | None = None, clock: Clock | None = None):
        self._capture = cv2.VideoCapture(device)
        if not self._capture.isOpened():
            if isinstance(device, str):
                raise PortNotFound(device)
            raise HardwareError(f"camera {device} cannot be opened",
                                "check the cable and the index (`ls /dev/video*`), and that no other program uses it")
        self._capture.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        self._capture.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        self._capture.set(cv2.CAP_PROP_FPS, fps)
        w = int(self._capture.get(cv2.CAP_PROP_FRAME_WIDTH)) or width
        h = int(self._capture.get(cv2.CAP_PROP_FRAME_HEIGHT)) or height
        self._intrinsics = intrinsics or default_intrinsics(w, h)
        self._clock = clock or WallClock()
        self._device = device

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intrinsics

    def read(self) -> Frame:
        ok, bgr = self._capture.read()
        if not ok:
            raise HardwareError(f"camera {self._device} returned no frame",
                                "check that the device is still connected")
        return Frame(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), self._clock.now(), self._intrinsics)

    def close(self) -> None:
        self._capture.release()
