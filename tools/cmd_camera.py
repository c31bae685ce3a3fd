"""``adapt camera``: print a calibration board, calibrate a camera, check its view, track markers.

``board`` writes a printable ChArUco board; ``calibrate`` takes views of it (from a camera, or from image
files) and finds the camera's intrinsics, and with ``--write ROBOT.toml`` puts them in the robot
description's ``[camera]``; ``show`` saves what the camera sees with the markers it finds drawn on it (no
screen needed); ``track`` prints a marker's pose frame by frame: relative to where it started, or, with
``--base``, the end effector's position in the base marker's frame.
"""

from __future__ import annotations

import argparse
import glob
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from hal.calibration import Board, board_corners, calibrate
from hal.description import load_description, save_description
from hal.errors import AdaptError
from hal.interfaces import Camera
from hal.markers import ARUCO_DICTIONARY, EndEffectorTracker, MarkerOdometry
from tools.common import Result, add_command, add_group, integer, real, table

DEFAULT_BOARD = "7x5:0.04:0.03"


def register(sub: argparse._SubParsersAction) -> None:
    group = add_group(sub, "camera", "calibrate a camera, check its view, track markers")
    p = add_command(group, "board", "write a printable ChArUco calibration board (PNG)", cmd_board,
                    description=__doc__)
    p.add_argument("--board", default=DEFAULT_BOARD, help=f"COLSxROWS:SQUARE:MARKER in m (default {DEFAULT_BOARD})")
    p.add_argument("--out", required=True, metavar="PNG")
    p.add_argument("--dpi", type=integer(72, 1200), default=300, help="printer resolution (default 300)")

    p = add_command(group, "calibrate", "find a camera's intrinsics from views of a ChArUco board", cmd_calibrate,
                    description=__doc__)
    _source(p)
    p.add_argument("--images", metavar="GLOB", help="calibrate from image files instead of a camera")
    p.add_argument("--board", default=DEFAULT_BOARD, help=f"COLSxROWS:SQUARE:MARKER in m (default {DEFAULT_BOARD})")
    p.add_argument("--views", type=integer(4, 500), default=20, help="views to collect from the camera (default 20)")
    p.add_argument("--interval", type=real(0.0, 60.0), default=0.5,
                   help="seconds between collected views: move the board meanwhile (default 0.5)")
    p.add_argument("--timeout", type=real(above=0.0, high=3600.0), default=120.0,
                   help="give up collecting after this many seconds (default 120)")
    p.add_argument("--save-views", metavar="DIR", help="also save the collected views as PNG files")
    p.add_argument("--write", metavar="ROBOT.toml", help="write the intrinsics into this description's [camera]")

    p = add_command(group, "show", "save a frame of the camera with the markers it finds drawn on it", cmd_show)
    _source(p)
    p.add_argument("--out", required=True, metavar="PNG")

    p = add_command(group, "track", "print a marker's pose frame by frame", cmd_track, description=__doc__)
    _source(p)
    p.add_argument("--marker", type=integer(0, 49), default=0, help="the tracked marker's id (default 0)")
    p.add_argument("--size", type=real(above=0.0, high=2.0), default=0.08, help="its black square's side (m)")
    p.add_argument("--base", type=integer(0, 49), default=None, help="id of a base marker: positions in its frame")
    p.add_argument("--base-size", type=real(above=0.0, high=2.0), default=0.15, help="the base marker's side (m)")
    p.add_argument("--height", type=real(-2.0, 2.0), default=0.0,
                   help="height of the tracked marker's plane above the base marker's (m)")
    p.add_argument("--frames", type=integer(1), default=30, help="frames to track (default 30)")


