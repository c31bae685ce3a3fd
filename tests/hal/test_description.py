"""Robot description files: the shipped ones are valid and consistent; every bad file gives its own error."""

import math
import re

import numpy as np
import pytest

from hal import ConfigurationError, load_description, shipped
from hal.description import JointConfig, parse_description
from hal.layouts import ARM_JOINTS, HEXAPOD_JOINTS, HEXAPOD_TRIPODS, hexapod_joint_index


def test_shipped_hexapod_matches_the_layout_and_the_original_joint_ranges():
    d = shipped("hexapod")
    assert d.joint_names == HEXAPOD_JOINTS
    assert [j.id for j in d.joints] == list(range(1, 19))
    assert {j.model for j in d.joints} == {"MX-28"}
    assert d.bus.protocol == 2.0
    np.testing.assert_allclose(d.upper[0::3], math.pi / 8)  # hips +-pi/8
    np.testing.assert_allclose(d.upper[1::3], math.pi / 4)  # knees
    np.testing.assert_allclose(d.upper[2::3], math.pi / 4)  # ankles
    np.testing.assert_allclose(d.lower, -d.upper)


def test_shipped_arm_has_eight_joints_of_plus_minus_half_pi():
    d = shipped("arm")
    assert d.joint_names == ARM_JOINTS
    np.testing.assert_allclose(d.upper, math.pi / 2)
    np.testing.assert_allclose(d.lower, -math.pi / 2)


def test_layout_indices_and_tripods():
    assert hexapod_joint_index(2, "knee") == 7
    assert HEXAPOD_JOINTS[hexapod_joint_index(5, 2)] == "leg5_ankle"
    assert sorted(HEXAPOD_TRIPODS[0] + HEXAPOD_TRIPODS[1]) == list(range(6))
    with pytest.raises(ValueError):
        hexapod_joint_index(6, 0)


@pytest.mark.parametrize("name", ["hexapod", "arm"])
def test_valid_files_round_trip(tmp_path, name):
    d = shipped(name)
    path = tmp_path / "robot.toml"
    path.write_text(d.to_toml())
    again = load_description(path)
    assert again.joints == d.joints
    assert again.bus == d.bus and again.safety == d.safety
    assert (again.name, again.kind) == (d.name, d.kind)


def test_optional_sections_round_trip(tmp_path):
    text = shipped("arm").to_toml() + (
        '\n[camera]\ntype = "opencv"\ndevice = "/dev/video2"\nwidth = 1280\nheight = 720\nfps = 60\n'
        '\n[odometry]\ntype = "marker"\nmarker_id = 7\nmarker_size = 0.05\n'
    )
    path = tmp_path / "r.toml"
    path.write_text(text)
    d = load_description(path)
    assert d.camera.device == "/dev/video2" and d.camera.fps == 60.0
    assert d.odometry.marker_id == 7
    path.write_text(d.to_toml())
    assert load_description(path).camera == d.camera


def test_calibration_is_sign_and_offset():
    j = JointConfig("x", 1, "MX-28", sign=-1, offset=0.2, limits=(-1.0, 1.0))
    assert j.to_joint(0.5) == pytest.approx(-0.3)
    assert j.to_servo(j.to_joint(0.5)) == pytest.approx(0.5)


GOOD = shipped("arm").to_toml()


def _edit(pattern: str, replacement: str, count: int = 1) -> str:
    text, n = re.subn(pattern, replacement, GOOD, count=count, flags=re.M)
    assert n, pattern
    return text


@pytest.mark.parametrize(
    ("text", "key", "found"),
    [
        (_edit(r'^type = "dynamixel"', 'type = "rs485"'), "bus.type", "'rs485'"),
        (_edit(r"^protocol = 2.0", "protocol = 3"), "bus.protocol", "3"),
        (_edit(r"^baud = 1000000", 'baud = "fast"'), "bus.baud", "'fast'"),
        (_edit(r"^baud = 1000000", "baud = -1"), "bus.baud", "-1"),
        (_edit(r'^on_limit = "clip"', 'on_limit = "ignore"'), "safety.on_limit", "'ignore'"),
        (_edit(r"^limits = .*", "limits = [1.0, -1.0]"), "joints[0].limits", "[1.0, -1.0]"),
        (_edit(r"^limits = .*", "limits = [0.5]"), "joints[0].limits", "[0.5]"),
        (_edit(r"^sign = 1", "sign = 2"), "joints[0].sign", "2"),
        (_edit(r"^id = 1$", "id = 300"), "joints[0].id", "300"),
        (_edit(r"^id = 2$", "id = 1"), "joints.id", "1"),
        (_edit(r'^name = "joint1"', 'name = "joint0"'), "joints.name", "'joint0'"),
        (_edit(r'^model = "XM430-W350"\n', ""), "joints[0].model", "nothing"),
        (_edit(r"^\[bus\]", "[buss]"), "[bus]", "nothing"),
    ],
)
def test_each_bad_file_names_file_key_found_and_expected(tmp_path, text, key, found):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigurationError) as info:
        load_description(path)
    err = info.value
    assert err.key == key
    assert str(path) in str(err)
    assert f"found {found}" in str(err)
    assert "expected" in str(err)


def test_syntax_error_and_missing_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[robot\nname = 1")
    with pytest.raises(ConfigurationError, match="syntax"):
        load_description(path)
    with pytest.raises(ConfigurationError, match="found nothing"):
        load_description(tmp_path / "nope.toml")


def test_no_joints_is_an_error():
    with pytest.raises(ConfigurationError, match="joints"):
        parse_description({"robot": {"name": "r"}, "bus": {"type": "mujoco"}})


def test_unknown_shipped_name_lists_what_exists():
    with pytest.raises(ConfigurationError, match="arm, hexapod"):
        shipped("octopus")
