"""Small in-memory implementations of the HAL interfaces, for contract and safety tests."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hal.interfaces import Camera, Clock, Odometry, ServoBus
from hal.types import CameraIntrinsics, Frame, JointState, Pose2D


class FakeClock(Clock):
    """Simulated time that jumps to wherever it is asked to sleep."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        self.t = max(self.t, t)


class FakeBus(ServoBus):
    """Servos that reach their goal instantly; records every command and torque change.

    ``fail_on_write``, ``fail_on_torque`` and ``fail_on_close`` are raised by those calls (a line that failed).
    """

    def __init__(self, names: Sequence[str], clock: Clock | None = None, fail_on_write: Exception | None = None,
                 fail_on_torque: Exception | None = None, fail_on_close: Exception | None = None):
        self._names = tuple(names)
        self.positions = np.zeros(len(self._names))
        self.torque = dict.fromkeys(self._names, False)
        self.writes: list[np.ndarray] = []
        self.closed = 0
        self.clock = clock or FakeClock()
        self.fail_on_write = fail_on_write
        self.fail_on_torque = fail_on_torque
        self.fail_on_close = fail_on_close

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self._names

    def read_state(self) -> JointState:
        return JointState(self.clock.now(), self.positions.copy())

    def write_positions(self, goals: np.ndarray) -> None:
        if self.fail_on_write is not None:
            raise self.fail_on_write
        self.writes.append(np.array(goals, dtype=float))
        self.positions = np.array(goals, dtype=float)

    def set_torque(self, enabled: bool, joints: Sequence[str] | None = None) -> None:
        if self.fail_on_torque is not None:
            raise self.fail_on_torque
        for name in joints or self._names:
            self.torque[name] = enabled

    def close(self) -> None:
        self.closed += 1
        if self.fail_on_close is not None:
            raise self.fail_on_close
        self.set_torque(False)


class FakeOdometry(Odometry):
    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.origin = 0.0
        self.closed = False

    def reset(self) -> None:
        self.origin = self.clock.now()

    def pose(self) -> Pose2D:
        # walks forward at 0.1 m/s from the reset point
        return Pose2D(0.1 * (self.clock.now() - self.origin), 0.0, 0.0, self.clock.now())

    def close(self) -> None:
        self.closed = True


class FakeCamera(Camera):
    """Blank frames; counts ``close`` calls and raises ``fail_on_close`` from them."""

    def __init__(self, clock: Clock, fail_on_close: Exception | None = None) -> None:
        self.clock = clock
        self.closed = 0
        self.fail_on_close = fail_on_close

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics(4, 4, 1.0, 1.0, 2.0, 2.0)

    def read(self) -> Frame:
        return Frame(np.zeros((4, 4, 3), dtype=np.uint8), self.clock.now(), self.intrinsics)

    def close(self) -> None:
        self.closed += 1
        if self.fail_on_close is not None:
            raise self.fail_on_close
