"""``adapt servo``: bring Dynamixel servos up one register at a time.

Every command talks to one port (``--port``, ``--baud``, ``--protocol``); ``find-port`` says which
port the adapter is. Registers are named as in the control tables (``present_position``,
``return_delay_time``; ROBOTIS names and addresses work too, ``adapt servo read --list --model MODEL``
prints a model's table, no port needed). Values are raw register units unless ``--si`` (rad, rad/s, s,
V, degC, A or a fraction, as the table says). ``--id`` takes one id, a list (``1,3,5``), a range
(``1-18``) or ``all`` (whatever a scan finds). ``--models FILE`` adds the models a robot description (or
a models file) registers. With ``--json``, per-servo results are a list ``servos`` of objects with an
integer ``id``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from hal.description import MAX_BAUD, JointConfig
from hal.dynamixel import ports as serial_ports
from hal.dynamixel.bus import DynamixelBus
from hal.dynamixel.port import DynamixelPort, PingReply, ScanResult
from hal.dynamixel.tables import BAUD_CODES_2, SHIPPED, Catalogue, Model, Register, RegisterError
from hal.dynamixel.user_models import load_models
from hal.errors import AdaptError, ConfigurationError, CorruptPacket, MissingServo
from tools.common import Result, add_command, add_group, integer, real, table

SCAN_BAUDS_2 = tuple(sorted(set(BAUD_CODES_2.values()) - {4_500_000}))
SCAN_BAUDS_1 = (1_000_000, 57_600, 115_200, 2_000_000, 3_000_000, 500_000, 400_000, 250_000, 200_000, 9_600)


def register(sub: argparse._SubParsersAction) -> None:
    group = add_group(sub, "servo", "bring-up of Dynamixel servos: scan, registers, torque, motion, ids, baud")

    p = _cmd(group, "scan", "find the servos on a port: ids, models, firmware", cmd_scan, ids=False)
    p.add_argument("--all-bauds", action="store_true", help="try every baud rate the protocol's servos support")
    p.add_argument("--ids", type=_id_list, default=None, metavar="IDS",
                   help="ids to ping one by one (default: a broadcast PING on 2.0, every id on 1.0)")

    _cmd(group, "ping", "ping servos: model and firmware", cmd_ping)

    p = _cmd(group, "read", "read registers (by name or address) in raw and SI units", cmd_read, offline=True)
    p.add_argument("registers", nargs="*", metavar="REGISTER")
    p.add_argument("--list", action="store_true",
                   help="print the control table of the servo's model (of --model without a port)")

    p = _cmd(group, "write", "write a register (raw value, or SI with --si)", cmd_write)
    p.add_argument("register", metavar="REGISTER")
    p.add_argument("value", metavar="VALUE")
    p.add_argument("--si", action="store_true", help="VALUE is in SI units (rad, rad/s, s, V, degC, A, fraction)")

    p = _cmd(group, "torque", "switch holding torque on or off", cmd_torque)
    p.add_argument("state", choices=("on", "off"))

    p = _cmd(group, "move", "move a servo to a position (rad from its centre) and wait; it holds there, but "
             "Ctrl-C or a lost servo on the way switches torque off", cmd_move)
    p.add_argument("position", type=real(), metavar="POSITION")
    p.add_argument("--deg", action="store_true", help="POSITION is in degrees")
    p.add_argument("--timeout", type=real(above=0.0, high=600.0), default=3.0, metavar="S", help="how long to wait (default 3 s)")
    p.add_argument("--tolerance", type=real(above=0.0, high=6.3), default=0.02, metavar="RAD", help="close enough (default 0.02)")

    _cmd(group, "reboot", "reboot servos (clears latched hardware errors; protocol 2.0)", cmd_reboot)

    p = _cmd(group, "set-id", "give a servo a new id (EEPROM: torque is switched off)", cmd_set_id)
    p.add_argument("new_id", type=integer(0, 252), metavar="NEW_ID")

    p = _cmd(group, "set-baud", "set a servo's baud rate (EEPROM: torque is switched off)", cmd_set_baud)
    p.add_argument("new_baud", type=integer(1, MAX_BAUD), metavar="BAUD")

    p = _cmd(group, "monitor", "a live table of positions, temperatures, loads and errors", cmd_monitor, ids=False)
    p.add_argument("--ids", type=_id_list, default=None, metavar="IDS", help="ids to watch (default: a scan)")
    p.add_argument("--rate", type=real(above=0.0, high=1000.0), default=5.0, metavar="HZ", help="samples per second (default 5)")
    p.add_argument("--count", type=integer(1), default=None, metavar="N",
                   help="stop after N samples (default: Ctrl-C; 1 with --json)")

    p = add_command(group, "find-port", "list serial ports with their USB descriptions; --wait: the one you unplug",
                    cmd_find_port, description=FIND_PORT_HELP)
    p.add_argument("--include", action="append", default=[], metavar="PATH",
                   help="also list this path or glob (pseudo-terminals such as an emulator's --link are not "
                        "listed otherwise); repeatable")
    p.add_argument("--wait", action="store_true", help="ask you to unplug the adapter and name the port that goes")
    p.add_argument("--yes", action="store_true", help="with --wait: no prompt, just watch for the unplug")
    p.add_argument("--timeout", type=real(above=0.0, high=600.0), default=30.0, metavar="S",
                   help="how long --wait watches for the unplug (default 30 s)")


FIND_PORT_HELP = """\
List the serial ports: device, description, USB vendor:product id, serial number, hardware id. With --wait,
list them, ask you to unplug the servo adapter (--yes: no question, just unplug it), and name the port that
disappeared: its stable /dev/serial/by-id link where there is one. Ctrl-C stops the wait."""


def _cmd(group: argparse._SubParsersAction, name: str, help: str, func: Any, ids: bool = True,
         offline: bool = False) -> argparse.ArgumentParser:
    """A servo command: port arguments, and ``--id``/``--model`` (``offline``: neither port nor id required)."""
    p = add_command(group, name, help, func, description=help + "\n\n" + (__doc__ or "").split("\n\n", 1)[1])
    add_port_arguments(p, required=not offline)
    if ids:
        p.add_argument("--id", dest="ids", type=_id_list, required=not offline, default=None, metavar="IDS",
                       help="servo id, list (1,3), range (1-18) or all")
        p.add_argument("--model", default=None, metavar="MODEL",
                       help="the servo's model (default: what it reports), e.g. MX-28")
    return p


def add_port_arguments(p: argparse.ArgumentParser, required: bool = True) -> None:
    p.add_argument("--port", required=required, metavar="PORT", help="serial port, e.g. /dev/ttyUSB0")
    p.add_argument("--baud", type=integer(1, MAX_BAUD), default=1_000_000, metavar="B", help="baud rate (default 1000000)")
    p.add_argument("--protocol", type=float, choices=(1.0, 2.0), default=2.0, help="protocol (default 2)")
    p.add_argument("--models", default=None, metavar="FILE",
                   help="also know the models this robot description or models file registers")


def _catalogue(args: argparse.Namespace) -> Catalogue:
    """The shipped models, and those ``--models`` names."""
    if not getattr(args, "models", None):
        return SHIPPED
    try:
        return SHIPPED.with_models(load_models(args.models))
    except RegisterError as exc:
        raise AdaptError(f"--models {args.models}: {exc}", exc.hint) from None


def _id_list(text: str) -> list[int] | None:
    """``5``, ``1,3``, ``1-18`` or ``all`` (None: scan)."""
    if text.strip().lower() == "all":
        return None
    out: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                a, b = (int(v) for v in part.split("-", 1))
                out.extend(range(a, b + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an id, a list like 1,3 or a range like 1-18") from None
    if not out or any(not 0 <= i <= 253 for i in out):
        raise argparse.ArgumentTypeError(f"ids must be within 0..253, got {text!r}")
    return out


@contextmanager
def open_port(args: argparse.Namespace, baud: int | None = None) -> Iterator[tuple[DynamixelPort, list[str]]]:
    """The port of the arguments, with warnings (USB latency timer) collected as one-line messages."""
    catalogue = _catalogue(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        port = DynamixelPort.open(args.port, baud or args.baud, args.protocol, catalogue=catalogue)
    notes = [str(w.message) for w in caught]
    for note in notes:
        if not getattr(args, "json", False):
            print(f"warning: {note}", file=sys.stderr)
    try:
        yield port, notes
    finally:
        port.close()


def _ids(port: DynamixelPort, ids: list[int] | None) -> list[int]:
    """``ids``, or every servo a scan finds (``all``): refused when the scan may have missed one."""
    if ids is not None:
        return ids
    scan = port.scan()
    if not scan.complete:
        raise CorruptPacket(f"the scan of {port.name} may have missed a servo: {_corruption(scan)}",
                            "check cabling and termination or lower the baud rate, or name the ids with --id")
    if not scan:
        raise MissingServo(1, port.name, "no servo answered a scan: check power, baud (--baud) and protocol "
                                         "(`adapt servo scan --all-bauds`)")
    return [p.id for p in scan]


def _corruption(scan: ScanResult) -> str:
    """What a scan saw go wrong, for one line."""
    unresolved = f"; ids {', '.join(map(str, scan.unresolved))} never gave a valid reply in time" \
        if scan.unresolved else ""
    return f"{scan.corrupt} corrupt or incomplete replies, {scan.rounds} retry round(s){unresolved}"


def _fmt_si(reg: Register, raw: int, model: Model) -> tuple[Any, str]:
    if reg.name == "baud_rate":
        return model.baud_of(raw), "bps"
    if not reg.unit:
        return None, ""
    return round(float(reg.to_si(raw)), 6), reg.unit


# --- commands --------------------------------------------------------------------------------------


def cmd_scan(args: argparse.Namespace) -> Result:
    bauds = ((SCAN_BAUDS_2 if args.protocol >= 2.0 else SCAN_BAUDS_1) if args.all_bauds else (args.baud,))
    found: list[dict[str, Any]] = []
    scans: list[ScanResult] = []
    with open_port(args, bauds[0]) as (port, notes):
        for baud in bauds:
            if baud != port.baud:
                port.set_baud(baud)
            scans.append(port.scan(ids=args.ids))
            found += [_ping_doc(p) | {"baud": baud} for p in scans[-1]]
    total = ScanResult([], sum(r.corrupt for r in scans), sum(r.rounds for r in scans),
                       sorted({i for r in scans for i in r.unresolved}), all(r.complete for r in scans))
    doc = {"port": args.port, "protocol": args.protocol, "bauds": list(bauds), "servos": found, "warnings": notes,
           "corrupt_replies": total.corrupt, "retry_rounds": total.rounds, "unresolved": list(total.unresolved),
           "complete": total.complete}
    if not found and total.complete:
        return Result(doc | {"error": "no servo answered"},
                      f"no servo answered on {args.port} at {', '.join(map(str, bauds))} baud, protocol "
                      f"{args.protocol:.1f} (check power and cabling; try --all-bauds or --protocol "
                      f"{1 if args.protocol >= 2.0 else 2})", exit_code=1)
    rows = [[s["id"], s["model"], s["model_number"], s["firmware"], s["baud"]] for s in found]
    text = f"{len(found)} servo(s) on {args.port}, protocol {args.protocol:.1f}\n" + table(
        ["id", "model", "number", "firmware", "baud"], rows)
    if not total.complete:
        return Result(doc | {"error": "corrupt or late replies outlasted the retries: a servo may be missing"},
                      text + f"\na servo may be missing: {_corruption(total)} (check cabling and termination or "
                      "lower the baud rate, then scan again)", exit_code=1)
    if total.corrupt:
        text += f"\nnote: {_corruption(total)}; none left unresolved"
    return Result(doc, text)


def _ping_doc(p: PingReply) -> dict[str, Any]:
    return {"id": p.id, "model": p.model_name, "model_number": p.model_number, "firmware": p.firmware}


def cmd_ping(args: argparse.Namespace) -> Result:
    with open_port(args) as (port, notes):
        replies = []
        for servo_id in _ids(port, args.ids):
            replies.append(_ping_doc(port.ping(servo_id)))
    rows = [[r["id"], r["model"], r["model_number"], r["firmware"]] for r in replies]
    return Result({"port": args.port, "ids": [r["id"] for r in replies], "servos": replies, "warnings": notes},
                  table(["id", "model", "number", "firmware"], rows))


def cmd_read(args: argparse.Namespace) -> Result:
    if args.list and args.model:  # browsing a table needs no servo
        return _table_of(_catalogue(args).find(args.model, args.protocol))
    if args.port is None or args.ids is None:
        missing = " and ".join(o for o, v in (("--port", args.port), ("--id", args.ids)) if v is None)
        raise AdaptError(f"adapt servo read needs {missing}",
                         "name the port and the servo ids, or browse a table offline with --list --model MODEL")
    with open_port(args) as (port, notes):
        ids = _ids(port, args.ids)
        if args.list:
            return _table_of(port.model_of(ids[0], args.model))
        if not args.registers:
            raise ConfigurationError("adapt servo read", "REGISTER", None, "one or more register names or addresses",
                                     "e.g. `present_position present_temperature`, or --list for the table")
        servos = []
        for servo_id in ids:
            model = port.model_of(servo_id, args.model)
            values = []
            for key in args.registers:
                reg = model.register(key)
                raw = port.read_register(servo_id, reg.name, model)
                si, unit = _fmt_si(reg, raw, model)
                values.append({"register": reg.name, "address": reg.address, "raw": raw, "si": si, "unit": unit})
            servos.append({"id": servo_id, "model": model.label, "values": values})
    rows = [[s["id"], v["register"], v["address"], v["raw"], "" if v["si"] is None else v["si"], v["unit"]]
            for s in servos for v in s["values"]]
    return Result({"port": args.port, "ids": ids, "servos": servos, "warnings": notes},
                  table(["id", "register", "address", "raw", "si", "unit"], rows))


def _table_of(model: Model) -> Result:
    regs = [{"name": r.name, "address": r.address, "size": r.size, "access": r.access,
             "area": "EEPROM" if r.eeprom else "RAM", "range": list(r.bounds), "unit": r.unit,
             "default": model.defaults.get(r.name), "aliases": list(r.aliases)} for r in model.registers]
    rows = [[r["address"], r["size"], r["name"], r["access"], r["area"], f"{r['range'][0]}..{r['range'][1]}",
             "" if r["default"] is None else r["default"], r["unit"]] for r in regs]
    facts = {"model": model.label, "number": model.number, "protocol": model.protocol, "base": model.base,
             "axes": model.axes, "voltage": model.voltage, "stall_torque": model.stall_torque,
             "stall_current": model.stall_current, "no_load_speed": round(model.no_load_speed, 4),
             "bauds": sorted(model.baud_codes.values()), "default_baud": model.baud_of(model.defaults.get("baud_rate", -1))}
    head = (f"{model.label} (model number {model.number}{f', table derived from {model.base}' if model.base else ''}"
            f"{f', {model.axes} axes' if model.axes > 1 else ''}): {model.stall_torque:g} N m stall, "
            f"{model.no_load_speed * 60 / (2 * math.pi):.0f} rpm no load at {model.voltage:g} V; factory baud "
            f"{facts['default_baud']}")
    return Result(facts | {"registers": regs},
                  head + "\n" + table(["address", "size", "name", "access", "area", "raw range", "default", "unit"],
                                      rows))


def _parse_value(reg: Register, text: str, si: bool, model: Model) -> int:
    try:
        if si:
            if reg.name == "baud_rate":
                return model.baud_code(int(float(text)))
            if not reg.unit:
                raise RegisterError(f"{reg.name} has no SI unit", "give a raw value without --si")
            value = float(text)
            if not math.isfinite(value):
                raise ValueError(text)
            raw = int(reg.from_si(value))
        else:
            raw = int(text, 0)
    except ValueError:
        kind = "a number" if si else "an integer (raw units; add --si for SI units)"
        raise RegisterError(f"value {text!r} for {reg.name} is not {kind}", "e.g. 2048, or 0.5 --si") from None
    reg.check(raw)
    return raw


def cmd_write(args: argparse.Namespace) -> Result:
    with open_port(args) as (port, notes):
        ids = _ids(port, args.ids)
        plan = []
        for servo_id in ids:  # check every value before writing any
            model = port.model_of(servo_id, args.model)
            reg = model.register(args.register)
            if not reg.writable:
                raise RegisterError(f"{reg.name} is read-only", "choose a writable register (`adapt servo read --list`)")
            plan.append((servo_id, model, reg, _parse_value(reg, args.value, args.si, model)))
        written = []
        for servo_id, model, reg, raw in plan:
            port.write_register(servo_id, reg.name, raw, model)
            si, unit = _fmt_si(reg, raw, model)
            written.append({"id": servo_id, "register": reg.name, "raw": raw, "si": si, "unit": unit})
    text = "\n".join(f"servo {w['id']}: {w['register']} <- {w['raw']}" + (f" ({w['si']} {w['unit']})" if w["unit"]
                     else "") for w in written)
    return Result({"port": args.port, "ids": ids, "servos": written, "warnings": notes}, text)


def cmd_torque(args: argparse.Namespace) -> Result:
    on = args.state == "on"
    with open_port(args) as (port, notes):
        ids = _ids(port, args.ids)
        for servo_id in ids:
            port.write_register(servo_id, "torque_enable", int(on), port.model_of(servo_id, args.model))
    return Result({"port": args.port, "ids": ids, "servos": [{"id": i, "torque": on} for i in ids], "torque": on,
                   "warnings": notes}, f"torque {args.state} on servo(s) {', '.join(map(str, ids))}")


def cmd_move(args: argparse.Namespace) -> Result:
    target = math.radians(args.position) if args.deg else args.position
    with open_port(args) as (port, notes):
        ids = _ids(port, args.ids)
        models = {i: port.model_of(i, args.model) for i in ids}
        goals = {}
        for servo_id, model in models.items():
            reg = model.register("goal_position")
            goals[servo_id] = reg.from_si(target)
            reg.check(goals[servo_id])
        try:
            reached, done = _drive(port, models, goals, target, args)
        except BaseException:  # Ctrl-C, SIGTERM or a servo lost mid-motion: stop pushing, go limp
            _torque_off(port, models)
            raise
    servos = [{"id": i, "position": p, "reached": abs(p - target) <= args.tolerance} for i, p in reached.items()]
    doc = {"port": args.port, "target": target, "ids": list(reached), "servos": servos, "reached": done,
           "warnings": notes}
    text = "\n".join(f"servo {i}: at {p:+.4f} rad ({math.degrees(p):+.1f} deg)" for i, p in reached.items())
    if not done:
        return Result(doc | {"error": "target not reached"},
                      text + f"\nnot within {args.tolerance} rad of {target:+.4f} rad after {args.timeout} s "
                      "(check torque, load, limits and `adapt servo read ... hardware_error_status`)", exit_code=1)
    return Result(doc, text)


def _drive(port: DynamixelPort, models: dict[int, Model], goals: dict[int, int], target: float,
           args: argparse.Namespace) -> tuple[dict[int, float], bool]:
    """Torque on, send the goals, and wait until every servo is within tolerance or the time is up."""
    for servo_id, model in models.items():
        if not port.read_register(servo_id, "torque_enable", model):
            port.write_register(servo_id, "torque_enable", 1, model)
        port.write_register(servo_id, "goal_position", goals[servo_id], model)
    deadline = time.monotonic() + args.timeout
    while True:
        reached = {}
        for servo_id, model in models.items():
            reg = model.register("present_position")
            reached[servo_id] = float(reg.to_si(port.read_register(servo_id, reg.name, model)))
        done = all(abs(p - target) <= args.tolerance for p in reached.values())
        if done or time.monotonic() >= deadline:
            return reached, done
        time.sleep(0.02)


def _torque_off(port: DynamixelPort, models: dict[int, Model]) -> None:
    """Torque off on every servo that answers, saying which; one that does not is named, not retried forever."""
    lost = [servo_id for servo_id, _ in port.torque_off(models.items())]
    limp = [servo_id for servo_id in models if servo_id not in lost]
    if limp:
        print(f"torque off on servo(s) {', '.join(map(str, limp))}", file=sys.stderr)
    if lost:
        print(f"servo(s) {', '.join(map(str, lost))} did not answer: check their torque by hand", file=sys.stderr)


def cmd_reboot(args: argparse.Namespace) -> Result:
    with open_port(args) as (port, notes):
        ids = _ids(port, args.ids)
        for servo_id in ids:
            port.reboot(servo_id)
    return Result({"port": args.port, "ids": ids, "servos": [{"id": i, "rebooted": True} for i in ids],
                   "warnings": notes},
                  f"rebooted servo(s) {', '.join(map(str, ids))} (torque is off)")


def _single(args: argparse.Namespace, port: DynamixelPort) -> int:
    ids = _ids(port, args.ids)
    if len(ids) != 1:
        raise ConfigurationError(f"adapt servo {args.servo_command}", "--id", ",".join(map(str, ids)),
                                 "exactly one servo id", "change one servo at a time")
    return ids[0]


def cmd_set_id(args: argparse.Namespace) -> Result:
    with open_port(args) as (port, notes):
        servo_id = _single(args, port)
        port.change_id(servo_id, args.new_id, port.model_of(servo_id, args.model))
    return Result({"port": args.port, "ids": [args.new_id], "servos": [{"id": args.new_id, "old_id": servo_id}],
                   "warnings": notes},
                  f"servo {servo_id} is now id {args.new_id}")


def cmd_set_baud(args: argparse.Namespace) -> Result:
    with open_port(args) as (port, notes):
        servo_id = _single(args, port)
        model = port.model_of(servo_id, args.model)
        code = model.baud_code(args.new_baud)
        port.write_register(servo_id, "torque_enable", 0, model)
        port.write_register(servo_id, "baud_rate", code, model)
        port.set_baud(args.new_baud)
        time.sleep(0.01)
        port.ping(servo_id)
    return Result({"port": args.port, "ids": [servo_id],
                   "servos": [{"id": servo_id, "baud": args.new_baud, "code": code}], "warnings": notes},
                  f"servo {servo_id} now talks at {args.new_baud} baud (code {code}): use --baud {args.new_baud}")


def cmd_monitor(args: argparse.Namespace) -> Result:
    count = args.count if args.count is not None else (1 if args.json else None)
    if args.rate <= 0:
        raise ConfigurationError("adapt servo monitor", "--rate", args.rate, "a positive rate in Hz")
    samples: list[dict[str, Any]] = []
    with open_port(args) as (port, notes):
        found = port.scan(ids=args.ids) if args.ids is not None else port.scan()
        if not found:
            raise MissingServo(args.ids[0] if args.ids else 1, port.name,
                               "no servo answered: check power, --baud and --protocol (`adapt servo scan --all-bauds`)")
        joints = [JointConfig(f"id{p.id}", p.id, port.model_of(p.id, None).name) for p in found]
        bus = DynamixelBus(port, joints, torque_off_on_close=False, source="adapt servo monitor")
        period, start = 1.0 / args.rate, time.monotonic()
        tty = sys.stdout.isatty() and not args.json
        try:
            while count is None or len(samples) < count:
                state = bus.read_state()
                sample = {"t": round(time.monotonic() - start, 3), "servos": [
                    {"id": j.id, "position": round(float(state.position[k]), 4),
                     "velocity": round(float(state.velocity[k]), 4), "effort": round(float(state.effort[k]), 4),
                     "temperature": float(state.temperature[k]), "errors": list(state.errors[k])}
                    for k, j in enumerate(joints)]}
                samples.append(sample)
                if not args.json:
                    _print_frame(sample, tty)
                time.sleep(max(0.0, start + len(samples) * period - time.monotonic()))
        except KeyboardInterrupt:
            pass
    return Result({"port": args.port, "samples": samples, "warnings": notes}, f"{len(samples)} sample(s)")


def _print_frame(sample: dict[str, Any], tty: bool) -> None:
    rows = [[s["id"], s["position"], s["velocity"], s["effort"], s["temperature"], ",".join(s["errors"]) or "-"]
            for s in sample["servos"]]
    text = table(["id", "position rad", "velocity rad/s", "effort N m", "temp C", "errors"], rows)
    print(("\x1b[H\x1b[2J" if tty else "") + f"t = {sample['t']:.2f} s\n" + text + ("" if tty else "\n"),
          flush=True)


def cmd_find_port(args: argparse.Namespace) -> Result:
    before = serial_ports.list_ports(args.include)
    missing = [p for p in args.include if not any(q.device == p for q in before) and "*" not in p and "?" not in p]
    notes = [f"{p} is not a serial device" for p in missing]
    for note in notes:
        if not args.json:
            print(f"warning: {note}", file=sys.stderr)
    doc: dict[str, Any] = {"ports": [p.doc() for p in before], "warnings": notes}
    if not args.wait:
        return Result(doc, _ports_table(before) if before else "no serial port found (plug the adapter in; "
                      "pseudo-terminals are listed with --include PATH)")
    if not before:
        return Result(doc | {"error": "no serial port to unplug"},
                      "no serial port found: plug the adapter in, then run this again", exit_code=1)
    if not args.json:
        print(_ports_table(before), flush=True)
    if args.yes:
        _say(args, f"unplug the servo adapter now (watching for {args.timeout:g} s; Ctrl-C stops)")
    else:
        try:
            input("unplug the servo adapter, then press Enter ")
        except EOFError:
            raise AdaptError("no answer on standard input",
                             "unplug the adapter and pass --yes, which watches for the unplug without asking") from None
    gone = serial_ports.wait_for_removal(before, lambda: serial_ports.list_ports(args.include), args.timeout)
    doc["gone"] = [p.doc() for p in gone]
    if not gone:
        return Result(doc | {"error": "no port disappeared"},
                      f"no port disappeared within {args.timeout:g} s (is the adapter listed above? try a longer "
                      "--timeout)", exit_code=1)
    port = serial_ports.adapter_name(gone)
    doc["port"] = port.device
    usb = ", ".join(v for v in (port.description, port.vid_pid, port.serial_number and f"serial {port.serial_number}")
                    if v and v != "n/a")
    also = [p.device for p in gone if p.device != port.device]
    return Result(doc, f"the adapter is {port.device}" + (f" ({usb})" if usb else "")
                  + (f", also {', '.join(also)}" if also else "") + f": use --port {port.device}")


def _say(args: argparse.Namespace, text: str) -> None:
    print(text, file=sys.stderr if args.json else sys.stdout, flush=True)


def _ports_table(found: list[serial_ports.PortInfo]) -> str:
    return table(["device", "description", "vid:pid", "serial", "hwid"],
                 [[p.device + (f" -> {p.target}" if p.target else ""), p.description, p.vid_pid or "-",
                   p.serial_number or "-", p.hwid] for p in found])
