"""The MAP-Elites driver (thesis Algorithm 2) with a batched ``ask()`` / ``tell()`` interface.

``ask()`` returns the next batch of candidates: random ones until ``initial`` have been asked (or while
the archive is empty), then the operator's offspring of elites drawn uniformly from the filled cells.
``tell()`` inserts their evaluations, and tells an adaptive operator (CMA-ME's emitters) what the archive
did with them. ``run()`` loops the two over an evaluator, with a progress bar, metric
callbacks and checkpoints.

The driver owns the only random generator. Evaluators and tasks draw no random numbers, so one seed
gives one map whatever the number of workers, and the generator's state in a checkpoint makes a resumed
run identical to an uninterrupted one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hal.errors import MISSING, ConfigurationError
from learning.archive import NEW, AddResult, Archive
from learning.progress import ProgressLog, progress_bar
from learning.tasks import Evaluation, Task
from learning.variation import Variation, from_config


@dataclass
class Timing:
    """Where a run's wall time went: ``total`` (the whole loop), ``evaluate`` (waiting for the
    evaluator), ``simulate`` (inside the task, summed over workers). The framework's overhead is
    everything that is not simulation: total - simulate / workers."""

    total: float = 0.0
    evaluate: float = 0.0
    simulate: float = 0.0

    def overhead_fraction(self, workers: int = 1) -> float:
        """The share of wall time not spent simulating (with ``workers`` simulating in parallel)."""
        if self.total <= 0:
            return 0.0
        return max(0.0, 1.0 - self.simulate / max(workers, 1) / self.total)


MAX_BATCH = 1 << 20
"""Largest batch a resumed run may ask for: a batch of candidates is held in memory at once."""

Callback = Callable[["MapElites", AddResult], None]
"""Called after each batch with the driver and the insertion result (for metrics, logs, plots)."""


@dataclass
class MapElites:
    """MAP-Elites over ``archive`` with ``variation``.

    ``initial`` random individuals first (thesis: 200 for the hexapod, 400 for the arm; in batches of at
    most ``batch_size``), then batches of ``batch_size`` offspring (400).
    """

    archive: Archive
    variation: Variation
    seed: int = 0
    batch_size: int = 400
    initial: int = 400
    evaluations: int = 0
    batches: int = 0
    invalid: int = 0
    rng: np.random.Generator = field(init=False, repr=False)
    consistent: bool = field(init=False, default=True, repr=False)
    """False from :meth:`ask` until :meth:`tell` has taken the batch in (do not save then: the generator and
    the operator have moved past a batch the archive has not seen, so a resume would not ask it again).
    :meth:`run` stopped by an exception before its :meth:`tell` takes the ask back, so it is True again."""
    timing: Timing = field(default_factory=Timing, repr=False)

    def __post_init__(self) -> None:
        self.rng = np.random.Generator(np.random.PCG64(self.seed))

    @property
    def param_dim(self) -> int:
        return self.archive.param_dim

    def next_size(self) -> int:
        """The size of the batch ``ask()`` returns by default: a batch, or less to end the random phase
        exactly at ``initial``."""
        if self.evaluations < self.initial:
            return min(self.initial - self.evaluations, self.batch_size)
        return self.batch_size

    def ask(self, n: int | None = None) -> np.ndarray:
        """The next ``n`` candidates (default :meth:`next_size`), shape (n, param_dim)."""
        n = self.next_size() if n is None else int(n)
        self.consistent = False
        if self.evaluations < self.initial or self.archive.filled_count == 0:
            batch = self.variation.sample(self.rng, n, self.param_dim)
        else:
            parents = self.archive.params[self.archive.sample(self.rng, n * self.variation.parents)]
            batch = self.variation(self.rng, parents)
        return batch

    def tell(self, params: np.ndarray, evaluation: Evaluation) -> AddResult:
        """Insert the evaluated candidates of the last ``ask()``."""
        if len(params) != len(evaluation):
            raise ValueError(f"{len(params)} candidates but {len(evaluation)} evaluations")
        self.consistent = False
        before = self.archive.performance.copy() if self.variation.observes else None
        result = self.archive.add(params, evaluation.descriptors, evaluation.performance, evaluation.extras,
                                  evaluation.valid)
        if before is not None:
            performance = np.asarray(evaluation.performance, dtype=float).reshape(-1)
            with np.errstate(invalid="ignore"):  # rejected candidates: cell -1, gain unused
                gain = np.where(result.status == NEW, performance, performance - before[result.cells])
            valid = np.asarray(evaluation.valid, dtype=bool).reshape(-1)
            self.variation.observe(np.asarray(params, dtype=float), result.status, gain,
                                   np.where(valid, performance, np.nan))
        self.evaluations += len(params)
        self.batches += 1
        self.invalid += int(np.count_nonzero(~np.asarray(evaluation.valid, dtype=bool)))
        self.timing.simulate += evaluation.seconds
        self.consistent = True
        return result

    def run(self, evaluations: int, evaluate: Callable[[np.ndarray], Evaluation], *,
            callbacks: Iterable[Callback] = (), progress: bool | None = None, desc: str = "map") -> Archive:
        """Ask, evaluate, tell until ``evaluations`` have been done in total (the last batch is cut to fit).

        ``progress``: a progress bar (``learning.progress``); None shows it in a terminal or a notebook, and
        elsewhere (a log) a line every few minutes.
        """
        callbacks = list(callbacks)
        bar = progress_bar(evaluations, desc, "eval", min(self.evaluations, evaluations), progress)
        show = not bar.disable
        log = ProgressLog(evaluations, desc, "evaluations", self.evaluations) if progress is None and not show else None
        try:
            while self.evaluations < evaluations:
                start = time.perf_counter()
                n = min(self.next_size(), evaluations - self.evaluations)
                position = self._position()
                try:
                    params = self.ask(n)
                    before = time.perf_counter()
                    evaluation = evaluate(params)
                except BaseException:  # Ctrl-C, SIGTERM, a lost worker: as if this batch had never been asked
                    self._rewind(position)
                    raise
                self.timing.evaluate += time.perf_counter() - before
                result = self.tell(params, evaluation)
                for callback in callbacks:
                    callback(self, result)
                self.timing.total += time.perf_counter() - start
                if show:
                    bar.update(n)
                    bar.set_postfix(filled=self.archive.filled_count, best=f"{self._best():.3g}", refresh=False)
                elif log is not None:
                    log.update(self.evaluations, f"{self.archive.filled_count:,} cells filled, best {self._best():.3g}")
        finally:
            bar.close()
        return self.archive

    def _position(self) -> tuple[dict[str, Any], Any]:
        """Where the generator and the operator stand between batches (what :meth:`ask` moves on)."""
        return self.rng.bit_generator.state, self.variation.state() if self.variation.observes else None

    def _rewind(self, position: tuple[dict[str, Any], Any]) -> None:
        rng_state, learnt = position
        self.rng.bit_generator.state = rng_state
        if self.variation.observes:
            self.variation.restore(learnt, self.param_dim)
        self.consistent = True

    def _best(self) -> float:
        perf = self.archive.performance[self.archive.filled]
        return float(perf.max()) if perf.size else float("nan")

    # --- state, for checkpoints ---------------------------------------------------------------------

    def state(self) -> dict[str, Any]:
        """Everything but the archive that a resumed run needs (JSON-able)."""
        out = {"seed": self.seed, "batch_size": self.batch_size, "initial": self.initial,
               "evaluations": self.evaluations, "batches": self.batches, "invalid": self.invalid,
               "rng": self.rng.bit_generator.state, "variation": self.variation.config(),
               "timing": {"total": self.timing.total, "evaluate": self.timing.evaluate,
                          "simulate": self.timing.simulate}}
        if self.variation.observes:
            out["variation_state"] = self.variation.state()
        return out

    @classmethod
    def from_state(cls, archive: Archive, state: dict[str, Any], source: str = "driver state") -> MapElites:
        """The driver :meth:`state` described, over a restored archive.

        A state read from a file may hold anything: every field is checked (counts, the generator's
        state, an operator that runs and covers the archive's parameters), and a bad one raises
        :class:`~hal.errors.ConfigurationError` naming ``source`` and the field, before the run starts.
        """
        def fail(key: str, found: object, expected: str) -> ConfigurationError:
            return ConfigurationError(source, key, found, expected, "resume from a good checkpoint, or start a new map")

        if not isinstance(state, dict):
            raise fail("state", type(state).__name__, "a driver state (a JSON object)")
        counts = {}
        for key, low, high in (("seed", 0, 2**128), ("batch_size", 1, MAX_BATCH), ("initial", 0, 2**62),
                               ("evaluations", 0, 2**62), ("batches", 0, 2**62), ("invalid", 0, 2**62)):
            value = state.get(key, 0 if key == "invalid" else MISSING)
            if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
                shown = high if high < 2**32 else f"2**{high.bit_length() - 1}"
                raise fail(f"state.{key}", value, f"an integer in {low}..{shown}")
            counts[key] = value
        timing = _timing(state.get("timing", {}))
        if timing is None:
            raise fail("state.timing", state.get("timing"), "seconds >= 0 under 'total', 'evaluate' and 'simulate'")
        try:
            variation = from_config(state.get("variation", MISSING))
            variation.check(archive.param_dim)
        except ValueError as exc:
            raise fail("state.variation", state.get("variation", MISSING), f"a working operator ({exc})") from None
        if variation.observes:
            learnt = state.get("variation_state", MISSING)
            try:
                variation.restore(learnt, archive.param_dim)
            except ValueError as exc:
                raise fail("state.variation_state", learnt if learnt is MISSING else type(learnt).__name__,
                           f"what the operator learnt ({exc})") from None
        driver = cls(archive, variation, timing=timing, **counts)
        try:
            driver.rng.bit_generator.state = state.get("rng", MISSING)
        except (TypeError, ValueError, KeyError, OverflowError):
            raise fail("state.rng", state.get("rng", MISSING), f"a {type(driver.rng.bit_generator).__name__} state") from None
        params = archive.params[archive.filled]
        if params.size and (params.min() < variation.low or params.max() > variation.high):
            raise fail("params", f"values in [{params.min():.4g}, {params.max():.4g}]",
                       f"values in the operator's range [{variation.low:g}, {variation.high:g}]")
        return driver

    @classmethod
    def from_map(cls, saved: Any) -> MapElites:
        """Resume from a loaded map file (:class:`learning.mapfile.Map`) that carries a driver state."""
        source = getattr(saved, "source", "map")
        if not saved.state:
            raise ConfigurationError(source, "state", saved.state, "a driver state (a checkpoint)",
                                     "resume a checkpoint of `adapt map new`, or start a new map")
        return cls.from_state(saved.archive(), saved.state, source)


def _timing(saved: object) -> Timing | None:
    """The :class:`Timing` a state saved, or None when it is not one (unknown keys, negative or
    non-finite seconds)."""
    fields = {"total", "evaluate", "simulate"}
    if not isinstance(saved, dict) or not set(saved) <= fields:
        return None
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in saved.values()):
        return None
    try:
        timing = Timing(**{k: float(v) for k, v in saved.items()})
    except OverflowError:  # an integer too large for a float
        return None
    return timing if all(0 <= getattr(timing, k) < math.inf for k in fields) else None


def batch_end(evaluations: int, initial: int, batch_size: int) -> int:
    """The first end of a batch at or after ``evaluations`` in a run of ``initial`` random candidates, then
    batches of ``batch_size`` (:meth:`MapElites.next_size`). A run stopped there and resumed is the run made at
    once: no batch is cut short and finished later."""
    if evaluations <= initial:  # the random ones come in batches too, the last one cut to ``initial``
        return min(initial, -(-evaluations // batch_size) * batch_size)
    return initial + -(-(evaluations - initial) // batch_size) * batch_size


def run_metadata(task: Task, driver: MapElites, target: int | None = None) -> dict[str, Any]:
    """What a map file records about its run: the task's metadata plus the driver's counters."""
    meta = task.metadata()
    meta.update(evaluations=driver.evaluations, seed=driver.seed, batch_size=driver.batch_size,
                initial=driver.initial, invalid=driver.invalid, variation=driver.variation.config(),
                target_evaluations=target, complete=target is not None and driver.evaluations >= target)
    return meta


class MetricsLog:
    """A callback recording the map's measures (coverage, QD-score, best, mean) every ``every``
    evaluations, in ``rows`` and, with ``path``, as JSON lines appended to a file (for plots of a run)."""

    def __init__(self, every: int, qd_offset: float = 0.0, path: Any = None):
        self.every = max(1, int(every))
        self.qd_offset = qd_offset
        self.path = path
        self.rows: list[dict[str, Any]] = []

    def __call__(self, driver: MapElites, result: AddResult) -> None:
        before = driver.evaluations - len(result.status)
        if driver.evaluations // self.every == before // self.every:
            return
        from learning.metrics import archive_summary

        row = {"evaluations": driver.evaluations, **archive_summary(driver.archive, self.qd_offset),
               "new": result.new, "improved": result.improved, "seconds": driver.timing.total}
        self.rows.append(row)
        if self.path is not None:
            import json

            with open(self.path, "a") as f:
                f.write(json.dumps(row) + "\n")


class Checkpoint:
    """A callback that saves the map and the driver state every ``every`` evaluations (atomically)."""

    def __init__(self, path: Any, every: int, metadata: Callable[[MapElites], dict[str, Any]]):
        self.path = path
        self.every = max(1, int(every))
        self.metadata = metadata
        self._last: int | None = None

    def __call__(self, driver: MapElites, result: AddResult | None = None) -> None:
        if self._last is None:
            self._last = driver.evaluations - len(result.status) if result is not None else driver.evaluations
        if driver.evaluations // self.every > self._last // self.every:
            self.save(driver)

    def save(self, driver: MapElites) -> None:
        from learning import mapfile

        mapfile.save(self.path, driver.archive, self.metadata(driver), driver.state())
        self._last = driver.evaluations
