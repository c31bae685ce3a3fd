"""The camera-arm experiment (spec 7.4): a damaged arm reaches successive targets seen by an unknown camera.

A camera stands at a pose drawn from a seed (``sim.placed_camera``); the arm knows nothing of it. Each trial
holds an elite's posture and the camera's last frame says where the end-effector marker is, in pixels
(``hal.markers.MarkerInImage``). Targets are pixels too. Image coordinates need no calibration at all: no
intrinsics, no pose of the camera, no marker size; a position in the camera's frame would need the first two.

The learning is the thesis' chapter 5, through the HAL only:

- a state-based GP over the map (spec 7.1): it predicts where each elite puts the marker in the image, and
  each target's score is minus the distance to it; the prior is the map's intact end-effector position, seen
  through an affine map learned after each trial (spec 7.3: the camera turns, scales and shifts the map);
- a trial in which the marker is not seen (out of the image, hidden) is blacklisted (spec 7.2);
- the data stay from target to target (``MBOA.retarget``).

``VARIANTS`` takes each part away in turn, and adds the reward-based IT&E per target, for the ablations of
``bench/camera_arm_report.py``. The GP works in ``ImageUnits``: pixels from the image's centre over its
height, which only the image's size gives.

The simulator's ground truth (where the end effector really is, where the target pixel lies on the table)
is read for the report only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.episode import Trajectory, run_episode
from hal.errors import AdaptError
from hal.markers import MarkerInImage
from hal.robot import Robot
from learning.archive import Elites
from learning.ite import Recovery, RobotTrials, TrialRecord, TrialResult, recover_sequence
from learning.mboa import DistanceToTarget, MBOAConfig, learned_prior
from learning.tasks import MissingCapability
from tools import scenarios
from tools.scenarios import Reach

SHIPPED_MAP = Path(__file__).resolve().parents[1] / "sim" / "maps" / "arm.npz"
IMAGE_SIZE = (576, 432)
"""Pixels of the camera's frames: the largest 4:3 image whose diagonal fits the arm model's 720-pixel render,
so that any roll leaves no corner of it unseen."""
TOLERANCE_PX = 20.0
"""[choose] A target is reached within this many pixels: about the thesis' 5 cm at the cameras' distances."""
TARGET_MARGIN_PX = 20.0
"""Targets lie at least this far inside the image: a marker centred there is whole in view."""
BORDER_BAND_PX = 45.0
"""Targets this close to the border (or closer) count as border targets: postures around them often put the
marker partly out of the image, which the blacklist handles."""
BORDER_SHARE = 0.3
"""[choose] Share of the targets drawn in the border band (when the damaged arm reaches enough of it)."""
EPISODE_SECONDS = 3.0
"""Seconds of one trial's posture (the arm's ``Reach`` episode)."""
SETTLE = 1.0
"""Seconds at the neutral pose before each trial, counted in the robot's time."""
VIDEO_EVERY = 3
"""A video gets a frame every this many control ticks of an episode."""
PUNISHMENT = (-1.5, -1.5)
"""Without blacklists, a trial that saw nothing is told this outcome (``ImageUnits``): a point about one image height
beyond the image's top-left corner, far from every target, so the score punishes the trial."""
THESIS_TARGETS = 20
THESIS_SECONDS = 600.0
"""The thesis' abstract: the damaged arm reaches 20 successive targets in under 10 minutes."""


# --- the trial ------------------------------------------------------------------------------------


@dataclass
class Seen:
    """What a camera-arm trial recorded: the episode, and where the marker was in the last frame (pixels;
    ``None``: not seen)."""

    trajectory: Trajectory
    pixels: np.ndarray | None


class MarkerEpisode:
    """The episode of a camera-arm trial: the posture, then one frame in which the marker is looked for.

    ``on_frame(image)`` (a video) gets a frame every ``every`` control ticks during the episode. Every trial's
    ``Seen`` is kept in ``seen``.
    """

    def __init__(self, locate: MarkerInImage, on_frame: Callable[[np.ndarray], None] | None = None,
                 every: int = VIDEO_EVERY):
        self.locate = locate
        self.on_frame = on_frame
        self.every = max(1, int(every))
        self.seen: list[Seen] = []
        self.last_image: np.ndarray | None = None

    def __call__(self, robot: Robot, controller: Callable[[float], np.ndarray], duration: float,
                 period: float) -> Seen:
        on_tick = None
        if self.on_frame is not None:
            show = self.on_frame

            def on_tick(k: int, t: float) -> None:
                if k % self.every == 0:
                    show(robot.frame().image)

        trajectory = run_episode(robot, controller, duration, period, on_tick)
        pixels, frame = self.locate.measure()
        self.last_image = frame.image
        seen = Seen(trajectory, pixels)
        self.seen.append(seen)
        return seen


