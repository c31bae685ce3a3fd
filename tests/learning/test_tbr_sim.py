"""TBR-Evolution and T-Resilience end to end on the MuJoCo hexapod: batched simulation for the search,
HAL episodes on a robot that is not the self-model for every transfer or test."""

from __future__ import annotations

import numpy as np
import pytest

sim = pytest.importorskip("sim")

from controllers import Hexapod24  # noqa: E402
from learning.t_resilience import TResilience, TResilienceConfig  # noqa: E402
from learning.tbr import TBRConfig, TBREvolution  # noqa: E402
from learning.transferability import RobotEpisodes  # noqa: E402


def test_tbr_transfers_are_hal_episodes_on_the_reality_gap_robot():
    simulator = sim.BatchSimulator(robot="hexapod", controller="24", duration=3.0, nthread=1)
    robot = RobotEpisodes(lambda: sim.make_robot("hexapod", reality_gap=7), Hexapod24)
    res = TBREvolution(simulator, TBRConfig(pop_size=8, generations=2, transfer_every=1, seed=0), robot).run()
    assert robot.count == 2 == len(res.transferability.transfers)
    for t in res.transferability.transfers:
        assert np.all(np.isfinite(t.measured))
        # the same controller, simulated alone, lands where the batch said (the batch and HAL paths agree
        # on the nominal model; the transfer is on the perturbed one)
        assert np.allclose(simulator.evaluate(t.params[None]).endpoint[0], t.simulated, atol=1e-6)
        assert t.descriptor.shape == (600,)
    assert len(res.repertoire) > 0


def test_t_resilience_on_a_missing_leg():
    self_model = sim.BatchSimulator(robot="hexapod", controller="24", duration=3.0, nthread=1)
    robot = RobotEpisodes(lambda: sim.make_robot("hexapod", damage="C4:2"), Hexapod24)
    res = TResilience(self_model, robot, TResilienceConfig(budget=4, pop_size=12, generations=8)).run()
    assert robot.count == 4 and np.isfinite(res.best_measured)
