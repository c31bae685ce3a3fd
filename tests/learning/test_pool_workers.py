"""Local pool workers live and die with the process that made the pool: a driver killed with SIGKILL (no
clean-up runs there) leaves no orphaned worker holding a simulator's memory and a core."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from learning.evaluation import local_pool
from learning.tasks import ArmTask
from tests.learning.test_tasks import FakeArm

REPO = Path(__file__).resolve().parents[2]

_DRIVER = textwrap.dedent("""
    import sys, threading, time
    sys.path.insert(0, {repo!r})
    import numpy as np
    from learning.evaluation import local_pool
    from learning.tasks import ArmTask
    from tests.learning.test_tasks import FakeArm

    pools = []

    def start():
        pool = local_pool(ArmTask(FakeArm()), 2)
        pools.append(pool)
        pool(np.random.default_rng(0).random((40, 8)))  # two chunks: both workers start
        print(" ".join(str(pid) for pid in pool.executor._processes), flush=True)

    if __name__ == "__main__":
        if sys.argv[1] == "thread":  # workers spawned by a thread that has ended by the kill
            spawner = threading.Thread(target=start)
            spawner.start()
            spawner.join()
        else:
            start()
        time.sleep(120)
""")


def _alive(pid: int) -> bool:
    """Running and not a zombie (an exited orphan may wait for a reaper that never comes)."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False
    except OSError:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True


@pytest.mark.parametrize("spawned_by", ["main", "thread"])
def test_pool_workers_exit_soon_after_their_parent_is_killed(tmp_path, spawned_by):
    script = tmp_path / "driver.py"
    script.write_text(_DRIVER.format(repo=str(REPO)))
    parent = subprocess.Popen([sys.executable, str(script), spawned_by], stdout=subprocess.PIPE, text=True)
    workers: list[int] = []
    try:
        workers = [int(pid) for pid in parent.stdout.readline().split()]
        assert len(workers) == 2 and all(_alive(pid) for pid in workers)
        parent.send_signal(signal.SIGKILL)
        assert parent.wait(timeout=10) == -signal.SIGKILL
        deadline = time.monotonic() + 3.0
        while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert [pid for pid in workers if _alive(pid)] == []
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        parent.stdout.close()
        for pid in workers:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_workers_outlive_the_thread_that_spawned_them():
    task = ArmTask(FakeArm())
    params = np.random.default_rng(1).random((40, 8))
    pool = local_pool(task, 2)
    try:
        spawner = threading.Thread(target=pool, args=(params,))
        spawner.start()
        spawner.join()
        time.sleep(0.5)
        assert np.array_equal(pool(params).performance, task.evaluate(params).performance)
    finally:
        pool.close()
