"""A robot kind the project does not ship, registered as one scenario, goes through `map new`, `recover` and
`tbr` on the same code paths as the hexapod: the registry is the only place that knows it."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from hal.robot import JointLimits, Robot
from hal.types import Pose2D
from learning.archive import Archive, GridArchive
from learning.mboa import HEXAPOD
from learning.tasks import Evaluation, Task
from learning.variation import PolynomialMutation, Variation
from tests.hal.fakes import FakeBus, FakeOdometry
from tests.learning.test_tbr_fakes import FakeEndpointSim
from tools import scenarios
from tools.cli import main

JOINTS = ("slide", "tilt")


def distance(q: np.ndarray, broken: bool = False) -> np.ndarray:
    """How far the slider gets holding posture ``q`` (rad); broken, a positive slide hurts."""
    q = np.atleast_2d(q)
    far = 0.5 * q[:, 0] + 0.3 * q[:, 1] - 0.2 * np.sum(q**2, axis=1)
    return far - 0.8 * np.maximum(q[:, 0], 0.0) if broken else far


def posture(params: np.ndarray) -> np.ndarray:
    return 2.0 * np.asarray(params, dtype=float)[..., :2] - 1.0


class SliderMap(Task):
    """Map task: descriptor = the two parameters, performance = the intact slider's distance."""

    name = "slider-map"
    param_dim = 2
    descriptor_names = ("p0", "p1")
    initial_batch = 50
    batch_size = 50

    def evaluate(self, params: np.ndarray) -> Evaluation:
        params = np.asarray(params, dtype=float)
        return Evaluation(params.copy(), distance(posture(params)), np.ones(len(params), bool))

    def archive(self) -> Archive:
        return GridArchive([8, 8], [0.0, 0.0], [1.0, 1.0], 2)

    def variation(self) -> Variation:
        return PolynomialMutation(eta=10.0, rate=0.5)

    def metadata(self) -> dict[str, Any]:
        return {**super().metadata(), "robot": "slider", "duration": 1.0}


class SliderTrial(Task):
    """Trial task: hold the elite's posture for a second; the score is where the odometry says it got."""

    name = "slider"
    config = HEXAPOD.with_(alpha=None, max_trials=6)
    duration = 1.0
    period = 0.1

    def controller(self, params: np.ndarray) -> Callable[[float], np.ndarray]:
        q = posture(params)
        return lambda t: q

    def score(self, trajectory: Any) -> float:
        x = float(trajectory.poses[-1, 0])
        return x if math.isfinite(x) else math.nan

    def prior(self, elites: Any) -> np.ndarray:
        return elites.performance


class SliderOdometry(FakeOdometry):
    """The distance of the posture the joints hold (after the first half of the episode)."""

    def __init__(self, bus: FakeBus, broken: bool) -> None:
        super().__init__(bus.clock)
        self.bus, self.broken = bus, broken

    def pose(self) -> Pose2D:
        held = self.clock.now() - self.origin >= 0.5
        x = float(distance(self.bus.positions, self.broken)[0]) if held else 0.0
        return Pose2D(x, 0.0, 0.0, self.clock.now())


BUILT: list[Robot] = []


def slider_robot(damage: Any, reality_gap: int | None, seed: int) -> Robot:
    bus = FakeBus(JOINTS)
    robot = Robot(bus, JointLimits(JOINTS, np.full(2, -1.0), np.full(2, 1.0)), clock=bus.clock,
                  odometry=SliderOdometry(bus, damage == "broken"), name="slider", kind="slider")
    BUILT.append(robot)
    return robot


@pytest.fixture
def slider(monkeypatch: pytest.MonkeyPatch) -> scenarios.Scenario:
    s = scenarios.Scenario(
        kind="slider",
        trial_task=lambda metadata, target: SliderTrial(),
        map_tasks={"slider-map": SliderMap},
        simulated=slider_robot,
        damage=lambda text, legs: text,
        endpoint_simulator=lambda duration, nthread, damage: FakeEndpointSim(),
        endpoint_controller=SliderTrial().controller,
    )
    monkeypatch.setitem(scenarios.SCENARIOS, "slider", s)
    BUILT.clear()
    return s


def test_a_registered_robot_gets_a_map_recovers_and_evolves_a_repertoire(slider, tmp_path, capsys) -> None:
    out = tmp_path / "slider.npz"
    assert main(["map", "new", "--task", "slider-map", "--evals", "400", "--out", str(out), "--workers", "1",
                 "--no-progress", "--json"]) == 0
    built = json.loads(capsys.readouterr().out)
    assert built["task"] == "slider-map" and built["filled"] > 20

    assert main(["recover", "--map", str(out), "--robot", "slider", "--damage", "broken", "--settle", "0",
                 "--json"]) == 0
    (run,) = json.loads(capsys.readouterr().out)["runs"]
    assert 1 <= run["trials"] <= 6 and len(BUILT) == 1 and BUILT[0].bus.closed
    assert run["best"] > 0.0  # a posture that moves forward although a positive slide now hurts

    rep = tmp_path / "slider-rep.npz"
    assert main(["tbr", "--robot", "slider", "--generations", "4", "--pop-size", "6", "--transfer-every", "2",
                 "--out", str(rep), "--no-progress", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["transfers"] == 2 and len(BUILT) == 3  # one fresh slider per transfer


def test_the_registry_refuses_a_map_task_name_another_robot_owns(slider) -> None:
    with pytest.raises(ValueError, match="already belongs to the hexapod"):
        scenarios.register(scenarios.Scenario(kind="other", trial_task=lambda m, t: SliderTrial(),
                                              map_tasks={"hexapod-duty": SliderMap}, simulated=slider_robot))


def test_a_robot_without_endpoint_controllers_is_told_so(slider, monkeypatch) -> None:
    monkeypatch.setitem(scenarios.SCENARIOS, "bare", scenarios.Scenario(
        kind="bare", trial_task=lambda m, t: SliderTrial(), map_tasks={}, simulated=slider_robot))
    with pytest.raises(scenarios.AdaptError, match="the bare has no endpoint controller"):
        scenarios.transfer_robot("bare", lambda seed: slider_robot(None, None, seed), "sim", 0, 1.0)
