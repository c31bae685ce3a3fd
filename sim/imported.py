"""Robots simulated from a MuJoCo model of their own (MJCF ``.xml``, or ``.urdf`` through MuJoCo's URDF
compiler) and a robot description (``hal.description``: ``[[joints]]``, ``[model]``, ``[servo]``, ``[[legs]]``).

``import_robot(model, description)`` reads both once and refuses on one line what cannot work (a described
joint or foot the model lacks, a joint without a servo, limits outside the model's range); the
``ImportedRobot`` it returns is the picklable recipe ``sim.model.build`` compiles, like the shipped robots'
builders. What it adapts, so that the robot lives behind the HAL as the shipped ones do, is listed in its
``notes``:

- servos: each described joint gets the description's ``[servo]`` (``sim.servo.Servo``: stiffness, stall
  torque, back-EMF, armature, play; the model joint's own damping and armature where the table leaves
  speed and armature out), replacing the model's actuators on that joint (motors, say); without ``[servo]``
  the model's own position actuator is kept, and a joint with none is refused;
- calibration: a joint reads ``sign * (model angle - offset)`` and is commanded in the same units, so the
  description's zero is the neutral pose the trials settle at; the actuator's control range is the
  description's limits, which must lie inside the model joint's range;
- the floor: the model's plane (or ``[model] floor``), else one added, named ``floor``; its contacts become
  explicit pairs with every geom that touched it (sliding friction the lower of the two, as on the hexapod,
  so that a slippery foot slips) so that the physics settings and the reality gap reach them;
- sensors: a contact sensor per foot (``[[legs]] foot``, a geom or a body) and on the torso (the body with
  the free joint, or ``[model] torso``), one per pair of legs (their limbs' subtrees): the duty factors and
  the validity rule of spec 3.1 read them;
- a free joint on the base of a model whose base is fixed (a URDF's), and the robot raised above the floor
  where the model starts below it; tracking and overhead cameras where the model has none of those names.

Angles: MuJoCo's compiler may read a model in degrees (``compiler.angle``); joint ranges the adaptation
writes are converted, every other angle (commands, readings, equality data) is in radians.
"""

from __future__ import annotations

import difflib
import importlib.util
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from hal.description import LegConfig, RobotDescription, ServoConfig, resolve_description
from hal.errors import AdaptError
from sim.hexapod import FLOOR, OVERHEAD_CAMERA, TRACKING_CAMERA, _contact_sensor
from sim.servo import P_GAIN_UNIT, PWM_FULL, TICKS_PER_TURN, Servo, backlash_joint

if TYPE_CHECKING:
    from controllers.legged import PeriodicGait

SUFFIXES = (".xml", ".mjcf", ".urdf")
TORSO_SENSOR = "contact_torso"
_CLEARANCE = 0.005  # m between the floor and the lowest point of a model raised above it
_OFFSCREEN = (1280, 720)


class ModelError(AdaptError, ValueError):
    """A model and a description that do not fit together."""


def foot_sensor(leg: int) -> str:
    return f"contact_foot{leg}"


def leg_pair_sensor(a: int, b: int) -> str:
    return f"contact_legs{a}_{b}"


