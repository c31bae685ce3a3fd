"""The thesis' damage-recovery protocol as one resumable experiment (``adapt experiment run CONFIG``).

A protocol (a TOML file, see ``bench/protocol/hexapod.toml``) has two stages:

* **maps**: one MAP-Elites run per operator and seed (``[maps]``), each checkpointed into
  ``OUT/maps/TASK-VARIATION-seedS.npz`` with its curve in ``.metrics.jsonl`` beside it: the operator
  comparison and the independent maps the robot adapts from (``[maps.operators]`` names an operator with
  settings of its own, so that two settings of one operator are compared as two operators);
* **adaptation**: for every map the robot adapts from (the maps of each operator of ``[adaptation]``, and the
  maps of another behaviour descriptor of ``[descriptor]`` on their conditions), every damage condition and
  every run, a fresh "real robot"
  (the seeded reality gap at ``severity``, the same robot for all conditions of a map's run) on which IT&E and
  its baselines run through the HAL, each with its own fixed budget: the map's best elite without adaptation
  (1 trial), random search over the map and BO with a zero prior (``baseline_trials`` each). The oracle is
  estimated: the ``oracle_top`` elites the damaged simulator ranks highest (the learning simulator with the
  damage, swept once per map and condition, ``OUT/sweeps/``) measured on the run's real robot.

Finished units are appended to ``OUT/runs.jsonl`` as they end, so an interrupted protocol continues where it
stopped; a unit whose map, settings or seed changed is run again. Units run in this process, in local worker
processes or on Dask.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import difflib
import hashlib
import json
import math
import os
import re
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from hal.errors import AdaptError, ConfigurationError
from learning import mapfile
from learning.archive import Elites
from learning.evaluation import DaskOptions, dask_client, process_pool
from learning.ite import Recovery, RobotTrials, random_search, recover, try_cells
from learning.map_elites import MapElites, batch_end
from learning.progress import ProgressLog, progress_bar
from learning.variation import CHOICES
from tools import scenarios
from tools.common import engine_keywords, provenance_text, run_provenance, to_jsonable
from tools.mapbuild import MapRun, build_map, check_model, check_settings, new_operator

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

METHODS = ("ite", "best", "random", "zero_prior")
"""IT&E and its baselines, in the order the reports show them."""


# --- the protocol file ----------------------------------------------------------------------------


# What a variant's [maps] may change: how its maps are built, not their task, operators or seeds; the first
# three make them other maps than the base's.
BUILD_KEYS = ("evaluations", "batch", "engine", "checkpoint_every", "step", "device", "worlds")


@dataclass(frozen=True)
class MapsPlan:
    """``[maps]``: one MAP-Elites run per operator and seed, all of ``evaluations`` evaluations."""

    task: str = "hexapod-duty"
    variations: tuple[str, ...] = ("thesis",)
    seeds: tuple[int, ...] = (1, 2, 3)
    evaluations: int = 15_000
    checkpoint_every: int = 1_000
    step: int = 0  # > 0: every map this many evaluations further in turn (equal budgets whenever it stops)
    batch: int | None = None
    engine: str = "cpu"  # or "warp" (MuJoCo Warp: a GPU, with a batch in the thousands)
    device: str = ""  # warp: cuda, cuda:N or cpu ("": a GPU if Warp sees one)
    worlds: int | None = None  # warp: episodes stepped together (None: as many as fit)
    operators: dict[str, Any] = field(default_factory=dict)  # [maps.operators]: labels of operators with settings

    def engine_options(self) -> dict[str, Any]:
        """``sim.BatchSimulator``'s engine keywords."""
        return engine_keywords(self.engine, self.device or None, self.worlds)

    def operator(self, variation: str) -> tuple[str, dict[str, Any]]:
        """The operator a name of ``variations`` builds its maps with, and its settings: a label of
        ``[maps.operators]`` (e.g. ``cmame-optimizing = { operator = "cmame", optimizing = 2 }``), else the
        operator of that name with its defaults."""
        settings = dict(self.operators.get(variation, {"operator": variation}))
        return settings.pop("operator"), settings


@dataclass(frozen=True)
class AdaptationPlan:
    """``[adaptation]``: which maps the robot adapts from, the conditions, runs and budgets."""

    variations: tuple[str, ...] = ("thesis",)  # the first is the reference the others are compared with
    seeds: tuple[int, ...] = ()  # the maps of these seeds (none given: every seed of [maps])
    conditions: tuple[str, ...] = ("C1", "C2", "C3", "C4", "C5", "C6")
    runs: int = 5
    severity: float = 1.0
    baseline_trials: int = 20
    oracle_top: int = 20
    max_trials: int | None = None  # None: the task's M-BOA setting (thesis)
    settle: float = 1.0
    noise: float = 0.0  # the GP's noise variance for IT&E and zero-prior BO (0: the task's, thesis 0.001)
    right_capsized: bool = True  # a robot that turned over is set back on its feet before its next trial


