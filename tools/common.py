"""What every `adapt` command shares: the parser, the --json flag, checked numbers, results, and printing them."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hal.errors import AdaptError
from hal.layouts import HEXAPOD_LEGS
from learning.evaluation import CONNECT_TIMEOUT_S, DaskOptions


class Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (the fix included) instead of a usage block."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"error: {self.prog}: {message} (see `{self.prog} --help`)\n")


def integer(low: int | None = None, high: int | None = None) -> Callable[[str], int]:
    """An argparse type: a whole number in [low, high] (either end open when None)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer{_range(low, high)}, got {text!r}") from None
        if (low is not None and value < low) or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"expected an integer{_range(low, high)}, got {value}")
        return value

    parse.__name__ = "integer"  # argparse names the type in its own messages
    return parse


def real(low: float | None = None, high: float | None = None, above: float | None = None) -> Callable[[str], float]:
    """An argparse type: a finite number in [low, high], or greater than ``above``."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        ok = math.isfinite(value) and (low is None or value >= low) and (high is None or value <= high)
        if not ok or (above is not None and value <= above):
            raise argparse.ArgumentTypeError(f"expected a finite number{_range(low, high, above)}, got {text!r}")
        return value

    parse.__name__ = "number"
    return parse


def _range(low: float | None, high: float | None, above: float | None = None) -> str:
    def n(v: float) -> str:
        return str(v) if isinstance(v, int) else f"{v:g}"

    if above is not None:
        return f" > {n(above)}" + (f" and <= {n(high)}" if high is not None else "")
    if low is not None and high is not None:
        return f" in {n(low)}..{n(high)}"
    if low is not None:
        return f" >= {n(low)}"
    return f" <= {n(high)}" if high is not None else ""


SEED = integer(0, 2**32 - 1)
"""Seeds are what numpy accepts: non-negative, and kept to 32 bits so every generator takes them."""


def _reality_gap(text: str) -> int | str:
    from sim.reality_gap import RealityGapError, canonical, parse

    try:
        return canonical(*parse(text))
    except RealityGapError as exc:
        raise argparse.ArgumentTypeError(exc.one_line()) from None


REALITY_GAP = _reality_gap
"""``--reality-gap SEED[:SEVERITY]``, as ``sim.make_robot`` takes it: the seed alone at severity 1, else the text."""
LEG = integer(0, HEXAPOD_LEGS - 1)
TRIALS = integer(1, 1000)
FRACTION = real(0.0, 1.0)
SETTLE = real(0.0, 60.0)
"""Seconds at the neutral pose between trials: a minute is already far more than any robot needs."""

# --- what several commands share -------------------------------------------------------------------


def add_model_arguments(parser: argparse.ArgumentParser, config: bool = True) -> None:
    """``--model`` (and ``--config``, unless the command has its own): a robot of your own, simulated from its
    MuJoCo model and described by its robot description."""
    parser.add_argument("--model", metavar="FILE",
                        help="your robot's MuJoCo model (MJCF .xml or .urdf), simulated behind the HAL as --config "
                             "describes it (its joints, [servo] and [[legs]]; e.g. hal/descriptions/ant.toml)")
    if config:
        parser.add_argument("--config", metavar="FILE",
                            help="the robot description of --model (a file, or a shipped name such as ant); alone "
                                 "when its [model] file names the model")


def own_robot(args: argparse.Namespace, model: str | None) -> Any:
    """The scenario of the robot of the model file ``model`` (``--model``) and ``--config`` (a description
    whose ``[model]`` names its model needs no model file), registered so that ``--robot`` is its kind from
    here on; None when they name none. What the import adapted goes to stderr, one note a line."""
    from hal.description import resolve_description
    from tools import scenarios

    config = getattr(args, "config", None)
    if getattr(args, "backend", "sim") == "hardware":
        if model is not None:
            raise AdaptError("--model simulates a robot, and --backend hardware drives the real one", "drop --model")
        return None
    if model is None:
        if config is None:
            return None
        description = resolve_description(config)
        if description.model is None or description.model.file is None:
            return None
    elif config is None:
        raise AdaptError("--model needs the robot's description",
                         "add --config ROBOT.toml with its [[joints]], [servo] and [[legs]] (e.g. hal/descriptions/ant.toml)")
    scenario = scenarios.import_scenario(model, config)
    if getattr(args, "robot", None) not in (None, "hexapod", scenario.kind):
        raise AdaptError(f"--robot {args.robot} and --model name two robots", "drop --robot")
    from sim.model import build, resting_contacts

    for note in scenario.imported.notes:
        print(f"note: {scenario.kind}: {note}", file=sys.stderr)
    for problem in resting_contacts(build(scenario.imported)):
        print(f"note: {scenario.kind}: at rest {problem}, so every episode is invalid (spec 3.1): check the model's "
              "start pose and the joints' offsets (0 is the neutral pose)", file=sys.stderr)
    args.robot = scenario.kind
    return scenario


def damage_of(args: argparse.Namespace) -> Any:
    """The damage conditions ``--damage`` and ``--leg`` name for ``--robot`` (None: intact)."""
    from tools import scenarios

    if not args.damage:
        if args.leg:
            raise AdaptError(f"--leg {args.leg[0]} without --damage", "add --damage C1..C6 to say what happens to it")
        return None
    try:
        return scenarios.parse_damage(args.robot, args.damage, args.leg)
    except AdaptError as exc:
        raise AdaptError(f"--damage {args.damage}: {exc}", exc.hint) from None


def damage_text(damage: str | None) -> str:
    """A damage condition for people to read: C1 (or none), the undamaged condition, is the intact robot."""
    return "intact" if damage is None or damage.upper() == "C1" else damage


def reality_gap_of(args: argparse.Namespace) -> int | str | None:
    """``--reality-gap SEED`` / ``--no-reality-gap`` / the run's own seed (``scenarios.RUN_SEED``)."""
    from tools.scenarios import RUN_SEED

    if args.no_reality_gap:
        return None
    return RUN_SEED if args.reality_gap is None else args.reality_gap


