"""Damage conditions, applied to a model by editing its ``MjSpec`` (no model file is touched).

Conditions compose: pass a sequence (``[C4(2), C3(0)]``) wherever one is accepted. Hexapod conditions
follow the thesis (Fig. 4.9), arm conditions the Nature paper (spec 1.3). Parse command-line strings
with ``parse`` (``"C4"`` with ``legs=[2]``, ``"C3:1+C4:2"``, ``"stuck2+offset5"``).

A robot imported from its own model (``sim.import_robot``) takes conditions named after its description
and model, parsed by ``parse_model``: ``remove:BODY`` (a limb: a leg's name or number, or any body),
``lock:JOINT[=RAD]`` (seized, at the middle of its limits by default), ``offset:JOINT=RAD`` (a horn
remounted off by RAD), ``weak:JOINT=FRACTION`` (its servo's stiffness and torque times FRACTION, 0 for
unpowered), ``friction:FOOT=SCALE`` (a foot's sliding friction times SCALE; FOOT a leg or a geom), joined
with ``+``. Angles are the description's joint angles (calibrated, in rad).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from hal.errors import AdaptError
from hal.layouts import ARM_JOINT_COUNT, ARM_JOINTS, HEXAPOD_JOINTS, HEXAPOD_LEGS
from sim import hexapod

if TYPE_CHECKING:
    from sim.imported import ImportedRobot

ARM_FAULT_ANGLE = math.pi / 4
MODEL = "model"
"""The ``robot`` of the conditions of a robot imported from its own model (any of them)."""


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
               "arm": f"stuckJ or offsetJ on joints J = 0..{ARM_JOINT_COUNT - 1}, joined with +",
               MODEL: "remove:LEG, lock:JOINT[=RAD], offset:JOINT=RAD, weak:JOINT=FRACTION, friction:FOOT=SCALE, "
                      "joined with +"}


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


# --- robots imported from their own model ---------------------------------------------------------


@dataclass(frozen=True)
class ModelDamage(Damage):
    """A condition of an imported robot, on the model's names (resolved by ``parse_model``)."""

    robot = MODEL
    target: str = ""
    hits: tuple[int, ...] = ()  # the legs it damages
    label: str = ""  # what the condition was called (a leg's name for its limb), "" for the target

    @property
    def legs(self) -> tuple[int, ...]:
        return self.hits

    @property
    def name(self) -> str:
        return f"{type(self).__name__.lower()}:{self.label or self.target}"

    def _actuator(self, spec: mujoco.MjSpec) -> mujoco.MjsActuator:
        act = spec.actuator(self.target)
        if act is None:
            raise DamageError(f"{self.name}: the model has no servo on joint {self.target}",
                              "name a joint of the description's [[joints]] that its limb still carries")
        return act


@dataclass(frozen=True)
class Remove(ModelDamage):
    """A limb taken away: body ``target`` and everything it carries (joints, servos, feet). Its joints stay on
    the bus, read 0 and ignore commands; a removed foot's duty factor is 0."""

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        body = spec.body(self.target)
        if body is None:
            raise DamageError(f"{self.name}: the model has no body {self.target}", "name a body still on the robot")
        spec.delete(body)


@dataclass(frozen=True)
class Lock(ModelDamage):
    """Joint ``target`` seized at ``angle`` (model rad): an equality constraint holds it and its servo has no
    effect; it reads where it is held."""

    angle: float = 0.0
    shown: float = 0.0  # the same angle in the description's units, for the name

    @property
    def name(self) -> str:
        return f"lock:{self.target}={self.shown:.4g}"

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        act = self._actuator(spec)
        spec.add_equality(name=f"{self.target}_locked", type=mujoco.mjtEq.mjEQ_JOINT, name1=self.target,
                          objtype=mujoco.mjtObj.mjOBJ_JOINT, data=[self.angle] + [0.0] * 11)
        act.gainprm[0] = 0.0
        act.biasprm[0], act.biasprm[1], act.biasprm[2] = 0.0, 0.0, 0.0


@dataclass(frozen=True)
class JointOffset(ModelDamage):
    """Joint ``target`` off by ``angle`` (model rad), a horn remounted a spline off: the link sits at the
    commanded angle plus the offset, its range moved with it, while the servo reads the commanded angle."""

    angle: float = 0.0
    shown: float = 0.0

    @property
    def name(self) -> str:
        return f"offset:{self.target}={self.shown:.4g}"

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        act = self._actuator(spec)
        joint = spec.joint(self.target)
        unit = 180 / math.pi if spec.compiler.degree and joint.type == mujoco.mjtJoint.mjJNT_HINGE else 1.0
        joint.range = [joint.range[0] + self.angle * unit, joint.range[1] + self.angle * unit]
        act.biasprm[0] = act.biasprm[0] - act.biasprm[1] * self.angle  # force = kp (command + offset - q)

    def reading_offsets(self) -> dict[str, float]:
        return {self.target: self.angle}


@dataclass(frozen=True)
class Weak(ModelDamage):
    """Joint ``target``'s servo at ``fraction`` of its stiffness and torque (worn gears, a failing motor;
    0 is unpowered). Its back-EMF and gears still resist motion."""

    fraction: float = 0.0

    @property
    def name(self) -> str:
        return f"weak:{self.target}={self.fraction:.4g}"

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        act = self._actuator(spec)
        act.gainprm[0] = act.gainprm[0] * self.fraction
        act.biasprm[0], act.biasprm[1] = act.biasprm[0] * self.fraction, act.biasprm[1] * self.fraction
        act.biasprm[2] = act.biasprm[2] * self.fraction
        if self.fraction > 0:  # MuJoCo refuses an empty force range; an unpowered servo gives no force anyway
            act.forcerange = [v * self.fraction for v in act.forcerange]


