"""Unicycle kinematics, Eq. (1): x' = u cos(theta), y' = u sin(theta), theta' = omega."""

from __future__ import annotations

import numpy as np

from .geometry import FloatArray, wrap_angle


def unicycle_step(poses: FloatArray, u: FloatArray, omega: FloatArray, h: float) -> FloatArray:
    """Exact flow of Eq. (1) over a time h with (u, omega) held constant.

    poses: (N, 3) [x, y, theta]; u, omega: (N,). Returns the (N, 3) poses at t + h, headings
    wrapped to (-pi, pi]. For |omega| h < 1e-9 the arc is a straight segment (the limit).
    N = 0 is allowed (an empty team moves nowhere: (0, 3) in, (0, 3) out); other shapes raise
    ValueError naming the shapes received.
    """
    n = poses.shape[0] if poses.ndim == 2 else -1
    if n < 0 or poses.shape[1] != 3 or np.shape(u) != (n,) or np.shape(omega) != (n,):
        raise ValueError(
            "poses must have shape (N, 3) [x, y, theta] and u, omega shape (N,); got "
            f"poses {poses.shape}, u {np.shape(u)}, omega {np.shape(omega)}"
        )
    x, y, th = poses[:, 0], poses[:, 1], poses[:, 2]
    dth = omega * h
    straight = np.abs(dth) < 1e-9
    safe_w = np.where(straight, 1.0, omega)
    th1 = th + dth
    dx_arc = u / safe_w * (np.sin(th1) - np.sin(th))
    dy_arc = -u / safe_w * (np.cos(th1) - np.cos(th))
    mid = th + 0.5 * dth
    dx = np.where(straight, u * h * np.cos(mid), dx_arc)
    dy = np.where(straight, u * h * np.sin(mid), dy_arc)
    return np.column_stack([x + dx, y + dy, wrap_angle(th1)])
