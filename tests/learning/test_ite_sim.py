"""IT&E trials and recoveries on the simulated hexapod and arm, checked against the batched simulator and
the arm's kinematics (independent evaluations of the same physics)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import sim
from controllers import TRIPOD_PARAMS
from learning.archive import Elites
from learning.experiments import recover_on_robot
from learning.ite import RobotTrials, try_cells
from learning.mapfile import load
from tests.sim.capsize import turn_over
from tools.protocol import _recovery_doc
from tools.scenarios import Reach, Walk

ARM_MAP = Path(__file__).resolve().parents[2] / "sim" / "maps" / "arm.npz"


def test_hexapod_trial_matches_the_batched_simulator() -> None:
    rng = np.random.default_rng(0)
    params = np.clip(TRIPOD_PARAMS + rng.choice([-0.1, 0.0, 0.1], (2, 36)), 0, 1)
    rep = Elites(rng.uniform(0, 1, (2, 6)), np.zeros(2), params)
    batch = sim.BatchSimulator(damage="C4:1", reality_gap=4, nthread=1).evaluate(params[:1])
    robot = sim.make_robot("hexapod", damage="C4:1", reality_gap=4, seed=0)
    with robot:
        trials = RobotTrials(robot, rep, Walk(), settle=1.0)
        first = trials(0)  # the settled start pose held for 1 s, then the gait: the batch's start
        # odometry noise is 1 cm per reading in the reality gap; the batched episode reports ground truth
        assert first.score == pytest.approx(float(batch.forward[0]), abs=0.05)
        assert first.robot_seconds == pytest.approx(6.0, abs=0.031)


@pytest.mark.parametrize("right", [True, False])
def test_a_robot_that_turned_over_is_set_back_on_its_feet_unless_told_not_to(right: bool) -> None:
    rep = Elites(np.zeros((1, 6)), np.zeros(1), TRIPOD_PARAMS[None])
    with sim.make_robot("hexapod") as robot:
        trials = RobotTrials(robot, rep, Walk(), settle=0.2, right_capsized=right)
        turn_over(robot)
        recovery = try_cells(trials, [0, 0], "best")
    first, second = trials.results
    assert first.righted == right and not second.righted  # a robot on its feet is left alone
    assert first.score > 0.5 if right else abs(first.score) < 0.05  # the tripod walks only on its feet
    assert [t.righted for t in recovery.trials] == [right, False]
    assert _recovery_doc(recovery).get("righted", 0) == right  # what the protocol's runs.jsonl records


@pytest.mark.parametrize(("damage", "gap", "target"), [("stuck3", None, (0.3, 0.3)),
                                                      ("offset2+stuck5", 2, (-0.3, 0.3))])
def test_arm_recovers_within_five_centimetres(damage: str, gap: int | None, target: tuple[float, float]) -> None:
    rep = Elites.of(load(ARM_MAP))
    task = Reach(target)
    kinematics = sim.ArmKinematics(damage).evaluate(rep.params).endpoints
    robot = sim.make_robot("arm", damage=damage, reality_gap=gap, seed=0)
    with robot:
        result = recover_on_robot(robot, rep, task, settle=0.5)
    assert result.best >= -0.05 and result.stopped.startswith("threshold")
    assert result.trials[0].cell == int(np.argmax(task.prior(rep)))
    if gap is None:  # the nominal arm settles on its damaged kinematics (within 1 cm after 2 s)
        for t in result.trials:
            assert t.measured == pytest.approx(-np.linalg.norm(kinematics[t.cell] - task.target), abs=0.01)
