"""Camera calibration on exact synthetic views of a ChArUco board, and the absolute end-effector tracker on
rendered frames of two markers: both must recover what the views were drawn with."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hal.calibration import Board, board_corners, calibrate, render_marker, render_plane
from hal.errors import AdaptError, ConfigurationError
from hal.interfaces import Camera
from hal.markers import EndEffectorTracker, KalmanOdometry, MarkerNotVisible
from hal.types import CameraIntrinsics, Frame
from tests.hal.fakes import FakeClock

TRUE = CameraIntrinsics(640, 480, 600.0, 610.0, 322.0, 238.0)
PIXELS_PER_METRE = 4000.0


def board_views(board: Board, count: int, seed: int) -> list[np.ndarray]:
    """The board at random tilts (up to about 35 degrees) and distances (0.35-0.8 m), centred in view."""
    rng = np.random.default_rng(seed)
    picture = board.image(PIXELS_PER_METRE)
    centre = np.array([board.squares[0] * board.square / 2, board.squares[1] * board.square / 2, 0.0])
    views = []
    for _ in range(count):
        rotation = cv2.Rodrigues(rng.uniform(-0.6, 0.6, 3))[0]
        translation = -rotation @ centre + np.array([rng.uniform(-0.08, 0.08), rng.uniform(-0.06, 0.06),
                                                     rng.uniform(0.35, 0.8)])
        views.append(render_plane(picture, 1 / PIXELS_PER_METRE, TRUE, rotation, translation))
    return views


def test_rendered_corners_land_where_the_pinhole_model_puts_them() -> None:
    board = Board()
    rotation, translation = cv2.Rodrigues(np.array([0.2, -0.3, 0.1]))[0], np.array([-0.14, -0.1, 0.5])
    image = render_plane(board.image(PIXELS_PER_METRE), 1 / PIXELS_PER_METRE, TRUE, rotation, translation)
    objects, points = board_corners(board, image)
    projected = (TRUE.matrix @ (rotation @ objects.T + translation[:, None])).T
    np.testing.assert_allclose(points, projected[:, :2] / projected[:, 2:], atol=1.0)
    assert len(objects) == (board.squares[0] - 1) * (board.squares[1] - 1)


def test_calibration_recovers_focal_lengths_and_centre_within_one_percent() -> None:
    found = calibrate(Board(), board_views(Board(), 20, seed=2))
    k = found.intrinsics
    for got, true in ((k.fx, TRUE.fx), (k.fy, TRUE.fy), (k.cx, TRUE.cx), (k.cy, TRUE.cy)):
        assert got == pytest.approx(true, rel=0.01)
    assert found.views == 20 and found.rms < 0.5 and (k.width, k.height) == (640, 480)


def test_too_few_views_of_the_board_is_one_line_naming_the_fix() -> None:
    blank = [np.full((480, 640, 3), 255, np.uint8)] * 5
    with pytest.raises(AdaptError, match="found in 2 view") as info:
        calibrate(Board(), blank + board_views(Board(), 2, seed=0))
    assert "several distances and tilts" in info.value.one_line()


@pytest.mark.parametrize("text", ["7x5", "7x5:0.04:0.05", "1x5:0.04:0.03", "axb:1:0.5"])
def test_bad_board_strings_are_refused(text: str) -> None:
    with pytest.raises(ConfigurationError):
        Board.parse(text)


# --- the end-effector tracker ---------------------------------------------------------------------------------


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class RenderedScene(Camera):
    """A camera above a table: the base marker at the table's origin and the end-effector marker wherever
    ``effector`` puts it, ``height`` above the table; ``hidden`` takes the end effector out of view."""

    def __init__(self, camera_rotation: np.ndarray, camera_translation: np.ndarray, base_side: float,
                 effector_side: float, height: float, clock: FakeClock):
        self.r_wc, self.t_wc = camera_rotation, camera_translation
        self.base_side, self.effector_side, self.height = base_side, effector_side, height
        self.clock = clock
        self.effector = (np.zeros(2), 0.0)
        self.hidden = False

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return TRUE

    def read(self) -> Frame:
        image = render_marker(0, self.base_side, TRUE, self.r_wc, self.t_wc)
        if not self.hidden:
            (x, y), yaw = self.effector
            image = render_marker(1, self.effector_side, TRUE, self.r_wc @ _rot_z(yaw),
                                  self.r_wc @ np.array([x, y, self.height]) + self.t_wc, image)
        return Frame(image, self.clock.now(), TRUE)

    def close(self) -> None:
        pass


def scene(seed: int) -> tuple[RenderedScene, np.random.Generator]:
    rng = np.random.default_rng(seed)
    rotation = cv2.Rodrigues(rng.uniform(-0.35, 0.35, 3))[0] @ np.diag([1.0, -1.0, -1.0])  # looking down
    translation = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.8, 1.1)])
    return RenderedScene(rotation, translation, 0.15, 0.05, 0.03, FakeClock()), rng


def test_tracker_gives_base_frame_positions_within_5_mm_from_anywhere_the_camera_stands() -> None:
    errors = []
    for seed in range(12):
        camera, rng = scene(seed)
        tracker = EndEffectorTracker(camera, effector_id=1, effector_size=0.05, base_id=0, base_size=0.15,
                                     height=0.03)
        for _ in range(3):
            while True:  # an end-effector position off the base marker
                target = rng.uniform([-0.25, -0.2], [0.25, 0.2])
                if np.abs(target).max() > 0.14:
                    break
            camera.effector = (target, float(rng.uniform(-np.pi, np.pi)))
            pose = tracker.pose()
            errors.append(np.hypot(pose.x - target[0], pose.y - target[1]))
            assert np.cos(pose.yaw - camera.effector[1]) > np.cos(np.radians(5))
    assert max(errors) < 0.005, np.round(np.array(errors) * 1000, 1)


def test_tracker_reports_a_hidden_end_effector_and_the_filter_bridges_it() -> None:
    camera, _ = scene(3)
    camera.effector = (np.array([0.2, 0.1]), 0.3)
    tracker = EndEffectorTracker(camera, effector_id=1, effector_size=0.05, base_size=0.15, height=0.03)
    smoothed = KalmanOdometry(tracker, camera.clock)
    smoothed.reset()  # absolute: the filter starts at the first measurement, not at zero
    first = smoothed.pose()
    assert np.hypot(first.x - 0.2, first.y - 0.1) < 0.005
    camera.hidden = True
    with pytest.raises(MarkerNotVisible):
        tracker.pose()
    camera.clock.t += 0.1
    bridged = smoothed.pose()
    assert np.hypot(bridged.x - 0.2, bridged.y - 0.1) < 0.01 and bridged.covariance[0, 0] > first.covariance[0, 0]
