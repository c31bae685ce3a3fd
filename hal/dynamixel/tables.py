"""Control tables of the supported Dynamixel models, as data, with their unit conversions and baud codes.

A model is a ``Model``: its number, protocol, registers, physical constants and factory defaults.
Adding a model means adding a ``Model(...)`` built from rows below, or ``derive``-ing it from a model
whose table it shares, naming only the registers, defaults and constants that differ; no code changes.
Robot descriptions register their own models the same way (``hal.dynamixel.user_models``).
``MODELS["MX-28"][2.0]`` is the MX-28 with its protocol 2.0 firmware, ``find_model("MX-28", 1.0)`` the
1.0 one, ``model_by_number(1020)`` the XM430-W350; a ``Catalogue`` adds a description's models to these.

Numbers are the ROBOTIS e-Manual's: control tables (address, size, access, range, initial value, unit)
and the specification tables (stall torque and current, no-load speed, at the recommended supply).

Every register converts between its raw value (the integer the servo stores) and SI units:
``si = (decoded - offset) * scale``, where ``decoded`` undoes the wire encoding (little-endian
unsigned, two's complement, or protocol 1.0's 10-bit magnitude with bit 10 as direction).
Code uses a small shared vocabulary of register names (``goal_position``, ``present_velocity``,
``present_load``, ...); the ROBOTIS name of a register is accepted too (``present_speed``,
``cw_angle_limit``) through its aliases.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType

import numpy as np

from hal.errors import AdaptError

RPM = 2 * math.pi / 60  # rad/s per rpm
BAUD_TOLERANCE = 0.03  # UARTs still understand each other this far apart


def same_baud(a: float, b: float) -> bool:
    """Whether two baud rates are close enough to talk (e.g. 57142 for 57600 on protocol 1.0)."""
    return abs(a - b) <= BAUD_TOLERANCE * max(a, b)


class RegisterError(AdaptError):
    """An unknown register, or a value it cannot hold."""


#: What every model's table has: the registers the bus, the bring-up tools and the emulator use.
REQUIRED = ("model_number", "firmware_version", "id", "baud_rate", "return_delay_time", "min_position_limit",
            "max_position_limit", "shutdown", "torque_enable", "status_return_level", "goal_position", "moving",
            "present_position", "present_velocity", "present_input_voltage", "present_temperature")


@dataclass(frozen=True)
class Register:
    """One control-table entry.

    ``access`` is ``"R"`` or ``"RW"``; ``eeprom`` registers can only be written with torque off.
    ``lo``/``hi`` bound the raw (decoded) values a write may carry; ``unit`` names the SI unit of
    ``to_si``, with ``scale`` and ``offset`` converting (``offset`` in raw units, e.g. a centre tick).
    """

    name: str
    address: int
    size: int
    access: str = "RW"
    eeprom: bool = False
    encoding: str = "unsigned"  # "unsigned" | "signed" | "sign10"
    lo: int | None = None
    hi: int | None = None
    unit: str = ""
    scale: float = 1.0
    offset: float = 0.0
    aliases: tuple[str, ...] = ()

    @cached_property
    def writable(self) -> bool:
        return "W" in self.access

    @cached_property
    def end(self) -> int:
        return self.address + self.size

    @cached_property
    def bounds(self) -> tuple[int, int]:
        """The raw values a write may carry (defaults to what the encoding can hold)."""
        if self.encoding == "signed":
            full = (-(1 << (8 * self.size - 1)), (1 << (8 * self.size - 1)) - 1)
        elif self.encoding == "sign10":
            full = (-1023, 1023)
        else:
            full = (0, (1 << (8 * self.size)) - 1)
        return (full[0] if self.lo is None else self.lo, full[1] if self.hi is None else self.hi)

    # raw value <-> bytes
    def decode(self, data: bytes | bytearray | memoryview) -> int:
        """Bytes (little-endian) -> raw value, undoing sign encodings."""
        value = int.from_bytes(data[:self.size], "little", signed=self.encoding == "signed")
        if self.encoding == "sign10":
            magnitude = value & 0x3FF
            return -magnitude if value & 0x400 else magnitude
        return value

    def encode(self, value: int) -> bytes:
        """Raw value -> bytes, refusing what the register cannot hold."""
        self.check(value)
        if self.encoding == "sign10":
            value = abs(value) | (0x400 if value < 0 else 0)
        return int(value).to_bytes(self.size, "little", signed=self.encoding == "signed")

    def check(self, value: int) -> None:
        lo, hi = self.bounds
        if not lo <= value <= hi:
            raise RegisterError(
                f"value {value} out of range for {self.name} ({lo}..{hi} raw)",
                f"give a raw value in {lo}..{hi}" + (f" or use SI units ({self.unit})" if self.unit else ""),
            )

    # raw value <-> SI
    def to_si(self, raw: int | np.ndarray) -> float | np.ndarray:
        """Raw value(s) -> SI units (``unit``)."""
        return (raw - self.offset) * self.scale

    def from_si(self, value: float | np.ndarray) -> int | np.ndarray:
        """SI value(s) -> nearest raw value(s) (not range checked: ``encode`` does that)."""
        if isinstance(value, (int, float)):
            return round(value / self.scale + self.offset)  # half to even, as np.rint
        raw = np.rint(np.asarray(value, dtype=float) / self.scale + self.offset)
        return int(raw) if raw.ndim == 0 else raw.astype(np.int64)


@dataclass(frozen=True)
class Model:
    """A servo model with one firmware: what the bus, the emulator and the tools need to know."""

    name: str
    number: int
    protocol: float
    registers: tuple[Register, ...]
    defaults: Mapping[str, int]
    baud_codes: Mapping[int, int]  # register value -> bits per second
    stall_torque: float  # N m at ``voltage`` (datasheet), to turn load and current into torque
    stall_current: float  # A at ``voltage``
    fast_read: bool = False  # FAST SYNC READ supported
    bulk_read: bool = False
    firmware: int = 0  # the firmware version the emulator reports
    no_load_speed: float = 0.0  # rad/s at ``voltage``
    voltage: float = 12.0  # V: the recommended supply, at which the datasheet gives the constants above
    axes: int = 1  # servos in one housing, each with its own id and table (factory ids 1..axes), sharing a baud
    base: str | None = None  # the model whose table this one was derived from
    _by_name: Mapping[str, Register] = field(default_factory=dict, init=False, repr=False, compare=False)
    _by_address: Mapping[int, Register] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "registers", tuple(sorted(self.registers, key=lambda r: r.address)))
        by_name: dict[str, Register] = {}
        for reg in self.registers:
            for key in (reg.name, *reg.aliases):
                if key in by_name:
                    raise RegisterError(f"{self.name}: register name {key!r} used twice", "give each register one name")
                by_name[key] = reg
        object.__setattr__(self, "_by_name", MappingProxyType(by_name))
        object.__setattr__(self, "_by_address", MappingProxyType({r.address: r for r in self.registers}))
        self._check()

    def _check(self) -> None:
        """Refuse a table the bus and the emulator could not use: overlaps, missing registers, bad defaults."""
        for a, b in zip(self.registers, self.registers[1:], strict=False):
            if a.end > b.address:
                raise RegisterError(f"{self.name}: {a.name} (address {a.address}, {a.size} bytes) overlaps {b.name} "
                                    f"(address {b.address})", "move or resize one of them")
        missing = [n for n in REQUIRED if not self.has(n)]
        if not (self.has("present_current") or self.has("present_load")):
            missing.append("present_current or present_load")
        if self.protocol >= 2.0 and not self.has("operating_mode"):
            missing.append("operating_mode")
        if missing:
            raise RegisterError(f"{self.name} has no {', '.join(missing)}",
                                "every model needs the registers the bus and the emulator read and write")
        for key, value in self.defaults.items():
            self.register(key).check(value)
        if not self.axes >= 1:
            raise RegisterError(f"{self.name}: {self.axes} axes", "a model has one axis or more")

    def __repr__(self) -> str:
        return f"Model({self.name!r}, number={self.number}, protocol={self.protocol:.1f})"

    @property
    def label(self) -> str:
        """Name with the protocol, as the e-Manual writes it when firmwares differ (``MX-28(2.0)``)."""
        return f"{self.name}({self.protocol:.1f})" if len(MODELS.get(self.name, {})) > 1 else self.name

    @property
    def table_size(self) -> int:
        return max(r.end for r in self.registers)

    def has(self, name: str) -> bool:
        return name in self._by_name

    def register(self, key: str | int) -> Register:
        """A register by name (or alias, case and dashes ignored) or by address."""
        reg = self._by_name.get(key) if isinstance(key, str) else None
        if reg is not None:
            return reg
        if isinstance(key, int) or key.strip().isdigit():
            reg = self._by_address.get(int(key))
            if reg is None:
                raise RegisterError(f"{self.label} has no register at address {int(key)}",
                                    f"the {self.label} control table gives every register's address")
            return reg
        name = key.strip().lower().replace("-", "_").replace(" ", "_")
        try:
            return self._by_name[name]
        except KeyError:
            close = [r.name for r in self.registers if name in r.name or r.name in name] or difflib.get_close_matches(
                name, list(self._by_name), n=3, cutoff=0.6)
            hint = f"did you mean {', '.join(close[:3])}?" if close else f"the {self.label} control table names them"
            raise RegisterError(f"{self.label} has no register named {key!r}", hint) from None

    def at(self, address: int) -> Register | None:
        """The register starting at ``address`` (None inside a register or in a gap)."""
        return self._by_address.get(address)

    def span(self, names: Iterable[str]) -> tuple[int, int]:
        """(address, length) of the smallest block holding every named register."""
        regs = [self.register(n) for n in names]
        start = min(r.address for r in regs)
        return start, max(r.end for r in regs) - start

    def baud_code(self, baud: int) -> int:
        """The baud-rate register value for ``baud`` bits per second (within the UART's 3 %)."""
        code = min(self.baud_codes, key=lambda c: abs(self.baud_codes[c] - baud))
        if same_baud(self.baud_codes[code], baud):
            return code
        near = sorted(sorted(self.baud_codes.values(), key=lambda b: abs(b - baud))[:3])
        raise RegisterError(f"{self.label} cannot run at {baud} baud",
                            f"choose one of its rates, e.g. {', '.join(map(str, near))}")

    def baud_of(self, code: int) -> int | None:
        return self.baud_codes.get(code)

    @property
    def effort_per_unit(self) -> float:
        """N m per raw unit of the effort register (load fraction or current)."""
        reg = self.register("present_load") if self.has("present_load") else self.register("present_current")
        if reg.unit == "A":
            return reg.scale * self.stall_torque / self.stall_current
        return reg.scale * self.stall_torque

    @property
    def effort_register(self) -> Register:
        return self.register("present_current") if self.has("present_current") else self.register("present_load")


# --- protocol 1.0 ---------------------------------------------------------------------------------

R, RW = "R", "RW"
TEMP = dict(unit="degC")
VOLT = dict(unit="V", scale=0.1)
DELAY = dict(unit="s", scale=2e-6)
LOAD1 = dict(unit="fraction", scale=1 / 1023, encoding="sign10")


def _pos(ticks: int, degrees: float) -> dict:
    """Position conversion: ``ticks`` values over ``degrees``, centred."""
    return dict(unit="rad", scale=math.radians(degrees) / ticks, offset=ticks / 2)


def _ax_rows(ticks: int, degrees: float, rpm_unit: float) -> list[Register]:
    """The protocol 1.0 table shared by AX and MX (1.0) servos."""
    pos = _pos(ticks, degrees)
    top = ticks - 1
    return [
        Register("model_number", 0, 2, R, True),
        Register("firmware_version", 2, 1, R, True),
        Register("id", 3, 1, RW, True, hi=253),
        Register("baud_rate", 4, 1, RW, True, hi=254),
        Register("return_delay_time", 5, 1, RW, True, hi=254, **DELAY),
        Register("cw_angle_limit", 6, 2, RW, True, hi=top, aliases=("min_position_limit",), **pos),
        Register("ccw_angle_limit", 8, 2, RW, True, hi=top, aliases=("max_position_limit",), **pos),
        Register("temperature_limit", 11, 1, RW, True, hi=99, **TEMP),
        Register("min_voltage_limit", 12, 1, RW, True, lo=50, hi=250, **VOLT),
        Register("max_voltage_limit", 13, 1, RW, True, lo=50, hi=250, **VOLT),
        Register("max_torque", 14, 2, RW, True, hi=1023, unit="fraction", scale=1 / 1023),
        Register("status_return_level", 16, 1, RW, True, hi=2),
        Register("alarm_led", 17, 1, RW, True, hi=127),
        Register("shutdown", 18, 1, RW, True, hi=127, aliases=("alarm_shutdown",)),
        Register("torque_enable", 24, 1, RW, hi=1),
        Register("led", 25, 1, RW, hi=1),
        Register("goal_position", 30, 2, RW, hi=top, **pos),
        Register("moving_speed", 32, 2, RW, hi=1023, unit="rad/s", scale=rpm_unit * RPM,
                 aliases=("profile_velocity",)),
        Register("torque_limit", 34, 2, RW, hi=1023, unit="fraction", scale=1 / 1023),
        Register("present_position", 36, 2, R, hi=top, **pos),
        Register("present_speed", 38, 2, R, encoding="sign10", unit="rad/s", scale=rpm_unit * RPM,
                 aliases=("present_velocity",)),
        Register("present_load", 40, 2, R, **LOAD1),
        Register("present_voltage", 42, 1, R, aliases=("present_input_voltage",), **VOLT),
        Register("present_temperature", 43, 1, R, **TEMP),
        Register("registered", 44, 1, R, aliases=("registered_instruction",)),
        Register("moving", 46, 1, R),
        Register("lock", 47, 1, RW, hi=1),
        Register("punch", 48, 2, RW, hi=1023),
    ]


_AX_COMPLIANCE = [
    Register("cw_compliance_margin", 26, 1, RW),
    Register("ccw_compliance_margin", 27, 1, RW),
    Register("cw_compliance_slope", 28, 1, RW),
    Register("ccw_compliance_slope", 29, 1, RW),
]
_MX1_EXTRA = [
    Register("multi_turn_offset", 20, 2, RW, True, encoding="signed", lo=-24576, hi=24576),
    Register("resolution_divider", 22, 1, RW, True, lo=1, hi=4),
    Register("d_gain", 26, 1, RW, hi=254, aliases=("position_d_gain",)),
    Register("i_gain", 27, 1, RW, hi=254, aliases=("position_i_gain",)),
    Register("p_gain", 28, 1, RW, hi=254, aliases=("position_p_gain",)),
    Register("goal_acceleration", 73, 1, RW, hi=254),
]
_MX64_1_EXTRA = [Register("current", 68, 2, RW, unit="A", scale=0.0045, offset=2048,
                          aliases=("present_current",))]

_BAUD_1_SPECIAL = {250: 2_250_000, 251: 2_500_000, 252: 3_000_000}
BAUD_CODES_1 = MappingProxyType({c: round(2_000_000 / (c + 1)) for c in range(250)} | _BAUD_1_SPECIAL)
BAUD_CODES_AX = MappingProxyType({c: round(2_000_000 / (c + 1)) for c in range(1, 255)})

_DEFAULTS_1 = dict(id=1, return_delay_time=250, temperature_limit=70, min_voltage_limit=60,
                   max_voltage_limit=140, max_torque=1023, status_return_level=2, alarm_led=36, shutdown=36,
                   torque_limit=1023)

AX_12A = Model(
    "AX-12A", 12, 1.0, tuple(_ax_rows(1024, 300.0, 0.111) + _AX_COMPLIANCE),
    defaults=_DEFAULTS_1 | dict(baud_rate=1, ccw_angle_limit=1023, cw_compliance_margin=1,
                                ccw_compliance_margin=1, cw_compliance_slope=32, ccw_compliance_slope=32,
                                punch=32),
    baud_codes=BAUD_CODES_AX, stall_torque=1.5, stall_current=1.5, firmware=24, no_load_speed=59 * RPM,
)
_MX1_DEFAULTS = _DEFAULTS_1 | dict(baud_rate=34, ccw_angle_limit=4095, temperature_limit=80,
                                   max_voltage_limit=160, resolution_divider=1, p_gain=32, punch=0)
MX_28_1 = Model(
    "MX-28", 29, 1.0, tuple(_ax_rows(4096, 360.0, 0.114) + _MX1_EXTRA), defaults=_MX1_DEFAULTS,
    baud_codes=BAUD_CODES_1, stall_torque=2.5, stall_current=1.4, bulk_read=True, firmware=40,
    no_load_speed=55 * RPM,
)
MX_64_1 = Model(
    "MX-64", 310, 1.0, tuple(_ax_rows(4096, 360.0, 0.114) + _MX1_EXTRA + _MX64_1_EXTRA),
    defaults=_MX1_DEFAULTS | dict(current=2048), baud_codes=BAUD_CODES_1, stall_torque=6.0,
    stall_current=4.1, bulk_read=True, firmware=40, no_load_speed=63 * RPM,
)

# --- protocol 2.0 ---------------------------------------------------------------------------------

POS2 = _pos(4096, 360.0)
VEL2 = dict(unit="rad/s", scale=0.229 * RPM)


def _speed(top: int) -> list[Register]:
    """Velocity limit and goal velocity of a table whose velocity limit goes up to ``top`` (0.229 rpm units)."""
    return [Register("velocity_limit", 44, 4, RW, True, hi=top, **VEL2),
            Register("goal_velocity", 104, 4, RW, encoding="signed", lo=-top, hi=top, **VEL2)]


def _current(unit_a: float) -> Register:
    return Register("present_current", 126, 2, R, encoding="signed", unit="A", scale=unit_a)


def _amps(unit_a: float, top: int) -> list[Register]:
    """Current sensing and control in ``unit_a`` amperes per unit, limited to ``top`` units."""
    amps = dict(unit="A", scale=unit_a)
    return [_current(unit_a), Register("current_limit", 38, 2, RW, True, hi=top, **amps),
            Register("goal_current", 102, 2, RW, encoding="signed", lo=-top, hi=top, **amps)]


def _volts(lo: int, hi: int) -> list[Register]:
    return [Register("max_voltage_limit", 32, 2, RW, True, lo=lo, hi=hi, **VOLT),
            Register("min_voltage_limit", 34, 2, RW, True, lo=lo, hi=hi, **VOLT)]


def _x_rows(effort: list[Register], velocity_top: int) -> list[Register]:
    """The protocol 2.0 table shared by X series and MX (2.0) servos (``effort``: load, or current control)."""
    return [
        Register("model_number", 0, 2, R, True),
        Register("model_information", 2, 4, R, True),
        Register("firmware_version", 6, 1, R, True),
        Register("id", 7, 1, RW, True, hi=252),
        Register("baud_rate", 8, 1, RW, True, hi=7),
        Register("return_delay_time", 9, 1, RW, True, hi=254, **DELAY),
        Register("drive_mode", 10, 1, RW, True, hi=13),
        Register("operating_mode", 11, 1, RW, True, hi=16),
        Register("secondary_id", 12, 1, RW, True),
        Register("protocol_type", 13, 1, RW, True, lo=1, hi=2),
        Register("homing_offset", 20, 4, RW, True, encoding="signed", lo=-1_044_479, hi=1_044_479,
                 unit="rad", scale=POS2["scale"]),
        Register("moving_threshold", 24, 4, RW, True, hi=1023, **VEL2),
        Register("temperature_limit", 31, 1, RW, True, hi=100, **TEMP),
        *_volts(60, 160),
        Register("pwm_limit", 36, 2, RW, True, hi=885, unit="fraction", scale=1 / 885),
        Register("max_position_limit", 48, 4, RW, True, hi=4095, **POS2),
        Register("min_position_limit", 52, 4, RW, True, hi=4095, **POS2),
        Register("shutdown", 63, 1, RW, True),
        Register("torque_enable", 64, 1, RW, hi=1),
        Register("led", 65, 1, RW, hi=1),
        Register("status_return_level", 68, 1, RW, hi=2),
        Register("registered_instruction", 69, 1, R, aliases=("registered",)),
        Register("hardware_error_status", 70, 1, R),
        Register("velocity_i_gain", 76, 2, RW, hi=16383),
        Register("velocity_p_gain", 78, 2, RW, hi=16383),
        Register("position_d_gain", 80, 2, RW, hi=16383, aliases=("d_gain",)),
        Register("position_i_gain", 82, 2, RW, hi=16383, aliases=("i_gain",)),
        Register("position_p_gain", 84, 2, RW, hi=16383, aliases=("p_gain",)),
        Register("feedforward_2nd_gain", 88, 2, RW, hi=16383),
        Register("feedforward_1st_gain", 90, 2, RW, hi=16383),
        Register("bus_watchdog", 98, 1, RW, encoding="signed", lo=0, hi=127, unit="s", scale=0.02),
        Register("goal_pwm", 100, 2, RW, encoding="signed", lo=-885, hi=885, unit="fraction", scale=1 / 885),
        Register("profile_acceleration", 108, 4, RW, hi=32767, unit="rad/s^2", scale=214.577 * RPM / 60),
        Register("profile_velocity", 112, 4, RW, hi=32767, **VEL2),
        Register("goal_position", 116, 4, RW, encoding="signed", lo=-1_048_575, hi=1_048_575, **POS2),
        Register("realtime_tick", 120, 2, R, unit="s", scale=0.001),
        Register("moving", 122, 1, R),
        Register("moving_status", 123, 1, R),
        Register("present_pwm", 124, 2, R, encoding="signed", unit="fraction", scale=1 / 885),
        Register("present_velocity", 128, 4, R, encoding="signed", **VEL2),
        Register("present_position", 132, 4, R, encoding="signed", **POS2),
        Register("velocity_trajectory", 136, 4, R, encoding="signed", **VEL2),
        Register("position_trajectory", 140, 4, R, encoding="signed", **POS2),
        Register("present_input_voltage", 144, 2, R, aliases=("present_voltage",), **VOLT),
        Register("present_temperature", 146, 1, R, **TEMP),
        *_speed(velocity_top),
        *effort,
    ]


_LOAD2 = [Register("present_load", 126, 2, R, encoding="signed", unit="fraction", scale=0.001)]

BAUD_CODES_2 = MappingProxyType({0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000,
                                 6: 4_000_000, 7: 4_500_000})
BAUD_CODES_4M = MappingProxyType({c: b for c, b in BAUD_CODES_2.items() if b <= 4_000_000})
_DEFAULTS_2 = dict(id=1, baud_rate=1, return_delay_time=250, operating_mode=3, secondary_id=255, protocol_type=2,
                   moving_threshold=10, temperature_limit=80, max_voltage_limit=160, min_voltage_limit=95,
                   pwm_limit=885, max_position_limit=4095, min_position_limit=0, shutdown=52,
                   status_return_level=2, velocity_i_gain=1920, velocity_p_gain=100, position_p_gain=800)

XM430_W350 = Model(
    "XM430-W350", 1020, 2.0, tuple(_x_rows(_amps(0.00269, 1193), 800)),
    defaults=_DEFAULTS_2 | dict(current_limit=1193, velocity_limit=200),
    baud_codes=BAUD_CODES_2, stall_torque=4.1, stall_current=2.3, fast_read=True, bulk_read=True, firmware=48,
    no_load_speed=46 * RPM,
)
XL430_W250 = Model(
    "XL430-W250", 1060, 2.0, tuple(_x_rows(_LOAD2, 1060)),
    defaults=_DEFAULTS_2 | dict(temperature_limit=72, max_voltage_limit=140, min_voltage_limit=60,
                                velocity_limit=265),
    baud_codes=BAUD_CODES_2, stall_torque=1.5, stall_current=1.4, fast_read=True, bulk_read=True, firmware=48,
    no_load_speed=61 * RPM,
)
MX_28_2 = Model(
    "MX-28", 30, 2.0, tuple(_x_rows(_LOAD2, 920)),
    defaults=_DEFAULTS_2 | dict(velocity_limit=230, position_p_gain=850),
    baud_codes=BAUD_CODES_2, stall_torque=2.5, stall_current=1.4, fast_read=True, bulk_read=True, firmware=46,
    no_load_speed=55 * RPM,
)
MX_64_2 = Model(
    "MX-64", 311, 2.0, tuple(_x_rows(_amps(0.00336, 1941), 1140)),
    defaults=_DEFAULTS_2 | dict(velocity_limit=285, current_limit=1941, position_p_gain=850),
    baud_codes=BAUD_CODES_2, stall_torque=6.0, stall_current=4.1, fast_read=True, bulk_read=True, firmware=46,
    no_load_speed=63 * RPM,
)


def derive(base: Model, name: str, number: int, registers: Iterable[Register] = (), remove: Iterable[str] = (),
           defaults: Mapping[str, int] | None = None, **changes: object) -> Model:
    """A model sharing ``base``'s table: ``registers`` replace the base's of the same name or are added,
    ``remove`` drops registers (and their defaults), ``defaults`` and the other fields (``changes``) override.

    Most servos of a series differ from a sibling in a few rows only: this keeps each model to its differences.
    """
    replaced = {r.name: r for r in registers}
    gone = {base.register(n).name for n in remove}
    rows = [replaced.pop(r.name, r) for r in base.registers if r.name not in gone] + list(replaced.values())
    kept = {k: v for k, v in base.defaults.items() if k not in gone}
    return dataclasses.replace(base, name=name, number=number, registers=tuple(rows),
                               defaults=kept | dict(defaults or {}), base=base.name, **changes)  # type: ignore[arg-type]


_STARTUP = Register("startup_configuration", 60, 1, RW, True, hi=3)
_BACKUP = Register("backup_ready", 147, 1, R)
_EXTERNAL_PORTS = [Register(f"external_port_mode_{i}", 55 + i, 1, RW, True, hi=3) for i in (1, 2, 3)] + [
    Register(f"external_port_data_{i}", 150 + 2 * i, 2, RW) for i in (1, 2, 3)]
_EXTERNAL_DEFAULTS = {f"external_port_mode_{i}": 3 for i in (1, 2, 3)}


def _xl330(name: str, number: int, velocity_limit: int, gains: Mapping[str, int], stall_torque: float,
           no_load_rpm: float) -> Model:
    """XL330: 5 V servos, current in 1 mA units, 4 Mbps at most, a PWM slope register."""
    return derive(
        XM430_W350, name, number,
        [*_amps(0.001, 1750), *_speed(2047), *_volts(31, 70), _STARTUP, _BACKUP,
         Register("baud_rate", 8, 1, RW, True, hi=6), Register("drive_mode", 10, 1, RW, True, hi=5),
         Register("protocol_type", 13, 1, RW, True, lo=2, hi=22),
         Register("pwm_slope", 62, 1, RW, True, lo=1, hi=255, unit="V/s", scale=1.977)],
        defaults=dict(temperature_limit=70, max_voltage_limit=70, min_voltage_limit=35, current_limit=1750,
                      velocity_limit=velocity_limit, pwm_slope=140, shutdown=53) | dict(gains),
        baud_codes=BAUD_CODES_4M, stall_torque=stall_torque, stall_current=1.47, voltage=5.0,
        no_load_speed=no_load_rpm * RPM)


XL330_M077 = _xl330("XL330-M077", 1190, 1620, dict(velocity_i_gain=400, velocity_p_gain=40, position_i_gain=400,
                                                   position_p_gain=400), 0.215, 383)
XL330_M288 = _xl330("XL330-M288", 1200, 445, dict(velocity_i_gain=1600, velocity_p_gain=180, position_p_gain=400),
                    0.52, 103)


def _xc430(name: str, number: int, velocity_limit: int, drive_top: int, moving_threshold: int, p_gain: int,
           stall_torque: float, no_load_rpm: float) -> Model:
    """XC430-W: an XL430-W250 table (load, no current control) with a 12 V motor and a startup register."""
    return derive(
        XL430_W250, name, number,
        [*_speed(1023), _STARTUP, _BACKUP, Register("drive_mode", 10, 1, RW, True, hi=drive_top)],
        defaults=dict(moving_threshold=moving_threshold, temperature_limit=80, max_voltage_limit=160,
                      min_voltage_limit=60, velocity_limit=velocity_limit, position_p_gain=p_gain),
        stall_torque=stall_torque, stall_current=1.4, no_load_speed=no_load_rpm * RPM)


XC430_W150 = _xc430("XC430-W150", 1070, 460, 5, 20, 460, 1.6, 106)
XC430_W240 = _xc430("XC430-W240", 1080, 306, 13, 10, 700, 1.9, 70)

XM540_W150 = derive(
    XM430_W350, "XM540-W150", 1130, [*_amps(0.00269, 2047), *_speed(1023), *_EXTERNAL_PORTS,
                                     Register("drive_mode", 10, 1, RW, True, hi=2)],
    defaults=dict(current_limit=2047, velocity_limit=230) | _EXTERNAL_DEFAULTS,
    stall_torque=7.3, stall_current=4.4, no_load_speed=53 * RPM)
XM540_W270 = derive(
    XM430_W350, "XM540-W270", 1120, [*_amps(0.00269, 2047), *_speed(1023), *_EXTERNAL_PORTS, _STARTUP, _BACKUP,
                                     Register("drive_mode", 10, 1, RW, True, hi=5)],
    defaults=dict(current_limit=2047, velocity_limit=128) | _EXTERNAL_DEFAULTS,
    stall_torque=10.6, stall_current=4.4, no_load_speed=30 * RPM)
XH430_W350 = derive(
    XM430_W350, "XH430-W350", 1000, [*_amps(0.00269, 648), *_speed(1023), _STARTUP, _BACKUP,
                                     Register("drive_mode", 10, 1, RW, True, hi=5)],
    defaults=dict(current_limit=648, velocity_limit=130, position_p_gain=900),
    stall_torque=3.4, stall_current=1.3, no_load_speed=30 * RPM)
X2XL430_W250 = derive(
    XL430_W250, "2XL430-W250", 1090, [*_speed(1023), *_volts(60, 140), _STARTUP, _BACKUP,
                                      Register("drive_mode", 10, 1, RW, True, hi=5)],
    defaults=dict(velocity_limit=250, velocity_i_gain=1800, position_d_gain=2000, position_p_gain=640),
    axes=2, no_load_speed=61 * RPM)

ALL_MODELS: tuple[Model, ...] = (AX_12A, MX_28_1, MX_64_1, MX_28_2, MX_64_2, XM430_W350, XL430_W250, XL330_M077,
                                 XL330_M288, XC430_W150, XC430_W240, XM540_W150, XM540_W270, XH430_W350,
                                 X2XL430_W250)


class Catalogue:
    """The models a bus can meet: by name and protocol (the firmware), and by the number a PING reports.

    ``SHIPPED`` holds this module's models; ``SHIPPED.with_models(description.models)`` adds a robot's own.
    Two models may not share a name on one protocol, nor a model number: a PING could not tell them apart.
    """

    def __init__(self, models: Iterable[Model]):
        self.models = tuple(models)
        names: dict[str, dict[float, Model]] = {}
        numbers: dict[int, Model] = {}
        for m in self.models:
            variants = names.setdefault(m.name, {})
            if m.protocol in variants:
                raise RegisterError(f"two models are called {m.name} on protocol {m.protocol:.1f}",
                                    f"give the new one another name than {m.name}")
            variants[m.protocol] = m
            other = numbers.setdefault(m.number, m)
            if other is not m:
                raise RegisterError(f"{m.name} and {other.name} both report model number {m.number}",
                                    f"a PING could not tell them apart: give {m.name} the number its servos report")
        self.names: Mapping[str, Mapping[float, Model]] = MappingProxyType(
            {k: MappingProxyType(v) for k, v in names.items()})
        self._numbers = numbers

    def with_models(self, models: Iterable[Model]) -> Catalogue:
        """This catalogue and ``models`` (itself when there are none)."""
        models = tuple(models)
        return Catalogue(self.models + models) if models else self

    def find(self, name: str, protocol: float = 2.0) -> Model:
        """The model called ``name`` (``"MX-28"``, ``"XM430-W350"``) with its firmware for ``protocol``."""
        key = name.strip().upper()
        for known, variants in self.names.items():
            if known.upper() == key:
                if float(protocol) in variants:
                    return variants[float(protocol)]
                speaks = " or ".join(f"{p:.1f}" for p in variants)
                raise RegisterError(f"{known} speaks protocol {speaks} only, not {float(protocol):.1f}",
                                    f"use protocol {speaks} for it")
        close = difflib.get_close_matches(key, [k.upper() for k in self.names], n=1, cutoff=0.6)
        hint = f"did you mean {next(k for k in self.names if k.upper() == close[0])}?" if close else \
            f"known models: {', '.join(self.names)}; a robot description can register others ([[models]])"
        raise RegisterError(f"unknown servo model {name!r}", hint)

    def by_number(self, number: int) -> Model | None:
        """The model a PING reply's model number names (None when unknown)."""
        return self._numbers.get(number)


SHIPPED = Catalogue(ALL_MODELS)
#: Model name -> protocol -> model (the protocol chooses the firmware variant).
MODELS: Mapping[str, Mapping[float, Model]] = SHIPPED.names


def find_model(name: str, protocol: float = 2.0) -> Model:
    """A shipped model by name, with its firmware for ``protocol`` (``Catalogue.find``)."""
    return SHIPPED.find(name, protocol)


def model_by_number(number: int) -> Model | None:
    """The shipped model a PING reply's model number names (None when unknown)."""
    return SHIPPED.by_number(number)
