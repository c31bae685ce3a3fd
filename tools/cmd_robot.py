"""``adapt robot``: check a robot's servos against its description, or print a description.

``check`` pings every servo the description expects and reads its settings: model, position limits
against the joint limits, operating mode, latched hardware errors, status return level, return delay,
and the USB latency timer of the port. Servos that do not answer are looked for on the other protocol.
Each problem comes with its fix. Exit code 0 when nothing is wrong (warnings allowed), 1 when something is.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import Any

from hal.description import RobotDescription
from hal.dynamixel.port import DynamixelPort
from hal.dynamixel.tables import Model, RegisterError, find_model
from hal.dynamixel.transport import SerialTransport, latency_fix
from hal.errors import CommunicationError, ConfigurationError, HardwareError
from tools.common import Result, add_command, add_group, robot_description, table

POSITION_MODES = {3: "position", 4: "extended position", 5: "current-based position"}
EPS = 1e-3  # rad: one tick is 1.5e-3


def register(sub: argparse._SubParsersAction) -> None:
    group = add_group(sub, "robot", "check a robot's servos against its description, or show a description")
    p = add_command(group, "check", "every expected servo present, right model, sane limits; problems with fixes",
                    cmd_check, description=__doc__)
    p.add_argument("description", metavar="ROBOT.toml", help="robot description (or hexapod, arm)")
    p.add_argument("--port", default=None, metavar="PORT", help="override the description's bus.port")
    p.add_argument("--protocol", type=float, choices=(1.0, 2.0), default=None,
                   help="override the description's bus.protocol")
    p = add_command(group, "show", "print a validated robot description", cmd_show)
    p.add_argument("description", metavar="ROBOT.toml|hexapod|arm")


def cmd_show(args: argparse.Namespace) -> Result:
    d = robot_description(args.description)
    return Result({"source": d.source, "description": dataclasses.asdict(d)}, d.to_toml().rstrip())


class _Report:
    def __init__(self) -> None:
        self.problems: list[dict[str, Any]] = []

    def add(self, severity: str, joint: str | None, servo_id: int | None, problem: str, fix: str) -> None:
        self.problems.append({"severity": severity, "joint": joint, "id": servo_id, "problem": problem, "fix": fix})

    @property
    def errors(self) -> int:
        return sum(p["severity"] == "error" for p in self.problems)


def cmd_check(args: argparse.Namespace) -> Result:
    d = robot_description(args.description)
    if d.bus.type != "dynamixel":
        raise ConfigurationError(d.source, "bus.type", d.bus.type, '"dynamixel" (this check talks to Dynamixel servos)')
    path = args.port or d.bus.port
    if not path:
        raise ConfigurationError(d.source, "bus.port", None, "a serial port", "set bus.port or pass --port")
    if args.protocol is not None:
        d = dataclasses.replace(d, bus=dataclasses.replace(d.bus, protocol=float(args.protocol)))
    transport = SerialTransport(path, d.bus.baud, warn_latency=False)
    report = _Report()
    missing: list[tuple[int, str]] = []
    with DynamixelPort(transport, d.bus.protocol, retries=d.bus.retries) as port:
        rows = [_check_joint(port, d, i, report, path, missing) for i in range(len(d.joints))]
        if missing:
            again = f"adapt robot check {args.description}" + (f" --port {args.port}" if args.port else "")
            _report_missing(port, d, missing, report, path, again, len(missing) == len(rows))
    latency = transport.latency_timer_ms
    if latency is not None and latency > 1:
        report.add("warning", None, None, f"USB latency timer of {path} is {latency} ms: every reply waits that long",
                   f"`{latency_fix(path)}`")
    present = sum(r["found"] is not None for r in rows)
    doc = {"robot": d.name, "source": d.source, "port": path, "baud": d.bus.baud, "protocol": d.bus.protocol,
           "latency_timer_ms": latency, "servos": rows, "problems": report.problems, "ok": report.errors == 0}
    lines = [f"{d.name} ({d.source}) on {path}, {d.bus.baud} baud, protocol {d.bus.protocol:.1f}, "
             f"USB latency timer: {'n/a (not a USB serial adapter)' if latency is None else f'{latency} ms'}",
             table(["joint", "id", "expected", "found", "firmware", "return delay us", "mode", "errors"],
                   [[r["joint"], r["id"], r["expected"], r["found"] or "MISSING", r["firmware"] or "-",
                     "-" if r["return_delay_us"] is None else r["return_delay_us"], r["mode"] or "-",
                     ",".join(r["hardware_errors"]) or "-"] for r in rows])]
    for p in report.problems:
        who = f"{p['joint']} (id {p['id']})" if p["joint"] else "port"
        lines.append(f"{p['severity']}: {who}: {p['problem']}\n    fix: {p['fix']}")
    lines.append(f"{present}/{len(rows)} servos present, {report.errors} error(s), "
                 f"{len(report.problems) - report.errors} warning(s)")
    return Result(doc, "\n".join(lines), exit_code=0 if report.errors == 0 else 1)


def _check_joint(port: DynamixelPort, d: RobotDescription, i: int, report: _Report, path: str,
                 missing: list[tuple[int, str]]) -> dict[str, Any]:
    j = d.joints[i]
    row: dict[str, Any] = {"joint": j.name, "id": j.id, "expected": j.model, "found": None, "firmware": None,
                           "return_delay_us": None, "status_return_level": None, "mode": None,
                           "hardware_errors": []}
    servo = f"--port {path} --id {j.id}"
    try:
        expected: Model | None = find_model(j.model, d.bus.protocol)
    except RegisterError as exc:
        report.add("error", j.name, j.id, str(exc), f"fix joints[{i}].model in {d.source}")
        expected = None
    try:
        reply = port.ping(j.id)
    except HardwareError as exc:
        missing.append((i, exc.one_line().split(" (")[0]))
        return row
    row["found"], row["firmware"] = reply.model_name, reply.firmware
    model = reply.model
    if model is None:
        report.add("error", j.name, j.id, f"answers as {reply.model_name}, which has no control table here",
                   f"fit a {j.model}, or add its table to hal/dynamixel/tables.py")
        return row
    if expected is not None and model != expected:
        report.add("error", j.name, j.id, f"is a {model.label}, the description expects a {expected.label}",
                   f"fit a {expected.label}, or set joints[{i}].model = \"{model.name}\" in {d.source}")
    try:
        _check_settings(port, d, i, model, row, report, servo)
    except CommunicationError as exc:
        report.add("error", j.name, j.id, f"answers PING but not READ ({exc})",
                   f"check its status return level: `adapt servo write {servo} status_return_level 2`")
    except HardwareError as exc:
        report.add("error", j.name, j.id, exc.one_line(), "see the fix above")
    return row


def _report_missing(port: DynamixelPort, d: RobotDescription, missing: list[tuple[int, str]], report: _Report,
                    path: str, again: str, all_missing: bool) -> None:
    """The servos that did not answer, each with its fix: the protocol where they answer on the other one
    (or where nothing answers at all), else power, cabling, id and baud. ``again`` is this check's command."""
    other = 1.0 if d.bus.protocol >= 2.0 else 2.0
    probe = DynamixelPort(port.transport, other, retries=d.bus.retries)
    elsewhere = {p.id for p in probe.scan(ids=[d.joints[i].id for i, _ in missing])}
    for i, problem in missing:
        j = d.joints[i]
        if j.id in elsewhere:
            fix = (f"it answers on protocol {other:.1f}, the check used {d.bus.protocol:.1f}: `{again} --protocol "
                   f"{other:g}`, or set bus.protocol = {other:.1f} in {d.source}")
        elif all_missing and not elsewhere:
            fix = (f"nothing answers on {path} at {d.bus.baud} baud, on protocol 1.0 or 2.0: check power and "
                   f"cabling, then look at every baud rate on both protocols (`adapt servo scan --port {path} "
                   "--all-bauds --protocol 1`, and `--protocol 2`)")
        else:
            fix = (f"check its power and cable, and that its id and baud match: `adapt servo scan --port {path} "
                   "--all-bauds`")
        report.add("error", j.name, j.id, problem, fix)


