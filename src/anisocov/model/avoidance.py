"""Conical avoidance functions and their gradients, Eqs. (7)-(14), (20), (24)-(30).

For an agent i and a neighbour j (another agent, or a circular obstacle of radius rho_j) write
p_ij = p_i - p_j, d = |p_ij| - rho_j (the distance to j's surface; rho_j = 0 for agents) and

    v_ij = (min(0, (d^2 - R^2)/(d^2 - r^2)))^2                    (7)   V_ij = 1 - e^-v   (8)
    w_ij = (min(0, (a - phi)/(b - phi) + (a + phi)/(b + phi)))^2  (9)   W_ij = 1 - e^-w   (10)
    P_ij = V W (11),  sigma_ij = clip((|phi| - b)/(a - b), 0, 1)   (12)
    A_ij = sigma P + (1 - sigma) V = V (1 - sigma e^-w)             (13), (14)

with a = alpha, b = beta and phi the bearing of j in the sector that faces it: the forward one if
|phi_F| <= pi/2, otherwise the rear one (phi_B = wrap(phi_F - pi)). The bracket of (9) equals
2 (a b - phi^2)/(b^2 - phi^2), so w > 0 only for b < |phi| < sqrt(a b) (the paper says a).

Gradients follow by the chain rule (verified against finite differences in the tests):

    dA/dq = e^-v (1 - sigma e^-w) dv/dq + V e^-w (sigma w' - sigma') dphi/dq,
    dv/dp_i = Omega (d/|p_ij|) p_ij,  Omega = 4 (R^2 - r^2)(d^2 - R^2)/(d^2 - r^2)^3,
    w' = dw/dphi = -Psi = 16 phi (a b - b^2)(a b - phi^2)/(b^2 - phi^2)^3,
    sigma' = sgn(phi)/(a - b) on b < |phi| < a  (the Appendix drops sgn(phi)),
    dphi/dp_i = [-y_ij, x_ij]/|p_ij|^2,  dphi/dtheta_i = -1,  dA/dp_j = -dA/dp_i (25),
    dA/dtheta_j = 0.

Non-smooth sets (where the functions are continuous but not differentiable, or undefined):
d = r (v blows up; as printed v = 0 inside r), |phi| = beta (w -> inf from above), |phi| = alpha
and |phi| = pi/2. Every function returns finite numbers for finite input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from .geometry import FloatArray, wrap_angle


@dataclass(frozen=True, slots=True)
class AvoidanceParams:
    """Parameters of the conical avoidance functions (Sec. II).

    detection_radius: R [m]; safety_radius: r [m], 0 < r < R;
    half_angle: alpha [rad] in (0, pi/2); beta: [rad] in (0, alpha);
    inside_safety: "printed" keeps v = 0 for d <= r as Eq. (7) is printed (an agent already
    inside r feels nothing); "saturate" treats d <= r as maximal danger, V = 1 (SPEC §3 pitfall).
    """

    detection_radius: float
    safety_radius: float
    half_angle: float
    beta: float
    inside_safety: Literal["printed", "saturate"] = "printed"

    def __post_init__(self) -> None:
        vals = (self.detection_radius, self.safety_radius, self.half_angle, self.beta)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"avoidance parameters must be finite, got {vals}")
        if not 0 < self.safety_radius < self.detection_radius:
            raise ValueError(
                "need 0 < safety_radius r < detection_radius R, got "
                f"r={self.safety_radius}, R={self.detection_radius}"
            )
        if not 0 < self.half_angle < math.pi / 2:
            raise ValueError(f"half_angle must be in (0, pi/2), got {self.half_angle}")
        if not 0 < self.beta < self.half_angle:
            raise ValueError(f"beta must be in (0, half_angle={self.half_angle}), got {self.beta}")


# ---------------------------------------------------------------- distance part, Eqs. (7)-(8)


def v_function(d: ArrayLike, big_r: float, small_r: float) -> FloatArray:
    """v(d) of Eq. (7) as printed: ((d^2 - R^2)/(d^2 - r^2))^2 on r < d < R, else 0."""
    dd = np.asarray(d, dtype=float)
    band = (dd > small_r) & (dd < big_r)
    d2 = dd * dd
    ratio = np.divide(d2 - big_r**2, d2 - small_r**2, out=np.zeros_like(dd), where=band)
    return ratio * ratio


def omega_factor(d: ArrayLike, big_r: float, small_r: float) -> FloatArray:
    """Omega(d) = 4 (R^2 - r^2)(d^2 - R^2)/(d^2 - r^2)^3 on r < d < R, else 0.

    dv/d(d^2) = Omega / 2, so for an agent neighbour dv/dp_i = Omega p_ij (Appendix).
    """
    dd = np.asarray(d, dtype=float)
    band = (dd > small_r) & (dd < big_r)
    d2 = dd * dd
    den = (d2 - small_r**2) ** 3
    num = 4.0 * (big_r**2 - small_r**2) * (d2 - big_r**2)
    return np.divide(num, den, out=np.zeros_like(dd), where=band)


# ----------------------------------------------------------------- angular part, Eqs. (9)-(12)


def w_function(phi: ArrayLike, alpha: float, beta: float) -> FloatArray:
    """w(phi) of Eq. (9): (2 (a b - phi^2)/(b^2 - phi^2))^2 on b < |phi| < sqrt(a b), else 0.

    At |phi| = beta exactly it returns +inf (the limit from above), so W = 1 there.
    """
    p = np.asarray(phi, dtype=float)
    ap = np.abs(p)
    band = (ap > beta) & (ap < math.sqrt(alpha * beta))
    den = beta * beta - p * p
    with np.errstate(over="ignore"):
        b = np.divide(2.0 * (alpha * beta - p * p), den, out=np.zeros_like(p), where=band)
        out = b * b
    return np.where(ap == beta, np.inf, out)


def w_derivative(phi: ArrayLike, alpha: float, beta: float) -> FloatArray:
    """dw/dphi = -Psi = 16 phi (a b - b^2)(a b - phi^2)/(b^2 - phi^2)^3 where w > 0, else 0."""
    p = np.asarray(phi, dtype=float)
    ap = np.abs(p)
    band = (ap > beta) & (ap < math.sqrt(alpha * beta))
    den = (beta * beta - p * p) ** 3
    num = 16.0 * p * (alpha * beta - beta * beta) * (alpha * beta - p * p)
    with np.errstate(over="ignore"):
        return np.divide(num, den, out=np.zeros_like(p), where=band)


def sigma_function(phi: ArrayLike, alpha: float, beta: float) -> FloatArray:
    """Bump sigma(phi) of Eq. (12): 0 for |phi| < b, (|phi| - b)/(a - b) between, 1 beyond a."""
    ap = np.abs(np.asarray(phi, dtype=float))
    return np.clip((ap - beta) / (alpha - beta), 0.0, 1.0)


def sigma_derivative(phi: ArrayLike, alpha: float, beta: float) -> FloatArray:
    """dsigma/dphi = sgn(phi)/(a - b) on b < |phi| < a, else 0 (the sign the Appendix drops)."""
    p = np.asarray(phi, dtype=float)
    ap = np.abs(p)
    band = (ap > beta) & (ap < alpha)
    return np.where(band, np.sign(p) / (alpha - beta), 0.0)


def facing_bearing(offset: ArrayLike, theta: ArrayLike) -> tuple[FloatArray, np.ndarray]:
    """Bearing of a neighbour in the sector that faces it.

    offset: (K, 2) p_j - p_i; theta: (K,) headings of i.
    Returns phi (K,) in [-pi/2, pi/2] and rear (K,) bool (True when measured from theta + pi).
    """
    off = np.asarray(offset, dtype=float)
    phi_f = wrap_angle(np.arctan2(off[..., 1], off[..., 0]) - np.asarray(theta, dtype=float))
    rear = np.abs(phi_f) > np.pi / 2
    phi = np.where(rear, wrap_angle(phi_f - np.pi), phi_f)
    return phi, rear


@dataclass(frozen=True)
class PairAvoidance:
    """Everything agent i knows about its avoidance function w.r.t. K neighbours j.

    Scalars per pair, shape (K,): d (surface distance), phi, rear, sensed (j in S_i), inside
    (d <= r), v, V, w, W, sigma, P, A. Gradients: dA_dpi (K, 2), dA_dthetai (K,), dA_dpj (K, 2)
    = -dA_dpi, dv_dpi (K, 2), dV_dpi (K, 2) = e^-v dv_dpi. For omega_av (32):
    G (K, 2) = dA/dp_i - e^-v dv/dp_i and H (K,) = dA/dtheta_i. away (K, 2): unit vector
    p_ij/|p_ij| (the direction that increases d).
    """

    d: FloatArray
    inside: np.ndarray
    away: FloatArray
    dv_dpi: FloatArray
    phi: FloatArray
    rear: np.ndarray
    sensed: np.ndarray
    v: FloatArray
    V: FloatArray
    w: FloatArray
    W: FloatArray
    sigma: FloatArray
    P: FloatArray
    A: FloatArray
    dA_dpi: FloatArray
    dA_dthetai: FloatArray
    dA_dpj: FloatArray
    dV_dpi: FloatArray
    G: FloatArray
    H: FloatArray


def _pair_arrays(
    p_i: ArrayLike,
    theta_i: ArrayLike,
    p_j: ArrayLike,
    params: AvoidanceParams,
    radius_j: ArrayLike,
    safety_radius: ArrayLike | None,
    detection_radius: ArrayLike | None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """`pair_avoidance`'s inputs as arrays over K pairs: p_i, p_j (K, 2); theta_i, rho_j, r
    and R (K,), the last two defaulting to `params`."""
    pi_ = np.atleast_2d(np.asarray(p_i, dtype=float))
    pj_ = np.atleast_2d(np.asarray(p_j, dtype=float))
    th = np.broadcast_to(np.asarray(theta_i, dtype=float), pi_.shape[:1])
    rho = np.broadcast_to(np.asarray(radius_j, dtype=float), pi_.shape[:1])
    rr = np.broadcast_to(
        np.asarray(params.safety_radius if safety_radius is None else safety_radius, dtype=float),
        pi_.shape[:1],
    )
    big_r = np.broadcast_to(
        np.asarray(
            params.detection_radius if detection_radius is None else detection_radius, dtype=float
        ),
        pi_.shape[:1],
    )

    return pi_, pj_, th, rho, rr, big_r


def _distance_part(
    pij: FloatArray,
    dist_c: FloatArray,
    dist_c2: FloatArray,
    d: FloatArray,
    rr: FloatArray,
    big_r: FloatArray,
    inside_safety: str,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, np.ndarray, np.ndarray]:
    """The distance part of A_ij for K pairs, per-pair r: v_ij of Eq. (7), dv/dp_i, e^(-v),
    V_ij of Eq. (8), which pairs are inside r, and where the gradient factors are formed.
    pij: (K, 2) p_i - p_j; dist_c: (K,) |p_ij|, dist_c2 its square; d: (K,) gap to the
    neighbour's surface; rr, big_r: (K,) r and R."""
    # distance part, per-pair r
    band = (d > rr) & (d < big_r)
    d2 = d * d
    ratio = np.divide(d2 - big_r**2, d2 - rr**2, out=np.zeros_like(d), where=band)
    v = ratio * ratio
    omega = np.divide(
        4.0 * (big_r**2 - rr**2) * (d2 - big_r**2),
        (d2 - rr**2) ** 3,
        out=np.zeros_like(d),
        where=band,
    )
    # dv/dp_i = dv/d(d^2) * 2 d * p_ij/|p_ij| = Omega * (d/|p_ij|) p_ij
    # Outside the band v = 0 identically, so the gradient factors are only formed inside it
    # (there dist_c > r > 0); elsewhere they would be 0 * inf = NaN for |p_ij| ~ 1e-160.
    grad_ok = band & (dist_c2 > 0)
    scale = np.divide(d, dist_c, out=np.zeros_like(d), where=grad_ok)
    dv_dpi = (omega * scale)[:, None] * pij
    ev = np.exp(-v)
    inside = (d <= rr) & (dist_c > 0)
    if inside_safety == "saturate":
        ev = np.where(inside, 0.0, ev)  # v = +inf: V = 1, maximal danger
    V = 1.0 - ev

    return v, dv_dpi, ev, V, inside, grad_ok


