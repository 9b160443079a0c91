"""Free-space planning of the `lawnmower` and `cvt` baselines (issue 26): the boustrophedon
decomposition tiles the free space (shapely areas), its cells are monotone along the passes,
the sweep stays in the drive region, the camera sees every free cell from the planned sweep
(brute force: sector membership and shapely sight lines), equal-area strips, lattice paths,
and `cvt` goals that lie in free space and are seen from their view positions."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import shapely

from anisocov.config.loading import load_scenario
from anisocov.policies.base import Observation, PolicyContext
from anisocov.policies.boustrophedon import equal_area_strips
from anisocov.policies.cvt import CvtPolicy
from anisocov.policies.freespace import FreeSpace, boustrophedon_cells, cell_passes
from anisocov.policies.lawnmower import LawnmowerPolicy
from anisocov.world.setup import build_setup


def _setup(name: str, seed: int, policy: str):
    scn = load_scenario(name, [f"policy.name={policy}"])
    su = build_setup(scn, seed)
    ctx = PolicyContext(su, scn.simulation.dt, su.initial_poses.shape[0], np.random.default_rng(0))
    return su, ctx


def _region() -> shapely.Polygon:
    """A 15 x 10 m rectangle minus a disc, a rotated square and an L-shaped rack."""
    box = shapely.box(0, 0, 15, 10)
    disc = shapely.Point(4, 5).buffer(1.5)
    square = shapely.affinity.rotate(shapely.box(9, 2, 11, 4), 30)
    ell = shapely.Polygon([(8, 6), (13, 6), (13, 7), (9, 7), (9, 9), (8, 9)])
    return box.difference(shapely.union_all([disc, square, ell]))


@pytest.mark.parametrize("along", [0, 1])
def test_decomposition_tiles_the_free_space(along):
    """The cells' union is the region (area of the symmetric difference ~ 0), their areas add
    up to the region's (so interiors do not overlap), every pair meets in zero area, and every
    line along the passes meets a cell in one interval (the cell is monotone, so parallel
    passes sweep it)."""
    region = _region()
    cells = boustrophedon_cells(region, along)
    assert len(cells) > 4  # the obstacles split the sweep
    union = shapely.union_all(cells)
    assert union.symmetric_difference(region).area < 1e-9
    assert sum(c.area for c in cells) == pytest.approx(region.area, rel=1e-12)
    for a in range(len(cells)):
        for b in range(a + 1, len(cells)):
            assert cells[a].intersection(cells[b]).area < 1e-9
    ax = 1 - along
    for c in cells:
        lo, hi = c.bounds[ax], c.bounds[ax + 2]
        for t in np.linspace(lo, hi, 9)[1:-1]:
            line = (
                shapely.LineString([(t, -1), (t, 11)])
                if ax == 0
                else shapely.LineString([(-1, t), (16, t)])
            )
            cut = c.intersection(line)
            parts = [g for g in getattr(cut, "geoms", [cut]) if g.length > 1e-9]
            assert len(parts) == 1


def test_cell_passes_are_chords_of_the_cell():
    """A pass is the chord of the cell at its offset: its ends lie on the cell's boundary and
    its midpoint inside; a cell that no offset meets gets one pass at its middle."""
    cell = shapely.Polygon([(0, 0), (4, 0), (4, 3), (0, 5)])
    passes = cell_passes(cell, np.array([1.0, 3.0, 7.0]), along=1)
    assert [p[0] for p in passes] == [1.0, 3.0]
    for c, lo, hi in passes:
        assert lo == pytest.approx(0.0)
        assert hi == pytest.approx(5.0 - 0.5 * c)  # the top edge y = 5 - x / 2
    (mid,) = cell_passes(cell, np.array([9.0]), along=1)
    assert mid[0] == pytest.approx(2.0)


def test_equal_area_strips_split_the_free_area_equally():
    """Each strip holds 1/n of the region's area (shapely), the strips tile the rectangle."""
    region = _region()
    strips = equal_area_strips(region, 15.0, 10.0, 4, axis=0)
    areas = [region.intersection(shapely.box(*s)).area for s in strips]
    assert np.allclose(areas, region.area / 4, rtol=1e-6)
    assert strips[0, 0] == 0.0 and strips[-1, 2] == 15.0
    assert np.allclose(strips[1:, 0], strips[:-1, 2])


