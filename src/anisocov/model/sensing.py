"""Anisotropic (camera-like) sensing model, Sec. II, Eqs. (2)-(3).

An agent with pose q_i = [x_i, y_i, theta_i] has a forward footprint SF_i, the open circular
sector of radius R and half-angle alpha around its heading, and a rear footprint SB_i, its mirror
about the body y-axis (axis theta_i + pi). SB_i is a proximity sensor used only for detection and
avoidance; coverage uses SF_i alone.

The apex p = p_i is not part of the sector: the bearing is undefined there and the sensing
function is discontinuous at it, so S_i(q_i, p_i) = 0 (a camera does not see its own lens).
Every function here is pure and vectorised over points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .geometry import FloatArray


@dataclass(frozen=True, slots=True)
class Footprint:
    """Forward sensing sector of one agent (Sec. II).

    radius: R [m] > 0; half_angle: alpha [rad], 0 < alpha < pi/2.
    """

    radius: float
    half_angle: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"radius must be a finite number > 0, got {self.radius}")
        if not (math.isfinite(self.half_angle) and 0 < self.half_angle < math.pi / 2):
            raise ValueError(f"half_angle must be in (0, pi/2), got {self.half_angle}")

    @property
    def max_sensing(self) -> float:
        """sup S = R^2 alpha / (alpha + 2 R^2), the limit at phi = 0, d -> 0 of Eq. (3)."""
        r2 = self.radius**2
        return r2 * self.half_angle / (self.half_angle + 2.0 * r2)


def _offsets(points: ArrayLike, pose: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """dx, dy: (M,) offsets of (M, 2) points from the agent; theta: scalar heading."""
    pts = np.asarray(points, dtype=float)
    q = np.asarray(pose, dtype=float)
    return pts[..., 0] - q[0], pts[..., 1] - q[1], q[2]


def body_bearing(dx: FloatArray, dy: FloatArray, theta: float | FloatArray) -> FloatArray:
    """phi_i = wrap(atan2(dy, dx) - theta) in (-pi, pi], computed in the body frame (no wrap)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.arctan2(c * dy - s * dx, c * dx + s * dy)


def sector_terms(
    dx: FloatArray, dy: FloatArray, theta: float, fp: Footprint, apex: float = 0.0
) -> tuple[np.ndarray, FloatArray, FloatArray]:
    """S_i and dS_i/dq_i for offsets (dx, dy) = p - p_i, restricted to the open sector.

    Returns (inside (M,) bool, s (K,), grad (K, 3)) for the K points inside SF_i, in order.
    The fused form of `sensing_function` and `sensing_gradient` used by the simulation.
    apex >= 0 [m]: points closer than this to the apex count as outside (the grid's apex disc,
    `coverage.sample_footprint`); 0 keeps every point of the open sector.
    """
    d2 = dx * dx + dy * dy
    r2 = fp.radius * fp.radius
    near = (d2 < r2) & (d2 > 0) & (d2 >= apex * apex)
    inside = near.copy()
    dxn, dyn, d2n = dx[near], dy[near], d2[near]
    phi = body_bearing(dxn, dyn, theta)
    a = fp.half_angle
    cone = np.abs(phi) < a
    inside[near] = cone
    dxn, dyn, d2n, phi = dxn[cone], dyn[cone], d2n[cone], phi[cone]
    c1 = r2 - d2n
    c2 = a - phi
    c3 = a + phi
    s = 1.0 / (1.0 / c1 + 1.0 / c2 + 1.0 / c3)
    g1 = (s / c1) ** 2
    ang = (s / c3) ** 2 - (s / c2) ** 2
    grad = np.empty((s.size, 3))
    # dy / d^2 rather than dy * (1 / d^2): the reciprocal overflows for d ~ 1e-160 (inf * 0 = NaN)
    grad[:, 0] = 2.0 * g1 * dxn + ang * (dyn / d2n)
    grad[:, 1] = 2.0 * g1 * dyn - ang * (dxn / d2n)
    grad[:, 2] = -ang
    return inside, s, grad


def constraints(points: ArrayLike, pose: ArrayLike, fp: Footprint) -> tuple[FloatArray, ...]:
    """Constraint functions of Eq. (2) for (M, 2) points and a (3,) pose.

    Returns (c1, c2, c3, d2, phi), each (M,): c1 = R^2 - d^2, c2 = alpha - phi,
    c3 = alpha + phi, d2 = squared distance, phi = body-frame bearing in (-pi, pi].
    """
    dx, dy, theta = _offsets(points, pose)
    d2 = dx * dx + dy * dy
    phi = body_bearing(dx, dy, theta)
    a = fp.half_angle
    return fp.radius**2 - d2, a - phi, a + phi, d2, phi


def forward_sector_mask(points: ArrayLike, pose: ArrayLike, fp: Footprint) -> np.ndarray:
    """Membership of (M, 2) points in the open forward sector SF_i: (M,) bool.

    SF_i = {p : 0 < |p - p_i| < R, |phi_i(p)| < alpha}; its boundary and apex are excluded.
    """
    c1, c2, c3, d2, _ = constraints(points, pose, fp)
    return (c1 > 0) & (c2 > 0) & (c3 > 0) & (d2 > 0)