@dataclass(frozen=True)
class Friction(ModelDamage):
    """Geoms ``geoms`` (a foot) with ``scale`` times their sliding friction: a worn or taped foot. The floor's
    contact takes the lower of the floor's and the foot's, so a foot made stickier than the floor is not."""

    geoms: tuple[str, ...] = ()
    scale: float = 1.0

    @property
    def name(self) -> str:
        return f"friction:{self.target}={self.scale:.4g}"

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        for name in self.geoms:
            geom = spec.geom(name)
            if geom is None:
                raise DamageError(f"{self.name}: the model has no geom {name}", "name a foot still on the robot")
            geom.friction = [geom.friction[0] * self.scale, geom.friction[1], geom.friction[2]]


_MODEL_KINDS = ("remove", "lock", "offset", "weak", "friction")


def parse_model(text: str, robot: ImportedRobot, legs: Iterable[int] = ()) -> tuple[Damage, ...]:
    """Conditions of an imported robot from a string (see the module docstring); ``C1`` or ``intact`` is none.
    Raises ``DamageError`` naming what is wrong and what the robot has."""
    if list(legs):
        raise DamageError("--leg numbers the hexapod's legs",
                          f"name the leg in the condition instead, e.g. remove:{_leg_names(robot)[0]}")
    out: list[Damage] = []
    for part in (p.strip() for p in text.split("+") if p.strip()):
        if part.upper() in ("C1", "INTACT"):
            continue
        out.append(_parse_model_one(part, robot))
    return tuple(out)


def _leg_names(robot: ImportedRobot) -> list[str]:
    return [leg.name for leg in robot.legs] or ["BODY"]


def _parse_model_one(part: str, robot: ImportedRobot) -> Damage:
    kind, sep, rest = part.partition(":")
    kind = kind.strip().lower()
    if kind not in _MODEL_KINDS or not sep or not rest.strip():
        raise DamageError(f"unknown damage {part!r}", f"the {robot.kind}'s conditions: {_CONDITIONS[MODEL]}")
    name, eq, value_text = (x.strip() for x in rest.partition("="))
    value = None
    if eq:
        try:
            value = float(value_text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise DamageError(f"{part}: expected a number after '=', got {value_text!r}", f"e.g. {kind}:{name}=0.5")
    if kind == "remove":
        return _removal(part, name, robot)
    if kind == "friction":
        if value is None or value < 0:
            raise DamageError(f"{part}: friction needs a scale >= 0", "e.g. friction:FOOT=0.3")
        leg, geoms = _foot(part, name, robot)
        return Friction(target=name, hits=leg, geoms=geoms, scale=value)
    joint = _joint(part, name, robot)
    hits = tuple(i for i, leg in enumerate(robot.legs) if name in leg.joints)
    if kind == "lock":
        shown = float(np.mean(joint.limits)) if value is None else value
        return Lock(target=name, hits=hits, angle=float(joint.to_servo(shown)), shown=shown)
    if value is None:
        raise DamageError(f"{part}: {kind} needs a value", f"e.g. {kind}:{name}=" + ("0.3" if kind == "weak" else "0.2"))
    if kind == "weak":
        if not 0 <= value <= 1:
            raise DamageError(f"{part}: the fraction of the servo left must lie in 0..1, got {value:g}",
                              f"e.g. weak:{name}=0.3 (0: unpowered)")
        return Weak(target=name, hits=hits, fraction=value)
    return JointOffset(target=name, hits=hits, angle=joint.sign * value, shown=value)


def _joint(part: str, name: str, robot: ImportedRobot):
    for joint in robot.description.joints:
        if joint.name == name:
            return joint
    raise DamageError(f"{part}: the {robot.kind} has no joint {name!r}",
                      f"its joints: {', '.join(robot.joint_names)}")


def _leg_index(name: str, robot: ImportedRobot) -> int | None:
    """A leg by name or number."""
    names = [leg.name for leg in robot.legs]
    if name in names:
        return names.index(name)
    if name.isdigit() and int(name) < len(names):
        return int(name)
    return None


def _removal(part: str, name: str, robot: ImportedRobot) -> Remove:
    leg = _leg_index(name, robot)
    body = robot.leg_bodies[leg] if leg is not None else name
    if body == robot.torso:
        raise DamageError(f"{part}: the torso carries the whole robot", "remove a limb: " + ", ".join(_leg_names(robot)))
    if body not in robot.bodies:
        raise DamageError(f"{part}: the {robot.kind} has no leg or body {name!r}",
                          f"its legs: {', '.join(_leg_names(robot))} (or a body of its model)")
    return Remove(target=body, hits=robot.legs_carried_by(body), label=name)


def _foot(part: str, name: str, robot: ImportedRobot) -> tuple[tuple[int, ...], tuple[str, ...]]:
    """The geoms of a foot named by its leg (name or number) or by a geom of the model, and the legs hit."""
    leg = _leg_index(name, robot)
    if leg is not None:
        return (leg,), robot.feet[leg]
    if name not in robot.geoms:
        raise DamageError(f"{part}: the {robot.kind} has no leg or geom {name!r}",
                          f"its legs: {', '.join(_leg_names(robot))} (or a geom of its model)")
    return tuple(i for i, geoms in enumerate(robot.feet) if name in geoms), (name,)
