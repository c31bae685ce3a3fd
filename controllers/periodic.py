"""The periodic signal of spec 2.1, shared by the hexapod's 36-parameter controller and the legged one.

One signal per (amplitude, phase, duty cycle): a square wave over 100 samples of the 1-s period, smoothed by
a circular Gaussian, shifted by the phase. Every operation is element-wise, so a row's signal is
bit-identical whether it is computed alone or in any batch.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

SAMPLES_PER_PERIOD = 100  # 10 ms resolution over the 1 s period
_SMOOTH_HALF_WIDTH = 10
_SMOOTH_SIGMA = 3.0
# floor(100 t) is taken on 100 t + _EPS so that t = k * 0.03 computed in floating point lands on the
# sample it names (0.29 * 100 = 28.999999999999996 would otherwise give sample 28).
_EPS = 1e-9


def _gaussian_kernel() -> np.ndarray:
    j = np.arange(-_SMOOTH_HALF_WIDTH, _SMOOTH_HALF_WIDTH + 1)
    w = np.exp(-(j**2) / (2 * _SMOOTH_SIGMA**2))
    return w / w.sum()


_KERNEL = _gaussian_kernel()


def periodic_signal(amplitude: np.ndarray, phase: np.ndarray, duty: np.ndarray) -> np.ndarray:
    """Spec 2.1 signals for arrays of (a, p, d): a smoothed, phase-shifted square wave per row.

    Returns an array of shape ``amplitude.shape + (100,)`` (one sample per 10 ms of the period).
    """
    a = np.asarray(amplitude, dtype=float)[..., None]
    p = np.asarray(phase, dtype=float)
    d = np.asarray(duty, dtype=float)[..., None]
    i = np.arange(SAMPLES_PER_PERIOD)
    square = np.where(i < np.floor(SAMPLES_PER_PERIOD * d), a, -a)
    # Circular convolution: smoothed[k] = sum_j w_j square[k - j], j = -10..10 (kernel is symmetric).
    smoothed = np.zeros_like(square)
    for w, j in zip(_KERNEL, range(-_SMOOTH_HALF_WIDTH, _SMOOTH_HALF_WIDTH + 1), strict=True):
        smoothed += w * np.roll(square, j, axis=-1)
    shift = np.floor(SAMPLES_PER_PERIOD * p).astype(int)
    index = (i + shift[..., None]) % SAMPLES_PER_PERIOD
    return np.take_along_axis(smoothed, index, axis=-1)


def sample_index(times: np.ndarray | float) -> np.ndarray:
    """Sample of the 100-sample period that time ``t`` (s) reads: floor(100 t) mod 100."""
    t = np.asarray(times, dtype=float)
    return np.floor(SAMPLES_PER_PERIOD * t + _EPS).astype(int) % SAMPLES_PER_PERIOD


def check_params(params: np.ndarray | Iterable[float], size: int, name: str) -> np.ndarray:
    """Parameter rows as an (N, size) float array, refused unless finite and in [0, 1]."""
    p = np.asarray(params, dtype=float)
    p = p.reshape(1, -1) if p.ndim < 2 else p
    if p.ndim != 2 or p.shape[1] != size:
        raise ValueError(f"{name} takes {size} parameters per row, got shape {np.shape(params)}")
    if not np.all(np.isfinite(p)) or p.min() < 0 or p.max() > 1:
        raise ValueError(f"{name} parameters must lie in [0, 1]")
    return p
