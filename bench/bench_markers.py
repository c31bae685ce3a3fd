"""Marker detection and pose per 640 x 480 frame: one marker (relative odometry) and two markers (the
end-effector tracker), on frames rendered from known poses, one thread.

    .venv/bin/python bench/bench_markers.py [--frames 200]
"""

from __future__ import annotations

import argparse
import json
import time

import cv2
import numpy as np

from hal.calibration import render_marker
from hal.markers import MarkerDetector
from hal.types import CameraIntrinsics

TRUE = CameraIntrinsics(640, 480, 600.0, 600.0, 320.0, 240.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=200)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    looking_down = np.diag([1.0, -1.0, -1.0])
    frames = []
    for _ in range(args.frames):
        camera = cv2.Rodrigues(rng.uniform(-0.3, 0.3, 3))[0] @ looking_down
        at = np.array([0.0, 0.0, rng.uniform(0.8, 1.1)])
        image = render_marker(0, 0.15, TRUE, camera, at)
        x, y, yaw = rng.uniform(0.15, 0.25), rng.uniform(-0.2, 0.2), rng.uniform(-np.pi, np.pi)
        c, s = np.cos(yaw), np.sin(yaw)
        frames.append(render_marker(1, 0.05, TRUE, camera @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
                                    camera @ np.array([x, y, 0.03]) + at, image))
    results = {}
    for name, detector in (("one marker", MarkerDetector(0, 0.15, TRUE)),
                           ("two markers", MarkerDetector(1, 0.05, TRUE, {0: 0.15}))):
        start = time.perf_counter()
        for frame in frames:
            detector.detect_all(frame)
        results[name] = 1000 * (time.perf_counter() - start) / len(frames)
    print(json.dumps({"ms_per_frame": results, "frames": args.frames, "size": [TRUE.width, TRUE.height]}))


if __name__ == "__main__":
    main()