@dataclass(frozen=True)
class ImageUnits:
    """Image coordinates as the GP sees them: pixels from the image's centre, over the image's height.

    Two reasons, neither needing a calibration. The thesis' arm settings (noise, kappa, the 5-cm scale of
    the score) are set for metres over a workspace about 1.2 m wide, which these cameras show about one image
    height wide. And the learned prior starts from the identity (spec 7.3): in these units it reads "the
    workspace's centre at the image's centre, one image height per metre, unturned", a weak guess the first
    trials correct; from the image's corner, the same identity would send the first trials out of view.
    """

    width: int
    height: int

    @property
    def centre(self) -> np.ndarray:
        return np.array([(self.width - 1) / 2, (self.height - 1) / 2])

    def of(self, pixels: np.ndarray) -> np.ndarray:
        return (np.asarray(pixels, dtype=float) - self.centre) / self.height

    def pixels(self, units: np.ndarray) -> np.ndarray:
        return np.asarray(units, dtype=float) * self.height + self.centre


class ReachInImage(Reach):
    """The arm's trial scored in the camera's image: minus the distance from the marker to ``target`` (pixels),
    in ``units``. The state is the marker's image position; its prior, the map's intact end-effector position
    (metres, the base's frame) that a learned affine prior maps into the image.

    ``projection`` (metres -> pixels, a calibrated camera) gives the reward-based IT&E its prior; without one
    the task has no score prior, as the robot knows nothing of the camera.
    """

    name = "arm-in-image"

    def __init__(self, target: Sequence[float], units: ImageUnits, tolerance: float = TOLERANCE_PX,
                 projection: Callable[[np.ndarray], np.ndarray] | None = None,
                 duration: float = EPISODE_SECONDS):
        super().__init__(units.of(target), duration)
        self.pixels = np.asarray(target, dtype=float)
        self.units = units
        self.tolerance = float(tolerance)
        self.projection = projection
        self.config: MBOAConfig = Reach.config.with_(threshold=-self.tolerance / units.height)

    def check_robot(self, robot: Robot) -> None:
        if robot.camera is None:
            raise MissingCapability(f"the {self.name} task looks for the end effector's marker in a camera's "
                                    f"images, and {robot.name} has no camera", "give the robot a camera")

    def outcome(self, trajectory: Seen) -> np.ndarray:
        return np.full(2, math.nan) if trajectory.pixels is None else self.units.of(trajectory.pixels)

    def score(self, trajectory: Seen) -> float:
        return -float(np.linalg.norm(self.outcome(trajectory) - self.target))

    def prior(self, elites: Elites) -> np.ndarray:
        if self.projection is None:
            raise MissingCapability("the reward-based prior needs where the camera sees the map's positions",
                                    "give the task the camera's projection, or use the state model")
        seen = self.units.of(self.projection(elites.descriptors[:, :2]))
        return -np.linalg.norm(seen - self.target, axis=1)

    def aggregator(self) -> Callable[[np.ndarray], np.ndarray]:
        return DistanceToTarget(tuple(float(v) for v in self.target))


# --- the variants of the ablation -----------------------------------------------------------------


@dataclass(frozen=True)
class Variant:
    """Which parts of the method run: the model (state or reward), the learned affine prior, blacklists (or a
    punishment value), data kept from target to target."""

    name: str
    label: str
    model: str = "state"
    learned_prior: bool = True
    blacklist: bool = True
    keep_data: bool = True


VARIANTS = {v.name: v for v in (
    Variant("full", "state GP, learned prior, blacklists, data kept"),
    Variant("fixed-prior", "without the learned affine prior", learned_prior=False),
    Variant("punishment", "a punishment value instead of blacklists", blacklist=False),
    Variant("fresh", "without keeping data across targets", keep_data=False),
    Variant("reward", "reward-based IT&E per target (calibrated prior)", model="score", learned_prior=False,
            keep_data=False),
)}


# --- the setup ------------------------------------------------------------------------------------