@dataclass(frozen=True)
class ImportedRobot:
    """A robot of a model file and a description, checked once (``import_robot``). ``spec()`` rebuilds its
    adapted, undamaged model each time, so the recipe travels to other processes as a few strings."""

    path: str
    description: RobotDescription
    torso: str
    free_body: str | None  # the base to give a free joint (None: the model has one)
    lift: float  # m the torso is raised so that the robot starts above the floor
    extent: float  # m, the robot's size at rest (camera placement, an added floor's size)
    bodies: tuple[str, ...]  # every body but the world, in the intact model's order (reality gap draws)
    leg_bodies: tuple[str, ...]  # each leg's limb root
    body_legs: tuple[tuple[str, tuple[int, ...]], ...]  # body -> the legs whose foot it carries
    feet: tuple[tuple[str, ...], ...]  # each leg's foot geoms
    geoms: tuple[str, ...]  # every geom of the intact model
    notes: tuple[str, ...] = ()

    @property
    def kind(self) -> str:
        return self.description.kind

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.description.joint_names

    @property
    def legs(self) -> tuple[LegConfig, ...]:
        return self.description.legs

    @property
    def settle(self) -> float:
        return self.description.model.settle if self.description.model else 1.0

    @property
    def gait(self) -> PeriodicGait:
        """The legged robot's periodic controller family (``controllers.legged.PeriodicGait``)."""
        from controllers.legged import PeriodicGait

        if not self.legs:
            raise ModelError(f"{self.description.source} names no legs",
                             "add a [[legs]] table per leg: name, joints, foot")
        return PeriodicGait.from_description(self.description)

    def legs_carried_by(self, body: str) -> tuple[int, ...]:
        """The legs whose foot ``body`` carries (removing it removes them)."""
        return dict(self.body_legs).get(body, ())

    def spec(self, servo_of: Callable[[int, Servo], Servo] | None = None) -> mujoco.MjSpec:
        """The adapted, undamaged model; ``servo_of(i, nominal)`` may vary joint ``i``'s servo (the reality gap)."""
        spec = load_spec(Path(self.path))
        _name_everything(spec)
        _adapt(spec, self.description, self.torso, self.free_body, self.lift, self.extent, servo_of)
        return spec

    def add_contacts_and_sensors(self, spec: mujoco.MjSpec, friction_scale: float = 1.0) -> None:
        """The floor's contacts as pairs, and the feet's, torso's and legs' contact sensors (after damage).

        Sensor names: ``contact_foot{leg}`` for the remaining feet, ``contact_torso``, ``contact_legs{a}_{b}``
        for each pair of remaining legs."""
        floor = spec.geom(FLOOR)
        feet = {leg: _foot_geoms(spec, self.legs[leg].foot) for leg in range(len(self.legs))}
        feet = {leg: geoms for leg, geoms in feet.items() if geoms}
        on_feet = {g.name for geoms in feet.values() for g in geoms}
        for geom in spec.geoms:
            if geom.parent.name == spec.worldbody.name or not geom.name:
                continue
            if geom.name in on_feet or geom.contype & floor.conaffinity or geom.conaffinity & floor.contype:
                mu = min(floor.friction[0], geom.friction[0]) * friction_scale
                torsion, rolling = max(floor.friction[1], geom.friction[1]), max(floor.friction[2], geom.friction[2])
                spec.add_pair(name=f"floor_{geom.name}", geomname1=FLOOR, geomname2=geom.name,
                              condim=max(floor.condim, geom.condim), friction=[mu, mu, torsion, rolling, rolling],
                              margin=max(floor.margin, geom.margin), gap=max(floor.gap, geom.gap),
                              solref=list(floor.solref), solimp=list(floor.solimp))
        floor.contype, floor.conaffinity = 0, 0
        for leg in feet:
            foot = self.legs[leg].foot
            kind = mujoco.mjtObj.mjOBJ_GEOM if spec.geom(foot) is not None else mujoco.mjtObj.mjOBJ_BODY
            _contact_sensor(spec, foot_sensor(leg), kind, foot, mujoco.mjtObj.mjOBJ_GEOM, FLOOR)
        _contact_sensor(spec, TORSO_SENSOR, mujoco.mjtObj.mjOBJ_BODY, self.torso, mujoco.mjtObj.mjOBJ_GEOM, FLOOR)
        present = [leg for leg in range(len(self.legs)) if spec.body(self.leg_bodies[leg]) is not None]
        for i, a in enumerate(present):
            for b in present[i + 1:]:
                _contact_sensor(spec, leg_pair_sensor(a, b), mujoco.mjtObj.mjOBJ_XBODY, self.leg_bodies[a],
                                mujoco.mjtObj.mjOBJ_XBODY, self.leg_bodies[b])

    def edit_masses(self, model: mujoco.MjModel, scales: tuple[float, ...], com_offset: tuple[float, float]) -> None:
        """Scale each body's mass and inertia (by its place among the intact model's ``bodies``) and move
        the torso's centre of mass by ``com_offset`` (m, torso frame), on the compiled model: a model's
        masses may come from densities, which a spec edit of geom masses would miss."""
        for i, name in enumerate(self.bodies):
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            if body >= 0:
                model.body_mass[body] *= scales[i % len(scales)]
                model.body_inertia[body] *= scales[i % len(scales)]
        torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.torso)
        model.body_ipos[torso, :2] += com_offset
        mujoco.mj_setConst(model, mujoco.MjData(model))


