"""`adapt map new --dask`: a scheduler that cannot be reached, or certificates that cannot be read, end
the command within the timeout with one line and exit code 2, never a traceback or a 5-minute wait."""

from __future__ import annotations

import socket
import time

import pytest

from learning.tasks import ArmTask
from tests.learning.test_tasks import FakeArm
from tools import cli, cmd_map

pytest.importorskip("distributed")
pytestmark = pytest.mark.dask


@pytest.fixture(autouse=True)
def fake_arm(monkeypatch):
    monkeypatch.setattr(cmd_map, "build_task", lambda name, **engine: ArmTask(FakeArm(), bins=20))


def _new(capsys, tmp_path, *dask: str) -> tuple[int, str]:
    code = cli.main(["map", "new", "--task", "arm", "--evals", "200", "--out", str(tmp_path / "m.npz"), *dask])
    return code, capsys.readouterr().err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_scheduler_is_one_line_within_dask_timeout(capsys, tmp_path):
    address = f"tcp://127.0.0.1:{_free_port()}"
    start = time.monotonic()
    code, err = _new(capsys, tmp_path, "--dask", address, "--dask-timeout", "1.5")
    assert time.monotonic() - start < 1.5 + 4.0
    assert code == 2
    assert err.startswith(f"error: cannot reach a Dask scheduler at {address} within 1.5 s")
    assert err.count("\n") == 1 and "Traceback" not in err


def test_tls_without_certificates_or_with_a_missing_file_is_one_line(capsys, tmp_path):
    address = f"tls://127.0.0.1:{_free_port()}"
    code, err = _new(capsys, tmp_path, "--dask", address)
    assert code == 2 and err.startswith(f"error: {address} needs a CA and a client certificate")
    assert err.count("\n") == 1
    missing = tmp_path / "ca.pem"
    code, err = _new(capsys, tmp_path, "--dask", address, "--dask-tls-ca", str(missing),
                     "--dask-tls-cert", str(missing))
    assert code == 2 and err.startswith(f"error: cannot read the Dask TLS CA file {missing}: No such file")
    assert err.count("\n") == 1
