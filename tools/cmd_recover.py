"""``adapt recover``: Intelligent Trial and Error on a damaged robot, simulated, emulated or real.

Each run loads the map, builds the robot of the chosen backend and runs M-BOA, one trial per line of a live
table (cell, predicted, measured, elapsed robot seconds); a summary follows. With ``--json`` the output is one
document with a list ``runs``, each with ``trials`` (the count), ``best`` (the measured performance of the
returned behaviour) and ``stopped`` (why the search ended), plus the per-trial ``log``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hal.errors import AdaptError, ConfigurationError
from hal.robot import Robot
from learning.experiments import format_spread, plot_recoveries, repeated_recoveries
from learning.ite import Reach, Recovery, Repertoire, Task, TrialRecord, Walk
from learning.mboa import DEFAULTS, learned_prior
from tools.common import LEG, SEED, SETTLE, TRIALS, Result, add_command, integer, real, table

DEFAULT_TARGET = (0.35, 0.35)  # [choose] a point 0.49 m from the arm's base, inside its 0.62 m reach
BACKENDS = ("sim", "emulated", "hardware")
TRIAL_COLUMNS = ["run", "trial", "cell", "predicted", "measured", "elapsed_s"]


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(sub, "recover", "recover from damage with Intelligent Trial and Error (M-BOA over a map)",
                    run, description=__doc__)
    add_scenario_arguments(p)
    p.add_argument("--map", required=True, help="behaviour-performance map file (.npz)")
    p.add_argument("--backend", choices=BACKENDS, default="sim",
                   help="sim: MuJoCo; emulated: servo emulator on a pty backed by MuJoCo; hardware: --config")
    p.add_argument("--config", help="robot description (TOML) for --backend hardware")
    p.add_argument("--port", help="serial port overriding the description's (hardware)")
    p.add_argument("--runs", type=integer(1, 10_000), default=1, help="independent runs (run r uses seed S + r)")
    p.add_argument("--plot", help="save a plot of the runs to this PNG file")
    p.add_argument("--model", choices=("score", "state"), default="score",
                   help="what the GP learns: the score (spec 4), or the arm's end-effector position (spec 7.1)")
    p.add_argument("--learn-prior", action="store_true",
                   help="learn an affine correction of the map's prior after each trial (spec 7.3)")


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    """Robot, damage, reality gap and M-BOA options shared by ``recover`` and ``demo``."""
    p.add_argument("--robot", choices=tuple(DEFAULTS), default="hexapod")
    p.add_argument("--damage", default=None,
                   help="simulated damage: C1..C6 (hexapod, legs from --leg or C4:2), or an arm condition "
                        "(stuck3, offset2+stuck5); ignored on hardware")
    p.add_argument("--leg", type=LEG, action="append", default=[], help="damaged leg 0-5 (twice for C5)")
    p.add_argument("--target", type=real(), nargs=2, default=DEFAULT_TARGET, metavar=("X", "Y"),
                   help=f"arm target (m); default {DEFAULT_TARGET}")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--reality-gap", type=SEED, default=None, metavar="SEED",
                   help="seed of the simulated reality gap (default: the run's seed)")
    p.add_argument("--no-reality-gap", action="store_true", help="simulate the nominal model")
    p.add_argument("--max-trials", type=TRIALS, default=None, help="trial cap (default: the thesis' 20)")
    p.add_argument("--settle", type=SETTLE, default=1.0, help="seconds at the neutral pose between trials")


# --- building blocks shared with `adapt demo` -----------------------------------------------------


def load_repertoire(path: str | Path) -> tuple[Repertoire, dict[str, Any]]:
    """The elites of a map file and its metadata."""
    from learning.mapfile import load

    loaded = load(path)
    return Repertoire.of(loaded), dict(getattr(loaded, "metadata", {}) or {})


def make_task(args: argparse.Namespace, metadata: dict[str, Any] | None = None) -> Task:
    """The task of ``--robot``; checks the map was built for that robot and takes its episode length."""
    metadata = metadata or {}
    built_for = metadata.get("robot")
    if built_for is not None and built_for != args.robot:
        raise ConfigurationError(str(getattr(args, "map", "map")), "metadata.robot", built_for,
                                 f"a map of the {args.robot}", "pass --robot to match the map")
    if args.robot == "hexapod":
        duration = metadata.get("duration")
        return Walk(duration=float(duration)) if duration else Walk()
    return Reach(args.target)


def damage_of(args: argparse.Namespace) -> Any:
    """The simulator's damage conditions named by ``--damage`` and ``--leg`` for ``--robot`` (None: undamaged)."""
    if not args.damage:
        if args.leg:
            raise AdaptError(f"--leg {args.leg[0]} without --damage", "add --damage C1..C6 to say what happens to it")
        return None
    from sim.damage import DamageError, parse

    try:
        return parse(args.damage, legs=args.leg, robot=args.robot)
    except DamageError as exc:
        raise AdaptError(f"--damage {args.damage}: {exc}", exc.hint) from None