def pair_avoidance(
    p_i: ArrayLike,
    theta_i: ArrayLike,
    p_j: ArrayLike,
    params: AvoidanceParams,
    radius_j: ArrayLike = 0.0,
    safety_radius: ArrayLike | None = None,
    detection_radius: ArrayLike | None = None,
) -> PairAvoidance:
    """A_ij of Eq. (13)-(14) and its gradients for K pairs, vectorised.

    p_i: (K, 2); theta_i: (K,); p_j: (K, 2) neighbour positions (obstacle centres);
    radius_j: (K,) or scalar obstacle radius rho_j (0 for agents); safety_radius: (K,) or scalar
    r per pair (defaults to params.safety_radius); detection_radius: (K,) or scalar R of (7)
    per pair (defaults to params.detection_radius; obstacles use a shorter one). A neighbour
    outside S_i gets sigma = 1, so A = 0 (Eq. (14) and the convention of SPEC §3).
    """
    pi_, pj_, th, rho, rr, big_r = _pair_arrays(
        p_i, theta_i, p_j, params, radius_j, safety_radius, detection_radius
    )
    a, b = params.half_angle, params.beta
    pij = pi_ - pj_
    dist_c = np.hypot(pij[:, 0], pij[:, 1])  # no overflow of |p_ij|^2 for |p_ij| ~ 1e155
    dist_c2 = dist_c * dist_c
    d = dist_c - rho
    phi, rear = facing_bearing(-pij, th)
    sensed = (d < big_r) & (np.abs(phi) < a) & (dist_c > 0)

    v, dv_dpi, ev, V, inside, grad_ok = _distance_part(
        pij, dist_c, dist_c2, d, rr, big_r, params.inside_safety
    )

    # angular part
    w = w_function(phi, a, b)
    wp = w_derivative(phi, a, b)
    ew = np.exp(-w)
    wp_ew = np.where(ew > 0, wp * ew, 0.0)
    sig = np.where(sensed, sigma_function(phi, a, b), 1.0)
    sigp = np.where(sensed, sigma_derivative(phi, a, b), 0.0)
    W = 1.0 - ew
    P = V * W
    A = V * (1.0 - sig * ew)

    zeros = np.zeros_like(d)
    dphi_dpi = np.stack(
        [
            np.divide(-pij[:, 1], dist_c2, out=zeros.copy(), where=grad_ok),
            np.divide(pij[:, 0], dist_c2, out=zeros.copy(), where=grad_ok),
        ],
        axis=1,
    )
    ang = V * (sig * wp_ew - sigp * ew)  # coefficient of dphi/dq
    dist_coef = ev * (1.0 - sig * ew)
    dA_dpi = dist_coef[:, None] * dv_dpi + ang[:, None] * dphi_dpi
    dA_dthetai = -ang
    G = dA_dpi - ev[:, None] * dv_dpi
    away = np.divide(pij, dist_c[:, None], out=np.zeros_like(pij), where=dist_c[:, None] > 0)
    return PairAvoidance(
        d=d,
        inside=inside,
        away=away,
        dv_dpi=dv_dpi,
        phi=phi,
        rear=rear,
        sensed=sensed,
        v=v,
        V=V,
        w=w,
        W=W,
        sigma=sig,
        P=P,
        A=A,
        dA_dpi=dA_dpi,
        dA_dthetai=dA_dthetai,
        dA_dpj=-dA_dpi,
        dV_dpi=ev[:, None] * dv_dpi,
        G=G,
        H=dA_dthetai,
    )