@dataclass(frozen=True)
class DescriptorPlan:
    """``[descriptor]``: IT&E also adapts from maps of another behaviour descriptor, on some conditions, with
    the real robots, seeds and budgets of ``[adaptation]`` (thesis Fig. 4.9: C1 and C3 from body-orientation
    maps). Its maps are built with the settings of ``[maps]``."""

    task: str = ""  # a map task of the same robot, e.g. hexapod-orientation ("": none)
    variation: str = "thesis"
    seeds: tuple[int, ...] = ()  # none given: the seeds of [adaptation]
    evaluations: int = 0  # 0: those of [maps]
    conditions: tuple[str, ...] = ("C1", "C3")


@dataclass(frozen=True)
class Source:
    """Maps the robot adapts from: one task and operator, one map per seed, tried on ``conditions``."""

    task: str
    variation: str
    seeds: tuple[int, ...]
    evaluations: int
    conditions: tuple[str, ...]

    @property
    def name(self) -> str:
        return f"{self.task}/{self.variation}"


@dataclass(frozen=True)
class Protocol:
    name: str
    seed: int
    out: Path
    source: Path
    maps: MapsPlan = field(default_factory=MapsPlan)
    adaptation: AdaptationPlan = field(default_factory=AdaptationPlan)
    descriptor: DescriptorPlan = field(default_factory=DescriptorPlan)
    base: Path | None = None  # a variant's base protocol file: its robots, and its maps unless the variant
    # builds its own
    maps_dir: Path | None = None  # where the maps and sweeps live (None: ``out``)

    @property
    def shared(self) -> Path:
        """The folder of the maps and of the damaged simulator's sweeps of them."""
        return self.maps_dir or self.out

    def map_path(self, variation: str, seed: int, task: str | None = None) -> Path:
        return self.shared / "maps" / f"{task or self.maps.task}-{variation}-seed{seed}.npz"

    def metrics_path(self, variation: str, seed: int, task: str | None = None) -> Path:
        return self.map_path(variation, seed, task).with_suffix(".metrics.jsonl")

    @property
    def sources(self) -> list[Source]:
        """What the robot adapts from: each operator of ``[adaptation]`` (the first is the reference), then
        ``[descriptor]``'s maps."""
        a, d = self.adaptation, self.descriptor
        seeds = a.seeds or self.maps.seeds
        out = [Source(self.maps.task, v, seeds, self.maps.evaluations, a.conditions) for v in a.variations]
        if d.task:
            out.append(Source(d.task, d.variation, d.seeds or seeds, d.evaluations or self.maps.evaluations,
                              d.conditions))
        return out

    @property
    def builds(self) -> list[tuple[str, str, int, int]]:
        """Every map the maps stage builds, as (task, variation, seed, evaluations): ``[maps]``' operator
        comparison, then ``[descriptor]``'s maps."""
        out = [(self.maps.task, v, s, self.maps.evaluations) for v in self.maps.variations for s in self.maps.seeds]
        if self.descriptor.task:
            d = self.sources[-1]
            out += [(d.task, d.variation, s, d.evaluations) for s in d.seeds]
        return out

    @property
    def runs_path(self) -> Path:
        return self.out / "runs.jsonl"

    def sweep_path(self, map_path: Path, condition: str) -> Path:
        return self.shared / "sweeps" / f"{map_path.stem}-{condition.replace(':', '-').replace(',', '-')}.npz"


def load(path: str | Path, out: str | Path | None = None) -> Protocol:
    """The protocol in ``path``: unknown keys, wrong types and impossible values are one-line errors that
    name the key. ``out`` (else the file's ``out``, relative to the file, else a folder named after it
    beside it) is where everything it makes goes. A file with ``base = "OTHER.toml"`` is a variant of that
    protocol: the same maps, read from (and built into) the base's folder, with the base's ``[adaptation]``
    and ``[descriptor]`` keys it does not set itself (e.g. another severity of the reality gap). A variant's
    ``[maps]`` may change only how the maps are built (:data:`BUILD_KEYS`: their budget, batch, engine): it
    then builds the base's maps, with their seeds, in its own folder and adapts from them on the base's
    robots."""
    path = Path(path)
    data = _read(path)
    source = str(path)
    _known(source, "", data, ["name", "seed", "out", "base", "maps", "adaptation", "descriptor"])
    base = None
    if "base" in data:
        if not isinstance(data["base"], str):
            raise ConfigurationError(source, "base", data["base"], "a protocol file, relative to this one")
        keys = data.get("maps", {})
        other = [key for key in keys if key not in BUILD_KEYS] if isinstance(keys, dict) else []
        if other:
            raise ConfigurationError(source, f"maps.{other[0]}", data["maps"][other[0]],
                                     f"only how the maps are built ({', '.join(BUILD_KEYS)}) in a variant's [maps]: "
                                     "it builds the maps of its base", f"change it in {data['base']}, or remove base")
        base = load(path.parent / data["base"])
        if base.base is not None:
            raise ConfigurationError(source, "base", data["base"], "a protocol that is not itself a variant",
                                     f"use {base.base.name} as the base")
    maps = _section(source, "maps", data.get("maps", {}), MapsPlan, base and base.maps)
    own_maps = base is None or "maps" in data
    adaptation = _section(source, "adaptation", data.get("adaptation", {}), AdaptationPlan, base and base.adaptation)
    descriptor = _section(source, "descriptor", data.get("descriptor", {}), DescriptorPlan, base and base.descriptor)
    _check(source, maps, adaptation, descriptor)
    seed = data.get("seed", 0 if base is None else base.seed)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigurationError(source, "seed", seed, "a whole number >= 0")
    where = out if out is not None else data.get("out")
    folder = Path(where) if where is not None else path.with_suffix("")
    if where is not None and out is None and not folder.is_absolute():
        folder = Path(os.path.normpath(path.parent / folder))
    protocol = Protocol(str(data.get("name", path.stem)), seed, folder, path, maps, adaptation, descriptor,
                        None if base is None else base.source, None if own_maps else base.out)
    if base is not None:
        if own_maps and all(getattr(maps, key) == getattr(base.maps, key) for key in BUILD_KEYS[:3]):
            raise ConfigurationError(source, "maps", data["maps"], "evaluations, a batch or an engine other than "
                                     "the base's", "remove [maps] to adapt from the base's own maps")
        theirs = {b[:3] if own_maps else b for b in base.builds}
        extra = [b for b in protocol.builds if (b[:3] if own_maps else b) not in theirs]
        if extra:
            task, variation, map_seed, evaluations = extra[0]
            raise ConfigurationError(source, "descriptor", f"{task}-{variation}-seed{map_seed} at {evaluations:,}",
                                     f"maps that {data['base']} builds", "set them in the base protocol")
        if protocol.out == base.out:
            raise ConfigurationError(source, "out", str(folder), f"a folder other than its base's ({base.out})")
    return protocol