# --- loading ------------------------------------------------------------------------------------


def import_robot(model: str | Path | None = None,
                 description: str | Path | RobotDescription | None = None) -> ImportedRobot:
    """A robot from a MuJoCo model file (``model``, else the description's ``[model] file``) and its
    description (a file, a shipped description's name, or a parsed one); checked, with ``notes`` on what
    was adapted (see the module docstring)."""
    if description is None:
        raise ModelError("a robot's model needs its robot description",
                         "give the description: its [[joints]], [servo] and [[legs]] (e.g. hal/descriptions/ant.toml)")
    desc = description if isinstance(description, RobotDescription) else resolve_description(description)
    path = model_path(model, desc)
    spec = load_spec(path)
    _name_everything(spec)
    bodies = tuple(b.name for b in spec.bodies if b.name != spec.worldbody.name)
    torso, free_body = _torso(spec, desc, path)
    notes: list[str] = []
    if free_body is not None:
        notes.append(f"gave {free_body} a free joint: the model's base was fixed to the world")
    _check_joints(spec, desc, path)
    leg_bodies = tuple(_leg_body(spec, leg, path) for leg in desc.legs)
    for leg in desc.legs:
        if not _foot_geoms(spec, leg.foot):
            raise ModelError(f"leg {leg.name}'s foot {leg.foot!r} is neither a geom nor a body with geoms in {path}",
                             "name the geom (or body) of that leg that touches the floor in [[legs]] foot")
    notes += _adapt(spec, desc, torso, free_body, 0.0, 1.0, None)
    compiled = _compile(spec, path)
    low, high = _robot_box(compiled)
    lift = max(0.0, _CLEARANCE - (low[2] - _floor_height(compiled)))
    if lift > 0:
        notes.append(f"raised the robot {lift:.3f} m: the model starts below its floor")
    size = float(np.max(high - low))
    body_legs = _body_legs(compiled, spec, desc)
    return ImportedRobot(path=str(path), description=desc, torso=torso, free_body=free_body, lift=lift,
                         extent=size, bodies=bodies, leg_bodies=leg_bodies, body_legs=body_legs,
                         feet=tuple(tuple(g.name for g in _foot_geoms(spec, leg.foot)) for leg in desc.legs),
                         geoms=tuple(g.name for g in spec.geoms), notes=tuple(notes))


def model_path(model: str | Path | None, description: RobotDescription) -> Path:
    """The model file: ``model``, else the description's ``[model] file`` (relative to the description);
    ``PACKAGE:path`` is a file inside an installed package (``gymnasium:envs/mujoco/assets/ant.xml``)."""
    text = str(model) if model is not None else (description.model.file if description.model else None)
    if not text:
        raise ModelError(f"{description.source} names no MuJoCo model",
                         "give --model FILE, or [model] file = \"robot.xml\" in the description")
    package, sep, inside = text.partition(":")
    if sep and package.isidentifier() and not Path(text).exists():
        found = importlib.util.find_spec(package) if package else None
        if found is None or not found.submodule_search_locations:
            raise ModelError(f"the package {package} of model {text} is not installed",
                             f"pip install {package}, or give the model file's path")
        path = Path(list(found.submodule_search_locations)[0]) / inside
    else:
        path = Path(text)
        if model is None and not path.is_absolute():
            path = Path(description.source).parent / path
    if not path.is_file():
        raise ModelError(f"model file {path} does not exist", "give the path of an MJCF .xml or a .urdf file")
    if path.suffix.lower() not in SUFFIXES:
        raise ModelError(f"model file {path} is not MJCF or URDF", f"give a file ending in {', '.join(SUFFIXES)}")
    return path


def load_spec(path: Path) -> mujoco.MjSpec:
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # MuJoCo's parser raises ValueError, its compiler more
        raise ModelError(f"MuJoCo cannot read {path}: {str(exc).strip().splitlines()[0]}",
                         "fix the model file (MuJoCo's own tools load it with the same message)") from None