def robot_factory_of(args: argparse.Namespace) -> Callable[[int], Any]:
    """The robot of ``--robot``, ``--backend``, ``--damage``, the reality gap, ``--config`` and ``--port``."""
    from tools import scenarios

    if args.backend == "hardware" and not args.config:
        raise AdaptError("--backend hardware needs the robot's description",
                         "pass --config ROBOT.toml, e.g. a copy of hal/descriptions/hexapod.toml")
    damage = damage_of(args) if args.backend != "hardware" else None
    return scenarios.robot_factory(args.robot, args.backend, damage, reality_gap_of(args), args.config, args.port)


TRIAL_COLUMNS = ["run", "trial", "cell", "predicted", "measured", "elapsed_s"]


def trial_printer(stream: Any = None) -> Callable[[int, Any], None]:
    """Print each IT&E trial as a row of the live table (header first)."""
    out = stream or sys.stdout
    print("  ".join(f"{c:>10}" for c in TRIAL_COLUMNS), file=out, flush=True)

    def show(run: int, rec: Any) -> None:
        measured = "no data" if rec.measured is None else f"{rec.measured:.4f}"
        print(f"{run:>10}  {rec.trial:>10}  {rec.cell:>10}  {rec.predicted:>10.4f}  {measured:>10}  "
              f"{rec.elapsed:>10.1f}" + ("  (set back on its feet first)" if rec.righted else ""),
              file=out, flush=True)

    return show


# --- engines --------------------------------------------------------------------------------------


