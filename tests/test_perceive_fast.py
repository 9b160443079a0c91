"""The compiled agent-to-agent perception (issue 16, case (b)) is the NumPy code it replaced.

`perception.perceive` of a team with one sensor and no obstacles or polygons groups the pairs
with `perception_kernel.pair_frames` and `perceived` (the bearings by np.arctan2); here the
former `perceive` (kept below as the reference, verbatim) and the new one meet on random
teams, with and without the proximity ring, bit for bit and field by field; and the other
cases (obstacles, a mixed team), which keep the loop, still agree with it. The same for
`perception.blind_closing` of a one-sensor team (the former one kept below), and for
`perception_kernel.grid_pairs` against `neighbours.close_pairs`.

The compiled perception of every other world (issue 26: circles, polygons, a mixed team, the
ring; `perception_kernel.world_frames`, `world_perceived`) meets `perception.
perceive_reference` (the rows path it replaced) on random worlds, bit for bit, and its nearest
surface points are checked against geometry computed apart: a circle's lies on the circle on
the ray from its centre, a polygon's is as far from the agent as shapely's distance to the
polygon's boundary, and no point of the boundary (sampled densely) is nearer.
"""

from __future__ import annotations

import dataclasses
from collections import defaultdict
from types import SimpleNamespace

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from anisocov import load_scenario
from anisocov.kernels.perception import grid_pairs, world_frames
from anisocov.model.control import Neighbours
from anisocov.model.edges import ShapeArrays, ring_edges
from anisocov.model.geometry import FloatArray
from anisocov.model.neighbours import DENSE_MAX, close_pairs
from anisocov.model.sensing import Footprint, detects, detects_each
from anisocov.sim import perception
from anisocov.world.setup import Setup, build_setup
from anisocov.world.team import Team


def _perceive_reference(seen: FloatArray, speeds: FloatArray, su: Setup) -> dict[int, Neighbours]:
    """What each agent perceives (agents absent: nothing): the agents and obstacles in its S_i,
    plus, with the optional proximity ring, agents closer than `ring_radius` (flagged omni).

    seen: (N, 3) poses as the agents perceive them (true or noisy); speeds: (N,) the u_j each
    agent applied last (what a neighbour can observe).
    """
    fp = su.footprint
    lp = su.loop
    ring = lp.ring_radius
    n = seen.shape[0]
    reach = fp.radius if su.team.uniform_sensor else float(su.team.radius.max())
    pairs = perception._pairs(seen, max(reach, ring))
    polys = su.shape_arrays.n_polygons
    if not pairs.size and not su.obstacles.size and not polys:
        return {}
    rows: defaultdict[int, list[tuple[FloatArray, float, float, float, float, bool, float]]]
    rows = defaultdict(list)  # only agents that perceive something get an entry
    if pairs.size:
        a, b = pairs[:, 0], pairs[:, 1]
        d = np.hypot(*(seen[a, :2] - seen[b, :2]).T)
        near = d < ring
        for obs, tgt in ((a, b), (b, a)):
            sees = perception._detect(su, seen[obs], seen[tgt, :2], obs)
            for i, j, by_ring in zip(
                obs[sees | near].tolist(), tgt[sees | near].tolist(),
                (~sees & near)[sees | near].tolist(), strict=True,
            ):  # fmt: skip
                rows[i].append(
                    (seen[j, :2], seen[j, 2], speeds[j], 0.0, su.avoidance.safety_radius,
                     bool(by_ring), fp.radius if su.team.uniform_sensor else su.team.radius[i])
                )  # fmt: skip
    if su.obstacles.size:
        obs_det = lp.clearance + lp.avoid_band
        k_obs = su.obstacles.shape[0]
        c = su.obstacles[:, :2]
        off = seen[:, None, :2] - c[None, :, :]  # (N, K, 2)
        dist = np.hypot(off[..., 0], off[..., 1])
        nearest = c[None] + su.obstacles[None, :, 2:3] * off / np.maximum(dist, 1e-12)[..., None]
        owners = np.repeat(np.arange(n), k_obs)
        sees = perception._detect(su, seen[owners], nearest.reshape(-1, 2), owners).reshape(
            n, k_obs
        )
        for i, k in zip(*(x.tolist() for x in np.nonzero(sees)), strict=True):
            rows[i].append((c[k], 0.0, 0.0, su.obstacles[k, 2], lp.clearance, False, obs_det))
    if polys:
        perception._perceive_polygons(seen, su, rows)
    out: dict[int, Neighbours] = {}
    for i in sorted(rows):
        r = rows[i]
        omni = np.array([x[5] for x in r])
        out[i] = Neighbours(
            np.array([x[0] for x in r]),
            np.array([x[1] for x in r]),
            np.array([x[2] for x in r]),
            np.array([x[3] for x in r]),
            np.array([x[4] for x in r]),
            omni if omni.any() else None,
            np.array([x[6] for x in r]),
        )
    return out