@dataclass
class CameraArm:
    """A damaged simulated arm and the camera placed around it (its ground truth for the report)."""

    robot: Any  # a sim.SimRobot whose camera is the placed one
    camera: Any  # sim.placed_camera.PlacedCamera
    elites: Elites
    damage: str
    reality_gap: int | str | None
    plane: float  # height (m) of the marker's face

    @property
    def units(self) -> ImageUnits:
        """The robot's image units: from its camera's image size, all it knows of the camera."""
        k = self.robot.camera.intrinsics
        return ImageUnits(int(k.width), int(k.height))

    def projection(self, xy: np.ndarray) -> np.ndarray:
        """Pixels of positions (N, 2) on the marker's plane: the camera's calibration, which only the
        reward-based baseline and the report use."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        return self.camera.project(np.column_stack([xy, np.full(len(xy), self.plane)]))

    def on_table(self, pixels: np.ndarray) -> np.ndarray:
        """Where pixels (N, 2) lie on the marker's plane, (x, y) in m (ground truth)."""
        return self.camera.unproject(np.atleast_2d(pixels), self.plane)[:, :2]

    def task(self, target: Sequence[float], tolerance: float = TOLERANCE_PX) -> ReachInImage:
        return ReachInImage(target, self.units, tolerance, projection=self.projection)

    def close(self) -> None:
        self.robot.close()


def camera_arm(damage: str | None, camera_seed: int, reality_gap: int | str | None, seed: int = 0,
               map_path: str | Path = SHIPPED_MAP, elites: Elites | None = None) -> CameraArm:
    """The simulated arm with ``damage`` (an arm condition, e.g. ``stuck2+offset5``; None: intact) and a
    reality gap, seen by a camera at the pose ``camera_seed`` draws."""
    from sim.placed_camera import PlacedCamera, draw_pose, marker_height

    if elites is None:
        elites = load_elites(map_path)
    conditions = scenarios.parse_damage("arm", damage)
    robot = scenarios.robot_factory("arm", "sim", conditions, reality_gap)(seed)
    camera = PlacedCamera(robot.world, draw_pose(camera_seed), *IMAGE_SIZE)
    robot.camera = camera
    robot.enable()
    return CameraArm(robot, camera, elites, damage or "intact", reality_gap, marker_height(robot.world))


def load_elites(path: str | Path = SHIPPED_MAP) -> Elites:
    from learning import mapfile

    return Elites.of(mapfile.load(path))


def draw_targets(setup: CameraArm, count: int, seed: int, border_share: float = BORDER_SHARE) -> np.ndarray:
    """``count`` target pixels (count, 2) where the damaged arm's kinematics put an elite's marker, inside the
    image by ``TARGET_MARGIN_PX``; ``border_share`` of them within ``BORDER_BAND_PX`` of the border. Ground
    truth picks them, so that each target can be reached; the robot only ever sees the pixels."""
    import sim

    damaged = sim.ArmKinematics(setup.robot.world.sim.damage).evaluate(setup.elites.params).endpoints
    pixels = setup.projection(damaged)
    inside = setup.camera.in_image(pixels, TARGET_MARGIN_PX)
    if inside.sum() < count:
        raise AdaptError(f"the camera sees only {int(inside.sum())} places the damaged arm can reach, fewer than "
                         f"{count} targets", "use another camera seed or fewer targets")
    depth = np.full(len(pixels), np.inf)
    depth[inside] = np.minimum.reduce([pixels[inside, 0], pixels[inside, 1],
                                       setup.camera.width - 1 - pixels[inside, 0],
                                       setup.camera.height - 1 - pixels[inside, 1]])
    rng = np.random.default_rng(seed)
    border = np.flatnonzero(inside & (depth <= BORDER_BAND_PX))
    n_border = min(len(border), int(round(border_share * count)))
    chosen = list(rng.choice(border, n_border, replace=False)) if n_border else []
    rest = np.setdiff1d(np.flatnonzero(inside), chosen)
    chosen += list(rng.choice(rest, count - n_border, replace=False))
    return pixels[rng.permutation(np.array(chosen, dtype=int))]


def affine_check(setup: CameraArm, margin: float = TARGET_MARGIN_PX) -> dict[str, float]:
    """How well an affine map of the map's positions (m) fits where the camera sees them (px), over the
    workspace in view: residuals of the least-squares affine fit, and of a homography (a plane seen by a
    pinhole camera: exact up to the render), both in pixels."""
    import cv2

    xy = setup.elites.descriptors[:, :2]
    pixels = setup.projection(xy)
    keep = setup.camera.in_image(pixels, margin)
    xy, pixels = xy[keep], pixels[keep]
    design = np.column_stack([xy, np.ones(len(xy))])
    affine = np.linalg.lstsq(design, pixels, rcond=None)[0]
    residual = np.linalg.norm(design @ affine - pixels, axis=1)
    homography, _ = cv2.findHomography(xy, pixels, 0)
    mapped = cv2.perspectiveTransform(xy.reshape(-1, 1, 2), homography).reshape(-1, 2)
    exact = np.linalg.norm(mapped - pixels, axis=1)
    return {"points": int(keep.sum()), "affine_rms_px": float(np.sqrt(np.mean(residual ** 2))),
            "affine_p95_px": float(np.percentile(residual, 95)), "affine_max_px": float(residual.max()),
            "homography_max_px": float(exact.max())}


