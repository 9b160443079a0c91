"""The `lawnmower` baseline: boustrophedon strips, one per agent, with a swath derived from S.

Source: boustrophedon ("the way an ox ploughs") coverage, the cell-wise sweep of Choset &
Pignon's boustrophedon cellular decomposition (H. Choset, "Coverage of known spaces: the
boustrophedon cellular decomposition", Autonomous Robots 9(3):247-253, 2000) and its multi-robot
form with one region per robot. Here the free space is an axis-aligned rectangle, so every cell
of the decomposition is a strip; D is cut into N strips of equal area, one per agent, or into
an a x b grid of equal cells when strips would be narrower than r + 0.5 m (`split_strips`;
docs/baselines/lawnmower.md has the derivation with numbers).

The swath, the strips, the paths and the detours are planned by `boustrophedon` (pure
functions; the derivation is there and in docs/baselines/lawnmower.md).

Where a forward camera cannot reach: a pass covers its swath fully only after a run-up of up
to R, so each pass leaves an under-dosed zone at its departure wall (and the guard may leave
cells unvisited). After its strip an agent therefore mops up (`finish = "mop_up"`): it drives
to a view pose `standoff` metres from the nearest cell of its strip that its memory says is
below C*, looks at it and holds until that cell reaches C*; `finish = "idle"` stops instead.
An idle agent turns on the spot (IDLE_SCAN) and yields to agents it perceives (`react`).

Obstacles and polygons (issue 26): with either, or a polygonal domain, the plan is made in the
free space (`freespace`): strips of equal free area, each cut into boustrophedon cells of the
drive region C whose passes are chords of their cell, links and transits on a lattice of C,
and mop-up view poses in C that see their cell (docs/baselines/lawnmower.md). Without them the
rectangle's strips are planned exactly as before (`strip_path`, `detour`).
An agent that the guard holds for `stuck_time` seconds backs off (reverses at YIELD_SPEED) for
a random 1-4 s from `ctx.rng`, which breaks the symmetry of two agents holding each other; held
a third to fifth time within 3 m of its path it also skips 1 m ahead, and the sixth time it
leaves the rest of the path (a sweep goes on to the mop-up); in the mop-up it gives the target
region (2.5 m around the target) up for 20 s, after a back-off.

Strips and directions: agents are assigned to strips by a minimum-total-distance matching to
the strips' start points (scipy's linear_sum_assignment); passes run along the strip's longer
side, left to right in every strip, with the first direction alternating (`pattern`) so that
the last pass of a strip and the first of the next move the same way (two agents on
neighbouring passes then follow each other instead of meeting head on). Agents drive to their
strip's start first (a pursuit, like the paper's transit, at `supervisor.transit_speed` capped
by max_speed).

Locality: the plan (strips, assignment, optional common start time) is computed once from the
initial poses, like the paper's supervisor a centralised set-up; after that each agent's
controls follow from its own strip, its own pose, its coverage memory `obs.memory.level(i)`
and (when idle) its own percept only. Its only random numbers are the back-off times, drawn
from `ctx.rng`, so a run is deterministic given the seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from ..config.policy_options import LawnmowerOptions
from ..model.geometry import FloatArray
from ..world.priority import flat_target, peak_target
from .base import Observation, Percept, Policy, PolicyContext
from .boustrophedon import (
    DS,
    TURN_HEADROOM,
    Path,
    assign_strips,
    detour,
    equal_area_strips,
    first_directions,
    free_strip_path,
    line_points,
    plan_swath,
    pursuit,
    route_points,
    split_strips,
    strip_frame,
    strip_path,
    turn_to,
)
from .freespace import FreeSpace

IDLE_SCAN = 0.5
"""An idle agent turns on the spot at this rate [rad/s] (capped by the turn-rate limit), so that
its sector sweeps around it and it perceives agents that come close."""

RETRY_S = 5.0
"""An agent idle in the mop-up looks for cells below C* again after this many seconds [s]: it
went idle because every cell left was one it leaves alone for a while (given up after being
held by the guard, or a dwell that did not complete) or 20 cells in a row had no view pose, and
either can change. Without the retry such an agent stayed idle for good, with cells of its strip
uncovered (obstacles seeds 4 and 7 stopped at 98.3 %)."""

YIELD_SPEED, YIELD_BAND = 0.3, 1.0
"""An idle agent that perceives an agent within r + YIELD_BAND [m] drives away from it along its
own axis at YIELD_SPEED [m/s] (capped by max_speed): an agent done with its strip may stand in
a neighbour's way, which the guard would otherwise hold forever."""


