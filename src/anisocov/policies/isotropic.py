"""The `isotropic` baseline: Hussein-Stipanovic effective coverage with a disc footprint.

Source: I. I. Hussein and D. M. Stipanovic, "Effective coverage control for mobile sensor
networks with guaranteed collision avoidance", IEEE Trans. Control Systems Technology 15(4),
642-657, 2007 (reference [7] of the paper, its isotropic predecessor). docs/baselines/isotropic.md
gives the equations, the choices made here and measured results.

Sensor. Each agent deposits coverage with the disc S = M/r^4 (r^2 - |p - p_i|^2)^2
(`sensing_disc.DiscFootprint`), chosen by `coverage_sensor` to have the same int S dp as the
scenario's sector SF_i (so both sensors cover at the same rate and share the lower bound
T_lb); its radius by `[policy.isotropic] radius_rule` (default "area": pi r^2 = alpha R^2,
the sector's area, so the two footprints differ in shape only; "range": r = R). Perception
(what lies inside S_i, the guard) keeps the sector: only the coverage deposit changes.

Law. Single-integrator gradient ascent of the coverage rate (Hussein-Stipanovic's nominal law):

    v_i = k int_D h'(C* - Q_i(t, p)) dS/dp_i (p_i, p) dp          (a velocity in R^2),

with h of Sec. II and Q_i the level agent i is given (`obs.memory.level(i)`). Because
dS/dtheta = 0 for the disc, the engine's a_i1 of (18) is only the heading projection of this
vector; the policy computes both components itself from the disc's sample at its pose
(compiled, `kernels.sensing_disc`, unless `simulation.kernel = "numpy"`). With occlusion the
disc sees what its camera sees: the rate counts only the cells whose sight segment misses
every occluder (hard visibility, the deposit's truth), and the gradient is that of the law's
smoothed model S vis_w (docs/occlusion.md), as for the sector.
Unicycle mapping (our agents are unicycles (1)): u = v_i . [cos theta_i, sin theta_i],
omega = k_omega wrap(atan2(v_i) - theta_i), each saturated by `policy.max_speed` /
`policy.max_turn_rate` when set (the loop saturates again; the values agree).

Perturbation. The gradient law stops where the disc sees nothing left to cover (h' = 0 on it)
or where it is blocked; Hussein and Stipanovic then perturb the agent towards an uncovered
point. Here agent i, when its coverage rate int h'(C* - Q_i) S dp falls below `stuck_rate`
times the rate of an uncovered disc, h'(C*) int S dp, drives to the uncovered cell (Q_i < C*)
with the nearest standpoint (the cell, or for a cell within an obstacle's clearance the point
just outside it on the ray from the obstacle's centre); when it has moved less than
`stall_distance` in `stall_time` seconds (guard-blocked, or two agents face to face), to a
random one (ctx.rng) of the nearer uncovered cells with their standpoint outside its disc. It
pursues at `pursuit_speed` and returns to the gradient law when its rate is back above twice
`stuck_rate`, the standpoint is reached or the cell covered, or a deadline passes (the target
is then avoided until one is reached). Near an obstacle any velocity slides along it (`slide`).
An agent whose level has no cell of D below C* left stops (u = omega = 0) for good.
Locality: agent i uses only its pose, the obstacle map and its coverage memory
(`obs.memory.level(i)`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .. import kernels
from ..config.policy_options import IsotropicOptions
from ..model.coverage import h_prime, sample_footprint
from ..model.geometry import FloatArray
from ..model.sensing_disc import DiscFootprint
from ..world.priority import peak_target
from . import options_of
from .base import Observation, Policy, PolicyContext

if TYPE_CHECKING:
    pass

STAND_MARGIN = 0.25
"""A standpoint keeps this far outside an obstacle's clearance [m] (the guard's limit)."""
STAND_REACH = 0.6
"""A cell is a perturbation target when its standpoint lies within this fraction of r of it."""
SLIDE_BAND = 0.5
"""Within this distance of an obstacle's keep-out disc an agent's velocity slides along it [m]."""


@dataclass
class _Pursuit:
    """A perturbation target: the cell (row, col), its standpoint (2,) and the deadline [s]."""

    cell: tuple[int, int]
    point: FloatArray
    deadline: float


class IsotropicPolicy(Policy):
    """Hussein-Stipanovic (2007) gradient coverage with a disc footprint of the sector's int S."""

    name = "isotropic"

    Options = IsotropicOptions
    sensor = "disc"  # the disc of the sector's int S dp (`world.sensors.disc_of`)

    def __init__(self, ctx: PolicyContext) -> None:
        super().__init__(ctx)
        opt = options_of(ctx, self.name)
        su = ctx.setup
        scn = su.scenario
        self.opt = opt
        disc = su.sensor  # the disc the loop deposits with (world.sensors)
        assert isinstance(disc, DiscFootprint)
        self.disc = disc
        self.c_star = su.c_star_field  # C*, or the (ny, nx) map C*(p)
        self.gain = opt.gain if opt.gain is not None else scn.coverage.k_u
        self.pursuit_speed = (
            opt.pursuit_speed if opt.pursuit_speed is not None else scn.supervisor.transit_speed
        )
        self.max_speed = scn.policy.max_speed
        self.max_turn_rate = scn.policy.max_turn_rate
        g = su.grid
        self.grid = g
        self.xs = g.xs
        self.ys = g.ys
        # a perturbation aims at a cell through its standpoint: the cell pushed out of every
        # obstacle's keep-out disc (radius + clearance + STAND_MARGIN), usable when the disc
        # still covers the cell well from there (push < STAND_REACH r)
        gx, gy = np.meshgrid(self.xs, self.ys)
        self.obstacles = np.asarray(su.obstacles, dtype=float).reshape(-1, 3)
        self.keep_out = self.obstacles[:, 2] + scn.obstacles.clearance + STAND_MARGIN
        sx, sy = gx.copy(), gy.copy()
        for _ in range(2):  # twice: a push out of one disc may land in a neighbour's
            for (cx, cy, _rad), ko in zip(self.obstacles, self.keep_out, strict=True):
                ox, oy = sx - cx, sy - cy
                d = np.maximum(np.hypot(ox, oy), 1e-12)  # cells of D lie outside the obstacle
                inside = d < ko
                sx = np.where(inside, cx + ox / d * ko, sx)
                sy = np.where(inside, cy + oy / d * ko, sy)
        w, hgt = scn.domain.width, scn.domain.height
        sx, sy = np.clip(sx, 0.05, w - 0.05), np.clip(sy, 0.05, hgt - 0.05)
        ok = g.in_domain & (np.hypot(sx - gx, sy - gy) < STAND_REACH * disc.radius)
        for (cx, cy, _rad), ko in zip(self.obstacles, self.keep_out, strict=True):
            ok &= np.hypot(sx - cx, sy - cy) >= ko - 1e-9
        self.target_ok = ok
        self.stand_x, self.stand_y = sx.ravel(), sy.ravel()
        self._ok_flat = np.flatnonzero(ok)
        self._ok_x, self._ok_y = self.stand_x[self._ok_flat], self.stand_y[self._ok_flat]
        cs = self.c_star
        self._ok_c_star = cs.ravel()[self._ok_flat] if isinstance(cs, np.ndarray) else None
        self.full_rate = float(h_prime(peak_target(su))) * disc.mass  # rate of an uncovered disc
        self.occlusion = su.occlusion
        self.compiled = kernels.available() and scn.simulation.kernel != "numpy"
        if self.compiled:  # the disc's compiled sampler and its buffers
            cap = math.ceil(math.pi * disc.radius**2 / g.cell_area + 6 * math.pi * disc.radius
                            / g.cell + 16)  # fmt: skip
            self._buf = (np.zeros(cap, dtype=np.int32), np.zeros(cap), np.zeros((3, cap)))
            self._dom = np.ascontiguousarray(g.in_domain.ravel())
            cm = self.c_star
            self._target = (
                (np.ascontiguousarray(cm, dtype=np.float64).ravel(), 0.0)
                if isinstance(cm, np.ndarray)
                else (np.zeros(0), float(cm))
            )
        self.pursuit: dict[int, _Pursuit] = {}
        self.idle_until = np.full(ctx.n, -np.inf)  # no uncovered target found: look again then
        self.done = np.zeros(ctx.n, dtype=bool)  # Q_i >= C* on all of D: the agent stops
        self.blocked: dict[int, list[FloatArray]] = {}
        self.stall_every = max(1, round(opt.stall_time / ctx.dt))
        self.anchor: FloatArray | None = None

    # ------------------------------------------------------------------ the gradient law

    def rate_and_gradient(self, level: FloatArray, pose: FloatArray) -> tuple[float, FloatArray]:
        """(int_D h'(C* - Q) S dp, (2,) int_D h'(C* - Q) dS/dp_i dp) for one agent.

        level: (ny, nx) the agent's coverage level; pose: (3,) (the heading is not used).
        Midpoint sums over the cells of D inside the disc (and seen, with occlusion), the
        cells and values of `coverage.sample_footprint` with the disc (tests/test_isotropic.py):
        dS/dp_i = 4 M / r^4 (r^2 - d^2) (p - p_i), times vis_w plus S dvis_w/dp_i occluded.
        """
        ca = self.grid.cell_area
        if self.compiled:
            from ..kernels import sensing_disc

            k = self._sample_compiled(pose)
            idx, s, grad = self._buf
            cmap, c0 = self._target
            rate, gx, gy = sensing_disc.rate_gradient(idx, s, grad, k, level.ravel(), cmap, c0)
            return rate * ca, np.array([gx, gy]) * ca
        if self.occlusion is None:
            return self._window_rate_gradient(level, pose)
        smp = sample_footprint(self.grid, pose, self.disc, self.occlusion)
        flat = smp.flat
        c = self.c_star.ravel()[flat] if isinstance(self.c_star, np.ndarray) else self.c_star
        hp = h_prime(c - level.ravel()[flat])
        rate = float(np.dot(hp, smp.s)) * ca
        grad = np.array([float(np.dot(hp, smp.grad[:, 0])), float(np.dot(hp, smp.grad[:, 1]))])
        return rate, grad * ca

    def _window_rate_gradient(
        self, level: FloatArray, pose: FloatArray
    ) -> tuple[float, FloatArray]:
        """`rate_and_gradient` without occlusion on NumPy: the sums over the disc's bounding
        window as arrays (the code before issue 26, so `simulation.kernel = "numpy"` keeps
        its results bit for bit)."""
        g, disc = self.grid, self.disc
        rs, cs = g.disc_window(pose, disc)
        dx = self.xs[cs] - pose[0]
        dy = self.ys[rs] - pose[1]
        r2 = disc.radius * disc.radius
        w = (r2 - dy * dy)[:, None] - (dx * dx)[None, :]
        np.maximum(w, 0.0, out=w)  # r^2 - d^2 inside the disc, 0 outside
        dom = g.in_domain[rs, cs]
        if not dom.all():
            w *= dom
        c = self.c_star[rs, cs] if isinstance(self.c_star, np.ndarray) else self.c_star
        e = c - level[rs, cs]
        np.maximum(e, 0.0, out=e)
        e *= e  # h'(C* - Q) / 3
        hw = e * w
        k = 3.0 * disc.peak / (r2 * r2) * g.cell_area  # h' = 3 max(0, .)^2
        rate = k * float(np.vdot(hw, w))
        grad = np.array([hw.sum(axis=0) @ dx, hw.sum(axis=1) @ dy]) * (4.0 * k)
        return rate, grad

    def _sample_compiled(self, pose: FloatArray) -> int:
        """The disc's sample at the pose into `_buf` (idx, s, grad (3, cap)) by the compiled
        twin (`kernels.sensing_disc`, occluded: `kernels.occlusion`); returns the count."""
        from ..kernels import occlusion, sensing_disc

        g, d = self.grid, self.disc
        idx, s, grad = self._buf
        head = (np.ascontiguousarray(pose, dtype=np.float64), d.radius, d.peak, g.x0, g.y0,
                g.cell, g.nx, g.ny, self._dom)  # fmt: skip
        if self.occlusion is None:
            k = int(sensing_disc.sample_one_disc(*head, idx, s, grad))
        else:
            oc = self.occlusion.occluders
            k = int(occlusion.sample_one_disc_occluded(
                *head, oc.circles, oc.segs, oc.verts, oc.nbrs, self.occlusion.softness, idx, s,
                grad,
            ))  # fmt: skip
        if k < 0:
            raise RuntimeError(f"disc buffer of {idx.size} cells too small (policy bug)")
        return k

    def unicycle(self, v: FloatArray, theta: float) -> tuple[float, float]:
        """(u, omega) for a desired planar velocity v (2,): u = v . [cos, sin] theta,
        omega = k_omega wrap(atan2(v) - theta) (0 when v = 0), saturated by the limits."""
        u = float(v[0] * math.cos(theta) + v[1] * math.sin(theta))
        speed = math.hypot(float(v[0]), float(v[1]))
        w = 0.0
        if speed > 0.0:
            w = self.opt.k_omega * math.remainder(math.atan2(v[1], v[0]) - theta, 2 * math.pi)
        if self.max_speed is not None:
            u = max(-self.max_speed, min(self.max_speed, u))
        if self.max_turn_rate is not None:
            w = max(-self.max_turn_rate, min(self.max_turn_rate, w))
        return u, w

    # ------------------------------------------------------------------ the perturbation

    def _pick_target(
        self, i: int, level: FloatArray, pose: FloatArray, t: float, leave: bool
    ) -> _Pursuit | None:
        """The uncovered cell (Q_i < C*) of D with the nearest standpoint, or, when `leave`
        (the agent stalled), a random one (ctx.rng) with its standpoint outside the agent's
        disc; None when there is none."""
        ok = self._ok_flat  # the cells with a usable standpoint, ascending
        c = self._ok_c_star if self._ok_c_star is not None else self.c_star
        sel = level.ravel()[ok] < c
        flat, cx, cy = ok[sel], self._ok_x[sel], self._ok_y[sel]
        d2 = (cx - pose[0]) ** 2 + (cy - pose[1]) ** 2
        keep = d2 >= self.disc.radius**2 if leave else np.ones(flat.size, dtype=bool)
        for b in self.blocked.get(i, []):
            keep &= (cx - b[0]) ** 2 + (cy - b[1]) ** 2 >= self.disc.radius**2
        if not keep.any():
            self.blocked.pop(i, None)  # every target failed once: try them again next time
            return None
        if leave:  # stalled (blocked, or a deadlock): a random one of the nearer targets
            near = keep & (np.sqrt(d2) <= math.sqrt(float(d2[keep].min())) + self.disc.radius)
            k = int(self.ctx.rng.choice(np.flatnonzero(near)))
        else:  # the nearest, the first of equals in row-major order
            k = int(np.argmin(np.where(keep, d2, np.inf)))
        row, col = divmod(int(flat[k]), self.grid.nx)
        point = np.array([cx[k], cy[k]])
        dist = math.sqrt(float(d2[k]))
        return _Pursuit((row, col), point, t + 3.0 * dist / self.pursuit_speed + 10.0)

    def slide(self, p: FloatArray, v: FloatArray) -> FloatArray:
        """v (2,) with its component into any obstacle's keep-out disc removed near it (within
        SLIDE_BAND), at the same speed: an agent goes round an obstacle instead of waiting at
        the guard's clearance."""
        speed = math.hypot(float(v[0]), float(v[1]))
        if speed == 0.0:
            return v
        for (cx, cy, _rad), ko in zip(self.obstacles, self.keep_out, strict=True):
            nx, ny = float(p[0]) - cx, float(p[1]) - cy
            dn = math.hypot(nx, ny)
            if not 0.0 < dn < ko + SLIDE_BAND:
                continue
            nx, ny = nx / dn, ny / dn
            vn = float(v[0]) * nx + float(v[1]) * ny
            if vn < 0.0:
                tx, ty = float(v[0]) - vn * nx, float(v[1]) - vn * ny
                tn = math.hypot(tx, ty)
                if tn < 1e-9 * speed:  # heading straight at the centre: go round to the left
                    tx, ty, tn = -ny, nx, 1.0
                v = np.array([tx, ty]) * (speed / tn)
        return v

    def _pursue(self, i: int, pose: FloatArray, level: FloatArray, rate: float, t: float) -> bool:
        """Keep agent i's perturbation or end it; True while it goes on."""
        p = self.pursuit[i]
        dist = math.hypot(float(p.point[0] - pose[0]), float(p.point[1] - pose[1]))
        done = (
            dist < self.opt.arrive
            or level[p.cell]
            >= (self.c_star[p.cell] if isinstance(self.c_star, np.ndarray) else self.c_star)
            or rate >= 2.0 * self.opt.stuck_rate * self.full_rate
        )
        if done:
            del self.pursuit[i]
            self.blocked.pop(i, None)
            return False
        if t > p.deadline:
            del self.pursuit[i]
            self.blocked.setdefault(i, []).append(p.point)
            return False
        return True

    # ------------------------------------------------------------------------ the policy

    def nominal(self, obs: Observation) -> FloatArray:
        """(N, 2) [u, omega]: the gradient law, or the perturbation of a stuck agent."""
        n = obs.poses.shape[0]
        out = np.zeros((n, 2))
        stall_check = obs.step % self.stall_every == 0
        if self.anchor is None:
            self.anchor = obs.poses[:, :2].copy()
        moved = np.hypot(*(obs.poses[:, :2] - self.anchor).T)
        for i in range(n):
            if not obs.active[i] or self.done[i]:  # Q only grows: a done agent stays done
                continue
            pose = obs.poses[i]
            level = obs.memory.level(i)
            rate, grad = self.rate_and_gradient(level, pose)
            stalled = stall_check and obs.step > 0 and moved[i] < self.opt.stall_distance
            if i in self.pursuit and not self._pursue(i, pose, level, rate, obs.t):
                stalled = False  # a perturbation just ended: give the gradient law a go
            stuck = stalled or rate < self.opt.stuck_rate * self.full_rate
            if i not in self.pursuit and stuck and obs.t >= self.idle_until[i]:
                target = self._pick_target(i, level, pose, obs.t, leave=stalled)
                if target is None:
                    self.idle_until[i] = obs.t + self.opt.stall_time
                    self.done[i] = not np.any(self.grid.in_domain & (level < self.c_star))
                else:
                    self.pursuit[i] = target
            if i in self.pursuit:
                off = self.pursuit[i].point - pose[:2]
                dist = math.hypot(float(off[0]), float(off[1]))
                v = off / dist * self.pursuit_speed * min(1.0, dist)
            else:
                v = self.gain * grad
            out[i] = self.unicycle(self.slide(pose, v), float(pose[2]))
        if stall_check:
            self.anchor = obs.poses[:, :2].copy()
        return out


__all__ = ["IsotropicPolicy"]
