"""Joint names and leg numbering of the shipped robots: the one place the MJCF models, the controllers
and the robot description files take them from.

Hexapod, seen from above, x forward, y left::

            front
      leg 0  ___  leg 5
            |   |
      leg 1 |   | leg 4
            |___|
      leg 2       leg 3
            rear

Legs are numbered counter-clockwise from the front-left leg: 0 front-left, 1 middle-left, 2 rear-left,
3 rear-right, 4 middle-right, 5 front-right. So {0, 2, 4} and {1, 3, 5} are the two tripods.
Each leg has three joints: ``hip`` (yaw, body-coxa, axis +z), ``knee`` (pitch, coxa-femur) and
``ankle`` (pitch, femur-tibia). Joint ``j`` of leg ``i`` is array index ``3 i + j`` everywhere.

Arm: eight revolute joints ``joint0`` (base) ... ``joint7`` (wrist), all about the plane's normal;
at zero the arm lies along +y.
"""

from __future__ import annotations

HEXAPOD_LEGS = 6
HEXAPOD_LEG_NAMES = ("front_left", "middle_left", "rear_left", "rear_right", "middle_right", "front_right")
HEXAPOD_LEG_JOINTS = ("hip", "knee", "ankle")
HEXAPOD_TRIPODS = ((0, 2, 4), (1, 3, 5))
HEXAPOD_JOINTS = tuple(f"leg{leg}_{joint}" for leg in range(HEXAPOD_LEGS) for joint in HEXAPOD_LEG_JOINTS)

ARM_JOINT_COUNT = 8
ARM_JOINTS = tuple(f"joint{i}" for i in range(ARM_JOINT_COUNT))


def hexapod_joint_index(leg: int, joint: int | str) -> int:
    """Index of a hexapod joint in every 18-element array (joint by number 0-2 or by name)."""
    if not 0 <= leg < HEXAPOD_LEGS:
        raise ValueError(f"leg must be 0..{HEXAPOD_LEGS - 1}, got {leg}")
    j = HEXAPOD_LEG_JOINTS.index(joint) if isinstance(joint, str) else joint
    return 3 * leg + j
