"""Isotropic (disc) sensing of Hussein and Stipanovic (2007), the predecessor of the sector.

I. I. Hussein and D. M. Stipanovic, "Effective coverage control for mobile sensor networks with
guaranteed collision avoidance", IEEE Trans. Control Systems Technology 15(4), 642-657, 2007
(reference [7] of the paper). Their sensor is a bell-shaped polynomial over a disc of radius r
centred on the agent:

    S(q, p) = M / r^4 (r^2 - |p - q|^2)^2   for |p - q| < r,   0 otherwise,

with M = S(q, q) the peak. In polar coordinates around q (d = |p - q|),

    int S dp = 2 pi M / r^4 int_0^r (r^2 - d^2)^2 d dd = pi M r^2 / 3,

so the same sensor is often written with its mass m = int S dp: S = 3 m / (pi r^6) (r^2 - d^2)^2.
(The issue's form M' / (pi r^4) (r^2 - d^2)^2 is the same polynomial with M' = pi M, whose
mass is M' r^2 / 3.) The gradient w.r.t. the agent's position q = (x, y):

    dS/dq = 4 M / r^4 (r^2 - d^2) (p - q),   dS/dtheta = 0,

continuous across |p - q| = r (S is C^1 there), and finite at the centre (no apex: a disc
sensor sees the point it stands on). The heading does not enter: a disc footprint makes the
agent's orientation irrelevant to sensing.

`DiscFootprint.matching` builds the disc that deposits the same int S dp per second as the
scenario's sector SF_i (Eq. (3) of `sensing`), so a comparison between the two sensors is at
equal coverage rate: the lower bound T_lb(f) = f C* |D| / (N int S) is the same for both.
`sector_mass` is that integral of Eq. (3), by Gauss-Legendre quadrature in polar coordinates.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from .geometry import FloatArray
from .sensing import Footprint

RadiusRule = Literal["range", "area", "peak"]
RADIUS_RULES: tuple[str, ...] = ("range", "area", "peak")
"""How `DiscFootprint.matching` picks r for a disc of the sector's int S: "range" r = R (the
same reach), "area" pi r^2 = alpha R^2 (the same footprint area, hence the same mean S), "peak"
S(q, q) = sup S_sector = R^2 alpha / (alpha + 2 R^2) (the same best-point intensity)."""

_QUAD_NODES = 512  # Gauss-Legendre nodes over the range in `sector_mass`


@dataclass(frozen=True, slots=True)
class DiscFootprint:
    """Disc sensing footprint of Hussein and Stipanovic (2007): S = M/r^4 (r^2 - d^2)^2.

    radius: r [m] > 0; peak: M = S at the agent's own position [1/s] > 0.
    """

    radius: float
    peak: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"disc radius must be a finite number > 0, got {self.radius}")
        if not (math.isfinite(self.peak) and self.peak > 0):
            raise ValueError(f"disc peak must be a finite number > 0, got {self.peak}")

    @property
    def mass(self) -> float:
        """int S dp = pi M r^2 / 3 [m^2/s]: the coverage one agent deposits per second."""
        return math.pi * self.peak * self.radius**2 / 3.0

    @property
    def max_sensing(self) -> float:
        """sup S = M, attained at the agent's position."""
        return self.peak

    @classmethod
    def with_mass(cls, radius: float, mass: float) -> DiscFootprint:
        """The disc of radius r whose int S dp is `mass`: M = 3 mass / (pi r^2)."""
        return cls(float(radius), 3.0 * float(mass) / (math.pi * float(radius) ** 2))

    @classmethod
    def matching(cls, fp: Footprint, rule: RadiusRule = "range") -> DiscFootprint:
        """The disc with the sector's int S dp (`sector_mass(fp)`), its radius by `rule`
        (see `RADIUS_RULES`): "range" r = R; "area" r = R sqrt(alpha / pi); "peak"
        r = sqrt(3 int S / (pi sup S_sector))."""
        mass = sector_mass(fp)
        if rule == "range":
            radius = fp.radius
        elif rule == "area":
            radius = fp.radius * math.sqrt(fp.half_angle / math.pi)
        elif rule == "peak":
            radius = math.sqrt(3.0 * mass / (math.pi * fp.max_sensing))
        else:
            raise ValueError(f"radius rule must be one of {', '.join(RADIUS_RULES)}, got {rule!r}")
        return cls.with_mass(radius, mass)


