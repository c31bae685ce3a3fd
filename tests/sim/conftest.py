"""Shared simulators: compiling is cheap, but episodes are worth reusing across tests."""

import numpy as np
import pytest

import sim
from controllers import TRIPOD_PARAMS


@pytest.fixture(scope="session")
def intact() -> sim.BatchSimulator:
    return sim.BatchSimulator(nthread=2)


@pytest.fixture(scope="session")
def tripod_episode(intact):
    return intact.evaluate(TRIPOD_PARAMS[None])


@pytest.fixture(scope="session")
def random_params() -> np.ndarray:
    return np.random.default_rng(1234).random((48, 36))
