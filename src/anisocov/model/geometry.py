"""Angles and planar geometry shared by the sensing and avoidance models (Sec. II).

All functions are pure and vectorised: they take NumPy arrays (or floats) and broadcast.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Wrap angles to (-pi, pi].

    angle: any shape [rad] -> same shape [rad].
    """
    a = np.asarray(angle, dtype=float)
    w = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    # mod maps +pi to -pi; the convention here is (-pi, pi].
    return np.where(w <= -np.pi, w + 2.0 * np.pi, w)


def bearing(dx: ArrayLike, dy: ArrayLike, heading: ArrayLike) -> FloatArray:
    """Body-frame bearing phi = wrap(atan2(dy, dx) - heading), as in Sec. II and Eq. (9).

    dx, dy: offsets of the target from the agent [m]; heading: agent's theta [rad].
    Broadcasts; returns angles in (-pi, pi]. At dx = dy = 0 the bearing is -heading
    (atan2(0, 0) = 0), a harmless convention because every caller treats d = 0 separately.
    """
    return wrap_angle(np.arctan2(dy, dx) - np.asarray(heading, dtype=float))


def heading_vector(theta: ArrayLike) -> FloatArray:
    """Unit heading h = [cos theta, sin theta]: (...,) -> (..., 2)."""
    t = np.asarray(theta, dtype=float)
    return np.stack([np.cos(t), np.sin(t)], axis=-1)


def outside_rectangle(points: ArrayLike, width: float, height: float) -> NDArray[np.bool_]:
    """The inside-D test of the rectangle [0, width] x [0, height] (its one home; the compiled
    twin is `guard_kernel._outside`): (..., >=2) points [x, y, ...] -> (...,) True outside."""
    p = np.asarray(points, dtype=float)
    x, y = p[..., 0], p[..., 1]
    return (x < 0) | (x > width) | (y < 0) | (y > height)


def max_abs(x: FloatArray) -> float:
    """max_i |x_i| of an (N,) array, 0.0 for N = 0: np.max(np.abs(x), initial=0.0) as a Python
    float, computed on Python floats for a few entries (the same number without the NumPy
    call overhead; with a NaN, or beyond 16 entries, by NumPy itself)."""
    vals = x.tolist() if x.shape[0] <= 16 else None
    if vals is None or not math.isfinite(sum(vals)):  # many, or a NaN or inf (NumPy rules)
        return float(np.max(np.abs(x), initial=0.0))
    return max(map(abs, vals), default=0.0)
