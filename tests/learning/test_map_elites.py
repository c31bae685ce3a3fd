"""The MAP-Elites driver: ask/tell, budgets, determinism across evaluators, resuming, and the control
experiment against random sampling."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from hal.errors import AdaptError
from learning import mapfile
from learning.evaluation import (
    Evaluator,
    ExecutorEvaluator,
    check_workers,
    dask_cluster,
    installed,
    local_pool,
)
from learning.map_elites import Checkpoint, MapElites, batch_end, run_metadata
from learning.metrics import archive_summary
from learning.tasks import ArmTask, HexapodDutyTask
from tests.learning.test_tasks import FakeArm, FakeHexapod

REPO = Path(__file__).resolve().parents[2]


def _arm_driver(seed: int = 0, **kwargs) -> tuple[ArmTask, MapElites]:
    task = ArmTask(FakeArm(), bins=40)
    kwargs.setdefault("initial", task.initial_batch)
    kwargs.setdefault("batch_size", task.batch_size)
    return task, MapElites(task.archive(), task.variation(), seed=seed, **kwargs)


def _same(a, b) -> bool:
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("filled", "performance", "descriptors", "params"))


def test_ask_gives_random_individuals_then_offspring_of_elites():
    task, driver = _arm_driver(initial=250, batch_size=100)
    sizes = []
    while driver.evaluations < 250:  # the random phase, in batches of at most batch_size
        first = driver.ask()
        sizes.append(len(first))
        driver.tell(first, task.evaluate(first))
    assert sizes == [100, 100, 50]
    assert driver.next_size() == 100
    parents = set(map(tuple, driver.archive.params[driver.archive.filled]))
    children = driver.ask()
    # polynomial mutation at rate 1/8 leaves about (7/8)^8 = 34% of children equal to their parent
    unchanged = np.mean([tuple(c) in parents for c in children])
    assert 0.15 < unchanged < 0.55
    with pytest.raises(ValueError):
        driver.tell(children[:5], task.evaluate(children))


def test_run_spends_exactly_the_budget_and_calls_back_every_batch():
    task, driver = _arm_driver(initial=400, batch_size=300)
    seen = []
    driver.run(1500, Evaluator(task), callbacks=[lambda d, r: seen.append((d.evaluations, len(r.status)))],
               progress=False)
    assert driver.evaluations == 1500
    assert seen == [(300, 300), (400, 100), (700, 300), (1000, 300), (1300, 300), (1500, 200)]
    assert driver.timing.total >= driver.timing.evaluate >= 0


def test_same_seed_same_map_different_seed_different_map():
    maps = []
    for seed in (5, 5, 6):
        task, driver = _arm_driver(seed)
        maps.append(driver.run(3000, Evaluator(task), progress=False))
    assert _same(maps[0], maps[1])
    assert not _same(maps[0], maps[2])


def test_a_process_pool_gives_the_map_of_the_serial_run():
    task, serial = _arm_driver(11)
    serial.run(2400, Evaluator(task), progress=False)
    _, pooled = _arm_driver(11)
    with local_pool(task, 2) as evaluator:
        pooled.run(2400, evaluator, progress=False)
    assert _same(serial.archive, pooled.archive)


def test_any_concurrent_futures_executor_serves_and_chunks_keep_their_order():
    task, serial = _arm_driver(14)
    serial.run(2000, Evaluator(task), progress=False)
    _, threaded = _arm_driver(14)
    with ExecutorEvaluator(task, ThreadPoolExecutor(max_workers=3), chunks=7) as evaluator:
        threaded.run(2000, evaluator, progress=False)
    assert _same(serial.archive, threaded.archive)


@pytest.mark.dask
def test_a_dask_local_cluster_gives_the_map_of_the_serial_run():
    pytest.importorskip("distributed")
    task, serial = _arm_driver(12)
    serial.run(2000, Evaluator(task), progress=False)
    _, remote = _arm_driver(12)
    with dask_cluster(task, "local:2") as evaluator:
        assert evaluator.workers == 2
        remote.run(2000, evaluator, progress=False)
    assert _same(serial.archive, remote.archive)


@pytest.mark.dask
@pytest.mark.slow
def test_joining_a_running_dask_scheduler_by_address():
    distributed = pytest.importorskip("distributed")
    task, serial = _arm_driver(13)
    serial.run(1200, Evaluator(task), progress=False)
    _, remote = _arm_driver(13)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None) as cluster:
        with dask_cluster(task, cluster.scheduler_address) as evaluator:
            assert evaluator.workers == 2
            remote.run(1200, evaluator, progress=False)
    assert _same(serial.archive, remote.archive)


class _Cluster:
    """A Dask client's ``run`` over workers that report the given installed versions."""

    def __init__(self, **workers: dict):
        self.workers = workers

    def run(self, function):
        return {address: {**function(), **changed} for address, changed in self.workers.items()}


