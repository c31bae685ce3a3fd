"""Models a robot description registers: validated like the shipped ones, then known to bus, emulator and tools."""

import json
import textwrap

import pytest

from hal import ConfigurationError, load_description
from hal.dynamixel import DynamixelBus, DynamixelPort, MemoryTransport, PtyServer, ServoChain
from hal.dynamixel.tables import SHIPPED, find_model
from hal.dynamixel.user_models import load_models
from tools.cli import main

MODEL = """
[[models]]
name = "XW430-T200"
number = 1280
base = "XM430-W350"
stall_torque = 3.0
stall_current = 2.2
no_load_speed = 8.1
defaults = { velocity_limit = 77 }
remove = ["feedforward_2nd_gain"]

[models.registers.present_current]
scale = 0.001

[models.registers.external_port_data_1]
address = 152
size = 2
"""

ROBOT = """
[robot]
name = "wrist"

[bus]
type = "dynamixel"
port = "/dev/ttyUSB0"

[[joints]]
name = "roll"
id = 1
model = "XW430-T200"
limits = [-1.0, 1.0]

[[joints]]
name = "pitch"
id = 2
model = "XM430-W350"
limits = [-1.0, 1.0]
"""


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_an_inline_model_derives_from_its_base(tmp_path):
    d = load_description(write(tmp_path, "wrist.toml", ROBOT + MODEL))
    (m,) = d.models
    base = find_model("XM430-W350")
    assert (m.name, m.number, m.base, m.protocol, m.stall_torque, m.no_load_speed) == (
        "XW430-T200", 1280, "XM430-W350", 2.0, 3.0, 8.1)
    assert m.register("present_current").scale == 0.001 and m.register("present_current").address == 126
    assert m.register("external_port_data_1").address == 152 and not m.has("feedforward_2nd_gain")
    assert m.defaults["velocity_limit"] == 77 and m.register("goal_position") == base.register("goal_position")
    assert SHIPPED.by_number(1280) is None  # registered with the robot, not globally


def test_a_models_file_is_relative_to_the_description_and_round_trips(tmp_path):
    write(tmp_path, "my-servos.toml", MODEL)
    path = write(tmp_path, "wrist.toml", 'models = "my-servos.toml"\n' + ROBOT)
    d = load_description(path)
    assert d.models == load_models(tmp_path / "my-servos.toml") and d.models_toml == "my-servos.toml"
    again = write(tmp_path, "again.toml", d.to_toml())
    assert load_description(again).models == d.models
    inline = load_description(write(tmp_path, "inline.toml", ROBOT + MODEL))
    assert load_description(write(tmp_path, "inline2.toml", inline.to_toml())).models == inline.models


@pytest.mark.parametrize(("edit", "key", "hint"), [
    (("stall_torque = 3.0", "stall_torqe = 3.0"), "[[models]] (models[0]): key 'stall_torqe'",
     "did you mean 'stall_torque'?"),
    (("scale = 0.001", "scael = 0.001"), "[models[0].registers.present_current]: key 'scael'", "did you mean 'scale'?"),
    (('base = "XM430-W350"', 'base = "XM430-W305"'), "models[0].base", "did you mean XM430-W350?"),
    (('remove = ["feedforward_2nd_gain"]', 'remove = ["feedforward_2nd_gian"]'), "models[0].remove",
     "did you mean 'feedforward_2nd_gain'?"),
    (("velocity_limit = 77", "velocity_limt = 77"), "models[0].defaults.velocity_limt", "did you mean 'velocity_limit'?"),
    (("velocity_limit = 77", "velocity_limit = 5000"), "models[0].defaults.velocity_limit", None),
    (("number = 1280", "number = 1020"), "models[0].number", "a PING could not tell them apart"),
    (('name = "XW430-T200"', 'name = "XM430-W350"'), "models[0].name", "another name"),
    (("address = 152", "address = 146"), "models[0]", "move or resize"),  # onto present_temperature
    (("size = 2", "size = 3"), "models[0].registers.external_port_data_1.size", None),
    (('remove = ["feedforward_2nd_gain"]', 'remove = ["present_position"]'), "models[0]",
     "every model needs the registers"),
    (("[models.registers.external_port_data_1]\naddress = 152\n", "[models.registers.external_port_dat]\n"),
     "models[0].registers.external_port_dat.address", None),
])
def test_bad_models_are_refused_naming_the_key(tmp_path, edit, key, hint):
    text = ROBOT + MODEL.replace(*edit)
    with pytest.raises(ConfigurationError) as info:
        load_description(write(tmp_path, "bad.toml", text))
    assert info.value.key == key, info.value.one_line()
    if hint:
        assert hint in info.value.one_line()
    assert "\n" not in info.value.one_line()


def test_models_need_a_dynamixel_bus(tmp_path):
    text = ROBOT.replace('type = "dynamixel"', 'type = "can"').replace("XW430-T200", "AK80-9").replace(
        "XM430-W350", "AK80-9") + MODEL
    with pytest.raises(ConfigurationError, match="models"):
        load_description(write(tmp_path, "can.toml", text))


