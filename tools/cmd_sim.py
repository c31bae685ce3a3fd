"""``adapt sim``: run a gait in the MuJoCo simulation, and measure the simulator's throughput.

``run`` drives the simulated robot through the HAL, exactly as a real one (a command every 30 ms), and
prints the displacement, yaw, duty factors and validity of the episode; ``--video`` records it from a
tracking camera. ``--gait`` is ``tripod``, ``random`` (``--seed``), or a file of 36 or 24 numbers
(hexapod) or 8 (arm): ``.npy``, JSON (a list, or an object with ``params``), or plain text.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from hal.errors import ConfigurationError
from tools.common import LEG, SEED, Result, add_command, add_group, damage_of, integer, real, table


def register(sub: argparse._SubParsersAction) -> None:
    group = add_group(sub, "sim", "run gaits in the MuJoCo simulation and measure its speed")
    p = add_command(group, "run", "run one gait in simulation through the HAL", cmd_run, description=__doc__)
    p.add_argument("--robot", choices=("hexapod", "arm"), default="hexapod")
    p.add_argument("--gait", default="tripod", help="tripod, random, or a parameter FILE (default tripod)")
    p.add_argument("--seed", type=SEED, default=0, help="seed of --gait random and of odometry noise")
    p.add_argument("--damage", default=None,
                   help="C1..C6 (hexapod; legs from --leg or C4:2), or arm faults: stuck3, offset2+stuck5")
    p.add_argument("--leg", type=LEG, action="append", default=[], help="damaged leg 0-5 (twice for C5)")
    p.add_argument("--reality-gap", type=SEED, default=None, metavar="SEED",
                   help="run on the perturbed 'real robot' drawn from SEED")
    p.add_argument("--duration", type=real(above=0.0, high=3600.0), default=5.0, help="episode length in s (default 5)")
    p.add_argument("--period", type=real(above=0.0, high=1.0), default=0.03, help="control period in s (default 0.03)")
    p.add_argument("--video", metavar="FILE", help="write an MP4 of the episode (MuJoCo renderer, OpenCV writer)")
    p.add_argument("--fps", type=integer(1, 240), default=30, help="video frame rate (default 30)")

    p = add_command(group, "bench", "batched 5-s hexapod episodes per second and the physics step rate",
                    cmd_bench)
    p.add_argument("--episodes", type=integer(1, 1_000_000), default=64, help="episodes per batch (default 64)")
    p.add_argument("--repeats", type=integer(1, 1000), default=3, help="timed repeats, the median is reported (default 3)")
    p.add_argument("--threads", type=integer(1, 1024), default=None, help="rollout threads (default: the CPU count)")


def load_params(gait: str, robot: str, seed: int) -> np.ndarray:
    """Controller parameters named by ``--gait``."""
    from controllers import TRIPOD_PARAMS

    if gait == "tripod":
        if robot != "hexapod":
            raise ConfigurationError("--gait", "gait", gait, "random or a FILE for the arm")
        return TRIPOD_PARAMS.copy()
    if gait == "random":
        return np.random.default_rng(seed).random(36 if robot == "hexapod" else 8)
    path = Path(gait)
    if not path.exists():
        raise ConfigurationError("--gait", "gait", gait, "tripod, random, or an existing parameter file")
    try:
        if path.suffix == ".npy":
            values = np.load(path)
        elif path.suffix == ".json":
            doc = json.loads(path.read_text())
            values = doc["params"] if isinstance(doc, dict) else doc
        else:
            values = path.read_text().replace(",", " ").split()
        params = np.asarray(values, dtype=float).reshape(-1)
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigurationError(str(path), "params", str(exc), "36, 24 or 8 numbers in [0, 1]") from None
    sizes = (36, 24) if robot == "hexapod" else (8,)
    if params.size not in sizes or not np.all((params >= 0) & (params <= 1)):
        raise ConfigurationError(str(path), "params", f"{params.size} values",
                                 f"{' or '.join(map(str, sizes))} numbers in [0, 1]")
    return params


def _controller(params: np.ndarray, robot: str, missing_legs: tuple[int, ...]) -> Any:
    from controllers import ArmPosture, Hexapod24, Hexapod36

    if robot == "arm":
        return ArmPosture(params)
    cls = Hexapod36 if params.size == 36 else Hexapod24
    return cls(params, missing_legs=missing_legs)


def cmd_run(args: argparse.Namespace) -> Result:
    import sim
    from controllers import run_episode
    damage = damage_of(args)
    params = load_params(args.gait, args.robot, args.seed)
    robot = sim.make_robot(args.robot, damage=damage, reality_gap=args.reality_gap, seed=args.seed)
    controller = _controller(params, args.robot, robot.world.sim.missing_legs)
    recorder = _VideoRecorder(robot.world, args.video, args.fps, args.period) if args.video else None
    with robot:
        trajectory = run_episode(robot, controller, args.duration, args.period,
                                 on_tick=recorder.tick if recorder else None)
    if recorder:
        recorder.close()
    doc: dict[str, Any] = {"robot": args.robot, "gait": args.gait, "damage": robot.world.sim.damage_name,
                           "reality_gap": args.reality_gap, "duration": args.duration, "params": params}
    if args.robot == "arm":
        end = trajectory.sensed["end_effector"][-1]
        doc.update(end_effector=end[:2], expected=sim.ArmKinematics(damage).evaluate(params[None]).endpoints[0])
        text = f"end effector at x={end[0]:.4f} m, y={end[1]:.4f} m"
    else:
        ep = sim.EpisodeBatch.from_trajectory(trajectory, robot.world.sim.missing_legs)
        doc.update(displacement=ep.displacement[0], yaw=float(ep.yaw[0]), duty_factor=ep.duty_factor[0],
                   valid=bool(ep.valid[0]), forward=float(ep.forward[0]))
        text = "\n".join([
            f"robot {args.robot}, gait {args.gait}, damage {doc['damage']}, "
            f"reality gap {args.reality_gap if args.reality_gap is not None else 'none'}, {args.duration:g} s",
            f"displacement  dx={ep.displacement[0, 0]:.3f} m  dy={ep.displacement[0, 1]:.3f} m",
            f"yaw           {np.degrees(ep.yaw[0]):.1f} deg",
            "duty factor   " + table([f"leg {i}" for i in range(6)], [list(ep.duty_factor[0])]).replace("\n", "\n              "),
            f"valid         {'yes' if ep.valid[0] else 'no (body touched the ground, flew away or diverged)'}",
        ])
    if args.video:
        doc["video"] = args.video
        text += f"\nvideo         {args.video}"
    return Result(doc, text)


class _VideoRecorder:
    """Grabs frames from the tracking camera on control ticks and writes them with OpenCV."""

    def __init__(self, world: Any, path: str, fps: int, period: float, width: int = 640, height: int = 480):
        import cv2

        self.world = world
        self.every = max(1, round(1.0 / (fps * period)))
        self.writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), 1.0 / (period * self.every),
                                      (width, height))
        if not self.writer.isOpened():
            raise ConfigurationError("--video", "file", path, "a writable .mp4 path")
        self.size = (width, height)
        self.camera = "track" if world.robot == "hexapod" else "overhead"

    def tick(self, k: int, t: float) -> None:
        import cv2

        if k % self.every == 0:
            frame = self.world.render(self.camera, *self.size)
            self.writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))

    def close(self) -> None:
        self.writer.release()


def cmd_bench(args: argparse.Namespace) -> Result:
    from sim.bench import bench_arm, bench_batch

    doc = bench_batch(episodes=args.episodes, repeats=args.repeats, nthread=args.threads)
    doc.update(bench_arm(n=100_000, repeats=args.repeats))
    text = "\n".join([
        f"batched 5-s hexapod episodes: {doc['episodes_per_s']:.1f} per s on {doc['threads']} threads "
        f"(plain rollout {doc['baseline_episodes_per_s']:.1f} per s, overhead {100 * doc['overhead']:.1f}% end to end, "
        f"{100 * doc['overhead_parts']:.1f}% for controls and descriptors)",
        f"physics: {doc['steps_per_s']:.0f} steps per s, {doc['us_per_step_per_core']:.1f} us per step per core "
        f"at dt = {1000 * doc['timestep_s']:g} ms",
        f"arm kinematics: {doc['arm_evaluations_per_s']:.0f} evaluations per s",
    ])
    return Result(doc, text)
