"""Mixed teams: each agent's own sensor, gains and limits, resolved from `[[agents.group]]`.

A `Team` holds per-agent arrays (N,) in agent order (agents are numbered group by group); a
scenario without groups, or whose groups repeat the scenario-wide values, is *uniform* and the
loop then runs the scalar code paths it always ran (bit-identical results). The safety radius r
stays one number for the whole team (pairs, the guard and the waypoint rules use it).

Theorem 2's gain condition generalised to pairs (docs/mixed.md): agent i avoiding a covering
neighbour j needs k_av cos(alpha_i) > sup |u_cov,j| = 3 k_u,j alpha_j (C* R_j)^2, so the common
k_av must exceed the largest pairwise bound over ordered pairs of distinct agents
(`pairwise_gain_bounds`, `pairwise_gain_bound`). Pure functions of a scenario.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..model.avoidance import AvoidanceParams, coverage_speed_sup, pair_gain_bound
from ..model.geometry import FloatArray
from ..model.sensing import Footprint

if TYPE_CHECKING:  # the scenario imports this module for its k_av default
    from ..config.scenario import Scenario


@dataclass(frozen=True)
class GroupValues:
    """The resolved values of one group (absent keys: the scenario-wide ones).

    count; radius R [m]; half_angle alpha [rad]; beta [rad]; k_u, k_omega of (19);
    max_speed [m/s] and max_turn_rate [rad/s] (None: no limit)."""

    count: int
    radius: float
    half_angle: float
    beta: float
    k_u: float
    k_omega: float
    max_speed: float | None
    max_turn_rate: float | None


def group_values(scn: Scenario) -> list[GroupValues]:
    """Each `[[agents.group]]` resolved; one group of agents.count without groups."""
    sen, cov, pol, av = scn.sensing, scn.coverage, scn.policy, scn.avoidance

    def pick(v: float | None, default: float | None) -> float | None:
        return default if v is None else v

    if not scn.agents.group:
        one = GroupValues(
            scn.agents.count, sen.radius, sen.half_angle, scn.beta, cov.k_u, cov.k_omega,
            pol.max_speed, pol.max_turn_rate,
        )  # fmt: skip
        return [one]
    out = []
    for g in scn.agents.group:
        alpha = sen.half_angle if g.half_angle is None else g.half_angle
        # beta: the common avoidance.beta when set, else alpha_i / 2 (as Scenario.beta)
        beta = av.beta if av.beta is not None else alpha / 2
        out.append(
            GroupValues(
                g.count,
                sen.radius if g.radius is None else g.radius,
                alpha,
                beta,
                cov.k_u if g.k_u is None else g.k_u,
                cov.k_omega if g.k_omega is None else g.k_omega,
                pick(g.max_speed, pol.max_speed),
                pick(g.max_turn_rate, pol.max_turn_rate),
            )
        )
    return out


def pairwise_gain_bounds(scn: Scenario) -> FloatArray:
    """(G, G) matrix B[g, h] = sup |u_cov| of an agent of group h / cos(alpha of group g): the
    Theorem 2 bound on k_av for an agent of group g avoiding a covering agent of group h
    (`avoidance.pair_gain_bound`)."""
    from .priority import max_target  # C*(p) <= its max bounds h' on every cell

    gv = group_values(scn)
    c = max_target(scn)
    return np.array(
        [[pair_gain_bound(h.k_u, c, h.radius, h.half_angle, g.half_angle) for h in gv] for g in gv]
    )


def pairwise_gain_bound(scn: Scenario) -> float:
    """The largest pairwise bound over ordered pairs (i, j) of distinct agents (an entry
    (g, g) counts when group g has two agents or more); a team of one agent: its own bound.
    A uniform team gives `avoidance.gain_bound` exactly (the same arithmetic)."""
    gv = group_values(scn)
    b = pairwise_gain_bounds(scn)
    vals = [
        float(b[g, h]) for g in range(len(gv)) for h in range(len(gv)) if g != h or gv[g].count >= 2
    ]
    return max(vals) if vals else float(b[0, 0])


@dataclass(frozen=True)
class Team:
    """Per-agent values (N,) of a team, in agent order.

    radius: R_i [m]; half_angle: alpha_i [rad]; beta: beta_i [rad]; k_u, k_omega: gains of
    (19); max_speed [m/s], max_turn_rate [rad/s]: limits (inf: none); group: (N,) group index;
    footprints: each agent's sector; avoidance: each agent's `AvoidanceParams` (R_i, the common
    r, alpha_i, beta_i); base: the scenario-wide footprint ([sensing]).
    uniform_sensor / uniform_gains / uniform_limits: every agent has the scenario-wide value
    (the loop then takes its scalar paths); coverage_speed: sup |u_cov,i| = 3 k_u,i alpha_i
    (C* R_i)^2, the bound of Theorem 2's proof (34).
    """

    radius: FloatArray
    half_angle: FloatArray
    beta: FloatArray
    k_u: FloatArray
    k_omega: FloatArray
    max_speed: FloatArray
    max_turn_rate: FloatArray
    group: np.ndarray
    footprints: tuple[Footprint, ...]
    avoidance: tuple[AvoidanceParams, ...]
    base: Footprint
    uniform_sensor: bool
    uniform_gains: bool
    uniform_limits: bool
    coverage_speed: FloatArray

    @property
    def n(self) -> int:
        return int(self.radius.shape[0])

    @property
    def uniform(self) -> bool:
        """Every agent as the scenario-wide values: the loop runs exactly as without groups."""
        return self.uniform_sensor and self.uniform_gains and self.uniform_limits

    def coverage_footprints(self, sensor: object) -> tuple[Footprint, ...] | None:
        """Each agent's footprint for the deposit (4), or None when every agent deposits with
        `sensor`: a uniform team, or a policy that brings its own sensor (not the [sensing]
        sector), which then is the same for every agent."""
        if self.uniform_sensor or sensor != self.base:
            return None
        return self.footprints


def build_team(scn: Scenario) -> Team:
    """The `Team` of a scenario (agents numbered group by group)."""
    gv = group_values(scn)
    inf = math.inf

    def each(values: list[float]) -> FloatArray:
        return np.repeat(np.array(values, dtype=float), [g.count for g in gv])

    sen, cov, pol = scn.sensing, scn.coverage, scn.policy
    base = Footprint(sen.radius, sen.half_angle)
    fps = [Footprint(g.radius, g.half_angle) for g in gv]
    r, inside = scn.avoidance.safety_radius, scn.avoidance.inside_safety
    avs = [AvoidanceParams(g.radius, r, g.half_angle, g.beta, inside) for g in gv]
    counts = [g.count for g in gv]
    from .priority import max_target

    c = max_target(scn)
    speed = [coverage_speed_sup(g.k_u, c, g.radius, g.half_angle) for g in gv]
    return Team(
        radius=each([g.radius for g in gv]),
        half_angle=each([g.half_angle for g in gv]),
        beta=each([g.beta for g in gv]),
        k_u=each([g.k_u for g in gv]),
        k_omega=each([g.k_omega for g in gv]),
        max_speed=each([inf if g.max_speed is None else g.max_speed for g in gv]),
        max_turn_rate=each([inf if g.max_turn_rate is None else g.max_turn_rate for g in gv]),
        group=np.repeat(np.arange(len(gv), dtype=np.int32), counts),
        footprints=tuple(f for f, k in zip(fps, counts, strict=True) for _ in range(k)),
        avoidance=tuple(a for a, k in zip(avs, counts, strict=True) for _ in range(k)),
        base=base,
        uniform_sensor=all(
            g.radius == sen.radius and g.half_angle == sen.half_angle and g.beta == scn.beta
            for g in gv
        ),
        uniform_gains=all(g.k_u == cov.k_u and g.k_omega == cov.k_omega for g in gv),
        uniform_limits=all(
            g.max_speed == pol.max_speed and g.max_turn_rate == pol.max_turn_rate for g in gv
        ),
        coverage_speed=each(speed),
    )


__all__ = [
    "GroupValues",
    "Team",
    "build_team",
    "group_values",
    "pairwise_gain_bound",
    "pairwise_gain_bounds",
]
