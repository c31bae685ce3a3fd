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

Calibration: joint angle = sign * (servo angle - offset), where the servo angle is 0 at the servo's
centre tick. Every error names the file, the key, what was found and what was expected.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from hal.errors import MISSING, ConfigurationError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SHIPPED_DIR = Path(__file__).parent / "descriptions"
BUS_TYPES = ("dynamixel", "can", "mujoco")
PROTOCOLS = (1.0, 2.0)
LIMIT_POLICIES = ("clip", "refuse")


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


@dataclass(frozen=True)
class OdometryConfig:
    type: str = "marker"
    marker_id: int = 0
    marker_size: float = 0.08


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
        out = [f"[robot]\nname = {_toml(self.name)}\nkind = {_toml(self.kind)}\n"]
        out.append(_table("bus", self.bus))
        out.append(_table("safety", self.safety))
        if self.camera is not None:
            out.append(_table("camera", self.camera))
        if self.odometry is not None:
            out.append(_table("odometry", self.odometry))
        for j in self.joints:
            out.append(_table("joints", j, array=True))
        return "\n".join(out)


def shipped(name: str) -> RobotDescription:
    """Load a description that ships with the package (``"hexapod"`` or ``"arm"``)."""
    path = SHIPPED_DIR / f"{name}.toml"
    if not path.exists():
        available = ", ".join(sorted(p.stem for p in SHIPPED_DIR.glob("*.toml")))
        raise ConfigurationError(str(path), "robot", name, f"one of {available}")
    return load_description(path)


def load_description(path: str | Path) -> RobotDescription:
    """Read and validate a robot description file."""
    path = Path(path)
    source = str(path)
    if not path.exists():
        raise ConfigurationError(source, "file", MISSING, "an existing TOML file")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigurationError(source, "syntax", str(exc), "valid TOML") from None
    return parse_description(data, source)


def parse_description(data: dict[str, Any], source: str = "<memory>") -> RobotDescription:
    """Validate a description already parsed from TOML."""
    r = _Reader(source)
    robot = r.table(data, "robot")
    bus_t = r.table(data, "bus")
    bus = BusConfig(
        type=r.choice(bus_t, "bus.type", BUS_TYPES),
        port=r.get(bus_t, "bus.port", str, optional=True),
        baud=r.get(bus_t, "bus.baud", int, default=1_000_000, positive=True),
        protocol=float(r.choice(bus_t, "bus.protocol", PROTOCOLS, default=2.0)),
        retries=r.get(bus_t, "bus.retries", int, default=3, positive=True),
    )
    safety_t = r.table(data, "safety", optional=True) or {}
    safety = SafetyConfig(
        on_limit=r.choice(safety_t, "safety.on_limit", LIMIT_POLICIES, default="clip"),
        max_step=r.get(safety_t, "safety.max_step", float, optional=True, positive=True),
    )
    joints_raw = data.get("joints")
    if not isinstance(joints_raw, list) or not joints_raw:
        raise ConfigurationError(source, "joints", joints_raw, "a non-empty array of [[joints]] tables")
    joints = tuple(_joint(r, j, f"joints[{i}]") for i, j in enumerate(joints_raw))
    _unique(source, "joints.name", [j.name for j in joints])
    _unique(source, "joints.id", [j.id for j in joints])
    cam_t = r.table(data, "camera", optional=True)
    camera = None
    if cam_t is not None:
        camera = CameraConfig(
            type=r.choice(cam_t, "camera.type", ("opencv",), default="opencv"),
            device=r.get(cam_t, "camera.device", (int, str), default=0),
            width=r.get(cam_t, "camera.width", int, default=640, positive=True),
            height=r.get(cam_t, "camera.height", int, default=480, positive=True),
            fps=r.get(cam_t, "camera.fps", float, default=30.0, positive=True),
        )
    odo_t = r.table(data, "odometry", optional=True)
    odometry = None
    if odo_t is not None:
        odometry = OdometryConfig(
            type=r.choice(odo_t, "odometry.type", ("marker", "ground-truth"), default="marker"),
            marker_id=r.get(odo_t, "odometry.marker_id", int, default=0),
            marker_size=r.get(odo_t, "odometry.marker_size", float, default=0.08, positive=True),
        )
    return RobotDescription(
        name=r.get(robot, "robot.name", str),
        kind=r.get(robot, "robot.kind", str, default="generic"),
        bus=bus,
        joints=joints,
        safety=safety,
        camera=camera,
        odometry=odometry,
        source=source,
    )


def _joint(r: _Reader, t: Any, key: str) -> JointConfig:
    if not isinstance(t, dict):
        raise ConfigurationError(r.source, key, t, "a table with name, id, model, limits")
    limits = t.get("limits")
    if (
        not isinstance(limits, list)
        or len(limits) != 2
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in limits)
        or not limits[0] < limits[1]
    ):
        raise ConfigurationError(r.source, f"{key}.limits", limits, "[lower, upper] in rad with lower < upper")
    sign = r.get(t, f"{key}.sign", int, default=1)
    if sign not in (1, -1):
        raise ConfigurationError(r.source, f"{key}.sign", sign, "1 or -1")
    servo_id = r.get(t, f"{key}.id", int)
    if not 0 <= servo_id <= 252:
        raise ConfigurationError(r.source, f"{key}.id", servo_id, "an integer in 0..252")
    return JointConfig(
        name=r.get(t, f"{key}.name", str),
        id=servo_id,
        model=r.get(t, f"{key}.model", str),
        sign=sign,
        offset=r.get(t, f"{key}.offset", float, default=0.0),
        limits=(float(limits[0]), float(limits[1])),
    )


def _unique(source: str, key: str, values: list[Any]) -> None:
    seen = set()
    for v in values:
        if v in seen:
            raise ConfigurationError(source, key, v, "unique values (this one appears twice)")
        seen.add(v)


class _Reader:
    """Typed access to TOML tables that raises ``ConfigurationError`` naming the key."""

    def __init__(self, source: str):
        self.source = source

    def table(self, data: dict[str, Any], key: str, optional: bool = False) -> dict[str, Any] | None:
        value = data.get(key)
        if value is None and optional:
            return None
        if not isinstance(value, dict):
            raise ConfigurationError(self.source, f"[{key}]", MISSING if value is None else value, f"a [{key}] table")
        return value

    def get(self, t: dict[str, Any], key: str, kind: Any, default: Any = ..., optional: bool = False,
            positive: bool = False) -> Any:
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
        if positive and value <= 0:
            raise ConfigurationError(self.source, key, value, "a positive number")
        return value

    def choice(self, t: dict[str, Any], key: str, options: tuple[Any, ...], default: Any = ...) -> Any:
        name = key.rsplit(".", 1)[-1]
        if name not in t and default is not ...:
            return default
        value = t.get(name, MISSING)
        if value not in options or isinstance(value, bool):
            raise ConfigurationError(self.source, key, value, "one of " + ", ".join(repr(o) for o in options))
        return value


def _kind_name(kind: Any) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join({int: "integer", float: "number", str: "string"}[k] for k in kinds)


def _toml(value: Any) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


def _table(name: str, obj: Any, array: bool = False) -> str:
    head = f"[[{name}]]" if array else f"[{name}]"
    lines = [head] + [f"{f.name} = {_toml(getattr(obj, f.name))}" for f in fields(obj) if getattr(obj, f.name) is not None]
    return "\n".join(lines) + "\n"
