"""Batched episodes: determinism, pickling, hashes, and agreement with the HAL path."""

import dataclasses
import pickle

import numpy as np
import pytest

import sim
from controllers import TRIPOD_PARAMS, Hexapod24, Hexapod36, run_episode


def _equal(a: sim.EpisodeBatch, b: sim.EpisodeBatch) -> bool:
    return all(np.array_equal(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))


def test_episode_batch_shapes(intact, random_params):
    ep = intact.evaluate(random_params[:5])
    assert len(ep) == 5
    assert ep.forward.shape == (5,) and ep.displacement.shape == (5, 2) and ep.yaw.shape == (5,)
    assert ep.duty_factor.shape == (5, 6) and ep.orientation.shape == (5, 6)
    assert ep.endpoint.shape == (5, 2) and ep.endpoint_yaw.shape == (5,)
    assert ep.contacts.shape == (5, 6, 167) and ep.contacts.dtype == bool
    assert ep.valid.dtype == bool
    np.testing.assert_array_equal(ep.duty_factor, np.round(ep.contacts.mean(axis=2), 2))
    np.testing.assert_array_equal(ep.forward, ep.displacement[:, 0])
    assert np.all((ep.orientation >= 0) & (ep.orientation <= 1))
    assert _equal(ep[1:3], intact.evaluate(random_params[1:3]))


def test_results_are_bit_identical_whatever_the_batch_split_or_thread_count(intact, random_params):
    params = random_params[:20]
    reference = intact.evaluate(params)
    assert _equal(reference, sim.BatchSimulator(nthread=1, chunk=20).evaluate(params))
    assert _equal(reference, sim.BatchSimulator(nthread=2, chunk=3).evaluate(params))
    pieces = sim.EpisodeBatch.concatenate([intact.evaluate(params[i:i + 7]) for i in range(0, 20, 7)])
    assert _equal(reference, pieces)
    assert _equal(intact.evaluate(params[13]), reference[13])


def test_pickles_without_compiled_objects_and_evaluates_the_same(intact, random_params):
    intact.evaluate(random_params[:1])
    blob = pickle.dumps(intact)
    assert len(blob) < 5000  # the model and thread pool are not in it
    clone = pickle.loads(blob)
    assert clone._sim is None and clone._runner is None
    assert _equal(clone.evaluate(random_params[:4]), intact.evaluate(random_params[:4]))


def test_model_hash_names_model_damage_and_gap(intact):
    assert intact.model_hash == sim.BatchSimulator().model_hash
    assert len(intact.model_hash) == 12
    others = {sim.BatchSimulator(damage="C4:2").model_hash, sim.BatchSimulator(reality_gap=1).model_hash,
              sim.BatchSimulator(reality_gap=2).model_hash, sim.BatchSimulator(controller="24").model_hash,
              sim.BatchSimulator(duration=3.0).model_hash}
    assert len(others) == 5 and intact.model_hash not in others


def test_24_parameter_controller_batches(random_params):
    simulator = sim.BatchSimulator(controller="24", duration=3.0, nthread=2)
    params = np.random.default_rng(5).random((6, 24))
    ep = simulator.evaluate(params)
    assert ep.contacts.shape == (6, 6, 100)
    np.testing.assert_array_equal(ep.endpoint, ep.displacement)  # a 3-s episode ends at its endpoint
    with pytest.raises(ValueError):
        simulator.evaluate(random_params[:2])


@pytest.mark.parametrize("damage, gap, controller, params", [
    (None, None, Hexapod36, TRIPOD_PARAMS),
    (None, None, Hexapod36, np.random.default_rng(11).random(36)),
    (None, None, Hexapod24, np.random.default_rng(12).random(24)),
    ("C4:3", 5, Hexapod36, TRIPOD_PARAMS),
])
def test_hal_path_and_batched_path_agree(damage, gap, controller, params):
    """Both paths step the same model from the same settled state and warm start with the same held
    targets (latency included), so they agree to the last bit; the tolerance (1e-9 m, rad) only leaves
    room for the ulp-level differences numpy may make between a trajectory computed for one tick and for
    a whole episode. Odometry noise of the reality gap is left out: it is a property of the sensor, so
    the comparison uses the world's ground truth."""
    batch = sim.BatchSimulator(controller=str(controller.n_params), damage=damage, reality_gap=gap, nthread=2)
    expected = batch.evaluate(params[None])
    robot = sim.make_robot("hexapod", damage=damage, reality_gap=gap)
    ctrl = controller(params, missing_legs=robot.world.sim.missing_legs)
    poses = []
    traj = run_episode(robot, ctrl, 5.0, on_tick=lambda k, t: poses.append(robot.world.planar_pose()))
    traj.poses = np.array(poses)
    got = sim.EpisodeBatch.from_trajectory(traj, robot.world.sim.missing_legs)
    for name in ("forward", "displacement", "yaw", "endpoint", "endpoint_yaw", "orientation"):
        np.testing.assert_allclose(getattr(got, name), getattr(expected, name), atol=1e-9, rtol=0, err_msg=name)
    np.testing.assert_array_equal(got.contacts, expected.contacts)
    np.testing.assert_array_equal(got.duty_factor, expected.duty_factor)
    np.testing.assert_array_equal(got.valid, expected.valid)


def _evaluate_forward(simulator: sim.BatchSimulator, params: np.ndarray) -> np.ndarray:
    return simulator.evaluate(params).forward


@pytest.mark.slow
def test_process_pool_workers_give_the_same_results(random_params):
    import concurrent.futures
    import multiprocessing

    simulator = sim.BatchSimulator(nthread=1)
    expected = simulator.evaluate(random_params[:8]).forward
    with concurrent.futures.ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        parts = list(pool.map(_evaluate_forward, [simulator] * 2, [random_params[:4], random_params[4:8]]))
    np.testing.assert_array_equal(np.concatenate(parts), expected)