def _compile(spec: mujoco.MjSpec, path: Path) -> mujoco.MjModel:
    """The compiled model of a copy of ``spec`` (compiling a URDF's fuses static bodies in the spec itself)."""
    try:
        return spec.copy().compile()
    except Exception as exc:
        raise ModelError(f"MuJoCo cannot compile {path}: {str(exc).strip().splitlines()[0]}",
                         "fix the model file (MuJoCo's own tools load it with the same message)") from None


def nominal_servo(config: ServoConfig, joint: mujoco.MjsJoint, name: str) -> Servo:
    """The description's servo as a ``sim.servo.Servo`` (its P gain back-computed from kp), with the model
    joint's damping as back-EMF and its armature where the description leaves them out."""
    speed = config.speed
    if speed is None:
        speed = config.torque / joint.damping[0] if joint.damping[0] > 0 else math.inf
    p_gain = config.kp * PWM_FULL * P_GAIN_UNIT * 2 * math.pi / (TICKS_PER_TURN * config.torque)
    armature = config.armature if config.armature is not None else float(joint.armature)
    return Servo(name, stall_torque=config.torque, no_load_speed=speed, p_gain=p_gain, armature=armature,
                 datasheet_backlash=config.backlash)


# --- the adaptation -------------------------------------------------------------------------------


def _name_everything(spec: mujoco.MjSpec) -> None:
    """Names for unnamed bodies and geoms (URDF visuals, MJCF leaves), so that pairs, sensors, damage and
    the reality gap's draws can address them; the same names every time a file is read."""
    for kind, items in (("body", spec.bodies), ("geom", spec.geoms)):
        taken = {item.name for item in items if item.name}
        for k, item in enumerate(items):
            if not item.name:
                name = f"{kind}{k}"
                while name in taken:
                    name += "_"
                item.name = name
                taken.add(name)


def _angle(spec: mujoco.MjSpec) -> float:
    """Spec angle units per radian."""
    return 180 / math.pi if spec.compiler.degree else 1.0


def _torso(spec: mujoco.MjSpec, desc: RobotDescription, path: Path) -> tuple[str, str | None]:
    """The torso (the body with the free joint) and, when the model's base is fixed, the body to free."""
    wanted = desc.model.torso if desc.model else None
    free = [j.parent.name for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_FREE]
    if wanted is not None:
        body = spec.body(wanted)
        if body is None:
            raise ModelError(f"the torso {wanted!r} of {desc.source} is not a body of {path}",
                             "name the body that carries the legs in [model] torso")
        if wanted in free:
            return wanted, None
        if body.parent.name != spec.worldbody.name:
            raise ModelError(f"the torso {wanted!r} has no free joint and is not the model's base in {path}",
                             "name the body with the free joint in [model] torso")
        return wanted, wanted
    if free:
        return free[0], None
    bases = [b for b in spec.worldbody.bodies]
    if not bases:
        raise ModelError(f"{path} has no body", "give a model of a robot")
    return bases[0].name, bases[0].name


def _check_joints(spec: mujoco.MjSpec, desc: RobotDescription, path: Path) -> None:
    names = [j.name for j in spec.joints if j.name]
    scale = _angle(spec)
    for joint in desc.joints:
        model_joint = spec.joint(joint.name)
        if model_joint is None:
            close = difflib.get_close_matches(joint.name, names, n=1, cutoff=0.6)
            raise ModelError(f"joint {joint.name} of {desc.source} is not in the model {path}",
                             f"did you mean {close[0]!r}?" if close else f"the model's joints: {', '.join(names)}")
        if model_joint.type not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            raise ModelError(f"joint {joint.name} of {path} is not a hinge or a slider",
                             "describe only the model's one-degree-of-freedom joints")
        if not _limited(spec, model_joint):
            continue
        low, high = (float(v) / (scale if model_joint.type == mujoco.mjtJoint.mjJNT_HINGE else 1.0)
                     for v in model_joint.range)
        ends = sorted(float(joint.to_servo(v)) for v in joint.limits)
        if ends[0] < low - 1e-6 or ends[1] > high + 1e-6:
            raise ModelError(f"joint {joint.name}: limits {list(joint.limits)} reach [{ends[0]:.4f}, {ends[1]:.4f}] in "
                             f"the model, outside its range [{low:.4f}, {high:.4f}] rad",
                             "narrow the limits, or set the joint's offset (the model angle of its zero)")


