"""``adapt tbr``, ``adapt tbr-plot`` and ``adapt t-resilience``: behavioural repertoires with the
transferability approach, and damage recovery with a self-model of the intact robot.

``adapt tbr`` evolves a repertoire in simulation (24-parameter controller, endpoints after 3 s) and, every
``--transfer-every`` generations, runs one controller on the robot of ``--backend`` (sim: the simulated
hexapod with the reality gap of ``--reality-gap``; emulated: the servo emulator on a pty; hardware: the
description of ``--config``). The repertoire is a map file: ``adapt map info`` reads it too. ``--log FILE``
records every transfer on the robot, with what simulation predicted and what the robot did.

``adapt t-resilience`` searches in the intact self-model while ``--budget`` tests on the damaged robot
teach it which behaviours still work, and returns the best controller measured on the robot.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hal.errors import AdaptError
from learning.progress import ProgressLog, progress_bar
from learning.repertoire import Repertoire
from learning.t_resilience import SELECTIONS, TResilience, TResilienceConfig, TResilienceResult
from learning.tasks import ENDPOINT_SECONDS
from learning.tbr import VARIANTS, TBREvolution, TBRResult
from learning.transferability import MODELS, RobotEpisodes, make_model
from tools import scenarios
from tools.common import (
    LEG,
    REALITY_GAP,
    SEED,
    Result,
    add_command,
    integer,
    real,
    robot_factory_of,
    table,
    to_jsonable,
)
from tools.plots import plot_recovery, plot_repertoire, plot_transferability_map
from tools.trial_logs import add_log_argument, trial_log


def _endpoint_robots() -> tuple[str, ...]:
    """The robots with endpoint controllers to evolve and transfer."""
    return tuple(k for k, s in scenarios.SCENARIOS.items() if s.endpoint_simulator is not None)


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(sub, "tbr", "evolve a behavioural repertoire with TBR-Evolution (or NS / NSLC)", cmd_tbr,
                    description=__doc__)
    p.add_argument("--robot", choices=_endpoint_robots(), default="hexapod")
    _robot_arguments(p)
    p.add_argument("--variant", choices=sorted(VARIANTS), default="tbr",
                   help="tbr (default), tbr-sim (no robot), ns (novelty search), nslc (NS with local competition)")
    p.add_argument("--no-transferability", action="store_true", help="simulation only (same as --variant tbr-sim)")
    p.add_argument("--generations", type=integer(1), default=1000, metavar="G")
    p.add_argument("--pop-size", type=integer(2), default=100, metavar="S")
    p.add_argument("--transfer-every", type=integer(1), default=50, metavar="T", help="generations between transfers")
    p.add_argument("--transfers", type=integer(1), default=None, metavar="N", help="cap on the number of transfers")
    p.add_argument("--rho", type=real(above=0.0), default=None, help="novelty threshold of the archive (m, default 0.05)")
    p.add_argument("--tau", type=real(above=0.0), default=None,
                   help="predicted sim-to-real error (m) below which quality decides replacements (default 0.10)")
    p.add_argument("--model", choices=sorted(MODELS), default="svr", help="transferability regression")
    p.add_argument("--out", required=True, metavar="FILE", help="repertoire file (.npz, map-file format)")
    p.add_argument("--plot", metavar="PNG", help="also plot the repertoire (endpoints and orientations)")
    p.add_argument("--transferability-map", metavar="PNG", help="also plot the transferability map")
    add_log_argument(p)

    p = add_command(sub, "tbr-plot", "plot a repertoire (thesis Fig. 3.4) or its transferability map (Fig. 3.10)",
                    cmd_plot)
    p.add_argument("file", help="repertoire or endpoint map file (.npz)")
    p.add_argument("--out", required=True, metavar="PNG")
    p.add_argument("--kind", choices=("repertoire", "transferability"), default="repertoire")

    p = add_command(sub, "t-resilience", "recover from damage with T-Resilience (self-model + a budget of tests)",
                    cmd_t_resilience, description=__doc__)
    p.add_argument("--robot", choices=_endpoint_robots(), default="hexapod")
    p.add_argument("--damage", default="C4", help="hexapod damage C1..C6 (legs from --leg, or C4:2)")
    p.add_argument("--leg", type=LEG, action="append", default=[],
                   help="damaged leg 0-5 (twice for C5); default leg 0, and legs 0 and 3 for C5")
    _robot_arguments(p, damage=False)
    p.add_argument("--budget", type=integer(1, 10_000), default=25, help="tests on the damaged robot (default 25)")
    p.add_argument("--generations", type=integer(1), default=250, metavar="G")
    p.add_argument("--pop-size", type=integer(2), default=50, metavar="S")
    p.add_argument("--selection", choices=SELECTIONS, default="expected", help="which controller is tested")
    p.add_argument("--model", choices=sorted(MODELS), default="svr")
    p.add_argument("--duration", type=real(above=0.0, high=3600.0), default=ENDPOINT_SECONDS, help="seconds per episode (default 3)")
    p.add_argument("--out", metavar="FILE", help="write the tests and the best controller (JSON)")
    p.add_argument("--plot", metavar="PNG", help="plot the recovery curve")


def _robot_arguments(p: argparse.ArgumentParser, damage: bool = True) -> None:
    p.add_argument("--backend", choices=scenarios.BACKENDS, default="sim",
                   help="the robot transfers run on: sim (reality-gap MuJoCo), emulated (serial), hardware")
    p.add_argument("--config", help="robot description (TOML) for --backend hardware")
    p.add_argument("--port", help="serial port overriding the description's (hardware)")
    p.add_argument("--reality-gap", type=REALITY_GAP, default=None, metavar="SEED[:SEVERITY]",
                   help="seed (and severity, default 1) of the simulated reality gap (default: --seed)")
    p.add_argument("--no-reality-gap", action="store_true", help="the robot is the nominal model")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--nthread", type=integer(1, 1024), default=None, help="simulation threads (default: all cores)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar in a terminal, nor the line every 5 min that a log gets")
    if damage:
        p.set_defaults(damage=None, leg=[])


# --- progress ---------------------------------------------------------------------------------------


def _progress(args: argparse.Namespace, total: int, unit: str) -> tuple[Callable[[int, dict[str, Any]], None], Any]:
    """A progress bar in a terminal or a notebook, a line every few minutes in a log (off with --no-progress)."""
    bar = progress_bar(total, unit=unit, show=False if args.no_progress else None)
    log = ProgressLog(total, args.command, unit) if bar.disable and not args.no_progress else None

    def update(done: int, info: dict[str, Any]) -> None:
        if log is not None:
            log.update(done, ", ".join(f"{k} {v}" for k, v in info.items()))
            return
        bar.n = done
        bar.set_postfix(info, refresh=False)
        bar.refresh()

    return update, bar


def _simulator(duration: float, nthread: int | None, damage: Any = None, kind: str = "hexapod") -> Any:
    """The batched simulator of the robot's endpoint controllers (the self-model of T-Resilience)."""
    return scenarios.scenario(kind).needs("endpoint_simulator")(duration, nthread, damage)


