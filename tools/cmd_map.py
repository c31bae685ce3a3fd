"""``adapt map``: build, inspect, plot and compare behaviour-performance maps (MAP-Elites).

``new`` runs MAP-Elites on a task and writes the map to --out, checkpointing into the same file every
--checkpoint-every evaluations (atomically: a killed run leaves the last checkpoint intact). ``--resume``
continues from that file with the same random state, so a resumed run ends with exactly the map an
uninterrupted one gives; with a larger --evals it extends a finished map (a map of another task, grid or
robot model, or with a damaged driver state, is refused). The run holds --out for its whole length: a
second run on the same file is refused at its start, and only a regular file is ever written. Evaluation
runs in the calling process (--workers 1), in K local processes, or on Dask (--dask tcp://HOST:PORT joins
a scheduler, --dask local:N starts a local cluster of N workers). Offspring come from the task's own
operator (the thesis'), from Iso+LineDD, from CMA-ME's emitters, or, as the control, from random sampling
(--variation). The hexapod's episodes run on the cpu engine (mujoco.rollout) or on MuJoCo Warp (--engine
warp: a GPU, with --batch in the thousands, e.g. 16384; in one process unless --workers says otherwise). A map records its engine, and resumes on it only:
the two engines' physics agree closely but not bit for bit. A legged robot of your own is mapped from its
MuJoCo model and description (``--model FILE --config ROBOT.toml --task duty``: the duty-factor map of its
feet; orientation and endpoint maps too).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from hal.errors import AdaptError
from learning import mapfile
from learning.legged import TASKS as LEGGED_TASKS
from learning.metrics import map_summary, mean_orientation_error, sparseness
from learning.variation import CHOICES, RANGE_FIELDS, from_config, parse_settings, settings_of, settings_text
from tools import scenarios
from tools.common import (
    SEED,
    Result,
    add_command,
    add_dask_arguments,
    add_engine_arguments,
    add_group,
    add_model_arguments,
    dask_options,
    engine_options,
    integer,
    own_robot,
    table,
    to_jsonable,
)
from tools.mapbuild import MapRun, build_map, grid_text

build_task = scenarios.map_task
"""The map task of ``--task`` on its robot's simulator (a name, so that tests can swap the simulator)."""
"""The endpoint map reads the displacement after 3 s, so its episodes stop there (spec 3.3)."""


