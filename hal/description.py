"""Robot description files (TOML): the bus, the joints and their calibration, safety, camera, odometry.

A description is the single source of truth for a physical robot. The shipped ones
(``hal/descriptions/*.toml``) describe the 18-servo hexapod and the 8-joint arm; copy one and edit
ports, ids and offsets for your robot. Layout::

    [robot]     name, kind ("hexapod" | "arm" | any other word)
    [bus]       type ("dynamixel" | "can" | "mujoco"), port, baud, protocol (1.0 | 2.0), retries
    [safety]    on_limit ("clip" | "refuse"), max_step (rad per command, optional)
    [[joints]]  name, id, model, sign (+1 | -1), offset (rad), limits = [lower, upper] (rad)
    [camera]    type ("opencv"), device, width, height, fps                      (optional)
    [odometry]  type ("marker" | "ground-truth"), marker_id, marker_size (m)     (optional)
    [[models]]  Dynamixel models of this robot's own: name, number, base, overrides (optional;
                ``hal.dynamixel.user_models``), or ``models = "my-servos.toml"``: a file of such tables,
                relative to the description

A robot simulated from a MuJoCo model of its own (``sim.import_robot``; optional sections)::

    [model]     file (MJCF .xml or .urdf, relative to the description, or "PACKAGE:path" inside an
                installed package), floor (geom), torso (body), settle (s at the neutral pose first)
    [servo]     kp (N m/rad), torque (N m), speed (rad/s at no load), armature (kg m^2), backlash (rad):
                the position servo every described joint gets where the model has no position actuator
    [[legs]]    name, joints (names from [[joints]]), foot (a geom or body touching the floor), body (the
                limb's root, what ``remove:NAME`` takes away); the legged controllers and descriptors read them

Calibration: joint angle = sign * (servo angle - offset), where the servo angle is 0 at the servo's
centre tick (in a MuJoCo model: the model's joint angle). Every error names the file, the key, what was
found and what was expected.
"""

from __future__ import annotations

import difflib
import math
import os
import re
import shutil
import sys
import tempfile
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from hal.errors import MISSING, ConfigurationError
from hal.types import CameraIntrinsics

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SHIPPED_DIR = Path(__file__).parent / "descriptions"
TABLES = ("models", "robot", "bus", "safety", "joints", "camera", "odometry", "model", "servo", "legs")
BUS_TYPES = ("dynamixel", "can", "mujoco")
PROTOCOLS = (1.0, 2.0)
LIMIT_POLICIES = ("clip", "refuse")
ONE_TURN = 2 * math.pi  # rad: limits and offsets beyond a turn are typing errors, not calibrations
MAX_BAUD = 10_500_000  # the fastest Dynamixel line; CAN bit rates are far below
MAX_RETRIES = 10  # more only hides a broken line behind long stalls
MAX_PIXELS = 16_384
MAX_FPS = 1_000.0
MAX_MARKER_ID = 1_023  # the largest standard ArUco dictionary has 1,024 markers
MAX_MARKER_SIZE = 2.0  # m
MAX_SETTLE = 60.0  # s
MAX_GAIN = 1e7  # N m/rad, N m, rad/s, kg m^2: beyond these a value is a typing error


@dataclass(frozen=True)
class BusConfig:
    type: str
    port: str | None = None
    baud: int = 1_000_000
    protocol: float = 2.0
    retries: int = 3


@dataclass(frozen=True)
class JointConfig:
    name: str
    id: int
    model: str
    sign: int = 1
    offset: float = 0.0
    limits: tuple[float, float] = (-math.pi, math.pi)

    def to_joint(self, servo_angle: np.ndarray | float) -> np.ndarray | float:
        """Servo angle (rad from the servo's centre) -> calibrated joint angle."""
        return self.sign * (servo_angle - self.offset)

    def to_servo(self, joint_angle: np.ndarray | float) -> np.ndarray | float:
        """Calibrated joint angle -> servo angle (rad from the servo's centre)."""
        return self.sign * joint_angle + self.offset