def _limited(spec: mujoco.MjSpec, joint: mujoco.MjsJoint) -> bool:
    if joint.limited == mujoco.mjtLimited.mjLIMITED_AUTO:
        return bool(spec.compiler.autolimits) and joint.range[0] < joint.range[1]
    return joint.limited == mujoco.mjtLimited.mjLIMITED_TRUE


def _leg_body(spec: mujoco.MjSpec, leg: LegConfig, path: Path) -> str:
    """The limb's root: ``[[legs]] body``, else the body of the leg's first joint."""
    if leg.body is None:
        return spec.joint(leg.joints[0]).parent.name
    if spec.body(leg.body) is None:
        raise ModelError(f"leg {leg.name}'s body {leg.body!r} is not a body of {path}",
                         "name the limb's root body in [[legs]] body, or leave it out")
    return leg.body


def _foot_geoms(spec: mujoco.MjSpec, foot: str) -> list[mujoco.MjsGeom]:
    geom = spec.geom(foot)
    if geom is not None:
        return [geom]
    body = spec.body(foot)
    return list(body.geoms) if body is not None else []


def _adapt(spec: mujoco.MjSpec, desc: RobotDescription, torso: str, free_body: str | None, lift: float,
           extent: float, servo_of: Callable[[int, Servo], Servo] | None) -> list[str]:
    """Edit a freshly read (and named) model into the robot the HAL drives (see the module docstring);
    returns what it changed, for people to read."""
    notes: list[str] = []
    for key in list(spec.keys):  # sized for the intact model; episodes start from the settled state
        spec.delete(key)
    if free_body is not None:
        spec.body(free_body).add_freejoint(name=f"{free_body}_free")
    spec.body(torso).pos = [spec.body(torso).pos[0], spec.body(torso).pos[1], spec.body(torso).pos[2] + lift]
    notes += _floor(spec, desc, extent)
    notes += _servos(spec, desc, servo_of)
    _cameras(spec, extent)
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, _OFFSCREEN[0])
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, _OFFSCREEN[1])
    return notes


def _floor(spec: mujoco.MjSpec, desc: RobotDescription, extent: float) -> list[str]:
    wanted = desc.model.floor if desc.model else None
    if wanted is not None:
        floor = spec.geom(wanted)
        if floor is None:
            raise ModelError(f"the floor {wanted!r} of {desc.source} is not a geom of the model",
                             "name the floor's geom in [model] floor, or leave it out")
    else:
        planes = [g for g in spec.worldbody.geoms if g.type == mujoco.mjtGeom.mjGEOM_PLANE]
        floor = next((g for g in planes if g.name == FLOOR), planes[0] if planes else None)
    if floor is None:
        size = max(20.0, 20 * extent)
        spec.worldbody.add_geom(name=FLOOR, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[size, size, 0.1],
                                rgba=[0.5, 0.55, 0.6, 1])
        spec.worldbody.add_light(pos=[0, 0, 4 * max(extent, 1.0)], dir=[0, 0, -1],
                                 type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, castshadow=False)
        return ["added a floor: the model has none"]
    floor.name = FLOOR
    return []