def _same(got, want):
    assert list(got) == list(want)  # the same agents, in the same (increasing) order
    for i, nb in want.items():
        g = got[i]
        for f in ("positions", "headings", "speeds", "radius", "safety", "omni", "detection"):
            x, y = getattr(g, f), getattr(nb, f)
            if y is None:
                assert x is None, (i, f)
                continue
            assert x.dtype == y.dtype and x.shape == y.shape, (i, f)
            assert np.array_equal(x, y), (i, f)


SETUPS = [
    ("paper", ["agents.count=60", "domain.width=80", "domain.height=80"]),
    ("paper", ["agents.count=6", "agents.start_separation=2", "safety.ring_radius=2.0"]),
    ("paper", ["agents.count=100", "domain.width=60", "domain.height=60",
               "safety.ring_radius=1.5", "agents.start_separation=2"]),
    ("crowded", []),
    ("obstacles", []),  # the rows path (obstacles)
    ("mixed", []),  # the rows path (each agent its own sensor)
]  # fmt: skip


@pytest.mark.parametrize(("name", "overrides"), SETUPS)
def test_perceive_is_the_reference(name, overrides):
    su = build_setup(load_scenario(name, overrides), 0)
    rng = np.random.default_rng(7 * len(name) + len(overrides))
    w = su.grid.nx * su.grid.cell
    found = 0
    for trial in range(60):
        n = su.team.radius.shape[0]
        side = w * (0.2 + 0.8 * rng.random())
        seen = np.column_stack(
            [rng.uniform(0, side, n), rng.uniform(0, side, n), rng.uniform(-7, 7, n)]
        )
        if trial % 5 == 0:  # coincident agents (d = 0) and exact pi/2 offsets
            seen[1] = seen[0]
            seen[2, :2] = seen[0, :2] + [0.0, 1.0]
            seen[0, 2] = 0.0
        speeds = rng.normal(0, 1, n)
        want = _perceive_reference(seen, speeds, su)
        _same(perception.perceive(seen, speeds, su), want)
        found += sum(len(v) for v in want.values())
    assert found > 20


def _blind_closing_reference(
    before: FloatArray, after: FloatArray, fp: Footprint, team: Team | None = None
) -> bool:
    """Did some pair within R get closer from `before` to `after` (N, 3) while neither saw
    the other at `before`? With a mixed `team`, each agent sees with its own sector and R is
    the largest of the team."""
    pairs = perception._pairs(before, fp.radius if team is None else float(team.radius.max()))
    if not pairs.size:
        return False
    i, j = pairs[:, 0], pairs[:, 1]
    d0 = np.hypot(*(before[i, :2] - before[j, :2]).T)
    d1 = np.hypot(*(after[i, :2] - after[j, :2]).T)
    closing = d1 < d0 - 1e-12
    if not np.any(closing):
        return False
    i, j = i[closing], j[closing]
    if team is None:
        seen = detects(before[i], before[j, :2], fp) | detects(before[j], before[i, :2], fp)
    else:
        rad, ha = team.radius, team.half_angle
        seen = detects_each(before[i], before[j, :2], rad[i], ha[i]) | detects_each(
            before[j], before[i, :2], rad[j], ha[j]
        )
    return bool(np.any(~seen))


