"""Odometry from a fixed camera watching an ArUco marker on the robot, and a Kalman filter that fuses
and bridges dropouts.

The marker lies flat on the robot's back, its x axis along the robot's forward direction. The camera
never needs an extrinsic calibration: ``reset()`` stores the marker's pose in the camera frame, and
every later pose is expressed in that initial marker frame, which *is* the robot's start frame
(x forward, y left). Planar pose = (x, y) of the relative translation and the yaw of the relative
rotation about the marker's normal.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from filterpy.kalman import KalmanFilter

from hal.errors import HardwareError
from hal.interfaces import Camera, Clock, Odometry
from hal.types import CameraIntrinsics, Pose2D

ARUCO_DICTIONARY = cv2.aruco.DICT_4X4_50


class MarkerNotVisible(HardwareError):
    """The marker is not in the image (occluded, out of view, blurred)."""

    hint = "keep the marker in the camera's view, improve lighting, or fuse with KalmanOdometry to bridge dropouts"


def marker_image(marker_id: int, pixels: int = 200, border_bits: float = 1) -> np.ndarray:
    """The printable marker, ``pixels`` wide (uint8, a white quiet zone ``border_bits`` cells wide around
    it). The simulated robots wear the same image, so the detector and the models share one dictionary."""
    dictionary = cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY)
    cells = dictionary.markerSize + 2
    inner = int(round(pixels * cells / (cells + 2 * border_bits)))
    img = cv2.aruco.generateImageMarker(dictionary, marker_id, inner)
    pad = (pixels - inner) // 2
    return cv2.copyMakeBorder(img, pad, pixels - inner - pad, pad, pixels - inner - pad, cv2.BORDER_CONSTANT, value=255)


@dataclass(frozen=True)
class MarkerPose:
    """Pose of a marker in the camera frame: rotation matrix and translation (m)."""

    rotation: np.ndarray
    translation: np.ndarray


class MarkerDetector:
    """Finds one ArUco marker and estimates its 6-D pose from its four corners."""

    def __init__(self, marker_id: int, marker_size: float, intrinsics: CameraIntrinsics):
        self.marker_id = marker_id
        self.marker_size = marker_size
        self.intrinsics = intrinsics
        self._detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY),
                                                 cv2.aruco.DetectorParameters())
        h = marker_size / 2
        # corner order of ArUco: top-left, top-right, bottom-right, bottom-left; marker x right, y up
        self._object_points = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)

    def detect(self, image: np.ndarray) -> MarkerPose | None:
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None:
            return None
        hits = np.flatnonzero(ids.ravel() == self.marker_id)
        if hits.size == 0:
            return None
        ok, rvec, tvec = cv2.solvePnP(self._object_points, corners[hits[0]].reshape(4, 2).astype(np.float64),
                                      self.intrinsics.matrix, np.array(self.intrinsics.distortion),
                                      flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if not ok:
            return None
        return MarkerPose(cv2.Rodrigues(rvec)[0], tvec.ravel())


def relative_planar_pose(origin: MarkerPose, current: MarkerPose) -> tuple[float, float, float]:
    """(x, y, yaw) of ``current`` expressed in the frame of ``origin``."""
    rotation = origin.rotation.T @ current.rotation
    translation = origin.rotation.T @ (current.translation - origin.translation)
    return float(translation[0]), float(translation[1]), float(np.arctan2(rotation[1, 0], rotation[0, 0]))


class MarkerOdometry(Odometry):
    """Planar pose of a marker seen by a fixed camera, relative to where it was at ``reset()``.

    ``pose()`` raises ``MarkerNotVisible`` on a frame without the marker; ``measure()`` returns
    ``None`` instead, for filters that bridge the gap.
    """

    def __init__(self, camera: Camera, marker_id: int = 0, marker_size: float = 0.08,
                 position_std: float = 0.005, yaw_std: float = 0.02):
        self.camera = camera
        self.detector = MarkerDetector(marker_id, marker_size, camera.intrinsics)
        self.covariance = np.diag([position_std**2, position_std**2, yaw_std**2])
        self._origin: MarkerPose | None = None

    def reset(self) -> None:
        frame = self.camera.read()
        origin = self.detector.detect(frame.image)
        if origin is None:
            raise MarkerNotVisible(f"marker {self.detector.marker_id} not visible at reset")
        self._origin = origin

    def measure(self) -> Pose2D | None:
        if self._origin is None:
            self.reset()
        frame = self.camera.read()
        seen = self.detector.detect(frame.image)
        if seen is None:
            return None
        x, y, yaw = relative_planar_pose(self._origin, seen)
        return Pose2D(x, y, yaw, frame.timestamp, self.covariance)

    def pose(self) -> Pose2D:
        pose = self.measure()
        if pose is None:
            raise MarkerNotVisible(f"marker {self.detector.marker_id} not visible")
        return pose

    def close(self) -> None:
        self.camera.close()


class KalmanOdometry(Odometry):
    """Constant-velocity Kalman filter over (x, y, yaw) fed by a measuring odometry.

    Each ``pose()`` predicts to the current time and, when the source sees the robot, corrects with
    its measurement (yaw innovations wrapped to [-pi, pi]); during a dropout the prediction carries
    on and its covariance grows, so callers can tell a bridged estimate from a measured one.
    """

    def __init__(self, source: MarkerOdometry, clock: Clock, acceleration_std: float = 0.5,
                 yaw_acceleration_std: float = 2.0):
        self.source = source
        self.clock = clock
        self._q = np.array([acceleration_std, acceleration_std, yaw_acceleration_std]) ** 2
        self._kf = KalmanFilter(dim_x=6, dim_z=3)
        self._kf.H = np.hstack([np.eye(3), np.zeros((3, 3))])
        self._t = 0.0
        self._ready = False

    def reset(self) -> None:
        self.source.reset()
        self._kf.x = np.zeros((6, 1))
        self._kf.P = np.diag([1e-6, 1e-6, 1e-6, 1e-2, 1e-2, 1e-2])
        self._t = self.clock.now()
        self._ready = True

    def _predict(self, t: float) -> None:
        dt = max(t - self._t, 0.0)
        self._t = t
        f = np.eye(6)
        f[:3, 3:] = dt * np.eye(3)
        # white-acceleration process noise per axis
        q = np.zeros((6, 6))
        for i in range(3):
            q[np.ix_([i, i + 3], [i, i + 3])] = self._q[i] * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
        self._kf.F, self._kf.Q = f, q
        self._kf.predict()

    def pose(self) -> Pose2D:
        if not self._ready:
            self.reset()
        measured = self.source.measure()
        t = measured.timestamp if measured is not None else self.clock.now()
        self._predict(t)
        if measured is not None:
            z = np.array([[measured.x], [measured.y], [measured.yaw]])
            z[2, 0] = self._kf.x[2, 0] + np.arctan2(np.sin(z[2, 0] - self._kf.x[2, 0]), np.cos(z[2, 0] - self._kf.x[2, 0]))
            self._kf.update(z, R=measured.covariance)
        x, y, yaw = self._kf.x[:3, 0]
        return Pose2D(float(x), float(y), float(np.arctan2(np.sin(yaw), np.cos(yaw))), t, self._kf.P[:3, :3].copy())

    def close(self) -> None:
        self.source.close()