def test_lattice_path_stays_in_the_drive_region():
    """A path between two points on either side of an obstacle keeps to C (every corner
    chord is covered by C) and is no longer than 1.2 x the lattice-free lower bound, the
    straight distance, plus the detour round the disc's half circumference."""
    su, _ = _setup("obstacles", 0, "lawnmower")
    free = FreeSpace.of_setup(su, 1.3, 0.3)
    cx, cy, rad = su.obstacles[0]
    a = np.array([cx - rad - 2.0, cy])
    b = np.array([cx + rad + 2.0, cy])
    path = free.path(a, b)
    assert np.array_equal(path[0], a) and np.array_equal(path[-1], b)
    grown = free.drive.buffer(1e-9)
    for p, q in itertools.pairwise(path):
        assert grown.covers(shapely.LineString([p, q]))
    length = float(np.sum(np.hypot(*np.diff(path, axis=0).T)))
    assert length > 2 * (rad + 2.0)  # the straight line is blocked
    assert length < 1.2 * (2 * 2.0 + math.pi * (rad + 1.3))


def _seen_by(su, paths, step: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """(cells (M, 2) of D, seen (M,) bool): a cell is seen when it lies in the open sector
    (distance < R, |bearing - heading| < alpha) of a pose sampled every `step` m along a path,
    heading along the path, and the sight segment misses the interior of every obstacle
    (shapely, independent of the occlusion kernel)."""
    g = su.grid
    gx, gy = np.meshgrid(g.xs, g.ys)
    cells = np.column_stack([gx[g.in_domain], gy[g.in_domain]])
    parts = [shapely.Point(cx, cy).buffer(r - 1e-6, quad_segs=64) for cx, cy, r in su.obstacles]
    if su.shapes is not None:
        parts += [p.buffer(-1e-6) for p in su.shapes.obstacles]
        if su.shapes.custom_domain:
            parts.append(shapely.box(-1, -1, 1e3, 1e3).difference(su.shapes.domain.buffer(1e-6)))
    blocks = shapely.union_all(parts)
    shapely.prepare(blocks)
    seen = np.zeros(len(cells), dtype=bool)
    fp = su.footprint
    for path in paths:
        arc = path.arclen
        for s in np.arange(0.0, arc[-1], step):
            k = int(np.searchsorted(arc, s))
            x, y = path.pts[k]
            th = path.heading_at(k)
            d = np.hypot(cells[:, 0] - x, cells[:, 1] - y)
            bear = np.arctan2(cells[:, 1] - y, cells[:, 0] - x)
            off = np.abs(np.remainder(bear - th + math.pi, 2 * math.pi) - math.pi)
            cand = np.flatnonzero(~seen & (d < fp.radius) & (off < fp.half_angle) & (d > 0.05))
            if not cand.size:
                continue
            lines = shapely.linestrings(
                np.stack([np.tile([x, y], (cand.size, 1)), cells[cand]], axis=1)
            )
            seen[cand[~shapely.intersects(lines, blocks)]] = True
    return cells, seen


@pytest.mark.parametrize("seed", [0, 1])
def test_lawnmower_sweep_stays_free_and_sees_every_free_cell(seed):
    """obstacles (occluding circles): every sample of every sweep path lies in the drive
    region C (D less wall_margin, obstacles grown by clearance + obstacle_margin; 1 cm), and the
    camera sees every cell of D along the planned sweeps despite the shadows, except < 0.1 %
    of them, all within 0.25 m of an obstacle's face or a wall."""
    su, ctx = _setup("obstacles", seed, "lawnmower")
    pol = LawnmowerPolicy(ctx)
    grow = su.scenario.obstacles.clearance + pol.opt.obstacle_margin
    for path in pol.sweep_paths:
        gap = (
            np.hypot(
                path.pts[:, None, 0] - su.obstacles[None, :, 0],
                path.pts[:, None, 1] - su.obstacles[None, :, 1],
            )
            - su.obstacles[None, :, 2]
        )
        # outside every grown circle, up to 1 cm where a link joins a pass end on C's
        # boundary to the nearest lattice node (the guard's clearance is 0.3 m smaller)
        assert gap.min() >= grow - 0.01
        m = pol.opt.wall_margin
        assert path.pts.min() >= m - 1e-6 and path.pts.max() <= 15.0 - m + 1e-6
    cells, seen = _seen_by(su, pol.sweep_paths)
    # all but a few cells on an obstacle's face or a wall, seen only at a grazing angle from the
    # passes and left to the mop-up (which looks at them from a pose that sees them)
    assert seen.mean() > 0.999
    miss = cells[~seen]
    face = (
        np.hypot(
            miss[:, None, 0] - su.obstacles[None, :, 0], miss[:, None, 1] - su.obstacles[None, :, 1]
        )
        - su.obstacles[None, :, 2]
    )
    wall = np.minimum(
        np.minimum(miss[:, 0], 15.0 - miss[:, 0]), np.minimum(miss[:, 1], 15.0 - miss[:, 1])
    )
    assert np.all(np.minimum(face.min(axis=1, initial=np.inf), wall) < 0.25), miss


def test_lawnmower_plans_round_polygons():
    """warehouse (an L-shaped hall with racks): the sweeps keep to C (clear of every rack by
    its clearance + margin, inside the hall by the wall margin) and the camera sees all but
    a handful (< 0.1 %) of D's cells from them: cells on a rack's corner, seen only at a
    grazing angle, left to the mop-up."""
    su, ctx = _setup("warehouse", 0, "lawnmower")
    pol = LawnmowerPolicy(ctx)
    grow = su.scenario.obstacles.clearance + pol.opt.obstacle_margin
    racks = shapely.union_all(list(su.shapes.obstacles))
    inner = su.shapes.domain.buffer(-pol.opt.wall_margin + 0.01)
    for path in pol.sweep_paths:
        pts = shapely.points(path.pts)
        assert np.all(shapely.distance(racks, pts) >= grow - 0.01)
        assert np.all(shapely.covers(inner, pts))
    _, seen = _seen_by(su, pol.sweep_paths)
    assert seen.mean() > 0.999


def test_cvt_goals_lie_in_free_space_and_are_seen():
    """obstacles and warehouse, nothing covered yet and a run of random poses: every target
    lies in F (D outside the obstacles), and its agent's view position (the end of its route,
    or the stand-off point on the way) lies in C and sees the target (shapely sight line)."""
    rng = np.random.default_rng(3)
    for name in ("obstacles", "warehouse"):
        su, ctx = _setup(name, 0, "cvt")
        pol = CvtPolicy(ctx)
        free = pol.free
        assert free is not None
        blocks = shapely.union_all(
            [shapely.Point(cx, cy).buffer(r - 1e-6) for cx, cy, r in su.obstacles]
            + ([p.buffer(-1e-6) for p in su.shapes.obstacles] if su.shapes else [])
        )
        g = su.grid
        level = np.zeros((g.ny, g.nx))

        class Mem:
            kind = "shared"

            def __init__(self, q):
                self.q = q

            def level(self, i):
                return self.q

        n = su.initial_poses.shape[0]
        checked = 0
        for k in range(4):
            poses = su.initial_poses.copy()
            if k:
                pts = free.nodes[rng.choice(len(free.nodes), n, replace=False)]
                poses[:, :2] = pts
                poses[:, 2] = rng.uniform(-math.pi, math.pi, n)
            obs = Observation(0.0, k * 100, poses, np.zeros((n, 3)), np.ones(n, bool), Mem(level))
            pol.last_update = -1
            pol.update_targets(obs)
            for i in range(n):
                t = pol.targets[i]
                if not np.all(np.isfinite(t)):
                    continue
                assert free.in_seen(t)
                route = pol.routes[i]
                if route is not None and len(route):
                    view = route[-1]
                else:
                    off = t - poses[i, :2]
                    view = t - off / np.hypot(*off) * pol.stand[i]
                assert free.contains(view[None, :])[0] or np.hypot(*(view - poses[i, :2])) < 1e-9
                assert not shapely.intersects(shapely.LineString([view, t]), blocks)
                checked += 1
        assert checked >= 8


class _OneCellLeft:
    """A coverage memory (`level(i)`, (ny, nx)) at C* everywhere but one cell."""

    def __init__(self, shape: tuple[int, int], cstar: float, cell: int) -> None:
        self.q = np.full(shape, cstar)
        self.q.ravel()[cell] = 0.0

    def level(self, i: int) -> np.ndarray:
        return self.q


def _mop_up_case(name: str):
    """Agent 0 of `name` (seed 0) done with its strip; the one uncovered cell of D lies in the
    middle of another agent's strip, reachable and seen. Returns (policy, observation, cell)."""
    su, ctx = _setup(name, 0, "lawnmower")
    pol = LawnmowerPolicy(ctx)
    g = su.grid
    other = int(np.flatnonzero(pol.strip_of != pol.strip_of[0])[0])
    x0, y0, x1, y1 = pol.strips[int(pol.strip_of[other])]
    gx, gy = np.meshgrid(g.xs, g.ys)
    inside = g.in_domain & (gx > x0 + 0.5) & (gx < x1 - 0.5) & (gy > y0 + 0.5) & (gy < y1 - 0.5)
    if pol.free is not None:
        inside &= pol.free.contains(np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
    cell = int(np.flatnonzero(inside.ravel())[inside.sum() // 2])
    memory = _OneCellLeft(g.in_domain.shape, float(np.max(pol.target)), cell)
    n = su.initial_poses.shape[0]
    obs = Observation(100.0, 2000, su.initial_poses.copy(), np.zeros((n, 3)), np.ones(n, bool),
                      memory)  # fmt: skip
    return pol, obs, cell


def test_lawnmower_mop_up_helps_beyond_its_strip_only_among_obstacles():
    """With obstacles a strip's cells may lie beyond a passage its own agent cannot get through
    (obstacles seed 4: a neighbour idle in the corridor held it for 480 s at 98.3 %), so an agent
    with nothing left in its strip takes the nearest cell of D; without obstacles (paper) the
    mop-up keeps to its strip, as before (the paper scenario's runs are unchanged)."""
    pol, obs, cell = _mop_up_case("obstacles")
    st = pol.state[0]
    pol._next_target(0, obs, st)
    assert (st.phase, st.target) == ("mop_travel", cell)
    pol, obs, cell = _mop_up_case("paper")
    st = pol.state[0]
    pol._next_target(0, obs, st)
    assert (st.phase, st.target) == ("idle", -1)


def test_lawnmower_idle_agent_looks_again_after_a_hold():
    """An agent that went idle because the only cell left was one it leaves alone for a while
    (given up after the guard held it) takes that cell once the hold is over: it looks again
    every RETRY_S seconds instead of staying idle for good (obstacles seed 7 stopped at 98.4 %)."""
    from anisocov.policies.lawnmower import RETRY_S

    pol, obs, cell = _mop_up_case("obstacles")
    st = pol.state[0]
    g = pol.ctx.setup.grid
    st.avoid = [(float(g.xs[cell % g.nx]), float(g.ys[cell // g.nx]), 2.5, obs.t + 20.0)]
    pol._next_target(0, obs, st)
    assert (st.phase, st.retry_at) == ("idle", obs.t + RETRY_S)
    early = Observation(obs.t + 19.0, obs.step, obs.poses, obs.integrals, obs.active, obs.memory)
    pol._agent(0, early, st)  # the retry finds the cell still held: idle again
    assert st.phase == "idle" and st.retry_at == early.t + RETRY_S
    late = Observation(obs.t + 25.0, obs.step, obs.poses, obs.integrals, obs.active, obs.memory)
    pol._agent(0, late, st)
    assert (st.phase, st.target) == ("mop_travel", cell)
