"""MuJoCo model of the 18-DOF hexapod (spec 1.1), built with ``MjSpec`` so damage can edit it.

Dimensions and masses are those of the ODE model of the original experiments (``hexapod.cc`` in the
resibots ITE code): body 0.24 m long (x) x 0.20 m wide (y) x 0.04 m; per leg a coxa 0.06 m / 0.020 kg,
a femur 0.085 m / 0.184 kg (it carries the knee and ankle servos) and a tibia 0.095 m / 0.040 kg, from
the ankle axis to the tip of the foot. That code computes the body's mass as 1.6 kg less the battery
(0.292 kg) and the on-board computer (0.277 kg), 1.031 kg: the "1.6 kg" quoted with it is the body with
its electronics, not the whole robot, and the model weighs what the original simulation weighed,
1.031 + 6 x 0.244 = 2.495 kg. Legs are numbered as in ``hal.layouts``; the front and rear legs are
mounted at the body's corners, splayed 30 degrees outwards.

Joint axes (and hence what the controllers' signs mean): hips turn about +z (on the left a positive
hip angle moves the foot backwards, on the right forwards); knee and ankle turn about the leg's +y,
so a positive knee angle presses the foot down and the ankle's opposite command keeps the tibia
vertical. At zero the femur is horizontal and the tibia vertical.

Servos are MX-28s (``sim.servo.MX28``: the datasheet's P gain, stall torque and torque-speed curve).
The hips' mechanical stops are +-pi/2, as in the robot's URDF (``pexod.urdf`` in the resibots
hexapod_common code) and in the ODE model's servo limits; the controllers and the robot description
command them within +-pi/8 (spec 1.1), where the legs stay apart, so legs meet only when something
pushes a hip further (a limp leg dragged along, a fall) or a command bypasses the description. Knees
and ankles stop at their commanded +-pi/4, as in the URDF.

Contacts are explicit pairs, the model's only ones. A leg touches the floor with its foot alone, a
sphere at the tip of the tibia, whose contact sensor gives the duty factors (spec 3.1); the body
touches the floor too. Every leg collides, segment by segment, with the other legs of its side (a leg
can pass over or under the one beside it when their knees differ) and, at the front and the rear, with
the leg across; a front leg cannot reach the middle leg of the other side, nor a middle leg the other
side's legs. The middle legs also collide with the body's sides, the only part of it a leg can reach.
Leg-leg and leg-body contacts are frictionless. A contact sensor per pair of legs says when they
collide; these and the body's floor sensor feed the validity rule of spec 3.1
(``sim.descriptors.alive``). ``tests/sim/test_contacts.py`` checks that the pairs left out never meet.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from hal.layouts import HEXAPOD_JOINTS, HEXAPOD_LEGS
from sim.markers import HEXAPOD_MARKER_ID, add_marker_material
from sim.servo import MX28

BODY_HALF_SIZE = (0.12, 0.10, 0.02)
BODY_MASS = 1.6 - 0.292 - 0.277  # the ODE model: the body with its electronics, less battery and computer
COXA_LENGTH, FEMUR_LENGTH, TIBIA_LENGTH = 0.06, 0.085, 0.095
COXA_MASS, FEMUR_MASS, TIBIA_MASS = 0.020, 0.184, 0.040
SEGMENT_RADIUS = 0.012
TIBIA_RADIUS = 0.01
FOOT_RADIUS = 0.012  # no thinner than the segments: the lowest point of a leg whose tibia points down
HIP_RANGE = math.pi / 8  # commanded ranges (spec 1.1)
LEG_RANGE = math.pi / 4
HIP_STOP = math.pi / 2
SPLAY = math.radians(30)

SERVO = MX28
FLOOR_FRICTION = 1.0
# Hip height at rest: the tibia reaches the tip of the foot, so the robot starts just above the floor.
START_HEIGHT = TIBIA_LENGTH + 0.005
# Legs that can meet (see the module docstring), and the legs that can reach the body.
LEG_PAIRS = ((0, 1), (1, 2), (0, 2), (3, 4), (4, 5), (3, 5), (0, 5), (2, 3))
LEGS_REACHING_BODY = (1, 4)


def leg_mount(leg: int) -> tuple[float, float, float]:
    """(x, y, yaw) of leg ``leg``'s hip on the body; yaw is the direction the leg points at rest."""
    side = 1.0 if leg < 3 else -1.0  # legs 0-2 on the left (+y), 3-5 on the right
    row = (0, 1, 2, 2, 1, 0)[leg]  # 0 front, 1 middle, 2 rear
    x = (BODY_HALF_SIZE[0], 0.0, -BODY_HALF_SIZE[0])[row]
    splay = (SPLAY, 0.0, -SPLAY)[row]  # front legs turned forwards, rear legs backwards
    return x, side * BODY_HALF_SIZE[1], side * (math.pi / 2 - splay)


