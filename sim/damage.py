"""Damage conditions, applied to a model by editing its ``MjSpec`` (no model file is touched).

Conditions compose: pass a sequence (``[C4(2), C3(0)]``) wherever one is accepted. Hexapod conditions
follow the thesis (Fig. 4.9), arm conditions the Nature paper (spec 1.3). Parse command-line strings
with ``parse`` (``"C4"`` with ``legs=[2]``, ``"C3:1+C4:2"``, ``"stuck2+offset5"``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from hal.errors import AdaptError
from hal.layouts import ARM_JOINT_COUNT, ARM_JOINTS, HEXAPOD_JOINTS, HEXAPOD_LEGS
from sim import hexapod

ARM_FAULT_ANGLE = math.pi / 4


@dataclass(frozen=True)
class Damage:
    """Base of every condition: a no-op on the model (C1, the undamaged robot)."""

    robot = "hexapod"

    @property
    def name(self) -> str:
        return type(self).__name__

    @property
    def missing_legs(self) -> tuple[int, ...]:
        return ()

    @property
    def legs(self) -> tuple[int, ...]:
        """The legs the condition damages."""
        return ()

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        """Change the robot's model; called before contacts and sensors are added."""

    def joint_angles(self, commanded: np.ndarray) -> np.ndarray:
        """Arm: the physical joint angles that result from commanded angles (..., 8)."""
        return commanded

    def reading_offsets(self) -> dict[str, float]:
        """Joint name -> what the servo's reading lacks of the physical angle (rad)."""
        return {}


def _check_leg(leg: int) -> None:
    if not 0 <= leg < HEXAPOD_LEGS:
        raise ValueError(f"leg must be 0..{HEXAPOD_LEGS - 1}, got {leg}")


@dataclass(frozen=True)
class C1(Damage):
    """Undamaged robot."""


@dataclass(frozen=True)
class LegDamage(Damage):
    leg: int = 0

    def __post_init__(self) -> None:
        _check_leg(self.leg)

    @property
    def legs(self) -> tuple[int, ...]:
        return (self.leg,)

    @property
    def name(self) -> str:
        return f"{type(self).__name__}:{self.leg}"


@dataclass(frozen=True)
class C2(LegDamage):
    """One leg shortened by half: the tibia (foot segment) of ``leg`` reaches 0.0475 m below the ankle
    instead of 0.095 m, with half its mass. The body tilts towards that leg, whose foot touches the ground
    less often."""

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        hexapod.shape_tibia(spec, self.leg, hexapod.TIBIA_LENGTH / 2)
        spec.geom(hexapod.tibia_geom(self.leg)).mass = hexapod.TIBIA_MASS / 2


@dataclass(frozen=True)
class C3(LegDamage):
    """One leg unpowered: the three servos of ``leg`` produce no torque (kp = 0). The gearboxes still
    resist motion (joint damping and rotor inertia stay), so the leg hangs limp and drags."""

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        for name in HEXAPOD_JOINTS[3 * self.leg: 3 * self.leg + 3]:
            act = spec.actuator(name)
            act.gainprm[0] = 0.0
            act.biasprm[1] = 0.0
            act.biasprm[2] = 0.0


@dataclass(frozen=True)
class C4(LegDamage):
    """One leg missing: the whole leg of ``leg`` (coxa, femur, tibia, its servos) is removed at the hip.
    Its joints stay on the robot's bus, report 0 and ignore commands; its duty factor is 0."""

    @property
    def missing_legs(self) -> tuple[int, ...]:
        return (self.leg,)

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        spec.delete(spec.body(hexapod.body_name(self.leg, "coxa")))


@dataclass(frozen=True)
class C5(Damage):
    """Two legs missing: legs ``first`` and ``second`` are removed as in C4 (``C5(1, 4)``)."""

    first: int = 0
    second: int = 1

    def __post_init__(self) -> None:
        _check_leg(self.first)
        _check_leg(self.second)
        if self.first == self.second:
            raise ValueError(f"C5 removes two different legs, got {self.first} twice")

    @property
    def legs(self) -> tuple[int, int]:
        return self.first, self.second

    @property
    def name(self) -> str:
        return f"C5:{self.first},{self.second}"

    @property
    def missing_legs(self) -> tuple[int, ...]:
        return tuple(sorted(self.legs))

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        for leg in self.legs:
            C4(leg).edit_spec(spec)