def _read(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text())
    except OSError as exc:
        raise AdaptError(f"cannot read the protocol {path}: {exc.strerror}", "give a protocol file, e.g. "
                         "bench/protocol/hexapod.toml") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise AdaptError(f"{path} is not valid TOML ({exc})", "fix the file") from exc


def _known(source: str, prefix: str, data: Mapping[str, Any], allowed: Sequence[str]) -> None:
    for key in data:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
            raise ConfigurationError(source, prefix + key, key, f"one of {', '.join(allowed)}",
                                     f"did you mean {close[0]!r}?" if close else "remove it")


_KINDS = {int: "whole number", float: "number", str: "string", bool: "boolean"}


def _section(source: str, name: str, data: Any, plan: type, defaults: Any = None) -> Any:
    """The section ``name`` as a ``plan``: the file's keys over ``defaults`` (else the plan's own)."""
    if not isinstance(data, dict):
        raise ConfigurationError(source, name, data, "a table")
    defaults = defaults or plan()
    fields = list(asdict(defaults))
    _known(source, f"{name}.", data, fields)
    values = {}
    for key in fields:
        default = getattr(defaults, key)
        if key not in data:
            continue
        value = data[key]
        if isinstance(default, tuple):
            if not isinstance(value, list) or not value:
                raise ConfigurationError(source, f"{name}.{key}", value, "a non-empty list")
            value = tuple(value)
            kind = type(default[0]) if default else int
            if not all(isinstance(v, kind) and not isinstance(v, bool) for v in value):
                raise ConfigurationError(source, f"{name}.{key}", list(value), f"a list of {_KINDS[kind]}s")
        elif isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        elif default is None:
            if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 1):
                raise ConfigurationError(source, f"{name}.{key}", value, "a whole number >= 1")
        elif not isinstance(value, type(default)) or isinstance(value, bool) != isinstance(default, bool):
            raise ConfigurationError(source, f"{name}.{key}", value, f"a {_KINDS[type(default)]}")
        values[key] = value
    return replace(defaults, **values)


LABEL = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")


def _check_operators(source: str, maps: MapsPlan, descriptor: DescriptorPlan) -> None:
    """``[maps.operators]``: each label a file-name word of its own, naming an operator and settings of plain
    values, used by ``variations`` or ``[descriptor]``. Whether the operator has those settings is asked once the task is built,
    before any map is (``build_maps``)."""
    for label, entry in maps.operators.items():
        key = f"maps.operators.{label}"
        if not LABEL.fullmatch(label) or label in CHOICES:
            raise ConfigurationError(source, key, label, "a label of letters, digits, - and _ that is not an "
                                     f"operator's own name ({', '.join(CHOICES)})")
        if not isinstance(entry, dict) or entry.get("operator") not in CHOICES:
            raise ConfigurationError(source, f"{key}.operator", entry.get("operator") if isinstance(entry, dict)
                                     else entry, f"one of {', '.join(CHOICES)}, with the settings beside it")
        for name, value in entry.items():
            if not isinstance(value, (int, float, str)):
                raise ConfigurationError(source, f"{key}.{name}", value, "a number or a string")
        if label not in (*maps.variations, descriptor.variation):
            raise ConfigurationError(source, key, label, f"a label that maps.variations uses "
                                     f"({', '.join(maps.variations)}) or descriptor.variation",
                                     "add it to variations, or remove it")


