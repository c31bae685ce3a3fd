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
    ("XM430-W350", 2.0, 1020), ("XL430-W250", 2.0, 1060)])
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
