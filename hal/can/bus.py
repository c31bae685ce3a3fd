"""``ServoBus`` over CAN for MIT-protocol actuators (python-can: SocketCAN, PCAN, slcan, virtual...).

One request/reply per motor per cycle: the protocol has no broadcast and no read-only request, so a
read re-sends each motor's last command (or the exit-motor-mode frame when its torque is off), which
every firmware of this family answers with its state. Every transaction holds the bus lock, drains
stale frames first, waits at most ``timeout`` for the reply, and retries ``retries`` times before
naming the motor that is missing; a frame the adapter refuses (a full transmit queue, bus-off, an
unplugged adapter) is retried the same way and then raised as a ``CommunicationError`` that names the
channel.
"""

from __future__ import annotations

import errno
import threading
import time
from collections.abc import Sequence

import can
import numpy as np

from hal.can.mit import ENTER_MOTOR_MODE, EXIT_MOTOR_MODE, MitCommand, MitState, decode_state, encode_command
from hal.can.models import MODELS, CanServoModel
from hal.description import JointConfig, RobotDescription
from hal.errors import (
    CommunicationError,
    ConfigurationError,
    HardwareError,
    MissingServo,
    PortError,
    PortNotFound,
    PortPermissionDenied,
    TorqueOffNotConfirmed,
)
from hal.interfaces import Clock, ServoBus, WallClock
from hal.types import JointState


def open_can(channel: str, interface: str = "socketcan", bitrate: int = 1_000_000) -> can.BusABC:
    """Open a CAN channel, turning the OS's complaints into errors that say what to do."""
    try:
        return can.Bus(interface=interface, channel=channel, bitrate=bitrate)
    except OSError as exc:
        if exc.errno in (errno.ENODEV, errno.ENOENT, errno.ENXIO):
            raise PortNotFound(channel) from None
        if exc.errno in (errno.EACCES, errno.EPERM):
            raise PortPermissionDenied(channel) from None
        raise PortError(f"cannot open CAN channel {channel} ({interface}): {exc}",
                        f"bring the interface up: `sudo ip link set {channel} up type can bitrate {bitrate}`") from None
    except can.CanError as exc:
        raise PortError(f"cannot open CAN channel {channel} ({interface}): {exc}",
                        "check the adapter and the interface name") from None


