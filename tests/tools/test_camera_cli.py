"""`adapt camera` on rendered views read through hal.camera's OpenCV camera (an image sequence is a device to
OpenCV): the calibration writes known intrinsics into a description, tracking gives base-frame positions."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from hal import load_description, shipped
from hal.calibration import Board
from tests.hal.test_calibration import TRUE, board_views, scene
from tools.cli import main


def _write(images: list[np.ndarray], folder: Path) -> str:
    folder.mkdir(parents=True, exist_ok=True)
    for i, image in enumerate(images):
        cv2.imwrite(str(folder / f"{i:03d}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return str(folder / "%03d.png")


def test_board_is_printable_at_the_asked_resolution(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "board.png"
    assert main(["camera", "board", "--out", str(out), "--dpi", "150", "--json"]) == 0
    width, height = json.loads(capsys.readouterr().out)["pixels"]
    assert cv2.imread(str(out)).shape[:2] == (height, width)
    assert width == pytest.approx(0.28 / 0.0254 * 150, abs=2)  # 7 squares of 4 cm


def test_calibrate_writes_the_intrinsics_into_the_description(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    _write(board_views(Board(), 20, seed=2), tmp_path / "views")
    robot = tmp_path / "arm.toml"
    robot.write_text(shipped("arm").to_toml() + '\n[camera]\ndevice = 0\n')
    assert main(["camera", "calibrate", "--images", str(tmp_path / "views" / "*.png"), "--write", str(robot),
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    camera = load_description(robot).camera
    assert camera.fx == pytest.approx(TRUE.fx, rel=0.01) and camera.cy == pytest.approx(TRUE.cy, rel=0.01)
    assert doc["views"] == 20 and (tmp_path / "arm.toml.bak").read_text().count("fx") == 0


def test_track_gives_the_end_effector_in_the_base_frame_through_an_opencv_device(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    camera, _ = scene(5)
    path = [np.array([0.2, 0.05 + 0.01 * i]) for i in range(8)]
    frames = []
    for target in path:
        camera.effector = (target, 0.4)
        frames.append(camera.read().image)
    device = _write(frames, tmp_path / "frames")
    robot = tmp_path / "arm.toml"
    robot.write_text(shipped("arm").to_toml() + f'\n[camera]\ndevice = "{device}"\nfx = {TRUE.fx}\nfy = {TRUE.fy}\n'
                                                f"cx = {TRUE.cx}\ncy = {TRUE.cy}\n")
    assert main(["camera", "track", "--config", str(robot), "--marker", "1", "--size", "0.05", "--base", "0",
                 "--base-size", "0.15", "--height", "0.03", "--frames", "8", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["seen"] == 8
    got = np.array([[f["x"], f["y"]] for f in doc["frames"]])
    assert np.abs(got - np.array(path)).max() < 0.005


def test_show_names_the_markers_it_sees(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    camera, _ = scene(1)
    camera.effector = (np.array([0.2, 0.1]), 0.0)
    device = _write([camera.read().image], tmp_path / "one")
    out = tmp_path / "seen.png"
    assert main(["camera", "show", "--device", device, "--out", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["markers"] == [0, 1] and out.stat().st_size > 0


def test_a_description_without_a_camera_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    robot = tmp_path / "arm.toml"
    robot.write_text(shipped("arm").to_toml())
    assert main(["camera", "show", "--config", str(robot), "--out", str(tmp_path / "x.png")]) == 2
    assert "has no [camera]" in capsys.readouterr().err
