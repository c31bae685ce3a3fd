"""Actuator models on the MIT CAN protocol: full-scale ranges and default position-hold gains.

Adding a model is adding a row. The ranges are those the stock firmware of each model uses for its
MIT mode; a firmware with other ranges needs its own row (check your actuator's manual: decoding with
the wrong ranges scales every reading).
"""

from __future__ import annotations

from dataclasses import dataclass

from hal.can.mit import MitRanges


@dataclass(frozen=True)
class CanServoModel:
    name: str
    ranges: MitRanges
    kp: float  # default stiffness for position commands (N m/rad)
    kd: float  # default damping (N m s/rad)


MODELS: dict[str, CanServoModel] = {
    m.name: m
    for m in (
        CanServoModel("AK80-9", MitRanges(12.5, 50.0, 18.0), kp=40.0, kd=1.0),
        CanServoModel("AK60-6", MitRanges(12.5, 45.0, 15.0), kp=30.0, kd=0.8),
        CanServoModel("AK10-9", MitRanges(12.5, 50.0, 65.0), kp=80.0, kd=2.0),
        CanServoModel("AK70-10", MitRanges(12.5, 50.0, 25.0), kp=50.0, kd=1.2),
    )
}