class CanServoBus(ServoBus):
    """MIT-mode actuators on one CAN channel, with per-joint calibration from the description."""

    def __init__(self, bus: can.BusABC, joints: Sequence[JointConfig], timeout: float = 0.005, retries: int = 3,
                 channel: str = "can", clock: Clock | None = None):
        self._bus = bus
        self.clock = clock or WallClock()  # stamps JointState: give the Robot's clock
        self._joints = tuple(joints)
        self._models: list[CanServoModel] = []
        for j in self._joints:
            if j.model not in MODELS:
                raise ConfigurationError(channel, f"joint {j.name}.model", j.model, "one of " + ", ".join(MODELS))
            self._models.append(MODELS[j.model])
        self._timeout = timeout
        self._retries = retries
        self._channel = channel
        self._lock = threading.Lock()
        n = len(self._joints)
        self._torque = np.zeros(n, dtype=bool)
        self._last: list[MitCommand | None] = [None] * n
        self._state: list[MitState | None] = [None] * n
        self._closed = False

    @classmethod
    def from_description(cls, description: RobotDescription, channel: str | None = None,
                         interface: str = "socketcan", clock: Clock | None = None) -> CanServoBus:
        port = channel or description.bus.port
        if port is None:
            raise ConfigurationError(description.source, "bus.port", None, "a CAN channel such as \"can0\"")
        return cls(open_can(port, interface, description.bus.baud), description.joints,
                   retries=description.bus.retries, channel=port, clock=clock)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self._joints)

    # --- transactions -------------------------------------------------------------------------

    def _transact(self, index: int, data: bytes) -> MitState:
        joint, model = self._joints[index], self._models[index]
        message = can.Message(arbitration_id=joint.id, data=data, is_extended_id=False)
        refused: can.CanError | None = None
        with self._lock:
            for _ in range(self._retries + 1):
                try:
                    while self._bus.recv(0) is not None:  # stale replies of an earlier, timed-out request
                        pass
                    self._bus.send(message)
                    refused = None
                    deadline = time.monotonic() + self._timeout
                    while (left := deadline - time.monotonic()) > 0:
                        reply = self._bus.recv(left)
                        if reply is not None and len(reply.data) >= 6 and reply.data[0] == joint.id:
                            state = decode_state(bytes(reply.data), model.ranges)
                            self._state[index] = state
                            return state
                except can.CanError as exc:
                    refused = exc
                    time.sleep(self._timeout)  # a full transmit queue drains meanwhile
        if refused is not None:
            raise CommunicationError(
                f"{self._channel}: the CAN adapter refused the frame for motor {joint.id} ({refused})",
                f"check the adapter and the bus: `ip -details link show {self._channel}` should say ERROR-ACTIVE "
                "(BUS-OFF: no motor acknowledges, so check wiring, termination and bitrate)")
        raise MissingServo(joint.id, self._channel,
                           "check power, CAN wiring and termination (120 ohm at both ends), the motor id and the bitrate")

    def _hold_command(self, index: int, servo_position: float) -> MitCommand:
        model = self._models[index]
        return MitCommand(servo_position, 0.0, model.kp, model.kd, 0.0)

    # --- ServoBus -----------------------------------------------------------------------------

    def write_positions(self, goals: np.ndarray) -> None:
        for i, (joint, goal) in enumerate(zip(self._joints, np.asarray(goals, dtype=float), strict=True)):
            if not self._torque[i]:
                continue  # a limp motor ignores goals, as a Dynamixel with torque off does
            cmd = self._hold_command(i, float(joint.to_servo(goal)))
            self._last[i] = cmd
            self._transact(i, encode_command(cmd, self._models[i].ranges))

    def read_state(self) -> JointState:
        states = []
        for i in range(len(self._joints)):
            cmd = self._last[i]
            data = encode_command(cmd, self._models[i].ranges) if self._torque[i] and cmd else EXIT_MOTOR_MODE
            states.append(self._transact(i, data))
        sign = np.array([j.sign for j in self._joints], dtype=float)
        position = np.array([j.to_joint(s.position) for j, s in zip(self._joints, states, strict=True)])
        return JointState(self.clock.now(), position, velocity=sign * np.array([s.velocity for s in states]),
                          effort=sign * np.array([s.torque for s in states]))

    def set_torque(self, enabled: bool, joints: Sequence[str] | None = None) -> None:
        names = self.joint_names
        for name in joints or names:
            i = names.index(name)
            state = self._transact(i, ENTER_MOTOR_MODE if enabled else EXIT_MOTOR_MODE)
            self._torque[i] = enabled
            self._last[i] = self._hold_command(i, state.position) if enabled else None
            if enabled:  # hold where it is instead of jumping to a stale goal
                self._transact(i, encode_command(self._last[i], self._models[i].ranges))

    def close(self) -> None:
        """Exit motor mode on every motor, each confirmed by its reply, then release the channel.

        Every motor is tried even when one fails (a lost or refused frame must not leave the others
        powered); those not confirmed are raised once the channel is released, so the user knows which
        to check by hand.
        """
        if self._closed:
            return
        self._closed = True
        failures: list[tuple[int, HardwareError]] = []
        try:
            for i, joint in enumerate(self._joints):
                try:
                    self._transact(i, EXIT_MOTOR_MODE)
                    self._torque[i] = False
                except HardwareError as exc:
                    failures.append((joint.id, exc))
        finally:
            self._bus.shutdown()
        if failures:
            raise TorqueOffNotConfirmed(self._channel, failures, unit="motor")