# --- a run ----------------------------------------------------------------------------------------


@dataclass
class TargetResult:
    """One target: how many trials, how close the best one came (pixels, and metres from the ground truth)."""

    index: int
    target_px: list[float]
    target_m: list[float]
    trials: int
    blacklisted: int
    best_px: float  # nan: no trial saw the marker
    best_m: float
    reached: list[float] | None  # where the best trial put the marker (pixels)
    success: bool
    robot_seconds: float
    stopped: str


@dataclass
class CameraArmRun:
    """A sequence of targets on one damaged arm and camera."""

    variant: str
    tolerance: float
    targets: list[TargetResult] = field(default_factory=list)
    log: list[dict[str, Any]] = field(default_factory=list)
    learned: dict[str, Any] | None = None

    @property
    def robot_seconds(self) -> float:
        return float(sum(t.robot_seconds for t in self.targets))

    @property
    def successes(self) -> int:
        return sum(t.success for t in self.targets)

    @property
    def trials(self) -> int:
        return sum(t.trials for t in self.targets)

    def summary(self) -> dict[str, Any]:
        return {"variant": self.variant, "tolerance_px": self.tolerance, "targets": len(self.targets),
                "successes": self.successes, "trials": self.trials,
                "blacklisted": sum(t.blacklisted for t in self.targets), "robot_seconds": self.robot_seconds,
                "thesis_claim": claim_met(self.successes, len(self.targets), self.robot_seconds),
                "learned_prior": self.learned, "per_target": [asdict(t) for t in self.targets]}


def claim_met(successes: int, targets: int, robot_seconds: float) -> bool:
    """The thesis' claim for one run: every one of its (at least 20) targets reached, in under 10 minutes."""
    return targets >= THESIS_TARGETS and successes == targets and robot_seconds < THESIS_SECONDS


def run_targets(setup: CameraArm, targets: np.ndarray, variant: Variant | str = "full", seed: int = 0,
                tolerance: float = TOLERANCE_PX, max_trials: int | None = None,
                on_trial: Callable[[dict[str, Any]], None] | None = None,
                on_target: Callable[[TargetResult], None] | None = None,
                on_frame: Callable[[np.ndarray, int], None] | None = None) -> tuple[CameraArmRun, MarkerEpisode]:
    """The targets one after the other with ``variant``'s parts; ``on_trial(row)`` gets each trial's log row,
    ``on_target(result)`` each target's result, ``on_frame(image, target index)`` frames of the episodes
    (every ``VIDEO_EVERY`` control ticks: a video)."""
    variant = VARIANTS[variant] if isinstance(variant, str) else variant
    tasks = [setup.task(t, tolerance) for t in np.asarray(targets, dtype=float)]
    config = tasks[0].config if max_trials is None else tasks[0].config.with_(max_trials=max_trials)
    current = [0]
    frame_hook = None if on_frame is None else (lambda image: on_frame(image, current[0]))
    episode = MarkerEpisode(MarkerInImage(setup.robot.camera, _marker_id()), frame_hook)
    run = CameraArmRun(variant.name, float(tolerance))

    def evaluate_for(task: ReachInImage) -> Callable[[int], TrialResult]:
        trials = RobotTrials(setup.robot, setup.elites, task, settle=SETTLE, episode=episode)
        current[0] = tasks.index(task)

        def evaluate(cell: int) -> TrialResult:
            result = trials(cell)
            if variant.blacklist or np.all(np.isfinite(result.outcome)):  # type: ignore[arg-type]
                return result
            punished = np.asarray(PUNISHMENT, dtype=float)
            return TrialResult(float(task.aggregator()(punished[None])[0]), result.robot_seconds,
                               result.wall_seconds, punished)

        return evaluate

    def log(index: int, record: TrialRecord) -> None:
        seen = episode.seen[-1]
        task = tasks[index]
        effector = _effector(seen.trajectory)
        goal = setup.on_table(task.pixels[None])[0]
        row = {"target": index, "trial": record.trial, "cell": record.cell,
               "pixels": None if seen.pixels is None else seen.pixels.tolist(),
               "distance_px": math.nan if seen.pixels is None else float(np.linalg.norm(seen.pixels - task.pixels)),
               "distance_m": float(np.linalg.norm(effector - goal)), "effector_m": effector.tolist(),
               "robot_seconds": record.elapsed}
        run.log.append(row)
        if on_trial is not None:
            on_trial(row)

    refit = None
    if variant.learned_prior:
        learn = learned_prior()

        def refit(gp: Any) -> float:
            value = learn(gp)
            run.learned = {"a": gp.mean.a.tolist(), "b": gp.mean.b.tolist()}
            return value

    def done(index: int, recovery: Recovery) -> None:
        rows = [r for r in run.log if r["target"] == index]
        run.targets.append(_target_result(setup, index, tasks[index], recovery, rows))
        if on_target is not None:
            on_target(run.targets[-1])

    recover_sequence(evaluate_for, setup.elites, tasks, keep_data=variant.keep_data, config=config, seed=seed,
                     on_trial=log, model=variant.model, refit=refit, on_task=done)
    return run, episode