def damaged_legs(args: argparse.Namespace) -> list[int]:
    """The legs ``--damage`` and ``--leg`` damage, whichever of the two named them."""
    from sim.damage import damaged_legs as legs_of

    conditions = damage_of(args)
    return list(legs_of(conditions)) if conditions else []


def robot_factory(args: argparse.Namespace, backend: str = "sim") -> Callable[[int], Robot]:
    """``make(seed)`` for the chosen backend; in simulation the reality gap's seed is the run's unless given."""
    if backend == "hardware":
        if not args.config:
            raise AdaptError("--backend hardware needs the robot's description",
                             "pass --config ROBOT.toml, e.g. a copy of hal/descriptions/hexapod.toml")
        from hal.connect import open_robot

        return lambda seed: open_robot(args.config, port=args.port)
    damage = damage_of(args)

    def gap(seed: int) -> int | None:
        if args.no_reality_gap:
            return None
        return seed if args.reality_gap is None else args.reality_gap

    if backend == "emulated":
        from sim.emulated import make_emulated_robot

        return lambda seed: make_emulated_robot(args.robot, damage=damage, reality_gap=gap(seed), seed=seed)
    import sim

    return lambda seed: sim.make_robot(args.robot, damage=damage, reality_gap=gap(seed), seed=seed)


def trial_printer(stream: Any = None) -> Callable[[int, TrialRecord], None]:
    """Print each trial as a row of the live table (header first)."""
    out = stream or sys.stdout
    print("  ".join(f"{c:>10}" for c in TRIAL_COLUMNS), file=out, flush=True)

    def show(run: int, rec: TrialRecord) -> None:
        measured = "no data" if rec.measured is None else f"{rec.measured:.4f}"
        print(f"{run:>10}  {rec.trial:>10}  {rec.cell:>10}  {rec.predicted:>10.4f}  {measured:>10}  "
              f"{rec.elapsed:>10.1f}", file=out, flush=True)

    return show


def summary_table(results: list[Recovery]) -> str:
    rows = [[i, r.count, r.best, r.best_cell, r.robot_seconds, r.stopped] for i, r in enumerate(results)]
    text = table(["run", "trials", "best", "cell", "robot_s", "stopped"], rows)
    if len(results) > 1:
        text += (f"\ntrials {format_spread([r.count for r in results])}, "
                 f"best {format_spread([r.best for r in results], 3)}, "
                 f"robot seconds {format_spread([r.robot_seconds for r in results])} (median [5th; 95th])")
    return text


def _require_measurements(results: list[Recovery]) -> None:
    """A recovery in which no trial could be scored found nothing: a failure, not a result."""
    trials = [rec for r in results for rec in r.trials]
    if trials and all(rec.measured is None for rec in trials):
        raise AdaptError(f"none of the {len(trials)} trials could be measured: the robot reported no pose",
                         "give the robot odometry: an [odometry] section in its description (a marker seen by "
                         "its [camera])")


def run(args: argparse.Namespace) -> Result:
    repertoire, metadata = load_repertoire(args.map)
    task = make_task(args, metadata)
    task.check_map(repertoire, str(args.map))
    config = task.config if args.max_trials is None else task.config.with_(max_trials=args.max_trials)
    show = None if args.json else trial_printer()
    if args.model == "state" and args.robot != "arm":
        raise ConfigurationError("adapt recover", "--model", "state", "--robot arm (the state is its end effector)")
    refit = learned_prior(seed=args.seed) if args.learn_prior else None
    results = repeated_recoveries(robot_factory(args, args.backend), repertoire, task, args.runs, seed=args.seed,
                                  config=config, settle=args.settle, on_trial=show, model=args.model, refit=refit)
    _require_measurements(results)
    simulated = args.backend != "hardware"  # a real robot's damage and reality are what they are
    gap = None if args.no_reality_gap else (args.reality_gap if args.reality_gap is not None else "seed")
    doc: dict[str, Any] = {
        "map": str(args.map), "robot": args.robot, "damage": (args.damage or "C1") if simulated else None,
        "legs": damaged_legs(args) if simulated else [], "backend": args.backend, "seed": args.seed,
        "elites": len(repertoire), "reality_gap": gap if simulated else None,
        "model": args.model, "learn_prior": args.learn_prior,
        "config": vars(config), "runs": [r.summary() for r in results],
    }
    if args.robot == "arm":
        doc["target"] = list(args.target)
    if args.plot:
        doc["plot"] = str(plot_recoveries(results, args.plot, title=f"{args.robot} {args.damage or 'C1'}"))
    text = summary_table(results) + (f"\nplot: {doc['plot']}" if args.plot else "")
    return Result(doc, text)
