"""MuJoCo backend: robot models, damage, reality gap, the HAL on MuJoCo, batched episodes.

``make_robot`` gives a ``hal.Robot`` in a simulated world (``robot.world``), of a shipped robot or of one
imported from its own MuJoCo model and description (``import_robot``); ``BatchSimulator`` evaluates many
controllers of a legged robot at once, ``ArmKinematics`` evaluates arm postures without physics.
"""

import os

# Offscreen rendering without a display needs EGL; it must be chosen before mujoco is imported.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from sim import damage  # noqa: E402
from sim.arm import ArmEvaluation, ArmKinematics, forward_kinematics
from sim.backend import SimCamera, SimClock, SimOdometry, SimRobot, SimServoBus, make_robot
from sim.batch import CONTROLLERS, BatchSimulator, EpisodeBatch
from sim.imported import ImportedRobot, ModelError, import_robot
from sim.model import SimModel, build
from sim.physics import FAST, REFERENCE, PhysicsSettings
from sim.reality_gap import RealityGap
from sim.world import SimWorld

__all__ = [
    "CONTROLLERS", "FAST", "REFERENCE", "ArmEvaluation", "ArmKinematics", "BatchSimulator", "EpisodeBatch",
    "ImportedRobot", "ModelError", "PhysicsSettings", "RealityGap", "SimCamera", "SimClock", "SimModel",
    "SimOdometry", "SimRobot", "SimServoBus", "SimWorld", "build", "damage", "forward_kinematics",
    "import_robot", "make_robot",
]