def register(sub: argparse._SubParsersAction) -> None:
    group = add_group(sub, "map", "build, inspect, plot and compare behaviour-performance maps (MAP-Elites)")

    p = add_command(group, "new", "build a map with MAP-Elites (checkpointed, resumable)", cmd_new,
                    description=__doc__)
    p.add_argument("--task", choices=scenarios.map_task_names() + list(LEGGED_TASKS), required=True,
                   help="the map; duty, orientation and endpoint are those of the robot of --model")
    p.add_argument("--evals", type=integer(1), required=True, metavar="N", help="total evaluations of the run")
    p.add_argument("--out", required=True, metavar="FILE", help="map file (.npz), also the checkpoint")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=integer(1, 1024), default=None, metavar="K",
                       help="local evaluation processes (default: the CPU count; 1 evaluates in-process)")
    add_dask_arguments(p, where)
    p.add_argument("--batch", type=integer(1, 1_000_000), default=None, metavar="B", help="offspring per batch (default 400)")
    p.add_argument("--seed", type=SEED, default=None, metavar="S", help="random seed (default 0)")
    p.add_argument("--cvt", type=integer(2, mapfile.MAX_CELLS), default=None, metavar="CELLS",
                   help="a CVT archive of CELLS cells over the task's descriptor ranges instead of its grid")
    p.add_argument("--variation", choices=CHOICES, default=None,
                   help="how offspring are made: thesis (the thesis' operator), isoline (Iso+LineDD, "
                        "Vassiliades & Mouret 2018), cmame (CMA-ME's improvement emitters, Fontaine et al. 2020: "
                        "CMA-ES searches that learn which directions still fill or improve cells) or random "
                        "(every offspring a fresh random individual: the random-sampling control); default: the task's, cmame with "
                        "sigma0=0.2,optimizing=2 for hexapod-duty (CMA-ME beat isoline and the thesis' operator on "
                        "coverage and QD-score: docs/protocol/report.md; with those settings IT&E adapts further "
                        "from its maps: docs/protocol-tuned/report.md), thesis elsewhere; naming cmame gives its "
                        "own defaults")
    p.add_argument("--variation-settings", type=_settings, default=None, metavar="K=V[,K=V...]",
                   help="change the operator's settings from their defaults, e.g. 'sigma0=0.2,optimizing=2' for "
                        "cmame (emitters: its CMA-ES searches; sigma0: their first step, a fraction of the range; "
                        "optimizing: how many of them climb on performance alone) or 'sigma_line=0.1' for isoline; "
                        "a wrong name lists the operator's settings; without --variation they change the task's "
                        "default's; the map records them and a resumed run keeps them "
                        "(docs/cmame-settings-hexapod.md measures cmame's)")
    p.add_argument("--resume", action="store_true", help="continue the run saved in --out")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out instead of refusing")
    p.add_argument("--checkpoint-every", type=integer(1), default=10_000, metavar="K",
                   help="evaluations between checkpoints (default 10000)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar in a terminal, nor the line every 5 min that a log gets")
    p.add_argument("--metrics", metavar="FILE", help="append the map's measures as JSON lines at every checkpoint")
    add_engine_arguments(p)
    add_model_arguments(p)

    p = add_command(group, "info", "summarise a map file", cmd_info)
    p.add_argument("file")

    p = add_command(group, "plot", "draw a map as a heat map (nested 2-D grids for more dimensions)", cmd_plot)
    p.add_argument("file")
    p.add_argument("--out", required=True, metavar="PNG")

    p = add_command(group, "compare", "compare two maps of the same grid", cmd_compare)
    p.add_argument("a")
    p.add_argument("b")

    p = add_command(group, "export", "write one elite's parameters for `adapt sim run --gait FILE`", cmd_export)
    p.add_argument("file", metavar="MAP")
    p.add_argument("--cell", required=True, metavar="C",
                   help="the grid cell of the elite (the cell column of adapt recover), or best")
    p.add_argument("--out", required=True, metavar="FILE", help=".json (parameters and where they come from) or .npy")


# --- new ------------------------------------------------------------------------------------------


def cmd_new(args: argparse.Namespace) -> Result:
    args.task = _task_name(args)
    out = Path(args.out)
    engine = engine_options(args)
    run = MapRun(args.task, args.evals, seed=args.seed, batch=args.batch, cvt=args.cvt, variation=args.variation,
                 settings=args.variation_settings, resume=args.resume, force=args.force,
                 checkpoint_every=args.checkpoint_every, metrics=args.metrics, workers=args.workers,
                 dask=dask_options(args), progress=False if args.no_progress else None, engine=engine["engine"])
    built = build_map(out, run, lambda: build_task(args.task, **engine))
    doc = {"file": str(out), "task": built.task.name, "evaluated_on": built.evaluated_on,
           **_summary(mapfile.load(out))}
    timing = built.driver.timing
    doc["timing"] = {"total_s": timing.total, "simulate_s": timing.simulate,
                     "overhead_fraction": timing.overhead_fraction(built.workers)}
    return Result(doc, _summary_text(doc))


