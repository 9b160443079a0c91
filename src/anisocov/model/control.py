"""Controllers of one agent: local coverage (19), avoidance (22), (32), switching (Theorem 2).

Everything here is a pure function of what agent i may know (SPEC §2-§4): its own pose, the
footprint integrals a_i1, a_i2 of the coverage level it is given, and the neighbours inside its
detection area S_i with their states and current linear velocities u_j. `Neighbours` is the only
way information about other agents reaches `agent_control`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cache
from typing import Literal

import numpy as np

from .avoidance import AvoidanceParams, PairAvoidance, pair_avoidance
from .geometry import FloatArray

COVERAGE, AVOID_FULL, AVOID_LINEAR, TRANSIT = 0, 1, 2, 3
"""Mode codes: (u_cov, w_cov); (u_av, w_av) for 0 < prod sigma < 1; (u_av, w_cov) for
prod sigma = 0; transit to a supervisor waypoint (Sec. V)."""

MODE_NAMES = ("coverage", "avoidance", "avoidance_linear", "transit")


@dataclass(frozen=True)
class Neighbours:
    """What agent i perceives: K neighbours inside S_i (agents or obstacles).

    positions: (K, 2) [m]; headings: (K,) [rad] (0 for obstacles); speeds: (K,) current u_j
    [m/s] (0 for obstacles); radius: (K,) rho_j (0 for agents) [m]; safety: (K,) r per
    neighbour [m] (r for agents, the obstacle clearance for obstacles); omni: (K,) bool or None,
    True for a neighbour found only by the optional proximity ring (outside S_i): it is avoided
    as if it were in the central cone (sigma = 0, A = V); detection: (K,) R of (7) per neighbour
    or None (= R for all; obstacles use clearance + band).
    """

    positions: FloatArray
    headings: FloatArray
    speeds: FloatArray
    radius: FloatArray
    safety: FloatArray
    omni: np.ndarray | None = None
    detection: FloatArray | None = None

    @classmethod
    def none(cls) -> Neighbours:
        z = np.zeros(0)
        return cls(np.zeros((0, 2)), z, z, z, z)

    def __len__(self) -> int:
        return int(self.positions.shape[0])


@dataclass(frozen=True, slots=True)
class ControlGains:
    """k_u, k_omega of (19), k_av of (22), the omega_av saturation [rad/s], the coverage law,
    and the sign function of (22): "sgn" (the paper's) or "smooth", k_av tanh(x / sign_width)
    of the normalised sum x in [-1, 1] (no chattering between +-k_av)."""

    k_u: float
    k_omega: float
    k_av: float
    omega_max: float
    law: Literal["ascent", "printed"] = "ascent"
    sign: Literal["sgn", "smooth"] = "sgn"
    sign_width: float = 0.1


def local_coverage_control(a1: float, a2: float, gains: ControlGains) -> tuple[float, float]:
    """Local coverage law, Eq. (19).

    printed: u = -k_u a_i1, omega = -k_omega a_i2 (drives the rate error (15) to zero, i.e.
    steers towards covered points; see docs/errata.md). ascent (default): u = +k_u a_i1,
    omega = +k_omega a_i2, gradient ascent of the coverage rate -e~_i.
    """
    sign = 1.0 if gains.law == "ascent" else -1.0
    return sign * gains.k_u * a1, sign * gains.k_omega * a2


def team_coverage_control(
    a1: FloatArray,
    a2: FloatArray,
    k_u: FloatArray,
    k_omega: FloatArray,
    law: Literal["ascent", "printed"] = "ascent",
) -> tuple[FloatArray, FloatArray]:
    """Eq. (19) for a mixed team: (N,) u_i = +-k_u,i a_i1, omega_i = +-k_omega,i a_i2 with each
    agent's own gains (arrays (N,)); the sign as in `local_coverage_control`."""
    sign = 1.0 if law == "ascent" else -1.0
    return sign * k_u * a1, sign * k_omega * a2


def avoidance_linear(
    pair: PairAvoidance,
    theta: float,
    k_av: float,
    saturate_inside: bool = False,
    smooth_width: float | None = None,
) -> float:
    """u_av = -k_av sgn(sum_j dV_ij/dp_i . [cos th, sin th]), Eq. (22) with the descent sign.

    dV_ij/dp_i points from i towards j, so the printed (+) sign drives i into j (erratum).
    The sign is evaluated as sgn(sum_j e^(v_min - v_ij) dv_ij/dp_i . h), which is the same number
    times e^(v_min) > 0: near r, v ~ 1e4 and e^-v underflows to 0 in floating point, which would
    otherwise give sgn(0) = 0 and no push exactly where it is needed most.
    With saturate_inside, neighbours already inside their safety radius (d <= r) dominate: the
    agent moves along the heading direction that increases their distance. Returns 0 when the sum
    is exactly zero (no neighbour in r < d < R, or a neighbour exactly abeam). With smooth_width,
    sgn(s) becomes tanh(x / smooth_width), x = s / sum |terms| in [-1, 1].
    """
    h = np.array([math.cos(theta), math.sin(theta)])
    if saturate_inside and np.any(pair.inside):
        s = float(np.sum(pair.away[pair.inside] @ h))
        return k_av * float(np.sign(s))
    along = pair.dv_dpi @ h
    active = along != 0
    if not np.any(active):
        return 0.0
    v = pair.v[active]
    terms = np.exp(v.min() - v) * along[active]
    s = float(np.sum(terms))
    if smooth_width is not None:
        return -k_av * math.tanh(s / float(np.sum(np.abs(terms))) / smooth_width)
    return -k_av * float(np.sign(s))


def avoidance_angular(
    pair: PairAvoidance, u_i: float, theta: float, neigh: Neighbours, omega_max: float
) -> float:
    """omega_av of Eq. (32), over neighbours with 0 < sigma_ij < 1.

    omega_av = (-u_i sum G_ij . h_i + sum u_j G_ij . h_j) / sum H_ij, with G_ij = dA_ij/dp_i -
    e^-v dv/dp_i and H_ij = dA_ij/dtheta_i (chain rule; the printed G drops a factor e^-v). It
    cancels the sigma- and w-terms of dA_i/dt (31), leaving (27). Where |num / den| would exceed
    omega_max (the denominator is ~0) the ratio is saturated at omega_max with the ratio's own
    sign, sgn(num) sgn(den) (sgn(num) when den is exactly 0; 0 if the numerator is 0 too): the
    cancellation is then partial, which the rest of the avoidance law tolerates. The denominator
    sum H_ij is negative whenever the neighbours sit at phi_ij < 0, so the sign of den matters.
    """
    band = (pair.sigma > 0) & (pair.sigma < 1)
    if not np.any(band):
        return 0.0
    g = pair.G[band]
    hi = np.array([math.cos(theta), math.sin(theta)])
    hj = np.column_stack([np.cos(neigh.headings[band]), np.sin(neigh.headings[band])])
    num = -u_i * float(np.sum(g @ hi)) + float(np.sum(neigh.speeds[band] * np.sum(g * hj, axis=1)))
    den = float(np.sum(pair.H[band]))
    if abs(num) >= omega_max * abs(den):
        if num == 0:
            return 0.0
        sign_den = 1.0 if den == 0 else math.copysign(1.0, den)
        return math.copysign(omega_max, num) * sign_den
    return num / den


def switching_mode(pair: PairAvoidance) -> int:
    """Theorem 2: COVERAGE if prod sigma = 1, AVOID_FULL if 0 < prod < 1, AVOID_LINEAR if 0."""
    prod = float(np.prod(pair.sigma)) if pair.sigma.size else 1.0
    if prod >= 1.0:
        return COVERAGE
    if prod > 0.0:
        return AVOID_FULL
    return AVOID_LINEAR


def evaluate_neighbours(
    pose: FloatArray, neigh: Neighbours, params: AvoidanceParams
) -> PairAvoidance:
    """A_ij and gradients of agent i w.r.t. each perceived neighbour (Eqs. (7)-(14))."""
    k = len(neigh)
    return pair_avoidance(
        np.broadcast_to(pose[:2], (k, 2)),
        np.full(k, pose[2]),
        neigh.positions,
        params,
        radius_j=neigh.radius,
        safety_radius=neigh.safety,
        detection_radius=neigh.detection,
    )


def agent_control(
    pose: FloatArray,
    cov: tuple[float, float],
    neigh: Neighbours,
    params: AvoidanceParams,
    gains: ControlGains,
) -> tuple[float, float, int]:
    """(u_i, omega_i, mode) of agent i by the switching law of Theorem 2.

    pose: (3,) own state; cov: (u_cov, omega_cov) from (19); neigh: the neighbours in S_i.
    The numbers of `agent_control_reference`, compiled (`agent_control_compiled`, a sixth of
    its cost) where numba is installed and the inputs are plain finite arrays.
    """
    if len(neigh):
        out = agent_control_compiled(pose, cov, neigh, params, gains)
        if out is not None:
            return out
    return agent_control_reference(pose, cov, neigh, params, gains)


def agent_control_compiled(
    pose: FloatArray,
    cov: tuple[float, float],
    neigh: Neighbours,
    params: AvoidanceParams,
    gains: ControlGains,
) -> tuple[float, float, int] | None:
    """`agent_control_reference` by its compiled twin (`kernels.control.agent_control_fast`),
    given the plain numbers and arrays it takes: the same (u_i, omega_i, mode), or None
    without numba or where the inputs are not plain finite float64 arrays (then the
    reference)."""
    fast = _fast_control()
    if fast is None:
        return None
    return fast(
        pose, cov, neigh.positions, neigh.headings, neigh.speeds, neigh.radius, neigh.safety,
        neigh.omni, neigh.detection, params.detection_radius, params.half_angle, params.beta,
        params.inside_safety == "saturate", gains.k_av, gains.omega_max,
        gains.sign_width if gains.sign == "smooth" else None,
    )  # fmt: skip


@cache
def _fast_control() -> Callable[..., tuple[float, float, int] | None] | None:
    """`kernels.control.agent_control_fast`, imported (numba) on first use; None without
    numba."""
    from .. import kernels

    if not kernels.available():  # numba missing: the reference
        return None
    from ..kernels.control import agent_control_fast

    return agent_control_fast


def agent_control_reference(
    pose: FloatArray,
    cov: tuple[float, float],
    neigh: Neighbours,
    params: AvoidanceParams,
    gains: ControlGains,
) -> tuple[float, float, int]:
    """`agent_control` from `pair_avoidance`, `switching_mode`, `avoidance_linear` and
    `avoidance_angular` (the reference of the compiled path)."""
    u_cov, w_cov = cov
    if len(neigh) == 0:
        return u_cov, w_cov, COVERAGE
    pair = evaluate_neighbours(pose, neigh, params)
    if neigh.omni is not None and np.any(neigh.omni):
        pair = replace(pair, sigma=np.where(neigh.omni, 0.0, pair.sigma))
    mode = switching_mode(pair)
    if mode == COVERAGE:
        return u_cov, w_cov, mode
    u_av = avoidance_linear(
        pair,
        float(pose[2]),
        gains.k_av,
        params.inside_safety == "saturate",
        gains.sign_width if gains.sign == "smooth" else None,
    )
    if mode == AVOID_LINEAR:
        return u_av, w_cov, mode
    return u_av, avoidance_angular(pair, u_av, float(pose[2]), neigh, gains.omega_max), mode