def _target_result(setup: CameraArm, index: int, task: ReachInImage, recovery: Recovery,
                   rows: list[dict[str, Any]]) -> TargetResult:
    seen = [r for r in rows if r["pixels"] is not None]
    best = min(seen, key=lambda r: r["distance_px"]) if seen else None
    return TargetResult(
        index=index, target_px=task.pixels.tolist(), target_m=setup.on_table(task.pixels[None])[0].tolist(),
        trials=recovery.count, blacklisted=len(rows) - len(seen),
        best_px=math.nan if best is None else best["distance_px"],
        best_m=math.nan if best is None else best["distance_m"],
        reached=None if best is None else best["pixels"],
        success=best is not None and best["distance_px"] <= task.tolerance,
        robot_seconds=recovery.robot_seconds, stopped=recovery.stopped)


def _effector(trajectory: Trajectory) -> np.ndarray:
    """The simulator's end effector (x, y) at the end of the episode (NaN on a robot that does not say)."""
    sensed = trajectory.sensed.get("end_effector")
    return np.full(2, math.nan) if sensed is None or not len(sensed) else np.asarray(sensed, dtype=float)[-1, :2]


def _marker_id() -> int:
    from sim.markers import ARM_MARKER_ID

    return ARM_MARKER_ID


class Video:
    """An MP4 of the camera's frames with the current target drawn on them (OpenCV's mp4v codec)."""

    def __init__(self, path: str | Path, targets: np.ndarray, tolerance: float, size: tuple[int, int],
                 fps: float):
        import cv2

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.targets = np.asarray(targets, dtype=float)
        self.tolerance = tolerance
        self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
        if not self._writer.isOpened():
            raise AdaptError(f"cannot write the video {self.path}", "check the folder, or write a .mp4 file")
        self.frames = 0

    def __call__(self, image: np.ndarray, target: int) -> None:
        import cv2

        bgr = np.ascontiguousarray(image[:, :, ::-1])
        centre = tuple(int(round(v)) for v in self.targets[target])
        cv2.circle(bgr, centre, int(round(self.tolerance)), (0, 0, 255), 1, cv2.LINE_AA)
        cv2.putText(bgr, f"target {target + 1}/{len(self.targets)}", (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    (0, 0, 255), 1, cv2.LINE_AA)
        self._writer.write(bgr)
        self.frames += 1

    def close(self) -> None:
        self._writer.release()


def plot_run(setup: CameraArm, run: CameraArmRun, episode: MarkerEpisode, path: str | Path) -> Path:
    """The camera's last frame with the run's targets and where the best trial of each put the marker."""
    image = episode.last_image if episode.last_image is not None else setup.camera.read().image
    return plot_view(setup, image, [t.target_px for t in run.targets], [t.reached for t in run.targets],
                     [t.success for t in run.targets], run.trials, run.robot_seconds, run.tolerance, path)


def plot_view(setup: CameraArm, image: np.ndarray, targets: Sequence[Sequence[float]],
              reached: Sequence[Sequence[float] | None], success: Sequence[bool], trials: int, robot_seconds: float,
              tolerance: float, path: str | Path) -> Path:
    """A frame of the camera with a run's targets, where the best trial of each put the marker, and the run's
    totals in the title."""
    from tools.plots import plot_camera_targets

    pose = setup.camera.pose
    title = (f"{setup.damage}, camera {pose.distance:.2f} m away, roll {pose.roll:.0f} deg: "
             f"{sum(success)}/{len(success)} targets within {tolerance:g} px, {trials} trials, {robot_seconds:.0f} s")
    return plot_camera_targets(image, np.asarray(targets, dtype=float), list(reached), list(success), tolerance,
                               path, title)