@dataclass(frozen=True)
class SafetyConfig:
    on_limit: str = "clip"
    max_step: float | None = None


@dataclass(frozen=True)
class CameraConfig:
    type: str = "opencv"
    device: int | str = 0
    width: int = 640
    height: int = 480
    fps: float = 30.0
    fx: float | None = None
    """Calibrated intrinsics in pixels (``adapt camera calibrate`` writes them); absent: a pinhole guess."""
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    distortion: tuple[float, ...] | None = None

    @property
    def intrinsics(self) -> CameraIntrinsics | None:
        if None in (self.fx, self.fy, self.cx, self.cy):
            return None
        return CameraIntrinsics(self.width, self.height, self.fx, self.fy, self.cx, self.cy,  # type: ignore[arg-type]
                                tuple(self.distortion or (0.0,) * 5))


@dataclass(frozen=True)
class OdometryConfig:
    type: str = "marker"
    marker_id: int = 0
    marker_size: float = 0.08


@dataclass(frozen=True)
class ModelConfig:
    """Where a simulated robot's MuJoCo model is, and what in it is the floor and the torso (found when absent)."""

    file: str | None = None
    floor: str | None = None
    torso: str | None = None
    settle: float = 1.0


@dataclass(frozen=True)
class ServoConfig:
    """A position servo: stiffness, stall torque, no-load speed (absent: the model joint's damping is its
    back-EMF), reflected rotor inertia (absent: the model joint's armature) and gear play."""

    kp: float
    torque: float
    speed: float | None = None
    armature: float | None = None
    backlash: float = 0.0


@dataclass(frozen=True)
class LegConfig:
    """One leg: its joints (from the hip out), the foot that touches the floor, the limb's root body."""

    name: str
    joints: tuple[str, ...]
    foot: str
    body: str | None = None


