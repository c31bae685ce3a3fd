"""Dask evaluation is not an open door: anyone who can talk to a scheduler runs code as its user. A local
cluster binds to loopback with certificates of its own and serves nothing over HTTP; a remote scheduler
is reached over TLS with certificates from files or Dask's config; bad addresses and files fail fast,
on one line."""

from __future__ import annotations

import contextlib
import http.client
import os
import socket
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from hal.errors import AdaptError
from learning.evaluation import CONNECT_TIMEOUT_S, DaskOptions, dask_cluster
from learning.tasks import ArmTask
from tests.learning.test_tasks import FakeArm

distributed = pytest.importorskip("distributed")
pytestmark = pytest.mark.dask


def _task() -> ArmTask:
    return ArmTask(FakeArm(), bins=20)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _process_tree(pid: int) -> set[int]:
    """``pid`` and its descendants, from /proc."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parents[int(entry.name)] = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    tree, grew = {pid}, True
    while grew:
        grown = tree | {child for child, parent in parents.items() if parent in tree}
        grew, tree = grown != tree, grown
    return tree


def _listening(pids: set[int]) -> set[tuple[str, int]]:
    """(address, port) of the TCP sockets these processes listen on (IPv4 and IPv6)."""
    inodes = set()
    for pid in pids:
        try:
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                with contextlib.suppress(OSError):
                    target = os.readlink(fd)
                    if target.startswith("socket:["):
                        inodes.add(target[8:-1])
        except OSError:
            continue
    found = set()
    for table, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state == "0A" and inode in inodes:
                host, port = local.split(":")
                found.add((_address(host, width), int(port, 16)))
    return found


def _address(hex_host: str, width: int) -> str:
    raw = bytes.fromhex(hex_host)
    words = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))  # little-endian 32-bit words
    return socket.inet_ntop(socket.AF_INET if width == 8 else socket.AF_INET6, words)


@pytest.fixture
def local_cluster():
    with dask_cluster(_task(), "local:1") as evaluator:
        yield evaluator


def test_the_local_cluster_refuses_an_anonymous_client(local_cluster):
    address = local_cluster.executor._client.scheduler.address
    port = address.rsplit(":", 1)[1]
    strangers = [(f"tcp://127.0.0.1:{port}", None),  # no TLS at all
                 (f"tls://127.0.0.1:{port}", distributed.security.Security.temporary())]  # certificates of its own
    for where, security in strangers:
        with pytest.raises(OSError):
            with distributed.Client(where, security=security, timeout=3) as stranger:
                stranger.submit(os.getpid).result(timeout=5)
    assert address.startswith("tls://127.0.0.1:")
    params = np.random.default_rng(0).random((30, 8))
    assert np.array_equal(local_cluster(params).performance, _task().evaluate(params).performance)


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads listening sockets from /proc")
def test_the_local_cluster_listens_on_loopback_only_and_serves_no_dashboard():
    before = _listening(_process_tree(os.getpid()))
    with dask_cluster(_task(), "local:1"):
        opened = _listening(_process_tree(os.getpid())) - before
    assert len(opened) >= 4  # scheduler, nanny, worker, and the HTTP ports Dask always opens
    assert {host for host, _ in opened} == {"127.0.0.1"}
    assert 8787 not in {port for _, port in opened}


def test_the_local_cluster_answers_no_http_request():
    with dask_cluster(_task(), "local:1"):
        ports = {port for _, port in _listening(_process_tree(os.getpid()))}
        answered = []
        for port in ports:
            for path in ("/health", "/metrics", "/info/main/workers.html", "/json/identity.json"):
                try:
                    with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=2) as reply:
                        answered.append((port, path, reply.status))
                except (urllib.error.URLError, http.client.HTTPException, OSError):
                    pass
    assert answered == []


def test_an_unreachable_scheduler_fails_within_the_timeout():
    assert CONNECT_TIMEOUT_S <= 30 and DaskOptions("tcp://x:1").timeout == CONNECT_TIMEOUT_S
    address = f"tcp://127.0.0.1:{_free_port()}"
    start = time.monotonic()
    with pytest.raises(AdaptError, match="cannot reach a Dask scheduler") as caught:
        dask_cluster(_task(), DaskOptions(address, timeout=2.0))
    assert time.monotonic() - start < 2.0 + 4.0
    assert "\n" not in caught.value.one_line() and "--dask-timeout" in caught.value.hint


def test_a_silent_scheduler_fails_within_the_timeout():
    with socket.socket() as silent:  # accepts connections (backlog) and never answers
        silent.bind(("127.0.0.1", 0))
        silent.listen()
        start = time.monotonic()
        with pytest.raises(AdaptError, match="cannot reach a Dask scheduler"):
            dask_cluster(_task(), DaskOptions(f"tcp://127.0.0.1:{silent.getsockname()[1]}", timeout=2.0))
        assert time.monotonic() - start < 2.0 + 4.0


def _pem_files(tmp_path: Path) -> tuple[Path, Path, Path, object]:
    """A CA, a certificate and its key as files, and the Security a scheduler and its workers use."""
    security = distributed.security.Security.temporary()
    files = []
    for name, text in (("ca.pem", security.tls_ca_file), ("cert.pem", security.tls_client_cert),
                       ("key.pem", security.tls_client_key)):
        (tmp_path / name).write_text(text)
        files.append(tmp_path / name)
    return files[0], files[1], files[2], security


def test_a_missing_certificate_file_is_a_one_line_error(tmp_path):
    ca, cert, key, _ = _pem_files(tmp_path)
    missing = tmp_path / "missing.pem"
    for files in ({"tls_ca": missing, "tls_cert": cert, "tls_key": key},
                  {"tls_ca": ca, "tls_cert": missing, "tls_key": key},
                  {"tls_ca": ca, "tls_cert": cert, "tls_key": missing}):
        options = DaskOptions("tls://127.0.0.1:9", **{k: str(v) for k, v in files.items()})
        with pytest.raises(AdaptError, match=f"cannot read the Dask TLS .* file {missing}") as caught:
            dask_cluster(_task(), options)
        assert "\n" not in caught.value.one_line()


def test_a_garbled_certificate_or_a_tls_address_without_one_is_a_one_line_error(tmp_path):
    ca, cert, _, _ = _pem_files(tmp_path)
    garbled = tmp_path / "garbled.pem"
    garbled.write_text("not a certificate\n")
    with pytest.raises(AdaptError, match="cannot load the Dask TLS certificates"):
        dask_cluster(_task(), DaskOptions("tls://127.0.0.1:9", tls_ca=str(ca), tls_cert=str(garbled)))
    with pytest.raises(AdaptError, match="needs a CA and a client certificate"):
        dask_cluster(_task(), DaskOptions("tls://127.0.0.1:9"))
    with pytest.raises(AdaptError, match="unencrypted"):
        dask_cluster(_task(), DaskOptions("tcp://127.0.0.1:9", tls_ca=str(ca), tls_cert=str(cert)))


def test_a_tls_scheduler_is_joined_with_certificates_from_files_or_from_dask_config(tmp_path):
    import dask

    ca, cert, key, security = _pem_files(tmp_path)
    params = np.random.default_rng(2).random((30, 8))
    expected = _task().evaluate(params).performance
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  security=security, dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tls://")
        with dask_cluster(_task(), DaskOptions(address, str(ca), str(cert), str(key))) as evaluator:
            assert np.array_equal(evaluator(params).performance, expected)
        config = {"distributed.comm.tls.ca-file": str(ca), "distributed.comm.tls.client.cert": str(cert),
                  "distributed.comm.tls.client.key": str(key)}
        with dask.config.set(config), dask_cluster(_task(), address) as evaluator:
            assert np.array_equal(evaluator(params).performance, expected)
        (tmp_path / "other").mkdir()
        _, stranger_cert, stranger_key, _ = _pem_files(tmp_path / "other")  # not signed by the cluster's CA
        with pytest.raises(AdaptError, match="cannot reach"):
            dask_cluster(_task(), DaskOptions(address, str(ca), str(stranger_cert), str(stranger_key), timeout=3.0))
