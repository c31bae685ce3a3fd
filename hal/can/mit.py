"""The "MIT mode" CAN protocol of quasi-direct-drive actuators (T-Motor/CubeMars AK series and their
many clones): one 8-byte frame per command, one 6-byte reply with the motor's state.

Command (arbitration id = motor id), big-endian bit fields::

    position 16 | velocity 12 | kp 12 | kd 12 | feed-forward torque 12

Reply: ``motor id 8 | position 16 | velocity 12 | torque 12``. Each field is a linear map of
``[-max, max]`` (``[0, max]`` for the gains) onto the unsigned integer range of its width; the maxima
are per model (``hal/can/models.py``). Special frames: enter motor mode (torque on), exit motor mode
(torque off), set the current position as zero.
"""

from __future__ import annotations

from dataclasses import dataclass

ENTER_MOTOR_MODE = bytes([0xFF] * 7 + [0xFC])
EXIT_MOTOR_MODE = bytes([0xFF] * 7 + [0xFD])
SET_ZERO = bytes([0xFF] * 7 + [0xFE])


@dataclass(frozen=True)
class MitRanges:
    """Full-scale values of one actuator model (rad, rad/s, N m, N m/rad, N m s/rad)."""

    p_max: float
    v_max: float
    t_max: float
    kp_max: float = 500.0
    kd_max: float = 5.0


@dataclass(frozen=True)
class MitCommand:
    position: float
    velocity: float
    kp: float
    kd: float
    torque: float


@dataclass(frozen=True)
class MitState:
    motor_id: int
    position: float
    velocity: float
    torque: float


def to_uint(x: float, lo: float, hi: float, bits: int) -> int:
    """Clamp ``x`` to [lo, hi] and quantise it on ``bits`` bits."""
    x = min(max(x, lo), hi)
    return int(round((x - lo) * ((1 << bits) - 1) / (hi - lo)))


def from_uint(u: int, lo: float, hi: float, bits: int) -> float:
    return lo + u * (hi - lo) / ((1 << bits) - 1)


def encode_command(cmd: MitCommand, r: MitRanges) -> bytes:
    p = to_uint(cmd.position, -r.p_max, r.p_max, 16)
    v = to_uint(cmd.velocity, -r.v_max, r.v_max, 12)
    kp = to_uint(cmd.kp, 0.0, r.kp_max, 12)
    kd = to_uint(cmd.kd, 0.0, r.kd_max, 12)
    t = to_uint(cmd.torque, -r.t_max, r.t_max, 12)
    return bytes([p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (kp >> 8), kp & 0xFF,
                  kd >> 4, ((kd & 0xF) << 4) | (t >> 8), t & 0xFF])


def decode_command(data: bytes, r: MitRanges) -> MitCommand:
    if len(data) != 8:
        raise ValueError(f"an MIT command is 8 bytes, got {len(data)}")
    p = (data[0] << 8) | data[1]
    v = (data[2] << 4) | (data[3] >> 4)
    kp = ((data[3] & 0xF) << 8) | data[4]
    kd = (data[5] << 4) | (data[6] >> 4)
    t = ((data[6] & 0xF) << 8) | data[7]
    return MitCommand(from_uint(p, -r.p_max, r.p_max, 16), from_uint(v, -r.v_max, r.v_max, 12),
                      from_uint(kp, 0.0, r.kp_max, 12), from_uint(kd, 0.0, r.kd_max, 12),
                      from_uint(t, -r.t_max, r.t_max, 12))


def encode_state(state: MitState, r: MitRanges) -> bytes:
    p = to_uint(state.position, -r.p_max, r.p_max, 16)
    v = to_uint(state.velocity, -r.v_max, r.v_max, 12)
    t = to_uint(state.torque, -r.t_max, r.t_max, 12)
    return bytes([state.motor_id, p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF])


def decode_state(data: bytes, r: MitRanges) -> MitState:
    if len(data) < 6:
        raise ValueError(f"an MIT reply is 6 bytes, got {len(data)}")
    p = (data[1] << 8) | data[2]
    v = (data[3] << 4) | (data[4] >> 4)
    t = ((data[4] & 0xF) << 8) | data[5]
    return MitState(data[0], from_uint(p, -r.p_max, r.p_max, 16), from_uint(v, -r.v_max, r.v_max, 12),
                    from_uint(t, -r.t_max, r.t_max, 12))
