"""Evaluators: who runs a task on a batch. In-process, a local process pool, or a Dask cluster.

All of them go through the ``concurrent.futures`` shape (``submit`` returning futures) and return the
chunks of a batch in their original order, so the outcome depends only on the parameters, never on
the number of workers or on which worker finished first. The randomness lives in the driver; workers
only evaluate.

A worker runs any code it is sent, as the user who started it, so none is left open: local pool
workers die with the process that made them, a local Dask cluster listens on loopback only behind TLS
certificates of its own, and remote schedulers are joined over TLS, within a timeout.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hal.errors import AdaptError
from learning.tasks import Evaluation, Task

CONNECT_TIMEOUT_S = 20.0
"""How long to try to reach a Dask scheduler: an address that does not answer fails in seconds."""

WORKER_WAIT_S = 300.0
"""How long to wait for the first Dask worker to join (batch systems may take minutes to start jobs)."""

LOOPBACK = "127.0.0.1"

_WORKER_TASK: Task | None = None
"""The task a pool worker received once at start-up (so batches do not re-send the simulator)."""

PARENT_POLL_S = 0.2
"""How often a pool worker checks that the process that spawned it is still alive."""

_PR_SET_PDEATHSIG = 1
"""prctl option: the signal this process gets when the thread that spawned it ends (linux/prctl.h)."""


def evaluate_timed(task: Task, params: np.ndarray) -> Evaluation:
    """Evaluate and record the time it took where it ran."""
    start = time.perf_counter()
    result = task.evaluate(params)
    result.seconds = time.perf_counter() - start
    return result


class _Spawner:
    """The process that spawned a pool worker, and whether its main thread did. Recorded again when the
    worker is spawned (that is when its start-up arguments are pickled), since workers start lazily,
    from whichever thread submits."""

    def __init__(self, pid: int | None = None, main_thread: bool | None = None):
        self.pid = os.getpid() if pid is None else pid
        self.main_thread = threading.current_thread() is threading.main_thread() if main_thread is None else main_thread

    def __reduce__(self) -> tuple[type, tuple[int, bool]]:
        return _Spawner, (os.getpid(), threading.current_thread() is threading.main_thread())


def _die_with(spawner: _Spawner) -> None:
    """End this worker when its parent dies, even by SIGKILL (which runs no clean-up there): an orphan
    would keep a simulator's memory and a core until killed by hand. Linux sends SIGKILL at once
    (PR_SET_PDEATHSIG), but on the end of the spawning *thread*, so only for workers spawned by the main
    thread; everywhere a daemon thread also watches the parent's pid."""
    if spawner.main_thread and sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    threading.Thread(target=_watch_parent, args=(spawner.pid,), name="parent-watch", daemon=True).start()


def _watch_parent(pid: int) -> None:
    while os.getppid() == pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def _install(task: Task, spawner: _Spawner) -> None:
    global _WORKER_TASK
    _die_with(spawner)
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
    """``workers`` spawned processes, each holding one copy of the task, each ending with this process."""
    executor = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_install, initargs=(task, _Spawner()))
    return ExecutorEvaluator(task, executor, workers,
                             submit=lambda ex, chunk: ex.submit(_evaluate_installed, chunk),
                             label=f"{workers} local processes")


@dataclass(frozen=True)
class DaskOptions:
    """Where the Dask cluster is and how to reach it: ``address`` (``tls://HOST:PORT``, ``tcp://HOST:PORT``
    or ``local:N``), this client's TLS files (None: Dask's config, ``distributed.comm.tls.*``), and how long
    to try to reach the scheduler."""

    address: str
    tls_ca: str | None = None
    tls_cert: str | None = None
    tls_key: str | None = None
    timeout: float = CONNECT_TIMEOUT_S


