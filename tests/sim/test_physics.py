"""Physics sanity: the tripod walks, damage degrades it, nothing explodes, and
the fast settings agree with a fine time step."""

import numpy as np
import pytest

import sim
from controllers import TRIPOD_PARAMS, Hexapod36, run_episode
from sim.damage import C3, C4, C5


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


def test_fast_settings_agree_with_a_fine_time_step(tripod_episode):
    fine = sim.BatchSimulator(physics=sim.REFERENCE, nthread=2).evaluate(TRIPOD_PARAMS[None])
    fast = tripod_episode
    assert fine.valid[0]
    assert abs(fast.forward[0] - fine.forward[0]) < 0.1 * fine.forward[0]
    assert np.abs(fast.duty_factor - fine.duty_factor).max() <= 0.08


@pytest.mark.slow
def test_fast_settings_rank_random_gaits_like_a_fine_time_step(random_params):
    from scipy.stats import spearmanr

    params = random_params[:32]
    fast = sim.BatchSimulator(nthread=2).evaluate(params)
    fine = sim.BatchSimulator(physics=sim.REFERENCE, nthread=2).evaluate(params)
    assert spearmanr(fast.forward, fine.forward)[0] > 0.9
    assert np.abs(fast.duty_factor - fine.duty_factor).mean() < 0.05