@dataclass(frozen=True)
class RobotDescription:
    name: str
    kind: str
    bus: BusConfig
    joints: tuple[JointConfig, ...]
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    camera: CameraConfig | None = None
    odometry: OdometryConfig | None = None
    source: str = "<memory>"
    models: tuple[Any, ...] = ()  # the bus's models this description registers (Dynamixel ``Model``)
    models_toml: str | tuple[dict[str, Any], ...] | None = None  # as written: a file name, or the tables
    model: ModelConfig | None = None
    servo: ServoConfig | None = None
    legs: tuple[LegConfig, ...] = ()

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def lower(self) -> np.ndarray:
        return np.array([j.limits[0] for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        return np.array([j.limits[1] for j in self.joints])

    def joint(self, name: str) -> JointConfig:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(f"{self.source}: no joint named {name!r}; joints are {', '.join(self.joint_names)}")

    def to_toml(self) -> str:
        """Serialise back to TOML (``load_description`` of the result gives an equal description)."""
        head = f"models = {_toml(self.models_toml)}\n\n" if isinstance(self.models_toml, str) else ""
        out = [f"{head}[robot]\nname = {_toml(self.name)}\nkind = {_toml(self.kind)}\n"]
        out.append(_table("bus", self.bus))
        out.append(_table("safety", self.safety))
        if self.camera is not None:
            out.append(_table("camera", self.camera))
        if self.odometry is not None:
            out.append(_table("odometry", self.odometry))
        if self.model is not None:
            out.append(_table("model", self.model))
        if self.servo is not None:
            out.append(_table("servo", self.servo))
        for j in self.joints:
            out.append(_table("joints", j, array=True))
        for leg in self.legs:
            out.append(_table("legs", leg, array=True))
        if isinstance(self.models_toml, tuple):
            out += ["[[models]]\n" + "".join(f"{k} = {_toml(v)}\n" for k, v in t.items()) for t in self.models_toml]
        return "\n".join(out)


def shipped(name: str) -> RobotDescription:
    """Load a description that ships with the package (``"hexapod"`` or ``"arm"``)."""
    path = SHIPPED_DIR / f"{name}.toml"
    if not path.exists():
        available = ", ".join(sorted(p.stem for p in SHIPPED_DIR.glob("*.toml")))
        raise ConfigurationError(str(path), "robot", name, f"one of {available}")
    return load_description(path)


def resolve_description(name: str | Path) -> RobotDescription:
    """A description file (``*.toml`` or any existing file), else a shipped description by name (``hexapod``).

    Wherever a robot description is asked for, either is accepted: this is the one place that decides.
    """
    path = Path(name)
    if path.suffix == ".toml" or (path.is_file() and not (SHIPPED_DIR / f"{name}.toml").exists()):
        return load_description(path)
    return shipped(str(name))


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file's tables, or a ``ConfigurationError`` naming the file (missing, unreadable, bad syntax)."""
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise ConfigurationError(source, "file", MISSING, "an existing TOML file")
    try:
        return tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigurationError(source, "syntax", str(exc), "valid TOML") from None


def load_description(path: str | Path) -> RobotDescription:
    """Read and validate a robot description file."""
    return parse_description(read_toml(path), str(path), Path(path).parent)


def parse_description(data: dict[str, Any], source: str = "<memory>", folder: Path | None = None) -> RobotDescription:
    """Validate a description already parsed from TOML (``folder``: where a models file is looked for).

    Every key must be known (a misspelt ``on_limits`` would otherwise silently mean the default), every
    number finite and within its range, and every joint's model one the bus type knows, with its limits
    inside the servo's travel once calibrated: the safety layer trusts these values.
    """
    r = Reader(source)
    robot = r.table(data, "robot")
    bus_t = r.table(data, "bus")
    r.known(data, TABLES, "the top level")
    r.known(robot, ("name", "kind"), "[robot]")
    r.known(bus_t, _keys(BusConfig), "[bus]")
    bus = BusConfig(
        type=r.choice(bus_t, "bus.type", BUS_TYPES),
        port=r.get(bus_t, "bus.port", str, optional=True),
        baud=r.get(bus_t, "bus.baud", int, default=1_000_000, within=(1, MAX_BAUD)),
        protocol=float(r.choice(bus_t, "bus.protocol", PROTOCOLS, default=2.0)),
        retries=r.get(bus_t, "bus.retries", int, default=3, within=(0, MAX_RETRIES)),
    )
    safety_t = r.table(data, "safety", optional=True) or {}
    r.known(safety_t, _keys(SafetyConfig), "[safety]")
    safety = SafetyConfig(
        on_limit=r.choice(safety_t, "safety.on_limit", LIMIT_POLICIES, default="clip"),
        max_step=r.get(safety_t, "safety.max_step", float, optional=True, within=(0.0, math.pi), open_low=True),
    )
    joints_raw = data.get("joints")
    if not isinstance(joints_raw, list) or not joints_raw:
        raise ConfigurationError(source, "joints", joints_raw, "a non-empty array of [[joints]] tables")
    joints = tuple(_joint(r, j, f"joints[{i}]") for i, j in enumerate(joints_raw))
    _unique(source, "joints.name", [j.name for j in joints])
    _unique(source, "joints.id", [j.id for j in joints])
    models_toml, models = _models(r, data, bus, folder)
    _check_models(source, bus, joints, models)
    cam_t = r.table(data, "camera", optional=True)
    camera = None
    if cam_t is not None:
        r.known(cam_t, _keys(CameraConfig), "[camera]")
        camera = CameraConfig(
            type=r.choice(cam_t, "camera.type", ("opencv",), default="opencv"),
            device=r.get(cam_t, "camera.device", (int, str), default=0),
            width=r.get(cam_t, "camera.width", int, default=640, within=(1, MAX_PIXELS)),
            height=r.get(cam_t, "camera.height", int, default=480, within=(1, MAX_PIXELS)),
            fps=r.get(cam_t, "camera.fps", float, default=30.0, within=(0.0, MAX_FPS), open_low=True),
            **_intrinsics(r, cam_t),
        )
    odo_t = r.table(data, "odometry", optional=True)
    odometry = None
    if odo_t is not None:
        r.known(odo_t, _keys(OdometryConfig), "[odometry]")
        odometry = OdometryConfig(
            type=r.choice(odo_t, "odometry.type", ("marker", "ground-truth"), default="marker"),
            marker_id=r.get(odo_t, "odometry.marker_id", int, default=0, within=(0, MAX_MARKER_ID)),
            marker_size=r.get(odo_t, "odometry.marker_size", float, default=0.08, within=(0.0, MAX_MARKER_SIZE),
                              open_low=True),
        )
    model, servo, legs = _simulation(r, data, joints)
    return RobotDescription(
        name=r.get(robot, "robot.name", str),
        kind=r.get(robot, "robot.kind", str, default="generic"),
        bus=bus,
        joints=joints,
        safety=safety,
        camera=camera,
        odometry=odometry,
        source=source,
        models=models,
        models_toml=models_toml,
        model=model,
        servo=servo,
        legs=legs,
    )


def _simulation(r: Reader, data: dict[str, Any], joints: tuple[JointConfig, ...]
                ) -> tuple[ModelConfig | None, ServoConfig | None, tuple[LegConfig, ...]]:
    """The optional [model], [servo] and [[legs]] of a robot simulated from its own MuJoCo model."""
    model = None
    model_t = r.table(data, "model", optional=True)
    if model_t is not None:
        r.known(model_t, _keys(ModelConfig), "[model]")
        model = ModelConfig(
            file=r.get(model_t, "model.file", str, optional=True),
            floor=r.get(model_t, "model.floor", str, optional=True),
            torso=r.get(model_t, "model.torso", str, optional=True),
            settle=r.get(model_t, "model.settle", float, default=1.0, within=(0.0, MAX_SETTLE), open_low=True),
        )
    servo = None
    servo_t = r.table(data, "servo", optional=True)
    if servo_t is not None:
        r.known(servo_t, _keys(ServoConfig), "[servo]")
        positive = {"within": (0.0, MAX_GAIN), "open_low": True}
        servo = ServoConfig(
            kp=r.get(servo_t, "servo.kp", float, **positive),
            torque=r.get(servo_t, "servo.torque", float, **positive),
            speed=r.get(servo_t, "servo.speed", float, optional=True, **positive),
            armature=r.get(servo_t, "servo.armature", float, optional=True, within=(0.0, MAX_GAIN)),
            backlash=r.get(servo_t, "servo.backlash", float, default=0.0, within=(0.0, math.pi / 4)),
        )
    legs_raw = data.get("legs")
    if legs_raw is None:
        return model, servo, ()
    if not isinstance(legs_raw, list) or not legs_raw:
        raise ConfigurationError(r.source, "legs", legs_raw, "a non-empty array of [[legs]] tables")
    names = [j.name for j in joints]
    legs = tuple(_leg(r, t, f"legs[{i}]", names) for i, t in enumerate(legs_raw))
    _unique(r.source, "legs.name", [leg.name for leg in legs])
    _unique(r.source, "legs.joints", [j for leg in legs for j in leg.joints])
    _unique(r.source, "legs.foot", [leg.foot for leg in legs])
    return model, servo, legs


def _leg(r: Reader, t: Any, key: str, joint_names: list[str]) -> LegConfig:
    if not isinstance(t, dict):
        raise ConfigurationError(r.source, key, t, "a table with name, joints, foot")
    r.known(t, _keys(LegConfig), f"[[legs]] ({key})")
    joints = t.get("joints")
    if not isinstance(joints, list) or not joints or not all(isinstance(j, str) for j in joints):
        raise ConfigurationError(r.source, f"{key}.joints", joints, "a non-empty list of joint names")
    for j in joints:
        if j not in joint_names:
            close = difflib.get_close_matches(j, joint_names, n=1, cutoff=0.6)
            raise ConfigurationError(r.source, f"{key}.joints", j, "the name of one of the [[joints]]",
                                     f"did you mean {close[0]!r}?" if close else "add a [[joints]] table for it")
    return LegConfig(
        name=r.get(t, f"{key}.name", str),
        joints=tuple(joints),
        foot=r.get(t, f"{key}.foot", str),
        body=r.get(t, f"{key}.body", str, optional=True),
    )


def _models(r: Reader, data: dict[str, Any], bus: BusConfig, folder: Path | None
            ) -> tuple[str | tuple[dict[str, Any], ...] | None, tuple[Any, ...]]:
    """The models the description registers: ``[[models]]`` tables, or ``models = "FILE"`` (relative to the
    description's folder). Returns them as written (for ``to_toml``) and as the bus's models."""
    value = data.get("models")
    if value is None:
        return None, ()
    if bus.type != "dynamixel":
        raise ConfigurationError(r.source, "models", value, f"no models on a {bus.type} bus",
                                 "[[models]] registers Dynamixel models: remove it")
    from hal.dynamixel.user_models import load_models, parse_models

    if isinstance(value, str):
        path = Path(value) if Path(value).is_absolute() or folder is None else folder / value
        return value, load_models(path)
    if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
        raise ConfigurationError(r.source, "models", value, '[[models]] tables, or the name of a models file')
    return tuple(value), parse_models(value, r)


_HEADER = re.compile(r"^\s*\[\[?\s*([A-Za-z0-9_.\-\"' ]+?)\s*\]\]?\s*(#.*)?$")
_CALIBRATION = ("sign", "offset", "limits")


def rewrite_joints(text: str, joints: tuple[JointConfig, ...], source: str = "<memory>",
                   folder: Path | None = None) -> str:
    """``text`` with each ``[[joints]]`` table's sign, offset and limits set to those of ``joints``.

    Everything else (comments, order, other keys) stays as written. Where the file is not laid out one
    key a line (a value split over lines, dotted keys), the description is written whole instead.
    """
    lines = text.splitlines(keepends=True)
    heads = [i for i, line in enumerate(lines) if _HEADER.match(line)]
    tables = [i for i in heads if _HEADER.match(lines[i]).group(1).strip() == "joints"]  # type: ignore[union-attr]
    if len(tables) != len(joints):
        return _whole(text, joints, source, folder)
    for start, joint in sorted(zip(tables, joints, strict=True), reverse=True):
        end = next((h for h in heads if h > start), len(lines))
        values = {k: f"{k} = {_toml(getattr(joint, k))}\n" for k in _CALIBRATION}
        last = start
        for i in range(start + 1, end):
            key = lines[i].split("=", 1)[0].strip()
            if "=" in lines[i] and key in values:
                lines[i] = values.pop(key)
            if lines[i].strip() and not lines[i].lstrip().startswith("#"):
                last = i
        lines[last + 1:last + 1] = list(values.values())
    out = "".join(lines)
    try:
        again = parse_description(tomllib.loads(out), source, folder)
    except (tomllib.TOMLDecodeError, ConfigurationError):
        return _whole(text, joints, source, folder)
    return out if again.joints == joints else _whole(text, joints, source, folder)


def _whole(text: str, joints: tuple[JointConfig, ...], source: str, folder: Path | None) -> str:
    return replace(parse_description(tomllib.loads(text), source, folder), joints=joints).to_toml()


def save_description(path: str | Path, text: str) -> Path | None:
    """Write a description atomically, after validating it; the file it replaces is kept as ``PATH.bak``.

    Returns the backup's path (None when there was no file). A reader never sees half a file: the text
    goes to a temporary file beside it, which then takes the old one's place.
    """
    path = Path(path)
    parse_description(tomllib.loads(text), str(path), path.parent)
    backup = None
    if path.exists():
        backup = path.with_name(path.name + ".bak")
        shutil.copy2(path, backup)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        if backup is not None:
            shutil.copymode(backup, tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return backup


def _joint(r: Reader, t: Any, key: str) -> JointConfig:
    if not isinstance(t, dict):
        raise ConfigurationError(r.source, key, t, "a table with name, id, model, limits")
    r.known(t, _keys(JointConfig), f"[[joints]] ({key})")
    limits = t.get("limits")
    if (
        not isinstance(limits, list)
        or len(limits) != 2
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) <= ONE_TURN for v in limits)
        or not limits[0] < limits[1]
    ):
        raise ConfigurationError(r.source, f"{key}.limits", limits,
                                 f"[lower, upper] in rad with lower < upper, both finite and within +-{ONE_TURN:.4f}")
    sign = r.get(t, f"{key}.sign", int, default=1)
    if sign not in (1, -1):
        raise ConfigurationError(r.source, f"{key}.sign", sign, "1 or -1")
    return JointConfig(
        name=r.get(t, f"{key}.name", str),
        id=r.get(t, f"{key}.id", int, within=(0, 252)),
        model=r.get(t, f"{key}.model", str),
        sign=sign,
        offset=r.get(t, f"{key}.offset", float, default=0.0, within=(-ONE_TURN, ONE_TURN)),
        limits=(float(limits[0]), float(limits[1])),
    )


def _intrinsics(r: Reader, cam_t: dict[str, Any]) -> dict[str, Any]:
    """fx, fy, cx, cy (all four or none, positive pixels) and up to five finite distortion terms."""
    keys = ("fx", "fy", "cx", "cy")
    given = [k for k in keys if k in cam_t]
    if given and len(given) < 4:
        missing = next(k for k in keys if k not in cam_t)
        raise ConfigurationError(r.source, f"camera.{missing}", MISSING, "fx, fy, cx and cy together")
    out: dict[str, Any] = {k: r.get(cam_t, f"camera.{k}", float, optional=True, within=(0.0, 1e5), open_low=True)
                           for k in keys}
    distortion = cam_t.get("distortion")
    if distortion is not None:
        if (not isinstance(distortion, list) or not 4 <= len(distortion) <= 5
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                           for v in distortion)):
            raise ConfigurationError(r.source, "camera.distortion", distortion, "4 or 5 finite numbers (k1 k2 p1 p2 k3)")
        out["distortion"] = tuple(float(v) for v in distortion)
    return out


