"""The gains of a scenario made concrete: k_av of Theorem 2, the control gains and the
avoidance parameters every agent of a uniform team uses (a mixed team's are `team.Team`'s).

k_av is the scenario's `avoidance.k_av` or `avoidance.k_av_margin` times the bound of Theorem
2, k_av > 3 k_u alpha (C* R)^2 / cos(alpha) (`model.avoidance.gain_bound`), with C* the
largest target of a priority map (`priority.max_target`: C*(p) <= its max bounds h' on every
cell) and, for a mixed team, the largest pairwise bound (`team.pairwise_gain_bound`,
docs/mixed.md). It is computed here, not in the configuration, because it needs the map file
and the team.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..model.avoidance import AvoidanceParams, gain_bound
from ..model.control import ControlGains
from .priority import max_target
from .team import pairwise_gain_bound

if TYPE_CHECKING:
    from ..config.scenario import Scenario
    from ..model.sensing import Footprint


def k_av(scn: Scenario) -> float:
    """k_av: the scenario's, or k_av_margin times the bound of Theorem 2."""
    if scn.avoidance.k_av is not None:
        return scn.avoidance.k_av
    if scn.agents.group:  # mixed team: the largest pairwise bound (docs/mixed.md)
        return scn.avoidance.k_av_margin * pairwise_gain_bound(scn)
    c = scn.coverage
    bound = gain_bound(c.k_u, max_target(scn), scn.sensing.radius, scn.sensing.half_angle)
    return scn.avoidance.k_av_margin * bound


def control_gains(scn: Scenario) -> ControlGains:
    """The gains of the laws (19), (22) and (32) for the scenario's agents."""
    return ControlGains(
        scn.coverage.k_u,
        scn.coverage.k_omega,
        k_av(scn),
        scn.avoidance.omega_max,
        scn.coverage.law,
        scn.avoidance.sign,
        scn.avoidance.sign_width,
    )


def avoidance_params(scn: Scenario, fp: Footprint) -> AvoidanceParams:
    """The avoidance functions' parameters (Eqs. (7)-(14)): R, r, alpha, beta, and what
    d <= r means."""
    return AvoidanceParams(
        scn.sensing.radius,
        scn.avoidance.safety_radius,
        fp.half_angle,
        scn.beta,
        scn.avoidance.inside_safety,
    )


__all__ = ["avoidance_params", "control_gains", "k_av"]