def _settings(text: str) -> dict[str, Any]:
    try:
        return parse_settings(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _task_name(args: argparse.Namespace) -> str:
    """``--task`` as the registry names it: ``duty`` of a robot of ``--model`` is ``KIND-duty``."""
    own = own_robot(args, args.model)
    if own is not None:
        if args.task not in LEGGED_TASKS:
            raise AdaptError(f"--task {args.task} is a shipped robot's map, and --model names your {own.kind}",
                             f"use --task {' or '.join(LEGGED_TASKS)}")
        return f"{own.kind}-{args.task}"
    if args.task in LEGGED_TASKS:
        raise AdaptError(f"--task {args.task} maps a robot of your own",
                         f"give its --model FILE --config ROBOT.toml, or use the hexapod's hexapod-{args.task}")
    return args.task


# --- info -----------------------------------------------------------------------------------------


def _summary(m: mapfile.Map) -> dict[str, Any]:
    meta = m.metadata
    doc = map_summary(m)
    doc.update(evaluations=m.evaluations, complete=bool(meta.get("complete", False)),
               target_evaluations=meta.get("target_evaluations"), seed=meta.get("seed"),
               controller=meta.get("controller"), model_hash=meta.get("model_hash"),
               performance_name=meta.get("performance"), grid=_grid_doc(m.grid), param_dim=int(m.params.shape[1]),
               package_version=meta.get("package_version"), resumable=m.state is not None,
               engine=meta.get("engine"), variation=(meta.get("variation") or {}).get("operator"),
               variation_settings=_saved_settings(meta.get("variation") or {}), code=meta.get("code"))
    if _is_endpoint_map(m):
        doc["sparseness_cm"] = 100.0 * sparseness(m.descriptors)
        doc["orientation_error_deg"] = mean_orientation_error(m.descriptors, m.extras["yaw"])
    return doc


def _saved_settings(config: dict[str, Any]) -> dict[str, Any]:
    """The settings a map's operator ran with, its defaults filled in as a resume reads them."""
    try:
        return settings_of(from_config(config))
    except ValueError:  # an operator this version does not know: what the map says
        return {k: v for k, v in config.items() if k != "operator" and k not in RANGE_FIELDS}


def _is_endpoint_map(m: mapfile.Map) -> bool:
    return m.descriptors.shape[1] == 2 and "yaw" in m.extras


def _grid_doc(grid: dict[str, Any]) -> dict[str, Any]:
    """The grid for scripts: its kind, cell count and, for a grid, the bins per dimension (a list)."""
    doc = {"kind": grid["kind"], "cells": int(grid["cells"])}
    if grid["kind"] == "grid":
        doc["bins"] = [int(b) for b in grid["bins"]]
    return doc


def _summary_text(doc: dict[str, Any]) -> str:
    keys = ["task", "evaluations", "cells", "filled", "coverage", "qd_score", "best", "mean",
            "sparseness_cm", "orientation_error_deg", "grid", "controller", "variation", "engine", "seed", "complete",
            "code", "evaluated_on"]
    shown = {"grid": grid_text, "engine": _engine_text, "complete": lambda _: _complete_text(doc), "code": _code_text,
             "variation": lambda name: _variation_text(name, doc.get("variation_settings"))}
    rows = [[k, shown.get(k, _fmt)(doc[k])] for k in keys if k in doc]
    if "timing" in doc:
        rows.append(["overhead", f"{100 * doc['timing']['overhead_fraction']:.1f}% of {doc['timing']['total_s']:.1f} s"])
    return table(["", "value"], rows)


def _variation_text(name: str | None, settings: dict[str, Any] | None) -> str:
    """``CMAImprovement (emitters 10, sigma0 0.1, ...)``, or the name alone for an operator with no settings."""
    if not settings:
        return _fmt(name)
    return f"{name} ({settings_text(settings)})"


def _complete_text(doc: dict[str, Any]) -> str:
    """``yes`` or ``no``, with the run's target where the map records it: a checkpoint read mid-run says how
    far it has to go."""
    target = doc.get("target_evaluations")
    if not target:
        return "yes" if doc["complete"] else "no"
    progress = f"{doc['evaluations']:,} of {target:,} evaluations"
    return f"yes ({progress})" if doc["complete"] else f"no: {progress} (a checkpoint: resuming its run continues it)"


def _code_text(history: list[dict[str, Any]] | None) -> str:
    """``3bc561a (0 to 50,000), 8778707 (50,000 to 100,200)``: the commits that built the map, and what each did
    (``-`` for a map that does not say)."""
    if not history:
        return "-"
    parts = [f"not recorded (0 to {history[0]['from']:,})"] if history[0]["from"] else []
    parts += [f"{h['commit']}{' with uncommitted code' if h['changes'] else ''} ({h['from']:,} to {h['to']:,})"
              for h in history]
    return ", ".join(parts)


def _engine_text(engine: dict[str, Any] | None) -> str:
    """``cpu (MuJoCo 4.2.0)`` or ``warp on cuda, 16384 worlds (MuJoCo Warp 4.2.0)`` (``-`` for a map that does
    not say; older maps do not name their MuJoCo)."""
    if not engine:
        return "-"
    where = [f"on {engine['device']}"] if engine.get("device") else []
    where += [f"{engine['worlds']} worlds"] if engine.get("worlds") else []
    text = f"{engine.get('engine', '?')} {', '.join(where)}".strip()
    version = (f"MuJoCo Warp {engine['mujoco_warp']}" if engine.get("mujoco_warp") else
               f"MuJoCo {engine['mujoco']}" if engine.get("mujoco") else "")
    return f"{text} ({version})" if version else text


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return "-" if value is None else str(value)


def cmd_info(args: argparse.Namespace) -> Result:
    m = mapfile.load(args.file)
    doc = {"file": args.file, "task": m.metadata.get("task"), **_summary(m)}
    return Result(doc, _summary_text(doc))


# --- export ---------------------------------------------------------------------------------------


def cmd_export(args: argparse.Namespace) -> Result:
    m = mapfile.load(args.file)
    if len(m) == 0:
        raise AdaptError(f"{args.file} holds no elites", "export from a map that MAP-Elites has filled")
    if args.cell == "best":
        row = int(np.argmax(m.performance))
    else:
        try:
            cell = int(args.cell)
        except ValueError:
            raise AdaptError(f"--cell {args.cell!r} is not a cell", "give a cell index, or best") from None
        rows = np.flatnonzero(m.cells == cell)
        if rows.size == 0:
            raise AdaptError(f"cell {cell} of {args.file} holds no elite",
                             f"choose one of its {len(m)} filled cells (--cell best takes the best)")
        row = int(rows[0])
    out = Path(args.out)
    if out.suffix not in (".json", ".npy"):
        raise AdaptError(f"--out {out}: cannot tell the format", "name a .json or a .npy file")
    doc = {"params": m.params[row], "cell": int(m.cells[row]), "performance": float(m.performance[row]),
           "descriptor": m.descriptors[row], "map": args.file, "task": m.metadata.get("task"),
           "controller": m.metadata.get("controller")}
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix == ".npy":
        np.save(out, m.params[row])
    else:
        out.write_text(json.dumps(to_jsonable(doc), indent=2) + "\n")
    doc["out"] = str(out)
    return Result(doc, f"wrote cell {doc['cell']} of {args.file} ({len(m.params[row])} parameters, performance "
                       f"{doc['performance']:.4g}) to {out}")


# --- compare --------------------------------------------------------------------------------------


def cmd_compare(args: argparse.Namespace) -> Result:
    a, b = mapfile.load(args.a), mapfile.load(args.b)
    if not _same_grid(a, b):
        raise AdaptError(f"{args.a} and {args.b} have different grids ({grid_text(a.grid)} vs "
                         f"{grid_text(b.grid)})", "compare maps of the same task")
    common, ia, ib = np.intersect1d(a.cells, b.cells, return_indices=True)
    diff = b.performance[ib] - a.performance[ia]
    sa, sb = _summary(a), _summary(b)
    doc = {"a": {"file": args.a, **sa}, "b": {"file": args.b, **sb}, "common_cells": int(len(common)),
           "only_a": int(len(a) - len(common)), "only_b": int(len(b) - len(common)),
           "b_better": int(np.count_nonzero(diff > 0)), "a_better": int(np.count_nonzero(diff < 0)),
           "mean_difference_b_minus_a": float(diff.mean()) if len(diff) else None}
    keys = ["evaluations", "filled", "coverage", "qd_score", "best", "mean", "sparseness_cm", "orientation_error_deg"]
    rows = [[k, _fmt(sa.get(k)), _fmt(sb.get(k))] for k in keys if k in sa]
    text = table(["", "A", "B"], rows) + (
        f"\ncells in both {doc['common_cells']}, only in A {doc['only_a']}, only in B {doc['only_b']}; "
        f"in common cells B is better in {doc['b_better']}, A in {doc['a_better']}, "
        f"mean B - A {_fmt(doc['mean_difference_b_minus_a'])}")
    return Result(doc, text)


def _same_grid(a: mapfile.Map, b: mapfile.Map) -> bool:
    keys = ("kind", "cells", "bins", "low", "high", "descriptor_dim")
    if any(a.grid.get(k) != b.grid.get(k) for k in keys):
        return False
    return all(k in b.grid_arrays and np.array_equal(v, b.grid_arrays[k]) for k, v in a.grid_arrays.items())


# --- plot -----------------------------------------------------------------------------------------


def cmd_plot(args: argparse.Namespace) -> Result:
    from tools.plots import figure, save

    m = mapfile.load(args.file)
    fig, (ax,) = figure(1, 8, 7)
    names = list(m.metadata.get("descriptors") or [f"d{i}" for i in range(m.descriptors.shape[1])])
    if m.grid["kind"] != "grid":
        points = ax.scatter(m.descriptors[:, 0], m.descriptors[:, 1], c=m.performance, s=6, cmap="viridis")
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1] if len(names) > 1 else "")
        layout = "scatter"
    elif len(m.grid["bins"]) <= 2:
        points = _heat_map(ax, m, names)
        layout = "heat map"
    else:
        points = _nested(ax, m, names)
        layout = "nested grids"
    fig.colorbar(points, ax=ax, label=m.metadata.get("performance") or "performance")
    s = map_summary(m)
    ax.set_title(f"{m.metadata.get('task', 'map')}: {s['filled']} / {s['cells']} cells, "
                 f"{m.evaluations} evaluations")
    save(fig, args.out)
    return Result({"file": args.file, "out": args.out, "layout": layout}, f"wrote {args.out} ({layout})")


