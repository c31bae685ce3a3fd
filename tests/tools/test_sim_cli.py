"""``adapt sim run`` and ``adapt sim bench``."""

import json

import numpy as np
import pytest

from controllers import TRIPOD_PARAMS
from tools import cli


def _json(capsys, argv):
    assert cli.main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_run_tripod_prints_displacement_yaw_duty_factors_validity(capsys):
    assert cli.main(["sim", "run", "--duration", "2"]) == 0
    out = capsys.readouterr().out
    assert "displacement" in out and "duty factor" in out and "valid         yes" in out
    doc = _json(capsys, ["sim", "run", "--duration", "2", "--json"])
    assert {"displacement", "yaw", "duty_factor", "valid"} <= set(doc)
    assert doc["displacement"][0] > 0.3 and len(doc["duty_factor"]) == 6 and doc["valid"] is True


def test_run_with_damage_and_reality_gap(capsys):
    doc = _json(capsys, ["sim", "run", "--damage", "C4", "--leg", "2", "--reality-gap", "3", "--duration", "1",
                         "--json"])
    assert doc["damage"] == "C4:2" and doc["duty_factor"][2] == 0 and doc["reality_gap"] == 3


@pytest.mark.parametrize("suffix", [".json", ".txt", ".npy"])
def test_run_reads_a_gait_file(tmp_path, capsys, suffix):
    path = tmp_path / f"gait{suffix}"
    if suffix == ".json":
        path.write_text(json.dumps({"params": TRIPOD_PARAMS.tolist()}))
    elif suffix == ".txt":
        path.write_text(" ".join(map(str, TRIPOD_PARAMS)))
    else:
        np.save(path, TRIPOD_PARAMS)
    doc = _json(capsys, ["sim", "run", "--gait", str(path), "--duration", "1", "--json"])
    tripod = _json(capsys, ["sim", "run", "--duration", "1", "--json"])
    assert doc["displacement"] == tripod["displacement"]


def test_bad_gait_file_and_bad_damage_are_one_line_errors(tmp_path, capsys):
    path = tmp_path / "bad.txt"
    path.write_text("0.5 0.5")
    assert cli.main(["sim", "run", "--gait", str(path)]) == 2
    assert cli.main(["sim", "run", "--damage", "C4"]) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 2 and "Traceback" not in err


def test_run_arm_reports_the_end_effector(capsys):
    doc = _json(capsys, ["sim", "run", "--robot", "arm", "--gait", "random", "--damage", "stuck3", "--duration", "2",
                         "--json"])
    np.testing.assert_allclose(doc["end_effector"], doc["expected"], atol=5e-3)


@pytest.mark.slow
def test_run_writes_a_video(tmp_path, capsys):
    import cv2

    path = tmp_path / "walk.mp4"
    assert cli.main(["sim", "run", "--duration", "0.5", "--video", str(path)]) == 0
    video = cv2.VideoCapture(str(path))
    ok, frame = video.read()
    assert ok and frame.shape == (480, 640, 3)
    assert video.get(cv2.CAP_PROP_FRAME_COUNT) >= 10


def test_bench_reports_episodes_per_second(capsys):
    doc = _json(capsys, ["sim", "bench", "--episodes", "4", "--repeats", "1", "--json"])
    assert doc["episodes_per_s"] > 0 and doc["steps_per_s"] > 0 and doc["arm_evaluations_per_s"] > 0
