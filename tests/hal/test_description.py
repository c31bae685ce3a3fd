"""Robot description files: the shipped ones are valid and consistent; every bad file gives its own error."""

import math
import re
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hal import ConfigurationError, load_description, shipped
from hal.description import JointConfig, parse_description
from hal.layouts import ARM_JOINTS, HEXAPOD_JOINTS, HEXAPOD_TRIPODS, hexapod_joint_index

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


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
        (_edit(r"^offset = 0.0", "offset = nan"), "joints[0].offset", "nan"),
        (_edit(r"^offset = 0.0", "offset = inf"), "joints[0].offset", "inf"),
        (_edit(r"^offset = 0.0", "offset = 1e6"), "joints[0].offset", "1000000.0"),
        (_edit(r"^offset = 0.0", "offset = 2.5"), "joints[0].offset", "2.5"),  # limits leave the servo's travel
        (_edit(r"^limits = .*", "limits = [-inf, inf]"), "joints[0].limits", "[-inf, inf]"),
        (_edit(r"^limits = .*", "limits = [-1.0, nan]"), "joints[0].limits", "[-1.0, nan]"),
        (_edit(r"^limits = .*", "limits = [-100.0, 100.0]"), "joints[0].limits", "[-100.0, 100.0]"),
        (_edit(r'^on_limit = "clip"', 'on_limit = "clip"\nmax_step = nan'), "safety.max_step", "nan"),
        (_edit(r'^on_limit = "clip"', 'on_limit = "clip"\nmax_step = 0.0'), "safety.max_step", "0.0"),
        (_edit(r"^retries = 3", "retries = 1000000"), "bus.retries", "1000000"),
        (_edit(r"^retries = 3", "retries = -1"), "bus.retries", "-1"),
        (_edit(r'^model = "XM430-W350"', 'model = "XM999"'), "joints[0].model", "'XM999'"),
        (_edit(r'^on_limit = "clip"', 'on_limits = "refuse"'), "[safety]: key 'on_limits'", "'refuse'"),
        (_edit(r"^protocol = 2.0", "protocl = 1.0"), "[bus]: key 'protocl'", "1.0"),
        (_edit(r"^sign = 1", "sing = -1"), "[[joints]] (joints[0]): key 'sing'", "-1"),
        (GOOD + "\n[odometri]\ntype = \"marker\"\n", "the top level: key 'odometri'", "{'type': 'marker'}"),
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


@pytest.mark.parametrize(("text", "suggestion"), [
    (_edit(r'^on_limit = "clip"', 'on_limits = "refuse"'), "did you mean 'on_limit'?"),
    (_edit(r"^protocol = 2.0", "protocl = 1.0"), "did you mean 'protocol'?"),
    (_edit(r"^\[bus\]", "[buss]"), "rename [buss] to [bus]"),
])
def test_misspelt_keys_get_a_suggestion(tmp_path, text, suggestion):
    path = tmp_path / "typo.toml"
    path.write_text(text)
    with pytest.raises(ConfigurationError) as info:
        load_description(path)
    assert info.value.one_line().endswith(f"({suggestion})")
    assert "\n" not in info.value.one_line()


def test_a_can_offset_that_would_send_the_motor_to_full_scale_is_refused():
    data = tomllib.loads(GOOD)
    data["bus"] = {"type": "can", "port": "can0"}
    for j in data["joints"]:
        j["model"] = "AK80-9"
    assert parse_description(data).bus.type == "can"
    data["joints"][0]["offset"] = 1e6  # an in-limit command would reach the motor as +12.5 rad
    with pytest.raises(ConfigurationError, match=r"joints\[0\]\.offset: expected a number in \[-6.28319, 6.28319\]"):
        parse_description(data)
    data["joints"][0]["offset"] = 0.0
    data["joints"][0]["model"] = "AK99"
    with pytest.raises(ConfigurationError, match=r"joints\[0\]\.model: expected one of AK80-9"):
        parse_description(data)


_TOML_VALUE = st.one_of(
    st.none(), st.booleans(), st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8), st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=3),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(edits=st.lists(st.tuples(st.sampled_from(["robot", "bus", "safety", "joints", "camera", "odometry"]),
                                st.text(min_size=1, max_size=12) | st.sampled_from(
                                    ["offset", "limits", "max_step", "retries", "baud", "id", "model", "sign",
                                     "fps", "width", "marker_size", "on_limit", "protocol", "type", "name"]),
                                _TOML_VALUE), min_size=1, max_size=4))
def test_fuzzed_descriptions_give_one_line_errors_or_a_safe_description(edits):
    data = tomllib.loads(GOOD)
    data["camera"], data["odometry"] = {}, {}
    for table, key, value in edits:
        target = data[table][0] if table == "joints" else data[table]
        if value is None:
            target.pop(key, None)
        else:
            target[key] = value
    try:
        d = parse_description(data, "fuzz.toml")
    except ConfigurationError as exc:
        assert "\n" not in exc.one_line() and exc.one_line().startswith("fuzz.toml: ")
        return
    assert np.isfinite(d.lower).all() and np.isfinite(d.upper).all() and (d.lower < d.upper).all()
    assert all(math.isfinite(j.offset) and abs(j.offset) <= 2 * math.pi for j in d.joints)
    assert d.safety.max_step is None or 0 < d.safety.max_step <= math.pi
    assert d.safety.on_limit in ("clip", "refuse") and 0 <= d.bus.retries <= 10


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


def test_robot_show_refuses_a_file_with_an_unsupported_model(tmp_path, capsys):
    from tools.cli import main

    path = tmp_path / "odd.toml"
    path.write_text(_edit(r'^model = "XM430-W350"', 'model = "XM999"'))
    assert main(["robot", "show", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "joints[0].model" in err and "unknown servo model 'XM999'" in err


def test_camera_intrinsics_round_trip_and_come_all_four_or_none():
    data = tomllib.loads(GOOD)
    data["camera"] = {"device": 0, "fx": 600.0, "fy": 601, "cx": 320, "cy": 240, "distortion": [0.1, -0.01, 0, 0, 0]}
    d = parse_description(data)
    assert d.camera.intrinsics.matrix[0, 0] == 600.0 and d.camera.intrinsics.distortion[0] == 0.1
    assert parse_description(tomllib.loads(d.to_toml())).camera == d.camera
    assert parse_description(tomllib.loads(GOOD)).camera is None
    data["camera"] = {"device": 0, "fx": 600.0}
    with pytest.raises(ConfigurationError, match="fx, fy, cx and cy together"):
        parse_description(data)
    data["camera"] = {"device": 0, "fx": 600.0, "fy": 601, "cx": 320, "cy": 240, "distortion": [1, 2]}
    with pytest.raises(ConfigurationError, match="camera.distortion"):
        parse_description(data)
