"""``adapt robot``: check a robot's servos against its description, calibrate it by hand, or print a description.

``check`` pings every servo the description expects and reads its settings: model, position limits
against the joint limits, operating mode, latched hardware errors, status return level, return delay,
and the USB latency timer of the port. Servos that do not answer are looked for on the other protocol.
Each problem comes with its fix, one for every group of servos that share it (``ids 1-18``). Exit code 0
when nothing is wrong (warnings allowed), 1 when something is.

``calibrate`` records the robot's calibration by hand (torque off): the neutral pose gives the offsets, a
small positive motion of each joint its sign, a sweep through each joint's range its limits (a margin
inside what was reached). It shows the change to the description and writes it (the old file kept as
``ROBOT.toml.bak``). ``--yes`` asks nothing: each motion gets ``move_time`` seconds (a ``--plan`` file
sets that, ``range_time``, ``margin``, the joints and their order; see ``hal.homing.CalibrationPlan``).
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import math
import sys
from pathlib import Path
from typing import Any

from hal.description import (
    SHIPPED_DIR,
    RobotDescription,
    resolve_description,
    rewrite_joints,
    save_description,
)
from hal.dynamixel.bus import DynamixelBus
from hal.dynamixel.port import DynamixelPort
from hal.dynamixel.tables import SHIPPED, Model, RegisterError
from hal.dynamixel.transport import SerialTransport, latency_fix
from hal.errors import AdaptError, CommunicationError, ConfigurationError, HardwareError
from hal.homing import CalibrationPlan, Step, calibrate, uncalibrated
from hal.interfaces import WallClock
from tools.common import Result, add_command, add_group, id_ranges, real, table

POSITION_MODES = {3: "position", 4: "extended position", 5: "current-based position"}
EPS = 1e-3  # rad: one tick is 1.5e-3


def register(sub: argparse._SubParsersAction) -> None:
    group = add_group(sub, "robot", "check a robot's servos against its description, calibrate it, or show it")
    p = add_command(group, "check", "every expected servo present, right model, sane limits; problems with fixes",
                    cmd_check, description=__doc__)
    p.add_argument("description", metavar="ROBOT.toml", help="robot description (or hexapod, arm)")
    p.add_argument("--port", default=None, metavar="PORT", help="override the description's bus.port")
    p.add_argument("--protocol", type=float, choices=(1.0, 2.0), default=None,
                   help="override the description's bus.protocol")
    p = add_command(group, "show", "print a validated robot description", cmd_show)
    p.add_argument("description", metavar="ROBOT.toml|hexapod|arm")
    p = add_command(group, "calibrate", "record offsets, signs and joint limits by moving the joints by hand",
                    cmd_calibrate, description=__doc__)
    p.add_argument("description", metavar="ROBOT.toml", help="the robot description to calibrate (written back)")
    p.add_argument("--port", default=None, metavar="PORT", help="override the description's bus.port")
    p.add_argument("--yes", action="store_true", help="ask nothing: wait move_time s for each motion, then write")
    p.add_argument("--plan", default=None, metavar="FILE",
                   help="TOML: joints (order), margin, move_time, range_time, rate, samples, min_motion")
    p.add_argument("--margin", type=real(0.0, 1.0), default=None, metavar="RAD",
                   help="limits this far inside the recorded range (default: the plan's, 0.05)")
    p.add_argument("--dry-run", action="store_true", help="show the change, write nothing")


def cmd_show(args: argparse.Namespace) -> Result:
    d = resolve_description(args.description)
    doc = dataclasses.asdict(dataclasses.replace(d, models=(), models_toml=None))
    doc["models"] = d.models_toml if isinstance(d.models_toml, str) else list(d.models_toml or ())
    return Result({"source": d.source, "description": doc}, d.to_toml().rstrip())


class _Report:
    """Problems with their fixes; a fix may name ``{ids}``, so servos with the same problem share one line."""

    def __init__(self) -> None:
        self._found: list[tuple[str, str | None, int | None, str, str]] = []

    def add(self, severity: str, joint: str | None, servo_id: int | None, problem: str, fix: str) -> None:
        self._found.append((severity, joint, servo_id, problem, fix))

    @property
    def problems(self) -> list[dict[str, Any]]:
        """One entry per (severity, problem, fix), listing the joints and ids that have it."""
        groups: dict[tuple[str, str, str], dict[str, Any]] = {}
        for severity, joint, servo_id, problem, fix in self._found:
            g = groups.setdefault((severity, problem, fix), {"severity": severity, "joints": [], "ids": [],
                                                             "problem": problem, "fix": fix})
            if joint is not None:
                g["joints"].append(joint)
            if servo_id is not None:
                g["ids"].append(servo_id)
        for g in groups.values():
            g["fix"] = g["fix"].replace("{ids}", id_ranges(g["ids"]))
        return list(groups.values())

    @property
    def errors(self) -> int:
        return sum(p["severity"] == "error" for p in self.problems)


def cmd_check(args: argparse.Namespace) -> Result:
    d = resolve_description(args.description)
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
    catalogue = SHIPPED.with_models(d.models)
    with DynamixelPort(transport, d.bus.protocol, retries=d.bus.retries, catalogue=catalogue) as port:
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
        who = (f"{p['joints'][0]} (id {p['ids'][0]})" if len(p["ids"]) == 1 else f"ids {id_ranges(p['ids'])}"
               if p["ids"] else "port")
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
    servo = f"--port {path} --id {{ids}}"  # the report fills in every servo that shares the fix
    try:
        expected: Model | None = port.catalogue.find(j.model, d.bus.protocol)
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
                   f"fit a {j.model}, or register its model in {d.source} ([[models]] with number "
                   f"{reply.model_number})")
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
    probe = DynamixelPort(port.transport, other, retries=d.bus.retries, catalogue=port.catalogue)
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


# --- calibrate -------------------------------------------------------------------------------------


class _Person:
    """The user at the keyboard: each motion is done when they press Enter."""

    def __init__(self, stream: Any):
        self.stream = stream

    def confirm(self, step: Step) -> None:
        _ask(f"{step.message}, then press Enter " if step.kind != "range" else
             f"{step.message}: press Enter to start ", self.stream)
        if step.kind == "range":
            self.say(f"recording {step.joint} for {step.seconds:g} s ...")

    def say(self, text: str) -> None:
        print(text, file=self.stream, flush=True)


class _Script(_Person):
    """``--yes``: each motion is announced and given the plan's ``move_time``; nothing is asked."""

    def __init__(self, stream: Any, clock: WallClock, move_time: float):
        super().__init__(stream)
        self.clock, self.move_time = clock, move_time

    def confirm(self, step: Step) -> None:
        if step.kind == "range":
            self.say(f"{step.message}: recording now")
            return
        self.say(f"{step.message} ({self.move_time:g} s)")
        self.clock.sleep(self.move_time)


