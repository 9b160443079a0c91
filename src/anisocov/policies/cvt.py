"""The `cvt` baseline: Lloyd / Voronoi coverage on the uncovered density (C* - Q)+.

Source: J. Cortes, S. Martinez, T. Karatas, F. Bullo, "Coverage control for mobile sensing
networks", IEEE Trans. Robotics and Automation 20(2), 2004 (the continuous-time Lloyd law
p_i' = -k (p_i - C_{V_i}), their Eq. (12)), run on a density that changes as the team covers
D. docs/baselines/cvt.md derives each choice below and reports measured runs.

Every `Options.period` seconds, for the agents whose actuators work:

1. density   phi_i(p) = (C* - Q_i(p))+ on the cells of D (`grid.in_domain`), Q_i = the level
   agent i is given (`obs.memory.level(i)`: the shared Q, or its own Q_i);
2. partition V_i = {grid cells p : |p - g_i| <= |p - g_j| for all j}, Euclidean distance to
   the generators g_j (`voronoi_labels`); obstacles enter only through the density (their cells
   are not in D) and through the targets and the steering (below);
3. mass and centroid of V_i under phi_i (`cell_centroids`), midpoint sums on the grid:
   M_i = sum phi_i A, C_i = sum phi_i p / sum phi_i.

The sensor is a forward sector, not a disc at the agent. With `aim = "sector"` (default) the
generator of agent i is the centroid of its footprint, g_i = p_i + d_S h(theta_i), where
d_S = int S x dp / int S dp is the S-weighted centroid of the sector (Eq. (3); computed by
quadrature, `sector_centroid_distance`; 3.85 m for R = 6, alpha = pi/6,
against 2 R sin(alpha) / (3 alpha) = 3.82 m for the uniform sector), and the agent stops
d_S short of its target facing it, so that the deposit of Eq. (4) is centred on the target.
`aim = "position"` is the textbook Lloyd law (g_i = p_i, the agent drives onto the target).

Targets: the centroid C_i. Two rules keep the team moving where pure Lloyd would park:
- a cell with zero mass (all of V_i covered): the nearest uncovered cell of D (phi_i > 0) to
  g_i, found over the whole grid; this is not local (it reads the memory outside V_i);
- an agent whose own footprint sees almost nothing uncovered (sum S phi_i / sum S C* below
  `idle_share`) while its centroid stays put (e.g. on a covered spot ringed by uncovered
  mass): the nearest uncovered cell of V_i to g_i.
A target inside an obstacle's clearance (a non-convex D puts centroids there) is moved
radially out to radius + clearance + `obstacle_margin`.

Tracking (`tracking_control`), the camera along the motion: with rho = |C - p_i|, psi = the
heading error to the aim direction (the target's bearing, or the tangent of an inflated
obstacle disc that blocks the straight line),

  u = k_p (rho - d) max(cos psi, 0)   for rho >= d,   u = k_p (rho - d) cos psi   for rho < d,
  omega = k_theta psi,

d = d_S (or 0), saturated at `policy.max_speed` / `policy.max_turn_rate` when the scenario sets
them, else at `Options.speed_cap` / `Options.turn_cap`. rho - d shrinks monotonically
(d rho/dt = -u cos psi has the sign of d - rho); the agent reverses only to back off inside
the stand-off, while facing its target.

Obstacles and polygons (issue 26): with either, or a polygonal domain, the generator works
over free, visible space (`freespace`): the partition is by geodesic distance in D (multi-source
Dijkstra on the 8-connected cells of D), the density counts only cells that some view position
sees (a target with none is dropped for good), a centroid outside F (in an obstacle) is
projected onto the nearest uncovered cell of its Voronoi cell, and each target gets a view
position in the drive region C that sees it (hard visibility): the stand-off point on the way
when it is in C, sees the target and is reached straight (then the plain law below), else the
nearest point that does on rings round the target, reached along `FreeSpace.path`. The idle
rule's seen share uses the hard-visible footprint. An agent that neither moves nor raises its
target's level for STALL_TIME gives that region up for BAN_TIME and turns round.

Locality: the partition needs the positions (and, for `aim = "sector"`, headings) of the
Voronoi (Delaunay) neighbours, which Cortes et al. obtain by communication, not by sensing; it
is computed here for the whole team at once, a centralised layer in the sense of
`policies.base`. The zero-mass rule reads the memory beyond V_i.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.spatial import cKDTree

from ..config.policy_options import CvtOptions
from ..model.coverage import Grid, sample_footprint
from ..model.geometry import FloatArray, wrap_angle
from ..model.occlusion import Occlusion
from ..model.sensing import Footprint
from ..world.priority import flat_target
from .base import Observation, Policy, PolicyContext
from .freespace import FreeSpace

WALL_MARGIN = 0.3
"""With obstacles or polygons, view positions keep this far from the walls [m] (the drive
region C of `freespace` is D eroded by it, minus the obstacles grown by clearance +
obstacle_margin)."""

STALL_TIME, STALL_RISE, BAN_RADIUS, BAN_TIME = 6.0, 0.05, 2.5, 20.0
"""With obstacles or polygons: an agent that for STALL_TIME [s] neither moves nor raises its
target cell's level by STALL_RISE C* gives the cells within BAN_RADIUS [m] of it up for
BAN_TIME [s]."""

ROUTE_REACH = 0.3
"""A route corner counts as reached within this distance [m]."""

VIEW_RADII = (1.0, 0.7, 0.45, 1.3)
"""A view position is sought on rings of these multiples of the stand-off d round the target
(24 directions each), nearest ring first."""


def sector_centroid_distance(fp: Footprint, n: int = 120) -> float:
    """d_S = int_SF S(p) x_b dp / int_SF S(p) dp: the distance ahead of the apex of the
    S-weighted centroid of the sector (Eq. (3)), x_b the body-frame coordinate along the
    heading (the centroid lies on the axis by symmetry).

    Gauss-Legendre in polar coordinates (d in (0, R), phi in (-alpha, alpha)), dp = d dd dphi,
    S = 1 / (1/(R^2 - d^2) + 1/(alpha - phi) + 1/(alpha + phi)); n nodes per axis (120 nodes
    agree with 1000 to 1e-8 relative for R = 6, alpha = pi/6). Cached per (R, alpha, n).
    """
    return _sector_centroid_distance(fp.radius, fp.half_angle, n)


@lru_cache(maxsize=32)
def _sector_centroid_distance(rad: float, a: float, n: int) -> float:
    x, w = np.polynomial.legendre.leggauss(n)
    d = 0.5 * rad * (x + 1.0)
    wd = 0.5 * rad * w
    phi = a * x
    wp = a * w
    dd, pp = np.meshgrid(d, phi, indexing="ij")
    s = 1.0 / (1.0 / (rad * rad - dd * dd) + 1.0 / (a - pp) + 1.0 / (a + pp))
    wt = np.outer(wd, wp) * s * dd
    return float(np.sum(wt * dd * np.cos(pp)) / np.sum(wt))


def voronoi_labels(points: FloatArray, generators: FloatArray) -> np.ndarray:
    """(M,) index of the nearest generator (Euclidean) for each of the (M, 2) points;
    generators: (K, 2), K >= 1. Ties go to the lower index. A running minimum over the
    generators for small teams (K passes over the points), a k-d tree for large ones."""
    k = generators.shape[0]
    if k > 32:
        _, idx = cKDTree(generators).query(points, k=1)
        return np.asarray(idx, dtype=np.intp)
    px, py = points[:, 0], points[:, 1]
    best = (px - generators[0, 0]) ** 2 + (py - generators[0, 1]) ** 2
    labels = np.zeros(points.shape[0], dtype=np.intp)
    for j in range(1, k):
        d2 = (px - generators[j, 0]) ** 2 + (py - generators[j, 1]) ** 2
        closer = d2 < best
        labels[closer] = j
        np.minimum(best, d2, out=best)
    return labels


def cell_centroids(
    labels: np.ndarray, weights: FloatArray, points: FloatArray, k: int, cell_area: float
) -> tuple[FloatArray, FloatArray]:
    """Masses (k,) M_j = A sum_{labels = j} w and centroids (k, 2) sum w p / sum w of the
    cells of a partition (NaN where the mass is zero).

    labels: (M,) in [0, k); weights: (M,) >= 0; points: (M, 2)."""
    m = np.bincount(labels, weights=weights, minlength=k)
    mx = np.bincount(labels, weights=weights * points[:, 0], minlength=k)
    my = np.bincount(labels, weights=weights * points[:, 1], minlength=k)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.column_stack([mx / m, my / m])
    c[m <= 0] = np.nan
    mass: FloatArray = np.asarray(m * cell_area, dtype=np.float64)
    return mass, c


def push_out_of_obstacles(target: FloatArray, obstacles: FloatArray, inflate: float) -> FloatArray:
    """(2,) the target moved radially out of every obstacle disc inflated by `inflate`
    (obstacles: (K, 3) [cx, cy, radius]); unchanged when it lies outside all of them."""
    p = np.array(target, dtype=float)
    for cx, cy, rad in obstacles:
        off = p - (cx, cy)
        dist = math.hypot(off[0], off[1])
        reach = rad + inflate
        if dist < reach:
            direction = off / dist if dist > 1e-12 else np.array([1.0, 0.0])
            p = np.array([cx, cy]) + reach * direction
    return p


def aim_bearing(pos: FloatArray, goal: FloatArray, obstacles: FloatArray, inflate: float) -> float:
    """Bearing [rad] to steer along from pos (2,) to goal (2,): the goal's bearing, or, when
    the segment passes within radius + inflate of an obstacle centre ahead, the tangent of
    that inflated disc (the side nearer the goal's bearing; the nearest such obstacle)."""
    d = goal - pos
    length = math.hypot(d[0], d[1])
    direct = math.atan2(d[1], d[0])
    if length < 1e-12 or obstacles.shape[0] == 0:
        return direct
    unit = d / length
    best: tuple[float, float] | None = None
    for cx, cy, rad in obstacles:
        w = np.array([cx, cy]) - pos
        along = float(w @ unit)
        if along <= 0:
            continue
        t = min(along, length)
        gap = math.hypot(*(w - t * unit))
        reach = rad + inflate
        if gap >= reach or (best is not None and along >= best[0]):
            continue
        dist = math.hypot(w[0], w[1])
        centre = math.atan2(w[1], w[0])
        half = math.asin(reach / dist) if dist > reach else math.pi / 2
        sides = (centre + half, centre - half)
        pick = min(sides, key=lambda s: abs(math.remainder(s - direct, 2 * math.pi)))
        best = (along, pick)
    return direct if best is None else best[1]


def tracking_control(
    poses: FloatArray,
    targets: FloatArray,
    standoff: float,
    k_p: float,
    k_theta: float,
    u_max: float,
    w_max: float,
    aims: FloatArray | None = None,
) -> FloatArray:
    """(N, 2) [u, omega] unicycle tracking of (N, 2) targets from (N, 3) poses, stopping
    `standoff` short of the target and facing it:

      u = k_p (rho - d) max(cos psi, 0) (rho >= d),  k_p (rho - d) cos psi (rho < d),
      omega = k_theta psi,   saturated at u_max, w_max,

    rho = |target - p|, psi = wrap(aim - theta), aim = the target's bearing unless `aims` (N,)
    gives another (obstacle tangents). A NaN target gives (0, 0). With standoff 0 the agent
    stops within 1e-6 m of the target."""
    off = targets - poses[:, :2]
    rho = np.hypot(off[:, 0], off[:, 1])
    aim = np.arctan2(off[:, 1], off[:, 0]) if aims is None else aims
    psi = wrap_angle(aim - poses[:, 2])
    gap = rho - standoff
    cos = np.cos(psi)
    u = k_p * gap * np.where(gap >= 0, np.maximum(cos, 0.0), cos)
    w = k_theta * psi
    on_target = rho < 1e-6  # the bearing is undefined: back straight off to the stand-off
    u[on_target] = -k_p * standoff
    w[on_target] = 0.0
    none = ~np.isfinite(rho)  # no target (nothing uncovered, frozen): stand still
    u[none] = 0.0
    w[none] = 0.0
    return np.column_stack([np.clip(u, -u_max, u_max), np.clip(w, -w_max, w_max)])


class CvtPolicy(Policy):
    """Lloyd / Voronoi coverage (Cortes et al. 2004) on (C* - Q)+; see the module docstring.

    After each recomputation: targets (N, 2), masses (N,) of the Voronoi cells (0 for frozen
    agents), reasons (N,) str: "centroid", "idle" (footprint saw < idle_share), "nearest"
    (empty cell), "done" (nothing uncovered), "frozen"."""

    name = "cvt"
    Options = CvtOptions

    def __init__(self, ctx: PolicyContext) -> None:
        from . import options_of

        super().__init__(ctx)
        self.opts: CvtOptions = options_of(ctx, "cvt")
        su = ctx.setup
        scn = su.scenario
        self.grid: Grid = su.grid
        self.fp: Footprint = su.footprint
        self.c_star = flat_target(su)  # C*, or (ny*nx,) C*(p) per flat cell
        self.obstacles = np.asarray(su.obstacles, dtype=float).reshape(-1, 3)
        self.inflate = scn.obstacles.clearance + self.opts.obstacle_margin
        pol = scn.policy
        self.u_max = pol.max_speed if pol.max_speed is not None else self.opts.speed_cap
        self.w_max = pol.max_turn_rate if pol.max_turn_rate is not None else self.opts.turn_cap
        self.standoff = sector_centroid_distance(self.fp) if self.opts.aim == "sector" else 0.0
        self.every = max(1, round(self.opts.period / ctx.dt))
        centres = self.grid.centres()
        self.mask = self.grid.in_domain
        self.points: FloatArray = centres[self.mask]  # (M, 2) cells of D
        self.flat = np.flatnonzero(self.mask.ravel())  # (M,) row-major indices
        self.c_star_d = (
            self.c_star[self.flat] if isinstance(self.c_star, np.ndarray) else self.c_star
        )
        n = ctx.n
        # with obstacles or polygons: free-space geometry, geodesic partition, view positions
        self.free: FreeSpace | None = None
        self.occ_hard: Occlusion | None = None
        self.routes: list[FloatArray | None] = [None] * n
        self.stand: FloatArray = np.full(n, self.standoff)
        if self.obstacles.shape[0] or su.shapes is not None:
            self.free = FreeSpace.of_setup(su, self.inflate, WALL_MARGIN)
            self.seeable = np.ones(self.points.shape[0], dtype=bool)
            self.cell_graph = _cell_graph(self.mask, self.grid.cell)
            self.node_of = -np.ones(self.mask.size, dtype=np.int64)
            self.node_of[self.flat] = np.arange(self.flat.size)
            if su.occlusion is not None:
                self.occ_hard = Occlusion(su.occlusion.occluders, 0.0)
            self.ban_until = np.full(self.points.shape[0], -math.inf)
            self.anchor = su.initial_poses[:, :2].copy()
            self.anchor_t = np.zeros(n)
            self.anchor_level = np.full(n, -math.inf)
            self.tcell = -np.ones(n, dtype=np.int64)
            self.escape_until = np.full(n, -math.inf)
        self.targets: FloatArray = np.full((n, 2), np.nan)
        self.masses: FloatArray = np.zeros(n)
        self.reasons: list[str] = ["done"] * n
        self.last_update = -1

    def generators(self, poses: FloatArray) -> FloatArray:
        """(N, 2) g_i = p_i + d h(theta_i), d = d_S ("sector") or 0 ("position")."""
        th = poses[:, 2]
        return poses[:, :2] + self.standoff * np.column_stack([np.cos(th), np.sin(th)])

    def _density(self, obs: Observation, i: int) -> FloatArray:
        """(M,) phi_i = (C*(p) - Q_i)+ on the cells of D."""
        q = np.asarray(obs.memory.level(i), dtype=float).ravel()[self.flat]
        phi = np.maximum(self.c_star_d - q, 0.0)
        if self.free is not None:  # only cells some view position sees, not given up for now
            phi = np.where(self.seeable & (self.ban_until <= obs.t), phi, 0.0)
        return phi

    def _seen_share(self, pose: FloatArray, level: FloatArray) -> float:
        """sum S phi / sum S C* over the footprint's cells (1 when it sees no cell of D)."""
        smp = sample_footprint(self.grid, pose, self.fp, self.occ_hard)
        c: float | FloatArray
        if isinstance(self.c_star, np.ndarray):
            c = self.c_star[smp.flat]
            total = float(smp.s @ c)
        else:
            c = self.c_star
            total = float(smp.s.sum()) * self.c_star
        if total <= 0:
            return 1.0
        phi = np.maximum(c - level.ravel()[smp.flat], 0.0)
        return float(phi @ smp.s) / total

    def update_targets(self, obs: Observation) -> None:
        """Recompute the partition, masses, centroids and targets (module docstring)."""
        n = obs.poses.shape[0]
        act = np.flatnonzero(obs.active)
        self.targets = np.full((n, 2), np.nan)
        self.masses = np.zeros(n)
        self.reasons = ["frozen"] * n
        self.routes = [None] * n
        self.stand = np.full(n, self.standoff)
        if act.size == 0:
            return
        if self.free is not None:
            self._stalls(obs)
        gen = self.generators(obs.poses)
        if self.free is None:
            labels = voronoi_labels(self.points, gen[act])
        else:
            labels = self._geodesic_labels(gen[act])
        k = act.size
        if obs.memory.kind == "shared":
            phis = [self._density(obs, int(act[0]))] * k
            masses, cens = cell_centroids(labels, phis[0], self.points, k, self.grid.cell_area)
        else:  # own memory: agent i weighs its cell with its own Q_i
            phis = [self._density(obs, int(i)) for i in act]
            masses, cens = np.zeros(k), np.full((k, 2), np.nan)
            for j in range(k):
                m, c = cell_centroids(labels, phis[j], self.points, k, self.grid.cell_area)
                masses[j], cens[j] = m[j], c[j]
        for j, i in enumerate(act):
            phi = phis[j]
            self.masses[i] = masses[j]
            if masses[j] > 0:
                target, reason = cens[j], "centroid"
                if self.opts.idle_share > 0:
                    level = np.asarray(obs.memory.level(int(i)), dtype=float)
                    if self._seen_share(obs.poses[i], level) < self.opts.idle_share:
                        mine = (labels == j) & (phi > 0)
                        target, reason = self._nearest(gen[i], self.points[mine]), "idle"
            elif np.any(phi > 0):
                target, reason = self._nearest(gen[i], self.points[phi > 0]), "nearest"
            else:
                self.reasons[i] = "done"
                continue
            if self.free is None:
                self.targets[i] = push_out_of_obstacles(target, self.obstacles, self.inflate)
            else:
                mine = (labels == j) & (phi > 0)
                cand = self.points[mine] if mine.any() else self.points[phi > 0]
                if reason == "centroid" and not self.free.in_seen(target):
                    target = self._nearest(target, cand)  # a centroid in an obstacle: project
                view = self._view(obs.poses[i], target)
                if view is None:  # no view position sees it: not a goal, now or later
                    self.seeable[int(np.argmin(np.sum((self.points - target) ** 2, axis=1)))] = (
                        False
                    )
                    self.reasons[i] = "unseen"
                    continue
                self.targets[i] = target
                self.routes[i], self.stand[i] = view
                cell = int(np.argmin(np.sum((self.points - target) ** 2, axis=1)))
                if cell != self.tcell[i]:
                    self.tcell[i], self.anchor_t[i] = cell, obs.t
                    self.anchor[i] = obs.poses[i, :2]
                    self.anchor_level[i] = -math.inf
            self.reasons[i] = reason
        self.last_update = obs.step

    def _stalls(self, obs: Observation) -> None:
        """Give up, for BAN_TIME, the cells within BAN_RADIUS of a target that its agent has
        neither moved towards (by 0.2 m) nor raised the level of by STALL_RISE C* for
        STALL_TIME s (held
        by the guard behind a neighbour, or a cell the deposit does not reach), and turn that
        agent round on the spot (half a turn at the turn-rate limit)."""
        for i in range(obs.poses.shape[0]):
            c = int(self.tcell[i])
            if c < 0 or not obs.active[i]:
                continue
            level = float(np.asarray(obs.memory.level(i)).ravel()[self.flat[c]])
            moved = math.hypot(*(obs.poses[i, :2] - self.anchor[i])) > 0.2
            goal = (
                float(self.c_star_d[c]) if isinstance(self.c_star_d, np.ndarray) else self.c_star_d
            )
            if moved or level > self.anchor_level[i] + STALL_RISE * goal:
                self.anchor[i], self.anchor_t[i] = obs.poses[i, :2], obs.t
                self.anchor_level[i] = level
            elif obs.t - self.anchor_t[i] > STALL_TIME:
                near = np.hypot(*(self.points - self.points[c]).T) < BAN_RADIUS
                self.ban_until[near] = obs.t + BAN_TIME
                self.tcell[i], self.anchor_t[i] = -1, obs.t
                # and turn round: the generator d_S ahead then lies on the other side, so
                # that two agents facing each other across the guard's radius part
                self.escape_until[i] = obs.t + math.pi / self.w_max + 0.5

    def _geodesic_labels(self, gen: FloatArray) -> np.ndarray:
        """(M,) the partition by geodesic distance in D (shortest paths on the 8-connected
        graph of D's cells, scipy's multi-source Dijkstra) from the cells nearest the
        generators (K, 2); a cell that no generator reaches goes to the Euclidean nearest."""
        from scipy.sparse.csgraph import dijkstra

        src = [int(np.argmin(np.sum((self.points - g) ** 2, axis=1))) for g in gen]
        _, _, origin = dijkstra(
            self.cell_graph, indices=src, min_only=True, return_predecessors=True
        )
        labels = voronoi_labels(self.points, gen)
        owner = np.zeros(self.points.shape[0], dtype=np.intp)  # source cell -> generator
        for j in range(len(src) - 1, -1, -1):  # the first generator of a shared cell wins
            owner[src[j]] = j
        hit = origin >= 0
        labels[hit] = owner[origin[hit]]
        return labels

    def _view(self, pose: FloatArray, target: FloatArray) -> tuple[FloatArray, float] | None:
        """Where agent (pose (3,)) should stand to see `target` (2,), and its route there:
        the stand-off point d short of the target on the way from the agent when it lies in
        the drive region C, sees the target and is reached straight (route None, the plain
        tracking law); else the nearest position in C on the rings VIEW_RADII x d round the
        target that sees it, reached by `FreeSpace.path`. Returns (route or empty, stand-off
        distance) with the route stored per agent by the caller; None when no position sees
        the target."""
        free = self.free
        assert free is not None
        d = max(self.standoff, 0.5)
        off = target - pose[:2]
        rho = math.hypot(off[0], off[1])
        if rho > 1e-9:
            p0 = target - off / rho * d
            if (
                free.contains(p0[None, :])[0]
                and free.visible(target, p0[None, :])[0]
                and free.segment_free(pose[:2], p0)
            ):
                return np.zeros((0, 2)), self.standoff
        ang = np.arange(24) * (2 * math.pi / 24)
        ring = np.column_stack([np.cos(ang), np.sin(ang)])
        for f in VIEW_RADII:
            cand = target[None, :] + f * d * ring
            ok = free.contains(cand)
            if ok.any():
                ok[ok] = free.visible(target, cand[ok])
            if not ok.any():
                continue
            c = cand[ok]
            k = int(np.argmin(np.hypot(c[:, 0] - pose[0], c[:, 1] - pose[1])))
            return free.path(pose[:2], c[k])[1:], f * d
        return None

    @staticmethod
    def _nearest(origin: FloatArray, candidates: FloatArray) -> FloatArray:
        """(2,) the candidate (K, 2) nearest to origin (2,)."""
        d2 = np.sum((candidates - origin) ** 2, axis=1)
        return np.asarray(candidates[int(np.argmin(d2))], dtype=float)

    def nominal(self, obs: Observation) -> FloatArray:
        """(N, 2) tracking controls toward the cached targets, recomputed every period."""
        if self.last_update < 0 or obs.step - self.last_update >= self.every:
            self.update_targets(obs)
        if self.free is not None:
            return self._nominal_free(obs)
        aims = None
        if self.obstacles.shape[0]:
            aims = np.empty(obs.poses.shape[0])
            for i, (pose, tgt) in enumerate(zip(obs.poses, self.targets, strict=True)):
                if not np.all(np.isfinite(tgt)):
                    aims[i] = pose[2]
                    continue
                off = tgt - pose[:2]
                rho = math.hypot(off[0], off[1])
                stop = tgt - off / rho * self.standoff if rho > self.standoff else pose[:2]
                aims[i] = aim_bearing(pose[:2], stop, self.obstacles, self.inflate)
                if rho <= self.standoff:
                    aims[i] = math.atan2(off[1], off[0])
        out = tracking_control(
            obs.poses, self.targets, self.standoff, self.opts.k_p, self.opts.k_theta,
            self.u_max, self.w_max, aims,
        )  # fmt: skip
        out[~np.asarray(obs.active, dtype=bool)] = 0.0
        return out

    def _nominal_free(self, obs: Observation) -> FloatArray:
        """The tracking law with obstacles or polygons: an agent with a route drives along it
        (standoff 0 towards its next corner, dropped within ROUTE_REACH), then holds the stand-off
        of its view position facing the target; without a route, the plain law (the stand-off
        d short of the target, steering round the inflated circles by `aim_bearing`)."""
        n = obs.poses.shape[0]
        out = np.zeros((n, 2))
        for i in range(n):
            pose, tgt = obs.poses[i], self.targets[i]
            if not obs.active[i]:
                continue
            if obs.t < self.escape_until[i]:  # stalled: turn round on the spot
                out[i] = (0.0, self.w_max)
                continue
            if not np.all(np.isfinite(tgt)):
                continue
            route = self.routes[i]
            goal, stand = tgt, float(self.stand[i])
            if route is not None and len(route):
                while len(route) > 1 and math.hypot(*(route[0] - pose[:2])) < ROUTE_REACH:
                    route = route[1:]
                self.routes[i] = route
                if len(route) > 1 or math.hypot(*(route[0] - pose[:2])) > ROUTE_REACH:
                    goal, stand = route[0], 0.0
            off = goal - pose[:2]
            rho = math.hypot(off[0], off[1])
            aim = math.atan2(off[1], off[0])
            if stand > 0 and rho > stand and (route is None or not len(route)):
                stop = goal - off / rho * stand
                aim = aim_bearing(pose[:2], stop, self.obstacles, self.inflate)
            out[i] = tracking_control(
                pose[None, :], goal[None, :], stand, self.opts.k_p, self.opts.k_theta,
                self.u_max, self.w_max, np.array([aim]),
            )[0]  # fmt: skip
        return out


def _cell_graph(mask: np.ndarray, cell: float) -> object:
    """The 8-connected graph of the grid cells in `mask` (ny, nx), nodes numbered in
    row-major order of the masked cells, edge lengths cell or cell sqrt 2 (a scipy CSR
    matrix); a diagonal edge is kept only when both cells beside it are in the mask."""
    from scipy.sparse import csr_matrix

    ny, nx = mask.shape
    idx = -np.ones(mask.shape, dtype=np.int64)
    idx[mask] = np.arange(int(mask.sum()))
    rows, cols, lens = [], [], []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = idx[0 : ny - di, max(0, -dj) : nx - max(0, dj)]
        b = idx[di:ny, max(0, dj) : nx - max(0, -dj)]
        ok = (a >= 0) & (b >= 0)
        if di and dj:  # no corner cutting past an obstacle cell
            side1 = idx[0 : ny - di, max(0, dj) : nx - max(0, -dj)]
            side2 = idx[di:ny, max(0, -dj) : nx - max(0, dj)]
            ok &= (side1 >= 0) & (side2 >= 0)
        rows.append(a[ok])
        cols.append(b[ok])
        lens.append(np.full(int(ok.sum()), cell * math.hypot(di, dj)))
    r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(lens)
    m = int(mask.sum())
    return csr_matrix(
        (np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(m, m)
    )


__all__ = [
    "CvtOptions",
    "CvtPolicy",
    "aim_bearing",
    "cell_centroids",
    "push_out_of_obstacles",
    "sector_centroid_distance",
    "tracking_control",
    "voronoi_labels",
]
