"""``adapt camera-arm``: a damaged arm reaches successive targets seen by a camera at an unknown pose (spec 7.4).

A simulated arm (``--damage``, one of the 14 conditions or a combination, plus the reality gap) is watched by
a camera whose pose ``--camera-seed`` draws. Targets are pixels of that camera's image; the end effector's
marker is found in its frames. The robot learns where each elite puts the marker in the image (a state-based
GP with a learned affine prior over the arm map), blacklists the trials in which the marker is not seen, and
keeps its data from target to target. One line per target: trials, the distance reached in pixels (what the
robot measures) and in metres (the simulator's ground truth, for the record), robot seconds, and the
cumulative robot time against the thesis' claim (20 targets in under 10 minutes).
"""

from __future__ import annotations

import argparse
from typing import Any

from tools import camera_arm
from tools.common import REALITY_GAP, SEED, TRIALS, Result, add_command, integer, real


def register(sub: argparse._SubParsersAction) -> None:
    p = add_command(sub, "camera-arm", "a damaged arm reaches targets seen by a camera at an unknown pose",
                    run, description=__doc__)
    p.add_argument("--damage", default=None, help="arm damage, e.g. stuck2+offset5, offset3 (default: intact)")
    p.add_argument("--camera-seed", type=SEED, default=0, help="seeds the camera's pose")
    p.add_argument("--targets", type=integer(1, 1000), default=camera_arm.THESIS_TARGETS,
                   help=f"successive targets (default {camera_arm.THESIS_TARGETS}, as in the thesis)")
    p.add_argument("--seed", type=SEED, default=0, help="seeds the targets, the reality gap and M-BOA's ties")
    p.add_argument("--reality-gap", type=REALITY_GAP, default=None, metavar="SEED[:SEVERITY]",
                   help="the simulated reality gap (default: --seed's)")
    p.add_argument("--no-reality-gap", action="store_true", help="simulate the nominal model")
    p.add_argument("--variant", choices=tuple(camera_arm.VARIANTS), default="full",
                   help="full: the method; the others take one part away (see bench/camera_arm_report.py)")
    p.add_argument("--tolerance", type=real(above=0.0, high=1000.0), default=camera_arm.TOLERANCE_PX,
                   metavar="PX", help=f"a target is reached within this many pixels "
                                      f"(default {camera_arm.TOLERANCE_PX:g})")
    p.add_argument("--max-trials", type=TRIALS, default=None, help="trial cap per target (default: the thesis' 20)")
    p.add_argument("--map", default=str(camera_arm.SHIPPED_MAP), help="arm map (default: the shipped one)")
    p.add_argument("--plot", help="save the camera's view with the targets and the reached points (PNG)")
    p.add_argument("--video", help="save the episodes as the camera saw them (MP4)")


def run(args: argparse.Namespace) -> Result:
    gap = None if args.no_reality_gap else (args.seed if args.reality_gap is None else args.reality_gap)
    setup = camera_arm.camera_arm(args.damage, args.camera_seed, gap, args.seed, args.map)
    live = not args.json
    video = None
    try:
        targets = camera_arm.draw_targets(setup, args.targets, args.seed)
        if args.video:
            fps = 1.0 / (camera_arm.VIDEO_EVERY * setup.task(targets[0]).period)
            video = camera_arm.Video(args.video, targets, args.tolerance, camera_arm.IMAGE_SIZE, fps)
        if live:
            pose = setup.camera.pose
            print(f"camera seed {args.camera_seed}: {pose.distance:.2f} m from the workspace, {pose.height:.2f} m "
                  f"high, yaw {pose.azimuth:.0f}, pitch {pose.elevation:.0f}, roll {pose.roll:.0f} deg; "
                  f"damage {setup.damage}, reality gap {gap}; {len(setup.elites)} elites", flush=True)
            print(HEADER, flush=True)
        elapsed = [0.0]

        def on_target(result: camera_arm.TargetResult) -> None:
            elapsed[0] += result.robot_seconds
            if live:
                print(_line(result, elapsed[0]), flush=True)

        result, episode = camera_arm.run_targets(setup, targets, args.variant, seed=args.seed,
                                                 tolerance=args.tolerance, max_trials=args.max_trials,
                                                 on_target=on_target, on_frame=video)
        doc: dict[str, Any] = {
            "damage": setup.damage, "reality_gap": gap, "seed": args.seed, "camera_seed": args.camera_seed,
            "camera": setup.camera.pose.describe(), "image": list(camera_arm.IMAGE_SIZE), "map": str(args.map),
            "elites": len(setup.elites), "affine_check": camera_arm.affine_check(setup), **result.summary(),
            "log": result.log,
        }
        if args.plot:
            doc["plot"] = str(camera_arm.plot_run(setup, result, episode, args.plot))
        if video is not None:
            doc["video"] = str(video.path)
    finally:
        if video is not None:
            video.close()
        setup.close()
    text = "\n".join([
        f"reached {result.successes} of {len(result.targets)} targets within {args.tolerance:g} px in "
        f"{result.trials} trials, {result.robot_seconds:.0f} s of robot time "
        f"({camera_arm.THESIS_SECONDS / 60:g} min for {camera_arm.THESIS_TARGETS} in the thesis: "
        f"{'met' if doc['thesis_claim'] else 'not met'})",
        f"affine prior check: the best affine map of the workspace misses the camera's perspective by "
        f"{doc['affine_check']['affine_rms_px']:.1f} px RMS, {doc['affine_check']['affine_max_px']:.1f} px at most",
        *([f"plot: {doc['plot']}"] if args.plot else []),
        *([f"video: {doc['video']}"] if video is not None else []),
    ])
    return Result(doc, text)


HEADER = f"{'target':>6}  {'trials':>6}  {'no marker':>9}  {'best px':>8}  {'best m':>7}  {'reached':>7}  " \
         f"{'robot s':>7}  {'total s':>7}"


def _line(t: camera_arm.TargetResult, total: float) -> str:
    return (f"{t.index + 1:>6}  {t.trials:>6}  {t.blacklisted:>9}  {t.best_px:>8.1f}  {t.best_m:>7.3f}  "
            f"{'yes' if t.success else 'no':>7}  {t.robot_seconds:>7.0f}  {total:>7.0f}")
