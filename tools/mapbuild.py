"""Building a map: one MAP-Elites run, checkpointed into its file and resumable, whoever starts it
(``adapt map new``, a protocol run of ``adapt experiment``).

The run holds its file for its whole length (a second run on it is refused at its start), saves every
``checkpoint_every`` evaluations and on Ctrl-C, and resumes only what it can finish exactly: the same task,
grid, robot model, engine, seed, batch and operator.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hal.errors import MISSING, AdaptError, ConfigurationError
from learning import mapfile
from learning.archive import Archive, CVTArchive, GridArchive
from learning.evaluation import DaskOptions, make_evaluator
from learning.map_elites import Checkpoint, MapElites, MetricsLog, run_metadata
from learning.tasks import Task
from learning.variation import Variation, named, settings_of
from tools.common import code_version


@dataclass(frozen=True)
class MapRun:
    """What a map run is asked to do. None keeps the task's default (a new run) or the saved run's (a resume)."""

    task: str
    evaluations: int
    seed: int | None = None
    batch: int | None = None
    cvt: int | None = None
    variation: str | None = None
    settings: dict[str, Any] | None = None
    resume: bool = False
    force: bool = False
    checkpoint_every: int = 10_000
    metrics: str | Path | None = None
    workers: int | None = None
    dask: DaskOptions | str | None = None
    progress: bool | None = None
    engine: str = "cpu"


@dataclass
class Built:
    """A finished run: its driver (counts, timing) and where it evaluated."""

    driver: MapElites
    task: Task
    evaluated_on: str
    workers: int


def build_map(out: Path, run: MapRun, make_task: Callable[[], Task]) -> Built:
    """Run (or resume) ``run`` into ``out``; ``make_task`` builds the task's simulator once the saved run,
    if any, has been checked against ``run``."""
    out = Path(out)
    with mapfile.writing(out):
        resumed = _resume(out, run) if run.resume and out.exists() else None
        if resumed is None and out.exists() and not run.force:
            raise AdaptError(f"{out} exists", "pass --resume to continue its run, or --force to start over")
        task = make_task()
        if resumed is not None:
            driver = _check_resumed(out, *resumed, task, run.variation, run.settings)
        else:
            seed = 0 if run.seed is None else run.seed
            operator = _operator(run, task)
            driver = MapElites(_archive(task, run.cvt, seed), operator, seed=seed,
                               batch_size=run.batch or task.batch_size, initial=task.initial_batch)
        default_workers = 1 if run.engine == "warp" else (os.cpu_count() or 1)  # the device is the parallelism
        workers = run.workers if run.workers is not None else default_workers
        code = _code_history(resumed[0].metadata if resumed is not None else {}, driver.evaluations)
        checkpoint = Checkpoint(out, run.checkpoint_every,
                                lambda d: {**run_metadata(task, d, run.evaluations), **code(d.evaluations)})
        callbacks: list[Any] = [checkpoint]
        if run.metrics:
            callbacks.insert(0, MetricsLog(run.checkpoint_every, task.qd_offset, run.metrics))
        with make_evaluator(task, workers=workers, dask=run.dask) as evaluator:
            try:
                driver.run(run.evaluations, evaluator, callbacks=callbacks, progress=run.progress, desc=run.task)
            except KeyboardInterrupt:
                if driver.consistent:
                    checkpoint.save(driver)
                    print(f"saved {driver.evaluations} evaluations to {out}; --resume continues", file=sys.stderr)
                raise
            where = evaluator.describe()
            used = evaluator.workers
        checkpoint.save(driver)
    return Built(driver, task, where, used)


def _code_history(saved: dict[str, Any], start: int) -> Callable[[int], dict[str, Any]]:
    """A map's ``code`` record: the commits its run was built on, each with the evaluations it did
    (``from``, ``to``), the saved map's then this build's (an installed package records none: its
    ``package_version`` says it)."""
    history = list(saved.get("code", []))
    here = code_version()
    if here is None:
        return lambda _: {"code": history} if history else {}
    if history and all(history[-1].get(k) == v for k, v in here.items()):
        start = history.pop()["from"]  # the same code again: one stretch
    return lambda evaluations: {"code": [*history, {**here, "from": start, "to": evaluations}]}


def new_operator(name: str, task: Task, settings: dict[str, Any] | None = None) -> Variation:
    """The operator ``name`` with ``settings`` for a new map of ``task``, tried on the task's parameters before
    any evaluation (ValueError when it lacks a setting or does not run)."""
    operator = named(name, task.variation(), settings)
    operator.check(task.param_dim)
    return operator


def _operator(run: MapRun, task: Task) -> Variation:
    """The operator a new run names, with its settings, tried before any evaluation; a run that names none
    gets the task's default operator with the task's settings for it, under those the run gives."""
    name, settings = run.variation, run.settings
    named_as = f"--variation {name}"
    if name is None:
        name = task.default_variation
        settings = {**task.default_variation_settings.get(name, {}), **(settings or {})}
        named_as = f"{run.task}'s default operator {name} (no --variation given)"
    try:
        operator = new_operator(name, task, settings)
    except ValueError as exc:
        raise AdaptError(f"{named_as}: {exc}", "give --variation-settings only settings the operator "
                         "has, with values it accepts") from None
    return operator


def _resume(out: Path, run: MapRun) -> tuple[mapfile.Map, MapElites]:
    """The run saved in ``out``, checked against the command line before the task's simulator is built."""
    saved = mapfile.load(out)
    if saved.metadata.get("task") != run.task:
        raise ConfigurationError(str(out), "task", saved.metadata.get("task"), run.task, "choose the map's --task")
    driver = MapElites.from_map(saved)
    if run.seed is not None and run.seed != driver.seed:
        raise ConfigurationError(str(out), "seed", run.seed, str(driver.seed), "drop --seed to resume")
    if run.batch is not None and run.batch != driver.batch_size:
        raise ConfigurationError(str(out), "batch_size", run.batch, str(driver.batch_size), "drop --batch to resume")
    if run.cvt is not None and (saved.grid["kind"] != "cvt" or saved.cell_count != run.cvt):
        raise ConfigurationError(str(out), "grid", grid_text(saved.grid), f"cvt {run.cvt} cells (--cvt)",
                                 "drop --cvt to resume")
    return saved, driver