def _check(source: str, maps: MapsPlan, adaptation: AdaptationPlan, descriptor: DescriptorPlan) -> None:
    for key, value, low in (("maps.evaluations", maps.evaluations, 1), ("maps.checkpoint_every", maps.checkpoint_every, 1),
                            ("maps.step", maps.step, 0),
                            ("adaptation.runs", adaptation.runs, 1), ("adaptation.baseline_trials",
                                                                      adaptation.baseline_trials, 1),
                            ("adaptation.oracle_top", adaptation.oracle_top, 1),
                            ("descriptor.evaluations", descriptor.evaluations, 0)):
        if value < low:
            raise ConfigurationError(source, key, value, f"a whole number >= {low}")
    if adaptation.runs > 100:
        raise ConfigurationError(source, "adaptation.runs", adaptation.runs, "at most 100 runs per map and condition")
    if maps.engine not in ("cpu", "warp"):
        raise ConfigurationError(source, "maps.engine", maps.engine, "cpu or warp")
    if maps.engine == "cpu" and (maps.device or maps.worlds is not None):
        raise ConfigurationError(source, "maps.device" if maps.device else "maps.worlds", maps.device or maps.worlds,
                                 "nothing on the cpu engine", "set engine = \"warp\", or remove it")
    if not (math.isfinite(adaptation.severity) and adaptation.severity >= 0):
        raise ConfigurationError(source, "adaptation.severity", adaptation.severity, "a number >= 0")
    if not (math.isfinite(adaptation.noise) and adaptation.noise >= 0):
        raise ConfigurationError(source, "adaptation.noise", adaptation.noise, "a variance >= 0 (0: the task's)")
    if not (math.isfinite(adaptation.settle) and adaptation.settle >= 0):
        raise ConfigurationError(source, "adaptation.settle", adaptation.settle, "seconds >= 0")
    _check_operators(source, maps, descriptor)
    for key, variations in (("maps.variations", maps.variations), ("descriptor.variation", (descriptor.variation,))):
        for variation in variations:
            if variation not in CHOICES and variation not in maps.operators:
                raise ConfigurationError(source, key, variation, f"one of {', '.join(CHOICES)}"
                                         + "".join(f", {label}" for label in maps.operators))
    if not set(adaptation.seeds) <= set(maps.seeds):
        raise ConfigurationError(source, "adaptation.seeds", list(adaptation.seeds),
                                 f"seeds of the maps ({', '.join(map(str, maps.seeds))})")
    for variation in adaptation.variations:
        if variation not in maps.variations:
            raise ConfigurationError(source, "adaptation.variations", variation,
                                     f"one of the maps' variations ({', '.join(maps.variations)})")
    if maps.task not in scenarios.map_task_names():
        raise ConfigurationError(source, "maps.task", maps.task, f"one of {', '.join(scenarios.map_task_names())}")
    for key, values in (("maps", (*maps.seeds, *maps.variations)), ("adaptation", adaptation.variations),
                        ("descriptor.seeds", descriptor.seeds)):
        if len(set(values)) != len(values):
            raise ConfigurationError(source, key, "a repeated seed or variation", "each once")
    kind = scenarios.task_scenario(maps.task).kind
    if descriptor.task:
        tasks = [t for t in scenarios.map_task_names() if t != maps.task and scenarios.task_scenario(t).kind == kind]
        if descriptor.task not in tasks:
            raise ConfigurationError(source, "descriptor.task", descriptor.task,
                                     f"another map task of the {kind} ({', '.join(tasks) or 'none'})")
        measures = [scenarios.map_task(t).performance_name for t in (maps.task, descriptor.task)]
        if measures[0] != measures[1]:  # IT&E's trials measure the [maps] task's performance
            raise ConfigurationError(source, "descriptor.task", descriptor.task,
                                     f"a map task whose performance is {measures[0]} (it has {measures[1]})")
    for key, conditions in (("adaptation.conditions", adaptation.conditions),
                            ("descriptor.conditions", descriptor.conditions if descriptor.task else ())):
        for condition in conditions:
            try:
                condition_name(kind, condition)
            except (AdaptError, ValueError) as exc:
                raise ConfigurationError(source, key, condition, f"a damage condition of the {kind} "
                                         f"({exc})") from None


def condition_name(kind: str, text: str) -> str:
    """The condition with its legs: ``C4`` is the scenario's default leg (``C4:0``), ``C4:2`` stays."""
    if text == "C1":
        return "C1"
    damage = scenarios.parse_damage(kind, text, scenarios.default_legs(kind, text))
    parts = damage if isinstance(damage, (list, tuple)) else [damage]
    return "+".join(str(getattr(part, "name", part)) for part in parts)


# --- the units of work ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Unit:
    """One adaptation run: one map, one condition, one real robot."""

    map: str  # the map file
    map_evaluations: int
    condition: str  # with its legs, e.g. C4:0
    run: int
    robot: int  # the real robot's seed (its reality gap)
    seed: int  # the methods' and the trials' randomness
    settings: dict[str, Any]
    source: str = ""  # the Source it adapts from (not in the key: the map file names it)
    target: tuple[float, ...] | None = None  # a reaching robot's target (None: the hexapod walks)

    @property
    def key(self) -> str:
        """What identifies a finished unit in ``runs.jsonl``: a changed map, setting or seed is a new unit."""
        digest = hashlib.sha1(json.dumps(self.settings, sort_keys=True).encode()).hexdigest()[:10]
        key = f"{Path(self.map).name}@{self.map_evaluations}/{self.condition}/run{self.run}/s{self.seed}/{digest}"
        return key if self.target is None else key + "/t" + ",".join(f"{v:.4f}" for v in self.target)


