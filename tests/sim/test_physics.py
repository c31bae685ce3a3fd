"""Physics sanity: the tripod walks, damage degrades it, nothing explodes, and
the fast settings agree with a fine time step."""

import numpy as np
import pytest
from scipy.stats import spearmanr

import sim
from controllers import TRIPOD_PARAMS, Hexapod36, run_episode
from sim.damage import C3, C4, C5
from sim.servo import TICK


def test_tripod_walks_forward_clearly_and_stays_upright(tripod_episode):
    ep = tripod_episode
    assert ep.valid[0]
    assert ep.forward[0] > 1.0  # bench/bench_tripod.py prints the distance
    assert abs(ep.displacement[0, 1]) < 0.2 and abs(ep.yaw[0]) < 0.3
    robot = sim.make_robot("hexapod")
    traj = run_episode(robot, Hexapod36(TRIPOD_PARAMS), 5.0)
    attitude = traj.sensed["attitude"]
    assert np.abs(attitude[:, :2]).max() < 0.15  # roll and pitch stay within ~9 degrees
    assert traj.sensed["height"].min() > 0.08
    assert not traj.sensed["torso_touched"].any()
    # Each foot is on the ground for part of the cycle, never all or none of the time.
    assert np.all((ep.duty_factor > 0.05) & (ep.duty_factor < 0.8))


def test_missing_legs_degrade_the_tripod(tripod_episode):
    intact = tripod_episode.forward[0]
    one = sim.BatchSimulator(damage=C4(2), nthread=2).evaluate(TRIPOD_PARAMS[None])
    two = sim.BatchSimulator(damage=C5(1, 4), nthread=2).evaluate(TRIPOD_PARAMS[None])
    assert one.forward[0] < 0.7 * intact
    assert two.forward[0] < 0.7 * intact
    assert one.duty_factor[0, 2] == 0 and two.duty_factor[0, 1] == 0 and two.duty_factor[0, 4] == 0
    assert one.contacts[0, 2].sum() == 0


def test_an_unpowered_leg_drags(tripod_episode):
    robot = sim.make_robot("hexapod", damage=C3(1))
    traj = run_episode(robot, Hexapod36(TRIPOD_PARAMS), 3.0)
    error = np.abs(traj.joint_positions - traj.commands).mean(axis=0)
    limp, driven = error[3:6], np.delete(error, [3, 4, 5])
    # The limp leg's joints do not follow their commands; the powered ones do, within a few degrees (the
    # MX-28's P gain lets them lag by up to about 5 degrees under load).
    assert limp.min() > 2 * driven.max() and driven.max() < np.radians(6)
    assert traj.joint_positions[:, 3:6].std(axis=0).max() < 0.5 * traj.commands[:, 3:6].std(axis=0).max()
    # Its foot stays on the ground part of the time, dragged along by the body, which walks less far.
    assert traj.sensed["contacts"][:, 1].mean() > 0.1
    assert traj.poses[-1, 0] < 0.7 * tripod_episode.endpoint[0, 0]


def test_random_gaits_give_no_nan_no_explosion(intact, random_params):
    ep = intact.evaluate(random_params)
    state, sensordata = intact.rollout(intact.controls(random_params[:8]))
    assert np.isfinite(state).all() and np.isfinite(sensordata).all()
    assert np.all(np.isfinite(ep.forward)) and np.all(np.abs(ep.displacement) < 2.0)
    assert ep.valid.mean() > 0.9
    assert np.abs(state[:, :, 3]).max() < 0.3  # body height (qpos z) stays near the floor


@pytest.mark.slow
def test_ten_thousand_random_gaits_stay_physical():
    simulator = sim.BatchSimulator(nthread=2, chunk=128)
    params = np.random.default_rng(7).random((10_000, 36))
    ep = simulator.evaluate(params)
    assert np.all(np.isfinite(ep.forward)) and np.all(np.isfinite(ep.yaw))
    assert np.all(np.abs(ep.displacement) < 2.5)
    assert ep.valid.mean() > 0.9


# FAST's tolerances against REFERENCE (a finer time step): docs/simulation.md (bench/bench_fidelity.py) measures
# both against a finer setting still, with more gaits; the bounds leave room for the few gaits here.


def test_fast_settings_agree_with_a_fine_time_step(tripod_episode, intact, random_params):
    params = random_params[:16]
    fine = sim.BatchSimulator(physics=sim.REFERENCE, nthread=2).evaluate(np.vstack([TRIPOD_PARAMS, params]))
    fast = intact.evaluate(params)
    assert fine.valid[0]
    assert abs(tripod_episode.forward[0] - fine.forward[0]) < 0.01 * fine.forward[0]
    # One leg's duty factor moves by a few hundredths between fine steps; their mean does not.
    assert abs(tripod_episode.duty_factor[0].mean() - fine.duty_factor[0].mean()) < 0.01
    assert spearmanr(fast.forward, fine.forward[1:])[0] >= 0.97
    assert np.median(np.linalg.norm(fast.displacement - fine.displacement[1:], axis=1)) < 0.01
    assert np.abs(fast.duty_factor - fine.duty_factor[1:]).mean() < 0.015


def _tick_change(simulator: sim.BatchSimulator, params: np.ndarray) -> np.ndarray:
    """How far each 5-s walk changes when every servo goal moves by one encoder tick."""
    shifted = simulator.describe(*simulator.rollout(simulator.controls_for(simulator.targets(params) + TICK)))
    return np.abs(shifted.forward - simulator.evaluate(params).forward)


@pytest.mark.slow
def test_fast_settings_rank_random_gaits_and_react_to_a_tick_like_a_fine_time_step():
    params = np.random.default_rng(99).random((128, 36))
    fast, fine = sim.BatchSimulator(nthread=2), sim.BatchSimulator(physics=sim.REFERENCE, nthread=2)
    assert spearmanr(fast.evaluate(params).forward, fine.evaluate(params).forward)[0] >= 0.99
    # Coarser steps turn a one-tick change into several times the change; the 90th percentile tells them apart
    # with this many gaits (the median's spread is wider than the difference).
    ratio = np.percentile(_tick_change(fast, params), 90) / np.percentile(_tick_change(fine, params), 90)
    assert 0.5 <= ratio <= 2.0