@functools.lru_cache(maxsize=4)
def _legendre(nodes: int) -> tuple[FloatArray, FloatArray]:
    """Gauss-Legendre nodes and weights on [-1, 1], computed once per order. SciPy's
    `roots_legendre` (Newton on an asymptotic start), not NumPy's `leggauss`: the latter solves
    a 512 x 512 eigenproblem through the BLAS, which took 0.2-3.4 s inside a run whose numba
    threads competed with the BLAS threads (an isotropic compare run paid it every time)."""
    from scipy.special import roots_legendre  # here: `validate` and `show` never import scipy

    x, w = roots_legendre(nodes)
    return np.asarray(x, dtype=float), np.asarray(w, dtype=float)


def sector_mass(fp: Footprint, nodes: int = _QUAD_NODES) -> float:
    """int_{SF_i} S dp of the sector's sensing function, Eq. (3) [m^2/s].

    In polar coordinates (d, phi) around the apex, with c1 = R^2 - d^2 and
    c2 c3 = alpha^2 - phi^2, S = c1 (alpha^2 - phi^2) / (alpha^2 - phi^2 + 2 alpha c1). Writing
    K = alpha^2 + 2 alpha c1, S = c1 (1 - 2 alpha c1 / (K - phi^2)), and the bearing integral is
    closed: int_{-alpha}^{alpha} S dphi = c1 (2 alpha - 4 alpha c1 artanh(alpha / sqrt K) /
    sqrt K). What is left, int_0^R d (...) dd, is a smooth integrand up to a c1^2 log c1 term at
    d = R, summed by Gauss-Legendre (relative error ~1e-12 at the default `nodes`;
    tests/test_isotropic.py checks it against scipy's dblquad of Eq. (3) itself).
    """
    x, w = _legendre(nodes)
    big_r, a = fp.radius, fp.half_angle
    d = 0.5 * big_r * (x + 1.0)
    c1 = big_r * big_r - d * d
    sk = np.sqrt(a * a + 2.0 * a * c1)
    bearing = c1 * (2.0 * a - 4.0 * a * c1 * np.arctanh(a / sk) / sk)
    return float(np.sum(0.5 * big_r * w * d * bearing))


def disc_terms(
    dx: FloatArray, dy: FloatArray, fp: DiscFootprint
) -> tuple[np.ndarray, FloatArray, FloatArray]:
    """S and dS/dq for offsets (dx, dy) = p - q, restricted to the open disc d < r.

    Returns (inside (M,) bool, s (K,), grad (K, 3)) for the K points inside, in order; grad
    columns are dS/dx_i, dS/dy_i = 4 M / r^4 (r^2 - d^2) (dx, dy) and dS/dtheta_i = 0. The
    disc's twin of `sensing.sector_terms`.
    """
    r2 = fp.radius * fp.radius
    w = r2 - (dx * dx + dy * dy)
    inside = w > 0
    wi = w[inside]
    k = fp.peak / (r2 * r2)
    s = k * wi * wi
    grad = np.zeros((wi.size, 3))
    grad[:, 0] = 4.0 * k * wi * dx[inside]
    grad[:, 1] = 4.0 * k * wi * dy[inside]
    return inside, s, grad


def disc_sensing_function(points: ArrayLike, pose: ArrayLike, fp: DiscFootprint) -> FloatArray:
    """S(q, p) for (M, 2) points and a pose (2,) or (3,) (the heading is ignored): (M,)."""
    pts = np.asarray(points, dtype=float)
    q = np.asarray(pose, dtype=float)
    r2 = fp.radius * fp.radius
    w = np.maximum(0.0, r2 - (pts[..., 0] - q[0]) ** 2 - (pts[..., 1] - q[1]) ** 2)
    out: FloatArray = fp.peak / (r2 * r2) * w * w
    return out


def disc_sensing_gradient(points: ArrayLike, pose: ArrayLike, fp: DiscFootprint) -> FloatArray:
    """dS/dq w.r.t. [x_i, y_i, theta_i] for (M, 2) points: (M, 3), the last column zero."""
    pts = np.asarray(points, dtype=float)
    q = np.asarray(pose, dtype=float)
    dx = pts[..., 0] - q[0]
    dy = pts[..., 1] - q[1]
    r2 = fp.radius * fp.radius
    w = np.maximum(0.0, r2 - dx * dx - dy * dy)
    k = 4.0 * fp.peak / (r2 * r2)
    grad = np.zeros((*dx.shape, 3))
    grad[..., 0] = k * w * dx
    grad[..., 1] = k * w * dy
    return grad


__all__ = [
    "RADIUS_RULES",
    "DiscFootprint",
    "disc_sensing_function",
    "disc_sensing_gradient",
    "disc_terms",
    "sector_mass",
]