def _check_models(source: str, bus: BusConfig, joints: tuple[JointConfig, ...], models: tuple[Any, ...]) -> None:
    """Each joint's model must exist on the bus type, and its calibrated limits fit the servo's travel."""
    travel = _travel_of(bus, models)
    if travel is None:
        return
    for i, j in enumerate(joints):
        span = travel(j.model)
        if isinstance(span, str):
            raise ConfigurationError(source, f"joints[{i}].model", j.model, span)
        ends = sorted(float(j.to_servo(v)) for v in j.limits)
        if ends[0] < span[0] - 1e-9 or ends[1] > span[1] + 1e-9:
            raise ConfigurationError(
                source, f"joints[{i}].offset", j.offset,
                f"an offset that keeps limits {list(j.limits)} inside the {j.model}'s travel "
                f"[{span[0]:.4f}, {span[1]:.4f}] rad (they reach [{ends[0]:.4f}, {ends[1]:.4f}])")


def _travel_of(bus: BusConfig, models: tuple[Any, ...]) -> Any:
    """``model name -> (lowest, highest) servo angle (rad)``, or the expectation when unknown; None: no catalogue."""
    if bus.type == "dynamixel":
        from hal.dynamixel.tables import SHIPPED, RegisterError

        catalogue = SHIPPED.with_models(models)

        def dynamixel(name: str) -> tuple[float, float] | str:
            try:
                travel = catalogue.find(name, bus.protocol).register("max_position_limit")  # position mode's range
            except RegisterError as exc:
                return f"a Dynamixel model on protocol {bus.protocol:.1f} ({exc.one_line()})"
            tick = travel.scale
            return float(travel.to_si(travel.bounds[0])) - tick, float(travel.to_si(travel.bounds[1])) + tick

        return dynamixel
    if bus.type == "can":
        from hal.can.models import MODELS

        def can(name: str) -> tuple[float, float] | str:
            if name not in MODELS:
                return "one of " + ", ".join(MODELS)
            return -MODELS[name].ranges.p_max, MODELS[name].ranges.p_max

        return can
    return None


