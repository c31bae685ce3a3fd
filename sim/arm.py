"""The 8-joint planar arm (spec 1.2): its MuJoCo model and its vectorised forward kinematics.

Eight equal links of 0.0775 m (0.62 m in all) lie in the horizontal plane, every joint turning about
+z within +-pi/2; at zero the arm lies along +y, so the end effector is at
(x, y) = (-L sum_i sin(theta_1 + ... + theta_i), L sum_i cos(theta_1 + ... + theta_i)).
Servos are XM430-W350s (``sim.servo.XM430_W350``: the datasheet's P gain, stall torque and torque-speed
curve). An ArUco marker faces up at the end effector.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable
from typing import NamedTuple

import mujoco
import numpy as np

from controllers.arm import arm_angles
from hal.layouts import ARM_JOINT_COUNT, ARM_JOINTS
from sim.damage import Damage, DamageLike, as_conditions, describe
from sim.markers import ARM_MARKER_ID, add_marker_material
from sim.servo import XM430_W350

ARM_LENGTH = 0.62
LINK_LENGTH = ARM_LENGTH / ARM_JOINT_COUNT
LINK_MASS = 0.1
JOINT_RANGE = math.pi / 2
SERVO = XM430_W350
END_EFFECTOR = "end_effector"
OVERHEAD_CAMERA = "overhead"


def link_body(i: int) -> str:
    return f"link{i}"


def arm_spec() -> mujoco.MjSpec:
    """The intact arm, base at the origin."""
    spec = mujoco.MjSpec()
    spec.modelname = "arm"
    spec.compiler.autolimits = True
    spec.compiler.degree = False
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720
    spec.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.01], pos=[0, 0, -0.03],
                            rgba=[0.85, 0.85, 0.8, 1], contype=0, conaffinity=0)
    spec.worldbody.add_light(pos=[0, 0.3, 2], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    spec.worldbody.add_camera(name=OVERHEAD_CAMERA, pos=[0, 0.2, 1.2], xyaxes=[1, 0, 0, 0, 1, 0], fovy=60)
    parent = spec.worldbody
    for i, name in enumerate(ARM_JOINTS):
        body = parent.add_body(name=link_body(i), pos=[0, 0 if i == 0 else LINK_LENGTH, 0])
        SERVO.add(spec, body, name, [0, 0, 1], JOINT_RANGE)
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, 0, LINK_LENGTH, 0], size=[0.012, 0, 0],
                      mass=LINK_MASS, contype=0, conaffinity=0,
                      rgba=[0.3, 0.3, 0.35, 1] if i % 2 else [0.6, 0.6, 0.65, 1])
        parent = body
    parent.add_site(name=END_EFFECTOR, pos=[0, LINK_LENGTH, 0])
    marker = add_marker_material(spec, "arm_marker", ARM_MARKER_ID)
    parent.add_geom(name="marker", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.035, 0.035, 0.0005],
                    pos=[0, LINK_LENGTH, 0.0125], material=marker, mass=0, contype=0, conaffinity=0)
    spec.add_sensor(name="end_effector_pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS, objtype=mujoco.mjtObj.mjOBJ_SITE,
                    objname=END_EFFECTOR)
    return spec


def forward_kinematics(angles: np.ndarray) -> np.ndarray:
    """End-effector (x, y) of physical joint angles (..., 8), in m."""
    cumulative = np.cumsum(np.asarray(angles, dtype=float), axis=-1)
    return LINK_LENGTH * np.stack([-np.sin(cumulative).sum(-1), np.cos(cumulative).sum(-1)], axis=-1)


class ArmEvaluation(NamedTuple):
    """Endpoints (N, 2) in m and the physical joint angles (N, 8) in rad that produced them."""

    endpoints: np.ndarray
    angles: np.ndarray


class ArmKinematics:
    """Kinematics-only arm evaluations for map building, with the arm's damage applied to the angles."""

    def __init__(self, damage: DamageLike = None):
        self.damage: tuple[Damage, ...] = as_conditions(damage, "arm")

    @property
    def model_hash(self) -> str:
        """Short hash of the kinematic model and its damage (for map metadata)."""
        text = f"arm-kinematics|{ARM_JOINT_COUNT}x{LINK_LENGTH!r}|{describe(self.damage)}"
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def joint_angles(self, params: np.ndarray) -> np.ndarray:
        """Physical joint angles (N, 8) reached for controller parameters (N, 8) in [0, 1]."""
        angles = arm_angles(params)
        for condition in self.damage:
            angles = condition.joint_angles(angles)
        return angles

    def forward(self, angles: np.ndarray | Iterable[float]) -> np.ndarray:
        """End-effector (x, y) of physical joint angles (no damage applied)."""
        return forward_kinematics(np.asarray(angles, dtype=float))

    def evaluate(self, params: np.ndarray) -> ArmEvaluation:
        """Endpoints and physical joint angles for parameter rows (N, 8); unpacks as a pair."""
        angles = self.joint_angles(np.atleast_2d(params))
        return ArmEvaluation(forward_kinematics(angles), angles)
