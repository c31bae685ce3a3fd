"""``adapt recover``: Intelligent Trial and Error on a damaged robot, simulated, emulated or real.

Each run loads the map, builds the robot of the chosen backend and runs M-BOA, one trial per line of a live
table (the map's grid cell of the elite tried, predicted, measured, elapsed robot seconds); a summary follows.
A robot of your own is simulated from its MuJoCo model (``--model FILE --config ROBOT.toml``), damaged as
its description names it (``--damage remove:LEG+weak:JOINT=0.3``; see ``sim.damage``).
With ``--json`` the output is one document with a list ``runs``, each with ``trials`` (the count), ``best``
(the measured performance of the returned behaviour), ``best_map_cell`` (its grid cell) and ``stopped`` (why
the search ended), plus the per-trial ``log``, whose ``map_cell`` is the grid cell and ``cell`` the elite's
row in the map's arrays. ``--log FILE`` records every trial on the robot (``adapt replay`` plays one back).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

from hal.errors import AdaptError
from learning import mapfile
from learning.experiments import format_spread, repeated_recoveries
from learning.ite import Recovery
from learning.mboa import learned_prior
from tools import scenarios
from tools.common import (
    LEG,
    REALITY_GAP,
    SEED,
    SETTLE,
    TRIALS,
    Result,
    add_command,
    damage_of,
    damage_text,
    integer,
    own_robot,
    real,
    robot_factory_of,
    table,
    trial_printer,
)
from tools.plots import plot_recoveries
from tools.trial_logs import add_log_argument, trial_log

DEFAULT_TARGET = scenarios.ARM_TARGET


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(sub, "recover", "recover from damage with Intelligent Trial and Error (M-BOA over a map)",
                    run, description=__doc__)
    add_scenario_arguments(p)
    p.add_argument("--map", required=True, help="behaviour-performance map file (.npz)")
    p.add_argument("--backend", choices=scenarios.BACKENDS, default="sim",
                   help="sim: MuJoCo; emulated: servo emulator on a pty backed by MuJoCo; hardware: --config")
    p.add_argument("--config", help="robot description (TOML): the real robot's for --backend hardware, or that of "
                                    "the robot of --model FILE")
    p.add_argument("--port", help="serial port overriding the description's (hardware)")
    p.add_argument("--runs", type=integer(1, 10_000), default=1, help="independent runs (run r uses seed S + r)")
    p.add_argument("--plot", help="save a plot of the runs to this PNG file")
    p.add_argument("--model", default="score", metavar="score|state|FILE",
                   help="what the GP learns: the score (spec 4), or the arm's end-effector position (state, spec "
                        "7.1); or a robot of your own: its MuJoCo model FILE (MJCF .xml or .urdf), described by "
                        "--config, whose trials learn the score")
    p.add_argument("--learn-prior", action="store_true",
                   help="learn an affine correction of the map's prior after each trial (spec 7.3)")
    add_log_argument(p)


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    """Robot, damage, reality gap and M-BOA options shared by ``recover`` and ``demo``."""
    p.add_argument("--robot", choices=tuple(scenarios.SCENARIOS), default="hexapod")
    p.add_argument("--damage", default=None,
                   help="simulated damage: C1..C6 (hexapod, legs from --leg or C4:2), an arm condition "
                        "(stuck3, offset2+stuck5), or on a robot of --model remove:LEG, lock:JOINT[=RAD], "
                        "offset:JOINT=RAD, weak:JOINT=FRACTION, friction:FOOT=SCALE joined with +; ignored on "
                        "hardware")
    p.add_argument("--leg", type=LEG, action="append", default=[], help="damaged leg 0-5 (twice for C5)")
    p.add_argument("--target", type=real(), nargs=2, default=DEFAULT_TARGET, metavar=("X", "Y"),
                   help=f"arm target (m); default {DEFAULT_TARGET}")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--reality-gap", type=REALITY_GAP, default=None, metavar="SEED[:SEVERITY]",
                   help="seed (and severity, default 1) of the simulated reality gap (default: the run's seed)")
    p.add_argument("--no-reality-gap", action="store_true", help="simulate the nominal model")
    p.add_argument("--max-trials", type=TRIALS, default=None, help="trial cap (default: the thesis' 20)")
    p.add_argument("--settle", type=SETTLE, default=1.0, help="seconds at the neutral pose between trials")


def summary_table(results: list[Recovery], cells: Any) -> str:
    """One row per run; ``cells`` maps an elite's row to its grid cell (``Elites.cells``)."""
    rows = [[i, r.count, r.best, "-" if r.best_cell is None else int(cells[r.best_cell]), r.robot_seconds, r.stopped]
            for i, r in enumerate(results)]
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
                         "check that the robot's odometry sees it (the marker in the camera's view)")


