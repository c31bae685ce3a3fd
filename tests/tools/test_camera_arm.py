"""The camera-arm experiment (spec 7.4): the placed camera against the detector, blacklisted trials, the command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controllers.arm import ArmPosture
from controllers.episode import run_trial
from hal.interfaces import Camera
from hal.markers import MarkerInImage, marker_centre
from hal.types import Frame
from sim.markers import ARM_MARKER_ID
from sim.placed_camera import CameraPose, draw_pose, marker_height
from tools import camera_arm
from tools.cli import main


@pytest.fixture(scope="module")
def setup():
    arm = camera_arm.camera_arm("stuck2+offset5", 3, reality_gap=3, seed=3)
    yield arm
    arm.close()


def test_a_known_point_lands_where_the_detector_finds_the_marker() -> None:
    from sim.placed_camera import PlacedCamera

    arm = camera_arm.camera_arm(None, 0, None)
    rng = np.random.default_rng(1)
    try:
        checked = 0
        for seed in range(4):  # rolls of all signs, oblique views
            camera = PlacedCamera(arm.robot.world, draw_pose(seed), *camera_arm.IMAGE_SIZE)
            locate = MarkerInImage(camera, ARM_MARKER_ID)
            for _ in range(3):
                run_trial(arm.robot, ArmPosture(rng.uniform(0.35, 0.65, 8)), 0.6, 0.03, 0.0)
                found, _ = locate.measure()
                centre = arm.robot.world.end_effector()
                centre[2] = marker_height(arm.robot.world)
                predicted = camera.project(centre[None])[0]
                if found is not None:
                    assert np.linalg.norm(found - predicted) < 2.0
                    checked += 1
            camera.close()
        assert checked >= 8
    finally:
        arm.close()


def test_unproject_inverts_project(setup) -> None:
    points = np.column_stack([np.random.default_rng(0).uniform(-0.5, 0.5, (20, 2)), np.full(20, setup.plane)])
    pixels = setup.camera.project(points)
    np.testing.assert_allclose(setup.camera.unproject(pixels, setup.plane), points, atol=1e-9)


def test_the_marker_centre_is_where_the_diagonals_cross() -> None:
    corners = np.array([[0.0, 0.0], [4.0, 0.0], [3.0, 2.0], [1.0, 2.0]])  # a trapezoid: perspective of a square
    np.testing.assert_allclose(marker_centre(corners), [2.0, 4.0 / 3.0])


def test_targets_lie_in_view_some_by_the_border(setup) -> None:
    targets = camera_arm.draw_targets(setup, 20, seed=0)
    assert setup.camera.in_image(targets, camera_arm.TARGET_MARGIN_PX).all()
    depth = np.minimum.reduce([targets[:, 0], targets[:, 1], setup.camera.width - 1 - targets[:, 0],
                               setup.camera.height - 1 - targets[:, 1]])
    assert (depth <= camera_arm.BORDER_BAND_PX).sum() >= round(camera_arm.BORDER_SHARE * 20) - 1
    np.testing.assert_array_equal(targets, camera_arm.draw_targets(setup, 20, seed=0))


class _Covered(Camera):
    """The placed camera with the whole view covered: the marker is never seen."""

    def __init__(self, camera: Camera):
        self.camera = camera

    @property
    def intrinsics(self):
        return self.camera.intrinsics

    def read(self) -> Frame:
        frame = self.camera.read()
        return Frame(np.full_like(frame.image, 128), frame.timestamp, frame.intrinsics)


def test_a_hidden_marker_blacklists_the_trial(setup) -> None:
    targets = camera_arm.draw_targets(setup, 1, seed=0)
    setup.robot.camera = _Covered(setup.camera)
    try:
        run, _ = camera_arm.run_targets(setup, targets, "full", max_trials=3)
    finally:
        setup.robot.camera = setup.camera
    target = run.targets[0]
    assert target.trials == 3 and target.blacklisted == 3 and not target.success
    assert all(row["pixels"] is None for row in run.log)
    assert len({row["cell"] for row in run.log}) == 3  # a blacklisted cell is not tried again


def test_without_blacklists_a_lost_marker_is_told_the_punishment(setup) -> None:
    task = setup.task([100.0, 100.0])
    punished = np.asarray(camera_arm.PUNISHMENT)
    assert not setup.camera.in_image(task.units.pixels(punished)[None])[0]
    assert task.aggregator()(punished[None])[0] < -1.0  # far from any target in the image


def test_image_units_need_only_the_image_size(setup) -> None:
    units = setup.units
    assert (units.width, units.height) == camera_arm.IMAGE_SIZE
    np.testing.assert_allclose(units.of(units.centre), [0.0, 0.0])
    np.testing.assert_allclose(units.pixels(units.of([10.0, 400.0])), [10.0, 400.0])


def test_the_reward_baseline_needs_a_calibrated_camera(setup) -> None:
    from learning.tasks import MissingCapability

    task = camera_arm.ReachInImage([100.0, 100.0], setup.units)
    with pytest.raises(MissingCapability, match="where the camera sees"):
        task.prior(setup.elites)
    assert np.all(setup.task([100.0, 100.0]).prior(setup.elites) <= 0)


def test_the_pose_says_its_height() -> None:
    pose = CameraPose((0.0, 0.0, 0.0), 2.0, 30.0, -30.0, 0.0)
    assert pose.height == pytest.approx(1.0)
    assert pose.describe()["pitch"] == -30.0


def test_command_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plot = tmp_path / "view.png"
    code = main(["camera-arm", "--damage", "stuck2+offset5", "--camera-seed", "3", "--targets", "3",
                 "--max-trials", "4", "--plot", str(plot), "--json"])
    out = capsys.readouterr().out
    assert code == 0
    doc = json.loads(out)
    assert doc["targets"] == 3 and len(doc["per_target"]) == 3 and doc["thesis_claim"] is False
    assert doc["trials"] == len(doc["log"]) == sum(t["trials"] for t in doc["per_target"])
    assert doc["robot_seconds"] == pytest.approx(4.0 * doc["trials"])
    assert doc["affine_check"]["homography_max_px"] < 0.01
    assert plot.stat().st_size > 0


def test_command_writes_a_video(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    video = tmp_path / "run.mp4"
    code = main(["camera-arm", "--camera-seed", "3", "--targets", "1", "--max-trials", "1", "--video", str(video),
                 "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["video"] == str(video) and video.stat().st_size > 0


def test_command_prints_one_line_per_target(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["camera-arm", "--camera-seed", "3", "--targets", "2", "--max-trials", "2", "--no-reality-gap"])
    out = capsys.readouterr().out
    assert code == 0
    lines = out.splitlines()
    assert lines[1].split()[:2] == ["target", "trials"]
    assert [line.split()[0] for line in lines[2:4]] == ["1", "2"]
    assert "10 min for 20 in the thesis" in out