def _image(m: mapfile.Map, bins: list[int]) -> np.ndarray:
    image = np.full(int(np.prod(bins)), np.nan)
    image[m.cells] = m.performance
    return image.reshape(bins)


def _heat_map(ax: Any, m: mapfile.Map, names: list[str]) -> Any:
    bins, low, high = list(m.grid["bins"]), list(m.grid["low"]), list(m.grid["high"])
    if len(bins) == 1:
        bins, low, high, names = bins + [1], low + [0.0], high + [1.0], names + [""]
    image = _image(m, bins)
    shown = ax.imshow(image.T, origin="lower", extent=(low[0], high[0], low[1], high[1]), cmap="viridis",
                      aspect="equal", interpolation="nearest")
    if _is_endpoint_map(m):
        # final orientation of each elite (solid) at its endpoint, the thesis' picture of the map
        step = 0.9 * min((high[0] - low[0]) / bins[0], (high[1] - low[1]) / bins[1])
        yaw = m.extras["yaw"]
        ax.quiver(m.descriptors[:, 0], m.descriptors[:, 1], np.cos(yaw) * step, np.sin(yaw) * step,
                  angles="xy", scale_units="xy", scale=1, pivot="middle", width=0.0025, headwidth=4,
                  headlength=5, color="k")
        ax.plot([0], [0], "r+", markersize=12)
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    return shown


