"""Open a physical robot from its description: the bus its `[bus]` names, plus camera and odometry."""

from __future__ import annotations

from pathlib import Path

from hal.camera import OpenCVCamera
from hal.description import RobotDescription, resolve_description
from hal.errors import ConfigurationError
from hal.interfaces import Camera, Clock, Odometry, ServoBus, WallClock
from hal.markers import KalmanOdometry, MarkerOdometry
from hal.robot import Robot


def open_bus(description: RobotDescription, port: str | None = None, clock: Clock | None = None) -> ServoBus:
    """The servo bus of a description (``port`` overrides the file's), stamping its readings with ``clock``.

    Give it the robot's clock: joint states and poses are then compared on one time base.
    """
    kind = description.bus.type
    if kind == "dynamixel":
        from hal.dynamixel import DynamixelBus

        return DynamixelBus.from_description(description, port=port, clock=clock)
    if kind == "can":
        from hal.can import CanServoBus

        return CanServoBus.from_description(description, channel=port, clock=clock)
    raise ConfigurationError(description.source, "bus.type", kind, "\"dynamixel\" or \"can\" for a physical robot",
                             "simulated robots come from sim.make_robot(...)")


def open_robot(description: RobotDescription | str | Path, port: str | None = None) -> Robot:
    """A ``Robot`` on real hardware: bus, wall clock, and the camera/odometry the file describes, all on that clock.

    ``description`` may be a description file or a shipped robot's name (``"hexapod"``).

    With an ``[odometry] type = "marker"`` section the pose comes from the marker seen by the
    ``[camera]``, fused by a Kalman filter that bridges frames where the marker is not seen.
    """
    if not isinstance(description, RobotDescription):
        description = resolve_description(description)
    clock = WallClock()
    camera: Camera | None = None
    odometry: Odometry | None = None
    if description.camera is not None:
        c = description.camera
        camera = OpenCVCamera(c.device, c.width, c.height, c.fps, intrinsics=c.intrinsics, clock=clock)
    if description.odometry is not None and description.odometry.type == "marker":
        if camera is None:
            raise ConfigurationError(description.source, "[camera]", None, "a camera section for marker odometry")
        o = description.odometry
        odometry = KalmanOdometry(MarkerOdometry(camera, o.marker_id, o.marker_size), clock)
    bus = open_bus(description, port, clock)
    return Robot.from_description(description, bus, clock=clock, odometry=odometry, camera=camera)
