"""MuJoCo model of the 18-DOF hexapod (spec 1.1), built with ``MjSpec`` so damage can edit it.

Dimensions and masses are those of the original ODE model: body 0.24 m long (x) x 0.20 m wide (y)
x 0.04 m, 1.03 kg; per leg a coxa 0.06 m / 0.020 kg, a femur 0.085 m / 0.184 kg (it carries the
servos' mass) and a tibia 0.095 m / 0.040 kg, 2.49 kg in all. Legs are numbered as in
``hal.layouts``; the front and rear legs are mounted splayed 30 degrees outwards so that adjacent
feet can never meet within the joint ranges.

Joint axes (and hence what the controllers' signs mean): hips turn about +z (on the left a positive
hip angle moves the foot backwards, on the right forwards); knee and ankle turn about the leg's +y,
so a positive knee angle presses the foot down and the ankle's opposite command keeps the tibia
vertical. At zero the femur is horizontal and the tibia vertical.

Servos are MX-28s (``sim.servo.MX28``: the datasheet's P gain, stall torque and torque-speed curve).
Only feet (tibias) and the body collide, with the floor, through explicit contact pairs; a contact
sensor per tibia gives the foot contacts of the duty-factor descriptor and one on the body tells when
the body touches the ground.
"""

from __future__ import annotations

import math

import mujoco

from hal.layouts import HEXAPOD_JOINTS, HEXAPOD_LEGS
from sim.markers import HEXAPOD_MARKER_ID, add_marker_material
from sim.servo import MX28

BODY_HALF_SIZE = (0.12, 0.10, 0.02)
BODY_MASS = 1.03
COXA_LENGTH, FEMUR_LENGTH, TIBIA_LENGTH = 0.06, 0.085, 0.095
COXA_MASS, FEMUR_MASS, TIBIA_MASS = 0.020, 0.184, 0.040
SEGMENT_RADIUS = 0.012
FOOT_RADIUS = 0.01
HIP_RANGE = math.pi / 8
LEG_RANGE = math.pi / 4
SPLAY = math.radians(30)

SERVO = MX28
FLOOR_FRICTION = 1.0
# Hip height at rest: tibia plus foot radius, so the robot starts just touching the floor.
START_HEIGHT = TIBIA_LENGTH + FOOT_RADIUS + 0.005


def leg_mount(leg: int) -> tuple[float, float, float]:
    """(x, y, yaw) of leg ``leg``'s hip on the body; yaw is the direction the leg points at rest."""
    side = 1.0 if leg < 3 else -1.0  # legs 0-2 on the left (+y), 3-5 on the right
    row = (0, 1, 2, 2, 1, 0)[leg]  # 0 front, 1 middle, 2 rear
    x = (BODY_HALF_SIZE[0], 0.0, -BODY_HALF_SIZE[0])[row]
    splay = (SPLAY, 0.0, -SPLAY)[row]  # front legs turned forwards, rear legs backwards
    return x, side * BODY_HALF_SIZE[1], side * (math.pi / 2 - splay)


def body_name(leg: int, segment: str) -> str:
    return f"leg{leg}_{segment}"


def tibia_geom(leg: int) -> str:
    return f"leg{leg}_tibia_geom"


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
                   mass=BODY_MASS, rgba=[0.25, 0.3, 0.4, 1])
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
    SERVO.add(spec, coxa, names[0], [0, 0, 1], HIP_RANGE)
    coxa.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, COXA_LENGTH, 0, 0],
                  size=[SEGMENT_RADIUS, 0, 0], mass=COXA_MASS, contype=0, conaffinity=0, rgba=[0.6, 0.6, 0.6, 1])
    femur = coxa.add_body(name=body_name(leg, "femur"), pos=[COXA_LENGTH, 0, 0])
    SERVO.add(spec, femur, names[1], [0, 1, 0], LEG_RANGE)
    femur.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, FEMUR_LENGTH, 0, 0],
                   size=[SEGMENT_RADIUS, 0, 0], mass=FEMUR_MASS, contype=0, conaffinity=0, rgba=[0.2, 0.2, 0.2, 1])
    tibia = femur.add_body(name=body_name(leg, "tibia"), pos=[FEMUR_LENGTH, 0, 0])
    SERVO.add(spec, tibia, names[2], [0, 1, 0], LEG_RANGE)
    tibia.add_geom(name=tibia_geom(leg), type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                   fromto=[0, 0, 0, 0, 0, -TIBIA_LENGTH], size=[FOOT_RADIUS, 0, 0], mass=TIBIA_MASS,
                   contype=0, conaffinity=0, rgba=[0.8, 0.5, 0.2, 1])


def present_legs(spec: mujoco.MjSpec) -> list[int]:
    """Legs whose tibia still exists in ``spec`` (damage may have removed some)."""
    return [leg for leg in range(HEXAPOD_LEGS) if spec.body(body_name(leg, "tibia")) is not None]


def add_contacts_and_sensors(spec: mujoco.MjSpec, friction_scale: float = 1.0) -> None:
    """Floor contact pairs and contact sensors for the body and every remaining foot.

    A pair's sliding friction is the lower of the floor's and the foot's (a taped foot slips), times
    ``friction_scale`` (the reality gap's floor). Sensor layout (``sensordata``): one "found" flag per
    remaining leg in leg order, then the body's.
    """
    for leg in present_legs(spec):
        mu = min(FLOOR_FRICTION, spec.geom(tibia_geom(leg)).friction[0]) * friction_scale
        spec.add_pair(name=f"floor_leg{leg}", geomname1=FLOOR, geomname2=tibia_geom(leg), condim=3,
                      friction=[mu, mu, 0.005, 0.0001, 0.0001])
        _contact_sensor(spec, f"contact_leg{leg}", tibia_geom(leg))
    mu = FLOOR_FRICTION * friction_scale
    spec.add_pair(name="floor_torso", geomname1=FLOOR, geomname2=TORSO_GEOM, condim=3,
                  friction=[mu, mu, 0.005, 0.0001, 0.0001])
    _contact_sensor(spec, "contact_torso", TORSO_GEOM)


def _contact_sensor(spec: mujoco.MjSpec, name: str, geom: str) -> None:
    sensor = spec.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_GEOM,
                             objname=geom, reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=FLOOR)
    sensor.intprm[0] = 1  # data = "found": the number of contacts (0 or 1 with num = 1)
    sensor.intprm[1] = 0
    sensor.intprm[2] = 1
