"""Behaviour descriptors and validity (spec 3.1-3.3), computed the same way for batched episodes and
for trajectories recorded through the HAL, from arrays with a leading episode axis."""

from __future__ import annotations

import math

import numpy as np

ORIENTATION_THRESHOLD = 0.005 * math.pi
FLY_AWAY_HEIGHT = 0.5  # m: the body above this height has left the ground for good
MAX_SPEED = 50.0  # rad/s or m/s: any generalised velocity above this means the simulation diverged
FLIPPED = 0.0  # cosine of the body's tilt below which it has turned over (tilted past 90 degrees)
ENDPOINT_TIME = 3.0


def quat_to_rpy(quat: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (Z-Y-X Euler angles) of unit quaternions (..., 4) in MuJoCo's (w, x, y, z) order."""
    w, x, y, z = np.moveaxis(np.asarray(quat, dtype=float), -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def upright(quat: np.ndarray) -> np.ndarray:
    """Cosine of the tilt of bodies with unit quaternions (..., 4) (w, x, y, z): the vertical component of
    their up axis, 1 level, 0 on a side, -1 upside down."""
    _, x, y, _ = np.moveaxis(np.asarray(quat, dtype=float), -1, 0)
    return 1 - 2 * (x * x + y * y)


def quat_relative(q0: np.ndarray, q: np.ndarray) -> np.ndarray:
    """conj(q0) * q for quaternions (..., 4): the rotation from the start attitude q0 to q."""
    w0, x0, y0, z0 = np.moveaxis(np.asarray(q0, dtype=float), -1, 0)
    w0, x0, y0, z0 = w0[..., None], x0[..., None], y0[..., None], z0[..., None]
    x0, y0, z0 = -x0, -y0, -z0
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack([
        w0 * w - x0 * x - y0 * y - z0 * z,
        w0 * x + x0 * w + y0 * z - z0 * y,
        w0 * y - x0 * z + y0 * w + z0 * x,
        w0 * z + x0 * y - y0 * x + z0 * w,
    ], axis=-1)


def planar_displacement(p0: np.ndarray, yaw0: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Horizontal displacement (..., T, 2) of positions p (..., T, 3) from p0 (..., 3), expressed in the
    start heading's frame (x = forward at the start)."""
    d = np.asarray(p)[..., :2] - np.asarray(p0)[..., None, :2]
    c, s = np.cos(yaw0)[..., None], np.sin(yaw0)[..., None]
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def duty_factor(contacts: np.ndarray, present: np.ndarray | None = None) -> np.ndarray:
    """Fraction of samples each foot touches the ground, rounded to 0.01; (N, legs, T) -> (N, legs), any
    number of legs. Missing legs (``present`` False) give 0."""
    df = np.round(np.asarray(contacts, dtype=float).mean(axis=-1), 2)
    if present is not None:
        df = df * np.asarray(present, dtype=bool)
    return df


def orientation(rpy: np.ndarray) -> np.ndarray:
    """Spec 3.2: fractions of samples with roll, pitch, yaw above +0.005 pi and below -0.005 pi, angles
    relative to the start attitude; (N, T, 3) -> (N, 6) ordered roll+, roll-, pitch+, pitch-, yaw+, yaw-."""
    a = np.asarray(rpy, dtype=float)
    above = (a > ORIENTATION_THRESHOLD).mean(axis=-2)
    below = (a < -ORIENTATION_THRESHOLD).mean(axis=-2)
    return np.stack([above, below], axis=-1).reshape(a.shape[0], 6)


def endpoint_index(times: np.ndarray, at: float = ENDPOINT_TIME) -> int:
    """Index of the sample closest to time ``at`` (the last one for shorter episodes)."""
    return int(np.argmin(np.abs(np.asarray(times) - at)))


def alive(torso_touched: np.ndarray, legs_touched: np.ndarray, heights: np.ndarray, uprights: np.ndarray,
          speeds: np.ndarray, finite: np.ndarray, fly_away_height: float = FLY_AWAY_HEIGHT) -> np.ndarray:
    """The negation of spec 3.1's "dead": the body touched the ground, two legs touched each other, the
    robot turned over or flew away (its body above ``fly_away_height``, m: the hexapod's 0.5, a taller
    robot's its resting height plus 0.5), or the simulation diverged (non-finite state or absurd speed).
    Contacts and finiteness per episode (N,), as the contact sensors saw them at any physics step;
    heights, uprightness (``upright``) and speeds over samples (N, T)."""
    return (~np.asarray(torso_touched, dtype=bool) & ~np.asarray(legs_touched, dtype=bool)
            & np.all(np.asarray(heights) < fly_away_height, axis=-1)
            & np.all(np.asarray(uprights) > FLIPPED, axis=-1)
            & np.all(np.asarray(speeds) < MAX_SPEED, axis=-1) & np.asarray(finite, dtype=bool))
