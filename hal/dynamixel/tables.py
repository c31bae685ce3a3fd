"""Control tables of the supported Dynamixel models, as data, with their unit conversions and baud codes.

A model is a ``Model``: its number, protocol, registers, physical constants and factory defaults.
Adding a model means adding a ``Model(...)`` built from rows below (most models share a table with
one or two differences); no code changes. ``MODELS["MX-28"][2.0]`` is the MX-28 with its protocol 2.0
firmware, ``find_model("MX-28", 1.0)`` the 1.0 one, ``model_by_number(1020)`` the XM430-W350.

Every register converts between its raw value (the integer the servo stores) and SI units:
``si = (decoded - offset) * scale``, where ``decoded`` undoes the wire encoding (little-endian
unsigned, two's complement, or protocol 1.0's 10-bit magnitude with bit 10 as direction).
Code uses a small shared vocabulary of register names (``goal_position``, ``present_velocity``,
``present_load``, ...); the ROBOTIS name of a register is accepted too (``present_speed``,
``cw_angle_limit``) through its aliases.
"""

from __future__ import annotations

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
    stall_torque: float  # N m at 12 V (datasheet), to turn load and current into torque
    stall_current: float  # A at 12 V
    fast_read: bool = False  # FAST SYNC READ supported
    bulk_read: bool = False
    firmware: int = 0  # the firmware version the emulator reports
    _by_name: Mapping[str, Register] = field(default_factory=dict, repr=False, compare=False)
    _by_address: Mapping[int, Register] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "registers", tuple(sorted(self.registers, key=lambda r: r.address)))
        by_name: dict[str, Register] = {}
        for reg in self.registers:
            for key in (reg.name, *reg.aliases):
                if key in by_name:
                    raise ValueError(f"{self.name}: register name {key!r} used twice")
                by_name[key] = reg
        object.__setattr__(self, "_by_name", MappingProxyType(by_name))
        object.__setattr__(self, "_by_address", MappingProxyType({r.address: r for r in self.registers}))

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
            close = [r.name for r in self.registers if name in r.name or r.name in name]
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
    baud_codes=BAUD_CODES_AX, stall_torque=1.5, stall_current=1.5, firmware=24,
)
_MX1_DEFAULTS = _DEFAULTS_1 | dict(baud_rate=34, ccw_angle_limit=4095, temperature_limit=80,
                                   max_voltage_limit=160, resolution_divider=1, p_gain=32, punch=0)
MX_28_1 = Model(
    "MX-28", 29, 1.0, tuple(_ax_rows(4096, 360.0, 0.114) + _MX1_EXTRA), defaults=_MX1_DEFAULTS,
    baud_codes=BAUD_CODES_1, stall_torque=2.5, stall_current=1.4, bulk_read=True, firmware=40,
)
MX_64_1 = Model(
    "MX-64", 310, 1.0, tuple(_ax_rows(4096, 360.0, 0.114) + _MX1_EXTRA + _MX64_1_EXTRA),
    defaults=_MX1_DEFAULTS | dict(current=2048), baud_codes=BAUD_CODES_1, stall_torque=6.0,
    stall_current=4.1, bulk_read=True, firmware=40,
)

# --- protocol 2.0 ---------------------------------------------------------------------------------

POS2 = _pos(4096, 360.0)
VEL2 = dict(unit="rad/s", scale=0.229 * RPM)


def _x_rows(effort: Register, current_limit: int | None, velocity_limit: int) -> list[Register]:
    """The protocol 2.0 table shared by X series and MX (2.0) servos (current control when limited)."""
    rows = [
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
        Register("max_voltage_limit", 32, 2, RW, True, lo=60, hi=160, **VOLT),
        Register("min_voltage_limit", 34, 2, RW, True, lo=60, hi=160, **VOLT),
        Register("pwm_limit", 36, 2, RW, True, hi=885, unit="fraction", scale=1 / 885),
        Register("velocity_limit", 44, 4, RW, True, hi=velocity_limit * 4, **VEL2),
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
        Register("goal_velocity", 104, 4, RW, encoding="signed", lo=-velocity_limit * 4,
                 hi=velocity_limit * 4, **VEL2),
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
    ]
    rows.append(effort)
    if current_limit is not None:
        amps = dict(unit="A", scale=effort.scale)
        rows.append(Register("current_limit", 38, 2, RW, True, hi=current_limit, **amps))
        rows.append(Register("goal_current", 102, 2, RW, encoding="signed", lo=-current_limit,
                             hi=current_limit, **amps))
    return rows


