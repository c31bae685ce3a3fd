"""Evaluators: who runs a task on a batch. In-process, a local process pool, or a Dask cluster.

All of them go through the ``concurrent.futures`` shape (``submit`` returning futures) and return the
chunks of a batch in their original order, so the outcome depends only on the parameters, never on
the number of workers or on which worker finished first. The randomness lives in the driver; workers
only evaluate.
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Any

import numpy as np

from hal.errors import AdaptError
from learning.tasks import Evaluation, Task

WORKER_WAIT_S = 300.0
"""How long to wait for a Dask scheduler and its first worker (batch systems may take minutes)."""

_WORKER_TASK: Task | None = None
"""The task a pool worker received once at start-up (so batches do not re-send the simulator)."""


def evaluate_timed(task: Task, params: np.ndarray) -> Evaluation:
    """Evaluate and record the time it took where it ran."""
    start = time.perf_counter()
    result = task.evaluate(params)
    result.seconds = time.perf_counter() - start
    return result


def _install(task: Task) -> None:
    global _WORKER_TASK
    _WORKER_TASK = task


def _evaluate_installed(params: np.ndarray) -> Evaluation:
    if _WORKER_TASK is None:
        raise RuntimeError("worker started without a task")
    return evaluate_timed(_WORKER_TASK, params)


class Evaluator:
    """Evaluates batches in the calling process; subclasses spread chunks over an executor."""

    workers = 1

    def __init__(self, task: Task):
        self.task = task

    def __call__(self, params: np.ndarray) -> Evaluation:
        return evaluate_timed(self.task, params)

    def describe(self) -> str:
        return "in-process"

    def close(self) -> None:
        """Release workers and clusters this evaluator started."""

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ExecutorEvaluator(Evaluator):
    """Splits each batch into ``chunks`` contiguous pieces, submits them to a ``concurrent.futures``
    executor, and joins the results in order. ``submit`` maps a chunk to a call: the default sends the
    task with every chunk, which any executor accepts."""

    def __init__(self, task: Task, executor: Executor, chunks: int | Callable[[], int],
                 submit: Callable[[Executor, np.ndarray], Any] | None = None,
                 owned: tuple[Any, ...] = (), label: str = "executor"):
        super().__init__(task)
        self.executor = executor
        self._chunks = chunks
        self.workers = self._count()
        self._submit = submit or (lambda ex, chunk: ex.submit(evaluate_timed, task, chunk))
        self._owned = owned
        self._label = label

    def _count(self) -> int:
        """Chunks per batch: fixed, or asked of the cluster at each batch (workers may come and go)."""
        return max(1, int(self._chunks() if callable(self._chunks) else self._chunks))

    def __call__(self, params: np.ndarray) -> Evaluation:
        params = np.asarray(params, dtype=float)
        self.workers = self._count()
        pieces = [p for p in np.array_split(params, min(self.workers, len(params))) if len(p)]
        futures = [self._submit(self.executor, piece) for piece in pieces]
        return Evaluation.concat([f.result() for f in futures])

    def describe(self) -> str:
        return self._label

    def close(self) -> None:
        self.executor.shutdown(wait=True)
        for resource in self._owned:
            resource.close()
        self._owned = ()


def local_pool(task: Task, workers: int) -> ExecutorEvaluator:
    """``workers`` spawned processes, each holding one copy of the task."""
    executor = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_install, initargs=(task,))
    return ExecutorEvaluator(task, executor, workers,
                             submit=lambda ex, chunk: ex.submit(_evaluate_installed, chunk),
                             label=f"{workers} local processes")


def dask_cluster(task: Task, address: str) -> ExecutorEvaluator:
    """Evaluate on Dask: ``tcp://HOST:PORT`` joins a running scheduler, ``local:N`` starts a LocalCluster
    of N single-threaded worker processes. The task is sent to every worker once."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise AdaptError("Dask is not installed", "pip install 'adapt-robotics[cluster]'") from exc
    owned: list[Any] = []
    if address.startswith("local:"):
        import logging

        count = address.split(":", 1)[1]
        if not count.isdigit() or int(count) < 1:
            raise AdaptError(f"--dask {address}: expected local:N with N >= 1 workers", "e.g. --dask local:4")
        cluster = LocalCluster(n_workers=int(count), threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.WARNING)
        owned.append(cluster)
        client = Client(cluster)
    else:
        try:
            client = Client(address, timeout=WORKER_WAIT_S)
        except (OSError, TimeoutError, ValueError) as exc:
            raise AdaptError(f"cannot reach a Dask scheduler at {address} ({exc})",
                             "check the address (tcp://HOST:PORT) and that the scheduler runs") from exc
    owned.insert(0, client)
    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT_S)
    except TimeoutError as exc:
        for resource in owned:
            resource.close()
        raise AdaptError(f"no Dask worker joined {address} within {WORKER_WAIT_S:.0f} s",
                         "check that the workers started and can reach the scheduler") from exc
    remote_task = client.scatter(task, broadcast=True)
    return ExecutorEvaluator(task, client.get_executor(), lambda: sum(client.nthreads().values()),
                             submit=lambda ex, chunk: ex.submit(evaluate_timed, remote_task, chunk),
                             owned=tuple(owned), label=f"dask {address}")


def make_evaluator(task: Task, workers: int = 1, dask: str | None = None) -> Evaluator:
    """The evaluator the command line asks for: Dask if an address is given, else ``workers`` local
    processes (one worker evaluates in the calling process: no copying, no start-up)."""
    if dask:
        return dask_cluster(task, dask)
    if workers <= 1:
        return Evaluator(task)
    return local_pool(task, workers)
