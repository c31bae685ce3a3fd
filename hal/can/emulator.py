"""Emulated MIT-protocol actuators on a python-can bus (usually the in-process ``virtual`` interface).

Each motor integrates a rotor (inertia, viscous friction) driven by the protocol's impedance law
``tau = kp (p_des - p) + kd (v_des - v) + tau_ff``, clipped to the model's torque range, between
frames; with motor mode off the torque is zero. Faults: ``silence(id)`` stops a motor answering.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import can

from hal.can.mit import (
    ENTER_MOTOR_MODE,
    EXIT_MOTOR_MODE,
    SET_ZERO,
    MitCommand,
    MitState,
    decode_command,
    encode_state,
)
from hal.can.models import CanServoModel


@dataclass
class EmulatedMotor:
    model: CanServoModel
    inertia: float = 0.002  # kg m^2 at the output
    friction: float = 0.05  # N m s/rad
    position: float = 0.0
    velocity: float = 0.0
    torque: float = 0.0
    enabled: bool = False
    command: MitCommand = field(default_factory=lambda: MitCommand(0.0, 0.0, 0.0, 0.0, 0.0))

    def advance(self, dt: float, substep: float = 0.0005) -> None:
        r = self.model.ranges
        while dt > 0:
            h = min(dt, substep)
            c = self.command
            tau = c.kp * (c.position - self.position) + c.kd * (c.velocity - self.velocity) + c.torque
            self.torque = max(-r.t_max, min(r.t_max, tau)) if self.enabled else 0.0
            self.velocity += h * (self.torque - self.friction * self.velocity) / self.inertia
            self.position += h * self.velocity
            dt -= h


class MitEmulator:
    """Answers MIT frames for a set of motor ids on ``bus``, from a background thread."""

    def __init__(self, bus: can.BusABC, motors: dict[int, CanServoModel], master_id: int = 0):
        self.bus = bus
        self.motors = {i: EmulatedMotor(m) for i, m in motors.items()}
        self.master_id = master_id
        self.silent: set[int] = set()
        self._last = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True, name="mit-emulator")

    def __enter__(self) -> MitEmulator:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)

    def silence(self, motor_id: int) -> None:
        self.silent.add(motor_id)

    def _serve(self) -> None:
        while not self._stop.is_set():
            msg = self.bus.recv(0.01)
            now = time.monotonic()
            for motor in self.motors.values():
                motor.advance(min(now - self._last, 0.05))
            self._last = now
            if msg is None or msg.arbitration_id not in self.motors or msg.arbitration_id in self.silent:
                continue
            motor = self.motors[msg.arbitration_id]
            data = bytes(msg.data)
            if data == ENTER_MOTOR_MODE:
                motor.enabled = True
            elif data == EXIT_MOTOR_MODE:
                motor.enabled = False
            elif data == SET_ZERO:
                motor.position = 0.0
            elif len(data) == 8:
                motor.command = decode_command(data, motor.model.ranges)
            else:
                continue
            state = MitState(msg.arbitration_id, motor.position, motor.velocity, motor.torque)
            self.bus.send(can.Message(arbitration_id=self.master_id, data=encode_state(state, motor.model.ranges),
                                      is_extended_id=False))
