"""The four interfaces every backend implements: real hardware, emulated hardware and MuJoCo.

Learning code sees only these (bundled in ``hal.Robot``), so the same loop runs in every world::

    while clock.now() < T:
        bus.write_positions(controller(clock.now()))
        clock.sleep_until(next_tick)
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from hal.types import CameraIntrinsics, Frame, JointState, Pose2D


class ServoBus(ABC):
    """A set of named joints in SI units.

    Positions are in the calibrated joint frame (rad, 0 = neutral); vendor registers, ticks and
    per-servo calibration live in the implementation. Arrays are in ``joint_names`` order.
    Implementations must be safe to ``close()`` twice.
    """

    @property
    @abstractmethod
    def joint_names(self) -> tuple[str, ...]:
        """Names of the joints, in the order of every array this bus reads or writes."""

    @abstractmethod
    def read_state(self) -> JointState:
        """Read every joint (position at least; velocity, effort, temperature, errors where measured)."""

    def read_positions(self) -> np.ndarray:
        """Joint positions (rad). Backends with a faster position-only read override this."""
        return self.read_state().position

    @abstractmethod
    def write_positions(self, goals: np.ndarray) -> None:
        """Send goal positions (rad) for every joint in one transaction where the hardware allows."""

    @abstractmethod
    def set_torque(self, enabled: bool, joints: Sequence[str] | None = None) -> None:
        """Enable or disable holding torque on the given joints (all when ``None``)."""

    @abstractmethod
    def close(self) -> None:
        """Disable torque and release the port."""

    def __enter__(self) -> ServoBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Clock(ABC):
    """Time as the robot lives it: the wall clock on hardware, simulated time in MuJoCo."""

    @abstractmethod
    def now(self) -> float:
        """Seconds since the clock's origin."""

    @abstractmethod
    def sleep_until(self, t: float) -> None:
        """Return when ``now() >= t`` (the simulated clock advances the physics to ``t``)."""

    def sleep(self, duration: float) -> None:
        self.sleep_until(self.now() + duration)


class WallClock(Clock):
    """Monotonic wall time from construction; sleeps coarsely, then spins the last half-millisecond."""

    def __init__(self) -> None:
        self._origin = time.perf_counter()

    def now(self) -> float:
        return time.perf_counter() - self._origin

    def sleep_until(self, t: float) -> None:
        while True:
            remaining = t - self.now()
            if remaining <= 0:
                return
            if remaining > 0.0005:
                time.sleep(remaining - 0.0005)


class Odometry(ABC):
    """Planar pose of the robot relative to the last ``reset()``."""

    @abstractmethod
    def reset(self) -> None:
        """Make the current pose the origin."""

    @abstractmethod
    def pose(self) -> Pose2D:
        """The current pose estimate with its covariance."""

    def close(self) -> None:  # noqa: B027 - most odometries hold nothing
        """Release whatever the odometry holds."""


class Camera(ABC):
    """A source of RGB frames."""

    @property
    @abstractmethod
    def intrinsics(self) -> CameraIntrinsics:
        """Pinhole model of the images this camera returns."""

    @abstractmethod
    def read(self) -> Frame:
        """Capture one frame."""

    def close(self) -> None:  # noqa: B027 - most cameras hold nothing
        """Release the device."""