def units(protocol: Protocol) -> list[Unit]:
    """Every adaptation run of the maps that have their evaluations (a map still being built has none yet).
    A map's seed and a run number give one real robot, the same for every condition and every source, and a
    condition gives the same trial seed in every source: IT&E from two sources is paired robot by robot. A
    reaching robot's run also has its target, drawn from the same seeds."""
    a = protocol.adaptation
    kind = scenarios.task_scenario(protocol.maps.task).kind
    reach = scenarios.reaches(kind)
    settings = {"severity": a.severity, "baseline_trials": a.baseline_trials, "oracle_top": a.oracle_top,
                "max_trials": a.max_trials, "settle": a.settle}
    if a.noise:
        settings["noise"] = a.noise  # only when set, so that the units of the task's noise keep their keys
    if a.right_capsized:  # only when set: the units run before trials righted a robot (false) keep their keys
        settings["right_capsized"] = True
    order: list[str] = []  # every condition once, those of [adaptation] first (their index is in the seed)
    for source in protocol.sources:
        order += [c for c in (condition_name(kind, text) for text in source.conditions) if c not in order]
    out = []
    for source in protocol.sources:
        for map_seed in source.seeds:
            path = protocol.map_path(source.variation, map_seed, source.task)
            if not path.exists():
                continue
            evaluations = mapfile.load(path).evaluations
            if evaluations < source.evaluations:
                continue
            for text in source.conditions:
                condition = condition_name(kind, text)
                c = order.index(condition)
                for r in range(a.runs):
                    robot = (protocol.seed * 1_000 + map_seed) * 100 + r
                    target = (tuple(float(v) for v in scenarios.reach_targets(
                        1, np.random.default_rng([protocol.seed, map_seed, r]))[0]) if reach else None)
                    out.append(Unit(str(path), evaluations, condition, r, robot, robot * 10 + c, settings,
                                    source.name, target))
    return out


def finished(protocol: Protocol) -> dict[str, dict[str, Any]]:
    """The units already in ``runs.jsonl`` by key (a torn last line, from a crash, is ignored)."""
    done: dict[str, dict[str, Any]] = {}
    if not protocol.runs_path.exists():
        return done
    for line in protocol.runs_path.read_text().splitlines():
        try:
            doc = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(doc, dict) and "key" in doc:
            done[doc["key"]] = doc
    return done


@lru_cache(maxsize=8)
def _map(path: str, evaluations: int) -> mapfile.Map:
    m = mapfile.load(path)
    if m.evaluations != evaluations:
        raise AdaptError(f"{path} changed while the protocol ran ({m.evaluations} evaluations, "
                         f"{evaluations} expected)", "run the protocol again")
    return m


def _damage(kind: str, condition: str) -> Any:
    return None if condition == "C1" else scenarios.parse_damage(kind, condition)


def sweep(map_file: str, evaluations: int, condition: str) -> np.ndarray:
    """Every elite of the map on the damaged learning simulator: the hexapod's forward displacement (NaN if
    invalid), the arm's end-effector position."""
    m = _map(map_file, evaluations)
    kind = str(m.metadata.get("robot"))
    task = scenarios.trial_task(kind, m.metadata)
    return scenarios.damaged_outcomes(kind, Elites.of(m), _damage(kind, condition), task.duration)


def _intact_outcomes(m: mapfile.Map) -> np.ndarray:
    """C1's table: the map's own performance, or for a reaching robot its end-effector descriptors."""
    return m.descriptors[:, :2] if scenarios.reaches(str(m.metadata.get("robot"))) else m.performance