def _local_cluster(count: str) -> Any:
    """N single-threaded worker processes and their scheduler, on loopback only, with TLS certificates
    made for this run (anyone else who connects, even from this machine, is refused), and nothing served
    over HTTP: this Dask version always opens an HTTP port, so it gets a random loopback port and no
    routes."""
    import logging

    import dask
    from distributed import LocalCluster
    from distributed.security import Security

    if not count.isdigit() or int(count) < 1:
        raise AdaptError(f"--dask local:{count}: expected local:N with N >= 1 workers", "e.g. --dask local:4")
    try:
        security = Security.temporary()
    except ImportError as exc:
        raise AdaptError("a local Dask cluster needs the cryptography package for its TLS certificates",
                         "pip install 'adapt-robotics[cluster]'") from exc
    with dask.config.set({"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}):
        return LocalCluster(n_workers=int(count), threads_per_worker=1, processes=True, host=LOOPBACK,
                            security=security, dashboard_address=None,
                            scheduler_kwargs={"dashboard_address": f"{LOOPBACK}:0"},
                            silence_logs=logging.WARNING)


def _client_security(options: DaskOptions) -> Any:
    """The client's TLS for ``options.address``: the files given, else Dask's config. Checked before
    connecting, so that a missing file or a missing certificate is one line, not a traceback."""
    from distributed.security import Security

    given = {name: value for name, value in (("tls_ca_file", options.tls_ca), ("tls_client_cert", options.tls_cert),
                                              ("tls_client_key", options.tls_key)) if value}
    security = Security(require_encryption=True, **given) if given else Security()
    fix = "pass --dask-tls-ca, --dask-tls-cert and --dask-tls-key, or set distributed.comm.tls.* in the Dask config"
    for what, value in (("CA", security.tls_ca_file), ("certificate", security.tls_client_cert),
                        ("key", security.tls_client_key)):
        if value and "\n" not in value:  # PEM text in the config is used as it is
            try:
                Path(value).read_bytes()
            except OSError as exc:
                raise AdaptError(f"cannot read the Dask TLS {what} file {value}: {exc.strerror}", fix) from exc
    tls = options.address.startswith("tls://")
    if tls and not (security.tls_ca_file and security.tls_client_cert):
        raise AdaptError(f"{options.address} needs a CA and a client certificate", fix)
    if not tls and security.require_encryption:
        raise AdaptError(f"{options.address} is unencrypted but TLS is asked for", "use tls://HOST:PORT")
    if tls:
        try:
            security.get_connection_args("client")
        except (OSError, ValueError) as exc:
            raise AdaptError(f"cannot load the Dask TLS certificates ({exc})", fix) from exc
    return security


def _join(options: DaskOptions) -> Any:
    """A client of the scheduler at ``options.address``, or a one-line error within about
    ``options.timeout``. Dask bounds the TCP connect by its timeout but not the handshake after it, so a
    peer that accepts and stays silent would hang the client for ever: one handshake is tried first, in
    an event loop of its own that the deadline can cancel."""
    from distributed import Client
    from distributed.comm import connect

    if not options.timeout > 0:
        raise AdaptError(f"--dask-timeout {options.timeout:g}: expected a positive number of seconds",
                         "e.g. --dask-timeout 30")
    security = _client_security(options)

    async def handshake() -> None:
        comm = await asyncio.wait_for(connect(options.address, timeout=options.timeout,
                                              **security.get_connection_args("client")), options.timeout)
        await comm.close()

    try:
        with ThreadPoolExecutor(max_workers=1) as probe:  # asyncio.run needs a thread with no running loop
            probe.submit(asyncio.run, handshake()).result()
        return Client(options.address, security=security, timeout=options.timeout)
    except (OSError, TimeoutError, asyncio.TimeoutError, ValueError) as exc:
        detail = " ".join(str(exc).split()) or "no answer"
        raise AdaptError(f"cannot reach a Dask scheduler at {options.address} within {options.timeout:g} s "
                         f"({detail})", "check the address, that the scheduler runs and accepts this client's "
                         "certificate; a slow network may need a larger --dask-timeout") from exc


def dask_client(options: str | DaskOptions) -> tuple[Any, tuple[Any, ...]]:
    """A client of the Dask cluster ``options`` names, once a worker has joined, and what to close when done
    (the client, and the cluster it started for ``local:N``): ``tls://HOST:PORT`` or ``tcp://HOST:PORT``
    joins a running scheduler, ``local:N`` starts a secured cluster of N single-threaded worker processes."""
    options = DaskOptions(options) if isinstance(options, str) else options
    address = options.address
    try:
        from distributed import Client
    except ImportError as exc:
        raise AdaptError("Dask is not installed", "pip install 'adapt-robotics[cluster]'") from exc
    owned: list[Any] = []
    if address.startswith("local:"):
        if options.tls_ca or options.tls_cert or options.tls_key:
            raise AdaptError(f"--dask {address} makes its own TLS certificates", "drop --dask-tls-*")
        cluster = _local_cluster(address.split(":", 1)[1])
        owned.append(cluster)
        client = Client(cluster)
    else:
        client = _join(options)
    owned.insert(0, client)
    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT_S)
    except TimeoutError as exc:
        for resource in owned:
            resource.close()
        raise AdaptError(f"no Dask worker joined {address} within {WORKER_WAIT_S:.0f} s",
                         "check that the workers started and can reach the scheduler") from exc
    return client, tuple(owned)


RESULT_PACKAGES = ("numpy", "mujoco", "mujoco-warp")
"""The installed distributions whose versions change, in the last digits, what an evaluation returns."""


def installed(packages: tuple[str, ...] = RESULT_PACKAGES) -> dict[str, str | None]:
    """Each distribution's installed version (None where it is not installed)."""
    from importlib import metadata

    found: dict[str, str | None] = {}
    for name in packages:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = None
    return found


def check_workers(client: Any) -> None:
    """Refuse a cluster whose workers run other versions of ``RESULT_PACKAGES`` than this client: their
    episodes would differ from this machine's, and a map would mix them without saying so."""
    here = installed()
    for worker, theirs in sorted(client.run(installed).items()):
        differ = [f"{name} {theirs.get(name) or 'missing'} (here {version})" for name, version in here.items()
                  if version is not None and theirs.get(name) != version]
        if differ:
            fix = " ".join(f"{name}=={version}" for name, version in here.items() if version is not None)
            raise AdaptError(f"Dask worker {worker} runs {', '.join(differ)}: a map would mix its episodes with "
                             "other versions' without saying so", f"pip install {fix} on every worker")


def dask_cluster(task: Task, options: str | DaskOptions) -> ExecutorEvaluator:
    """Evaluate on the Dask cluster of :func:`dask_client`, once every worker is known to run this client's
    simulator versions (:func:`check_workers`); the task is sent to every worker once."""
    options = DaskOptions(options) if isinstance(options, str) else options
    client, owned = dask_client(options)
    try:
        check_workers(client)
    except AdaptError:
        for resource in owned:
            resource.close()
        raise
    remote_task = client.scatter(task, broadcast=True)
    return ExecutorEvaluator(task, client.get_executor(), lambda: sum(client.nthreads().values()),
                             submit=lambda ex, chunk: ex.submit(evaluate_timed, remote_task, chunk),
                             owned=owned, label=f"dask {options.address}")


def process_pool(workers: int) -> ProcessPoolExecutor:
    """``workers`` spawned processes for any picklable work, each ending with this process."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_die_with, initargs=(_Spawner(),))


def make_evaluator(task: Task, workers: int = 1, dask: str | DaskOptions | None = None) -> Evaluator:
    """The evaluator the command line asks for: Dask if an address is given, else ``workers`` local
    processes (one worker evaluates in the calling process: no copying, no start-up)."""
    if dask:
        return dask_cluster(task, dask)
    if workers <= 1:
        return Evaluator(task)
    return local_pool(task, workers)