def gain_bound(k_u: float, c_star: float, big_r: float, alpha: float) -> float:
    """Lower bound on k_av of Theorem 2: 3 k_u alpha (C* R)^2 / cos(alpha) (≈ 34.9 in Sec. VI)."""
    return 3.0 * k_u * alpha * (c_star * big_r) ** 2 / math.cos(alpha)


def coverage_speed_sup(k_u: float, c_star: float, big_r: float, alpha: float) -> float:
    """sup |u_cov| <= 3 k_u alpha (C* R)^2 of one agent [m/s]: the bound Theorem 2's proof (34)
    puts on a covering neighbour's speed (h' <= 3 C*^2, |dS/dp| integrated as alpha R^2)."""
    return 3.0 * k_u * alpha * (c_star * big_r) ** 2


def pair_gain_bound(
    k_u_j: float, c_star: float, big_r_j: float, alpha_j: float, alpha_i: float
) -> float:
    """Theorem 2's bound on k_av for agent i avoiding a covering agent j of another sensor
    (docs/mixed.md): k_av cos(alpha_i) > sup |u_cov,j|, i.e. 3 k_u,j alpha_j (C* R_j)^2 /
    cos(alpha_i). Equal to `gain_bound` when i and j have the same sensor and gains (the same
    arithmetic, so the same number)."""
    return 3.0 * k_u_j * alpha_j * (c_star * big_r_j) ** 2 / math.cos(alpha_i)
