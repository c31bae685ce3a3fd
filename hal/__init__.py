"""Hardware abstraction layer: the interfaces learning code talks to, whatever the robot is made of."""

from hal.description import RobotDescription, load_description, shipped
from hal.errors import (
    AdaptError,
    CommunicationError,
    CommunicationTimeout,
    ConfigurationError,
    CorruptPacket,
    HardwareError,
    JointLimitError,
    MissingServo,
    PortError,
    PortNotFound,
    PortPermissionDenied,
    RobotStopped,
    SafetyError,
    ServoError,
    TorqueOffNotConfirmed,
)
from hal.interfaces import Camera, Clock, Odometry, ServoBus, WallClock
from hal.robot import JointLimits, Robot
from hal.types import CameraIntrinsics, Frame, JointState, Pose2D

__all__ = [
    "AdaptError", "Camera", "CameraIntrinsics", "Clock", "CommunicationError", "CommunicationTimeout",
    "ConfigurationError", "CorruptPacket", "Frame", "HardwareError", "JointLimitError", "JointLimits",
    "JointState", "MissingServo", "Odometry", "PortError", "PortNotFound", "PortPermissionDenied", "Pose2D",
    "Robot", "RobotDescription", "RobotStopped", "SafetyError", "ServoBus", "ServoError", "TorqueOffNotConfirmed",
    "WallClock",
    "load_description", "shipped",
]
