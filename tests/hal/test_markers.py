"""Marker odometry against poses rendered with a known pinhole camera, and Kalman bridging of dropouts."""

import math

import cv2
import numpy as np
import pytest

from hal.camera import default_intrinsics
from hal.interfaces import Camera
from hal.markers import KalmanOdometry, MarkerNotVisible, MarkerOdometry, marker_image, relative_planar_pose
from hal.types import Frame
from tests.hal.fakes import FakeClock

SIZE = 0.10  # marker side (m), the black square
BORDER = 1


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


class RenderedMarkerCamera(Camera):
    """Renders the marker flat on a robot that moves in its start frame, seen from 1 m above."""

    def __init__(self, clock, marker_id=3):
        self._intr = default_intrinsics(640, 480, 60.0)
        self.clock = clock
        self.texture = marker_image(marker_id, 240, BORDER)
        self.robot = (0.0, 0.0, 0.0)  # x, y, yaw in the start frame
        self.visible = True
        # camera looks straight down; marker x = camera x, marker y = -camera y, start yaw 0.3
        self.r0 = np.diag([1.0, -1.0, -1.0]) @ rot_z(0.3)
        self.t0 = np.array([0.05, -0.03, 1.0])

    @property
    def intrinsics(self):
        return self._intr

    def read(self):
        x, y, yaw = self.robot
        r = self.r0 @ rot_z(yaw)
        t = self.t0 + self.r0 @ np.array([x, y, 0.0])
        px = self.texture.shape[0]
        full = SIZE * (4 + 2 + 2 * BORDER) / (4 + 2)
        # texture pixel (u, v) -> marker plane (X, Y) -> image
        a = np.array([[full / px, 0, -full / 2], [0, -full / px, full / 2], [0, 0, 1.0]])
        h = self._intr.matrix @ np.column_stack([r[:, 0], r[:, 1], t]) @ a
        img = cv2.warpPerspective(self.texture, h, (640, 480), borderValue=160)
        if not self.visible:
            img[:] = 160
        return Frame(np.repeat(img[:, :, None], 3, axis=2), self.clock.now(), self._intr)


@pytest.fixture
def camera():
    return RenderedMarkerCamera(FakeClock())


@pytest.mark.parametrize("motion", [(0.0, 0.0, 0.0), (0.12, 0.0, 0.0), (0.05, -0.08, 0.0), (0.1, 0.05, 0.6)])
def test_marker_odometry_recovers_the_planar_motion(camera, motion):
    odo = MarkerOdometry(camera, marker_id=3, marker_size=SIZE)
    odo.reset()
    camera.robot = motion
    pose = odo.pose()
    assert pose.x == pytest.approx(motion[0], abs=0.004)
    assert pose.y == pytest.approx(motion[1], abs=0.004)
    assert pose.yaw == pytest.approx(motion[2], abs=0.02)


def test_invisible_marker_is_a_clear_error(camera):
    odo = MarkerOdometry(camera, marker_id=3, marker_size=SIZE)
    odo.reset()
    camera.visible = False
    assert odo.measure() is None
    with pytest.raises(MarkerNotVisible, match="marker 3 not visible"):
        odo.pose()
    other = MarkerOdometry(camera, marker_id=4, marker_size=SIZE)
    camera.visible = True
    with pytest.raises(MarkerNotVisible, match="at reset"):
        other.reset()


def test_relative_pose_composes_with_the_origin():
    origin_r, origin_t = rot_z(1.0), np.array([1.0, 2.0, 0.5])
    from hal.markers import MarkerPose

    cur = MarkerPose(origin_r @ rot_z(-0.4), origin_t + origin_r @ np.array([0.3, -0.2, 0.0]))
    x, y, yaw = relative_planar_pose(MarkerPose(origin_r, origin_t), cur)
    assert (x, y, yaw) == pytest.approx((0.3, -0.2, -0.4))


def test_kalman_bridges_a_dropout_and_grows_its_uncertainty(camera):
    clock = camera.clock
    odo = KalmanOdometry(MarkerOdometry(camera, marker_id=3, marker_size=SIZE), clock)
    odo.reset()
    speed = 0.2  # m/s forward
    for _ in range(20):
        clock.t += 0.05
        camera.robot = (speed * clock.t, 0.0, 0.0)
        measured = odo.pose()
    camera.visible = False
    clock.t += 0.2
    bridged = odo.pose()
    assert bridged.x == pytest.approx(speed * clock.t, abs=0.02)  # carried on at the estimated speed
    assert bridged.covariance[0, 0] > 4 * measured.covariance[0, 0]
    camera.visible = True
    clock.t += 0.05
    camera.robot = (speed * clock.t, 0.0, 0.0)
    again = odo.pose()
    assert again.covariance[0, 0] < bridged.covariance[0, 0]
