"""One compiled robot: the MjModel with damage and reality gap applied, its settled start state,
and the index maps that the HAL backend and the batched simulator share (so both run one physics)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import mujoco
import numpy as np

from hal.layouts import ARM_JOINTS, HEXAPOD_JOINTS, HEXAPOD_LEGS
from sim import arm, hexapod
from sim.damage import MODEL, Damage, DamageLike, as_conditions, describe, missing_legs, parse_model
from sim.descriptors import FLY_AWAY_HEIGHT
from sim.imported import TORSO_SENSOR, ImportedRobot, foot_sensor, leg_pair_sensor
from sim.physics import FAST, PhysicsSettings
from sim.reality_gap import CommandDelays, GapLike, RealityGap, as_gap
from sim.servo import backlash_joint

ROBOTS = ("hexapod", "arm")
SETTLE_TIME = {"hexapod": 0.5, "arm": 2.0}  # s at zero targets before an episode starts
_BUILD_VERSION = "2"  # bump when the model builders change what they build

RobotLike = str | ImportedRobot
"""A shipped robot by name, or one imported from its own model (``sim.import_robot``)."""


@dataclass
class SimModel:
    """A compiled robot and everything needed to index into its MuJoCo arrays."""

    robot: str
    model: mujoco.MjModel
    damage: tuple[Damage, ...]
    gap: RealityGap | None
    physics: PhysicsSettings
    joint_names: tuple[str, ...]  # every joint of the robot's layout, present or not
    present: np.ndarray  # (n_joints,) bool
    qpos_adr: np.ndarray  # (n_joints,) int, -1 where missing
    dof_adr: np.ndarray
    actuator_id: np.ndarray
    backlash_qpos_adr: np.ndarray  # -1 where no backlash joint
    backlash_dof_adr: np.ndarray
    reading_offset: np.ndarray  # (n_joints,) rad: reading = physical angle - offset
    latency_steps: int
    foot_sensor_adr: np.ndarray  # (legs,) int, -1 for a missing leg (6 on the hexapod and the arm)
    torso_sensor_adr: int
    init_state: np.ndarray  # mjSTATE_FULLPHYSICS after settling, time 0
    init_warmstart: np.ndarray
    model_hash: str
    leg_sensor_adr: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # legs touching each other
    root_qpos_adr: int = -1  # the free joint's qpos (the body's position, then its quaternion); -1: fixed base
    reading_sign: np.ndarray | None = None  # (n_joints,): reading = sign * (physical angle - offset)
    fly_away_height: float = FLY_AWAY_HEIGHT  # m: the body above this has left the ground (spec 3.1)
    source: ImportedRobot | None = None  # the imported robot's recipe (None: a shipped robot)

    def __post_init__(self) -> None:
        if self.reading_sign is None:
            self.reading_sign = np.ones(len(self.joint_names))

    @property
    def legged(self) -> bool:
        """A robot that walks: a free-floating body and feet (the hexapod, an imported legged robot)."""
        return self.root_qpos_adr >= 0 and (self.robot == "hexapod" or bool(self.source and self.source.legs))

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def missing_legs(self) -> tuple[int, ...]:
        """Legs the damage removed (an imported robot's: those whose foot is gone)."""
        if self.source is not None:
            return tuple(int(leg) for leg in np.flatnonzero(self.foot_sensor_adr < 0))
        return missing_legs(self.damage)

    @property
    def damage_name(self) -> str:
        return describe(self.damage)

    def command_delays(self) -> CommandDelays:
        """A fresh stream of bus delays (one per robot reset or batched episode)."""
        if self.gap is None:
            return CommandDelays(self.timestep)
        return self.gap.command_delays(self.timestep)


def build(robot: RobotLike = "hexapod", damage: DamageLike = None, reality_gap: GapLike = None,
          physics: PhysicsSettings | None = None) -> SimModel:
    """Build, damage, perturb, compile and settle a robot model: a shipped one by name, or an imported one
    (``sim.import_robot``). ``reality_gap`` (a seed, ``"SEED:SEVERITY"`` or a ``RealityGap``) makes it the
    "real robot", at the gap's physics unless ``physics`` says otherwise; without one the physics defaults
    to ``FAST``."""
    if isinstance(robot, ImportedRobot):
        return _build_imported(robot, damage, reality_gap, physics)
    if robot not in ROBOTS:
        raise ValueError(f"robot must be one of {', '.join(ROBOTS)} or a sim.import_robot(...), got {robot!r}")
    conditions = as_conditions(damage, robot)
    gap = as_gap(reality_gap)
    physics = physics if physics is not None else (gap.physics if gap else FAST)
    if robot == "hexapod":
        spec = hexapod.hexapod_spec()
        joints, servo, torso = HEXAPOD_JOINTS, hexapod.SERVO, hexapod.TORSO
        bodies = (hexapod.TORSO,) + tuple(
            hexapod.body_name(leg, seg) for leg in range(HEXAPOD_LEGS) for seg in ("coxa", "femur", "tibia"))
    else:
        spec = arm.arm_spec()
        joints, servo, torso = ARM_JOINTS, arm.SERVO, None
        bodies = tuple(arm.link_body(i) for i in range(len(ARM_JOINTS)))
    if gap is not None:  # servos first: damage (an unpowered leg, an offset horn) edits the varied ones
        gap.edit_servos(spec, joints, servo)
    for condition in conditions:
        condition.edit_spec(spec)
    if gap is not None:
        gap.edit_bodies(spec, bodies, torso)
    if robot == "hexapod":
        hexapod.add_contacts_and_sensors(spec, gap.friction_scale if gap else 1.0)
        if gap is not None:
            gap.edit_floor(spec, hexapod.FLOOR)
    model = _compile(spec, physics)
    if robot == "hexapod":
        sensors = _Sensors([f"contact_leg{leg}" for leg in range(HEXAPOD_LEGS)], "contact_torso",
                           hexapod.leg_contact_sensors(model), root=0)
    else:
        sensors = _Sensors([], None, np.zeros(0, int))
    return _index(robot, model, conditions, gap, physics, joints, sensors, SETTLE_TIME[robot])


def _build_imported(robot: ImportedRobot, damage: DamageLike, reality_gap: GapLike,
                    physics: PhysicsSettings | None) -> SimModel:
    """The shipped robots' sequence on an imported model: servos (varied by the gap), damage, contacts and
    sensors, the floor, physics; masses after compiling (``ImportedRobot.edit_masses``)."""
    conditions = parse_model(damage, robot) if isinstance(damage, str) else as_conditions(damage, MODEL)
    gap = as_gap(reality_gap)
    physics = physics if physics is not None else (gap.physics if gap else FAST)
    varied = None if gap is None else (lambda i, nominal: gap.servo(i % len(gap.servo_gain), nominal))
    spec = robot.spec(varied)
    for condition in conditions:
        condition.edit_spec(spec)
    robot.add_contacts_and_sensors(spec, gap.friction_scale if gap else 1.0)
    if gap is not None:
        gap.edit_floor(spec, hexapod.FLOOR)
    model = _compile(spec, physics)
    if gap is not None:
        robot.edit_masses(model, gap.mass_scales, gap.com_offset)
    legs = range(len(robot.legs))
    pairs = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, leg_pair_sensor(a, b))
             for a in legs for b in legs if a < b]
    root = model.jnt_qposadr[model.body_jntadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.torso)]]
    sensors = _Sensors([foot_sensor(leg) for leg in legs], TORSO_SENSOR,
                       np.array([model.sensor_adr[i] for i in pairs if i >= 0], dtype=int), root=int(root))
    joints = robot.joint_names
    signs = np.array([float(j.sign) for j in robot.description.joints])
    offsets = np.array([j.offset for j in robot.description.joints])
    sim = _index(robot.kind, model, conditions, gap, physics, joints, sensors, robot.settle, signs, offsets,
                 robot)
    sim.fly_away_height = float(sim.init_state[1 + sim.root_qpos_adr + 2]) + FLY_AWAY_HEIGHT
    return sim


