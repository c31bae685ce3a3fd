"""Scans retry what came back corrupt or late, within bounds, and say how many replies were corrupt."""

import time

import pytest

from .conftest import chain_and_bus

ALL = list(range(1, 19))


@pytest.fixture(params=[2.0, 1.0])
def chain_port(request):
    chain, bus = chain_and_bus(protocol=request.param)
    yield chain, bus.port
    chain.faults.clear()
    bus.close()


def test_a_corrupt_reply_is_retried_and_counted(chain_port):
    chain, port = chain_port
    chain.faults.corrupt(1, ids=[7])
    scan = port.scan()
    assert [p.id for p in scan] == ALL
    assert scan.corrupt == 1 and scan.rounds == 1 and scan.complete and not scan.unresolved


def test_a_late_reply_is_retried_rather_than_taken_for_an_absent_servo(chain_port):
    chain, port = chain_port
    chain.faults.delay(0.03, ids=[5])  # far beyond a scan's short wait for one reply
    scan = port.scan(ids=None if port.protocol < 2.0 else range(40))  # 2.0: id by id when named
    assert [p.id for p in scan] == ALL and scan.complete and scan.corrupt == 0


def test_corruption_that_outlasts_the_retries_is_reported_within_bounds(chain_port):
    chain, port = chain_port
    chain.faults.corrupt(1000, ids=[7])
    t0 = time.monotonic()
    scan = port.scan()
    took = time.monotonic() - t0
    assert [p.id for p in scan] == [i for i in ALL if i != 7] and not scan.complete
    assert scan.corrupt == port.retries + 1 and scan.rounds == port.retries
    assert scan.unresolved == (() if port.protocol >= 2.0 else (7,))
    assert took < 2.5


def test_clean_scans_cost_no_retry(chain_port):
    chain, port = chain_port
    scan = port.scan()
    assert [p.id for p in scan] == ALL and (scan.corrupt, scan.rounds, scan.complete) == (0, 0, True)