def rear_sector_mask(points: ArrayLike, pose: ArrayLike, fp: Footprint) -> np.ndarray:
    """Membership in the open rear sector SB_i (mirror of SF_i, axis theta_i + pi): (M,) bool."""
    q = np.asarray(pose, dtype=float)
    return forward_sector_mask(points, np.array([q[0], q[1], q[2] + np.pi]), fp)


def detection_mask(points: ArrayLike, pose: ArrayLike, fp: Footprint) -> np.ndarray:
    """Membership in the detection area S_i = SF_i U SB_i: (M,) bool."""
    return forward_sector_mask(points, pose, fp) | rear_sector_mask(points, pose, fp)


def detects(poses: FloatArray, points: FloatArray, fp: Footprint) -> np.ndarray:
    """Row-wise S_i membership: does the agent at poses[k] detect points[k]? (P,) bool.

    poses: (P, 3); points: (P, 2). The same test as `detection_mask`, for P (agent, point)
    pairs at once: 0 < d < R and |phi| < alpha in the forward or the rear sector.
    """
    dx = points[:, 0] - poses[:, 0]
    dy = points[:, 1] - poses[:, 1]
    d2 = dx * dx + dy * dy
    phi = body_bearing(dx, dy, poses[:, 2])
    a = fp.half_angle
    cone = (np.abs(phi) < a) | (np.abs(phi) > np.pi - a)
    return cone & (d2 < fp.radius * fp.radius) & (d2 > 0)


def detects_each(
    poses: FloatArray, points: FloatArray, radius: FloatArray, half_angle: FloatArray
) -> np.ndarray:
    """`detects` with each row's own sensor (a mixed team, docs/mixed.md): radius, half_angle
    (P,) R and alpha of the agent at poses[k]. (P,) bool."""
    dx = points[:, 0] - poses[:, 0]
    dy = points[:, 1] - poses[:, 1]
    d2 = dx * dx + dy * dy
    phi = body_bearing(dx, dy, poses[:, 2])
    a = half_angle
    cone = (np.abs(phi) < a) | (np.abs(phi) > np.pi - a)
    return cone & (d2 < radius * radius) & (d2 > 0)


def sensing_function(points: ArrayLike, pose: ArrayLike, fp: Footprint) -> FloatArray:
    """S_i(q_i, p), Eq. (3): (M,) values for (M, 2) points; zero outside the open sector.

    S = C1 C2 C3 / (C2 C3 + C1 C3 + C1 C2) with C_k = max(0, c_k), i.e. 1 / B_i inside SF_i.
    It vanishes on the boundary of SF_i, at the apex, and outside; it is finite for every
    finite input.
    """
    c1, c2, c3, d2, _ = constraints(points, pose, fp)
    inside = (c1 > 0) & (c2 > 0) & (c3 > 0) & (d2 > 0)
    num = c1 * c2 * c3
    den = c2 * c3 + c1 * c3 + c1 * c2
    out = np.zeros_like(c1)
    np.divide(num, den, out=out, where=inside)
    return out


def sensing_gradient(points: ArrayLike, pose: ArrayLike, fp: Footprint) -> FloatArray:
    """dS_i/dq_i w.r.t. the agent's state [x_i, y_i, theta_i] (Sec. III): (M, 3).

    Inside SF_i, S = 1 / sum_k 1/c_k, so dS/dq_i = S^2 sum_k c_k^-2 dc_k/dq_i with
    dc1/d(x_i, y_i) = 2 (x - x_i, y - y_i), dphi/dx_i = (y - y_i)/d^2,
    dphi/dy_i = -(x - x_i)/d^2, dphi/dtheta_i = -1, dc2 = -dphi, dc3 = +dphi.
    The factors (S/c_k)^2 lie in [0, 1] and sum to at most 1, so |dS/dtheta_i| <= 1 and
    |dS/dp_i| <= sqrt(4 d^2 + 1/d^2): bounded away from the apex, growing like 1/d towards it
    (where S itself is discontinuous); finite for every finite input; zero outside SF_i.
    """
    pts = np.asarray(points, dtype=float)
    c1, c2, c3, d2, _ = constraints(pts, pose, fp)
    inside = (c1 > 0) & (c2 > 0) & (c3 > 0) & (d2 > 0)
    s = sensing_function(pts, pose, fp)
    q = np.asarray(pose, dtype=float)
    dx = pts[..., 0] - q[0]
    dy = pts[..., 1] - q[1]
    safe = np.where(inside, 1.0, 0.0)
    g1 = np.divide(s, c1, out=np.zeros_like(s), where=inside) ** 2
    g2 = np.divide(s, c2, out=np.zeros_like(s), where=inside) ** 2
    g3 = np.divide(s, c3, out=np.zeros_like(s), where=inside) ** 2
    # Divide directly rather than multiply by 1/d^2: for d ~ 1e-160 the reciprocal overflows to
    # inf while dy/d^2 <= 1/d stays finite (inf * 0 would give NaN).
    dphi_dx = np.divide(dy, d2, out=np.zeros_like(d2), where=inside)
    dphi_dy = np.divide(-dx, d2, out=np.zeros_like(d2), where=inside)
    ang = g3 - g2  # coefficient of dphi: -g2 (from c2) + g3 (from c3)
    grad = np.empty((*c1.shape, 3))
    grad[..., 0] = (g1 * 2.0 * dx + ang * dphi_dx) * safe
    grad[..., 1] = (g1 * 2.0 * dy + ang * dphi_dy) * safe
    grad[..., 2] = -ang * safe
    return grad
