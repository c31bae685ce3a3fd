"""The description keys of a robot simulated from its own MuJoCo model: [model], [servo] and [[legs]],
validated as strictly as the rest (unknown keys refused with a suggestion)."""

import re

import pytest

from hal import ConfigurationError, load_description, shipped
from hal.description import LegConfig, ModelConfig, ServoConfig
from tests.sim import quadruped

GOOD = quadruped.description()


def _load(tmp_path, text):
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return load_description(path)


def test_the_shipped_ant_names_its_model_servo_and_four_legs():
    ant = shipped("ant")
    assert ant.model == ModelConfig(file="gymnasium:envs/mujoco/assets/ant.xml", settle=1.0)
    assert ant.servo == ServoConfig(kp=300.0, torque=150.0, speed=6.0)
    assert [leg.name for leg in ant.legs] == ["front_left", "front_right", "back", "right_back"]
    assert ant.legs[0] == LegConfig("front_left", ("hip_1", "ankle_1"), "left_ankle_geom", "front_left_leg")


@pytest.mark.parametrize("name", ["ant"])
def test_the_new_sections_round_trip(tmp_path, name):
    d = shipped(name)
    again = _load(tmp_path, d.to_toml())
    assert (again.model, again.servo, again.legs, again.joints) == (d.model, d.servo, d.legs, d.joints)


@pytest.mark.parametrize(("pattern", "replacement", "key", "hint"), [
    (r"^kp = 8.0", "kpp = 8.0", "[servo]: key 'kpp'", "did you mean 'kp'?"),
    (r"^kp = 8.0", "kp = -1.0", "servo.kp", None),
    (r"^torque = 3.0\n", "", "servo.torque", None),
    (r'^file = "quad.urdf"', 'flie = "quad.urdf"', "[model]: key 'flie'", "did you mean 'file'?"),
    (r'^foot = "shin0"', 'fot = "shin0"', "[[legs]] (legs[0]): key 'fot'", "did you mean 'foot'?"),
    (r'^joints = \["hip0_joint"', 'joints = ["hip0_jiont"', "legs[0].joints", "did you mean 'hip0_joint'?"),
    (r'^joints = \["hip1_joint"', 'joints = ["hip0_joint"', "legs.joints", None),
    (r'^joints = \["hip0_joint", "knee0_joint"\]', "joints = []", "legs[0].joints", None),
    (r'^foot = "shin1"', 'foot = "shin0"', "legs.foot", None),
])
def test_bad_leg_and_servo_tables_name_the_key(tmp_path, pattern, replacement, key, hint):
    text, n = re.subn(pattern, replacement, GOOD, count=1, flags=re.M)
    assert n, pattern
    with pytest.raises(ConfigurationError) as info:
        _load(tmp_path, text)
    assert info.value.key == key
    if hint:
        assert info.value.one_line().endswith(f"({hint})")