SIMULATORS = {"mujoco": "mujoco", "mujoco_warp": "mujoco-warp"}
"""The simulator versions a map's engine records (key: package), on which alone it continues bit for bit."""


def _check_simulator(out: Path, saved_on: dict[str, Any], current_on: dict[str, Any]) -> None:
    """Refuse to continue a map on another MuJoCo (or MuJoCo Warp) than it was started on: their physics
    differ in the last digits, enough that the continued map is not the one an uninterrupted run makes."""
    for key, package in SIMULATORS.items():
        if key in saved_on and key in current_on and saved_on[key] != current_on[key]:
            raise ConfigurationError(str(out), f"engine.{key}", saved_on[key], f"{current_on[key]} (installed)",
                                     f"pip install {package}=={saved_on[key]} to continue this map bit for bit, "
                                     "or start a new map")


def check_model(out: Path, saved: dict[str, Any], task: Task) -> None:
    """Refuse to continue the map of ``saved`` metadata on another simulator, robot model or engine than the
    task's (``adapt experiment run`` asks this of every map before it builds any)."""
    meta = task.metadata()
    saved_on, current_on = saved.get("engine") or {}, meta.get("engine") or {}
    _check_simulator(out, saved_on, current_on)
    current = meta.get("model_hash")
    if saved.get("model_hash") and current and saved["model_hash"] != current:
        unknown = "mujoco" in current_on and "mujoco" not in saved_on
        raise ConfigurationError(str(out), "model_hash", saved["model_hash"], current,
                                 "the robot model changed since this map was started, or MuJoCo did (the map "
                                 "does not say which MuJoCo made it): install that MuJoCo to continue it, or "
                                 "start a new map" if unknown else
                                 "the robot model changed since this map was started: start a new map")
    saved_engine, current_engine = saved_on.get("engine", "cpu"), current_on.get("engine", "cpu")
    if saved_engine != current_engine:
        raise ConfigurationError(str(out), "engine", saved_engine, current_engine,
                                 f"resume with --engine {saved_engine}: a run's map is reproducible on one engine")


def _check_resumed(out: Path, saved: mapfile.Map, driver: MapElites, task: Task,
                   variation: str | None = None, settings: dict[str, Any] | None = None) -> MapElites:
    """``driver``, unless the task's robot model, grid or parameter range is not the saved run's."""
    check_model(out, saved.metadata, task)
    expected, _ = task.archive().definition()
    keys = ["kind", "bins", "low", "high"] if saved.grid["kind"] == "grid" else []  # a CVT has its own cells
    keys += ["descriptor_dim", "param_dim", "extra_fields", "replacement"]
    for key in keys:
        if saved.grid.get(key) != expected.get(key):
            raise ConfigurationError(str(out), f"grid.{key}", saved.grid.get(key), f"{expected.get(key)!r} "
                                     f"(the {task.name} task's)", "the task changed since this map was started: "
                                     "start a new map")
    operator = task.variation()
    # the operator must be the one named; its settings are the saved run's, even where a default changed since
    if variation is not None and named(variation, operator).config()["operator"] != driver.variation.config()["operator"]:
        raise ConfigurationError(str(out), "state.variation", driver.variation.config()["operator"],
                                 f"--variation {variation}", "drop --variation to resume")
    check_settings(out, driver.variation, settings)
    if driver.variation.low < operator.low or driver.variation.high > operator.high:
        raise ConfigurationError(str(out), "state.variation", f"parameters in [{driver.variation.low:g}, "
                                 f"{driver.variation.high:g}]", f"the {task.name} task's [{operator.low:g}, "
                                 f"{operator.high:g}]", "start a new map")
    return driver


def check_settings(out: Path, operator: Variation, settings: dict[str, Any] | None) -> None:
    """Refuse to resume a run whose operator (``operator``, as saved) does not have the ``settings`` asked for:
    a map is one run of one operator, whatever a default or a config says later."""
    saved = settings_of(operator)
    for key, value in (settings or {}).items():
        if saved.get(key, MISSING) != value:
            raise ConfigurationError(str(out), f"state.variation.{key}", saved.get(key, MISSING), f"{key} {value}, "
                                     "as asked", "a run keeps the settings it started with: resume it with its own "
                                     "(drop --variation-settings, or restore the protocol's [maps.operators]), "
                                     "or start a new map")


def _archive(task: Task, cvt_cells: int | None, seed: int) -> Archive:
    """The task's grid, or a CVT with as many cells over the same ranges and the same rule and extras."""
    grid = task.archive()
    if not cvt_cells:
        return grid
    if not isinstance(grid, GridArchive):
        raise AdaptError(f"task {task.name} has no descriptor ranges to cover with a CVT")
    return CVTArchive.build(cvt_cells, grid.low, grid.high, task.param_dim, seed=seed,
                            extra_fields=grid.extra_fields, replacement=grid.replacement)


def grid_text(grid: dict[str, Any]) -> str:
    if grid["kind"] == "grid":
        return " x ".join(str(b) for b in grid["bins"])
    return f"{grid['kind']} {grid['cells']} cells"
