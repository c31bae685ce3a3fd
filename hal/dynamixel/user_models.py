"""A robot's own Dynamixel models, from TOML: a shipped table with the differences of the servo at hand.

Models the project does not ship (a newer servo, a custom firmware) are registered in the robot
description, inline or in a file of their own (``models = "my-servos.toml"`` at the description's top
level, relative to it), and are then known to the bus, the emulator, ``adapt robot check`` and
``adapt servo``. Each ``[[models]]`` table derives from a model's control table (``base``) and names only
what differs::

    [[models]]
    name = "XW430-T200"            # what joints[].model names
    number = 1280                  # what a PING reports
    base = "XM430-W350"            # the table it derives from (a shipped model, or one registered above)
    protocol = 2.0                 # optional: the base's firmware (needed when the base has two)
    stall_torque = 3.0             # N m at `voltage`; also stall_current (A), no_load_speed (rad/s),
    voltage = 12.0                 # V, firmware, axes, fast_read, bulk_read
    remove = ["feedforward_2nd_gain"]
    defaults = { velocity_limit = 77 }

    [models.registers.present_current]    # a base register: only the fields that differ
    scale = 0.001
    [models.registers.external_port_data_1]  # a new one: address and size at least
    address = 152
    size = 2

Register fields: address, size (1, 2 or 4 bytes), access ("R" | "RW"), eeprom, encoding ("unsigned" |
"signed" | "sign10"), lo, hi (raw bounds), unit, scale, offset (``si = (raw - offset) * scale``), aliases.
They are validated like the rest of a description: unknown keys are refused with the nearest known one,
and a table the bus and the emulator could not use (overlapping registers, missing ones) is refused.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hal.description import Reader, parse_description, read_toml
from hal.dynamixel.tables import SHIPPED, Catalogue, Model, Register, RegisterError, derive
from hal.errors import MISSING, ConfigurationError

MODEL_KEYS = ("name", "number", "base", "protocol", "stall_torque", "stall_current", "no_load_speed", "voltage",
              "firmware", "axes", "fast_read", "bulk_read", "registers", "remove", "defaults")
REGISTER_KEYS = ("address", "size", "access", "eeprom", "encoding", "lo", "hi", "unit", "scale", "offset",
                 "aliases")
ENCODINGS = ("unsigned", "signed", "sign10")
_CONSTANTS = {  # key: (kind, lowest, highest), open at the low end
    "stall_torque": (float, 0.0, 1_000.0),
    "stall_current": (float, 0.0, 100.0),
    "voltage": (float, 0.0, 100.0),
}


def load_models(path: str | Path) -> tuple[Model, ...]:
    """The models of a models file (``[[models]]`` tables only), or those a robot description registers."""
    data = read_toml(path)
    if "robot" in data:
        return parse_description(data, str(path), Path(path).parent).models
    r = Reader(str(path))
    r.known(data, ("models",), "the top level of a models file")
    tables = data.get("models")
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise ConfigurationError(r.source, "models", MISSING if tables is None else tables,
                                 "one or more [[models]] tables")
    return parse_models(tables, r)


def parse_models(tables: Sequence[dict[str, Any]], r: Reader, known: Catalogue = SHIPPED) -> tuple[Model, ...]:
    """Validate ``[[models]]`` tables; each may derive from the shipped models or from one above it."""
    models: list[Model] = []
    catalogue = known
    for i, t in enumerate(tables):
        key = f"models[{i}]"
        model = _model(r, t, key, catalogue)
        try:
            catalogue = catalogue.with_models([model])
        except RegisterError as exc:
            field = "number" if "number" in str(exc) else "name"
            raise ConfigurationError(r.source, f"{key}.{field}", t.get(field), f"a model {field} of its own "
                                     f"({exc})", exc.hint) from None
        models.append(model)
    return tuple(models)


def _model(r: Reader, t: dict[str, Any], key: str, catalogue: Catalogue) -> Model:
    r.known(t, MODEL_KEYS, f"[[models]] ({key})")
    name = r.get(t, f"{key}.name", str).strip()
    if not name:
        raise ConfigurationError(r.source, f"{key}.name", t["name"], "a model name")
    number = r.get(t, f"{key}.number", int, within=(0, 65_535))
    base = _base(r, t, key, catalogue)
    changes: dict[str, Any] = {}
    for field, (kind, low, high) in _CONSTANTS.items():
        if field in t:
            changes[field] = r.get(t, f"{key}.{field}", kind, within=(low, high), open_low=True)
    if "no_load_speed" in t:
        changes["no_load_speed"] = r.get(t, f"{key}.no_load_speed", float, within=(0.0, 1_000.0))
    if "firmware" in t:
        changes["firmware"] = r.get(t, f"{key}.firmware", int, within=(0, 255))
    if "axes" in t:
        changes["axes"] = r.get(t, f"{key}.axes", int, within=(1, 8))
    for flag in ("fast_read", "bulk_read"):
        if flag in t:
            changes[flag] = _flag(r, t, f"{key}.{flag}")
    registers = _registers(r, t.get("registers", {}), f"{key}.registers", base)
    remove = _names(r, t.get("remove", []), f"{key}.remove", base)
    try:
        model = derive(base, name, number, registers, remove, **changes)
    except RegisterError as exc:
        raise ConfigurationError(r.source, key, name, f"a control table the bus can use ({exc})", exc.hint) from None
    return dataclasses.replace(model, defaults=model.defaults | _defaults(r, t.get("defaults", {}), f"{key}.defaults",
                                                                          model))


def _base(r: Reader, t: dict[str, Any], key: str, catalogue: Catalogue) -> Model:
    """The model a table derives from, on the protocol it names (or the only one the base speaks)."""
    name = r.get(t, f"{key}.base", str)
    protocol = t.get("protocol")
    if protocol is not None:
        protocol = float(r.choice(t, f"{key}.protocol", (1.0, 2.0)))
    try:
        if protocol is None:
            variants = next((v for k, v in catalogue.names.items() if k.upper() == name.strip().upper()), None)
            if variants is not None and len(variants) > 1:
                raise ConfigurationError(r.source, f"{key}.protocol", MISSING,
                                         f"the protocol of the {name} firmware it derives from ("
                                         f"{' or '.join(f'{p:.1f}' for p in variants)})")
            protocol = next(iter(variants)) if variants else 2.0
        return catalogue.find(name, protocol)
    except RegisterError as exc:
        raise ConfigurationError(r.source, f"{key}.base", name, f"a known model ({exc})", exc.hint) from None


def _registers(r: Reader, value: Any, key: str, base: Model) -> list[Register]:
    if not isinstance(value, dict):
        raise ConfigurationError(r.source, key, value, "a table of register tables ([models.registers.NAME])")
    out = []
    for raw_name, fields in value.items():
        name = raw_name.strip().lower().replace("-", "_").replace(" ", "_")
        where = f"{key}.{raw_name}"
        if not isinstance(fields, dict):
            raise ConfigurationError(r.source, where, fields, "a table of register fields ("
                                     + ", ".join(REGISTER_KEYS) + ")")
        r.known(fields, REGISTER_KEYS, f"[{where}]")
        given = _register_fields(r, fields, where)
        if base.has(name):
            old = base.register(name)
            reg = dataclasses.replace(old, **given)
        else:
            for needed in ("address", "size"):
                if needed not in given:
                    close = difflib.get_close_matches(name, [x.name for x in base.registers], n=1, cutoff=0.6)
                    raise ConfigurationError(
                        r.source, f"{where}.{needed}", MISSING,
                        f"the {needed} of a register {base.name} does not have",
                        f"did you mean {close[0]!r}?" if close else "the e-Manual's control table gives it")
            reg = Register(name, **given)
        _check_bounds(r, reg, where)
        out.append(reg)
    return out


def _register_fields(r: Reader, t: dict[str, Any], where: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if "address" in t:
        out["address"] = r.get(t, f"{where}.address", int, within=(0, 65_535))
    if "size" in t:
        out["size"] = r.choice(t, f"{where}.size", (1, 2, 4))
    if "access" in t:
        out["access"] = r.choice(t, f"{where}.access", ("R", "RW"))
    if "eeprom" in t:
        out["eeprom"] = _flag(r, t, f"{where}.eeprom")
    if "encoding" in t:
        out["encoding"] = r.choice(t, f"{where}.encoding", ENCODINGS)
    for bound in ("lo", "hi"):
        if bound in t:
            out[bound] = r.get(t, f"{where}.{bound}", int)
    if "unit" in t:
        out["unit"] = r.get(t, f"{where}.unit", str)
    if "scale" in t:
        out["scale"] = r.get(t, f"{where}.scale", float)
        if out["scale"] == 0:
            raise ConfigurationError(r.source, f"{where}.scale", t["scale"], "a non-zero number (SI per raw unit)")
    if "offset" in t:
        out["offset"] = r.get(t, f"{where}.offset", float)
    if "aliases" in t:
        aliases = t["aliases"]
        if not isinstance(aliases, list) or not all(isinstance(a, str) and a for a in aliases):
            raise ConfigurationError(r.source, f"{where}.aliases", aliases, "a list of names")
        out["aliases"] = tuple(aliases)
    return out


def _check_bounds(r: Reader, reg: Register, where: str) -> None:
    """``lo``/``hi`` within what the register's size and encoding can hold, and in order."""
    full = dataclasses.replace(reg, lo=None, hi=None).bounds
    lo, hi = reg.bounds
    if not full[0] <= lo <= hi <= full[1]:
        raise ConfigurationError(r.source, f"{where}.lo/hi", [lo, hi],
                                 f"lo <= hi within {full[0]}..{full[1]} ({reg.size} bytes, {reg.encoding})")


