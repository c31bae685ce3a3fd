"""``Robot``: the HAL bundle (bus, clock, odometry, camera) and the safety layer every command passes.

Safety rules, in order, on every ``write_positions``:

1. refused when the robot is stopped (``stop()``) until ``enable()``;
2. non-finite targets are refused (a NaN on a servo is never what anyone meant);
3. each target is checked against the joint limits of the description: clipped, or refused with
   ``JointLimitError``, as ``on_limit`` says;
4. with ``max_step`` set, each joint moves at most that far (rad) from the previous command.

With ``max_step`` set, the first command after ``enable()`` (or ever) is limited too: the step is
measured from where the joints are, read from the bus.

Torque is disabled by ``close()``, by any exception (Ctrl-C included) leaving ``with robot:``, and
by ``stop()``. Inside ``with robot:`` SIGTERM and SIGHUP act as Ctrl-C (``hal.signals``), so ``kill``,
``timeout``, a batch scheduler or a closed terminal leave the servos limp as well.
"""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from typing import Any

import numpy as np

from hal.description import LIMIT_POLICIES, RobotDescription
from hal.errors import ConfigurationError, JointLimitError, RobotStopped, SafetyError
from hal.interfaces import Camera, Clock, Odometry, ServoBus, WallClock
from hal.signals import terminate_as_interrupt
from hal.types import Frame, JointState, Pose2D


@dataclass(frozen=True)
class JointLimits:
    """Lower and upper bounds (rad) per joint, in the bus's order."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def from_description(cls, description: RobotDescription) -> JointLimits:
        return cls(description.joint_names, description.lower, description.upper)


class Robot:
    """One robot, whatever world it lives in."""

    def __init__(
        self,
        bus: ServoBus,
        limits: JointLimits,
        clock: Clock | None = None,
        odometry: Odometry | None = None,
        camera: Camera | None = None,
        on_limit: str = "clip",
        max_step: float | None = None,
        name: str = "robot",
        kind: str = "generic",
    ):
        if tuple(limits.names) != tuple(bus.joint_names):
            raise ConfigurationError(
                name, "joints", bus.joint_names, f"the joints of the limits, in order: {limits.names}"
            )
        if on_limit not in LIMIT_POLICIES:
            raise ConfigurationError(name, "on_limit", on_limit, " or ".join(LIMIT_POLICIES))
        self.bus = bus
        self.limits = limits
        self.clock = clock or WallClock()
        self.odometry = odometry
        self.camera = camera
        self.on_limit = on_limit
        self.max_step = max_step
        self.name = name
        self.kind = kind
        self._last_command: np.ndarray | None = None
        self._stopped = False
        self._closed = False
        self._signals = ExitStack()

    @classmethod
    def from_description(
        cls, description: RobotDescription, bus: ServoBus, clock: Clock | None = None,
        odometry: Odometry | None = None, camera: Camera | None = None,
    ) -> Robot:
        return cls(
            bus,
            JointLimits.from_description(description),
            clock=clock,
            odometry=odometry,
            camera=camera,
            on_limit=description.safety.on_limit,
            max_step=description.safety.max_step,
            name=description.name,
            kind=description.kind,
        )

    # --- commands ------------------------------------------------------------------------------

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.limits.names

    def safe_targets(self, targets: np.ndarray) -> np.ndarray:
        """Apply the safety rules to ``targets`` without sending them (raises when refused)."""
        if self._stopped:
            raise RobotStopped()
        targets = np.asarray(targets, dtype=float)
        if targets.shape != self.limits.lower.shape:
            raise ValueError(f"expected {self.limits.lower.size} joint targets, got shape {targets.shape}")
        bad = ~np.isfinite(targets)
        if bad.any():
            i = int(np.argmax(bad))
            raise JointLimitError(self.joint_names[i], float(targets[i]), self.limits.lower[i], self.limits.upper[i])
        outside = (targets < self.limits.lower) | (targets > self.limits.upper)
        if outside.any():
            if self.on_limit == "refuse":
                i = int(np.argmax(outside))
                raise JointLimitError(self.joint_names[i], float(targets[i]), self.limits.lower[i], self.limits.upper[i])
            targets = np.clip(targets, self.limits.lower, self.limits.upper)
        if self.max_step is not None:
            if self._last_command is None:
                self._last_command = self._measured_positions()
            step = np.clip(targets - self._last_command, -self.max_step, self.max_step)
            targets = self._last_command + step
        return targets

    def _measured_positions(self) -> np.ndarray:
        """Where the joints are: the reference of the first rate-limited step."""
        measured = np.asarray(self.bus.read_positions(), dtype=float)
        if not np.isfinite(measured).all():
            i = int(np.argmax(~np.isfinite(measured)))
            raise SafetyError(f"joint {self.joint_names[i]} reads {measured[i]}: the step limit has no reference",
                              "check that joint's position feedback (its servo's present position)")
        return measured

    def write_positions(self, targets: np.ndarray) -> np.ndarray:
        """Send joint targets (rad) through the safety layer; returns what was actually sent."""
        safe = self.safe_targets(targets)
        self.bus.write_positions(safe)
        self._last_command = safe
        return safe

    def read_state(self) -> JointState:
        return self.bus.read_state()

    def read_positions(self) -> np.ndarray:
        return self.bus.read_positions()

    def sense(self) -> dict[str, Any]:
        """Readings beyond joints, pose and frames that this backend offers (a simulator: foot contacts,
        attitude, end effector); empty where it offers none. Episodes record them every tick."""
        return {}

    def pose(self) -> Pose2D:
        if self.odometry is None:
            raise ConfigurationError(self.name, "odometry", None, "an odometry source for pose()")
        return self.odometry.pose()

    def frame(self) -> Frame:
        if self.camera is None:
            raise ConfigurationError(self.name, "camera", None, "a camera for frame()")
        return self.camera.read()

    # --- torque and lifecycle ------------------------------------------------------------------

    def enable(self, joints: Sequence[str] | None = None) -> None:
        """Turn torque on and accept commands again (after ``stop()``)."""
        self._stopped = False
        self._last_command = None
        self.bus.set_torque(True, joints)

    def disable(self, joints: Sequence[str] | None = None) -> None:
        self.bus.set_torque(False, joints)

    def stop(self) -> None:
        """Emergency stop: torque off everywhere, and refuse commands until ``enable()``."""
        self._stopped = True
        self.bus.set_torque(False)

    @property
    def stopped(self) -> bool:
        return self._stopped

    def close(self) -> None:
        """Torque off, then release the bus and every other device. Safe to call twice.

        Each step is tried even when an earlier one failed, and only the first failure is raised: when the
        port has vanished, every later step fails for the same reason and would only bury it.
        """
        if self._closed:
            return
        self._closed = True
        steps = [lambda: self.bus.set_torque(False), self.bus.close]
        steps += [device.close for device in (self.camera, self.odometry) if device is not None]
        first: BaseException | None = None
        for step in steps:
            try:
                step()
            except BaseException as exc:  # Ctrl-C included: the remaining devices are still released
                first = first or exc
        if first is not None:
            raise first

    def __enter__(self) -> Robot:
        self._signals.enter_context(terminate_as_interrupt())
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        # BaseException included: KeyboardInterrupt (Ctrl-C, SIGTERM, SIGHUP) must leave the servos limp too.
        try:
            self.close()
        finally:
            self._signals.close()