def _compile(spec: mujoco.MjSpec, physics: PhysicsSettings) -> mujoco.MjModel:
    physics.apply(spec)
    # A diverging episode must stay visibly diverged (NaN) instead of silently restarting.
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    return spec.compile()


@dataclass
class _Sensors:
    """The contact sensors the descriptors read, by name, and the free joint's qpos address."""

    feet: list[str]
    torso: str | None
    legs: np.ndarray  # sensordata addresses of the legs-touching sensors
    root: int = -1


def _index(robot: str, model: mujoco.MjModel, conditions: tuple[Damage, ...], gap: RealityGap | None,
           physics: PhysicsSettings, joints: tuple[str, ...], sensors: _Sensors, settle: float,
           signs: np.ndarray | None = None, calibration: np.ndarray | None = None,
           source: ImportedRobot | None = None) -> SimModel:
    n = len(joints)
    qpos_adr = np.full(n, -1)
    dof_adr = np.full(n, -1)
    act_id = np.full(n, -1)
    bq = np.full(n, -1)
    bd = np.full(n, -1)
    for i, name in enumerate(joints):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            continue
        qpos_adr[i], dof_adr[i] = model.jnt_qposadr[jid], model.jnt_dofadr[jid]
        act_id[i] = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, backlash_joint(name))
        if bid >= 0:
            bq[i], bd[i] = model.jnt_qposadr[bid], model.jnt_dofadr[bid]
    offsets = np.zeros(n) if calibration is None else np.array(calibration, dtype=float)
    for condition in conditions:
        for name, value in condition.reading_offsets().items():
            offsets[joints.index(name)] += value
    foot = np.full(max(len(sensors.feet), HEXAPOD_LEGS if source is None else 0), -1)
    for leg, name in enumerate(sensors.feet):
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        if sid >= 0:
            foot[leg] = model.sensor_adr[sid]
    torso = -1
    if sensors.torso is not None:
        torso = int(model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, sensors.torso)])
    latency = gap.latency_steps(model.opt.timestep) if gap else 0
    state, warm = _settle(model, settle)
    return SimModel(
        robot=robot, model=model, damage=conditions, gap=gap, physics=physics, joint_names=joints,
        present=qpos_adr >= 0, qpos_adr=qpos_adr, dof_adr=dof_adr, actuator_id=act_id, backlash_qpos_adr=bq,
        backlash_dof_adr=bd, reading_offset=offsets, latency_steps=latency, foot_sensor_adr=foot,
        torso_sensor_adr=torso, init_state=state, init_warmstart=warm,
        model_hash=_hash(model, robot, conditions, gap),
        leg_sensor_adr=np.asarray(sensors.legs, dtype=int), root_qpos_adr=sensors.root, reading_sign=signs,
        source=source,
    )