def _names(r: Reader, value: Any, key: str, base: Model) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigurationError(r.source, key, value, "a list of register names")
    for name in value:
        if not base.has(name.strip().lower().replace("-", "_")):
            close = difflib.get_close_matches(name, [x.name for x in base.registers], n=1, cutoff=0.6)
            raise ConfigurationError(r.source, key, name, f"a register of {base.name}",
                                     f"did you mean {close[0]!r}?" if close else "remove it")
    return [v.strip().lower().replace("-", "_") for v in value]


def _defaults(r: Reader, value: Any, key: str, model: Model) -> dict[str, int]:
    """Factory values by register name (or alias), raw, within the register's range."""
    if not isinstance(value, dict):
        raise ConfigurationError(r.source, key, value, "a table of register = raw value")
    out = {}
    for name, raw in value.items():
        if not model.has(name):
            close = difflib.get_close_matches(name, [x.name for x in model.registers], n=1, cutoff=0.6)
            raise ConfigurationError(r.source, f"{key}.{name}", raw, f"a register of {model.name}",
                                     f"did you mean {close[0]!r}?" if close else "remove it")
        reg = model.register(name)
        value_ = r.get(value, f"{key}.{name}", int)
        lo, hi = reg.bounds
        if not lo <= value_ <= hi:
            raise ConfigurationError(r.source, f"{key}.{name}", value_, f"a raw value in {lo}..{hi}")
        out[reg.name] = value_
    return out


def _flag(r: Reader, t: dict[str, Any], key: str) -> bool:
    value = t[key.rsplit(".", 1)[-1]]
    if not isinstance(value, bool):
        raise ConfigurationError(r.source, key, value, "true or false")
    return value

