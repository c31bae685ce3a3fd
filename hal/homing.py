"""Homing and range of motion, recorded from the robot: offsets, signs and joint limits for its description.

With torque off the user moves the joints by hand, as the procedure asks:

1. every joint to the neutral pose (joint angle 0): the servo angles there are the offsets;
2. each joint a little in its positive direction: the sign of the change is the joint's sign (and the
   joint that moved most must be the one asked for: otherwise two ids are swapped);
3. each joint through its whole range for a bounded time: the lowest and highest angles seen, brought
   ``margin`` inside, are its limits (they must hold the neutral pose).

The bus is read uncalibrated (``uncalibrated``): its positions are servo angles. A ``Prompter`` is the
user: ``confirm(step)`` returns when the motion is done (a person pressing Enter, or a fixed wait when
scripted), and the ``Clock`` paces the sampling, so a test on simulated time runs in no time at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from hal.description import Reader, RobotDescription, read_toml
from hal.errors import AdaptError, ConfigurationError
from hal.interfaces import Clock, ServoBus

DECIMALS = 4  # rad: a tenth of a 4096-tick servo's resolution


class CalibrationError(AdaptError):
    """What the user did (or did not do) gives no calibration: the joint did not move, or moved another."""


@dataclass(frozen=True)
class CalibrationPlan:
    """How the procedure runs: which joints, in which order, how long each motion may take, the margin."""

    joints: tuple[str, ...] | None = None  # None: every joint, in the description's order
    margin: float = 0.05  # rad the limits keep inside the recorded range
    move_time: float = 3.0  # s a scripted run waits for each motion
    range_time: float = 10.0  # s of recording per joint's range
    rate: float = 50.0  # samples per second
    samples: int = 5  # readings averaged for a pose
    min_motion: float = 0.05  # rad: a smaller change is no motion

    @classmethod
    def from_toml(cls, path: str | Path) -> CalibrationPlan:
        """A plan file: any of the fields above as top-level keys (``joints = ["knee", "hip"]``)."""
        data = read_toml(path)
        r = Reader(str(path))
        names = tuple(f for f in cls.__dataclass_fields__)
        r.known(data, names, "the top level of a calibration plan")
        joints = data.get("joints")
        if joints is not None and (not isinstance(joints, list) or not joints
                                   or not all(isinstance(j, str) for j in joints)):
            raise ConfigurationError(r.source, "joints", joints, "a list of joint names")
        return cls(
            joints=tuple(joints) if joints is not None else None,
            margin=r.get(data, "margin", float, default=cls.margin, within=(0.0, 1.0)),
            move_time=r.get(data, "move_time", float, default=cls.move_time, within=(0.0, 600.0)),
            range_time=r.get(data, "range_time", float, default=cls.range_time, within=(0.0, 600.0), open_low=True),
            rate=r.get(data, "rate", float, default=cls.rate, within=(0.0, 1000.0), open_low=True),
            samples=r.get(data, "samples", int, default=cls.samples, within=(1, 1000)),
            min_motion=r.get(data, "min_motion", float, default=cls.min_motion, within=(0.0, math.pi), open_low=True),
        )

    def order(self, description: RobotDescription) -> list[int]:
        """Indices of the joints to calibrate, in the plan's order."""
        if self.joints is None:
            return list(range(len(description.joints)))
        names = description.joint_names
        for name in self.joints:
            if name not in names:
                raise ConfigurationError("calibration plan", "joints", name, "a joint of " + description.name,
                                         "its joints are " + ", ".join(names))
        return [names.index(n) for n in self.joints]


@dataclass(frozen=True)
class Step:
    """What the user is asked to do: ``kind`` is ``"neutral"``, ``"positive"`` or ``"range"``."""

    kind: str
    joint: str | None
    message: str
    seconds: float = 0.0  # how long the procedure records (range) once confirmed


class Prompter(Protocol):
    def confirm(self, step: Step) -> None:
        """Return when the user has done ``step`` (a range step: when they are about to start)."""

    def say(self, text: str) -> None:
        """Tell the user something that needs no answer."""


@dataclass
class JointResult:
    name: str
    id: int
    offset: float
    sign: int
    recorded: tuple[float, float]  # joint angles (rad) reached while recording
    limits: tuple[float, float]

    def doc(self) -> dict[str, Any]:
        return {"joint": self.name, "id": self.id, "offset": self.offset, "sign": self.sign,
                "recorded": list(self.recorded), "limits": list(self.limits)}


