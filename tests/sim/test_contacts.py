"""The hexapod's contacts and validity rule (spec 3.1): feet touch the floor at their tips, legs collide
with the legs they can reach, and the HAL path and the batched path call the same episodes dead."""

import itertools
import math

import mujoco
import numpy as np
import pytest

import sim
from controllers import TRIPOD_PARAMS, Hexapod36, Trajectory, run_episode, tick_schedule
from hal.layouts import HEXAPOD_LEGS
from sim import hexapod
from sim.descriptors import alive
from sim.world import SimWorld

DURATION = 2.0


def _ids(model, names):
    return [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names]


def _hips_swing_into_each_other(t: float) -> np.ndarray:
    """Legs 0 and 1 (left front and middle) swing their hips towards each other, far past +-pi/8."""
    q = np.zeros(18)
    q[0], q[3] = 1.2 * math.sin(math.pi * t / DURATION) ** 2 * np.array([1, -1])  # left: + moves the foot back
    return q


def _folded_legs(t: float) -> np.ndarray:
    """Femurs up and tibias turned out level (within the description's limits): the feet rise above the
    hips, so the body comes down on the floor."""
    q = np.zeros(18)
    q[1::3] = -hexapod.LEG_RANGE
    q[2::3] = -hexapod.LEG_RANGE
    return q


def _world_episode(world: SimWorld, gait, duration: float = DURATION) -> sim.EpisodeBatch:
    """``gait`` sent straight to the world's servos (below the HAL's limits) on the HAL's tick schedule, and
    described as the HAL path describes episodes."""
    starts, ends = tick_schedule(duration)
    sensed, poses = [], []
    for start, end in zip(starts, ends, strict=True):
        world.set_targets(gait(float(start)))
        world.step_to(end)
        sensed.append(world.sense())
        poses.append(world.planar_pose())
    stacked = {key: np.array([s[key] for s in sensed]) for key in sensed[0]}
    joints = np.zeros((len(ends), 18))
    trajectory = Trajectory(ends, np.array(poses), joints, joints, stacked)
    return sim.EpisodeBatch.from_trajectory(trajectory, world.sim.missing_legs)


def _batched_episode(gait, duration: float = DURATION) -> sim.EpisodeBatch:
    simulator = sim.BatchSimulator(duration=duration, nthread=1)
    starts, _ = tick_schedule(duration)
    targets = np.array([[gait(float(t)) for t in starts]])
    return simulator.describe(*simulator.rollout(simulator.controls_for(targets)))


def test_a_leg_touches_the_floor_only_with_the_tip_of_its_foot():
    sm = sim.build("hexapod")
    model, data = sm.model, sim.model.new_data(sm)
    mujoco.mj_forward(model, data)
    feet = _ids(model, [hexapod.foot_geom(leg) for leg in range(HEXAPOD_LEGS)])
    floor = _ids(model, [hexapod.FLOOR])[0]
    with_floor = {int(model.pair_geom2[p]) for p in range(model.npair) if model.pair_geom1[p] == floor}
    assert with_floor == set(feet) | set(_ids(model, [hexapod.TORSO_GEOM]))
    touching = [c for c in data.contact[: data.ncon] if floor in (c.geom1, c.geom2)]
    assert sorted(c.geom2 for c in touching) == feet  # standing: every foot, nothing else
    for c in touching:
        tibia = model.geom_bodyid[c.geom2]
        tip = data.xpos[tibia] + data.xmat[tibia].reshape(3, 3) @ [0, 0, -hexapod.TIBIA_LENGTH]
        assert np.linalg.norm(c.pos[:2] - tip[:2]) < 0.002 and abs(tip[2]) < 0.003
    sensed = [int(model.sensor_objid[model.sensor(f"contact_leg{leg}").id]) for leg in range(HEXAPOD_LEGS)]
    assert sensed == feet  # the duty factors read the feet's contacts, nothing else
    assert np.all(data.sensordata[sm.foot_sensor_adr] > 0) and data.sensordata[sm.torso_sensor_adr] == 0