@dataclass(frozen=True)
class C6(LegDamage):
    """Makeshift repair of one leg's tip: the broken rubber foot of ``leg`` is replaced by a taped cap,
    2 cm shorter (0.075 m tibia), fatter (radius 0.015 m) and slippery (friction 0.4 instead of 1)."""

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        hexapod.shape_tibia(spec, self.leg, hexapod.TIBIA_LENGTH - 0.02, 0.015)
        spec.geom(hexapod.foot_geom(self.leg)).friction = [0.4, 0.005, 0.0001]


def _check_joint(joint: int) -> None:
    if not 0 <= joint < ARM_JOINT_COUNT:
        raise ValueError(f"arm joint must be 0..{ARM_JOINT_COUNT - 1}, got {joint}")


@dataclass(frozen=True)
class ArmFault(Damage):
    """A fault of arm joint ``joint`` by ``angle`` (rad, default 45 degrees), named ``<kind><joint>``."""

    robot = "arm"
    kind = ""
    joint: int = 0
    angle: float = ARM_FAULT_ANGLE

    def __post_init__(self) -> None:
        _check_joint(self.joint)

    @property
    def name(self) -> str:
        return f"{self.kind}{self.joint}"


@dataclass(frozen=True)
class Stuck(ArmFault):
    """Arm joint ``joint`` seized at ``angle``: an equality constraint holds it there and its servo has no
    effect; its reading is the stuck angle."""

    kind = "stuck"

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        name = ARM_JOINTS[self.joint]
        spec.add_equality(name=f"{name}_stuck", type=mujoco.mjtEq.mjEQ_JOINT, name1=name,
                          objtype=mujoco.mjtObj.mjOBJ_JOINT, data=[self.angle] + [0.0] * 11)
        act = spec.actuator(name)
        act.gainprm[0] = 0.0
        act.biasprm[1] = 0.0

    def joint_angles(self, commanded: np.ndarray) -> np.ndarray:
        out = np.array(commanded, dtype=float, copy=True)
        out[..., self.joint] = self.angle
        return out


@dataclass(frozen=True)
class Offset(ArmFault):
    """Arm joint ``joint`` with a permanent offset of ``angle``, as a horn remounted one spline off: the
    link sits at the commanded angle plus the offset, while the servo still reads the commanded angle
    (its range moves with it)."""

    kind = "offset"

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        name = ARM_JOINTS[self.joint]
        joint = spec.joint(name)
        joint.range = [joint.range[0] + self.angle, joint.range[1] + self.angle]
        act = spec.actuator(name)
        act.biasprm[0] = act.gainprm[0] * self.angle  # force = kp (ctrl + angle - q)

    def joint_angles(self, commanded: np.ndarray) -> np.ndarray:
        out = np.array(commanded, dtype=float, copy=True)
        out[..., self.joint] += self.angle
        return out

    def reading_offsets(self) -> dict[str, float]:
        return {ARM_JOINTS[self.joint]: self.angle}


def _arm_conditions() -> dict[str, tuple[Damage, ...]]:
    conditions: dict[str, tuple[Damage, ...]] = {}
    for j in (5, 4, 3, 2):
        conditions[f"stuck{j}"] = (Stuck(j),)
    for j in (5, 4, 3, 2):
        conditions[f"offset{j}"] = (Offset(j),)
    for j in (5, 4, 3):
        conditions[f"stuck2+offset{j}"] = (Stuck(2), Offset(j))
    for j in (5, 4, 3):
        conditions[f"offset2+stuck{j}"] = (Offset(2), Stuck(j))
    return conditions


# The 14 arm conditions of spec 1.3, by name, in the spec's order.
ARM_CONDITIONS: dict[str, tuple[Damage, ...]] = _arm_conditions()
HEXAPOD_CONDITIONS = ("C1", "C2", "C3", "C4", "C5", "C6")
_LEG_CLASSES = {"C2": C2, "C3": C3, "C4": C4, "C6": C6}

DamageLike = Damage | Sequence[Damage] | str | None


class DamageError(AdaptError, ValueError):
    """A damage string that names no condition, or one that does not fit the robot."""