def run_unit(unit: Unit, ranking: np.ndarray) -> dict[str, Any]:
    """IT&E and the baselines on the unit's real robot, each from a fresh robot of the same seed, and the
    estimated oracle (the ``oracle_top`` elites ``ranking`` puts first, measured on that robot)."""
    start = time.perf_counter()
    s = unit.settings
    m = _map(unit.map, unit.map_evaluations)
    elites = Elites.of(m)
    kind = str(m.metadata.get("robot"))
    task = scenarios.trial_task(kind, m.metadata, unit.target)
    config = task.config if s["max_trials"] is None else task.config.with_(max_trials=s["max_trials"])
    if s.get("noise"):
        config = config.with_(noise=s["noise"])
    damage = _damage(kind, unit.condition)
    gap = f"{unit.robot}:{s['severity']:g}"
    make = scenarios.robot_factory(kind, "sim", damage, gap)

    def on_robot(method: Callable[[RobotTrials], Recovery]) -> dict[str, Any]:
        with make(unit.seed) as robot:
            robot.enable()
            result = method(RobotTrials(robot, elites, task, settle=s["settle"],
                                        right_capsized=s.get("right_capsized", False)))
        return _recovery_doc(result)

    budget = s["baseline_trials"]
    best_cell = int(np.argmax(task.prior(elites)))  # the hexapod's best elite; the arm's nearest to the target
    methods = {
        "ite": on_robot(lambda t: recover(t, elites, task, config=config, seed=unit.seed)),
        "best": on_robot(lambda t: try_cells(t, [best_cell], "best")),
        "random": on_robot(lambda t: random_search(t, elites, budget, seed=unit.seed)),
        "zero_prior": on_robot(lambda t: recover(t, elites, task, prior="zero", seed=unit.seed, config=config.with_(
            alpha=None, threshold=None, max_trials=budget))),
    }
    scores = np.asarray(ranking, dtype=float)
    if unit.target is not None:  # end-effector positions: minus the distance to the target
        scores = -np.linalg.norm(scores - np.asarray(unit.target), axis=1)
    ranked = np.argsort(-np.nan_to_num(scores, nan=-np.inf), kind="stable")
    top = np.sort(ranked[: s["oracle_top"]])
    if unit.target is None:
        measured = scenarios.batched_oracle(kind, elites.subset(top), damage, gap, task.duration).scores
    else:  # the arm has no batched simulator: its candidates are tried one by one on the robot
        log = on_robot(lambda t: try_cells(t, top.tolist(), "oracle"))["log"]
        measured = np.asarray([np.nan if v is None else v for _, v, _ in log], dtype=float)
    oracle_best = float(np.nanmax(measured)) if np.isfinite(measured).any() else math.nan
    oracle_cell = int(top[int(np.nanargmax(measured))]) if np.isfinite(measured).any() else None
    doc = {"key": unit.key, **asdict(unit), "map": Path(unit.map).name, "kind": kind, "gap": gap, "damage": unit.condition,
           "elites": len(elites), "methods": methods,
           "oracle": {"best": oracle_best, "cell": oracle_cell, "measured": len(top),
                      "simulated_best": float(np.nanmax(scores))},
           "wall_s": time.perf_counter() - start}
    if config.threshold is not None:
        doc["threshold"] = config.threshold  # success: a trial at least this good (the arm: within 5 cm)
    return doc


def _recovery_doc(result: Recovery) -> dict[str, Any]:
    """A method's run as the report needs it: its result and its trials (cell, measured, robot seconds)."""
    righted = sum(t.righted for t in result.trials)  # trials that began by setting a capsized robot back up
    return {"trials": result.count, "best": result.best if math.isfinite(result.best) else None,
            "best_cell": result.best_cell, "robot_seconds": result.robot_seconds, "stopped": result.stopped,
            "log": [[t.cell, t.measured, t.elapsed] for t in result.trials], **({"righted": righted} if righted else {})}


# --- running --------------------------------------------------------------------------------------


@contextlib.contextmanager
def executor(workers: int, dask: DaskOptions | str | None) -> Iterator[cf.Executor | None]:
    """Where units run: None (this process), ``workers`` local processes, or a Dask cluster."""
    if dask:
        client, owned = dask_client(dask)
        try:
            yield client.get_executor()
        finally:
            for resource in owned:
                resource.close()
    elif workers > 1:
        pool = process_pool(workers)
        try:
            yield pool
        finally:
            pool.shutdown(wait=False, cancel_futures=True)
    else:
        yield None


def _run_all(pool: cf.Executor | None, jobs: Sequence[tuple[Callable[..., Any], tuple[Any, ...]]],
             done: Callable[[int, Any], None], desc: str, show: bool | None) -> None:
    """Run ``jobs`` (function, arguments), calling ``done(index, result)`` in this process as each ends. A
    progress bar in a terminal; elsewhere (a log file) one line per job with the time left."""
    bar = progress_bar(len(jobs), desc, "run", 0, show)
    log = ProgressLog(len(jobs), desc, "done", every=0) if bar.disable else None
    count = [0]  # a hidden bar counts nothing

    def finish(i: int, result: Any) -> None:
        done(i, result)
        bar.update(1)
        count[0] += 1
        if log is not None:
            log.update(count[0])

    try:
        if pool is None:
            for i, (fn, args) in enumerate(jobs):
                finish(i, fn(*args))
            return
        futures = {pool.submit(fn, *args): i for i, (fn, args) in enumerate(jobs)}
        try:
            for future in cf.as_completed(futures):
                finish(futures[future], future.result())
        finally:
            for future in futures:
                future.cancel()
    finally:
        bar.close()