Phase = Literal["transit", "align", "hold", "sweep", "mop_travel", "mop_align", "mop_dwell", "idle"]


@dataclass
class AgentState:
    """One agent's progress: its phase, the path it follows and its index on it, the time
    and place it last moved (stuck detection), its mop-up target cell and view heading, the
    regions [x, y, radius, until] it leaves alone in the mop-up."""

    phase: Phase
    path: Path
    idx: int = 0
    anchor: FloatArray = field(default_factory=lambda: np.zeros(2))
    anchor_t: float = 0.0
    target: int = -1
    view: float = 0.0
    dwell_since: float = 0.0
    backoff_until: float = -math.inf
    stuck_path: Path | None = None
    stuck_s: float = 0.0
    stuck_n: int = 0
    avoid: list[tuple[float, float, float, float]] = field(default_factory=list)
    retry_at: float = math.inf


class LawnmowerPolicy(Policy):
    """Boustrophedon strips, one per agent, swath and speed from S (module docstring)."""

    name = "lawnmower"

    Options = LawnmowerOptions

    def __init__(self, ctx: PolicyContext) -> None:
        from . import options_of

        super().__init__(ctx)
        self.opt: LawnmowerOptions = options_of(ctx, "lawnmower")
        su = ctx.setup
        scn = su.scenario
        self.c_star = peak_target(su)  # the sweep's speed gives every cell max C*(p)
        self.target = flat_target(su)  # C*, or C*(p) per flat cell: what "covered" means
        self.width, self.height = scn.domain.width, scn.domain.height
        lim = scn.policy
        o = self.opt
        self.w_cap = o.turn_rate or lim.max_turn_rate or su.gains.omega_max
        if lim.max_turn_rate is not None:
            self.w_cap = min(self.w_cap, lim.max_turn_rate)
        vt = o.transit_speed or scn.supervisor.transit_speed
        self.transit_speed = min(vt, lim.max_speed) if lim.max_speed is not None else vt
        self.yield_speed = YIELD_SPEED if lim.max_speed is None else min(YIELD_SPEED, lim.max_speed)
        self.inflated = np.array(su.obstacles, dtype=float).reshape(-1, 3).copy()
        self.inflated[:, 2] += scn.obstacles.clearance + o.obstacle_margin
        sep = su.avoidance.safety_radius + 0.5
        self.strips = split_strips(self.width, self.height, ctx.n, o.cut, sep)
        # with obstacles or polygons: plan in the free space (cells, paths, sight); without,
        # the rectangle's strips exactly as before
        self.free: FreeSpace | None = None
        if self.inflated.size or su.shapes is not None:
            grow = scn.obstacles.clearance + o.obstacle_margin
            self.free = FreeSpace.of_setup(su, grow, o.wall_margin)
            self.strips = self._free_strips(self.free, sep)
        _, _, length, ws = strip_frame(self.strips[0])
        self.plan = plan_swath(
            ws, length, su.footprint, self.c_star, o.margin, o.wall_margin, lim.max_speed,
            self.w_cap,
        )  # fmt: skip
        poses = su.initial_poses
        best: tuple[float, list[tuple[Path, FloatArray]], np.ndarray] | None = None
        for flip in (1, -1):
            dirs = first_directions(ctx.n, self.plan.passes, flip, o.pattern)
            free = self.free
            if free is None:
                paths = [
                    strip_path(r, self.plan, d, o.wall_margin)
                    for r, d in zip(self.strips, dirs, strict=True)
                ]
            else:
                paths = [
                    free_strip_path(r, free, self.plan, d, self.transit_speed)
                    for r, d in zip(self.strips, dirs, strict=True)
                ]
            starts = np.array([p[1][:2] for p in paths])
            who = assign_strips(poses[:, :2], starts)
            cost = float(np.hypot(*(poses[:, :2] - starts[who]).T).sum())
            if best is None or cost < best[0] - 1e-9:
                best = (cost, paths, who)
        assert best is not None
        _, paths, self.strip_of = best
        self.sweep_paths: list[Path] = []
        self.starts: list[FloatArray] = []
        self.state: list[AgentState] = []
        t_ready = 0.0
        for i in range(ctx.n):
            path, start = paths[int(self.strip_of[i])]
            if self.free is None:
                path = self._avoid(path, self.strips[int(self.strip_of[i])])
            self.sweep_paths.append(path)
            self.starts.append(start)
            transit = self._straight(poses[i, :2], start[:2], self.transit_speed)
            t_ready = max(t_ready, self._transit_time(poses[i], start, transit))
            self.state.append(AgentState("transit", transit, anchor=poses[i, :2].copy()))
        self.t_sync = t_ready if o.sync_start else 0.0

    def _free_strips(self, free: FreeSpace, sep: float) -> FloatArray:
        """The strips with obstacles or polygons: when `split_strips` cuts strips (not a
        grid), cut them instead so that each holds an equal share of the seen free area
        (`equal_area_strips`), unless one would then be narrower than `sep`."""
        rect = self.strips
        if len(rect) < 2 or not (
            (np.allclose(rect[:, 1], 0.0) and np.allclose(rect[:, 3], self.height))
            or (np.allclose(rect[:, 0], 0.0) and np.allclose(rect[:, 2], self.width))
        ):
            return rect
        axis = 0 if np.allclose(rect[:, 1], 0.0) and np.allclose(rect[:, 3], self.height) else 1
        eq = equal_area_strips(free.seen, self.width, self.height, len(rect), axis)
        widths = eq[:, 2 + axis] - eq[:, axis]
        return eq if float(widths.min()) >= sep else rect

    def _transit_time(self, pose: FloatArray, start: FloatArray, transit: Path) -> float:
        """Estimated time to the strip start [s]: the turns on the spot towards it and into
        the pass direction at the turn-rate limit, the path at 1.1 x its length / speed."""
        off = start[:2] - pose[:2]
        if math.hypot(off[0], off[1]) < 0.05:
            turn = abs(math.remainder(start[2] - pose[2], 2 * math.pi))
        else:
            b = math.atan2(off[1], off[0])
            turn = abs(math.remainder(b - pose[2], 2 * math.pi))
            turn += abs(math.remainder(start[2] - b, 2 * math.pi))
        return turn / self.w_cap + 1.1 * float(transit.arclen[-1]) / self.transit_speed

    # ------------------------------------------------------------------ path helpers

    def _avoid(self, path: Path, box: FloatArray | None = None) -> Path:
        """The path with detours around the inflated obstacles, staying in `box` (the strip)
        where a side allows it (speeds: the nearest sample's, capped so that the detour arc's
        turn rate stays within the limit)."""
        if not self.inflated.size:
            return path
        m = self.opt.wall_margin
        pts = detour(path.pts, self.inflated, self.width, self.height, m, box)
        if len(pts) == len(path.pts) and np.array_equal(pts, path.pts):
            return path
        k = np.searchsorted(path.arclen, Path(pts, np.zeros(len(pts))).arclen)
        speed = path.speed[np.minimum(k, len(path.speed) - 1)]
        r_min = float(self.inflated[:, 2].min())
        return Path(pts, np.minimum(speed, TURN_HEADROOM * self.w_cap * r_min))

    def _straight(self, a: FloatArray, b: FloatArray, speed: float) -> Path:
        """A path from a to b at `speed`: in the free space (`FreeSpace.path`) when there
        are obstacles or polygons, else the segment with circle detours."""
        if self.free is not None:
            pts = route_points(self.free.path(np.asarray(a, dtype=float), np.asarray(b)))
            return Path(pts, np.full(len(pts), speed))
        pts = line_points(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        return self._avoid(Path(pts, np.full(len(pts), speed)))

    # ------------------------------------------------------------------ mop-up

    def _feasible(self, p: FloatArray) -> np.ndarray:
        """(M,) bool: points (M, 2) inside D by the wall margin and outside the inflated
        obstacles (with obstacles or polygons: in the drive region C of `freespace`)."""
        if self.free is not None:
            return self.free.contains(p)
        m = self.opt.wall_margin
        ok = (p[:, 0] >= m) & (p[:, 0] <= self.width - m)
        ok &= (p[:, 1] >= m) & (p[:, 1] <= self.height - m)
        for cx, cy, rad in self.inflated:
            ok &= np.hypot(p[:, 0] - cx, p[:, 1] - cy) > rad
        return ok

    def _view_pose(self, i: int, cell: int, pos: FloatArray, theta: float) -> FloatArray | None:
        """(3,) a pose looking at the cell's centre, nearest to pos: in "strip" scope first on
        the strip's centre line (`standoff` from the cell, or 0.5 m beyond its cross offset),
        so that agents of neighbouring strips stay a strip width apart; else `standoff` (or
        half of it) from the cell in one of 16 directions. Inside D by the wall margin, outside
        the inflated obstacles, and (with obstacles or polygons) seeing the cell: the sight
        segment misses every occluder (hard visibility); None if nothing fits."""
        g = self.ctx.setup.grid
        c = np.array([g.xs[cell % g.nx], g.ys[cell // g.nx]])
        cands: list[FloatArray] = []
        if self.opt.scope == "strip":
            rect = self.strips[int(self.strip_of[i])]
            ea, ec, _, ws = strip_frame(rect)
            a = float((c - rect[:2]) @ ea)
            dc = float((c - rect[:2]) @ ec) - 0.5 * ws
            d = max(self.opt.standoff, abs(dc) + 0.5)
            da = math.sqrt(d * d - dc * dc)
            on_line = [rect[:2] + (a + sa * da) * ea + 0.5 * ws * ec for sa in (1, -1)]
            cands.append(np.array(on_line))
        ang = np.arange(16) * (2 * math.pi / 16)
        ring = np.column_stack([np.cos(ang), np.sin(ang)])
        cands += [c[None, :] - st * ring for st in (self.opt.standoff, 0.5 * self.opt.standoff)]
        for p in cands:
            fit = self._feasible(p)
            if self.free is not None and fit.any():  # the camera must see the cell from there
                fit[fit] = self.free.visible(c, p[fit])
            ok = np.flatnonzero(fit)
            if not ok.size:
                continue
            look = np.arctan2(c[1] - p[ok, 1], c[0] - p[ok, 0])
            turn = np.abs(np.remainder(look - theta + math.pi, 2 * math.pi) - math.pi)
            score = np.hypot(p[ok, 0] - pos[0], p[ok, 1] - pos[1]) + 0.3 * turn
            k = int(np.argmin(score))
            return np.array([p[ok[k], 0], p[ok[k], 1], look[k]])
        return None

    def _next_target(self, i: int, obs: Observation, st: AgentState) -> None:
        """Pick the nearest cell below C* (own strip first, or D) and a view pose; idle if
        none is left."""
        g = self.ctx.setup.grid
        level = obs.memory.level(i).ravel()
        need = g.in_domain.ravel() & (level < self.target)
        st.avoid = [a for a in st.avoid if a[3] > obs.t]
        gx, gy = np.meshgrid(g.xs, g.ys)  # (ny, nx) cell centres
        for ax, ay, rad, _ in st.avoid:
            need &= (np.hypot(gx - ax, gy - ay) > rad).ravel()
        cand = np.flatnonzero(need)
        if self.opt.scope == "strip":
            x0, y0, x1, y1 = self.strips[int(self.strip_of[i])]
            mine = np.flatnonzero(need & ((gx >= x0) & (gx < x1) & (gy >= y0) & (gy < y1)).ravel())
            # with obstacles or polygons a strip's cells may lie beyond a passage its own agent
            # cannot get through (a neighbour idle in it): one done with its strip helps in D
            cand = mine if mine.size or self.free is None else cand
        pos = obs.poses[i, :2]
        st.phase, st.target = "idle", -1  # unless a cell with a view pose is found below
        st.retry_at = obs.t + RETRY_S  # cells left alone for a while, or 20 without a view
        for _ in range(20):
            if not cand.size:
                return
            cx, cy = g.xs[cand % g.nx], g.ys[cand // g.nx]
            k = int(np.argmin(np.hypot(cx - pos[0], cy - pos[1])))
            cell = int(cand[k])
            view = self._view_pose(i, cell, pos, float(obs.poses[i, 2]))
            if view is not None:
                st.target, st.view = cell, float(view[2])
                st.path = self._straight(pos, view[:2], self.transit_speed)
                st.idx, st.phase = 0, "mop_travel"
                return
            st.avoid.append((float(cx[k]), float(cy[k]), 0.01, math.inf))  # no view pose
            cand = np.delete(cand, k)

    def _give_up(self, obs: Observation, st: AgentState, radius: float, hold: float) -> None:
        """This agent leaves the cells within `radius` [m] of its target alone for `hold` [s]."""
        g = self.ctx.setup.grid
        c = st.target
        if c >= 0:
            st.avoid.append((float(g.xs[c % g.nx]), float(g.ys[c // g.nx]), radius, obs.t + hold))

    # ------------------------------------------------------------------ control

    def nominal(self, obs: Observation) -> FloatArray:
        """(N, 2) [u, omega] of each agent from its phase, its pose and its memory."""
        out = np.zeros((obs.poses.shape[0], 2))
        for i, st in enumerate(self.state):
            if obs.active[i]:
                out[i] = self._agent(i, obs, st)
        return out

    def _path_done(self, i: int, obs: Observation, st: AgentState) -> None:
        """The next phase once the path is followed to its end."""
        if st.phase == "transit":
            st.phase = "align"
        elif st.phase == "sweep":
            if self.opt.finish == "idle":
                st.phase = "idle"
            else:
                self._next_target(i, obs, st)
        else:
            st.phase = "mop_align"

    def _agent(self, i: int, obs: Observation, st: AgentState) -> tuple[float, float]:
        pose = obs.poses[i]
        dt = self.ctx.dt
        moving = st.phase in ("transit", "sweep", "mop_travel")
        if not moving or math.hypot(*(pose[:2] - st.anchor)) > 0.1:
            st.anchor, st.anchor_t = pose[:2].copy(), obs.t
        elif obs.t - st.anchor_t > self.opt.stuck_time:  # held by the guard: skip ahead
            st.anchor_t = obs.t
            if st.phase == "mop_travel":  # leave that region for a while, after a back-off
                self._give_up(obs, st, 2.5, 20.0)
                self._next_target(i, obs, st)
                st.backoff_until = obs.t + float(self.ctx.rng.uniform(1.0, 4.0))
            elif st.idx >= len(st.path.pts) - 1:  # held short of the end: take it as reached
                self._path_done(i, obs, st)
            else:  # back off for a random while; then also skip 1 m ahead; then give up
                here = float(st.path.arclen[st.idx])
                if st.stuck_path is not st.path or here - st.stuck_s > 3.0:
                    st.stuck_path, st.stuck_s, st.stuck_n = st.path, here, 0
                st.stuck_n += 1
                if st.stuck_n > 5:  # held 6 times within 3 m: leave the rest to the mop-up
                    st.stuck_path = None
                    self._path_done(i, obs, st)
                else:
                    if st.stuck_n > 2:
                        st.idx = min(len(st.path.pts) - 1, st.idx + math.ceil(1.0 / DS))
                    st.backoff_until = obs.t + float(self.ctx.rng.uniform(1.0, 4.0))
        if obs.t < st.backoff_until:
            st.anchor, st.anchor_t = pose[:2].copy(), obs.t
            return -self.yield_speed, 0.0
        for _ in range(4):  # phase changes within one step
            if st.phase in ("transit", "sweep", "mop_travel"):
                u, w, st.idx, done = pursuit(
                    pose, st.path, st.idx, self.opt.lookahead, self.w_cap, dt
                )
                if not done:
                    return u, w
                self._path_done(i, obs, st)
                continue
            if st.phase in ("align", "mop_align"):
                goal = float(self.starts[i][2]) if st.phase == "align" else st.view
                w, aligned = turn_to(float(pose[2]), goal, self.w_cap, dt)
                if not aligned:
                    return 0.0, w
                if st.phase == "align":
                    st.phase = "hold"
                else:
                    st.phase, st.dwell_since = "mop_dwell", obs.t
                continue
            if st.phase == "hold":
                if obs.t + 1e-9 < self.t_sync:
                    return 0.0, 0.0
                st.phase, st.path, st.idx = "sweep", self.sweep_paths[i], 0
                continue
            if st.phase == "mop_dwell":
                level = obs.memory.level(i).ravel()
                goal = (
                    self.target[st.target] if isinstance(self.target, np.ndarray) else self.target
                )
                if level[st.target] < goal and obs.t - st.dwell_since < 30.0:
                    return 0.0, 0.0
                if level[st.target] < goal:
                    self._give_up(obs, st, 0.5, 30.0)
                self._next_target(i, obs, st)
                continue
            if obs.t >= st.retry_at:  # idle in the mop-up: look for cells again
                self._next_target(i, obs, st)
                if st.phase != "idle":
                    continue
            return 0.0, min(IDLE_SCAN, self.w_cap)  # idle: look around
        return 0.0, 0.0

    def react(
        self, obs: Observation, nominal: FloatArray, percept: Percept
    ) -> tuple[FloatArray, FloatArray, np.ndarray]:
        """The nominal controls, except that an idle agent yields (see YIELD_SPEED) to the
        nearest agent it perceives inside S_i within r + YIELD_BAND: local, from its own
        percept."""
        u, w, mode = super().react(obs, nominal, percept)
        r = self.ctx.setup.avoidance.safety_radius
        speed = self.yield_speed
        for i, neigh in percept.neighbours.items():
            if self.state[i].phase != "idle" or not obs.active[i]:
                continue
            agents = neigh.radius == 0
            if not agents.any():
                continue
            me = percept.seen[i]
            off = me[None, :2] - neigh.positions[agents]
            d = np.hypot(off[:, 0], off[:, 1])
            k = int(np.argmin(d))
            if d[k] > r + YIELD_BAND:
                continue
            ahead = off[k, 0] * math.cos(me[2]) + off[k, 1] * math.sin(me[2])
            u[i], w[i] = math.copysign(speed, ahead), 0.0
        return u, w, mode


__all__ = ["AgentState", "LawnmowerPolicy", "Phase"]
