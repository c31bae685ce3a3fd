"""``adapt sim``: run a gait in the MuJoCo simulation, and measure the simulator's throughput.

``run`` drives the simulated robot through the HAL, exactly as a real one (a command every 30 ms), and
prints the displacement, yaw, duty factors and validity of the episode; ``--video`` records it from a
tracking camera (H.264 where OpenCV has the encoder, else MPEG-4 part 2, as the output says) and ``--log``
records the trial. ``--gait`` is ``tripod``, ``random`` (``--seed``), or a file of 36 or 24 numbers
(hexapod) or 8 (arm), or as many as the periodic gait of a robot of your own takes (``--model FILE
--config ROBOT.toml``: 3 per leg joint): ``.npy``, JSON (a list, or an object with ``params``, as ``adapt map
export`` writes), or plain text.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from contextlib import contextmanager
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from hal.errors import ConfigurationError
from tools.common import (
    LEG,
    REALITY_GAP,
    SEED,
    Result,
    add_command,
    add_engine_arguments,
    add_group,
    add_model_arguments,
    damage_of,
    damage_text,
    engine_options,
    integer,
    own_robot,
    real,
    table,
)
from tools.trial_logs import add_log_argument, trial_log


def register(sub: argparse._SubParsersAction) -> None:
    group = add_group(sub, "sim", "run gaits in the MuJoCo simulation and measure its speed")
    p = add_command(group, "run", "run one gait in simulation through the HAL", cmd_run, description=__doc__)
    p.add_argument("--robot", choices=("hexapod", "arm"), default="hexapod")
    p.add_argument("--gait", default="tripod", help="tripod, random, or a parameter FILE (default tripod)")
    p.add_argument("--seed", type=SEED, default=0, help="seed of --gait random and of odometry noise")
    p.add_argument("--damage", default=None,
                   help="C1..C6 (hexapod; legs from --leg or C4:2), arm faults (stuck3, offset2+stuck5), or on a "
                        "robot of --model remove:LEG, lock:JOINT[=RAD], offset:JOINT=RAD, weak:JOINT=FRACTION, "
                        "friction:FOOT=SCALE joined with +")
    p.add_argument("--leg", type=LEG, action="append", default=[], help="damaged leg 0-5 (twice for C5)")
    p.add_argument("--reality-gap", type=REALITY_GAP, default=None, metavar="SEED[:SEVERITY]",
                   help="run on the perturbed 'real robot' drawn from SEED, SEVERITY times the default "
                        "perturbations (default 1)")
    p.add_argument("--duration", type=real(above=0.0, high=3600.0), default=5.0, help="episode length in s (default 5)")
    p.add_argument("--period", type=real(above=0.0, high=1.0), default=0.03, help="control period in s (default 0.03)")
    p.add_argument("--video", metavar="FILE", help="write an MP4 of the episode (MuJoCo renderer, OpenCV writer)")
    p.add_argument("--fps", type=integer(1, 240), default=30,
                   help="video frame rate (default 30); frames are rendered on control ticks, so above 1/period "
                        "a frame repeats until the next tick")
    add_log_argument(p)
    add_model_arguments(p)

    p = add_command(group, "bench", "batched 5-s hexapod episodes per second and the physics step rate",
                    cmd_bench)
    p.add_argument("--episodes", type=integer(1, 1_000_000), default=64, help="episodes per batch (default 64)")
    p.add_argument("--repeats", type=integer(1, 1000), default=3, help="timed repeats, the median is reported (default 3)")
    p.add_argument("--threads", type=integer(1, 1024), default=None, help="rollout threads (default: the CPU count)")
    add_engine_arguments(p)


def load_params(gait: str, robot: str, seed: int, sizes: tuple[int, ...] | None = None) -> np.ndarray:
    """Controller parameters named by ``--gait``; ``sizes``, the counts the robot's controllers take (default
    the hexapod's 36 or 24, the arm's 8), the first the one ``random`` draws."""
    from controllers import TRIPOD_PARAMS

    sizes = sizes or ((36, 24) if robot == "hexapod" else (8,))
    if gait == "tripod":
        if robot != "hexapod":
            raise ConfigurationError("--gait", "gait", gait, f"random or a FILE for the {robot}")
        return TRIPOD_PARAMS.copy()
    if gait == "random":
        return np.random.default_rng(seed).random(sizes[0])
    path = Path(gait)
    if not path.exists():
        raise ConfigurationError("--gait", "gait", gait, "tripod, random, or an existing parameter file")
    expected = f"{' or '.join(map(str, sizes))} numbers in [0, 1]"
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
        raise ConfigurationError(str(path), "params", str(exc), expected) from None
    if params.size not in sizes or not np.all((params >= 0) & (params <= 1)):
        raise ConfigurationError(str(path), "params", f"{params.size} values", expected)
    return params


def _controller(params: np.ndarray, robot: Any, missing_legs: tuple[int, ...]) -> Any:
    from controllers import ArmPosture, Hexapod24, Hexapod36

    if not isinstance(robot, str):  # imported: its periodic gait
        return robot.gait(params, missing_legs)
    if robot == "arm":
        return ArmPosture(params)
    cls = Hexapod36 if params.size == 36 else Hexapod24
    return cls(params, missing_legs=missing_legs)


def cmd_run(args: argparse.Namespace) -> Result:
    import sim
    from controllers.episode import run_episode, run_trial
    own = own_robot(args, args.model)
    which = own.imported if own is not None else args.robot
    damage = damage_of(args)
    params = load_params(args.gait, args.robot, args.seed, (own.imported.gait.n_params,) if own else None)
    with trial_log(args, "sim run") as log:
        robot = sim.make_robot(which, damage=damage, reality_gap=args.reality_gap, seed=args.seed)
        controller = _controller(params, which, robot.world.sim.missing_legs)
        recorder = _VideoRecorder(robot.world, args.video, args.fps) if args.video else None
        episode = partial(run_episode, on_tick=recorder.tick if recorder else None)
        with robot:  # a trial that starts at once: nothing to settle from
            trajectory = run_trial(robot, controller, args.duration, args.period, settle=0.0, episode=episode).trajectory
        if recorder:
            recorder.close()
        doc: dict[str, Any] = {"robot": args.robot, "gait": args.gait, "damage": robot.world.sim.damage_name,
                               "reality_gap": args.reality_gap, "duration": args.duration, "params": params}
        if args.robot == "arm":
            end = trajectory.sensed["end_effector"][-1]
            doc.update(end_effector=end[:2], expected=sim.ArmKinematics(damage).evaluate(params[None]).endpoints[0])
        else:
            ep = sim.EpisodeBatch.from_trajectory(trajectory, robot.world.sim.missing_legs,
                                                  robot.world.sim.fly_away_height)
            doc.update(displacement=ep.displacement[0], yaw=float(ep.yaw[0]), duty_factor=ep.duty_factor[0],
                       valid=bool(ep.valid[0]), forward=float(ep.forward[0]))
        if log is not None:
            log.annotate(**{k: doc[k] for k in ("displacement", "yaw", "forward", "valid", "end_effector") if k in doc},
                         **({"score": doc["forward"]} if "forward" in doc else {}))
            doc["log"] = str(log.path)
    if args.robot == "arm":
        text = f"end effector at x={doc['end_effector'][0]:.4f} m, y={doc['end_effector'][1]:.4f} m"
    else:
        legs = [leg.name for leg in own.imported.legs] if own else [f"leg {i}" for i in range(6)]
        text = "\n".join([
            f"robot {args.robot}, gait {args.gait}, damage {damage_text(doc['damage'])}, "
            f"reality gap {args.reality_gap if args.reality_gap is not None else 'none'}, {args.duration:g} s",
            f"displacement  dx={ep.displacement[0, 0]:.3f} m  dy={ep.displacement[0, 1]:.3f} m",
            f"yaw           {np.degrees(ep.yaw[0]):.1f} deg",
            "duty factor   " + table(legs, [list(ep.duty_factor[0])]).replace("\n", "\n              "),
            "valid         " + ("yes" if ep.valid[0] else
                                  "no (body touched the ground, legs collided, turned over, flew away or diverged)"),
        ])
    if args.video:
        doc.update(video=args.video, video_codec=recorder.codec, video_fps=args.fps)
        text += f"\nvideo         {args.video} ({recorder.describe()})"
    if "log" in doc:
        text += f"\nlog           {doc['log']}"
    return Result(doc, text)


def _bench_warp(doc: dict[str, Any]) -> Result:
    rows = [[name, f"{c['warp_episodes_per_s']:.1f}", f"{c['cpu_episodes_per_s']:.1f}", f"{c['spearman_forward']:.3f}",
             f"{100 * c['median_endpoint_diff_m']:.2f}", f"{c['median_duty_diff']:.3f}", f"{c['valid_agreement']:.3f}",
             "yes" if c["agrees"] else "NO"] for name, c in doc["conditions"].items()]
    text = "\n".join([
        f"warp engine on {doc['device']} ({doc['worlds']} worlds) against the cpu engine on {doc['cpu_threads']} "
        f"thread{'s' * (doc['cpu_threads'] != 1)}, {doc['episodes']} random 5-s gaits:",
        table(["damage", "warp eps/s", "cpu eps/s", "rank corr", "endpoint cm", "duty", "valid", "agrees"], rows),
        f"memory: {next(iter(doc['conditions'].values()))['memory_mb_per_1000_worlds']:.0f} MB per 1000 worlds",
    ])
    return Result(doc, text, 0 if doc["agrees"] else 1)


CODECS = ("avc1", "mp4v")
"""H.264 first: browsers and notebooks play it; MPEG-4 part 2 where this OpenCV build cannot encode H.264."""


@contextmanager
def _quiet_stderr() -> Any:
    """FFmpeg and OpenCV report a missing encoder on file descriptor 2: a probe is not an error."""
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def video_writer(path: str, fps: float, size: tuple[int, int]) -> tuple[Any, str]:
    """An OpenCV writer with the first codec of ``CODECS`` this build can encode, and that codec."""
    import cv2

    for codec in CODECS:
        with _quiet_stderr():
            writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*codec), float(fps), size)
        if writer.isOpened():
            return writer, codec
        writer.release()
    raise ConfigurationError("--video", "file", path, "a writable .mp4 path")


class _VideoRecorder:
    """Frames of the tracking camera at ``fps``, written with OpenCV: frame ``j`` shows the robot at the
    first control tick at or after ``j / fps`` s (rendered once per tick, repeated when ticks are sparser)."""

    def __init__(self, world: Any, path: str, fps: int, width: int = 640, height: int = 480):
        self.world = world
        self.fps = fps
        self.writer, self.codec = video_writer(path, fps, (width, height))
        self.size = (width, height)
        self.camera = "track" if world.sim.legged else "overhead"
        self.frames = 0

    def tick(self, k: int, t: float) -> None:
        import cv2

        due = math.floor(t * self.fps + 1e-9) + 1  # frames at 0, 1/fps, ... up to t
        if due <= self.frames:
            return
        image = cv2.cvtColor(self.world.render(self.camera, *self.size), cv2.COLOR_RGB2BGR)
        for _ in range(due - self.frames):
            self.writer.write(image)
        self.frames = due

    def describe(self) -> str:
        if self.codec == "avc1":
            return f"H.264, {self.frames} frames at {self.fps} fps"
        return (f"{self.codec}, {self.frames} frames at {self.fps} fps: this OpenCV has no H.264 encoder, so "
                "browsers may not play it; `ffmpeg -i IN -c:v libx264 OUT` converts it")

    def close(self) -> None:
        self.writer.release()


def cmd_bench(args: argparse.Namespace) -> Result:
    from sim.bench import bench_arm, bench_batch, bench_warp

    engine = engine_options(args)
    if engine["engine"] == "warp":
        return _bench_warp(bench_warp(episodes=args.episodes, device=engine["device"], worlds=engine["worlds"],
                                      nthread=args.threads))
    doc = bench_batch(episodes=args.episodes, repeats=args.repeats, nthread=args.threads)
    doc.update(bench_arm(n=100_000, repeats=args.repeats))
    text = "\n".join([
        f"batched 5-s hexapod episodes: {doc['episodes_per_s']:.1f} per s on {doc['threads']} "
        f"thread{'s' * (doc['threads'] != 1)} "
        f"(plain rollout {doc['baseline_episodes_per_s']:.1f} per s, overhead {100 * doc['overhead']:.1f}% end to end, "
        f"{100 * doc['overhead_parts']:.1f}% for controls and descriptors)",
        f"physics: {doc['steps_per_s']:.0f} steps per s, {doc['us_per_step_per_core']:.1f} us per step per core "
        f"at dt = {1000 * doc['timestep_s']:g} ms",
        f"arm kinematics: {doc['arm_evaluations_per_s']:.0f} evaluations per s",
    ])
    return Result(doc, text)
