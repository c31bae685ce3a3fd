"""Why the reference tripod's duty factors are not 0.5, and how often random gaits are invalid.

The tripod commands each foot down for half the period (knee duty cycle 0.5), but its hips are square
waves: they swing the whole stride in one smoothed step in the middle of the stance. The push of
the three stance feet, at ground level under a body whose centre of mass is higher, pitches the body
nose up and lifts the front foot of the tripod, and it asks more of the floor than friction gives, so
the feet slip as well. This script measures what separates that from the other explanations:

- contacts read at every physics step against the 30-ms samples of the descriptor (the sampling);
- the foot's contact during the leg's commanded stance and swing (detection and gait timing: a foot
  is down only while commanded down);
- the tripod with its hips held still (the same knees without the stroke);
- twice the floor friction (feet slipping);
- servos with 0.6 of their torque and the same no-load speed (1.5 N m, the ODE model's servo force
  limit): a softer stroke;
- the body's pitch and how many feet are down, over time.

Then the share of valid episodes (spec 3.1) among random gaits and the tripod's on each limp leg (C3).

    MUJOCO_GL=egl .venv/bin/python bench/bench_tripod.py [--gaits 1000] [--threads 2]
"""

from __future__ import annotations

import argparse

import numpy as np

import sim
from controllers import TRIPOD_PARAMS, Hexapod36, tick_schedule
from hal.layouts import HEXAPOD_LEGS
from sim.descriptors import quat_to_rpy


def _episode(simulator: sim.BatchSimulator, params: np.ndarray) -> tuple[sim.EpisodeBatch, np.ndarray, np.ndarray]:
    """The tripod's episode, its foot contacts at every physics step (steps, 6) and body pitch (steps,)."""
    state, sensordata = simulator.rollout(simulator.controls(params[None]))
    pitch = quat_to_rpy(state[0, :, 4:8])[:, 1]  # state: time, then qpos (root position, quaternion, ...)
    return simulator.describe(state, sensordata), sensordata[0][:, simulator.sim.foot_sensor_adr] > 0, pitch


def _row(name: str, ep: sim.EpisodeBatch) -> str:
    return f"{name:34s} {np.array2string(ep.duty_factor[0], precision=2)}  mean {ep.duty_factor[0].mean():.2f}  " \
           f"forward {ep.forward[0]:.2f} m"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--gaits", type=int, default=1000, help="random 36-parameter gaits for the validity rate")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    simulator = sim.BatchSimulator(nthread=args.threads)
    model = simulator.sim.model
    print(f"model: {model.body_subtreemass[1]:.3f} kg, {model.npair} contact pairs, "
          f"dt {1000 * model.opt.timestep:g} ms")
    ep, steps, pitch = _episode(simulator, TRIPOD_PARAMS)
    print(f"{'':34s} duty factors per leg")
    print(_row("tripod", ep))
    print(f"{'  contacts at every physics step':34s} {np.array2string(steps.mean(axis=0), precision=2)}")
    starts, _ = tick_schedule(simulator.duration, simulator.period)
    down = Hexapod36(TRIPOD_PARAMS).trajectory(starts)[:, 1::3] > 0  # knee target presses the foot down
    contacts = ep.contacts[0].T
    stance = [contacts[down[:, leg], leg].mean() for leg in range(HEXAPOD_LEGS)]
    swing = [contacts[~down[:, leg], leg].mean() for leg in range(HEXAPOD_LEGS)]
    print(f"{'  in the commanded stance':34s} {np.array2string(np.array(stance), precision=2)}")
    print(f"{'  in the commanded swing':34s} {np.array2string(np.array(swing), precision=2)}")
    late = slice(len(pitch) // 5, None)  # after the first second
    n_down = np.bincount(steps[late].sum(axis=1), minlength=HEXAPOD_LEGS + 1) / len(steps[late])
    print(f"  share of time with 0..6 feet down {np.array2string(n_down, precision=2)}; body pitch "
          f"{np.degrees(pitch[late].min()):.1f} to {np.degrees(pitch[late].max()):.1f} degrees")

    held = TRIPOD_PARAMS.reshape(HEXAPOD_LEGS, 6).copy()
    held[:, 0] = 0.0
    print(_row("hips held (no stroke)", _episode(simulator, held.ravel())[0]))
    friction = model.pair_friction.copy()
    model.pair_friction[:, :2] *= 2
    print(_row("floor friction x 2", _episode(simulator, TRIPOD_PARAMS)[0]))
    model.pair_friction[:] = friction
    force, damping = model.actuator_forcerange.copy(), model.dof_damping.copy()
    model.actuator_forcerange[:] *= 0.6
    model.dof_damping[6:] *= 0.6
    print(_row("servos at 0.6 of their torque", _episode(simulator, TRIPOD_PARAMS)[0]))
    model.actuator_forcerange[:], model.dof_damping[:] = force, damping

    params = np.random.default_rng(args.seed).random((args.gaits, TRIPOD_PARAMS.size))
    valid = simulator.evaluate(params).valid
    simulator.close()
    print(f"valid: {valid.mean():.4f} of {args.gaits} random gaits")
    for leg in range(HEXAPOD_LEGS):
        limp = sim.BatchSimulator(damage=f"C3:{leg}", nthread=args.threads)
        out = limp.evaluate(TRIPOD_PARAMS[None])
        limp.close()
        print(f"  tripod with leg {leg} limp (C3): valid {bool(out.valid[0])}, forward {out.forward[0]:.2f} m")


if __name__ == "__main__":
    main()
