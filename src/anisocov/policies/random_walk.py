"""The `random` baseline: a random walk at constant speed that bounces off the walls, the
obstacles' clearances and (as perceived) the other agents; the floor every strategy must beat.

Each agent i keeps a goal heading theta*_i (initially its own heading). At the events of a
Poisson process of rate `turn_rate_hz` (the waiting times are exponential, drawn from the run's
generator `ctx.rng`, agent by agent) theta*_i is replaced by a uniform draw on (-pi, pi]. The
agent turns toward theta*_i with a bounded rate and drives at the constant speed s:

  omega = clip(k_turn wrap(theta* - theta), -w_max, w_max),   u = s max(cos(theta* - theta), 0),

so it slows only while its heading is more than 90 degrees off (it then turns on the spot);
s = `speed` capped by `policy.max_speed`, w_max = `policy.max_turn_rate` or else `turn_cap`.

Bounce (specular reflection, `bounce_heading`): when the agent is within a band of width

  b = margin + s / w_max + s / k_turn

of a wall of D or of an obstacle's clearance circle (radius + `obstacles.clearance`) and its goal
direction points outward (toward the wall or obstacle), the goal direction is reflected about
the nearest such boundary, d <- d - 2 (d.n) n with n the inward unit normal, and slid along any
other near boundary it would still point toward (a corner, a corridor narrower than two bands:
reflecting off both in turn would send it back and forth on the spot). b bounds the outward
travel while the heading turns round: with the heading at angle beta0 toward the boundary and
a goal not toward it, it travels at most
int_0^beta0 s sin(beta) / min(k_turn (beta + beta0), w_max) dbeta <= s / w_max + s pi / (4 k_turn)
outward, so the agent stays `margin` clear of the boundary without the loop's guard
(tests/test_random_policy.py counts the guard's interventions). With `bounce_agents`, an agent
perceived inside S_i (`percept.neighbours[i]`, `react`) closer than r + b and ahead of the goal
direction reflects the goal about the line of centres in the same way: local, sensed only.
"""

from __future__ import annotations

import math

import numpy as np

from ..config.policy_options import RandomOptions
from ..model.control import COVERAGE
from ..model.geometry import FloatArray, wrap_angle
from .base import Observation, Percept, Policy, PolicyContext


def reflect(direction: FloatArray, normal: FloatArray) -> FloatArray:
    """(2,) specular reflection d - 2 (d.n) n of a direction about a line with unit normal n."""
    out: FloatArray = direction - 2.0 * float(direction @ normal) * normal
    return out


def bounce_heading(
    pos: FloatArray,
    heading: float,
    width: float,
    height: float,
    obstacles: FloatArray,
    clearance: float,
    band: float,
) -> tuple[float, bool]:
    """(heading, bounced): the goal heading [rad] bounced off the boundaries of D within
    `band` of pos (2,): the walls of [0, width] x [0, height] and the circles radius +
    clearance around the (K, 3) obstacles [cx, cy, radius].

    If the goal points toward one of them (d.n < 0, n the inward normal), it is reflected off
    the nearest such boundary, then slid along (d <- d - (d.n) n) any other near boundary it
    still points toward: in a corridor narrower than two bands the agent goes on along it
    instead of reflecting back and forth, and in a corner it leaves along one wall. Where
    nothing is left (a pinch), the sum of the near boundaries' inward normals."""
    d = np.array([math.cos(heading), math.sin(heading)])
    near: list[tuple[float, FloatArray]] = []
    x, y = float(pos[0]), float(pos[1])
    for gap, inward in (
        (x, (1.0, 0.0)),
        (width - x, (-1.0, 0.0)),
        (y, (0.0, 1.0)),
        (height - y, (0.0, -1.0)),
    ):
        if gap < band:
            near.append((gap, np.array(inward)))
    for cx, cy, rad in obstacles.tolist():  # plain floats: the arrays only for near ones
        ox, oy = x - cx, y - cy
        dist = math.hypot(ox, oy)
        if dist - (rad + clearance) < band and dist > 1e-12:
            near.append((dist - (rad + clearance), np.array([ox, oy]) / dist))
    hits = [b for b in near if float(d @ b[1]) < 0]
    if not hits:
        return heading, False
    first = min(hits, key=lambda b: b[0])
    d = reflect(d, first[1])
    for _, n in sorted(near, key=lambda b: b[0]):
        if float(d @ n) < 0:
            d = d - float(d @ n) * n
    length = math.hypot(d[0], d[1])
    if length < 1e-9 or any(float(d @ n) < -1e-9 * length for _, n in near):
        d = np.sum([n for _, n in near], axis=0)
        if math.hypot(d[0], d[1]) < 1e-12:
            d = first[1]
    return math.atan2(d[1], d[0]), True


