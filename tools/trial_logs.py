"""``--log FILE`` for the commands that run trials on a robot (recover, tbr, sim run, replay)."""

from __future__ import annotations

import argparse
from contextlib import AbstractContextManager, nullcontext
from typing import Any

from learning.logs import LogWriter


def add_log_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--log", metavar="FILE",
                        help="record every trial on the robot (commands, joint positions, poses, timestamps, "
                             "scores) to FILE (.npz): learning.logs.load(FILE) reads it, adapt replay plays a "
                             "trial back")


def trial_log(args: argparse.Namespace, command: str) -> AbstractContextManager[LogWriter | None]:
    """The log of ``--log`` recording every trial run inside ``with`` (``None`` without ``--log``); its header
    holds the command's options."""
    if not getattr(args, "log", None):
        return nullcontext(None)
    options: dict[str, Any] = {k: v for k, v in vars(args).items() if k not in ("func", "parser")}
    return LogWriter(args.log, command, options)