GP_MODELS = ("score", "state")


def run(args: argparse.Namespace) -> Result:
    if args.model not in GP_MODELS:  # a model file: the robot's, and the GP learns the score
        own_robot(args, args.model)
        args.model = "score"
    else:
        own_robot(args, None)
    elites = mapfile.load(args.map)
    task = scenarios.trial_task(args.robot, elites.metadata, args.target, str(args.map))
    task.check_map(elites, str(args.map))
    config = task.config if args.max_trials is None else task.config.with_(max_trials=args.max_trials)
    printer = None if args.json else trial_printer()
    if args.model == "state" and task.outcome_prior(elites) is None:
        raise AdaptError(f"--model state: the {args.robot}'s trials have no state to model", "use --model score")
    refit = learned_prior(seed=args.seed) if args.learn_prior else None
    make_robot = robot_factory_of(args)
    with trial_log(args, "recover") as log:

        def show(run: int, rec: Any) -> None:
            """A trial as people read it: the elite by its grid cell, not by its row in the map's arrays."""
            cell = int(elites.cells[rec.cell])
            if log is not None:
                log.annotate(run=run, trial=rec.trial, map_cell=cell, row=rec.cell, predicted=rec.predicted,
                             std=rec.std, score=rec.measured, elapsed=rec.elapsed)
            if printer is not None:
                printer(run, replace(rec, cell=cell))

        results = repeated_recoveries(make_robot, elites, task, args.runs, seed=args.seed, config=config,
                                      settle=args.settle, on_trial=show if printer or log else None,
                                      model=args.model, refit=refit)
    _require_measurements(results)
    simulated = args.backend != "hardware"  # a real robot's damage and reality are what they are
    gap = None if args.no_reality_gap else (args.reality_gap if args.reality_gap is not None else "seed")
    doc: dict[str, Any] = {
        "map": str(args.map), "robot": args.robot, "damage": (args.damage or "C1") if simulated else None,
        "legs": list(scenarios.scenario(args.robot).legs_of(damage_of(args))) if simulated else [], "backend": args.backend,
        "seed": args.seed, "elites": len(elites), "reality_gap": gap if simulated else None,
        "model": args.model, "learn_prior": args.learn_prior,
        "config": vars(config), "runs": [_with_map_cells(r.summary(), elites.cells) for r in results],
    }
    if args.robot == "arm":
        doc["target"] = list(args.target)
    if args.plot:
        doc["plot"] = str(plot_recoveries(results, args.plot, title=f"{args.robot} {damage_text(args.damage)}"))
    if args.log:
        doc["trial_log"] = args.log
    text = summary_table(results, elites.cells) + (f"\nplot: {doc['plot']}" if args.plot else "")
    text += f"\ntrial log: {args.log}" if args.log else ""
    return Result(doc, text)


def _with_map_cells(run: dict[str, Any], cells: Any) -> dict[str, Any]:
    """A run's summary with the grid cell (``map_cell``) beside each elite row (``cell``) it names."""
    best = run.get("best_cell")
    run["best_map_cell"] = None if best is None else int(cells[best])
    for entry in run.get("log", []):
        entry["map_cell"] = int(cells[entry["cell"]])
    return run
