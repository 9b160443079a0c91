"""`ours`: a receding-horizon sweep of the uncovered mass (anisocov's own design, issue 12).

Each agent i, every `replan` seconds, scores a small fixed set of candidate motions held for a
horizon T: arcs of the unicycle (1) at the cruise speed v and at v/2 with turn rates
omega in [-omega_max, omega_max], and turns on the spot (u = 0, omega = +-omega_max). The dose a
candidate c would deposit on a point p is (the coverage integral (4) over the horizon)

    D_c(p) = int_0^T S(q_c(t), p) dt,        q_c(t) = the arc from the agent's pose,

and its score is the uncovered mass it would remove from agent i's own memory level Q_i
(`obs.memory.level(i)`: the broadcast Q or its own, as the scenario says), plus a bonus for the
cells it would complete,

    J_c = sum_p a [ min(g(p), D_c(p)) + lambda a_c C* 1{0 < g(p) <= D_c(p)} ],
    g(p) = (C* - Q_i(p))+  on cells of D, 0 outside D,

with a the cell area. Candidates whose path leaves D (less `wall_margin`) or enters an
obstacle's clearance are dropped; turning on the spot is always admissible, so some candidate
always is. The agent applies the best candidate's (u, omega) until the next replan (closed
loop: a receding horizon). Because deposit below C* is never wasted, moving fast is never worse
for the mass term (J_c counts min(g, D_c), and D_c shrinks only as 1/v while the swept area
grows as v): the cruise speed is the common limit `policy.max_speed`.

With occlusion (issue 26) a candidate is credited only with what its camera would see: its
dose is split over K = `views` sub-intervals of the horizon and a part counts on p only if the
sight segment from that sub-interval's middle pose to p misses every occluder (hard
visibility, `model.occlusion.hidden`),

    D_c^vis(p) = sum_k D_{c,k}(p) vis(q_c((k - 1/2) T / K), p).

When no candidate removes anything (J_c below `min_gain` for all c: nothing uncovered within
R + vT of the agent), the agent heads for the nearest cell of its memory still below
C* (1 - `gap_floor`) by travel through D: the admissible candidate lowest on the Dijkstra
distance field to those cells (`field`, around obstacles) wins (`seek = "straight"`: the one
whose end point is nearest to the nearest such cell, as the crow flies).

`home` > 0 (off by default) weighs each cell's term by exp(-|p - p_i(0)| / home) around the
agent's own start: a territory from its own pose alone, for own memory.

Two weights on each cell's term (issue 26, item 7), both on by default:

* the division (shared memory only): the cells are split by the Voronoi partition of the
  points p_j + lead h_j, `lead` ahead of every active agent j (h_j its heading); the cells of
  another agent's region weigh `share` < 1, so that two agents do not sweep the same ground
  (and brake each other through the guard less). While the agent's own region holds no cell
  below (1 - gap_floor) C* the weight is off, and when nothing scores it seeks its own
  region's cells first. It reads every agent's pose, which the broadcast Q already implies;
  under own memory it is off and the law stays local.
* the boundary weight 1 + edge exp(-b(p) / band) f_u, b(p) the distance from cell p to the
  boundary of D (walls, obstacles) and f_u the uncovered fraction of the agent's memory: the
  cells a sector covers only when it looks along or at the boundary are taken while agents
  pass, instead of being left as slivers for the end (the weight fades to 1 as D fills).

Information (`config.registry`: own pose; memory near; memory map; static map; under shared
memory also all poses). Under own memory agent i's nominal controls depend only on its own
pose, its memory level `obs.memory.level(i)` (near, for the scores, and over the whole map,
for the search) and the static map (walls, obstacles, occluders): no other agent's pose
enters `nominal`, and the law is local. With "shared" the level is the team's broadcast Q and
the division reads every agent's pose.

The footprint doses D_c are computed once, in the body frame, by the same cell
sampling the loop deposits with (`coverage.sample_footprint`, apex disc included). Safety is
the loop's discrete-time guard, as for every baseline (docs/safety.md); the paper's switching
law of Theorem 2 is available (`avoidance = "paper"`, `PaperPolicy.react`) but off by default:
under a speed limit it chatters at the cone edges and slows coverage (docs/baselines/ours.md).
The paper's Sec. V supervisor (the one centralised layer) is off by default too
(`supervisor = true` turns it on).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config.policy_options import OursOptions
from ..model.coverage import Grid, sample_footprint
from ..model.geometry import FloatArray
from ..model.occlusion import hidden
from ..model.sensing import Footprint
from .base import Activation, Observation, Percept, Policy, PolicyContext
from .paper import PaperPolicy


@dataclass(frozen=True)
class Candidates:
    """The candidate motions and their body-frame doses.

    controls: (C, 2) [u, omega]; points: (M, 2) body-frame offsets [m] of the cells a candidate
    doses (x ahead, y to the left, the agent at the origin heading along x); dose: (M,) D_c at
    each point [C* s ... level units]; owner: (M,) int candidate index of each point;
    path: (C, P, 2) body-frame positions along each candidate at P instants in (0, T];
    area: the area each point stands for [m^2] (stride^2 cells).

    The same doses split over K sub-intervals of the horizon, for occluded scoring (the camera
    looks from each sub-interval's middle pose): views: (C K, 2) body-frame viewpoints (row
    c K + k: candidate c's k-th); part_row: (R,) the point (row of `points`) of each part,
    part_view: (R,) its viewpoint (row of `views`), part_dose: (R,) its dose, summing over the
    parts of a point to `dose` (to rounding).
    """

    controls: FloatArray
    points: FloatArray
    dose: FloatArray
    owner: np.ndarray
    path: FloatArray
    area: float
    views: FloatArray
    part_row: np.ndarray
    part_view: np.ndarray
    part_dose: FloatArray


def arc_pose(u: float, w: float, t: FloatArray) -> FloatArray:
    """(len(t), 3) body-frame poses of the unicycle (1) from (0, 0, 0) under constant (u, w)."""
    t = np.asarray(t, dtype=float)
    th = w * t
    if abs(w) < 1e-12:
        return np.column_stack([u * t, np.zeros_like(t), th])
    return np.column_stack([u * np.sin(th) / w, u * (1.0 - np.cos(th)) / w, th])


def candidate_controls(speed: float, turn: float, n_turns: int) -> FloatArray:
    """(C, 2) [u, omega]: n_turns turn rates in [-turn, turn] at the speed and at half of it,
    and the two turns on the spot."""
    ws = np.linspace(-turn, turn, n_turns)
    rows = [(s, w) for s in (speed, 0.5 * speed) for w in ws]
    rows += [(0.0, -turn), (0.0, turn)]
    return np.array(rows, dtype=float)


def body_doses(
    controls: FloatArray,
    horizon: float,
    fp: Footprint,
    cell: float,
    stride: int = 1,
    n_path: int = 8,
    n_views: int = 1,
) -> Candidates:
    """The body-frame doses D_c (midpoint rule in time, each instant sampled on a cell lattice
    centred on the agent like the loop's deposit) and path points of each candidate.

    stride: the doses are averaged over blocks of stride x stride cells and scored at each
    block's centre (weight stride^2 cells: `Candidates.area`), stride^2 times fewer points.
    n_views: K, the sub-intervals of the horizon the doses are also split over (`Candidates`)."""
    reach = fp.radius + float(np.max(np.abs(controls[:, 0]))) * horizon
    half = stride * (math.ceil(reach / cell / stride) + 1)
    grid = Grid.rectangle(2 * half * cell, 2 * half * cell, cell)
    c0 = (half + 0.5) * cell  # the centre of a cell: the agent sits on the lattice
    nb = grid.nx // stride

    def blocks_of(acc: FloatArray) -> FloatArray:
        # blocks of stride x stride cells: the mean dose at the block's centre
        b = acc.reshape(grid.ny, grid.nx)[: nb * stride, : nb * stride]
        return np.asarray(b.reshape(nb, stride, nb, stride).mean(axis=(1, 3)).ravel())

    pts, dose, owner = [], [], []
    p_row, p_view, p_dose = [], [], []
    n_c = controls.shape[0]
    path = np.empty((n_c, n_path, 2))
    views = np.empty((n_c * n_views, 2))
    start = 0
    for k, (u, w) in enumerate(controls):
        n_t = max(8, math.ceil(abs(u) * horizon / (0.5 * cell)), math.ceil(abs(w) * horizon / 0.02))
        n_t = n_views * math.ceil(n_t / n_views) if n_views > 1 else n_t
        dt = horizon / n_t
        acc = np.zeros(grid.nx * grid.ny)
        parts = np.zeros((n_views, grid.nx * grid.ny))
        for j, q in enumerate(arc_pose(u, w, (np.arange(n_t) + 0.5) * dt)):
            smp = sample_footprint(grid, np.array([q[0] + c0, q[1] + c0, q[2]]), fp)
            np.add.at(acc, smp.flat, smp.s * dt)
            np.add.at(parts[j * n_views // n_t], smp.flat, smp.s * dt)
        blocks = blocks_of(acc)
        idx = np.flatnonzero(blocks > 0)
        rows, cols = np.divmod(idx, nb)
        centre = (np.column_stack([cols, rows]) + 0.5) * stride * cell - c0
        pts.append(centre)
        dose.append(blocks[idx])
        owner.append(np.full(idx.size, k))
        path[k] = arc_pose(u, w, horizon * np.arange(1, n_path + 1) / n_path)[:, :2]
        views[k * n_views : (k + 1) * n_views] = arc_pose(
            u, w, horizon * (np.arange(n_views) + 0.5) / n_views
        )[:, :2]
        for j in range(n_views):
            part = blocks_of(parts[j])
            sub = np.flatnonzero(part > 0)
            p_row.append(start + np.searchsorted(idx, sub))
            p_view.append(np.full(sub.size, k * n_views + j))
            p_dose.append(part[sub])
        start += idx.size
    return Candidates(
        controls, np.concatenate(pts), np.concatenate(dose), np.concatenate(owner), path,
        (stride * cell) ** 2, views, np.concatenate(p_row), np.concatenate(p_view),
        np.concatenate(p_dose),
    )  # fmt: skip


CROSS = 10.0
"""How much more a step of the travel field costs outside the free space than inside it."""


def free_space_graph(grid: Grid, clearance: float, wall_margin: float) -> Any:
    """The 8-connected cells of D as a sparse graph (`scipy.sparse.csr_matrix`, node = row *
    nx + col), each edge weighted by its length [m], times `CROSS` where an end is not free:
    closer than `clearance` to a cell outside D (an obstacle) or than `wall_margin` to the
    grid's border."""
    from scipy import ndimage, sparse

    dom = grid.in_domain
    ny, nx = dom.shape
    if dom.all():
        near = np.full(dom.shape, np.inf)
    else:
        near = ndimage.distance_transform_edt(dom) * grid.cell
    xs = grid.x0 + (np.arange(nx) + 0.5) * grid.cell
    ys = grid.y0 + (np.arange(ny) + 0.5) * grid.cell
    xw = np.minimum(xs - grid.x0, grid.x0 + nx * grid.cell - xs)
    yw = np.minimum(ys - grid.y0, grid.y0 + ny * grid.cell - ys)
    wall = np.minimum(xw[None, :], yw[:, None])
    free = dom & (near >= clearance) & (wall >= wall_margin)
    idx = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, wts = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        c0, c1 = max(0, -dc), nx - max(0, dc)
        a = idx[: ny - dr, c0:c1]
        b = idx[dr:, c0 + dc : c1 + dc]
        both = dom.ravel()[a.ravel()] & dom.ravel()[b.ravel()]
        ok_ab = free.ravel()[a.ravel()] & free.ravel()[b.ravel()]
        w = math.hypot(dr, dc) * grid.cell * np.where(ok_ab, 1.0, CROSS)
        rows.append(a.ravel()[both])
        cols.append(b.ravel()[both])
        wts.append(w[both])
    n = ny * nx
    return sparse.csr_matrix(
        (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )


class OursPolicy(PaperPolicy):
    """Receding-horizon sweep of the uncovered mass (module docstring); optionally the paper's
    switching (Theorem 2) and its Sec. V supervisor."""

    name = "ours"

    Options = OursOptions

    def __init__(self, ctx: PolicyContext) -> None:
        super().__init__(ctx)
        from ..world.limits import coverage_speed_bound, default_turn_limit
        from . import options_of

        opt = options_of(ctx, "ours")
        scn = ctx.setup.scenario
        limit_u = scn.policy.max_speed
        limit_w = scn.policy.max_turn_rate
        speed = opt.speed if opt.speed is not None else (limit_u or coverage_speed_bound(scn))
        if limit_u is not None:
            speed = min(speed, limit_u)
        turn = limit_w if limit_w is not None else default_turn_limit(scn)
        self.opt = opt
        self.speed, self.turn = float(speed), float(turn)
        self.occ = ctx.setup.occlusion
        self.cand = body_doses(
            candidate_controls(self.speed, self.turn, opt.turns),
            opt.horizon, ctx.setup.footprint, ctx.setup.grid.cell, opt.stride,
            n_views=opt.views if self.occ is not None else 1,
        )  # fmt: skip
        # every point a candidate doses lies within `reach` of the agent
        self.reach = float(np.max(np.hypot(*self.cand.points.T))) + opt.stride * ctx.setup.grid.cell
        self._graph: Any = None
        self._fields: dict[tuple[int, ...], FloatArray] = {}
        self._homes: dict[int, FloatArray] = {}
        # the division reads every agent's pose: only under shared memory, where the level is
        # the team's broadcast Q anyway (under own or network memory the law stays local)
        self.divides = opt.share < 1.0 and ctx.setup.loop.memory == "shared"
        self._edge = self.edge_weight() if opt.edge > 0 else None
        self._mass = float(np.sum(np.where(ctx.setup.grid.in_domain, self.c_star, 0.0)))
        self.every = max(1, round(opt.replan / ctx.dt))
        self.held = np.zeros((ctx.n, 2))
        self.last: list[FloatArray | None] = [None] * ctx.n
        self.turning = np.full(ctx.n, -np.inf)
        self.enabled = self.enabled and opt.supervisor
        grid = ctx.setup.grid
        self.width = grid.x0 + grid.nx * grid.cell
        self.height = grid.y0 + grid.ny * grid.cell
        self.clear = ctx.setup.loop.clearance
        cmap = ctx.setup.c_star_map  # the bonus weighs each cell by its own C*(p)
        self._c_pad = None if cmap is None else np.pad(cmap, 1, mode="edge")

    def react(
        self, obs: Observation, nominal: FloatArray, percept: Percept
    ) -> tuple[FloatArray, FloatArray, np.ndarray]:
        """`avoidance = "paper"`: the switching law of Theorem 2 (`PaperPolicy.react`);
        "guard": the nominal controls, the loop's guard alone keeping the team safe."""
        if self.opt.avoidance == "paper":
            return super().react(obs, nominal, percept)
        return Policy.react(self, obs, nominal, percept)

    def supervise(self, obs: Observation) -> Activation | None:
        """The paper's Sec. V supervisor when `supervisor = true`; else none."""
        return super().supervise(obs) if self.enabled else None

    # ---------------------------------------------------------------------- the sweep

    def gap(self, level: FloatArray) -> FloatArray:
        """(ny + 2, nx + 2) g = (C*(p) - Q)+ on D, 0 outside D, with a ring of zeros around it."""
        grid = self.ctx.setup.grid
        g = np.zeros((grid.ny + 2, grid.nx + 2))
        g[1:-1, 1:-1] = np.where(grid.in_domain, np.maximum(self.c_star - level, 0.0), 0.0)
        return g

    def home_weight(self, start: FloatArray) -> FloatArray:
        """(ny + 2, nx + 2) w = exp(-|p - p_i(0)| / home) around the agent's own start position
        p_i(0): with `home` > 0 an agent prefers the cells near where it started, a territory
        from its own pose alone (for own memory, where it cannot know what the others
        covered)."""
        grid = self.ctx.setup.grid
        xs = grid.x0 + (np.arange(-1, grid.nx + 1) + 0.5) * grid.cell
        ys = grid.y0 + (np.arange(-1, grid.ny + 1) + 0.5) * grid.cell
        d = np.hypot(xs[None, :] - start[0], ys[:, None] - start[1])
        return np.asarray(np.exp(-d / self.opt.home))

    def edge_weight(self) -> FloatArray:
        """(ny + 2, nx + 2) w = 1 + edge exp(-b(p) / band), b(p) the distance [m] from the
        centre of cell p to the nearest cell outside D (the walls, the obstacles; the padding
        ring counts as outside): the cells along the boundary, which only a sector looking
        along or at it covers, weigh more, so that they are covered when an agent passes
        rather than left as slivers for the end."""
        from scipy import ndimage

        grid = self.ctx.setup.grid
        dom = np.zeros((grid.ny + 2, grid.nx + 2), bool)
        dom[1:-1, 1:-1] = grid.in_domain
        b = np.asarray(ndimage.distance_transform_edt(dom), float) * grid.cell - 0.5 * grid.cell
        return np.asarray(1.0 + self.opt.edge * np.exp(-np.maximum(b, 0.0) / self.opt.band))

    def division(self, poses: FloatArray, active: np.ndarray) -> np.ndarray:
        """(ny + 2, nx + 2) int: the index of the active agent nearest to each (padded) cell's
        centre, the Voronoi partition of the grid by the agents' positions (-1: none active).
        Ties go to the lower index."""
        grid = self.ctx.setup.grid
        xs = grid.x0 + (np.arange(-1, grid.nx + 1) + 0.5) * grid.cell
        ys = grid.y0 + (np.arange(-1, grid.ny + 1) + 0.5) * grid.cell
        best = np.full((ys.size, xs.size), np.inf)
        label = np.full((ys.size, xs.size), -1, dtype=np.int64)
        lead = self.opt.lead
        for i in np.flatnonzero(active):
            cx = poses[i, 0] + lead * math.cos(poses[i, 2])
            cy = poses[i, 1] + lead * math.sin(poses[i, 2])
            d = (xs[None, :] - cx) ** 2 + (ys[:, None] - cy) ** 2
            closer = d < best
            best[closer] = d[closer]
            label[closer] = i
        return label

    def admissible(self, pose: FloatArray) -> np.ndarray:
        """(C,) bool: the candidates whose path stays `wall_margin` inside the walls and out of
        every obstacle's clearance, circles and polygons (`Shapes.admits_indexed`) (turns on the
        spot always qualify)."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        p = self.cand.path
        x = pose[0] + c * p[..., 0] - s * p[..., 1]
        y = pose[1] + s * p[..., 0] + c * p[..., 1]
        # an agent already within a margin may move along it or away from it, not further in
        x0, y0 = float(pose[0]), float(pose[1])
        m = self.opt.wall_margin
        mx0, mx1 = min(m, x0), min(m, self.width - x0)
        my0, my1 = min(m, y0), min(m, self.height - y0)
        ok = (x >= mx0) & (x <= self.width - mx1) & (y >= my0) & (y <= self.height - my1)
        for cx, cy, rad in self.ctx.setup.obstacles.reshape(-1, 3):
            keep = min(rad + self.clear, math.hypot(x0 - cx, y0 - cy))
            ok &= np.hypot(x - cx, y - cy) >= keep
        shapes = self.ctx.setup.shapes
        if shapes is not None and shapes.admits_indexed(pose[None, :2], m, self.clear)[0]:
            # polygons (a polygonal domain, polygon obstacles): every path point must be
            # admitted by the walls' margin and the obstacles' clearance (from a pose that is
            # not, the guard alone keeps the agent out)
            pts = np.column_stack([x.ravel(), y.ravel()])
            ok &= shapes.admits_indexed(pts, m, self.clear).reshape(x.shape)
        ok = ok.all(axis=1)
        ok |= self.cand.controls[:, 0] == 0.0
        return ok

    def scores(
        self, pose: FloatArray, gap: FloatArray, weight: FloatArray | None = None
    ) -> FloatArray:
        """(C,) J_c of every candidate from `pose` (3,) on the padded gap (see `gap`), each
        cell's term times its `weight` when given."""
        grid = self.ctx.setup.grid
        c, s = math.cos(pose[2]), math.sin(pose[2])
        b = self.cand.points
        x = pose[0] + c * b[:, 0] - s * b[:, 1]
        y = pose[1] + s * b[:, 0] + c * b[:, 1]
        col = np.clip(np.floor((x - grid.x0) / grid.cell).astype(np.int64) + 1, 0, grid.nx + 1)
        row = np.clip(np.floor((y - grid.y0) / grid.cell).astype(np.int64) + 1, 0, grid.ny + 1)
        g = gap[row, col]
        d = self.cand.dose if self.occ is None else self.seen_dose(pose, x, y, g > 0)
        val = np.minimum(g, d)
        if self.opt.bonus > 0:
            c_at = self.c_star if self._c_pad is None else self._c_pad[row, col]
            val = val + self.opt.bonus * c_at * ((g > 0) & (g <= d))
        if weight is not None:
            val = val * weight[row, col]
        a = self.cand.area
        n_c = self.cand.controls.shape[0]
        return np.asarray(a * np.bincount(self.cand.owner, weights=val, minlength=n_c), float)

    def seen_dose(
        self, pose: FloatArray, x: FloatArray, y: FloatArray, wanted: np.ndarray
    ) -> FloatArray:
        """(M,) the occluded dose D_c(p) = sum_k D_{c,k}(p) vis(q_{c,k}, p) at the candidates'
        points (world x, y): each part's dose counts only if the sight segment from its
        viewpoint q_{c,k} (the middle of the k-th sub-interval of the horizon) to p misses every
        occluder (hard visibility, `model.occlusion.hidden`). Only the points where `wanted`
        (M,) bool (g > 0: elsewhere min(g, D) = 0 whatever D) are tested; the others get 0."""
        assert self.occ is not None
        cand = self.cand
        c, s = math.cos(pose[2]), math.sin(pose[2])
        vx = pose[0] + c * cand.views[:, 0] - s * cand.views[:, 1]
        vy = pose[1] + s * cand.views[:, 0] + c * cand.views[:, 1]
        keep = wanted[cand.part_row]
        rows, views = cand.part_row[keep], cand.part_view[keep]
        q = np.column_stack([vx[views], vy[views]])
        r = self.reach
        box = (pose[0] - r, pose[1] - r, pose[0] + r, pose[1] + r)
        hid = hidden(q, x[rows], y[rows], self.occ.occluders, box)
        kept = np.where(hid, 0.0, cand.part_dose[keep])
        return np.bincount(rows, weights=kept, minlength=cand.points.shape[0]).astype(float)

    def field(
        self, gap: FloatArray, key: tuple[int, ...], region: np.ndarray | None = None
    ) -> FloatArray:
        """(ny, nx) the travel distance [m] from every cell of D to the nearest cell still
        below (1 - gap_floor) C* (inf: none reachable), through D: Dijkstra on the 8-connected
        cells of D (`scipy.sparse.csgraph`), a step that leaves the free space (closer than
        the clearance to an obstacle or the wall margin to a wall) costing `CROSS` times its
        length, so that paths keep to where an agent may drive. `region` (ny, nx) bool: only the
        cells in it count as sources. Cached per key (level, step[, agent]) within a step."""
        from scipy.sparse.csgraph import dijkstra

        if key in self._fields:
            return self._fields[key]
        if any(k[1] != key[1] for k in self._fields):
            self._fields = {}  # one step's fields at a time
        grid = self.ctx.setup.grid
        if self._graph is None:
            self._graph = free_space_graph(grid, self.clear, self.opt.wall_margin)
        want = gap[1:-1, 1:-1] > self.opt.gap_floor * self.c_star
        if region is not None:
            want &= region
        src = np.flatnonzero(want.ravel())
        if src.size == 0:
            out = np.full((grid.ny, grid.nx), np.inf)
        else:
            dist = dijkstra(self._graph, directed=False, indices=src, min_only=True)
            out = np.asarray(dist, float).reshape(grid.ny, grid.nx)
        self._fields[key] = out
        return out

    def seek_field(
        self,
        pose: FloatArray,
        gap: FloatArray,
        ok: np.ndarray,
        key: tuple[int, ...],
        region: np.ndarray | None = None,
    ) -> int | None:
        """The admissible candidate that ends lowest on the travel-distance `field` to the
        uncovered cells, its end point and the point 1 m ahead of its end heading counted
        (so that a turn on the spot faces the way down); None when no end is reachable.
        `region` (ny, nx) bool: seek only the uncovered cells in it (`field`)."""
        grid = self.ctx.setup.grid
        fld = self.field(gap, key, region)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        end = self.cand.path[:, -1, :]
        ex = pose[0] + c * end[:, 0] - s * end[:, 1]
        ey = pose[1] + s * end[:, 0] + c * end[:, 1]
        th = pose[2] + self.cand.controls[:, 1] * self.opt.horizon
        ax, ay = ex + np.cos(th), ey + np.sin(th)

        def at(x: FloatArray, y: FloatArray) -> FloatArray:
            col = np.floor((x - grid.x0) / grid.cell).astype(np.int64)
            row = np.floor((y - grid.y0) / grid.cell).astype(np.int64)
            inside = (col >= 0) & (col < grid.nx) & (row >= 0) & (row < grid.ny)
            v = np.full(x.shape, np.inf)
            v[inside] = fld[row[inside], col[inside]]
            return v

        cost = at(ex, ey) + at(ax, ay)
        cost[~ok] = np.inf
        best = int(np.argmin(cost))
        return best if np.isfinite(cost[best]) else None

    def seek(self, pose: FloatArray, gap: FloatArray, ok: np.ndarray) -> int | None:
        """The admissible candidate ending nearest to the nearest cell with g > gap_floor C*
        (None when there is none)."""
        grid = self.ctx.setup.grid
        rows, cols = np.nonzero(gap[1:-1, 1:-1] > self.opt.gap_floor * self.c_star)
        if rows.size == 0:
            return None
        px = grid.x0 + (cols + 0.5) * grid.cell
        py = grid.y0 + (rows + 0.5) * grid.cell
        k = int(np.argmin((px - pose[0]) ** 2 + (py - pose[1]) ** 2))
        c, s = math.cos(pose[2]), math.sin(pose[2])
        end = self.cand.path[:, -1, :]
        ex = pose[0] + c * end[:, 0] - s * end[:, 1]
        ey = pose[1] + s * end[:, 0] + c * end[:, 1]
        # the heading at the end of each arc, to break the tie of the turns on the spot
        th = pose[2] + self.cand.controls[:, 1] * self.opt.horizon
        bearing = np.arctan2(py[k] - ey, px[k] - ex)
        turn = np.abs(np.remainder(bearing - th + np.pi, 2 * np.pi) - np.pi)
        cost = np.hypot(px[k] - ex, py[k] - ey) + 0.5 * turn
        cost[~ok] = np.inf
        return int(np.argmin(cost))

    def choose(
        self,
        pose: FloatArray,
        level: FloatArray,
        gap: FloatArray | None = None,
        key: tuple[int, int] | None = None,
        home: FloatArray | None = None,
        region: np.ndarray | None = None,
        agent: int = -1,
    ) -> FloatArray:
        """(2,) [u, omega] of agent i from its pose (3,) and its memory level (ny, nx)
        (`gap`: the padded gap of that level when already computed; `key`: what identifies
        that level within the step, for the cached travel field; `home`: the agent's padded
        weight of each cell, `home_weight` and/or `share_weight`; `region`: (ny, nx) bool, the
        agent's own cells of the division, sought first when nothing scores; `agent`: whose
        region it is, for the cached field)."""
        if gap is None:
            gap = self.gap(level)
        if not np.any(gap > 0):
            return np.zeros(2)
        ok = self.admissible(pose)
        j = self.scores(pose, gap, home)
        j[~ok] = -np.inf
        best = int(np.argmax(j))
        if j[best] < self.opt.min_gain:
            sought = None
            if self.opt.seek == "travel":
                key = key or (id(level), -1)
                if region is not None:
                    sought = self.seek_field(pose, gap, ok, (*key, agent), region)
                if sought is None:
                    sought = self.seek_field(pose, gap, ok, key)
            if sought is None:
                sought = self.seek(pose, gap, ok)
            if sought is None:
                return np.zeros(2)
            best = sought
        return self.cand.controls[best].copy()

    def blocked(self, i: int, pose: FloatArray) -> bool:
        """Agent i moved less than a tenth of what its held speed asked since its last replan
        (the guard or the avoidance law stopped it): a fact about its own pose only."""
        last = self.last[i]
        asked = float(self.held[i, 0]) * self.every * self.ctx.dt
        if last is None or asked <= 0:
            return False
        return math.hypot(pose[0] - last[0], pose[1] - last[1]) < 0.1 * asked

    def nominal(self, obs: Observation) -> FloatArray:
        """(N, 2): every `replan` seconds each active agent chooses its best candidate from its
        own pose and memory level; the choice is held in between. An agent that found itself
        blocked turns on the spot for a quarter turn before it chooses again."""
        if obs.step % self.every == 0:
            # one gap per distinct level array (shared memory: one); the level is kept with it so
            # that its id cannot be reused within the step
            gaps: dict[int, tuple[FloatArray, FloatArray]] = {}
            label = None
            if self.divides:
                label = self.division(obs.poses, np.asarray(obs.active, bool))
            for i in range(obs.poses.shape[0]):
                pose = obs.poses[i]
                if not obs.active[i]:
                    self.held[i] = 0.0
                elif obs.t < self.turning[i]:
                    pass
                elif self.blocked(i, pose):
                    self.held[i] = (0.0, self.turn if self.held[i, 1] >= 0 else -self.turn)
                    self.turning[i] = obs.t + 0.5 * math.pi / self.turn
                else:
                    level = obs.memory.level(i)
                    if id(level) not in gaps:
                        gaps[id(level)] = (level, self.gap(level))
                    key = (id(level), obs.step)
                    home = None
                    if self.opt.home > 0:
                        if i not in self._homes:
                            self._homes[i] = self.home_weight(pose)
                        home = self._homes[i]
                    gap = gaps[id(level)][1]
                    if self._edge is not None:
                        left = float(gap.sum()) / self._mass  # the uncovered fraction
                        edge = 1.0 + (self._edge - 1.0) * left
                        home = edge if home is None else home * edge
                    region = None
                    if label is not None:
                        mine = label == i
                        if np.any(gap[mine] > self.opt.gap_floor * self.c_star):
                            share = np.where(mine, 1.0, self.opt.share)
                            home = share if home is None else home * share
                            region = mine[1:-1, 1:-1]
                    self.held[i] = self.choose(pose, level, gap, key, home, region, i)
                self.last[i] = pose[:2].copy()
        return self.held.copy()


__all__ = [
    "CROSS",
    "Candidates",
    "OursPolicy",
    "arc_pose",
    "body_doses",
    "candidate_controls",
    "free_space_graph",
]
