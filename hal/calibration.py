"""Camera intrinsics from views of a ChArUco board, and exact synthetic views of planar targets.

A ChArUco board is a chessboard whose white squares hold ArUco markers: every detected chessboard corner
is identified by the markers around it, so partial and oblique views still count. ``calibrate`` detects
the corners in each image and hands them to ``cv2.calibrateCamera``.

``render_plane`` draws what a pinhole camera sees of a flat picture (a board, a marker) at a known pose:
a plane maps to the image through the homography ``K [r1 r2 t]``, so the view is exact up to pixel
sampling. The tests calibrate on such views and must recover the intrinsics they were drawn with.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import cv2
import numpy as np

from hal.errors import AdaptError, ConfigurationError
from hal.markers import ARUCO_DICTIONARY, marker_image
from hal.types import CameraIntrinsics

MIN_CORNERS = 6
"""Corners a view needs to constrain the camera (fewer are skipped)."""
MIN_VIEWS = 4
MARKER_PIXELS = 200
CALIBRATION_FLAGS = cv2.CALIB_FIX_K3
"""Radial k1, k2 and tangential p1, p2: k3 only helps wide-angle lenses, and on few views it trades
against the focal length."""


@dataclass(frozen=True)
class Board:
    """A ChArUco board: ``squares`` (columns, rows), square and marker side lengths (m)."""

    squares: tuple[int, int] = (7, 5)
    square: float = 0.04
    marker: float = 0.03

    def __post_init__(self) -> None:
        if min(self.squares) < 2 or not 0 < self.marker < self.square:
            raise ConfigurationError("board", "squares/square/marker", (self.squares, self.square, self.marker),
                                     "at least 2 x 2 squares and 0 < marker < square")

    @classmethod
    def parse(cls, text: str) -> Board:
        """``COLSxROWS:SQUARE:MARKER`` in metres, e.g. ``7x5:0.04:0.03``."""
        try:
            grid, square, marker = text.split(":")
            cols, rows = (int(v) for v in grid.lower().split("x"))
            return cls((cols, rows), float(square), float(marker))
        except ValueError:
            raise ConfigurationError("--board", "board", text, "COLSxROWS:SQUARE:MARKER in metres",
                                     "e.g. 7x5:0.04:0.03") from None

    @property
    def opencv(self) -> cv2.aruco.CharucoBoard:
        return cv2.aruco.CharucoBoard(self.squares, self.square, self.marker,
                                      cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY))

    def image(self, pixels_per_metre: float = 4000.0) -> np.ndarray:
        """The printable board (uint8), ``pixels_per_metre`` dots per metre."""
        size = (int(round(self.squares[0] * self.square * pixels_per_metre)),
                int(round(self.squares[1] * self.square * pixels_per_metre)))
        return self.opencv.generateImage(size)


def board_corners(board: Board, image: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(object points (N, 3) m, image points (N, 2) px) of the corners seen, or None below ``MIN_CORNERS``."""
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board.opencv).detectBoard(gray)
    if ids is None or len(ids) < MIN_CORNERS:
        return None
    objects, points = board.opencv.matchImagePoints(corners, ids)
    return objects.reshape(-1, 3).astype(np.float64), points.reshape(-1, 2).astype(np.float64)


@dataclass(frozen=True)
class Calibration:
    """What a calibration found, and how well it explains the views (RMS reprojection error, px)."""

    intrinsics: CameraIntrinsics
    rms: float
    views: int
    skipped: int


def calibrate(board: Board, images: Iterable[np.ndarray]) -> Calibration:
    """Intrinsics (focal lengths, centre, distortion) from images of ``board``."""
    objects, points, skipped, size = [], [], 0, None
    for image in images:
        size = (image.shape[1], image.shape[0])
        found = board_corners(board, image)
        if found is None:
            skipped += 1
            continue
        objects.append(found[0].astype(np.float32))
        points.append(found[1].astype(np.float32))
    if len(objects) < MIN_VIEWS:
        raise AdaptError(f"the board was found in {len(objects)} view(s), calibration needs {MIN_VIEWS}",
                         "show the whole board, at several distances and tilts, in good light")
    rms, matrix, distortion, _, _ = cv2.calibrateCamera(objects, points, size, None, None, flags=CALIBRATION_FLAGS)
    intrinsics = CameraIntrinsics(size[0], size[1], float(matrix[0, 0]), float(matrix[1, 1]), float(matrix[0, 2]),
                                  float(matrix[1, 2]), tuple(float(v) for v in np.ravel(distortion)[:5]))
    return Calibration(intrinsics, float(rms), len(objects), skipped)


def render_plane(picture: np.ndarray, metres_per_pixel: float, intrinsics: CameraIntrinsics,
                 rotation: np.ndarray, translation: np.ndarray, background: np.ndarray | None = None) -> np.ndarray:
    """The camera's view (RGB uint8) of ``picture`` lying in its plane's z = 0, pixel (u, v) at
    (u, v) * ``metres_per_pixel`` from the plane's origin, posed by ``rotation`` (3 x 3, or a rotation
    vector) and ``translation`` (m) in the camera frame; drawn over ``background`` when given."""
    rotation = np.asarray(rotation, dtype=float)
    if rotation.shape != (3, 3):
        rotation = cv2.Rodrigues(rotation.reshape(3))[0]
    plane_to_image = intrinsics.matrix @ np.column_stack([rotation[:, 0], rotation[:, 1], np.ravel(translation)])
    # picture pixel i covers [i, i + 1) of the plane: its centre, where warpPerspective samples, is i + 0.5
    half = 0.5 * metres_per_pixel
    homography = plane_to_image @ np.array([[metres_per_pixel, 0.0, half], [0.0, metres_per_pixel, half], [0, 0, 1]])
    size = (intrinsics.width, intrinsics.height)
    rgb = picture if picture.ndim == 3 else cv2.cvtColor(picture, cv2.COLOR_GRAY2RGB)
    view = cv2.warpPerspective(rgb, homography, size, flags=cv2.INTER_AREA)
    mask = cv2.warpPerspective(np.full(picture.shape[:2], 255, np.uint8), homography, size, flags=cv2.INTER_NEAREST)
    out = np.full((size[1], size[0], 3), 255, np.uint8) if background is None else background.copy()
    out[mask > 0] = view[mask > 0]
    return out


def render_marker(marker_id: int, side: float, intrinsics: CameraIntrinsics, rotation: np.ndarray,
                  translation: np.ndarray, background: np.ndarray | None = None) -> np.ndarray:
    """The camera's view of ArUco marker ``marker_id`` whose black square is ``side`` m wide, centred at
    ``translation`` with axes ``rotation`` (marker x right, y up, z out of its face) in the camera frame."""
    picture = marker_image(marker_id, MARKER_PIXELS)
    cells = cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY).markerSize + 2
    picture_side = side * (cells + 2) / cells  # marker_image adds a one-cell white border
    rotation = np.asarray(rotation, dtype=float)
    to_picture = rotation @ np.diag([1.0, -1.0, -1.0])  # picture rows run along the marker's -y
    corner = np.ravel(translation) + rotation @ np.array([-picture_side / 2, picture_side / 2, 0.0])
    return render_plane(picture, picture_side / MARKER_PIXELS, intrinsics, to_picture, corner, background)