def _unique(source: str, key: str, values: list[Any]) -> None:
    seen = set()
    for v in values:
        if v in seen:
            raise ConfigurationError(source, key, v, "unique values (this one appears twice)")
        seen.add(v)


class Reader:
    """Typed access to TOML tables that raises ``ConfigurationError`` naming the key (shared by every file
    format that lives in a description, e.g. ``hal.dynamixel.user_models``)."""

    def __init__(self, source: str):
        self.source = source

    def table(self, data: dict[str, Any], key: str, optional: bool = False) -> dict[str, Any] | None:
        value = data.get(key)
        if value is None and optional:
            return None
        if not isinstance(value, dict):
            close = difflib.get_close_matches(key, [k for k in data if k not in TABLES], n=1, cutoff=0.6)
            raise ConfigurationError(self.source, f"[{key}]", MISSING if value is None else value, f"a [{key}] table",
                                     f"rename [{close[0]}] to [{key}]" if close else None)
        return value

    def known(self, t: dict[str, Any], allowed: tuple[str, ...], where: str) -> None:
        """Refuse keys the format does not have, suggesting the nearest one."""
        for name in t:
            if name not in allowed:
                close = difflib.get_close_matches(name, allowed, n=1, cutoff=0.6)
                raise ConfigurationError(self.source, f"{where}: key {name!r}", t[name],
                                         "one of the keys " + ", ".join(allowed),
                                         f"did you mean {close[0]!r}?" if close else "remove it")

    def get(self, t: dict[str, Any], key: str, kind: Any, default: Any = ..., optional: bool = False,
            within: tuple[float, float] | None = None, open_low: bool = False) -> Any:
        """The value at ``key``, of ``kind``; numbers finite and in ``within`` (``open_low``: above its low end)."""
        name = key.rsplit(".", 1)[-1]
        if name not in t:
            if optional:
                return None
            if default is ...:
                raise ConfigurationError(self.source, key, MISSING, f"a value of type {_kind_name(kind)}")
            return default
        value = t[name]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        ok = isinstance(value, kinds) and not isinstance(value, bool)
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            value, ok = float(value), True
        if not ok:
            raise ConfigurationError(self.source, key, value, f"a value of type {_kind_name(kind)}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigurationError(self.source, key, value, "a finite number")
        if within is not None and isinstance(value, (int, float)):
            low, high = within
            if not (low < value if open_low else low <= value) or value > high:
                bracket = "(" if open_low else "["
                raise ConfigurationError(self.source, key, value, f"a number in {bracket}{_num(low)}, {_num(high)}]")
        return value

    def choice(self, t: dict[str, Any], key: str, options: tuple[Any, ...], default: Any = ...) -> Any:
        name = key.rsplit(".", 1)[-1]
        if name not in t and default is not ...:
            return default
        value = t.get(name, MISSING)
        if value not in options or isinstance(value, bool):
            raise ConfigurationError(self.source, key, value, "one of " + ", ".join(repr(o) for o in options))
        return value


def _num(value: float) -> str:
    return str(value) if isinstance(value, int) else f"{value:.6g}"


def _keys(config: type) -> tuple[str, ...]:
    return tuple(f.name for f in fields(config))


def _kind_name(kind: Any) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join({int: "integer", float: "number", str: "string"}[k] for k in kinds)


def _toml(value: Any) -> str:
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml(v)}" for k, v in value.items()) + " }"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


def _toml_key(key: str) -> str:
    return key if key and all(c.isalnum() or c in "-_" for c in key) and key.isascii() else _toml(key)


def _table(name: str, obj: Any, array: bool = False) -> str:
    head = f"[[{name}]]" if array else f"[{name}]"
    lines = [head] + [f"{f.name} = {_toml(getattr(obj, f.name))}" for f in fields(obj) if getattr(obj, f.name) is not None]
    return "\n".join(lines) + "\n"