_CONDITIONS = {"hexapod": f"C1..C6 on legs 0..{HEXAPOD_LEGS - 1}",
               "arm": f"stuckJ or offsetJ on joints J = 0..{ARM_JOINT_COUNT - 1}, joined with +"}


def parse(text: str, legs: Iterable[int] = (), robot: str | None = None) -> tuple[Damage, ...]:
    """Conditions from a string: ``C1``..``C6`` (legs from ``legs`` or ``C4:2``, ``C5:1,4``), arm faults
    (``stuck3``, ``offset2``, ``stuck2+offset5``), several joined with ``+``; with ``robot``, each must
    be one of that robot's conditions. Raises ``DamageError`` naming what is wrong."""
    legs = list(legs)
    out: list[Damage] = []
    for part in (p.strip() for p in text.split("+") if p.strip()):
        out.append(_parse_one(part, legs, robot))
    return tuple(out)


def _robot_of(head: str) -> str | None:
    """The robot a condition's name (upper case, no legs) belongs to; None for C1 and unknown names."""
    if head in _LEG_CLASSES or head == "C5":
        return "hexapod"
    for prefix in ("STUCK", "OFFSET"):
        if head.startswith(prefix) and head[len(prefix):].isdigit():
            return "arm"
    return None


def _parse_one(part: str, legs: list[int], robot: str | None) -> Damage:
    head, _, arg = part.partition(":")
    head_u = head.upper()
    belongs = _robot_of(head_u)
    if robot is not None and belongs is not None and belongs != robot:
        raise DamageError(f"{part} is a condition of the {belongs}, not of the {robot}",
                          f"the {robot}'s conditions: {_CONDITIONS.get(robot, 'none')}")
    if arg:
        try:
            named = [int(x) for x in arg.split(",")]
        except ValueError:
            raise DamageError(f"{part}: legs after ':' must be integers, got {arg!r}", "e.g. C4:2 or C5:1,4") from None
        if legs and sorted(legs) != sorted(named):
            raise DamageError(f"{part} names leg(s) {named} but legs {legs} are given as well",
                              "name the legs once") from None
        legs = named
    try:
        if head_u == "C1":
            return C1()
        if head_u in _LEG_CLASSES:
            if len(legs) != 1:
                raise DamageError(f"{head_u} damages one leg, got {legs or 'none'}", f"e.g. {head_u}:2")
            return _LEG_CLASSES[head_u](legs[0])
        if head_u == "C5":
            if len(legs) != 2:
                raise DamageError(f"C5 removes two legs, got {legs or 'none'}", "e.g. C5:1,4")
            return C5(legs[0], legs[1])
        for prefix, kind in (("stuck", Stuck), ("offset", Offset)):
            if head.lower().startswith(prefix) and head[len(prefix):].isdigit():
                return kind(int(head[len(prefix):]))
    except DamageError:
        raise
    except ValueError as exc:  # a leg or joint out of range
        raise DamageError(f"{part}: {exc}", f"the {belongs}'s conditions: {_CONDITIONS[belongs]}") from None
    raise DamageError(f"unknown damage {part!r}", "; ".join(f"{r}: {c}" for r, c in _CONDITIONS.items()))


def as_conditions(damage: DamageLike, robot: str) -> tuple[Damage, ...]:
    """Normalise ``damage`` (None, one condition, a sequence, or a string) and check it fits ``robot``."""
    if damage is None:
        conditions: tuple[Damage, ...] = ()
    elif isinstance(damage, str):
        conditions = parse(damage)
    elif isinstance(damage, Damage):
        conditions = (damage,)
    else:
        conditions = tuple(damage)
    for c in conditions:
        if not isinstance(c, C1) and c.robot != robot:
            raise DamageError(f"damage {c.name} is a condition of the {c.robot}, not of the {robot}",
                              f"the {robot}'s conditions: {_CONDITIONS.get(robot, 'none')}")
    return tuple(c for c in conditions if not isinstance(c, C1))


def damaged_legs(conditions: Iterable[Damage]) -> tuple[int, ...]:
    return tuple(sorted({leg for c in conditions for leg in c.legs}))


def missing_legs(conditions: Iterable[Damage]) -> tuple[int, ...]:
    return tuple(sorted({leg for c in conditions for leg in c.missing_legs}))


def describe(conditions: Iterable[Damage]) -> str:
    names = [c.name for c in conditions]
    return "+".join(names) if names else "C1"
