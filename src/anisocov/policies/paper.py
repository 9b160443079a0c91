"""The paper's policy: coverage law (19), switching avoidance (Theorem 2), supervisor (Sec. V).

`nominal` is the coverage law (19) of each agent from its footprint integrals a_i1, a_i2 (or the
pursuit of its waypoint while it transits); `react` applies the switching law of Theorem 2 to
what the agent perceives inside S_i (`control.agent_control`); `supervise` is the Sec. V check:
every `supervisor.check_period` seconds, when the normalised error stalls, waypoints are chosen
by (23) (`supervisor.select_waypoints`) and the agents jump there (or transit, simulated).
The supervisor is the one centralised layer: it reads the global Q and E.

`printed` is the same policy with the printed sign of (19) (docs/errata.md, erratum 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..model.control import (
    COVERAGE,
    TRANSIT,
    ControlGains,
    agent_control,
    local_coverage_control,
    team_coverage_control,
)
from ..model.coverage import initial_error
from ..model.geometry import FloatArray
from ..model.supervisor import is_stalled, select_waypoints
from .base import Activation, Observation, Percept, Policy, PolicyContext


@dataclass
class Transit:
    """A simulated transit: the waypoint pose (3,) and the time by which it is abandoned [s]."""

    target: FloatArray
    deadline: float


class PaperPolicy(Policy):
    """Law (19) + Theorem 2 switching + Sec. V supervisor, configured by the scenario's
    `[coverage]`, `[avoidance]` and `[supervisor]` sections."""

    name = "paper"

    def __init__(self, ctx: PolicyContext) -> None:
        super().__init__(ctx)
        su = ctx.setup
        self.gains: ControlGains = self._gains(su.gains)
        sup = su.scenario.supervisor
        self.enabled = sup.enabled
        self.check_period = sup.check_period
        self.stall_rate = sup.stall_rate
        self.jump = sup.transit == "jump"
        self.transit_speed = sup.transit_speed
        self.check_every = max(1, round(sup.check_period / ctx.dt))
        self.c_star = su.c_star_field  # C*, or the (ny, nx) map C*(p)
        self.e0 = initial_error(su.grid, self.c_star)
        self.last_check_error = self.e0
        self.transit: dict[int, Transit] = {}

    def _gains(self, gains: ControlGains) -> ControlGains:
        return gains

    _law: tuple[ControlGains, FloatArray] | None = None  # a class default: old checkpoints

    def _law_factors(self) -> FloatArray:
        """(2,) [+-k_u, +-k_omega] of law (19) for the gains now held (`local_coverage_control`
        at a = 1), formed once per gains rather than once per step (issue 27)."""
        law = self._law
        if law is None or law[0] is not self.gains:
            law = self._law = (self.gains, np.array(local_coverage_control(1.0, 1.0, self.gains)))
        return law[1]

    # ----------------------------------------------------------------------- supervisor

    def supervises(self, step: int) -> bool:
        """At multiples of the check period after the start, with no agent in transit (always,
        for a subclass with a `supervise` of its own)."""
        if type(self).supervise is not PaperPolicy.supervise:
            return True
        return self._check_due(step)

    def _check_due(self, step: int) -> bool:
        return self.enabled and step != 0 and step % self.check_every == 0 and not self.transit

    def supervise(self, obs: Observation) -> Activation | None:
        """Sec. V: at multiples of the check period, with no agent in transit, fire when E/E0
        stalls; then choose waypoints for the agents that can move."""
        if not self._check_due(obs.step):
            return None
        err = obs.memory.error()
        e_prev, self.last_check_error = self.last_check_error, err
        if not is_stalled(err, e_prev, self.check_period, self.e0, self.stall_rate, tol=1e-12):
            return None
        su = self.ctx.setup
        movable = np.flatnonzero(obs.active).tolist()
        chosen = select_waypoints(
            obs.memory.shared(), su.grid, obs.poses, movable, su.obstacles, su.footprint,
            self.c_star, su.rules, self.ctx.rng, obs.memory.coverage_rate,
            obs.memory.sees if su.occlusion is not None else None,
        )  # fmt: skip
        if not chosen:
            return None
        jumps: dict[int, FloatArray] = {}
        for i, pose in chosen.items():
            if self.jump:
                jumps[i] = pose
            else:
                dist = float(np.hypot(*(pose[:2] - obs.poses[i, :2])))
                deadline = obs.t + 3.0 * dist / self.transit_speed + 30.0
                self.transit[i] = Transit(pose, deadline)
        return Activation(jumps)

    def _transit_control(self, i: int, pose: FloatArray) -> tuple[float, float, bool]:
        """Pursuit of the waypoint: (u, omega, arrived)."""
        tr = self.transit[i]
        off = tr.target[:2] - pose[:2]
        dist = math.hypot(off[0], off[1])
        dt = self.ctx.dt
        w_max = self.gains.omega_max
        if dist > max(0.1, self.transit_speed * dt):
            err = math.remainder(math.atan2(off[1], off[0]) - pose[2], 2 * math.pi)
            u = self.transit_speed * max(0.0, math.cos(err)) * min(1.0, dist)
            return u, float(np.clip(2.0 * err, -w_max, w_max)), False
        err = math.remainder(tr.target[2] - pose[2], 2 * math.pi)
        if abs(err) > 0.05:
            return 0.0, float(np.clip(err / dt, -w_max, w_max)), False
        return 0.0, 0.0, True

    # -------------------------------------------------------------------------- control

    def nominal(self, obs: Observation) -> FloatArray:
        """(N, 2): law (19) from a_i1, a_i2, or the waypoint pursuit of an agent in transit."""
        a = obs.integrals
        out = np.empty((a.shape[0], 2))  # law (19), vectorised over the agents
        team = self.ctx.setup.team
        if team.uniform_gains:  # (19) as one product: [a_i1, a_i2] * [+-k_u, +-k_omega]
            np.multiply(a[:, 1:3], self._law_factors(), out=out)
        else:  # a mixed team: each agent's own k_u, k_omega (docs/mixed.md)
            out[:, 0], out[:, 1] = team_coverage_control(
                a[:, 1], a[:, 2], team.k_u, team.k_omega, self.gains.law
            )
        for i in list(self.transit) if self.transit else ():
            tu, tw, arrived = self._transit_control(i, obs.poses[i])
            if arrived or obs.t > self.transit[i].deadline:
                del self.transit[i]
            else:
                out[i] = tu, tw
        return out

    def react(
        self, obs: Observation, nominal: FloatArray, percept: Percept
    ) -> tuple[FloatArray, FloatArray, np.ndarray]:
        """Theorem 2: each agent that perceives something switches on its own pose (as
        perceived), its nominal controls and its `Neighbours`; the others keep the nominal."""
        n = nominal.shape[0]
        u = nominal[:, 0].copy()
        w = nominal[:, 1].copy()
        mode = np.empty(n, dtype=np.int8)
        mode.fill(COVERAGE)  # np.full, without its overhead (called every (sub-)step)
        av = self.ctx.setup.avoidance
        team = self.ctx.setup.team
        for i, neigh in percept.neighbours.items():
            if obs.active[i]:
                base = (float(nominal[i, 0]), float(nominal[i, 1]))
                av_i = av if team.uniform_sensor else team.avoidance[i]  # R_i, alpha_i, beta_i
                u[i], w[i], mode[i] = agent_control(percept.seen[i], base, neigh, av_i, self.gains)
        for i in self.transit:
            if mode[i] == COVERAGE:
                mode[i] = TRANSIT
        return u, w, mode


class PrintedPolicy(PaperPolicy):
    """The paper's policy with the printed sign of (19): u = -k_u a_i1, omega = -k_omega a_i2."""

    name = "printed"

    def _gains(self, gains: ControlGains) -> ControlGains:
        return replace(gains, law="printed")


__all__ = ["PaperPolicy", "PrintedPolicy", "Transit"]