def _transfer_robot(args: argparse.Namespace, duration: float) -> RobotEpisodes:
    return scenarios.transfer_robot(args.robot, robot_factory_of(args), args.backend, args.seed, duration)


# --- adapt tbr ------------------------------------------------------------------------------------------


def cmd_tbr(args: argparse.Namespace) -> Result:
    variant = "tbr-sim" if args.no_transferability and args.variant == "tbr" else args.variant
    options: dict[str, Any] = {"pop_size": args.pop_size, "generations": args.generations,
                               "transfer_every": args.transfer_every, "transfers": args.transfers,
                               "seed": args.seed}
    if args.rho is not None:
        options["rho"] = args.rho
    if args.tau is not None:
        options["tau"] = args.tau
    try:
        config = VARIANTS[variant](**options)
    except ValueError as exc:
        raise AdaptError(f"TBR-Evolution options {options}: {exc}") from None
    robot = _transfer_robot(args, ENDPOINT_SECONDS) if config.transferability else None
    algo = TBREvolution(_simulator(ENDPOINT_SECONDS, args.nthread, kind=args.robot), config, robot,
                        make_model(args.model))
    update, bar = _progress(args, args.generations, "generations")
    with trial_log(args, "tbr") as log:
        try:
            res = algo.run(update)
        finally:
            bar.close()
        if log is not None:  # one trial on the robot per transfer, in order
            for i, t in enumerate(res.transferability.transfers[:log.count]):
                log.annotate(i, generation=t.generation, simulated=t.simulated, measured=t.measured,
                             error_m=-t.score, score=t.score)
    rep = res.repertoire
    rep.metadata.update(robot=args.robot, controller=str(rep.params.shape[1]), duration=ENDPOINT_SECONDS,
                        variant=variant,
                        backend=args.backend if robot else None,
                        reality_gap=None if not robot or args.no_reality_gap else
                        (args.seed if args.reality_gap is None else args.reality_gap))
    rep.save(args.out)
    doc = {"out": args.out, "variant": variant, **rep.summary(), "evaluations": res.evaluations,
           "generations": args.generations, "seconds": rep.metadata.get("seconds")}
    if args.plot:
        plot_repertoire(rep, args.plot)
        doc["plot"] = args.plot
    if args.transferability_map:
        plot_transferability_map(rep, args.transferability_map)
        doc["transferability_map"] = args.transferability_map
    doc["transfer_log"] = _transfer_rows(res)
    if args.log:
        doc["trial_log"] = args.log
    return Result(doc, _tbr_text(doc))