def _servos(spec: mujoco.MjSpec, desc: RobotDescription, servo_of: Callable[[int, Servo], Servo] | None) -> list[str]:
    """A calibrated position servo per described joint, named after it (see the module docstring)."""
    by_joint: dict[str, list[mujoco.MjsActuator]] = {}
    for act in spec.actuators:
        if act.trntype == mujoco.mjtTrn.mjTRN_JOINT:
            by_joint.setdefault(act.target, []).append(act)
    replaced: dict[str, list[str]] = {}
    for i, joint in enumerate(desc.joints):
        acts = by_joint.get(joint.name, [])
        if desc.servo is not None:
            for act in acts:
                replaced.setdefault(_actuator_kind(act), []).append(joint.name)
                spec.delete(act)
            servo = nominal_servo(desc.servo, spec.joint(joint.name), joint.name)
            if servo_of is not None:
                servo = servo_of(i, servo)
            act = spec.add_actuator(name=joint.name, target=joint.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            servo.configure(spec, joint.name)
            play = spec.joint(backlash_joint(joint.name))
            if play is not None:  # Servo writes radians
                play.range = [v * _angle(spec) for v in play.range]
        else:
            kept = [a for a in acts if _actuator_kind(a) == "position"]
            if not kept:
                found = f"a {_actuator_kind(acts[0])} actuator" if acts else "no actuator"
                raise ModelError(f"joint {joint.name} has {found} in the model and the description no [servo]",
                                 "add a [servo] table (kp, torque) so that every joint gets a position servo")
            act = kept[0]
            for other in acts:
                if other is not act:
                    spec.delete(other)
            act.name = joint.name
        kp = -act.biasprm[1]
        act.gainprm[0] = kp * joint.sign
        act.biasprm[0] = kp * joint.offset
        act.ctrlrange = list(joint.limits)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    return [f"replaced the {kind} actuators of {', '.join(joints)} by the description's position servos"
            for kind, joints in replaced.items()]


def _actuator_kind(act: mujoco.MjsActuator) -> str:
    """``position`` for a position servo on a joint (``kp (ctrl - q)``, gear 1), else what drives it."""
    if act.gaintype == mujoco.mjtGain.mjGAIN_FIXED and act.biastype == mujoco.mjtBias.mjBIAS_AFFINE:
        if act.gainprm[0] > 0 and act.biasprm[1] == -act.gainprm[0] and act.gear[0] == 1:
            return "position"
        return "affine"
    if act.biastype == mujoco.mjtBias.mjBIAS_NONE and act.gaintype == mujoco.mjtGain.mjGAIN_FIXED:
        return "motor"
    return "general"


def _cameras(spec: mujoco.MjSpec, extent: float) -> None:
    """A camera following the robot from behind and one above its start, as the shipped robots have."""
    scale = max(extent, 0.2)
    if spec.camera(TRACKING_CAMERA) is None:
        spec.worldbody.add_camera(name=TRACKING_CAMERA, pos=[-1.2 * scale, -1.8 * scale, 1.4 * scale],
                                  xyaxes=[0.83, -0.55, 0, 0.3, 0.45, 0.84],
                                  mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM)
    if spec.camera(OVERHEAD_CAMERA) is None:
        spec.worldbody.add_camera(name=OVERHEAD_CAMERA, pos=[0, 0, 3 * scale], xyaxes=[0, -1, 0, 1, 0, 0], fovy=60)


def _robot_box(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """The world-aligned box (low, high corners) around the robot's geoms (their bounding boxes) at qpos0."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    robot = np.flatnonzero(model.geom_bodyid > 0)
    if robot.size == 0:
        return np.zeros(3), np.zeros(3)
    rot = data.geom_xmat[robot].reshape(-1, 3, 3)
    centre = data.geom_xpos[robot] + np.einsum("nij,nj->ni", rot, model.geom_aabb[robot, :3])
    half = np.einsum("nij,nj->ni", np.abs(rot), model.geom_aabb[robot, 3:])
    return (centre - half).min(axis=0), (centre + half).max(axis=0)


def _floor_height(model: mujoco.MjModel) -> float:
    return float(model.geom_pos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR), 2])


def _body_legs(model: mujoco.MjModel, spec: mujoco.MjSpec, desc: RobotDescription) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """Each body's legs: those whose foot lies in its subtree."""
    carried: dict[int, set[int]] = {}
    for leg_index, leg in enumerate(desc.legs):
        for geom in _foot_geoms(spec, leg.foot):
            body = int(model.geom_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, geom.name)])
            while body > 0:
                carried.setdefault(body, set()).add(leg_index)
                body = int(model.body_parentid[body])
    return tuple((model.body(b).name, tuple(sorted(legs))) for b, legs in sorted(carried.items()))