class RandomPolicy(Policy):
    """Random headings at Poisson times, constant speed, bounces (module docstring).

    Counters: turns (N,) random headings drawn, bounces (N,) reflections applied."""

    name = "random"
    Options = RandomOptions

    def __init__(self, ctx: PolicyContext) -> None:
        from . import options_of

        super().__init__(ctx)
        self.opts: RandomOptions = options_of(ctx, "random")
        scn = ctx.setup.scenario
        pol = scn.policy
        self.speed = min(self.opts.speed, pol.max_speed or math.inf)
        self.w_max = pol.max_turn_rate if pol.max_turn_rate is not None else self.opts.turn_cap
        self.width = scn.domain.width
        self.height = scn.domain.height
        self.obstacles = np.asarray(ctx.setup.obstacles, dtype=float).reshape(-1, 3)
        self.clearance = scn.obstacles.clearance
        self.band = self.opts.margin + self.speed / self.w_max + self.speed / self.opts.k_turn
        n = ctx.n
        self.goal: FloatArray = np.full(n, np.nan)
        self.next_turn: FloatArray = np.full(n, np.nan)
        self.turns = np.zeros(n, dtype=np.int64)
        self.bounces = np.zeros(n, dtype=np.int64)

    def _wait(self) -> float:
        """An exponential waiting time [s] of the Poisson process (inf at rate 0)."""
        rate = self.opts.turn_rate_hz
        return float(self.ctx.rng.exponential(1.0 / rate)) if rate > 0 else math.inf

    def _bounce(self, i: int, pos: FloatArray) -> None:
        goal, hit = bounce_heading(
            pos, float(self.goal[i]), self.width, self.height, self.obstacles, self.clearance,
            self.band,
        )  # fmt: skip
        if hit:
            self.goal[i] = goal
            self.bounces[i] += 1

    def _controls(self, theta: FloatArray, goal: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(u, omega) toward the goal headings, each (N,)."""
        err = wrap_angle(goal - theta)
        w = np.clip(self.opts.k_turn * err, -self.w_max, self.w_max)
        u = self.speed * np.maximum(np.cos(err), 0.0)
        return u, w

    def nominal(self, obs: Observation) -> FloatArray:
        """(N, 2): draw the headings due by obs.t, bounce, steer toward the goal headings."""
        n = obs.poses.shape[0]
        for i in range(n):
            if not obs.active[i]:
                continue
            if math.isnan(self.goal[i]):
                self.goal[i] = obs.poses[i, 2]
                self.next_turn[i] = obs.t + self._wait()
            while obs.t >= self.next_turn[i]:
                self.goal[i] = float(self.ctx.rng.uniform(-math.pi, math.pi))
                self.next_turn[i] += self._wait()
                self.turns[i] += 1
            self._bounce(i, obs.poses[i, :2])
        goal = np.where(np.isnan(self.goal), obs.poses[:, 2], self.goal)
        u, w = self._controls(obs.poses[:, 2], goal)
        out = np.column_stack([u, w])
        out[~np.asarray(obs.active, dtype=bool)] = 0.0
        return out

    def react(
        self, obs: Observation, nominal: FloatArray, percept: Percept
    ) -> tuple[FloatArray, FloatArray, np.ndarray]:
        """Bounce off the agents perceived inside S_i that are closer than r + band and lie
        ahead of the goal direction; the others keep the nominal controls."""
        u = np.array(nominal[:, 0], dtype=float)
        w = np.array(nominal[:, 1], dtype=float)
        mode = np.full(u.shape[0], COVERAGE, dtype=np.int8)
        if not self.opts.bounce_agents:
            return u, w, mode
        for i, neigh in percept.neighbours.items():
            if not obs.active[i] or math.isnan(self.goal[i]):
                continue
            me = percept.seen[i]
            d = np.array([math.cos(self.goal[i]), math.sin(self.goal[i])])
            hit = False
            for pos, rad, safe in zip(neigh.positions, neigh.radius, neigh.safety, strict=True):
                if rad > 0:  # an obstacle: bounced off in nominal()
                    continue
                off = me[:2] - pos
                dist = math.hypot(off[0], off[1])
                if dist < safe + self.band and dist > 1e-12 and float(d @ off) < 0:
                    d = reflect(d, off / dist)
                    hit = True
            if hit:
                self.goal[i] = math.atan2(d[1], d[0])
                self.bounces[i] += 1
                ui, wi = self._controls(np.array([me[2]]), np.array([self.goal[i]]))
                u[i], w[i] = ui[0], wi[0]
        return u, w, mode


__all__ = ["RandomOptions", "RandomPolicy", "bounce_heading", "reflect"]