def body_name(leg: int, segment: str) -> str:
    return f"leg{leg}_{segment}"


def segment_geom(leg: int, segment: str) -> str:
    return f"leg{leg}_{segment}_geom"


def tibia_geom(leg: int) -> str:
    return segment_geom(leg, "tibia")


def foot_geom(leg: int) -> str:
    return f"leg{leg}_foot"


def leg_geoms(leg: int) -> tuple[str, ...]:
    """Every geom of leg ``leg``, from the hip out."""
    return tuple(segment_geom(leg, s) for s in ("coxa", "femur", "tibia")) + (foot_geom(leg),)


def leg_contact_sensor(a: int, b: int) -> str:
    return f"contact_legs{a}{b}"


TORSO = "torso"
TORSO_GEOM = "torso_geom"
FLOOR = "floor"
TRACKING_CAMERA = "track"
OVERHEAD_CAMERA = "overhead"


def hexapod_spec() -> mujoco.MjSpec:
    """The intact robot's bodies, joints and actuators (contacts and sensors come after damage)."""
    spec = mujoco.MjSpec()
    spec.modelname = "hexapod"
    spec.compiler.autolimits = True
    spec.compiler.degree = False
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720
    _add_environment(spec)
    torso = spec.worldbody.add_body(name=TORSO, pos=[0, 0, START_HEIGHT])
    torso.add_freejoint(name="root")
    torso.add_geom(name=TORSO_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(BODY_HALF_SIZE),
                   mass=BODY_MASS, contype=0, conaffinity=0, rgba=[0.25, 0.3, 0.4, 1])
    marker = add_marker_material(spec, "hexapod_marker", HEXAPOD_MARKER_ID)
    torso.add_geom(name="marker", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.06, 0.06, 0.0005],
                   pos=[0, 0, BODY_HALF_SIZE[2] + 0.0005], material=marker, mass=0, contype=0,
                   conaffinity=0, group=1)
    torso.add_site(name="imu", pos=[0, 0, 0])
    torso.add_camera(name="onboard", pos=[BODY_HALF_SIZE[0], 0, 0.03], xyaxes=[0, -1, 0, 0, 0, 1])
    for leg in range(HEXAPOD_LEGS):
        _add_leg(spec, torso, leg)
    return spec


def _add_environment(spec: mujoco.MjSpec) -> None:
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                     rgb1=[0.55, 0.6, 0.65], rgb2=[0.45, 0.5, 0.55])
    grid = spec.add_material(name="grid", texrepeat=[10, 10], texuniform=True)
    grid.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    spec.worldbody.add_geom(name=FLOOR, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[20, 20, 0.1],
                            material="grid", friction=[FLOOR_FRICTION, 0.005, 0.0001], contype=0,
                            conaffinity=0)
    spec.worldbody.add_light(pos=[0, 0, 3], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                             castshadow=False)
    spec.worldbody.add_camera(name=OVERHEAD_CAMERA, pos=[0.6, 0, 1.4], xyaxes=[0, -1, 0, 1, 0, 0], fovy=60)
    spec.worldbody.add_camera(name=TRACKING_CAMERA, pos=[-0.6, -0.9, 0.7], xyaxes=[0.83, -0.55, 0, 0.3, 0.45, 0.84],
                              mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM)


