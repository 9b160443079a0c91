"""`ours` plans with what its camera sees (issue 26): the occluded dose of its candidates
against a brute-force integral of S times the hard visibility along the arc, and its travel
field against the closed-form octile distance of an 8-connected grid and a detour around an
obstacle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from anisocov import load_scenario
from anisocov.model.occlusion import hidden
from anisocov.model.sensing import sensing_function
from anisocov.policies.base import PolicyContext
from anisocov.policies.ours import OursPolicy, free_space_graph
from anisocov.world.setup import build_setup

LIMITS = ["policy.max_speed=3.2", "policy.max_turn_rate=2.0"]


def make_policy(extra: list[str]) -> OursPolicy:
    scn = load_scenario("paper", ["policy.name=ours", *LIMITS, *extra])
    su = build_setup(scn, 0)
    n = su.initial_poses.shape[0]
    return OursPolicy(PolicyContext(su, scn.simulation.dt, n, np.random.default_rng(0)))


def brute_force_seen(pose: np.ndarray, u: float, w: float, pol: OursPolicy) -> float:
    """sum_p a int_0^T S(q(t), p) vis(q(t), p) dt over every cell centre of D, with q(t) by
    midpoint Euler steps of the unicycle (1) and vis the hard visibility from q(t) itself at
    every instant (not the policy's few viewpoints)."""
    grid = pol.ctx.setup.grid
    occ = pol.ctx.setup.occlusion
    assert occ is not None
    gx, gy = np.meshgrid(grid.x0 + (np.arange(grid.nx) + 0.5) * grid.cell,
                         grid.y0 + (np.arange(grid.ny) + 0.5) * grid.cell)  # fmt: skip
    pts = np.column_stack([gx.ravel(), gy.ravel()])[grid.in_domain.ravel()]
    fp = pol.ctx.setup.footprint
    n_t, horizon = 100, pol.opt.horizon
    h = horizon / n_t
    q = pose.astype(float).copy()
    dose = np.zeros(pts.shape[0])
    box = (-math.inf, -math.inf, math.inf, math.inf)
    for _ in range(n_t):
        q_mid = q + 0.5 * h * np.array([u * math.cos(q[2]), u * math.sin(q[2]), w])
        near = np.flatnonzero((pts[:, 0] - q_mid[0]) ** 2 + (pts[:, 1] - q_mid[1]) ** 2
                              < fp.radius**2)  # fmt: skip
        seen = ~hidden(q_mid, pts[near, 0], pts[near, 1], occ.occluders, box)
        dose[near] += h * sensing_function(pts[near], q_mid, fp) * seen
        q = q + h * np.array([u * math.cos(q_mid[2]), u * math.sin(q_mid[2]), w])
    return grid.cell**2 * float(dose.sum())


def test_occluded_scores_are_the_dose_the_camera_sees():
    """An obstacle of radius 1 m 3 m ahead of the agent hides a shadow of its sector: on an
    uncovered D (the gap C* everywhere, above any one pass's dose) the score of each moving
    candidate is the brute-force seen dose to 4 % of the unoccluded mass, while the unoccluded
    footprint would overcount the straight candidate by more than 10 %."""
    pol = make_policy(["obstacles.circles=[{x=10.5, y=7.5, radius=1.0}]", "policy.ours.stride=1",
                       "policy.ours.views=4"])  # fmt: skip
    assert pol.occ is not None
    pose = np.array([7.5, 7.5, 0.0])
    level = np.zeros((pol.ctx.setup.grid.ny, pol.ctx.setup.grid.nx))
    scores = pol.scores(pose, pol.gap(level))
    blind = pol.cand.area * np.bincount(pol.cand.owner, weights=pol.cand.dose)
    moving = np.flatnonzero(pol.cand.controls[:, 0] > 0)
    brute = np.array([brute_force_seen(pose, *pol.cand.controls[k], pol) for k in moving])
    np.testing.assert_allclose(scores[moving], brute, atol=0.04 * blind.max())
    straight = int(np.flatnonzero((pol.cand.controls[:, 0] == 3.2)
                                  & (pol.cand.controls[:, 1] == 0.0))[0])  # fmt: skip
    assert blind[straight] > 1.1 * scores[straight]


def test_without_occlusion_the_scores_are_unchanged_by_the_views():
    """With `occlusion.enabled = false` the doses are the unoccluded ones whatever `views` says
    (the same candidates, bit for bit)."""
    a = make_policy(["obstacles.circles=[{x=10.5, y=7.5, radius=1.0}]", "occlusion.enabled=false"])
    b = make_policy(["obstacles.circles=[{x=10.5, y=7.5, radius=1.0}]", "occlusion.enabled=false",
                     "policy.ours.views=5"])  # fmt: skip
    assert a.occ is None and b.occ is None
    np.testing.assert_array_equal(a.cand.dose, b.cand.dose)


def test_travel_field_is_the_octile_distance_on_an_empty_grid():
    """Dijkstra on the 8-connected cells from one cell: the shortest path of axis and diagonal
    steps, cell (|dx| + |dy| + (sqrt 2 - 2) min(|dx|, |dy|)) in closed form."""
    from scipy.sparse.csgraph import dijkstra

    su = build_setup(load_scenario("paper"), 0)
    g = free_space_graph(su.grid, 0.0, 0.0)
    src = 40 * su.grid.nx + 25
    d = dijkstra(g, directed=False, indices=[src], min_only=True).reshape(su.grid.ny, -1)
    rows, cols = np.mgrid[0 : su.grid.ny, 0 : su.grid.nx]
    ax, ay = np.abs(cols - 25), np.abs(rows - 40)
    octile = su.grid.cell * (ax + ay + (math.sqrt(2) - 2) * np.minimum(ax, ay))
    np.testing.assert_allclose(d, octile, rtol=1e-12, atol=1e-12)


def test_travel_field_goes_around_an_obstacle():
    """From the uncovered cells right behind a 1 m obstacle (clearance 1 m), the field at the
    agent in front of it is at least the shortest free path around the inflated disc of radius
    2 m: two tangents and an arc, longer than the straight line through it."""
    pol = make_policy(["obstacles.circles=[{x=7.5, y=7.5, radius=1.0}]"])
    grid = pol.ctx.setup.grid
    level = np.ones((grid.ny, grid.nx))
    level[74:76, 100:102] = 0.0  # about (10.05, 7.45): 2.55 m behind the centre
    fld = pol.field(pol.gap(level), (0, 0))
    start = fld[75, 45]  # (4.55, 7.55): 2.95 m in front
    a, b, rad = 2.95, 2.55, 2.0
    around = (math.sqrt(a * a - rad * rad) + math.sqrt(b * b - rad * rad)
              + rad * (math.pi - math.acos(rad / a) - math.acos(rad / b)))  # fmt: skip
    assert start >= around - 2 * grid.cell
    assert start <= 1.1 * around  # octile steps overestimate a Euclidean path by < 8.3 %
    assert start > a + b + 0.3  # far more than the blocked straight line


@pytest.mark.parametrize("bad", ["policy.ours.views=0", "policy.ours.seek=around"])
def test_bad_new_options_are_refused(bad):
    from anisocov.config.sections import ScenarioError

    with pytest.raises(ScenarioError, match=r"policy\.ours"):
        load_scenario("paper", ["policy.name=ours", bad])


def test_home_weight_prefers_the_side_of_the_start():
    """With `home` > 0 an agent prefers the cells near its own start. Two equal uncovered discs
    left and right of an agent that has moved 2.5 m east of its start, heading north: without
    the weight the mirrored turns score the same (symmetry), with it the turn towards the
    start (west, left) scores more, by the ratio of exp(-d / home) over the two discs."""
    plain = make_policy([])
    homed = make_policy(["policy.ours.home=3"])
    grid = plain.ctx.setup.grid
    gx, gy = np.meshgrid(grid.x0 + (np.arange(grid.nx) + 0.5) * grid.cell,
                         grid.y0 + (np.arange(grid.ny) + 0.5) * grid.cell)  # fmt: skip
    pose = np.array([10.0, 7.5, 0.5 * math.pi])
    level = np.ones((grid.ny, grid.nx))
    for cx in (pose[0] - 3.0, pose[0] + 3.0):
        level[np.hypot(gx - cx, gy - (pose[1] + 3.0)) < 1.5] = 0.0
    home = homed.home_weight(np.array([7.5, 7.5, 0.0]))
    ctl = plain.cand.controls
    left = int(np.flatnonzero((ctl[:, 0] == 3.2) & (ctl[:, 1] == 2.0))[0])
    right = int(np.flatnonzero((ctl[:, 0] == 3.2) & (ctl[:, 1] == -2.0))[0])
    j0 = plain.scores(pose, plain.gap(level))
    j1 = homed.scores(pose, homed.gap(level), home)
    assert j0[left] == pytest.approx(j0[right], rel=0.02)
    # the discs' centres lie 3.5 m and 8.9 m from the start: the weights differ ~ e^(5.4 / 3)
    assert j1[left] > 2.0 * j1[right]


def test_paths_keep_the_clearance_of_polygon_obstacles():
    """A square obstacle [9, 11] x [6, 9] 1.5 m ahead of the agent at (7.5, 7.5) facing +x, with
    clearance 1 m: the straight candidate at 3.2 m/s passes x = 8.3 > 9 - 1 at t = T/4, so it is
    dropped; without the square it qualifies; a turn on the spot always does."""
    square = "obstacles.polygons=[[[9.0, 6.0], [11.0, 6.0], [11.0, 9.0], [9.0, 9.0]]]"
    with_sq = make_policy([square, "occlusion.enabled=false"])
    without = make_policy(["occlusion.enabled=false"])
    pose = np.array([7.5, 7.5, 0.0])
    ctl = with_sq.cand.controls
    straight = int(np.flatnonzero((ctl[:, 0] == 3.2) & (ctl[:, 1] == 0.0))[0])
    ok = with_sq.admissible(pose)
    assert not ok[straight]
    assert without.admissible(pose)[straight]
    assert ok[ctl[:, 0] == 0.0].all()