def test_a_cluster_whose_worker_runs_another_mujoco_is_refused():
    here = installed()
    check_workers(_Cluster(a={}, b={}))  # the same versions everywhere
    with pytest.raises(AdaptError) as err:
        check_workers(_Cluster(a={}, b={"mujoco": "0.0.1"}))
    assert f"Dask worker b runs mujoco 0.0.1 (here {here['mujoco']})" in str(err.value)
    assert f"mujoco=={here['mujoco']}" in err.value.hint and "on every worker" in err.value.hint
    with pytest.raises(AdaptError, match="numpy missing"):
        check_workers(_Cluster(a={"numpy": None}))


@pytest.mark.dask
def test_a_local_cluster_runs_this_machines_versions():
    pytest.importorskip("distributed")
    from learning.evaluation import dask_client

    client, owned = dask_client("local:1")
    try:
        assert list(client.run(installed).values()) == [installed()]
        check_workers(client)
    finally:
        for resource in owned:
            resource.close()


@pytest.mark.parametrize("initial, batch", [(200, 400), (200, 20), (400, 400), (1000, 400)])
def test_batch_end_is_the_first_batch_boundary_the_driver_reaches(initial, batch):
    task, driver = _arm_driver(0, initial=initial, batch_size=batch)
    ends = []
    while driver.evaluations < 3000:  # the driver's own schedule of batch sizes
        driver.evaluations += driver.next_size()
        ends.append(driver.evaluations)
    for e in range(1, ends[-2] + 1, 7):
        assert batch_end(e, initial, batch) == min(x for x in ends if x >= e)


def test_resuming_from_a_saved_state_continues_the_same_run(tmp_path):
    task, whole = _arm_driver(3)
    whole.run(4000, Evaluator(task), progress=False)
    _, first = _arm_driver(3)
    first.run(2000, Evaluator(task), progress=False)
    path = mapfile.save(tmp_path / "half.npz", first.archive, run_metadata(task, first, 4000), first.state())
    resumed = MapElites.from_map(mapfile.load(path))
    assert resumed.evaluations == 2000
    resumed.run(4000, Evaluator(task), progress=False)
    assert _same(whole.archive, resumed.archive)
    assert resumed.state()["rng"] == whole.state()["rng"]


def test_checkpoints_are_written_every_k_evaluations(tmp_path):
    task, driver = _arm_driver(4, initial=400, batch_size=400)
    written = []
    checkpoint = Checkpoint(tmp_path / "ck.npz", every=1000, metadata=lambda d: run_metadata(task, d, 4000))
    driver.run(4000, Evaluator(task), callbacks=[checkpoint, lambda d, r: written.append(
        mapfile.load(tmp_path / "ck.npz").evaluations if (tmp_path / "ck.npz").exists() else 0)], progress=False)
    # crossings of 1000, 2000, 3000, 4000 happen at 1200, 2000, 3200, 4000
    assert sorted(set(written)) == [0, 1200, 2000, 3200, 4000]
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


_RUNNER = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {repo!r})
    from learning import mapfile
    from learning.evaluation import Evaluator
    from learning.map_elites import Checkpoint, MapElites, run_metadata
    from learning.tasks import ArmTask
    from tests.learning.test_tasks import FakeArm

    path, total, pause = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    task = ArmTask(FakeArm(), bins=40)
    try:
        driver = MapElites.from_map(mapfile.load(path))
    except mapfile.MapFileError:
        driver = MapElites(task.archive(), task.variation(), seed=21, initial=400, batch_size=400)
    evaluate = Evaluator(task)

    def slow(params):
        time.sleep(pause)
        return evaluate(params)

    checkpoint = Checkpoint(path, every=400, metadata=lambda d: run_metadata(task, d, total))
    driver.run(total, slow, callbacks=[checkpoint], progress=False)
    checkpoint.save(driver)