def _check_settings(port: DynamixelPort, d: RobotDescription, i: int, model: Model, row: dict[str, Any],
                    report: _Report, servo: str) -> None:
    j = d.joints[i]

    def read(name: str) -> int:
        return port.read_register(j.id, name, model)

    delay = model.register("return_delay_time")
    row["return_delay_us"] = round(delay.to_si(read(delay.name)) * 1e6)
    if row["return_delay_us"] > 0:
        report.add("warning", j.name, j.id, f"return delay is {row['return_delay_us']} us: every reply waits that long",
                   f"`adapt servo write {servo} return_delay_time 0` (torque off)")
    row["status_return_level"] = read("status_return_level")
    if model.has("operating_mode"):
        mode = read("operating_mode")
        row["mode"] = POSITION_MODES.get(mode, f"mode {mode}")
        if mode not in POSITION_MODES:
            report.add("error", j.name, j.id, f"operating mode {mode} is not position control",
                       f"`adapt servo write {servo} operating_mode 3` (torque off)")
    else:
        row["mode"] = "position"
    row["hardware_errors"] = list(port.hardware_errors(j.id, model))
    if row["hardware_errors"]:
        fix = f"remove the cause, then `adapt servo reboot {servo}`" if model.protocol >= 2.0 else \
            f"remove the cause, then `adapt servo torque {servo} on`"
        report.add("error", j.name, j.id, f"hardware error latched: {', '.join(row['hardware_errors'])}", fix)
    lo_reg, hi_reg = model.register("min_position_limit"), model.register("max_position_limit")
    servo_lo, servo_hi = float(lo_reg.to_si(read(lo_reg.name))), float(hi_reg.to_si(read(hi_reg.name)))
    travel = (float(lo_reg.to_si(lo_reg.bounds[0])), float(hi_reg.to_si(hi_reg.bounds[1])))
    wanted = sorted(float(j.to_servo(v)) for v in j.limits)
    row["servo_limits"] = [servo_lo, servo_hi]
    if model.protocol < 2.0 and read(lo_reg.name) == 0 and read(hi_reg.name) == 0:
        report.add("error", j.name, j.id, "both angle limits are 0: the servo is in wheel mode",
                   f"`adapt servo write {servo} ccw_angle_limit {hi_reg.bounds[1]}` (torque off)")
    elif wanted[0] < travel[0] - EPS or wanted[1] > travel[1] + EPS:
        report.add("error", j.name, j.id, f"joint limits {_deg(j.limits)} need servo angles {_deg(wanted)}, beyond "
                   f"its travel {_deg(travel)}", f"fix joints[{i}].offset or .limits in {d.source}")
    elif wanted[0] < servo_lo - EPS or wanted[1] > servo_hi + EPS:
        lo_raw, hi_raw = int(lo_reg.from_si(wanted[0])), int(hi_reg.from_si(wanted[1]))
        report.add("error", j.name, j.id, f"joint limits need servo angles {_deg(wanted)}, outside its position "
                   f"limits {_deg((servo_lo, servo_hi))}",
                   f"`adapt servo write {servo} {lo_reg.name} {lo_raw}` and `... {hi_reg.name} {hi_raw}` "
                   f"(torque off), or narrow joints[{i}].limits")


def _deg(pair: Any) -> str:
    a, b = pair
    return f"[{a:+.3f}, {b:+.3f}] rad ({math.degrees(a):+.0f}..{math.degrees(b):+.0f} deg)"
