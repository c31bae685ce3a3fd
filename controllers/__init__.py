"""Open-loop controllers: pure functions of (parameters, time) giving joint targets, and the episode
loop that runs any of them on any ``hal.Robot``."""

from controllers.arm import ArmPosture, arm_angles
from controllers.episode import DEFAULT_PERIOD, Trajectory, run_episode, tick_schedule
from controllers.hexapod import (
    TRIPOD_PARAMS,
    Hexapod24,
    Hexapod36,
    HexapodController,
    periodic_signal,
    tripod,
)

__all__ = [
    "DEFAULT_PERIOD", "TRIPOD_PARAMS", "ArmPosture", "Hexapod24", "Hexapod36", "HexapodController", "Trajectory",
    "arm_angles", "periodic_signal", "run_episode", "tick_schedule", "tripod",
]
