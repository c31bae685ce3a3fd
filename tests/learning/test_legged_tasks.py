"""The legged robots' maps (spec 3.1-3.3 for any number of feet) on a fake simulator."""

from types import SimpleNamespace

import numpy as np
import pytest

from learning.legged import TASKS, legged_task


class FakeLegged:
    """Four feet, 24 parameters: the duty factors are the first four parameters."""

    controller, n_params, feet, model_hash, damage, duration = "periodic", 24, 4, "abc", None, 5.0
    engine_info = {"engine": "cpu"}

    def evaluate(self, params: np.ndarray) -> SimpleNamespace:
        n = len(params)
        return SimpleNamespace(duty_factor=params[:, :4], orientation=params[:, 4:10], forward=params[:, 10],
                               endpoint=params[:, 11:13] - 0.5, endpoint_yaw=params[:, 13],
                               contacts=np.ones((n, 4, 100), bool), valid=np.ones(n, bool))


@pytest.mark.parametrize("kind", TASKS)
def test_each_legged_map_is_named_after_its_robot_and_fills(kind):
    task = legged_task(kind, FakeLegged(), "ant", contact_steps=100)
    assert task.name == f"ant-{kind}" and task.param_dim == 24
    meta = task.metadata()
    assert meta["robot"] == "ant" and meta["feet"] == 4 and meta["controller"] == "periodic"
    params = np.random.default_rng(0).random((50, 24))
    evaluation = task.evaluate(params)
    archive = task.archive()
    archive.add(params, evaluation.descriptors, evaluation.performance, extras=evaluation.extras)
    assert len(archive) > 5
    if kind == "duty":
        assert archive.definition()[0]["bins"] == [5, 5, 5, 5] and task.descriptor_names == ("duty0", "duty1", "duty2",
                                                                                            "duty3")
    if kind == "endpoint":
        assert evaluation.extras["contacts"].shape == (50, 4, 100)


def test_an_unknown_legged_map_is_refused():
    with pytest.raises(ValueError, match="duty, orientation, endpoint"):
        legged_task("gallop", FakeLegged(), "ant")