def _nested(ax: Any, m: mapfile.Map, names: list[str]) -> Any:
    """The Nature figure's layout: dimensions (0, 1) choose the big square, (2, 3) the square inside it,
    (4, 5) the cell inside that; rows take the even dimensions, columns the odd ones."""
    bins = list(m.grid["bins"])
    if len(bins) % 2:
        bins.append(1)
        names = names + [""]
    image = _image(m, bins)
    rows = bins[0::2]
    cols = bins[1::2]
    order = [2 * i for i in range(len(rows))] + [2 * i + 1 for i in range(len(cols))]
    flat = image.transpose(order).reshape(int(np.prod(rows)), int(np.prod(cols)))
    shown = ax.imshow(flat, origin="lower", cmap="viridis", interpolation="nearest")
    for level in range(len(rows) - 1):
        row_step, col_step = int(np.prod(rows[level + 1:])), int(np.prod(cols[level + 1:]))
        width = 1.6 / (level + 1)
        for r in range(0, flat.shape[0] + 1, row_step):
            ax.axhline(r - 0.5, color="k", linewidth=width)
        for c in range(0, flat.shape[1] + 1, col_step):
            ax.axvline(c - 0.5, color="k", linewidth=width)
    ax.set_ylabel(" > ".join(names[0::2]))
    ax.set_xlabel(" > ".join(names[1::2]))
    ax.set_xticks([])
    ax.set_yticks([])
    return shown
