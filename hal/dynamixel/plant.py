"""What the emulated servos move: a swappable "plant" behind the control tables.

The servo emulator keeps registers, rules and faults; a plant keeps the mechanics. Goal-position
writes become ``set_goals``, torque-enable writes ``set_torque``, and present position, velocity and
load registers are filled from ``present``. Joints are addressed by their index in the emulated chain
(0 .. n-1, the order of the robot description), never by servo id, so re-numbering a servo does not
re-wire the mechanics.

Time is explicit: before every instruction (and on idle ticks) the emulator calls ``advance(t)`` with
the time of its clock, in seconds. ``KinematicPlant`` integrates up to ``t``; a physics-backed plant
(e.g. MuJoCo) may step its simulation to ``t``, or, when its own loop drives the clock, treat
``advance`` as a no-op and answer from its latest state.

Protocol (angles in rad from the servo's centre tick, velocity in rad/s, load as a signed fraction of
the stall torque; 1.0 and above is an overload)::

    advance(t: float) -> None
    set_goals(goals: Mapping[int, float]) -> None
    set_torque(enabled: Mapping[int, bool]) -> None
    present(indices: Iterable[int]) -> Mapping[int, PlantState]
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True, slots=True)
class PlantState:
    """One joint as the servo senses it."""

    position: float  # rad from the servo's centre
    velocity: float = 0.0  # rad/s
    load: float = 0.0  # fraction of stall torque, signed


@runtime_checkable
class Plant(Protocol):
    """The mechanics behind an emulated servo chain (see the module docstring)."""

    def advance(self, t: float) -> None:
        """Bring the mechanics to time ``t`` (s, the emulator's clock)."""
        ...

    def set_goals(self, goals: Mapping[int, float]) -> None:
        """New position targets (rad from centre) by joint index."""
        ...

    def set_torque(self, enabled: Mapping[int, bool]) -> None:
        """Holding torque on or off by joint index (off: the joint no longer tracks its goal)."""
        ...

    def present(self, indices: Iterable[int]) -> Mapping[int, PlantState]:
        """Sensed state of the given joints."""
        ...


class KinematicPlant:
    """Each joint slews from present to goal at ``speed`` rad/s while its torque is on.

    ``external_load`` (fraction of stall torque, per joint) is added to the load reading: a way to
    load a joint until it overheats or overloads. Moving joints read a small load in the direction of
    motion (``moving_load``).
    """

    def __init__(self, count: int, speed: float = 6.0, initial: Sequence[float] | None = None,
                 moving_load: float = 0.05):
        self.speed = float(speed)
        self.moving_load = moving_load
        self.position = np.zeros(count) if initial is None else np.array(initial, dtype=float)
        if self.position.shape != (count,):
            raise ValueError(f"initial positions must have {count} entries")
        self.goal = self.position.copy()
        self.velocity = np.zeros(count)
        self.torque = np.zeros(count, dtype=bool)
        self.external_load = np.zeros(count)
        self.time: float | None = None

    def advance(self, t: float) -> None:
        if self.time is None or t <= self.time:
            self.time = t if self.time is None else self.time
            return
        dt = t - self.time
        self.time = t
        step = np.where(self.torque, np.clip(self.goal - self.position, -self.speed * dt, self.speed * dt), 0.0)
        self.position += step
        self.velocity = np.where(self.position == self.goal, 0.0, step / dt)  # arrived: at rest

    def set_goals(self, goals: Mapping[int, float]) -> None:
        for i, g in goals.items():
            self.goal[i] = g

    def set_torque(self, enabled: Mapping[int, bool]) -> None:
        for i, on in enabled.items():
            self.torque[i] = on
            if not on:
                self.velocity[i] = 0.0

    def present(self, indices: Iterable[int]) -> dict[int, PlantState]:
        out = {}
        for i in indices:
            v = float(self.velocity[i])
            load = float(self.external_load[i]) + (self.moving_load * np.sign(v) if v else 0.0)
            out[i] = PlantState(float(self.position[i]), v, load)
        return out