def _ask(prompt: str, stream: Any) -> str:
    print(prompt, end="", file=stream, flush=True)
    try:
        return input()
    except EOFError:
        raise AdaptError("no answer on standard input",
                         "run it at a terminal, or pass --yes (each motion then gets the plan's move_time)") from None


def cmd_calibrate(args: argparse.Namespace) -> Result:
    d = resolve_description(args.description)
    path = Path(d.source)
    if SHIPPED_DIR.resolve() in path.resolve().parents:
        raise AdaptError(f"{d.source} ships with the package: calibrating writes the description",
                         f"calibrate a copy: `cp {d.source} my-{d.name}.toml`, then "
                         f"`adapt robot calibrate my-{d.name}.toml`")
    if d.bus.type != "dynamixel":
        raise ConfigurationError(d.source, "bus.type", d.bus.type, '"dynamixel" (calibrate reads Dynamixel servos)')
    port = args.port or d.bus.port
    if not port:
        raise ConfigurationError(d.source, "bus.port", None, "a serial port", "set bus.port or pass --port")
    plan = CalibrationPlan.from_toml(args.plan) if args.plan else CalibrationPlan()
    if args.margin is not None:
        plan = dataclasses.replace(plan, margin=args.margin)
    stream = sys.stderr if args.json else sys.stdout
    clock = WallClock()
    prompter = _Script(stream, clock, plan.move_time) if args.yes else _Person(stream)
    bus = DynamixelBus.from_description(uncalibrated(d), port=port, clock=clock)
    try:
        result = calibrate(bus, d, prompter, clock, plan)
    finally:
        bus.close()
    old = path.read_text()
    new = rewrite_joints(old, result.description.joints, d.source, path.parent)
    diff = "".join(difflib.unified_diff(old.splitlines(True), new.splitlines(True), str(path),
                                        f"{path} (calibrated)"))
    if args.dry_run or not diff:
        write = False
    elif args.yes:
        write = True
    else:
        prompter.say(diff.rstrip())
        write = _ask(f"write this into {path}? [y/N] ", stream).strip().lower() in ("y", "yes")
    backup = save_description(path, new) if write else None
    rows = [[r.name, r.id, r.sign, f"{r.offset:+.4f}", f"[{r.recorded[0]:+.3f}, {r.recorded[1]:+.3f}]",
             f"[{r.limits[0]:+.4f}, {r.limits[1]:+.4f}]"] for r in result.joints]
    doc = {"robot": d.name, "source": d.source, "port": port, "joints": [r.doc() for r in result.joints],
           "diff": diff, "written": write, "backup": None if backup is None else str(backup)}
    outcome = (f"wrote {path} (the old file is {backup})" if write else
               "nothing changed" if not diff else f"not written ({'--dry-run' if args.dry_run else 'declined'})")
    text = table(["joint", "id", "sign", "offset rad", "recorded rad", "limits rad"], rows)
    return Result(doc, text + ("\n" + diff.rstrip() if diff and (args.yes or args.dry_run) else "") + "\n" + outcome)