def _transfer_rows(res: TBRResult) -> list[dict[str, Any]]:
    return [{"generation": t.generation, "simulated": t.simulated, "measured": t.measured, "error_m": -t.score}
            for t in res.transferability.transfers]


def _tbr_text(doc: dict[str, Any]) -> str:
    keys = ["variant", "controllers", "sparseness_cm", "orientation_error_deg", "transfers",
            "predicted_within_15cm", "transfers_per_controller", "evaluations", "seconds"]
    rows = [[k, "-" if doc.get(k) is None else doc[k]] for k in keys]
    return table(["measure", "value"], rows) + f"\nwrote {doc['out']}" + (
        f"\ntrial log: {doc['trial_log']}" if doc.get("trial_log") else "")


def cmd_plot(args: argparse.Namespace) -> Result:
    rep = Repertoire.load(args.file)
    if args.kind == "transferability":
        plot_transferability_map(rep, args.out)
    else:
        plot_repertoire(rep, args.out)
    return Result({"file": args.file, "out": args.out, "kind": args.kind, **rep.summary()},
                  f"wrote {args.out} ({args.kind}, {len(rep)} controllers)")


# --- adapt t-resilience -----------------------------------------------------------------------------------


def cmd_t_resilience(args: argparse.Namespace) -> Result:
    try:
        config = TResilienceConfig(budget=args.budget, pop_size=args.pop_size, generations=args.generations,
                                   selection=args.selection, model=args.model, seed=args.seed)
    except ValueError as exc:
        raise AdaptError(f"T-Resilience options: {exc}") from None
    if not args.leg:
        args.leg = list(scenarios.default_legs(args.robot, args.damage)) or args.leg
    self_model = _simulator(args.duration, args.nthread, kind=args.robot)  # the intact robot, never updated
    robot = _transfer_robot(args, args.duration)
    update, bar = _progress(args, args.generations, "generations")
    rows: list[list[Any]] = []

    def on_test(t: Any) -> None:
        rows.append([t.index + 1, t.generation, t.simulated, t.measured, max(0.0, -t.predicted_gap)])

    try:
        res = TResilience(self_model, robot, config).run(on_test, update)
    finally:
        bar.close()
    doc = _t_resilience_doc(args, res)
    if args.out:
        import json

        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(to_jsonable(doc), indent=2) + "\n")
    if args.plot:
        plot_recovery(res, args.plot, f"T-Resilience, {args.damage}")
        doc["plot"] = args.plot
    text = table(["test", "generation", "simulated_m", "measured_m", "predicted_gap_m"], rows)
    text += (f"\nbest measured: {res.best_measured:.3f} m in {args.duration:g} s (test {res.best_test.index + 1} "
             f"of {len(res.tests)}), robot time {res.robot_seconds:.0f} s")
    return Result(doc, text)


def _t_resilience_doc(args: argparse.Namespace, res: TResilienceResult) -> dict[str, Any]:
    return {"damage": args.damage, "legs": args.leg, "backend": args.backend, **res.summary(),
            "duration": args.duration, "speed_m_per_s": res.best_measured / args.duration,
            "best_params": res.best_params, "config": res.config.to_dict(),
            "log": [{"test": t.index + 1, "generation": t.generation, "simulated": t.simulated,
                     "measured": t.measured if math.isfinite(t.measured) else None,
                     "predicted_gap": t.predicted_gap} for t in res.tests]}