@dataclass
class Calibration:
    """What a run found, and the description with it."""

    description: RobotDescription
    joints: list[JointResult] = field(default_factory=list)


def uncalibrated(description: RobotDescription) -> RobotDescription:
    """The same robot read in servo angles: every joint with sign 1, offset 0 and the widest limits."""
    return replace(description, joints=tuple(replace(j, sign=1, offset=0.0, limits=(-math.pi, math.pi))
                                             for j in description.joints))


def calibrate(bus: ServoBus, description: RobotDescription, prompter: Prompter, clock: Clock,
              plan: CalibrationPlan | None = None) -> Calibration:
    """Run the procedure on ``bus`` (reading servo angles) for ``description``; returns the new calibration.

    Joints the plan leaves out keep their calibration. Torque stays off throughout.
    """
    plan = plan or CalibrationPlan()
    order = plan.order(description)
    joints = list(description.joints)
    bus.set_torque(False)
    prompter.say("torque is off: move the joints by hand")
    prompter.confirm(Step("neutral", None, "put every joint in the neutral pose (all joint angles 0) and hold it"))
    neutral = _pose(bus, clock, plan)
    signs: dict[int, int] = {}
    for i in order:
        name = joints[i].name
        prompter.confirm(Step("positive", name, f"move {name} a little in its positive direction and hold it"))
        delta = _pose(bus, clock, plan) - neutral
        most = int(np.argmax(np.abs(delta)))
        if most != i and abs(delta[most]) >= plan.min_motion:
            raise CalibrationError(f"{joints[most].name} (id {joints[most].id}) moved most when {name} "
                                   f"(id {joints[i].id}) was asked for", "the two servos' ids look swapped: "
                                   "check the ids in the description against the robot")
        if abs(delta[i]) < plan.min_motion:
            raise CalibrationError(f"{name} (id {joints[i].id}) moved {delta[i]:+.3f} rad, less than "
                                   f"{plan.min_motion} rad", "move it further, or check that its servo id is right")
        signs[i] = 1 if delta[i] > 0 else -1
    out = Calibration(description)
    for i in order:
        j = joints[i]
        step = Step("range", j.name, f"move {j.name} slowly through its whole range, both ends, for "
                    f"{plan.range_time:g} s", plan.range_time)
        prompter.confirm(step)
        low, high = _sweep(bus, clock, plan, i)
        offset = round(float(neutral[i]), DECIMALS)
        ends = sorted(signs[i] * (v - offset) for v in (low, high))
        limits = (_inward(ends[0] + plan.margin, up=True), _inward(ends[1] - plan.margin, up=False))
        if not limits[0] < 0.0 < limits[1]:
            raise CalibrationError(
                f"{j.name}: the recorded range [{ends[0]:+.3f}, {ends[1]:+.3f}] rad less a {plan.margin} rad margin "
                "does not hold the neutral pose", "move the joint through its whole range, both sides of neutral")
        joints[i] = replace(j, sign=signs[i], offset=offset, limits=limits)
        out.joints.append(JointResult(j.name, j.id, offset, signs[i], (ends[0], ends[1]), limits))
    out.description = replace(description, joints=tuple(joints))
    return out


def _pose(bus: ServoBus, clock: Clock, plan: CalibrationPlan) -> np.ndarray:
    """The mean of ``plan.samples`` readings, one sample period apart."""
    readings = []
    for k in range(plan.samples):
        if k:
            clock.sleep(1.0 / plan.rate)
        readings.append(bus.read_positions())
    return np.mean(readings, axis=0)


def _sweep(bus: ServoBus, clock: Clock, plan: CalibrationPlan, i: int) -> tuple[float, float]:
    """Lowest and highest angle of joint ``i`` over ``plan.range_time`` s of sampling."""
    period = 1.0 / plan.rate
    start = clock.now()
    low = high = float(bus.read_positions()[i])
    k = 0
    while clock.now() - start < plan.range_time:
        k += 1
        clock.sleep_until(start + k * period)
        value = float(bus.read_positions()[i])
        low, high = min(low, value), max(high, value)
    return low, high


def _inward(value: float, up: bool) -> float:
    """``value`` rounded to ``DECIMALS`` towards the inside of the range (up for a lower limit)."""
    scale = 10 ** DECIMALS
    return (math.ceil(value * scale) if up else math.floor(value * scale)) / scale