def add_engine_arguments(parser: argparse.ArgumentParser) -> None:
    """``--engine`` of the batched hexapod episodes, and the warp engine's ``--device`` and ``--worlds``."""
    parser.add_argument("--engine", choices=("cpu", "warp"), default="cpu",
                        help="cpu: mujoco.rollout on CPU threads (default); warp: MuJoCo Warp on a GPU, or on "
                             "Warp's CPU device (pip install -e '.[gpu]')")
    parser.add_argument("--device", metavar="D", help="warp engine: cuda, cuda:N or cpu (default: a GPU if Warp "
                                                      "sees one, else cpu)")
    parser.add_argument("--worlds", type=integer(1, 1_000_000), metavar="W",
                        help="warp engine: episodes stepped together (default: as many as fit in the device's "
                             "memory, up to 16384; 256 on the CPU device); larger batches run in chunks")


def engine_options(args: argparse.Namespace) -> dict[str, Any]:
    """What :func:`add_engine_arguments` asks for, as ``sim.BatchSimulator`` keywords."""
    if args.engine == "cpu":
        given = [name for name in ("device", "worlds") if getattr(args, name) is not None]
        if given:
            raise AdaptError(f"--{given[0]} is an option of the warp engine", "add --engine warp, or drop it")
    return engine_keywords(args.engine, args.device, args.worlds)


def engine_keywords(engine: str, device: str | None = None, worlds: int | None = None) -> dict[str, Any]:
    """``sim.BatchSimulator``'s engine keywords: the cpu engine takes none of the warp engine's."""
    if engine == "cpu":
        return {"engine": "cpu"}
    return {"engine": engine, "device": device, "worlds": worlds}


# --- Dask ---------------------------------------------------------------------------------------


def add_dask_arguments(parser: argparse.ArgumentParser, group: Any = None) -> None:
    """``--dask`` (into ``group``, e.g. exclusive with ``--workers``) and the options that secure it."""
    (group or parser).add_argument(
        "--dask", metavar="ADDR",
        help="tls://HOST:PORT (or unencrypted tcp://HOST:PORT) of a Dask scheduler, or local:N for a "
             "TLS-secured cluster of N workers on this machine")
    files = "(default: Dask's config, distributed.comm.tls.%s)"
    parser.add_argument("--dask-tls-ca", metavar="PEM",
                        help=f"certificate authority of the cluster's certificates {files % 'ca-file'}")
    parser.add_argument("--dask-tls-cert", metavar="PEM",
                        help=f"this client's certificate {files % 'client.cert'}")
    parser.add_argument("--dask-tls-key", metavar="PEM",
                        help=f"this client's private key, unless it is in the certificate file {files % 'client.key'}")
    parser.add_argument("--dask-timeout", type=real(above=0.0, high=3600.0), default=CONNECT_TIMEOUT_S, metavar="S",
                        help=f"seconds to try to reach the scheduler (default {CONNECT_TIMEOUT_S:g})")


def dask_options(args: argparse.Namespace) -> DaskOptions | None:
    """What the options of :func:`add_dask_arguments` ask for; None without ``--dask``."""
    if not args.dask:
        return None
    return DaskOptions(args.dask, args.dask_tls_ca, args.dask_tls_cert, args.dask_tls_key, args.dask_timeout)


_COMMON = argparse.ArgumentParser(add_help=False)
_COMMON.add_argument("--json", action="store_true", help="print one JSON document instead of text")


@dataclass
class Result:
    """What a command returns: the JSON document, its text rendering, and the exit code."""

    doc: dict[str, Any]
    text: str | None = None
    exit_code: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


