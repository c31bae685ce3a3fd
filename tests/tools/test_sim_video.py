"""`adapt sim run`: the video's frame rate is --fps, its codec is said, and the intact robot is called intact."""

from __future__ import annotations

import json

import cv2
import pytest

from tools import cli


@pytest.mark.parametrize("fps", [10, 60])
def test_the_video_runs_at_the_asked_frame_rate(tmp_path, capsys, fps):
    path = tmp_path / "walk.mp4"
    assert cli.main(["sim", "run", "--duration", "0.5", "--video", str(path), "--fps", str(fps), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    video = cv2.VideoCapture(str(path))
    assert video.get(cv2.CAP_PROP_FPS) == pytest.approx(fps)
    assert video.get(cv2.CAP_PROP_FRAME_COUNT) == fps // 2 + 1  # frames at 0, 1/fps, ..., 0.5 s
    assert doc["video_fps"] == fps and doc["video_codec"] in ("avc1", "mp4v")


def test_text_names_the_codec_and_calls_the_undamaged_robot_intact(tmp_path, capsys):
    assert cli.main(["sim", "run", "--duration", "0.2", "--video", str(tmp_path / "v.mp4")]) == 0
    out = capsys.readouterr().out
    assert "damage intact," in out and "C1" not in out
    assert "H.264" in out or "this OpenCV has no H.264 encoder" in out
