"""Speed and turn-rate bounds of the paper's coverage law (19) in coverage mode, from the
footprint integrals (18) and the sensing function (3) alone (docs/errata.md sections 8, 10):
the default limits `anisocov compare` gives every policy, and the cruise speed of `ours`.
A mixed team (docs/mixed.md): each group's bounds with its own R, alpha and gains
(`coverage_speed_bounds`), the common ones the largest of them.
Pure math on a scenario's numbers."""

from __future__ import annotations

import functools
import math

from ..config.scenario import Scenario
from .priority import max_target


def _sector_terms(rho: float, phi: float, big_r: float, alpha: float) -> tuple[float, float]:
    """(dS/ds, dS/dtheta_i) of Eq. (3) at a point (rho, phi) of SF_i in the agent's polar
    frame: s the agent's displacement along its heading, theta_i its heading.

    S = 1 / (1/c1 + 1/c2 + 1/c3), c1 = R^2 - rho^2, c2 = alpha - phi, c3 = alpha + phi, so
    S_rho = -2 rho S^2 / c1^2 and S_phi = S^2 (1/c3^2 - 1/c2^2). Moving the agent by ds along
    its heading moves the point by (-cos phi, sin phi / rho) ds in (rho, phi); turning it by
    dtheta moves phi by -dtheta.
    """
    c1, c2, c3 = big_r * big_r - rho * rho, alpha - phi, alpha + phi
    s = 1.0 / (1.0 / c1 + 1.0 / c2 + 1.0 / c3)
    s_rho = -2.0 * rho * s * s / (c1 * c1)
    s_phi = s * s * (1.0 / (c3 * c3) - 1.0 / (c2 * c2))
    return -math.cos(phi) * s_rho + math.sin(phi) / rho * s_phi, -s_phi


@functools.lru_cache(maxsize=64)
def sector_gradient_integrals(big_r: float, alpha: float) -> tuple[float, float]:
    """(int_SF |dS/ds| dp, int_SF |dS/dtheta_i| dp) over the forward sector [m, m^2].

    Both integrands are even in phi. The first: adaptive quadrature (scipy dblquad, 1e-9) over
    phi in [0, alpha] in the agent's polar frame, dp = rho drho dphi, doubled; the integrand
    is bounded there (|dS/ds| rho stays finite at the apex) but changes sign inside SF_i. The
    second in closed form: dS/dtheta_i = -S_phi < 0 on phi > 0 (c2 < c3), so the integral is
    2 (F(0) - F(alpha)) = 2 F(0) with F(phi) = int_0^R S rho drho; for g = c2 c3 = alpha^2
    - phi^2 and b = g / (2 alpha), F = (b / 2) (R^2 - b ln(1 + R^2 / b)) (from S = c1 g /
    (g + 2 alpha c1)). R = 6, alpha = pi/6: 1.995 (docs/errata.md section 8) and 9.087.
    """
    from scipy import integrate

    def f(rho: float, phi: float) -> float:
        if rho <= 0.0:
            return 0.0
        return abs(_sector_terms(rho, phi, big_r, alpha)[0]) * rho

    half, _ = integrate.dblquad(f, 0.0, alpha, 0.0, big_r, epsabs=1e-9, epsrel=1e-9)
    b, r2 = 0.5 * alpha, big_r * big_r
    f0 = 0.5 * b * (r2 - b * math.log1p(r2 / b))
    return 2.0 * float(half), 2.0 * f0


def _round_up(x: float, digits: int = 6) -> float:
    """x rounded up to `digits` significant digits (a limit that never cuts the bound)."""
    if x <= 0 or not math.isfinite(x):
        return x
    scale = 10.0 ** (digits - 1 - math.floor(math.log10(x)))
    return math.ceil(x * scale - 1e-9) / scale


def _per_group(scn: Scenario, which: int) -> list[float]:
    """The bound of `coverage_speed_bound` (which = 0) or `coverage_turn_bound` (1) of each
    `[[agents.group]]` with its own R, alpha and gain (docs/mixed.md)."""
    from .team import group_values

    out = []
    for g in group_values(scn):
        gain = g.k_u if which == 0 else g.k_omega
        integral = sector_gradient_integrals(g.radius, g.half_angle)[which]
        out.append(_round_up(gain * 3.0 * scn.coverage.c_star**2 * integral))
    return out


def coverage_speed_bounds(scn: Scenario) -> list[float]:
    """`coverage_speed_bound` of each group of a mixed team, in group order [m/s]."""
    return _per_group(scn, 0)


def coverage_turn_bounds(scn: Scenario) -> list[float]:
    """`coverage_turn_bound` of each group of a mixed team, in group order [rad/s]."""
    return _per_group(scn, 1)


def coverage_speed_bound(scn: Scenario) -> float:
    """The sharp coverage-mode speed bound of the paper's law [m/s] (docs/errata.md sec. 8):

        |u_cov| = k_u |a_i1| <= k_u 3 C*^2 int_SF |dS/ds| dp,

    because 0 <= h'(C* - Q) = 3 (C* - Q)^2 <= 3 C*^2 for Q >= 0 (h(w) = w^3 on w > 0). Paper
    (k_u = 0.535, C* = 1, R = 6, alpha = pi/6): 3.20 m/s. Rounded up to 6 significant digits.
    On the 0.1 m grid the discrete a_i1 may exceed the continuous integral by up to ~20 % at
    adversarial fields (errata sec. 10); the runs' `steps_speed_limited` counts whether the
    limit ever cut it. With a priority map C* is its max (`priority.max_target`).
    """
    if scn.agents.group:  # a mixed team: the largest of its agents' (a common limit cuts none)
        return max(coverage_speed_bounds(scn))
    i_s, _ = sector_gradient_integrals(scn.sensing.radius, scn.sensing.half_angle)
    return _round_up(scn.coverage.k_u * 3.0 * max_target(scn) ** 2 * i_s)


def coverage_turn_bound(scn: Scenario) -> float:
    """|omega_cov| = k_omega |a_i2| <= k_omega 3 C*^2 int_SF |dS/dtheta_i| dp [rad/s], the
    same argument as `coverage_speed_bound` (paper: 1.36 rad/s)."""
    if scn.agents.group:
        return max(coverage_turn_bounds(scn))
    _, i_t = sector_gradient_integrals(scn.sensing.radius, scn.sensing.half_angle)
    return _round_up(scn.coverage.k_omega * 3.0 * max_target(scn) ** 2 * i_t)


def default_turn_limit(scn: Scenario) -> float:
    """The default common turn-rate limit [rad/s]: max(omega_max, `coverage_turn_bound`).

    The paper's law never asks more: its avoidance turn rate (32) is saturated at
    `avoidance.omega_max` (2 rad/s) and its coverage turn rate is bounded by
    `coverage_turn_bound` (1.36 rad/s for the paper). 2 rad/s is also an ordinary turn rate
    for a small wheeled robot."""
    return max(scn.avoidance.omega_max, coverage_turn_bound(scn))


__all__ = [
    "coverage_speed_bound",
    "coverage_speed_bounds",
    "coverage_turn_bound",
    "coverage_turn_bounds",
    "default_turn_limit",
    "sector_gradient_integrals",
]