def test_legs_collide_and_say_so():
    sm = sim.build("hexapod")
    model, data = sm.model, sim.model.new_data(sm)
    data.qpos[7 + 0], data.qpos[7 + 3] = 0.8, -0.8  # hips of legs 0 and 1 turned towards each other
    mujoco.mj_forward(model, data)
    legs = {g: int(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)[3])
            for leg in range(HEXAPOD_LEGS) for g in _ids(model, hexapod.leg_geoms(leg))}
    pairs = {tuple(sorted((legs[c.geom1], legs[c.geom2]))) for c in data.contact[: data.ncon]
             if c.geom1 in legs and c.geom2 in legs}
    assert pairs == {(0, 1)}
    fired = data.sensordata[hexapod.leg_contact_sensors(model)] > 0
    assert fired.tolist() == [pair == (0, 1) for pair in hexapod.LEG_PAIRS]


def test_legs_that_have_no_contact_pairs_never_meet():
    """Hips driven anywhere within their stops, at random: the legs without contact pairs stay apart, and
    only the middle legs reach the body."""
    world = SimWorld(sim.build("hexapod"))
    model, data = world.model, world.data
    geoms = {leg: _ids(model, hexapod.leg_geoms(leg)) for leg in range(HEXAPOD_LEGS)}
    apart = [(ga, gb) for a, b in itertools.combinations(range(HEXAPOD_LEGS), 2)
             if (a, b) not in hexapod.LEG_PAIRS for ga in geoms[a] for gb in geoms[b]]
    body = _ids(model, [hexapod.TORSO_GEOM])[0]
    apart += [(g, body) for leg in range(HEXAPOD_LEGS) if leg not in hexapod.LEGS_REACHING_BODY
              for g in geoms[leg][1:]]  # the coxa is mounted on the body
    rng = np.random.default_rng(3)
    closest, collided = np.inf, 0
    for episode in range(16):
        world.reset()
        for tick in range(60):
            if tick % 10 == 0:
                q = np.zeros(18)
                q[0::3] = rng.uniform(-hexapod.HIP_STOP, hexapod.HIP_STOP, HEXAPOD_LEGS)
                q[1::3] = rng.uniform(-hexapod.LEG_RANGE, hexapod.LEG_RANGE, HEXAPOD_LEGS)
                ankles = rng.uniform(-hexapod.LEG_RANGE, hexapod.LEG_RANGE, HEXAPOD_LEGS)
                q[2::3] = ankles if episode % 2 else -q[1::3]
                world.set_targets(q)
            world.step(round(0.03 / world.timestep))  # a 30-ms tick
            closest = min(closest, min(mujoco.mj_geomDistance(model, data, a, b, 0.01, None) for a, b in apart))
        collided += world.sense()["legs_touched"]
    assert closest > 0 and collided >= 8  # the legs with pairs did meet


def test_legs_cannot_meet_within_the_commanded_ranges():
    """Why the controllers' gaits never collide their legs: over the ranges the controllers and the robot
    description command (hip +-pi/8, knee and ankle +-pi/4) the splayed mounts keep the legs apart."""
    model = sim.build("hexapod").model
    data = mujoco.MjData(model)
    hi = np.tile([hexapod.HIP_RANGE, hexapod.LEG_RANGE, hexapod.LEG_RANGE], HEXAPOD_LEGS)
    rng = np.random.default_rng(0)
    configs = [rng.uniform(-hi, hi) for _ in range(300)]
    configs += [np.where(rng.random(18) < 0.5, -hi, hi) for _ in range(100)]
    pairs = [(ga, gb) for a, b in hexapod.LEG_PAIRS
             for ga in _ids(model, hexapod.leg_geoms(a)) for gb in _ids(model, hexapod.leg_geoms(b))]
    closest = np.inf
    for q in configs:
        data.qpos[7:] = q
        mujoco.mj_kinematics(model, data)
        closest = min(closest, min(mujoco.mj_geomDistance(model, data, a, b, 1.0, None) for a, b in pairs))
    assert closest > 0.01


def test_a_gait_whose_legs_cross_is_invalid_on_both_paths():
    world = _world_episode(SimWorld(sim.build("hexapod")), _hips_swing_into_each_other)
    batched = _batched_episode(_hips_swing_into_each_other)
    assert not world.valid[0] and not batched.valid[0]
    np.testing.assert_array_equal(world.contacts, batched.contacts)
    # Through the HAL the robot description clips the hips to +-pi/8: the legs stay apart, the run is valid.
    robot = sim.make_robot("hexapod")
    traj = run_episode(robot, _hips_swing_into_each_other, DURATION)
    assert np.abs(traj.commands[:, [0, 3]]).max() == pytest.approx(hexapod.HIP_RANGE)
    assert not traj.sensed["legs_touched"].any() and sim.EpisodeBatch.from_trajectory(traj).valid[0]


