"""The emulated serial robot (servo emulator on a pty, MuJoCo behind it, the unmodified Dynamixel bus) against
the simulated robot of the same scenario.

Tolerances: the emulated robot's goals are the servos' ticks (2 pi / 4096 rad), so it is compared with the
simulated robot driven by the same tick-quantised goals: its poses and IT&E decisions are then identical (poses
to 1e-12 m, measured scores to 1e-9), its joint readings within half a tick. Against the unquantised simulated
robot the arm's postures land within 1 mm, but a sub-millimetre difference can still flip M-BOA's choice
between two nearly tied cells, and the walking hexapod's contact dynamics amplify a tick's difference to
centimetres (see docs/ite-report.md): hence the comparisons at the servos' resolution.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import sim
from controllers import TRIPOD_PARAMS, run_episode, tripod
from controllers.episode import run_trial
from learning.archive import Elites
from learning.experiments import recover_on_robot
from learning.mapfile import load
from sim.emulated import make_emulated_robot
from tests.sim.capsize import turn_over
from tools.scenarios import Reach, Walk

TICK = 2 * np.pi / 4096
ARM_MAP = Path(__file__).resolve().parents[2] / "sim" / "maps" / "arm.npz"


def quantised(controller: Callable[[float], np.ndarray]) -> Callable[[float], np.ndarray]:
    return lambda t: np.round(controller(t) / TICK) * TICK


class TickWalk(Walk):
    """The hexapod task with goals rounded to servo ticks, as the Dynamixel bus sends them."""

    def controller(self, params: np.ndarray) -> Callable[[float], np.ndarray]:
        return quantised(super().controller(params))


def test_emulated_hexapod_is_the_simulated_one_at_servo_resolution() -> None:
    runs = []
    for make, controller in [(sim.make_robot, quantised(tripod())), (make_emulated_robot, tripod())]:
        with make("hexapod", damage="C4:2", reality_gap=3, seed=0) as robot:
            robot.enable()
            runs.append(run_episode(robot, controller, 1.0))
    np.testing.assert_allclose(runs[1].poses, runs[0].poses, rtol=0, atol=1e-12)
    np.testing.assert_allclose(runs[1].joint_positions, runs[0].joint_positions, rtol=0, atol=TICK / 2 + 1e-12)


def test_a_capsized_emulated_hexapod_is_set_back_on_its_feet_before_a_trial() -> None:
    with make_emulated_robot("hexapod", seed=0) as robot:
        robot.enable()
        turn_over(robot)
        assert robot.capsized()
        trial = run_trial(robot, tripod(), 2.0, settle=0.2)
    assert trial.righted and trial.trajectory.final_pose[0] > 0.2  # it walks: on its back it would not


def test_emulated_servos_boot_limp_and_answer_on_the_pty() -> None:
    with make_emulated_robot("arm", seed=0) as robot:
        assert robot.server.path.startswith("/dev/pts/")
        assert robot.world.model.actuator_gainprm[:, 0].max() == 0.0  # torque off until enabled
        robot.enable()  # a SYNC WRITE: no reply, so only a later reply proves the servos handled it
        np.testing.assert_allclose(robot.read_positions(), robot.world.positions(), atol=TICK / 2 + 1e-12)
        assert robot.world.model.actuator_gainprm[:, 0].min() > 0.0


@pytest.mark.slow
def test_hexapod_recovery_takes_the_same_decisions() -> None:
    rng = np.random.default_rng(1)
    params = np.clip(TRIPOD_PARAMS + rng.choice([-0.15, 0.0, 0.15], (40, 36)), 0, 1)
    rep = Elites(rng.uniform(0, 1, (40, 6)).round(2), rng.uniform(0.2, 0.8, 40), params)
    task = TickWalk()
    config = task.config.with_(max_trials=3)
    results = []
    for make in (sim.make_robot, make_emulated_robot):
        with make("hexapod", damage="C4:2", reality_gap=5, seed=5) as robot:
            results.append(recover_on_robot(robot, rep, task, config=config, seed=5, settle=0.5))
    a, b = results
    assert [t.cell for t in a.trials] == [t.cell for t in b.trials] and a.stopped == b.stopped
    np.testing.assert_allclose([t.measured for t in b.trials], [t.measured for t in a.trials], rtol=0, atol=1e-9)


class TickReach(Reach):
    """The arm task with goals rounded to servo ticks."""

    def controller(self, params: np.ndarray) -> Callable[[float], np.ndarray]:
        return quantised(super().controller(params))


@pytest.mark.slow
def test_arm_recovery_takes_the_same_decisions() -> None:
    rep = Elites.of(load(ARM_MAP))
    results = []
    for make, task in ((sim.make_robot, TickReach((0.3, 0.3))), (make_emulated_robot, Reach((0.3, 0.3)))):
        with make("arm", damage="offset4", reality_gap=2, seed=0) as robot:
            results.append(recover_on_robot(robot, rep, task, settle=0.5))
    a, b = results
    assert [t.cell for t in a.trials] == [t.cell for t in b.trials] and a.stopped == b.stopped
    np.testing.assert_allclose([t.measured for t in b.trials], [t.measured for t in a.trials], rtol=0, atol=1e-9)


def test_arm_postures_land_within_a_millimetre_of_the_unquantised_simulation() -> None:
    rep = Elites.of(load(ARM_MAP))
    task = Reach((0.3, 0.3))
    ends = []
    for make in (sim.make_robot, make_emulated_robot):
        with make("arm", damage="offset4", seed=0) as robot:
            robot.enable()
            ends.append([task.outcome(run_episode(robot, task.controller(rep.params[c]), task.duration))
                         for c in (10, 2000, 4000)])
    np.testing.assert_allclose(ends[1], ends[0], rtol=0, atol=1e-3)
