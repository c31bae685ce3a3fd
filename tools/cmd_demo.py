"""``adapt demo``: a hexapod loses a leg and finds a new way to walk in a few trials.

1. Load the shipped duty-factor map (``sim/maps/hexapod-duty.npz``, or ``--map``).
2. Run the map's best gait on the simulated hexapod (reality gap on) intact, then with a leg removed (by
   default the leg whose loss hurts that gait most): it fails.
3. Run Intelligent Trial and Error on the damaged robot, one line per trial.
4. Measure every elite on the damaged robot (the oracle, with the batched simulator) and compare.
5. Save a plot of the recovery.

The oracle is exhaustive over the elites the demo uses: ``--elites N`` (default 600) draws a seeded subset of
the map that always keeps its best gait, so the whole demo takes about a minute on two cores; ``--elites 0``
uses the whole map (the oracle then takes about 40 ms of two cores per elite). ``--quick`` is a smoke run.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from learning import mapfile
from learning.experiments import recover_on_robot
from learning.ite import RobotTrials
from tools import scenarios
from tools.common import LEG, SEED, SETTLE, TRIALS, Result, add_command, integer, trial_printer
from tools.plots import plot_recoveries
from tools.scenarios import select, worst_leg

SHIPPED_MAP = Path(__file__).resolve().parents[1] / "sim" / "maps" / "hexapod-duty.npz"
QUICK_ELITES = 12
QUICK_TRIALS = 3


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(sub, "demo", "a simulated hexapod loses a leg and recovers with Intelligent Trial and Error",
                    run, description=__doc__)
    p.add_argument("--map", default=str(SHIPPED_MAP), help="duty-factor map (default: the shipped one)")
    p.add_argument("--leg", type=LEG, default=None,
                   help="the leg to remove (0-5; default: the one whose loss hurts the map's best gait most)")
    p.add_argument("--seed", type=SEED, default=0, help="seeds the subset, the reality gap and the noise")
    p.add_argument("--elites", type=integer(0), default=600, help="elites of the map to use (0: all)")
    p.add_argument("--max-trials", type=TRIALS, default=None, help="trial cap (default: the thesis' 20)")
    p.add_argument("--settle", type=SETTLE, default=1.0, help="seconds at the neutral pose between trials")
    p.add_argument("--plot", default="demo-recovery.png", help="where to save the plot (PNG)")
    p.add_argument("--quick", action="store_true",
                   help=f"smoke run: {QUICK_ELITES} elites, at most {QUICK_TRIALS} trials")


def run(args: argparse.Namespace) -> Result:
    quick = args.quick
    elites = QUICK_ELITES if quick else args.elites
    max_trials = QUICK_TRIALS if quick and args.max_trials is None else args.max_trials
    full = mapfile.load(args.map)
    repertoire, rows = select(full, elites, args.seed)
    gap = args.seed
    best_row = int(np.argmax(repertoire.performance))
    task = scenarios.trial_task("hexapod", full.metadata, source=str(args.map))
    task.check_map(full, str(args.map))
    if args.leg is None:
        args.leg = worst_leg(repertoire.params[best_row], gap, task.duration)
    hexapod = scenarios.scenario("hexapod")
    damage = hexapod.damage("C4", [args.leg])
    config = task.config if max_trials is None else task.config.with_(max_trials=max_trials)
    live = not args.json

    def show(line: str = "") -> None:
        if live:
            print(line, flush=True)

    show(f"map {args.map}: {len(full)} elites, using {len(repertoire)} (seed {args.seed}); its best gait walks "
         f"{repertoire.performance[best_row]:.2f} m in {task.duration:g} s in the map")
    show(f"robot: simulated hexapod with reality gap {gap}; damage: leg {args.leg} removed (C4)")

    # 1. the undamaged gait, intact then damaged
    with hexapod.simulated(None, gap, args.seed) as intact:
        intact.enable()
        on_intact = RobotTrials(intact, repertoire, task, settle=0.0)(best_row).score
    robot = hexapod.simulated(damage, gap, args.seed)
    with robot:
        robot.enable()
        on_damaged = RobotTrials(robot, repertoire, task, settle=args.settle)(best_row).score
        show(f"the map's best gait: {on_intact:.2f} m on the intact robot, {on_damaged:.2f} m with leg {args.leg} "
             f"removed")
        show()
        show(f"Intelligent Trial and Error (M-BOA: rho {config.length_scale}, kappa {config.kappa}, "
             f"alpha {config.alpha}, at most {config.max_trials} trials)")
        printer = trial_printer() if live else None
        result = recover_on_robot(robot, repertoire, task, config=config, seed=args.seed, settle=args.settle,
                                  on_trial=None if printer is None else (lambda rec: printer(0, rec)))
    show(f"stopped: {result.stopped}")

    oracle = scenarios.batched_oracle("hexapod", repertoire, damage, gap, task.duration)
    ratio = result.best / oracle.best if oracle.best > 0 else math.nan
    plot = plot_recoveries([result], args.plot, title=f"hexapod, leg {args.leg} removed: IT&E recovery",
                           oracle=oracle.best, ylabel="forward displacement in 5 s (m)",
                           references={"best gait, intact robot": on_intact})
    text = "\n".join([
        "",
        f"IT&E: {result.best:.2f} m after {result.count} trials ({result.robot_seconds:.0f} s of robot time)",
        f"oracle (all {len(repertoire)} elites measured on the damaged robot): {oracle.best:.2f} m; "
        f"IT&E reaches {100 * ratio:.0f}% of it (the undamaged gait: {on_damaged:.2f} m)",
        f"plot: {plot}",
    ])
    doc: dict[str, Any] = {
        "map": str(args.map), "elites": len(repertoire), "map_elites": len(full), "leg": args.leg, "damage": "C4",
        "reality_gap": gap, "seed": args.seed, "rows": rows,
        "undamaged_gait": {"map": float(repertoire.performance[best_row]), "intact": on_intact,
                           "damaged": on_damaged},
        "runs": [result.summary()],
        "oracle": {"best": oracle.best, "cell": oracle.best_cell, "evaluated": len(repertoire)},
        "ratio": ratio, "plot": str(plot),
    }
    return Result(doc, text)
