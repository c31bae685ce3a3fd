"""Control tables: the spec's addresses, registry lookups, conversions and baud codes."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hal.dynamixel.tables import ALL_MODELS, MODELS, RegisterError, find_model, model_by_number


@pytest.mark.parametrize("model", ALL_MODELS, ids=lambda m: m.label)
def test_registers_do_not_overlap(model):
    regs = sorted(model.registers, key=lambda r: r.address)
    for a, b in zip(regs, regs[1:], strict=False):
        assert a.end <= b.address, (a.name, b.name)


@pytest.mark.parametrize(("name", "protocol", "number"), [
    ("AX-12A", 1.0, 12), ("MX-28", 1.0, 29), ("MX-64", 1.0, 310), ("MX-28", 2.0, 30), ("MX-64", 2.0, 311),
    ("XM430-W350", 2.0, 1020), ("XL430-W250", 2.0, 1060), ("XL330-M077", 2.0, 1190), ("XL330-M288", 2.0, 1200),
    ("XC430-W150", 2.0, 1070), ("XC430-W240", 2.0, 1080), ("XM540-W150", 2.0, 1130), ("XM540-W270", 2.0, 1120),
    ("XH430-W350", 2.0, 1000), ("2XL430-W250", 2.0, 1090)])
def test_registry_by_name_protocol_and_number(name, protocol, number):
    model = find_model(name, protocol)
    assert MODELS[name][protocol] is model
    assert model.number == number and model_by_number(number) is model
    assert model.register("model_number").address == 0


def test_spec_addresses():
    x = find_model("XM430-W350")
    assert [(x.register(n).address, x.register(n).size) for n in
            ("id", "baud_rate", "return_delay_time", "operating_mode", "homing_offset", "max_position_limit",
             "shutdown", "torque_enable", "status_return_level", "hardware_error_status", "bus_watchdog",
             "goal_position", "present_current", "present_velocity", "present_position", "present_temperature")
            ] == [(7, 1), (8, 1), (9, 1), (11, 1), (20, 4), (48, 4), (63, 1), (64, 1), (68, 1), (70, 1), (98, 1),
                  (116, 4), (126, 2), (128, 4), (132, 4), (146, 1)]
    ax = find_model("AX-12A", 1.0)
    assert [(ax.register(n).address, ax.register(n).size) for n in
            ("baud_rate", "return_delay_time", "cw_angle_limit", "status_return_level", "torque_enable",
             "goal_position", "present_position", "present_speed", "present_load", "present_temperature")
            ] == [(4, 1), (5, 1), (6, 2), (16, 1), (24, 1), (30, 2), (36, 2), (38, 2), (40, 2), (43, 1)]
    assert find_model("MX-64", 1.0).register("current").address == 68
    assert find_model("MX-28", 2.0).register("present_load").address == 126
    assert not find_model("MX-28", 2.0).has("present_current")


def test_lookup_by_alias_address_and_loose_spelling():
    mx1 = find_model("MX-28", 1.0)
    assert mx1.register("present_velocity") is mx1.register("present_speed") is mx1.register(38)
    assert mx1.register("Present-Speed").name == "present_speed"
    assert mx1.register("36").name == "present_position"


def test_unknown_names_say_what_exists():
    with pytest.raises(RegisterError, match="no register named 'present_pos'") as info:
        find_model("XM430-W350").register("present_pos")
    assert "present_position" in info.value.hint
    with pytest.raises(RegisterError, match="unknown servo model"):
        find_model("XX-99")
    with pytest.raises(RegisterError, match="protocol 2.0 only"):
        find_model("XM430-W350", 1.0)


def test_position_conversions():
    x = find_model("XM430-W350").register("present_position")
    assert x.to_si(2048) == 0.0 and math.isclose(x.to_si(3072), math.pi / 2)
    ax = find_model("AX-12A", 1.0).register("goal_position")
    assert ax.to_si(512) == 0.0 and math.isclose(ax.to_si(1024), math.radians(150))


@given(st.integers(-1_048_575, 1_048_575))
def test_ticks_round_trip_through_radians(ticks):
    reg = find_model("XM430-W350").register("goal_position")
    assert reg.from_si(reg.to_si(ticks)) == ticks
    assert reg.decode(reg.encode(ticks)) == ticks


@given(st.integers(-1023, 1023))
def test_protocol1_direction_bit_encoding(value):
    reg = find_model("MX-28", 1.0).register("present_load")
    data = reg.encode(value)
    assert int.from_bytes(data, "little") == abs(value) | (0x400 if value < 0 else 0)
    assert reg.decode(data) == value


def test_velocity_current_temperature_voltage_units():
    x = find_model("XM430-W350")
    assert math.isclose(x.register("present_velocity").to_si(100), 100 * 0.229 * 2 * math.pi / 60)
    assert math.isclose(x.register("present_current").to_si(-100), -0.269)
    assert x.register("present_temperature").to_si(40) == 40
    assert math.isclose(x.register("present_input_voltage").to_si(120), 12.0)
    assert math.isclose(x.register("return_delay_time").to_si(250), 500e-6)
    np.testing.assert_allclose(x.register("present_position").to_si(np.array([0, 4096])), [-math.pi, math.pi])


def test_range_checks_name_the_register():
    reg = find_model("XM430-W350").register("operating_mode")
    with pytest.raises(RegisterError, match="out of range for operating_mode"):
        reg.encode(17)


def test_baud_codes():
    x, mx1 = find_model("XM430-W350"), find_model("MX-28", 1.0)
    assert [x.baud_code(b) for b in (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)] == list(
        range(7))
    assert (mx1.baud_code(1_000_000), mx1.baud_code(57600), mx1.baud_code(3_000_000)) == (1, 34, 252)
    assert mx1.baud_of(34) == 57143
    with pytest.raises(RegisterError, match="cannot run at 12345 baud"):
        x.baud_code(12345)


def test_every_model_is_in_the_registry_test():
    """The registry test above names every shipped model: a new one must be added there too."""
    import inspect

    source = inspect.getsource(test_registry_by_name_protocol_and_number)
    assert all(f'"{m.name}", {m.protocol:.1f}, {m.number})' in source for m in ALL_MODELS)


@pytest.mark.parametrize("model", ALL_MODELS, ids=lambda m: m.label)
def test_every_model_converts_positions_and_has_sane_factory_values(model):
    goal, present = model.register("goal_position"), model.register("present_position")
    lo, hi = model.register("max_position_limit").bounds
    centre = (lo + hi + 1) // 2
    assert goal.to_si(centre) == 0.0 and present.from_si(present.to_si(hi)) == hi
    assert model.baud_of(model.defaults["baud_rate"]) in (57_600, 1_000_000, 57_143)
    for name, value in model.defaults.items():
        lo, hi = model.register(name).bounds
        assert lo <= value <= hi, name
    assert model.stall_torque > 0 and model.stall_current > 0 and model.no_load_speed > 0
    assert model.effort_per_unit > 0


# e-Manual facts of the models added as differences from a sibling's table
E_MANUAL = {  # number, stall N m, A, no-load rpm, V, effort register and unit, current/velocity limit ranges
    "XL330-M077": (1190, 0.215, 1.47, 383, 5.0, ("present_current", 0.001), 1750, 2047, 1620),
    "XL330-M288": (1200, 0.52, 1.47, 103, 5.0, ("present_current", 0.001), 1750, 2047, 445),
    "XC430-W150": (1070, 1.6, 1.4, 106, 12.0, ("present_load", 0.001), None, 1023, 460),
    "XC430-W240": (1080, 1.9, 1.4, 70, 12.0, ("present_load", 0.001), None, 1023, 306),
    "XM540-W150": (1130, 7.3, 4.4, 53, 12.0, ("present_current", 0.00269), 2047, 1023, 230),
    "XM540-W270": (1120, 10.6, 4.4, 30, 12.0, ("present_current", 0.00269), 2047, 1023, 128),
    "XH430-W350": (1000, 3.4, 1.3, 30, 12.0, ("present_current", 0.00269), 648, 1023, 130),
    "2XL430-W250": (1090, 1.5, 1.4, 61, 12.0, ("present_load", 0.001), None, 1023, 250),
}


@pytest.mark.parametrize("name", sorted(E_MANUAL))
def test_new_models_carry_the_e_manual_numbers(name):
    number, torque, amps, rpm, volts, (effort, unit), current_top, velocity_top, velocity = E_MANUAL[name]
    m = find_model(name)
    assert (m.number, m.stall_torque, m.stall_current, m.voltage) == (number, torque, amps, volts)
    assert math.isclose(m.no_load_speed, rpm * 2 * math.pi / 60)
    assert m.effort_register.name == effort and m.effort_register.scale == unit
    assert m.has("current_limit") == (current_top is not None)
    if current_top is not None:
        assert m.register("current_limit").bounds == (0, current_top) == (0, m.defaults["current_limit"])
        assert m.register("goal_current").bounds == (-current_top, current_top)
    assert m.register("velocity_limit").bounds == (0, velocity_top) and m.defaults["velocity_limit"] == velocity
    assert m.register("goal_velocity").bounds == (-velocity_top, velocity_top)
    assert m.register("max_position_limit").bounds == (0, 4095) and m.baud_of(m.defaults["baud_rate"]) == 57_600
    assert m.base in ("XM430-W350", "XL430-W250")


def test_model_differences_from_the_e_manual():
    xl330 = find_model("XL330-M288")
    assert xl330.register("baud_rate").bounds == (0, 6) and 4_500_000 not in xl330.baud_codes.values()
    assert xl330.register("max_voltage_limit").bounds == (31, 70) and xl330.defaults["shutdown"] == 53
    assert xl330.register("pwm_slope").address == 62 and xl330.register("startup_configuration").address == 60
    assert math.isclose(xl330.register("present_current").to_si(-100), -0.1)
    xm540 = find_model("XM540-W270")
    assert [xm540.register(f"external_port_mode_{i}").address for i in (1, 2, 3)] == [56, 57, 58]
    assert [xm540.register(f"external_port_data_{i}").address for i in (1, 2, 3)] == [152, 154, 156]
    assert find_model("2XL430-W250").axes == 2 and find_model("XL430-W250").axes == 1
    assert not find_model("XC430-W150").has("goal_current")
    assert find_model("XH430-W350").defaults["position_p_gain"] == 900


def test_a_near_miss_name_is_suggested():
    with pytest.raises(RegisterError) as info:
        find_model("XL330-M228")
    assert "did you mean XL330-M288?" in info.value.hint


@pytest.mark.parametrize("model", [m for m in ALL_MODELS if m.protocol >= 2.0 or m.name == "AX-12A"],
                         ids=lambda m: m.label)
def test_the_emulator_serves_every_model(model):
    from hal.dynamixel import DynamixelPort, EmulatedServo, MemoryTransport, ServoChain

    chain = ServoChain([EmulatedServo(model, 7, 0, baud=1_000_000, return_delay=0)])
    port = DynamixelPort(MemoryTransport(chain), model.protocol, margin=0.003)
    reply = port.ping(7)
    assert reply.model is model and reply.model_number == model.number
    assert port.read_register(7, "present_position") == model.register("present_position").from_si(0.0)
    assert port.read_register(7, "present_input_voltage") == round(model.voltage * 10)
    port.write_register(7, "torque_enable", 1)
    port.write_register(7, "goal_position", model.register("goal_position").from_si(0.3))
    assert port.read_register(7, "torque_enable") == 1
