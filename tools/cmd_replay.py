"""``adapt replay``: play a logged trial's commands back on a robot.

The trial comes from a log written by ``--log`` (``adapt recover``, ``adapt tbr``, ``adapt sim run``). Its
commands go through the robot's safety layer at their recorded times, after the recorded settle at the
neutral pose: on the robot at a serial port (``--port``; its description from ``--config``, else the
shipped one of the logged robot), or on the simulated robot (``--sim``, intact unless ``--damage``).
The output compares what the robot did with what it was told and with what the logged robot did.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from hal.description import resolve_description
from hal.errors import AdaptError
from learning import logs
from tools.common import (
    LEG,
    SEED,
    Result,
    add_command,
    damage_of,
    damage_text,
    integer,
    real,
    table,
)
from tools.trial_logs import add_log_argument, trial_log


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(sub, "replay", "play a logged trial's commands back on a robot (real, emulated or simulated)",
                    cmd_replay, description=__doc__)
    p.add_argument("file", metavar="LOG", help="trial log written by --log")
    p.add_argument("--trial", type=integer(0), default=0, metavar="N", help="index of the trial in the log (default 0)")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--port", help="serial port of the robot (or of an emulator: adapt emulate)")
    where.add_argument("--sim", action="store_true", help="replay on the simulated robot")
    p.add_argument("--config", help="robot description (TOML) for --port (default: the shipped one of the logged robot)")
    p.add_argument("--damage", default=None, help="--sim: damage of the simulated robot (C1..C6, arm faults)")
    p.add_argument("--leg", type=LEG, action="append", default=[], help="--sim: damaged leg 0-5")
    p.add_argument("--reality-gap", type=SEED, default=None, metavar="SEED",
                   help="--sim: the perturbed 'real robot' drawn from SEED (default: the nominal model)")
    p.add_argument("--seed", type=SEED, default=0, help="--sim: seed of the odometry noise")
    p.add_argument("--settle", type=real(0.0, 60.0), default=None, metavar="S",
                   help="seconds at the neutral pose first (default: the trial's own)")
    add_log_argument(p)


def _robot(args: argparse.Namespace, kind: str) -> Any:
    if args.sim:
        from tools import scenarios

        if kind not in scenarios.SCENARIOS:
            raise AdaptError(f"the log's robot is a {kind}, which has no simulation",
                             f"replay it on its own robot with --port (simulated: {', '.join(scenarios.SCENARIOS)})")
        args.robot = kind
        return scenarios.robot_factory(kind, "sim", damage_of(args), args.reality_gap)(args.seed)
    if args.damage or args.leg or args.reality_gap is not None:
        raise AdaptError("--damage, --leg and --reality-gap describe a simulated robot", "drop them, or use --sim")
    from hal.connect import open_robot

    return open_robot(resolve_description(args.config or kind), port=args.port)


def cmd_replay(args: argparse.Namespace) -> Result:
    logged = logs.load(args.file)
    trial = logged.trial(args.trial)
    logged_damage = logged.header.get("metadata", {}).get("damage")
    kind = str(trial.info.get("kind") or "")
    with trial_log(args, "replay") as log:
        with _robot(args, kind) as robot:
            robot.enable()  # servos boot limp on hardware and on the emulator
            replayed = logs.replay(trial, robot, args.settle).trajectory
        if log is not None:
            log.annotate(replay_of=str(args.file), trial=args.trial)
    commands, positions = np.asarray(replayed.commands), np.asarray(replayed.joint_positions)
    recorded = trial.arrays.get("joint_positions")
    doc: dict[str, Any] = {
        "log": str(args.file), "trial": args.trial, "robot": robot.name, "on": "sim" if args.sim else args.port,
        "damage": damage_text(args.damage) if args.sim else None, "ticks": len(commands),
        "robot_seconds": float(replayed.timestamps[-1]) if len(replayed.timestamps) else 0.0,
        "commands_match": bool(np.allclose(commands, trial.commands)),
        "final_error": np.abs(positions[-1] - commands[-1]) if len(commands) else [],
        "mean_error": np.abs(positions - commands).mean(axis=0) if len(commands) else [],
        "joints": list(robot.joint_names), "final_position": positions[-1] if len(positions) else [],
    }
    if recorded is not None and recorded.shape == positions.shape:
        doc["max_difference_from_log"] = float(np.abs(positions - recorded).max()) if positions.size else 0.0
    if log is not None:
        doc["replay_log"] = str(log.path)
    rows = [[name, float(doc["final_error"][j]), float(doc["mean_error"][j])] for j, name in enumerate(doc["joints"])]
    text = (f"replayed trial {args.trial} of {args.file} on {doc['on']} ({robot.name}): {doc['ticks']} commands, "
            f"{doc['robot_seconds']:.2f} s; commands {'as logged' if doc['commands_match'] else 'changed by the safety layer'}\n"
            + table(["joint", "final |pos - cmd|", "mean |pos - cmd|"], rows))
    if "max_difference_from_log" in doc:
        text += f"\nlargest difference from the logged joint positions: {doc['max_difference_from_log']:.4f} rad"
    if args.sim and damage_text(logged_damage) != damage_text(args.damage):
        text += (f"\nthe logged robot had damage {damage_text(logged_damage)}, this one is "
                 f"{damage_text(args.damage)} (--damage sets it)")
    return Result(doc, text)