def _settle(model: mujoco.MjModel, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Let the robot come to rest under zero targets; the result (time reset to 0) starts every episode."""
    data = mujoco.MjData(model)
    for _ in range(int(round(duration / model.opt.timestep))):
        mujoco.mj_step(model, data)
    data.time = 0.0
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    return state, data.qacc_warmstart.copy()


def _hash(model: mujoco.MjModel, robot: str, conditions: tuple[Damage, ...], gap: RealityGap | None) -> str:
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    h = hashlib.sha256(buffer.tobytes())
    h.update(f"{_BUILD_VERSION}|{robot}|{describe(conditions)}|{gap!r}".encode())
    return h.hexdigest()[:12]


def new_data(sim: SimModel) -> mujoco.MjData:
    """An MjData at the settled start state."""
    data = mujoco.MjData(sim.model)
    reset_data(sim, data)
    return data


def reset_data(sim: SimModel, data: mujoco.MjData) -> None:
    mujoco.mj_resetData(sim.model, data)
    mujoco.mj_setState(sim.model, data, sim.init_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    data.qacc_warmstart[:] = sim.init_warmstart


def resting_contacts(sim: SimModel) -> list[str]:
    """What already touches in the settled start state and makes every episode invalid (spec 3.1): a model,
    description or damage whose robot cannot stand."""
    data = new_data(sim)
    mujoco.mj_forward(sim.model, data)
    found = []
    if sim.torso_sensor_adr >= 0 and data.sensordata[sim.torso_sensor_adr] > 0:
        found.append("the torso touches the floor")
    if sim.leg_sensor_adr.size and (data.sensordata[sim.leg_sensor_adr] > 0).any():
        found.append("two legs touch each other")
    return found
