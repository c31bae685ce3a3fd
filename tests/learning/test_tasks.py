"""Map tasks over injected simulators, and the thesis' endpoint quality (orientation error).

The fakes at the top have the shape of the simulator contract (``sim.BatchSimulator``,
``sim.ArmKinematics``) and are cheap and deterministic, so the other MAP-Elites tests use them too.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass

import numpy as np
import pytest

from learning.archive import NEW, GridArchive
from learning.tasks import (
    ArmTask,
    Evaluation,
    HexapodDutyTask,
    HexapodEndpointTask,
    HexapodOrientationTask,
    desired_yaw,
    endpoint_quality,
    orientation_error,
)
from learning.variation import DiscreteResample, PolynomialMutation

ARM_LINK = 0.62 / 8


class FakeArm:
    """Planar 8-link forward kinematics (zero pose along +y), like ``sim.ArmKinematics``."""

    model_hash = "fake-arm"
    damage = None

    def evaluate(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        angles = np.pi * (np.asarray(params, dtype=float) - 0.5)
        heading = np.cumsum(angles, axis=1)
        x = -ARM_LINK * np.sin(heading).sum(axis=1)
        y = ARM_LINK * np.cos(heading).sum(axis=1)
        return np.stack([x, y], axis=1), angles


@dataclass
class FakeEpisodes:
    forward: np.ndarray
    displacement: np.ndarray
    yaw: np.ndarray
    duty_factor: np.ndarray
    orientation: np.ndarray
    endpoint: np.ndarray
    endpoint_yaw: np.ndarray
    contacts: np.ndarray
    valid: np.ndarray


class FakeHexapod:
    """A deterministic stand-in for ``sim.BatchSimulator``: smooth functions of the parameters with the
    same fields and shapes (T = 10 contact samples). Runs whose first parameter is exactly 1 are dead."""

    model_hash = "fake-hexapod"
    engine_info = {"engine": "fake"}
    damage = None
    duration = 5.0
    steps = 10

    def __init__(self, controller: str = "36"):
        self.controller = controller

    def evaluate(self, params: np.ndarray) -> FakeEpisodes:
        p = np.asarray(params, dtype=float)
        n, dim = p.shape
        legs = p.reshape(n, 6, dim // 6)
        duty = legs[:, :, -1] ** 1.3
        forward = 2.0 * np.sin(np.pi * legs[:, :, 0]).mean(axis=1) * (1.0 - np.abs(duty - 0.5).mean(axis=1))
        turn = legs[:, :3, 1].mean(axis=1) - legs[:, 3:, 1].mean(axis=1)
        yaw = 1.5 * turn
        endpoint = np.stack([forward * np.cos(yaw / 2) - 0.3, forward * np.sin(yaw / 2)], axis=1)
        contacts = (np.arange(self.steps) / self.steps)[None, None, :] < duty[:, :, None]
        orientation = np.clip(np.abs(np.concatenate([legs[:, :, 0] - 0.5], axis=1)) * 1.8, 0, 1)
        return FakeEpisodes(forward=forward, displacement=endpoint.copy(), yaw=yaw, duty_factor=duty,
                            orientation=orientation, endpoint=endpoint, endpoint_yaw=yaw + 0.1 * turn,
                            contacts=contacts, valid=p[:, 0] != 1.0)


def test_orientation_error_matches_the_circle_geometry():
    # straight ahead or straight back, heading unchanged: no error
    assert orientation_error(np.array([[0.5, 0.0], [-0.4, 0.0]]), np.zeros(2)) == pytest.approx([0, 0])
    # a quarter circle of radius r centred at (0, r) ends at (r, r) heading +90 degrees
    assert desired_yaw(np.array([0.3, 0.3])) == pytest.approx(np.pi / 2)
    assert orientation_error(np.array([[0.3, 0.3]]), np.array([np.pi / 2])) == pytest.approx([0.0])
    # the same point reached heading straight: 90 degrees off
    assert orientation_error(np.array([[0.3, 0.3]]), np.array([0.0])) == pytest.approx([np.pi / 2])
    # pure sideways step to (0, 2r): a half circle, so the robot should face backwards (+-pi)
    assert orientation_error(np.array([[0.0, 0.2]]), np.array([-np.pi])) == pytest.approx([0.0], abs=1e-12)
    # errors wrap: 350 degrees of yaw is 10 degrees off a straight line
    assert orientation_error(np.array([[1.0, 0.0]]), np.array([np.deg2rad(350)])) == pytest.approx(
        [np.deg2rad(10)])
    assert endpoint_quality(np.array([[0.3, 0.3]]), np.array([0.0])) == pytest.approx([-np.pi / 2])


def test_duty_task_rounds_descriptors_and_uses_the_thesis_grid_and_operator():
    task = HexapodDutyTask(FakeHexapod("36"))
    params = np.random.default_rng(0).random((5, 36))
    ev = task.evaluate(params)
    assert ev.descriptors.shape == (5, 6)
    assert np.allclose(ev.descriptors, np.round(ev.descriptors, 2))
    archive = task.archive()
    assert isinstance(archive, GridArchive) and archive.cells == 5 ** 6
    assert archive.replacement.margin == 0.05 and archive.replacement.prefer_centre
    # cell = round(4 d) in each dimension
    assert archive.grid_index(np.array([[0.0, 0.12, 0.13, 0.5, 0.87, 1.0]])).tolist() == [[0, 0, 1, 2, 3, 4]]
    assert isinstance(task.variation(), DiscreteResample)
    assert (task.initial_batch, task.batch_size) == (200, 400)
    meta = task.metadata()
    assert meta["task"] == "hexapod-duty" and meta["controller"] == "36" and meta["model_hash"] == "fake-hexapod"


def test_hexapod_tasks_refuse_the_wrong_controller():
    with pytest.raises(ValueError, match="24-parameter"):
        HexapodEndpointTask(FakeHexapod("36"))
    with pytest.raises(ValueError, match="36-parameter"):
        HexapodDutyTask(FakeHexapod("24"))


def test_orientation_task_reads_the_orientation_fractions():
    sim = FakeHexapod("36")
    params = np.random.default_rng(1).random((4, 36))
    ev = HexapodOrientationTask(sim).evaluate(params)
    assert np.allclose(ev.descriptors, np.round(sim.evaluate(params).orientation, 2))


def test_endpoint_task_scores_orientation_and_keeps_yaw_and_contacts():
    sim = FakeHexapod("24")
    task = HexapodEndpointTask(sim, contact_steps=sim.steps)
    params = np.random.default_rng(2).random((6, 24))
    ev = task.evaluate(params)
    eps = sim.evaluate(params)
    assert np.allclose(ev.performance, -orientation_error(eps.endpoint, eps.endpoint_yaw))
    assert ev.extras["contacts"].shape == (6, 6, sim.steps) and ev.extras["yaw"].shape == (6,)
    archive = task.archive()
    assert archive.cells == 51 * 35
    result = archive.add(params, ev.descriptors, ev.performance, ev.extras, ev.valid)
    assert result.added >= 1
    cell = result.cells[result.status == NEW][0]
    row = int(np.flatnonzero(result.cells == cell)[0])
    assert archive.extras["yaw"][cell] == ev.extras["yaw"][row]


def test_arm_task_prefers_smooth_postures_and_finds_the_end_effector():
    task = ArmTask(FakeArm())
    straight = np.full((1, 8), 0.5)
    ev = task.evaluate(straight)
    assert ev.descriptors == pytest.approx(np.array([[0.0, 0.62]]))
    assert ev.performance == pytest.approx([0.0])
    bent = np.array([[0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0]])
    assert task.evaluate(bent).performance == pytest.approx([-0.25])
    assert isinstance(task.variation(), PolynomialMutation) and task.variation().rate == 1 / 8


def test_tasks_pickle_and_evaluations_concatenate_in_order():
    task = pickle.loads(pickle.dumps(HexapodDutyTask(FakeHexapod())))
    params = np.random.default_rng(3).random((7, 36))
    whole = task.evaluate(params)
    parts = Evaluation.concat([task.evaluate(params[:3]), task.evaluate(params[3:])])
    assert np.array_equal(whole.descriptors, parts.descriptors)
    assert np.array_equal(whole.performance, parts.performance)