def build_maps(protocol: Protocol, workers: int, dask: DaskOptions | str | None, progress: bool | None,
               log: Callable[[str], None]) -> list[dict[str, Any]]:
    """Every map of ``[maps]`` and ``[descriptor]`` to its evaluations (resuming what exists); what each
    holds afterwards. With ``step``, the maps grow together, ``step`` evaluations at a time, so that a long
    build stopped at any point leaves them at about equal budgets."""
    plan = protocol.maps
    tasks: dict[str, Any] = {}  # each task's simulator, built once

    def made_task(task: str) -> Any:
        if task not in tasks:
            tasks[task] = scenarios.map_task(task, **plan.engine_options())
        return tasks[task]

    for task, variation, seed, evaluations in protocol.builds:  # before hours of building: can each continue?
        path = protocol.map_path(variation, seed, task)
        operator, settings = plan.operator(variation)
        if path.exists() and (saved := mapfile.load(path)).evaluations < evaluations:
            check_model(path, saved.metadata, made_task(task))
            check_settings(path, MapElites.from_map(saved).variation, settings)
        elif not path.exists():
            try:
                new_operator(operator, made_task(task), settings)
            except ValueError as exc:
                raise ConfigurationError(str(protocol.source), f"maps.operators.{variation}", settings,
                                         f"settings the {operator} operator has ({exc})") from None
    ran: set[Path] = set()
    for goal in build_goals(plan.step, max(e for *_, e in protocol.builds)):
        for task, variation, seed, evaluations in protocol.builds:
            path = protocol.map_path(variation, seed, task)
            have = mapfile.load(path).evaluations if path.exists() else 0
            if have >= evaluations:
                continue
            made = made_task(task)
            target = min(evaluations, batch_end(goal, made.initial_batch, plan.batch or made.batch_size))
            if have >= target:
                continue
            log(f"map {path.name}: building to {target:,} of {evaluations:,} evaluations")
            path.parent.mkdir(parents=True, exist_ok=True)
            operator, settings = plan.operator(variation)
            run = MapRun(task, target, seed=seed, batch=plan.batch, variation=operator, settings=settings or None,
                         resume=path.exists(), checkpoint_every=plan.checkpoint_every,
                         metrics=protocol.metrics_path(variation, seed, task), dask=dask, progress=progress,
                         workers=1 if plan.engine == "warp" and not dask else workers, engine=plan.engine)
            build_map(path, run, lambda made=made: made)
            ran.add(path)
    built = []
    for task, variation, seed, _ in protocol.builds:
        path = protocol.map_path(variation, seed, task)
        built.append({"map": str(path), "evaluations": mapfile.load(path).evaluations if path.exists() else 0,
                      "ran": path in ran})
    return built


def build_goals(step: int, evaluations: int) -> list[int]:
    """The budgets the maps are taken to in turn: every ``step`` up to ``evaluations`` (0: at once)."""
    return [*range(step, evaluations, step), evaluations] if step else [evaluations]


def sweep_all(protocol: Protocol, todo: Sequence[Unit], pool: cf.Executor | None, progress: bool | None) -> dict:
    """The damaged simulator's outcome of every elite, per map and condition the pending units need (C1: the
    map's own), computed once and kept in ``OUT/sweeps``."""
    needed = sorted({(u.map, u.map_evaluations, u.condition) for u in todo})
    tables: dict[tuple[str, str], np.ndarray] = {}
    jobs, targets = [], []
    for map_file, evaluations, condition in needed:
        if condition == "C1":
            tables[(map_file, condition)] = _intact_outcomes(_map(map_file, evaluations))
            continue
        path = protocol.sweep_path(Path(map_file), condition)
        if _sweep_is_current(path, evaluations):
            with np.load(path) as saved:
                tables[(map_file, condition)] = saved["scores"]
            continue
        jobs.append((sweep, (map_file, evaluations, condition)))
        targets.append((map_file, evaluations, condition, path))

    def keep(i: int, scores: np.ndarray) -> None:
        map_file, evaluations, condition, path = targets[i]
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as f:
            np.savez(f, scores=scores, map_evaluations=evaluations, condition=condition)
        os.replace(tmp, path)
        tables[(map_file, condition)] = scores

    _run_all(pool, jobs, keep, "damaged simulator", progress)
    return tables


def _sweep_is_current(path: Path, evaluations: int) -> bool:
    """Whether ``path`` holds the sweep of its map at ``evaluations`` (not of a map since grown)."""
    if not path.exists():
        return False
    with np.load(path) as saved:
        return int(saved["map_evaluations"]) == evaluations


def _sweeps(protocol: Protocol, todo: Sequence[Unit]) -> tuple[int, int]:
    """How many of the damaged simulator's sweeps the pending units need are done, and how many they need."""
    needed = {(u.map, u.map_evaluations, u.condition) for u in todo if u.condition != "C1"}
    done = sum(_sweep_is_current(protocol.sweep_path(Path(m), c), e) for m, e, c in needed)
    return done, len(needed)


