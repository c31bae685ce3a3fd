"""``adapt experiment``: the thesis' protocol at scale, from one file, resumable.

``run CONFIG`` builds the protocol's maps (one MAP-Elites run per operator and seed, checkpointed), then runs
every adaptation unit (a map, a damage condition, a real robot: IT&E, the map's best elite, random search and
zero-prior BO, and the estimated oracle), appending each finished unit to OUT/runs.jsonl. Run it again after
an interruption (Ctrl-C, a crash, a larger budget in the file) and it does only what is left: maps resume
from their checkpoints, finished units are kept. ``status CONFIG`` says how far it is and how long the rest
should take; ``report CONFIG`` writes OUT/report.md, its figures and report.json from the data alone.
See bench/protocol/hexapod.toml for the keys; ``step = N`` in [maps] grows the maps together (hexapod-million.toml),
``base = OTHER.toml`` makes a variant on the same maps and robots (hexapod-severity.toml, hexapod-noise.toml),
or, with only how the maps are built in its [maps], on its own maps of the same seeds (arm-20m.toml, hexapod-gpu.toml).
"""

from __future__ import annotations

import argparse
import math
import os

from learning.progress import duration_text
from tools import protocol as protocols
from tools.common import (
    Result,
    add_command,
    add_dask_arguments,
    add_group,
    dask_options,
    integer,
    table,
)
from tools.protocol_report import write_report


def register(sub: argparse._SubParsersAction) -> None:
    group = add_group(sub, "experiment", "run the thesis' protocol from a file: maps, adaptation runs, report")

    p = add_command(group, "run", "run (or continue) a protocol: its maps, then its adaptation units", cmd_run,
                    description=__doc__)
    _common(p)
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=integer(1, 1024), default=None, metavar="K",
                       help="local processes (default: the CPU count; 1 runs everything in this process)")
    add_dask_arguments(p, where)
    p.add_argument("--only", choices=["maps", "adaptation"], help="run one stage only")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (off when stderr is not a tty)")

    p = add_command(group, "status", "how far a protocol is, and an estimate of the time left", cmd_status)
    _common(p)

    p = add_command(group, "report", "write OUT/report.md, its figures and report.json from the protocol's data",
                    cmd_report)
    _common(p)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", metavar="CONFIG", help="the protocol file (TOML), e.g. bench/protocol/hexapod.toml")
    p.add_argument("--out", metavar="DIR", help="where its maps, runs and report go (default: the file's out)")


def cmd_run(args: argparse.Namespace) -> Result:
    plan = protocols.load(args.config, args.out)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    stages = [args.only] if args.only else ["maps", "adaptation"]
    doc = protocols.run(plan, workers=workers, dask=dask_options(args), stages=stages,
                        progress=False if args.no_progress else None)
    lines = [f"protocol {doc['protocol']} in {doc['out']}"]
    for m in doc.get("maps", []):
        lines.append(f"  map {m['map']}: {m['evaluations']} evaluations{'' if m['ran'] else ' (already built)'}")
    if "units" in doc:
        lines.append(f"  adaptation: ran {doc['ran']}, kept {doc['already']} of {doc['units']} units")
    lines.append(f"  {doc['wall_s']:.0f} s; adapt experiment report {args.config} writes the report")
    return Result(doc, "\n".join(lines))


def cmd_status(args: argparse.Namespace) -> Result:
    doc = protocols.status(protocols.load(args.config, args.out))
    rows = [[m["map"], f"{m['evaluations']:,} / {m['target']:,}" + (
        f" ({m['evaluations_per_s']:.0f} evaluations/s)" if not math.isnan(m["evaluations_per_s"]) else "")]
        for m in doc["maps"]]
    if doc["maps_eta_s"] > 0 and not math.isnan(doc["maps_eta_s"]):
        rows.append(["time left (maps)", f"{duration_text(doc['maps_eta_s'])} at each map's latest speed"])
    if doc["sweeps"]:  # before the first of the units that need them
        rows.append(["damaged-simulator sweeps", f"{doc['sweeps_done']} / {doc['sweeps']} (every elite, per map "
                     "and damage)"])
    rows.append(["adaptation units", f"{doc['done']} / {doc['units']}"])
    if not math.isnan(doc["eta_s"]):
        rows.append(["time left (adaptation)", f"{duration_text(doc['eta_s'])} at {doc['unit_wall_s']:.0f} s per unit"
                     " in one process"])
    return Result(doc, table(["", "done"], rows))


def cmd_report(args: argparse.Namespace) -> Result:
    plan = protocols.load(args.config, args.out)
    doc = write_report(plan)
    return Result({"report": doc["files"]}, "wrote " + ", ".join(doc["files"]))