def test_the_bus_and_the_emulator_use_a_registered_model(tmp_path):
    d = load_description(write(tmp_path, "wrist.toml", ROBOT + MODEL))
    chain = ServoChain.from_description(d, return_delay=0)
    assert chain.servo(1).model.name == "XW430-T200"
    bus = DynamixelBus.from_description(d, transport=MemoryTransport(chain), margin=0.003)
    try:
        assert bus.models[0].name == "XW430-T200"
        assert bus.port.ping(1).model is bus.models[0]  # identified by its number
        bus.set_torque(True)
        state = bus.read_state()
        assert state.position.shape == (2,)
    finally:
        bus.close()
    with pytest.raises(Exception, match="unknown servo model 'XW430-T200'"):
        DynamixelPort(MemoryTransport(chain)).model_of(1, "XW430-T200")  # the shipped catalogue alone


def test_robot_check_and_servo_commands_know_the_description_s_models(tmp_path, capsys):
    path = write(tmp_path, "wrist.toml", ROBOT + MODEL)
    chain = ServoChain.from_description(load_description(path), return_delay=0)
    with PtyServer(chain) as server:
        assert main(["robot", "check", str(path), "--port", server.path, "--json"]) == 0
        doc = json.loads(capsys.readouterr().out)
        assert [s["found"] for s in doc["servos"]] == ["XW430-T200", "XM430-W350"] and doc["ok"]
        assert main(["servo", "ping", "--port", server.path, "--id", "1", "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["servos"][0]["model"] == "model 1280"
        assert main(["servo", "ping", "--port", server.path, "--id", "1", "--models", str(path), "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["servos"][0]["model"] == "XW430-T200"
    plain = write(tmp_path, "plain.toml", ROBOT.replace('model = "XW430-T200"', 'model = "XM430-W350"'))
    with PtyServer(chain) as server:  # id 1 is a servo that description does not know
        assert main(["robot", "check", str(plain), "--port", server.path, "--json"]) == 1
        doc = json.loads(capsys.readouterr().out)
        assert doc["problems"][0]["ids"] == [1] and "[[models]] with number 1280" in doc["problems"][0]["fix"]


def test_a_table_is_browsed_offline(tmp_path, capsys):
    path = write(tmp_path, "my-servos.toml", MODEL)
    assert main(["servo", "read", "--list", "--model", "XW430-T200", "--models", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["model"] == "XW430-T200" and doc["base"] == "XM430-W350" and doc["number"] == 1280
    regs = {r["name"]: r for r in doc["registers"]}
    assert regs["velocity_limit"]["default"] == 77 and "feedforward_2nd_gain" not in regs
    assert main(["servo", "read", "--list", "--model", "XL330-M288"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("XL330-M288 (model number 1200") and "pwm_slope" in out and "at 5 V" in out
    assert main(["servo", "read", "--list", "--model", "XW430-T200"]) == 2
    assert "unknown servo model 'XW430-T200'" in capsys.readouterr().err
    assert main(["servo", "read", "present_position"]) == 2
    assert "needs --port and --id" in capsys.readouterr().err


def test_a_two_axis_housing_is_two_servos_sharing_a_baud():
    from hal.dynamixel import EmulatedServo

    model = find_model("2XL430-W250")
    axes = EmulatedServo.housing(model, 0)  # a new one: ids 1 and 2 at 57600
    assert [s.id for s in axes] == [1, 2] and {s.baud for s in axes} == {57_600}
    chain = ServoChain(axes)
    port = DynamixelPort(MemoryTransport(chain, baud=57_600), margin=0.003)
    assert [p.id for p in port.scan()] == [1, 2]
    port.write_register(2, "baud_rate", model.baud_code(1_000_000))
    assert {s.baud for s in axes} == {1_000_000}


def test_every_new_model_runs_from_a_description(tmp_path):
    names = ["XL330-M077", "XL330-M288", "XC430-W150", "XC430-W240", "XM540-W150", "XM540-W270", "XH430-W350",
             "2XL430-W250", "2XL430-W250"]
    joints = "".join(f'\n[[joints]]\nname = "j{i}"\nid = {i + 1}\nmodel = "{n}"\nlimits = [-1.0, 1.0]\n'
                     for i, n in enumerate(names))
    d = load_description(write(tmp_path, "zoo.toml", ROBOT.split("[[joints]]")[0] + joints))
    chain = ServoChain.from_description(d, return_delay=0)
    assert [s.model.name for s in chain.servos] == names and chain.servos[7].partners == [chain.servos[8]]
    bus = DynamixelBus.from_description(d, transport=MemoryTransport(chain), margin=0.003)
    try:
        assert bus.read_mode == "fast"
        bus.set_torque(True)
        bus.write_positions([0.2] * len(names))
        assert bus.read_state().position.shape == (len(names),)
    finally:
        bus.close()