def _add_leg(spec: mujoco.MjSpec, torso: mujoco.MjsBody, leg: int) -> None:
    x, y, yaw = leg_mount(leg)
    names = HEXAPOD_JOINTS[3 * leg: 3 * leg + 3]
    quat = [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
    coxa = torso.add_body(name=body_name(leg, "coxa"), pos=[x, y, 0], quat=quat)
    SERVO.add(spec, coxa, names[0], [0, 0, 1], HIP_STOP)
    coxa.add_geom(name=segment_geom(leg, "coxa"), type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                  fromto=[0, 0, 0, COXA_LENGTH, 0, 0], size=[SEGMENT_RADIUS, 0, 0], mass=COXA_MASS, contype=0,
                  conaffinity=0, rgba=[0.6, 0.6, 0.6, 1])
    femur = coxa.add_body(name=body_name(leg, "femur"), pos=[COXA_LENGTH, 0, 0])
    SERVO.add(spec, femur, names[1], [0, 1, 0], LEG_RANGE)
    femur.add_geom(name=segment_geom(leg, "femur"), type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                   fromto=[0, 0, 0, FEMUR_LENGTH, 0, 0], size=[SEGMENT_RADIUS, 0, 0], mass=FEMUR_MASS, contype=0,
                   conaffinity=0, rgba=[0.2, 0.2, 0.2, 1])
    tibia = femur.add_body(name=body_name(leg, "tibia"), pos=[FEMUR_LENGTH, 0, 0])
    SERVO.add(spec, tibia, names[2], [0, 1, 0], LEG_RANGE)
    tibia.add_geom(name=tibia_geom(leg), type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[TIBIA_RADIUS, 0, 0],
                   mass=TIBIA_MASS, contype=0, conaffinity=0, rgba=[0.8, 0.5, 0.2, 1])
    tibia.add_geom(name=foot_geom(leg), type=mujoco.mjtGeom.mjGEOM_SPHERE, mass=0, contype=0, conaffinity=0,
                   friction=[FLOOR_FRICTION, 0.005, 0.0001], rgba=[0.15, 0.15, 0.15, 1])
    shape_tibia(spec, leg)


def shape_tibia(spec: mujoco.MjSpec, leg: int, length: float = TIBIA_LENGTH,
                foot_radius: float = FOOT_RADIUS) -> None:
    """Make leg ``leg``'s tibia reach ``length`` below the ankle axis, to the tip of a foot of ``foot_radius``
    (the intact leg by default; damage shortens it or caps it)."""
    centre = -(length - foot_radius)
    spec.geom(tibia_geom(leg)).fromto = [0, 0, 0, 0, 0, centre]
    foot = spec.geom(foot_geom(leg))
    foot.pos = [0, 0, centre]
    foot.size = [foot_radius, 0, 0]


def present_legs(spec: mujoco.MjSpec) -> list[int]:
    """Legs whose tibia still exists in ``spec`` (damage may have removed some)."""
    return [leg for leg in range(HEXAPOD_LEGS) if spec.body(body_name(leg, "tibia")) is not None]


def add_contacts_and_sensors(spec: mujoco.MjSpec, friction_scale: float = 1.0) -> None:
    """The contact pairs of the remaining legs and body (see the module docstring) and their sensors.

    A foot's sliding friction on the floor is the lower of the floor's and the foot's (a taped foot
    slips), times ``friction_scale`` (the reality gap's floor). Sensor layout (``sensordata``): one
    "found" flag per remaining foot in leg order, the body's on the floor, then one per pair of legs
    in ``LEG_PAIRS`` order.
    """
    legs = present_legs(spec)
    for leg in legs:
        mu = min(FLOOR_FRICTION, spec.geom(foot_geom(leg)).friction[0]) * friction_scale
        spec.add_pair(name=f"floor_leg{leg}", geomname1=FLOOR, geomname2=foot_geom(leg), condim=3,
                      friction=[mu, mu, 0.005, 0.0001, 0.0001])
        _contact_sensor(spec, f"contact_leg{leg}", mujoco.mjtObj.mjOBJ_GEOM, foot_geom(leg),
                        mujoco.mjtObj.mjOBJ_GEOM, FLOOR)
    mu = FLOOR_FRICTION * friction_scale
    spec.add_pair(name="floor_torso", geomname1=FLOOR, geomname2=TORSO_GEOM, condim=3,
                  friction=[mu, mu, 0.005, 0.0001, 0.0001])
    _contact_sensor(spec, "contact_torso", mujoco.mjtObj.mjOBJ_GEOM, TORSO_GEOM, mujoco.mjtObj.mjOBJ_GEOM, FLOOR)
    for a, b in LEG_PAIRS:
        if a not in legs or b not in legs:
            continue
        for ga in leg_geoms(a):
            for gb in leg_geoms(b):
                spec.add_pair(geomname1=ga, geomname2=gb, condim=1)
        _contact_sensor(spec, leg_contact_sensor(a, b), mujoco.mjtObj.mjOBJ_XBODY, body_name(a, "coxa"),
                        mujoco.mjtObj.mjOBJ_XBODY, body_name(b, "coxa"))
    for leg in LEGS_REACHING_BODY:
        if leg in legs:
            for geom in leg_geoms(leg)[1:]:  # the coxa is mounted on the body
                spec.add_pair(geomname1=geom, geomname2=TORSO_GEOM, condim=1)


def leg_contact_sensors(model: mujoco.MjModel) -> np.ndarray:
    """``sensordata`` addresses of the sensors that fire when two legs touch (those of the remaining legs)."""
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, leg_contact_sensor(a, b)) for a, b in LEG_PAIRS]
    return np.array([model.sensor_adr[i] for i in ids if i >= 0], dtype=int)


def _contact_sensor(spec: mujoco.MjSpec, name: str, objtype: mujoco.mjtObj, objname: str, reftype: mujoco.mjtObj,
                    refname: str) -> None:
    """A contact sensor (objtype mjOBJ_XBODY: a body's subtree) reading the number of contacts found."""
    sensor = spec.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=objtype, objname=objname,
                             reftype=reftype, refname=refname)
    sensor.intprm[0] = 1  # data = "found": the number of matching contacts
    sensor.intprm[1] = 0
    sensor.intprm[2] = 1