""")


def test_a_run_killed_with_sigkill_resumes_to_the_uninterrupted_map(tmp_path):
    script = tmp_path / "runner.py"
    script.write_text(_RUNNER.format(repo=str(REPO)))
    path = tmp_path / "arm.npz"
    total = 8000
    proc = subprocess.Popen([sys.executable, str(script), str(path), str(total), "0.05"])
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if path.exists() and mapfile.load(path).evaluations >= 2000:
            break
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL
    killed_at = mapfile.load(path).evaluations
    assert 2000 <= killed_at < total
    subprocess.run([sys.executable, str(script), str(path), str(total), "0"], check=True)
    resumed = mapfile.load(path)
    assert resumed.evaluations == total and resumed.metadata["complete"]

    task = ArmTask(FakeArm(), bins=40)
    whole = MapElites(task.archive(), task.variation(), seed=21, initial=400, batch_size=400)
    whole.run(total, Evaluator(task), progress=False)
    assert _same(resumed.archive(), whole.archive)


@pytest.mark.parametrize("operator", ["thesis", "cmame"])
def test_a_run_stopped_while_a_batch_is_evaluated_saves_a_state_that_resumes_to_the_uninterrupted_map(tmp_path,
                                                                                                    operator):
    from learning.variation import named

    task = ArmTask(FakeArm(), bins=40)

    def driver() -> MapElites:
        return MapElites(task.archive(), named(operator, task.variation(), {"optimizing": 2} if operator == "cmame"
                                               else None), seed=21, initial=400, batch_size=400)

    whole = driver()
    whole.run(4000, Evaluator(task), progress=False)
    stopped, evaluate, calls = driver(), Evaluator(task), []

    def interrupted(params):  # Ctrl-C (or SIGTERM) in the middle of the fifth batch's evaluation
        calls.append(len(params))
        if len(calls) == 5:
            raise KeyboardInterrupt
        return evaluate(params)

    with pytest.raises(KeyboardInterrupt):
        stopped.run(4000, interrupted, progress=False)
    assert stopped.evaluations == 1600 and stopped.consistent  # the asked batch taken back: safe to save
    path = mapfile.save(tmp_path / "stopped.npz", stopped.archive, run_metadata(task, stopped, 4000), stopped.state())
    resumed = MapElites.from_map(mapfile.load(path))
    resumed.run(4000, Evaluator(task), progress=False)
    assert _same(resumed.archive, whole.archive)
    asked = driver()
    asked.ask(10)
    assert not asked.consistent  # asked and not told: a save now would skip that batch on resume


def test_map_elites_beats_random_sampling_at_the_same_budget():
    # the thesis control, scaled down to the arm: random sampling is the same driver with every
    # evaluation in its random phase (seeds 0-4 give +0.04 coverage and +17% QD-score)
    budget = 100_000
    results = {}
    for name, initial in (("map-elites", 400), ("random", budget)):
        task = ArmTask(FakeArm(), bins=100)
        driver = MapElites(task.archive(), task.variation(), seed=8, initial=initial, batch_size=400)
        driver.run(budget, Evaluator(task), progress=False)
        results[name] = archive_summary(driver.archive, task.qd_offset)
    me, rand = results["map-elites"], results["random"]
    assert me["coverage"] > rand["coverage"] + 0.025
    assert me["qd_score"] > 1.1 * rand["qd_score"]
    assert me["mean"] > rand["mean"]


def test_the_duty_map_fills_and_respects_dead_runs():
    task = HexapodDutyTask(FakeHexapod())
    driver = MapElites(task.archive(), task.variation(), seed=2, initial=task.initial_batch,
                       batch_size=task.batch_size)
    driver.run(4200, Evaluator(task), progress=False)
    assert driver.evaluations == 4200 and driver.archive.filled_count > 50
    assert not np.any(driver.archive.params[driver.archive.filled][:, 0] == 1.0)  # dead runs never archived
    assert driver.invalid > 0


@pytest.mark.dask
def test_bad_dask_addresses_are_one_line_errors():
    pytest.importorskip("distributed")
    from hal.errors import AdaptError
    from learning import evaluation

    task, _ = _arm_driver()
    with pytest.raises(AdaptError, match="local:N"):
        dask_cluster(task, "local:many")
    with pytest.raises(AdaptError, match="cannot reach a Dask scheduler"):
        dask_cluster(task, evaluation.DaskOptions("tcp://127.0.0.1:9", timeout=0.5))
