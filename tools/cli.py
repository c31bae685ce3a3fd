"""Entry point of the `adapt` command.

Each command group lives in its own module ``tools/cmd_<group>.py`` with a ``register(subparsers)``
function; this module finds them, so adding a command never touches this file. A command's function
returns a ``tools.common.Result``: printed as text, or as one JSON document with ``--json``.
Errors the project raises on purpose (``hal.AdaptError``) become one line on stderr and exit code 2;
Ctrl-C exits with 130. SIGTERM and SIGHUP take Ctrl-C's path (torque off, checkpoint saved) and exit
with 128 + the signal's number, whatever the command did with the interrupt.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
from collections.abc import Sequence

import tools
from hal.errors import AdaptError
from hal.signals import Terminated, terminate_as_interrupt
from tools.common import Parser, Result, emit

DESCRIPTION = """\
Robots that adapt to damage by learning.

Bring a robot up (servo, robot, emulate), simulate it (sim), build behaviour-performance maps (map),
and recover from damage with Intelligent Trial and Error (recover, demo). Every command takes --json
to print one JSON document for scripts; the exit code is 0 only on success.
"""


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="adapt", description=DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(tools.__path__), key=lambda m: m.name):
        if info.name.startswith("cmd_"):
            importlib.import_module(f"tools.{info.name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a bad option, already reported on one line (--help and --version exit)
        if not exc.code:
            raise
        return int(exc.code)
    func = getattr(args, "func", None)
    if func is None:
        (getattr(args, "parser", None) or parser).print_help()
        return 0 if args.command is None else 2
    with terminate_as_interrupt() as guard:
        try:
            result = func(args)
        except AdaptError as exc:
            return _fail(args, exc.one_line(), type(exc).__name__)
        except Terminated as exc:
            print(str(exc), file=sys.stderr)
            return exc.exit_code
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130
        if guard is not None and guard.received is not None:  # the command swallowed it as a Ctrl-C
            print(str(Terminated(guard.received)), file=sys.stderr)
            return 128 + guard.received
    if result is None:
        result = Result({})
    try:
        emit(result, getattr(args, "json", False))
    except BrokenPipeError:  # `adapt ... | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return result.exit_code


def _fail(args: argparse.Namespace, message: str, kind: str) -> int:
    if getattr(args, "json", False):
        emit(Result({"error": message, "error_type": kind}, exit_code=2), True)
    print(f"error: {message}", file=sys.stderr)
    return 2


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("adapt-robotics")
    except PackageNotFoundError:  # running from a source tree
        return "unknown"


if __name__ == "__main__":
    sys.exit(main())