def run(protocol: Protocol, workers: int = 1, dask: DaskOptions | str | None = None, progress: bool | None = None,
        stages: Sequence[str] = ("maps", "adaptation"), log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run what is left of the protocol; what it did. Ctrl-C keeps every finished unit."""
    log = log or (lambda text: print(text, file=sys.stderr))
    start = time.perf_counter()
    doc: dict[str, Any] = {"protocol": protocol.name, "out": str(protocol.out)}
    _record_provenance(protocol, stages)
    if "maps" in stages:
        doc["maps"] = build_maps(protocol, workers, dask, progress, log)
    if "adaptation" not in stages:
        return {**doc, "wall_s": time.perf_counter() - start}
    every = units(protocol)
    done = finished(protocol)
    todo = [u for u in every if u.key not in done]
    doc.update(units=len(every), already=len(every) - len(todo), ran=0)
    if not every:
        raise AdaptError(f"no finished map of {', '.join(s.name for s in protocol.sources)} in {protocol.out / 'maps'} "
                         "to adapt from",
                         "run the maps stage first (adapt experiment run CONFIG)")
    log(f"adaptation: {len(todo)} of {len(every)} runs to do")
    with executor(workers, dask) as pool:
        tables = sweep_all(protocol, todo, pool, progress)
        protocol.out.mkdir(parents=True, exist_ok=True)
        _drop_torn_tail(protocol.runs_path)
        with open(protocol.runs_path, "a") as out:
            def keep(i: int, result: dict[str, Any]) -> None:
                out.write(json.dumps(to_jsonable(result), allow_nan=False) + "\n")
                out.flush()
                os.fsync(out.fileno())
                doc["ran"] += 1

            jobs = [(run_unit, (u, tables[(u.map, u.condition)])) for u in todo]
            try:
                _run_all(pool, jobs, keep, "adaptation", progress)
            except KeyboardInterrupt:
                log(f"kept {doc['ran']} finished runs in {protocol.runs_path}; run again to continue")
                raise
    return {**doc, "wall_s": time.perf_counter() - start}


def _drop_torn_tail(path: Path) -> None:
    """Cut a last line a crash left half-written, so that the next unit starts a line of its own."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


def _record_provenance(protocol: Protocol, stages: Sequence[str]) -> None:
    """One line per invocation in ``OUT/provenance.jsonl``: what code and physics each part of the data saw."""
    found = run_provenance()
    entry = {"stage": "+".join(stages), "time": time.strftime("%Y-%m-%dT%H:%M:%S"), **found,
             "text": provenance_text(found)}
    protocol.out.mkdir(parents=True, exist_ok=True)
    with open(protocol.out / "provenance.jsonl", "a") as f:
        f.write(json.dumps(entry, default=str) + "\n")


RECENT_UNITS = 20
"""How many of the latest finished units ``status`` times the rest by."""


def status(protocol: Protocol) -> dict[str, Any]:
    """How far the protocol is: each map's evaluations, with the time its build has left at the speed of its
    latest curve step, and the adaptation runs done, timed by the median of the latest finished ones (the
    current speed: runs made beside other jobs, or on another machine, long ago, do not weigh on it)."""
    maps = []
    for task, variation, seed, evaluations in protocol.builds:
        path = protocol.map_path(variation, seed, task)
        metrics = protocol.metrics_path(variation, seed, task)
        maps.append({"map": path.name, "evaluations": mapfile.load(path).evaluations if path.exists() else 0,
                     "target": evaluations,
                     "evaluations_per_s": latest_speed(curve_points(metrics)) if metrics.exists() else math.nan})
    measured = [m["evaluations_per_s"] for m in maps if not math.isnan(m["evaluations_per_s"])]
    fallback = float(np.median(measured)) if measured else math.nan  # a map not yet timed: the others' speed
    maps_left = 0.0
    for m in (m for m in maps if m["target"] > m["evaluations"]):
        speed = fallback if math.isnan(m["evaluations_per_s"]) else m["evaluations_per_s"]
        maps_left += (m["target"] - m["evaluations"]) / speed
    every = units(protocol)
    finished_units = finished(protocol)
    done = [d for d in finished_units.values() if d["key"] in {u.key for u in every}]  # in the order they finished
    recent = [d["wall_s"] for d in done[-RECENT_UNITS:]]
    per_unit = float(np.median(recent)) if recent else math.nan
    expected = sum(len(s.conditions) * len(s.seeds) for s in protocol.sources) * protocol.adaptation.runs
    swept, sweeps = _sweeps(protocol, [u for u in every if u.key not in finished_units])
    return {"protocol": protocol.name, "maps": maps, "maps_eta_s": maps_left, "units": expected,
            "done": len(done), "unit_wall_s": per_unit, "eta_s": per_unit * (expected - len(done)),
            "sweeps": sweeps, "sweeps_done": swept}


def curve_points(path: Path) -> dict[int, dict[str, Any]]:
    """A map's curve (its ``.metrics.jsonl``) by evaluations; a resumed run may log a checkpoint twice, and a
    torn last line is skipped."""
    points: dict[int, dict[str, Any]] = {}
    for line in path.read_text().splitlines():
        with contextlib.suppress(json.JSONDecodeError):
            doc = json.loads(line)
            points[int(doc["evaluations"])] = doc
    return points


def latest_speed(points: Mapping[int, dict[str, Any]]) -> float:
    """Evaluations per second of a map's build over its latest curve step (its run time is cumulative,
    resumes included); NaN before it has two points."""
    if len(points) < 2:
        return math.nan
    last, before = (points[e] for e in sorted(points)[-1:-3:-1])
    seconds = last["seconds"] - before["seconds"]
    return (last["evaluations"] - before["evaluations"]) / seconds if seconds > 0 else math.nan


def results(protocol: Protocol) -> list[dict[str, Any]]:
    """The finished units of the protocol's current maps and settings, in protocol order, each with the
    name of its source and its map's file name (the maps live in ``OUT/maps``; older units kept a path)."""
    done = finished(protocol)
    return [{**done[u.key], "map": Path(u.map).name, "source": u.source} for u in units(protocol) if u.key in done]
