"""Odometry from a fixed camera watching an ArUco marker on the robot, and a Kalman filter that fuses
and bridges dropouts.

The marker lies flat on the robot's back, its x axis along the robot's forward direction. The camera
never needs an extrinsic calibration: ``reset()`` stores the marker's pose in the camera frame, and
every later pose is expressed in that initial marker frame, which *is* the robot's start frame
(x forward, y left). Planar pose = (x, y) of the relative translation and the yaw of the relative
rotation about the marker's normal.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np
from filterpy.kalman import KalmanFilter

from hal.errors import HardwareError
from hal.interfaces import Camera, Clock, Odometry
from hal.types import CameraIntrinsics, Frame, Pose2D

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
    """Pose of a marker in the camera frame: rotation matrix and translation (m), and the image corners it
    was estimated from (4 x 2 px, ArUco's order)."""

    rotation: np.ndarray
    translation: np.ndarray
    corners: np.ndarray | None = None


class MarkerDetector:
    """Finds ArUco markers and estimates each one's 6-D pose from its four corners (IPPE for squares).

    ``marker_id`` / ``marker_size`` (m) name the marker ``detect`` looks for; ``others`` maps more ids to
    their sizes for ``detect_all`` (e.g. a base marker beside the end effector's).
    """

    def __init__(self, marker_id: int, marker_size: float, intrinsics: CameraIntrinsics,
                 others: Mapping[int, float] | None = None):
        self.marker_id = marker_id
        self.marker_size = marker_size
        self.intrinsics = intrinsics
        self.sizes = {**(others or {}), marker_id: marker_size}
        parameters = cv2.aruco.DetectorParameters()
        parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX  # pose accuracy lives in the corners
        self._detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY), parameters)

    def detect(self, image: np.ndarray) -> MarkerPose | None:
        return self.detect_all(image).get(self.marker_id)

    def detect_all(self, image: np.ndarray) -> dict[int, MarkerPose]:
        """The pose of every known marker in the image (absent ones are left out)."""
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        corners, ids, _ = self._detector.detectMarkers(gray)
        found: dict[int, MarkerPose] = {}
        for marker_corners, marker_id in zip(corners, [] if ids is None else ids.ravel(), strict=False):
            size = self.sizes.get(int(marker_id))
            if size is None or int(marker_id) in found:
                continue
            pixels = marker_corners.reshape(4, 2).astype(np.float64)
            ok, rvec, tvec = cv2.solvePnP(_square(size), pixels, self.intrinsics.matrix,
                                          np.array(self.intrinsics.distortion), flags=cv2.SOLVEPNP_IPPE_SQUARE)
            if ok:
                found[int(marker_id)] = MarkerPose(cv2.Rodrigues(rvec)[0], tvec.ravel(), pixels)
        return found


def _square(size: float) -> np.ndarray:
    """A marker's corners in its own frame, in ArUco's order: top-left, top-right, bottom-right, bottom-left
    (marker x right, y up)."""
    h = size / 2
    return np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)


def marker_centre(corners: np.ndarray) -> np.ndarray:
    """The image of a square marker's centre (2,): where its diagonals cross. Perspective moves the corners'
    mean off the centre; lines stay lines, so the diagonals' crossing stays on it."""
    p = np.asarray(corners, dtype=float).reshape(4, 2)
    first, second = p[2] - p[0], p[3] - p[1]
    try:
        along = np.linalg.solve(np.column_stack([first, -second]), p[1] - p[0])[0]
    except np.linalg.LinAlgError:  # a degenerate quadrilateral: no crossing to trust
        return p.mean(axis=0)
    return p[0] + along * first


class MarkerInImage:
    """Where one marker appears in a camera's frames, in pixels (its centre, ``marker_centre``).

    Nothing about the camera is needed: neither its pose nor its intrinsics (the corners are found in the
    image; the detector's pose estimate is not used), so a robot can learn from a camera put anywhere without
    a calibration (spec 7.4). ``locate`` returns ``None`` when the marker is not seen (occluded, partly or
    wholly out of the image); ``pixels`` raises ``MarkerNotVisible`` instead.
    """

    def __init__(self, camera: Camera, marker_id: int):
        self.camera = camera
        self.marker_id = marker_id
        self.detector = MarkerDetector(marker_id, 1.0, camera.intrinsics)

    def locate(self, image: np.ndarray) -> np.ndarray | None:
        seen = self.detector.detect(image)
        return None if seen is None or seen.corners is None else marker_centre(seen.corners)

    def measure(self) -> tuple[np.ndarray | None, Frame]:
        """One frame and where the marker is in it (``None``: not seen)."""
        frame = self.camera.read()
        return self.locate(frame.image), frame

    def pixels(self) -> np.ndarray:
        found, _ = self.measure()
        if found is None:
            raise MarkerNotVisible(f"marker {self.marker_id} not visible")
        return found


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