def _current(unit_a: float) -> Register:
    return Register("present_current", 126, 2, R, encoding="signed", unit="A", scale=unit_a)


_LOAD2 = Register("present_load", 126, 2, R, encoding="signed", unit="fraction", scale=0.001)

BAUD_CODES_2 = MappingProxyType({0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000,
                                 6: 4_000_000, 7: 4_500_000})
_DEFAULTS_2 = dict(id=1, baud_rate=1, return_delay_time=250, operating_mode=3, secondary_id=255, protocol_type=2,
                   moving_threshold=10, temperature_limit=80, max_voltage_limit=160, min_voltage_limit=95,
                   pwm_limit=885, max_position_limit=4095, min_position_limit=0, shutdown=52,
                   status_return_level=2, velocity_i_gain=1920, velocity_p_gain=100, position_p_gain=800)

XM430_W350 = Model(
    "XM430-W350", 1020, 2.0, tuple(_x_rows(_current(0.00269), 1193, 200)),
    defaults=_DEFAULTS_2 | dict(current_limit=1193, velocity_limit=200),
    baud_codes=BAUD_CODES_2, stall_torque=4.1, stall_current=2.3, fast_read=True, bulk_read=True, firmware=48,
)
XL430_W250 = Model(
    "XL430-W250", 1060, 2.0, tuple(_x_rows(_LOAD2, None, 265)),
    defaults=_DEFAULTS_2 | dict(temperature_limit=72, max_voltage_limit=140, min_voltage_limit=60,
                                velocity_limit=265),
    baud_codes=BAUD_CODES_2, stall_torque=1.5, stall_current=1.4, fast_read=True, bulk_read=True, firmware=48,
)
MX_28_2 = Model(
    "MX-28", 30, 2.0, tuple(_x_rows(_LOAD2, None, 230)),
    defaults=_DEFAULTS_2 | dict(velocity_limit=230, position_p_gain=850),
    baud_codes=BAUD_CODES_2, stall_torque=2.5, stall_current=1.4, fast_read=True, bulk_read=True, firmware=46,
)
MX_64_2 = Model(
    "MX-64", 311, 2.0, tuple(_x_rows(_current(0.00336), 1941, 285)),
    defaults=_DEFAULTS_2 | dict(velocity_limit=285, current_limit=1941, position_p_gain=850),
    baud_codes=BAUD_CODES_2, stall_torque=6.0, stall_current=4.1, fast_read=True, bulk_read=True, firmware=46,
)

ALL_MODELS: tuple[Model, ...] = (AX_12A, MX_28_1, MX_64_1, MX_28_2, MX_64_2, XM430_W350, XL430_W250)


def _registry(models: Iterable[Model]) -> Mapping[str, Mapping[float, Model]]:
    out: dict[str, dict[float, Model]] = {}
    for m in models:
        out.setdefault(m.name, {})[m.protocol] = m
    return MappingProxyType({k: MappingProxyType(v) for k, v in out.items()})


#: Model name -> protocol -> model (the protocol chooses the firmware variant).
MODELS: Mapping[str, Mapping[float, Model]] = _registry(ALL_MODELS)
_BY_NUMBER = {m.number: m for m in ALL_MODELS}


def find_model(name: str, protocol: float = 2.0) -> Model:
    """The model called ``name`` (``"MX-28"``, ``"XM430-W350"``) with its firmware for ``protocol``."""
    key = name.strip().upper()
    for known, variants in MODELS.items():
        if known.upper() == key:
            if float(protocol) in variants:
                return variants[float(protocol)]
            speaks = " or ".join(f"{p:.1f}" for p in variants)
            raise RegisterError(f"{known} speaks protocol {speaks} only, not {float(protocol):.1f}",
                                f"use protocol {speaks} for it")
    raise RegisterError(f"unknown servo model {name!r}", f"known models: {', '.join(MODELS)}")


def model_by_number(number: int) -> Model | None:
    """The model a PING reply's model number names (None when unknown)."""
    return _BY_NUMBER.get(number)