@pytest.mark.parametrize("n", [2, 5, 30, 48, 49, 100])
def test_blind_closing_is_the_reference(n):
    rng = np.random.default_rng(n)
    hits = [0, 0]
    for trial in range(150):
        fp = Footprint(float(rng.uniform(1, 6)), float(rng.uniform(0.2, 1.4)))
        side = float(rng.uniform(2, 40))
        before = np.column_stack(
            [rng.uniform(0, side, n), rng.uniform(0, side, n), rng.uniform(-7, 7, n)]
        )
        after = before.copy()
        after[:, :2] += rng.normal(0, 0.3, (n, 2)) * (rng.random((n, 1)) < 0.7)
        if trial % 7 == 0:
            after = before.copy()  # nobody moved
        if trial % 11 == 0:
            before[1] = before[0]  # coincident: seen by neither (d = 0)
        want = _blind_closing_reference(before, after, fp)
        assert perception.blind_closing(before, after, fp) == want
        hits[want] += 1
    assert min(hits) > 5 or n == 2


def test_grid_pairs_is_close_pairs():
    rng = np.random.default_rng(48)
    fallbacks = 0
    for trial in range(1500):
        n = int(rng.integers(DENSE_MAX + 1, 200))
        side = float(rng.choice([5.0, 50.0, 300.0]))
        poses = np.column_stack(
            [rng.uniform(0, side, n), rng.uniform(0, side, n), rng.uniform(-3, 3, n)]
        )
        if trial % 9 == 0:  # spread over too many bins: the k-d tree answers
            poses[: n // 8, :2] *= 1e8
        if trial % 13 == 0:
            poses[int(rng.integers(0, n)), 2] = np.nan  # headings play no part
        radius = float(rng.uniform(0, 8)) if trial % 17 else 0.0
        pairs, ok = grid_pairs(poses, radius)
        if not ok:
            fallbacks += 1
            continue
        want = close_pairs(poses[:, :2], radius)
        assert pairs.dtype == want.dtype and pairs.shape == want.shape
        assert np.array_equal(pairs, want)
        assert np.array_equal(perception._pairs(poses, radius), want)
    assert 0 < fallbacks < 1000  # most runs take the grid
    poses[0, 0] = np.inf  # a non-finite position: close_pairs would ask the tree
    assert not grid_pairs(poses, 1.0)[1]


def _random_world(su: Setup, rng: np.random.Generator, side: float) -> tuple[Setup, list]:
    """`su` with 0-6 random circles and 0-4 random polygons (regular 3- to 6-gons, and an L)
    scattered over a side x side square: the geometry only (`obstacles`, `shape_arrays`)."""
    kc = int(rng.integers(0, 7))
    circles = np.column_stack(
        [rng.uniform(0, side, kc), rng.uniform(0, side, kc), rng.uniform(0.2, 2.0, kc)]
    )
    rings = []
    for _ in range(int(rng.integers(0, 5))):
        c, r = rng.uniform(0, side, 2), rng.uniform(0.3, 2.5)
        if rng.random() < 0.25:  # a concave L
            ring = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
            rings.append(c + r * (ring - 1.0))
        else:
            m = int(rng.integers(3, 7))
            ang = rng.uniform(0, 2 * np.pi) + 2 * np.pi * np.arange(m) / m
            rings.append(c + r * np.column_stack([np.cos(ang), np.sin(ang)]))
    edges = [ring_edges(r) for r in rings]
    start = np.cumsum([0] + [len(e) for e in edges]).astype(np.int64)
    arrays = ShapeArrays(
        np.zeros((0, 4)), np.concatenate(edges) if edges else np.zeros((0, 4)), start
    )
    world = dataclasses.replace(su, obstacles=circles, shapes=SimpleNamespace(arrays=arrays))
    return world, rings


WORLDS = [
    ("obstacles", []),
    ("paper", ["agents.count=12", "safety.ring_radius=2.5", "agents.start_separation=1"]),
    ("mixed", []),
    ("mixed", ["safety.ring_radius=3.0"]),
    ("warehouse", []),
]


@pytest.mark.parametrize(("name", "overrides"), WORLDS)
def test_perceive_world_is_the_reference(name, overrides):
    base = build_setup(load_scenario(name, overrides), 0)
    rng = np.random.default_rng(26 + 5 * len(name) + len(overrides))
    n = base.team.radius.shape[0]
    w = base.grid.nx * base.grid.cell
    kinds = defaultdict(int)
    for trial in range(80):
        side = w * (0.3 + 0.7 * rng.random())
        su, rings = _random_world(base, rng, side) if trial % 4 else (base, [])
        seen = np.column_stack(
            [rng.uniform(0, side, n), rng.uniform(0, side, n), rng.uniform(-7, 7, n)]
        )
        if trial % 5 == 0 and su.obstacles.size:  # an agent at a circle's centre (d = 0)
            seen[0, :2] = su.obstacles[0, :2]
        if trial % 3 == 0 and rings:  # an agent on a vertex, another on an edge's midpoint
            seen[1 % n, :2] = rings[0][0]
            seen[2 % n, :2] = 0.5 * (rings[0][0] + rings[0][1])
        if trial % 7 == 0:  # coincident agents, exact axis offsets
            seen[1 % n] = seen[0]
            seen[2 % n, :2] = seen[0, :2] + [0.0, 1.0]
            seen[0, 2] = 0.0
        speeds = rng.normal(0, 1, n)
        want = perception.perceive_reference(seen, speeds, su)
        _same(perception.perceive(seen, speeds, su), want)
        if not su.shape_arrays.n_polygons and not overrides and name != "mixed":
            _same(perception.perceive(seen, speeds, su), _perceive_reference(seen, speeds, su))
        for nb in want.values():
            kinds["agent"] += int(np.sum(nb.safety == su.avoidance.safety_radius))
            kinds["circle"] += int(np.sum(nb.radius > 0))
            kinds["polygon"] += int(np.sum((nb.radius == 0) & (nb.safety == su.loop.clearance)))
            kinds["ring"] += 0 if nb.omni is None else int(nb.omni.sum())
    assert kinds["agent"] > 20 and kinds["circle"] > 20 and kinds["polygon"] > 20, kinds
    if any("ring" in o for o in overrides):
        assert kinds["ring"] > 0, kinds


def test_world_frames_nearest_points_are_the_geometry():
    # the nearest surface points, against geometry computed apart from the kernel
    rng = np.random.default_rng(2026)
    base = build_setup(load_scenario("obstacles"), 0)
    checked = [0, 0]
    for _ in range(40):
        su, rings = _random_world(base, rng, 15.0)
        seen = np.column_stack(
            [rng.uniform(0, 15, 5), rng.uniform(0, 15, 5), rng.uniform(-4, 4, 5)]
        )
        arr = su.shape_arrays
        circles = su.obstacles
        _, _, _, _, near = world_frames(
            seen, np.zeros((0, 2), dtype=np.intp), circles, arr.poly_edges, arr.poly_start
        )
        kc, kp = circles.shape[0], len(rings)
        for i in range(5):
            for k in range(kc):
                pt = near[i * kc + k]
                c, rho = circles[k, :2], circles[k, 2]
                assert np.hypot(*(pt - c)) == pytest.approx(rho, abs=1e-12)
                u, v = pt - c, seen[i, :2] - c  # on the ray from the centre to the agent
                assert u[0] * v[1] - u[1] * v[0] == pytest.approx(0.0, abs=1e-9)
                assert u @ v > 0
                checked[0] += 1
            for k, ring in enumerate(rings):
                pt = near[5 * kc + i * kp + k]
                bound = Polygon(ring).exterior
                q = seen[i, :2]
                assert bound.distance(Point(pt)) < 1e-9  # on the boundary
                assert np.hypot(*(pt - q)) == pytest.approx(bound.distance(Point(q)), abs=1e-9)
                t = np.linspace(0, 1, 400)[:, None]
                dense = np.concatenate(
                    [a + t * (b - a) for a, b in zip(ring, np.roll(ring, -1, 0), strict=True)]
                )
                assert np.hypot(*(pt - q)) <= np.hypot(*(dense - q).T).min() + 1e-12
                checked[1] += 1
    assert min(checked) > 50