class EndEffectorTracker(Odometry):
    """Where an end-effector marker is in the frame of a base marker, both seen by one fixed camera.

    Absolute, unlike ``MarkerOdometry``: the base marker, fixed to the robot's base (x and y along the
    base's axes), gives the frame, so the camera may sit anywhere and move between sessions without an
    extrinsic calibration. ``pose()`` is the planar position (x, y) and yaw of the end-effector marker in
    that frame; it raises ``MarkerNotVisible`` when either marker is not seen (``measure()`` returns None;
    ``KalmanOdometry`` over it smooths and bridges). ``reset()`` changes nothing: the frame is the base's.

    The end effector of a planar arm moves in a plane ``height`` m above the base marker's, so its marker's
    corners are where the camera's rays through them meet that plane: their mean is the position, the
    direction of the marker's top edge the yaw. Subtracting the two markers' PnP poses instead would carry
    the base marker's orientation error over the whole camera distance and the small marker's tilt
    ambiguity into the yaw; through the plane only the base-to-effector distance matters.
    """

    def __init__(self, camera: Camera, effector_id: int = 1, effector_size: float = 0.04, base_id: int = 0,
                 base_size: float = 0.15, height: float = 0.0, position_std: float = 0.003, yaw_std: float = 0.02):
        self.camera = camera
        self.base_id = base_id
        self.height = height
        self.detector = MarkerDetector(effector_id, effector_size, camera.intrinsics, {base_id: base_size})
        self.covariance = np.diag([position_std**2, position_std**2, yaw_std**2])

    def reset(self) -> None:
        """Nothing to store: positions are measured in the base marker's frame."""

    def measure(self) -> Pose2D | None:
        frame = self.camera.read()
        seen = self.detector.detect_all(frame.image)
        if self.base_id not in seen or self.detector.marker_id not in seen:
            return None
        base, effector = seen[self.base_id], seen[self.detector.marker_id]
        points = self._on_plane(base, effector.corners)
        if points is None:
            return None
        x, y = points.mean(axis=0)
        edge = points[1] - points[0]  # top-left -> top-right: the marker's x axis
        return Pose2D(float(x), float(y), float(np.arctan2(edge[1], edge[0])), frame.timestamp, self.covariance)

    def _on_plane(self, base: MarkerPose, pixels: np.ndarray) -> np.ndarray | None:
        """Pixels back-projected onto the plane ``height`` above the base marker, as (x, y) in its frame."""
        k = self.detector.intrinsics
        normalised = cv2.undistortPoints(pixels.reshape(-1, 1, 2), k.matrix, np.array(k.distortion)).reshape(-1, 2)
        rays = np.column_stack([normalised, np.ones(len(normalised))])
        normal = base.rotation[:, 2]
        facing = rays @ normal
        if np.any(np.abs(facing) < 1e-6):  # the camera looks along the plane: nothing to trust
            return None
        on_plane = base.translation + self.height * normal
        points = rays * ((normal @ on_plane) / facing)[:, None]
        return (base.rotation.T @ (points - base.translation).T).T[:, :2]

    def pose(self) -> Pose2D:
        pose = self.measure()
        if pose is None:
            raise MarkerNotVisible(f"markers {self.base_id} (base) and {self.detector.marker_id} (end effector) "
                                   "are not both visible")
        return pose

    def close(self) -> None:
        self.camera.close()


class KalmanOdometry(Odometry):
    """Constant-velocity Kalman filter over (x, y, yaw) fed by a measuring odometry.

    Each ``pose()`` predicts to the current time and, when the source sees the robot, corrects with
    its measurement (yaw innovations wrapped to [-pi, pi]); during a dropout the prediction carries
    on and its covariance grows, so callers can tell a bridged estimate from a measured one.
    """

    def __init__(self, source: MarkerOdometry | EndEffectorTracker, clock: Clock, acceleration_std: float = 0.5,
                 yaw_acceleration_std: float = 2.0):
        self.source = source
        self.clock = clock
        self._q = np.array([acceleration_std, acceleration_std, yaw_acceleration_std]) ** 2
        self._kf = KalmanFilter(dim_x=6, dim_z=3)
        self._kf.H = np.hstack([np.eye(3), np.zeros((3, 3))])
        self._t = 0.0
        self._ready = False

    def reset(self) -> None:
        """Reset the source and start from its first measurement (the origin for a relative source)."""
        self.source.reset()
        first = self.source.measure()
        self._kf.x = np.zeros((6, 1))
        if first is not None:
            self._kf.x[:3, 0] = (first.x, first.y, first.yaw)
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