def _source(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", default="0", help="camera index, device path or video file (default 0)")
    p.add_argument("--config", metavar="ROBOT.toml", help="take the camera (and its intrinsics) from a description")


def _camera(args: argparse.Namespace) -> Camera:
    from hal.camera import OpenCVCamera

    if args.config:
        c = load_description(args.config).camera
        if c is None:
            raise AdaptError(f"{args.config} has no [camera]", "add one, or give --device")
        return OpenCVCamera(c.device, c.width, c.height, c.fps, intrinsics=c.intrinsics)
    device: int | str = int(args.device) if args.device.isdigit() else args.device
    return OpenCVCamera(device)


def cmd_board(args: argparse.Namespace) -> Result:
    board = Board.parse(args.board)
    image = board.image(pixels_per_metre=args.dpi / 0.0254)
    cv2.imwrite(args.out, image)
    cols, rows = board.squares
    return Result({"out": args.out, "board": args.board, "pixels": list(image.shape[::-1])},
                  f"wrote {args.out}: {cols} x {rows} squares of {1000 * board.square:g} mm at {args.dpi} dpi "
                  "(print at 100% and measure a square: --board must say its true size)")


def _collect(args: argparse.Namespace, board: Board) -> list[np.ndarray]:
    """Views in which the board is found, one every ``--interval`` seconds, until ``--views`` or ``--timeout``."""
    if args.images:
        paths = sorted(glob.glob(args.images))
        if not paths:
            raise AdaptError(f"no image matches {args.images}", "check the pattern (quote it in the shell)")
        return [cv2.cvtColor(cv2.imread(p), cv2.COLOR_BGR2RGB) for p in paths]
    views: list[np.ndarray] = []
    camera = _camera(args)
    try:
        deadline, last = time.monotonic() + args.timeout, -np.inf
        while len(views) < args.views and time.monotonic() < deadline:
            image = camera.read().image
            if time.monotonic() - last >= args.interval and board_corners(board, image) is not None:
                views.append(image)
                last = time.monotonic()
                print(f"view {len(views)}/{args.views}", file=sys.stderr, flush=True)
    finally:
        camera.close()
    return views


def cmd_calibrate(args: argparse.Namespace) -> Result:
    board = Board.parse(args.board)
    views = _collect(args, board)
    if args.save_views:
        Path(args.save_views).mkdir(parents=True, exist_ok=True)
        for i, view in enumerate(views):
            cv2.imwrite(str(Path(args.save_views) / f"view{i:03d}.png"), cv2.cvtColor(view, cv2.COLOR_RGB2BGR))
    found = calibrate(board, views)
    k = found.intrinsics
    doc: dict[str, Any] = {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "distortion": list(k.distortion),
                           "width": k.width, "height": k.height, "rms_px": found.rms, "views": found.views,
                           "skipped": found.skipped}
    if args.write:
        doc["written"] = str(_write_intrinsics(Path(args.write), found.intrinsics))
    rows = [[name, doc[name]] for name in ("fx", "fy", "cx", "cy", "rms_px", "views", "skipped")]
    text = table(["intrinsic", "value"], rows) + f"\ndistortion (k1 k2 p1 p2 k3): {np.round(k.distortion, 5).tolist()}"
    if found.rms > 1.0:
        text += "\nwarning: reprojection error above 1 px: refocus, light the board evenly, or add views"
    if args.write:
        text += f"\nwrote the intrinsics into {args.write} (the old file is {args.write}.bak)"
    return Result(doc, text)


def _write_intrinsics(path: Path, intrinsics: Any) -> Path:
    """The description with its [camera] intrinsics replaced; the old file kept as ``.bak``, written atomically."""
    description = load_description(path)
    if description.camera is None:
        raise AdaptError(f"{path} has no [camera] section", "add one ([camera] with its device) first")
    camera = replace(description.camera, width=intrinsics.width, height=intrinsics.height, fx=intrinsics.fx,
                     fy=intrinsics.fy, cx=intrinsics.cx, cy=intrinsics.cy, distortion=intrinsics.distortion)
    save_description(path, replace(description, camera=camera).to_toml())
    return path


def cmd_show(args: argparse.Namespace) -> Result:
    camera = _camera(args)
    try:
        frame = camera.read()
    finally:
        camera.close()
    bgr = cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR)
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY))
    corners, ids, _ = detector.detectMarkers(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))
    if ids is not None:
        cv2.aruco.drawDetectedMarkers(bgr, corners, ids)
    cv2.imwrite(args.out, bgr)
    seen = [] if ids is None else sorted(int(i) for i in ids.ravel())
    return Result({"out": args.out, "markers": seen, "size": list(frame.image.shape[1::-1])},
                  f"wrote {args.out} ({frame.image.shape[1]} x {frame.image.shape[0]}); markers seen: "
                  f"{', '.join(map(str, seen)) or 'none'}")


def cmd_track(args: argparse.Namespace) -> Result:
    camera = _camera(args)
    if args.base is not None:
        odometry: Any = EndEffectorTracker(camera, args.marker, args.size, args.base, args.base_size, args.height)
    else:
        odometry = MarkerOdometry(camera, args.marker, args.size)
    rows, started = [], time.monotonic()
    try:
        odometry.reset()
        for _ in range(args.frames):
            pose = odometry.measure()
            t = round(time.monotonic() - started, 3)
            rows.append({"t": t, "x": None if pose is None else pose.x, "y": None if pose is None else pose.y,
                         "yaw": None if pose is None else pose.yaw})
            if not args.json:
                shown = "not seen" if pose is None else f"x {pose.x:+.4f} m  y {pose.y:+.4f} m  yaw {pose.yaw:+.3f} rad"
                print(f"{t:8.3f} s  {shown}", flush=True)
    finally:
        odometry.close()
    seen = sum(r["x"] is not None for r in rows)
    frame = "the base marker's frame" if args.base is not None else "its starting pose"
    return Result({"frames": rows, "seen": seen}, f"marker {args.marker} seen in {seen} of {len(rows)} frames "
                                                   f"(poses in {frame})")