def test_a_body_on_ground_posture_is_invalid_on_both_paths():
    robot = sim.make_robot("hexapod")
    traj = run_episode(robot, _folded_legs, DURATION)
    hal = sim.EpisodeBatch.from_trajectory(traj)
    batched = _batched_episode(_folded_legs)
    assert traj.sensed["torso_touched"][-1] and not traj.sensed["legs_touched"].any()
    assert not hal.valid[0] and not batched.valid[0]
    np.testing.assert_array_equal(hal.contacts, batched.contacts)


def test_a_robot_that_turns_over_is_invalid():
    robot = sim.make_robot("hexapod")
    world = robot.world
    world.data.qpos[2] = 0.15
    world.data.qpos[3:7] = [0, 1, 0, 0]  # half a turn about x: on its back
    mujoco.mj_forward(world.model, world.data)
    traj = run_episode(robot, lambda t: np.zeros(18), 1.0)
    assert np.all(traj.sensed["upright"] < 0) and not sim.EpisodeBatch.from_trajectory(traj).valid[0]
    # Turning over alone is enough, whatever touched the ground.
    level, flipped = np.ones((1, 3)), np.array([[1.0, -0.2, 1.0]])
    heights, speeds, no = np.full((1, 3), 0.1), np.ones((1, 3)), np.zeros(1, dtype=bool)
    assert alive(no, no, heights, level, speeds, ~no)[0]
    assert not alive(no, no, heights, flipped, speeds, ~no)[0]
    assert not alive(no, ~no, heights, level, speeds, ~no)[0]


def test_random_gaits_stay_valid_and_agree_with_the_hal_path(intact, random_params):
    """The controllers' ranges keep legs apart and the body up, so random gaits stay valid; where one is
    not, both paths say so (``tests/sim/test_batch.py`` compares valid ones bit for bit)."""
    assert intact.evaluate(random_params).valid.mean() > 0.95
    robot = sim.make_robot("hexapod", damage="C3:0")  # a limp front hip swings back into its neighbour
    traj = run_episode(robot, Hexapod36(TRIPOD_PARAMS), 5.0)
    batched = sim.BatchSimulator(damage="C3:0", nthread=1).evaluate(TRIPOD_PARAMS[None])
    assert traj.sensed["legs_touched"][-1] and not batched.valid[0]
    assert sim.EpisodeBatch.from_trajectory(traj).valid[0] == batched.valid[0]


def test_tripod_feet_are_down_only_in_their_commanded_stance(tripod_episode):
    """A foot touches the ground only while its knee presses it down (give or take the servos' lag at the
    changeovers): contact detection and gait timing agree, and each leg's commanded stance is half the
    period."""
    starts, _ = tick_schedule(5.0)
    down = Hexapod36(TRIPOD_PARAMS).trajectory(starts)[:, 1::3] > 0
    contacts = tripod_episode.contacts[0].T
    np.testing.assert_allclose(down.mean(axis=0), 0.5, atol=0.02)
    for leg in range(HEXAPOD_LEGS):
        assert contacts[~down[:, leg], leg].mean() < 0.15


def test_tripod_duty_factors_are_one_half_without_the_hip_stroke(intact):
    held = TRIPOD_PARAMS.reshape(HEXAPOD_LEGS, 6).copy()
    held[:, 0] = 0.0  # hips still, knees as in the tripod
    np.testing.assert_allclose(intact.evaluate(held.reshape(1, -1)).duty_factor[0], 0.5, atol=0.03)


def test_the_tripods_hip_stroke_lifts_its_front_feet(tripod_episode):
    """The tripod's square-wave hips swing the stride in mid-stance; the push pitches the body nose up, so
    the front foot of each tripod (legs 0 and 5) is down least and no leg reaches its commanded half
    (``bench/bench_tripod.py`` measures the pitch, the slip and the alternatives)."""
    df = tripod_episode.duty_factor[0]
    assert np.all((df > 0.2) & (df < 0.5))
    assert df[0] < df[[2, 4]].min() and df[5] < df[[1, 3]].min()