def add_command(sub: argparse._SubParsersAction, name: str, help: str, func: Callable[[argparse.Namespace], Any] | None = None,
                description: str | None = None) -> argparse.ArgumentParser:
    """Add a (sub)command that takes --json; ``func`` is called with the parsed arguments."""
    parser = sub.add_parser(name, help=help, description=description or help, parents=[_COMMON],
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.set_defaults(func=func, parser=parser)
    return parser


def add_group(sub: argparse._SubParsersAction, name: str, help: str) -> argparse._SubParsersAction:
    """Add a command group (``adapt servo ...``); running the group alone prints its help."""
    parser = sub.add_parser(name, help=help, description=help)
    parser.set_defaults(func=None, parser=parser)
    return parser.add_subparsers(dest=f"{name}_command", metavar="COMMAND")


def markdown_table(headers: list[str], rows: list[list[str]]) -> str:
    """A table for a report page (``table`` is the terminal's)."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def run_provenance() -> dict[str, Any]:
    """What a stored experiment ran on: the commit (and whether the tree had uncommitted code), the MuJoCo
    version, the learning simulator's and the real robot's physics."""
    from dataclasses import asdict

    import mujoco

    from sim.physics import FAST, REFERENCE

    return {**(code_version() or {"commit": "unknown", "changes": False}), "mujoco": mujoco.__version__,
            "learning_physics": asdict(FAST), "real_robot_physics": asdict(REFERENCE)}


def code_version() -> dict[str, Any] | None:
    """The commit of the code that runs and whether its tree has uncommitted Python code; None where the
    code is not a git checkout (an installed package: its version says it) or git is missing."""
    import subprocess
    from pathlib import Path

    def git(*argv: str) -> str:
        try:
            done = subprocess.run(["git", *argv], cwd=Path(__file__).resolve().parent, capture_output=True,
                                  text=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            return ""
        return done.stdout.strip() if done.returncode == 0 else ""

    commit = git("rev-parse", "--short", "HEAD")
    return {"commit": commit, "changes": bool(git("status", "--porcelain", "--", "*.py"))} if commit else None


def commit_text(p: dict[str, Any]) -> str:
    """The commit of a ``run_provenance`` record, marked when the tree had uncommitted code."""
    return f"{p['commit']}{' (with uncommitted code)' if p['changes'] else ''}"


def physics_text(p: dict[str, Any]) -> str:
    """The MuJoCo version and the two simulators' physics of a ``run_provenance`` record."""
    fast, ref = p["learning_physics"], p["real_robot_physics"]
    on = f"MuJoCo {p['mujoco']}, " if "mujoco" in p else ""  # older records do not say
    return (f"{on}learning simulator dt {1000 * fast['timestep']:g} ms {fast['integrator']}, real robot dt "
            f"{1000 * ref['timestep']:g} ms {ref['integrator']}")


def provenance_text(p: dict[str, Any]) -> str:
    """``run_provenance`` as a report says it."""
    return f"commit {commit_text(p)}, {physics_text(p)}"


def to_jsonable(value: Any) -> Any:
    """numpy scalars and arrays, tuples and paths -> plain JSON values."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return str(value)


def emit(result: Result, as_json: bool) -> None:
    if as_json:
        json.dump(to_jsonable(result.doc), sys.stdout, indent=2)
        sys.stdout.write("\n")
    elif result.text is not None:
        print(result.text)
    elif result.doc:
        print(json.dumps(to_jsonable(result.doc), indent=2))
    sys.stdout.flush()


def table(headers: list[str], rows: list[list[Any]]) -> str:
    """A plain aligned text table."""
    cells = [[str(h) for h in headers]] + [[_fmt(v) for v in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _fmt(v: Any) -> str:
    if isinstance(v, (float, np.floating)):
        return f"{v:.4g}"
    return str(v)


def id_ranges(ids: list[int]) -> str:
    """``[1, 2, 3, 5]`` -> ``"1-3,5"``: what ``--id`` takes back."""
    runs: list[list[int]] = []
    for i in sorted(set(ids)):
        if runs and runs[-1][-1] == i - 1:
            runs[-1].append(i)
        else:
            runs.append([i])
    return ",".join(str(r[0]) if len(r) == 1 else f"{r[0]}-{r[-1]}" for r in runs)
