"""The `cvt` baseline (Lloyd / Voronoi on (C* - Q)+, Cortes et al. 2004): partition, masses and
centroids against closed forms, Lloyd's fixed point for a linear density (the golden section),
the sector aim, the idle and empty-cell rules, obstacle handling, limits and options."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from scipy import integrate

from anisocov.config.loading import load_scenario
from anisocov.config.sections import ScenarioError
from anisocov.model.coverage import Grid
from anisocov.model.dynamics import unicycle_step
from anisocov.model.sensing import Footprint, sensing_function
from anisocov.policies.base import Observation, PolicyContext
from anisocov.policies.cvt import (
    CvtPolicy,
    aim_bearing,
    cell_centroids,
    push_out_of_obstacles,
    sector_centroid_distance,
    tracking_control,
    voronoi_labels,
)

try:
    from anisocov.world.setup import build_setup
except ImportError:  # before the loop's split (issue 12, step 1)
    from anisocov.sim.simulation import build_setup  # type: ignore[attr-defined,no-redef]

GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass
class FixedMemory:
    """A coverage memory with fixed levels: level(i) = levels[i] (own) or levels[0] (shared)."""

    levels: list[np.ndarray]
    kind: str = "shared"
    calls: list[int] = field(default_factory=list)

    def level(self, i: int) -> np.ndarray:
        self.calls.append(i)
        return self.levels[i if self.kind == "own" else 0]

    def shared(self) -> np.ndarray:
        return self.levels[0]

    def error(self) -> float:
        return 0.0

    def coverage_rate(self, pose: np.ndarray) -> float:
        return 0.0


def make_policy(sets: list[str], seed: int = 0) -> tuple[CvtPolicy, Grid]:
    scn = load_scenario("paper", ["policy.name=cvt", *sets])
    su = build_setup(scn, seed)
    n = su.initial_poses.shape[0]
    ctx = PolicyContext(su, scn.simulation.dt, n, np.random.default_rng(seed))
    return CvtPolicy(ctx), su.grid


def observe(poses: np.ndarray, mem: FixedMemory, step: int = 0, active=None) -> Observation:
    n = poses.shape[0]
    act = np.ones(n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
    return Observation(step * 0.05, step, poses.copy(), np.zeros((n, 3)), act, mem)


def level_from_density(grid: Grid, phi: np.ndarray, c_star: float = 1.0) -> np.ndarray:
    """Q with (C* - Q)+ = phi, for 0 <= phi <= C*."""
    return c_star - phi


def closed_loop(pol: CvtPolicy, poses: np.ndarray, mem: FixedMemory, seconds: float) -> np.ndarray:
    """Integrate Eq. (1) under the policy's nominal controls (fixed density, no guard)."""
    dt = pol.ctx.dt
    for k in range(round(seconds / dt)):
        c = pol.nominal(observe(poses, mem, k))
        poses = unicycle_step(poses, c[:, 0], c[:, 1], dt)
    return poses


# ----------------------------------------------------------------- sector centroid d_S


def test_sector_centroid_distance_matches_cartesian_quadrature():
    """d_S = int S x / int S over SF by scipy's adaptive quadrature of Eq. (3) as implemented
    in `sensing.sensing_function` (polar limits, an independent rule and code path)."""
    fp = Footprint(6.0, math.pi / 6)

    def s(d: float, phi: float) -> float:
        pt = np.array([[d * math.cos(phi), d * math.sin(phi)]])
        return float(sensing_function(pt, np.zeros(3), fp)[0])

    a = fp.half_angle
    num, _ = integrate.dblquad(lambda d, p: s(d, p) * d * math.cos(p) * d, -a, a, 0, 6.0)
    den, _ = integrate.dblquad(lambda d, p: s(d, p) * d, -a, a, 0, 6.0)
    assert sector_centroid_distance(fp) == pytest.approx(num / den, rel=1e-6)
    # S is nearly flat in d and peaks on the axis: a little beyond the uniform sector's
    # centroid 2 R sin(alpha) / (3 alpha) = 3.82 m, and short of R
    assert 2 * 6 * math.sin(a) / (3 * a) < num / den < 6.0


# -------------------------------------------------------- partition, mass and centroid


def square() -> tuple[Grid, np.ndarray]:
    grid = Grid.rectangle(15.0, 15.0, 0.1)
    return grid, grid.centres()[grid.in_domain]


def test_uniform_square_one_agent_centroid_is_the_centre():
    grid, pts = square()
    labels = voronoi_labels(pts, np.array([[2.0, 11.0]]))
    mass, cen = cell_centroids(labels, np.ones(pts.shape[0]), pts, 1, grid.cell_area)
    assert mass[0] == pytest.approx(225.0)  # |D| x 1
    np.testing.assert_allclose(cen[0], [7.5, 7.5], atol=1e-9)


def test_four_symmetric_agents_get_the_quadrant_centres():
    """Generators at (7.5 +- 1, 7.5 +- 2): the bisectors are x = 7.5 and y = 7.5, so the
    cells are the quadrants, centroids (3.75 or 11.25, 3.75 or 11.25), masses |D| / 4."""
    grid, pts = square()
    gen = np.array([[6.5, 5.5], [8.5, 5.5], [6.5, 9.5], [8.5, 9.5]])
    labels = voronoi_labels(pts, gen)
    mass, cen = cell_centroids(labels, np.ones(pts.shape[0]), pts, 4, grid.cell_area)
    np.testing.assert_allclose(mass, 225.0 / 4)
    expect = np.array([[3.75, 3.75], [11.25, 3.75], [3.75, 11.25], [11.25, 11.25]])
    np.testing.assert_allclose(cen, expect, atol=1e-9)


def test_voronoi_labels_small_and_large_teams_agree_with_brute_force():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 15, (2000, 2))
    for k in (1, 5, 40):  # 40: the k-d tree branch
        gen = rng.uniform(0, 15, (k, 2))
        brute = np.argmin(((pts[:, None, :] - gen[None]) ** 2).sum(-1), axis=1)
        np.testing.assert_array_equal(voronoi_labels(pts, gen), brute)


def test_linear_density_centroid_closed_form():
    """phi = x on [0, W]^2: x_bar = int x^2 / int x = 2W/3 = 10, y_bar = 7.5, mass W^2 H / 2.
    The midpoint rule sums x exactly and x^2 with error -h^2 W / 12, so the grid's x_bar is
    (W^3/3 - h^2 W/12) / (W^2/2) = 10 - h^2 / (6 W)."""
    grid, pts = square()
    labels = voronoi_labels(pts, np.array([[1.0, 1.0]]))
    mass, cen = cell_centroids(labels, pts[:, 0], pts, 1, grid.cell_area)
    assert mass[0] == pytest.approx(15.0**3 / 2, rel=1e-12)
    assert cen[0, 0] == pytest.approx(10.0 - 0.01 / 90, abs=1e-9)
    assert cen[0, 1] == pytest.approx(7.5, abs=1e-9)


def test_lloyd_iterations_reach_the_golden_section_for_a_linear_density():
    """Two generators, phi = x on a 15 x 3 strip: the fixed point has boundary b with
    g1 = 2b/3 (centroid of x on [0, b]), g2 = (2/3)(W^3 - b^3)/(W^2 - b^2), b = (g1 + g2)/2,
    i.e. b^2 + W b - W^2 = 0, b = W (sqrt 5 - 1)/2: g1 = 4.120, g2 = 8.240 (y = 1.5)."""
    grid = Grid.rectangle(15.0, 3.0, 0.1)
    pts = grid.centres()[grid.in_domain]
    gen = np.array([[1.0, 0.5], [2.0, 2.5]])
    for _ in range(300):
        labels = voronoi_labels(pts, gen)
        _, gen = cell_centroids(labels, pts[:, 0], pts, 2, grid.cell_area)
    b = 15.0 * GOLDEN
    np.testing.assert_allclose(gen, [[2 * b / 3, 1.5], [4 * b / 3, 1.5]], atol=0.05)


def test_closed_loop_agents_settle_on_the_lloyd_fixed_point():
    """The policy itself ("position" aim, its unicycle tracking, targets every period) on a
    fixed density proportional to x drives two agents to the golden-section centroids."""
    sets = ["domain.height=3", "agents.count=2", "agents.poses=[[1,0.5,0],[5,2.5,3]]"]
    pol, grid = make_policy([*sets, "policy.cvt.aim=position", "policy.cvt.idle_share=0"])
    phi = grid.centres()[..., 0] / 15.0
    mem = FixedMemory([level_from_density(grid, phi)])
    poses = closed_loop(pol, pol.ctx.setup.initial_poses.copy(), mem, 120.0)
    b = 15.0 * GOLDEN
    np.testing.assert_allclose(poses[:, :2], [[2 * b / 3, 1.5], [4 * b / 3, 1.5]], atol=0.1)
    assert pol.reasons == ["centroid", "centroid"]


# ------------------------------------------------------------------------- the aim


def blob_level(grid: Grid, centre: tuple[float, float], radius: float) -> np.ndarray:
    """Q = C* (covered) except an uncovered disc (Q = 0)."""
    c = grid.centres()
    inside = np.hypot(c[..., 0] - centre[0], c[..., 1] - centre[1]) < radius
    return np.where(inside, 0.0, 1.0)


def test_sector_aim_parks_the_footprint_centroid_on_the_target():
    """One agent, an uncovered disc centred at (10, 7.5) (a cell corner: the discrete disc is
    symmetric, so its centroid is the centre). The agent ends d_S short of it, facing it."""
    pol, grid = make_policy(
        ["agents.count=1", "agents.poses=[[3,3,2.5]]", "policy.cvt.idle_share=0"]
    )
    mem = FixedMemory([blob_level(grid, (10.0, 7.5), 1.0)])
    poses = closed_loop(pol, pol.ctx.setup.initial_poses.copy(), mem, 60.0)
    np.testing.assert_allclose(pol.targets[0], [10.0, 7.5], atol=1e-9)
    d_s = sector_centroid_distance(Footprint(6.0, math.pi / 6))
    x, y, th = poses[0]
    assert math.hypot(10.0 - x, 7.5 - y) == pytest.approx(d_s, abs=0.02)
    ahead = np.array([x + d_s * math.cos(th), y + d_s * math.sin(th)])
    np.testing.assert_allclose(ahead, [10.0, 7.5], atol=0.05)


def test_position_aim_drives_the_agent_onto_the_target():
    sets = ["agents.count=1", "agents.poses=[[3,3,2.5]]", "policy.cvt.idle_share=0"]
    pol, grid = make_policy([*sets, "policy.cvt.aim=position"])
    mem = FixedMemory([blob_level(grid, (10.0, 7.5), 1.0)])
    poses = closed_loop(pol, pol.ctx.setup.initial_poses.copy(), mem, 60.0)
    np.testing.assert_allclose(poses[0, :2], [10.0, 7.5], atol=0.02)


def annulus_level(grid: Grid) -> np.ndarray:
    """Uncovered only on the ring 5 <= |p - (7.5, 7.5)| <= 6 (centroid: the centre)."""
    c = grid.centres()
    rad = np.hypot(c[..., 0] - 7.5, c[..., 1] - 7.5)
    return np.where((rad >= 5.0) & (rad <= 6.0), 0.0, 1.0)


@pytest.mark.parametrize("idle", [0.0, 0.05])
def test_idle_rule_leaves_a_covered_centroid_for_the_nearest_uncovered_cell(idle):
    """The agent's sector centroid sits at (7.5, 8) on the covered disc inside the ring; the
    sector (to 6 m from (3.65, 8), half-angle 30 deg) reaches at most 3.8 m from the ring's
    centre, so it sees nothing uncovered. Pure Lloyd keeps the centroid (7.5, 7.5); the idle
    rule takes the ring cell nearest to z = (7.5, 8): the continuous ring's nearest point is
    (7.5, 12.5) at 4.5 m; the ring's cells (centres at >= 5 m) lie flat near the top, so the
    nearest cell is within 4.5..4.55 m of z and 5..5.05 m of the centre."""
    d_s = sector_centroid_distance(Footprint(6.0, math.pi / 6))
    pol, grid = make_policy(["agents.count=1", f"policy.cvt.idle_share={idle}"])
    poses = np.array([[7.5 - d_s, 8.0, 0.0]])
    pol.update_targets(observe(poses, FixedMemory([annulus_level(grid)])))
    if idle == 0:
        assert pol.reasons == ["centroid"]
        np.testing.assert_allclose(pol.targets[0], [7.5, 7.5], atol=1e-9)
    else:
        assert pol.reasons == ["idle"]
        t = pol.targets[0]
        assert 4.5 <= math.hypot(t[0] - 7.5, t[1] - 8.0) <= 4.55
        assert 5.0 <= math.hypot(t[0] - 7.5, t[1] - 7.5) <= 5.05


def test_empty_cell_goes_to_the_nearest_uncovered_cell_and_all_covered_stops():
    """Agents at (3, 7.5) and (12, 7.5) (bisector x = 7.5); uncovered only [10, 11] x [2, 3],
    inside agent 1's cell. Agent 0 (empty cell) heads for the blob's cell nearest to it, the
    centre (10.05, 2.95); agent 1 for the blob's centroid (10.5, 2.5)."""
    pol, grid = make_policy(
        ["agents.count=2", "policy.cvt.aim=position", "policy.cvt.idle_share=0"]
    )
    c = grid.centres()
    blob = (c[..., 0] > 10) & (c[..., 0] < 11) & (c[..., 1] > 2) & (c[..., 1] < 3)
    poses = np.array([[3.0, 7.5, 0.0], [12.0, 7.5, 0.0]])
    pol.update_targets(observe(poses, FixedMemory([np.where(blob, 0.5, 1.0)])))
    assert pol.reasons == ["nearest", "centroid"]
    np.testing.assert_allclose(pol.targets, [[10.05, 2.95], [10.5, 2.5]], atol=1e-9)
    assert pol.masses[0] == 0 and pol.masses[1] == pytest.approx(0.5 * 1.0)
    done = FixedMemory([np.ones((grid.ny, grid.nx))])
    out = pol.nominal(observe(poses, done, step=20))  # the next period
    assert pol.reasons == ["done", "done"]
    np.testing.assert_array_equal(out, 0.0)
    sector, _ = make_policy(["agents.count=2"])  # with a stand-off too: no backing off
    np.testing.assert_array_equal(sector.nominal(observe(poses, done)), 0.0)


def test_frozen_agents_are_not_generators_and_get_zero_controls():
    pol, grid = make_policy(
        ["agents.count=2", "policy.cvt.aim=position", "policy.cvt.idle_share=0"]
    )
    poses = np.array([[3.0, 7.5, 0.0], [12.0, 7.5, 0.0]])
    mem = FixedMemory([np.zeros((grid.ny, grid.nx))])  # uniform phi = C*
    out = pol.nominal(observe(poses, mem, active=[True, False]))
    assert pol.reasons == ["centroid", "frozen"]
    np.testing.assert_allclose(pol.targets[0], [7.5, 7.5], atol=1e-9)  # the whole square
    np.testing.assert_array_equal(out[1], 0.0)


def test_own_memory_weighs_each_cell_with_the_agents_own_level():
    """Halves x < 7.5 (agent 0) and x > 7.5 (agent 1). Agent 0's Q_0 = 0 everywhere: its
    centroid (3.75, 7.5). Agent 1's Q_1 has uncovered cells only in [2, 3]^2, in agent 0's
    half: agent 1's own cell is empty, so it heads for the nearest of them, (2.95, 2.95)."""
    pol, grid = make_policy(
        ["agents.count=2", "policy.cvt.aim=position", "policy.cvt.idle_share=0"]
    )
    c = grid.centres()
    blob = (c[..., 0] > 2) & (c[..., 0] < 3) & (c[..., 1] > 2) & (c[..., 1] < 3)
    mem = FixedMemory([np.zeros((grid.ny, grid.nx)), np.where(blob, 0.0, 1.0)], kind="own")
    pol.update_targets(observe(np.array([[3.75, 7.5, 0.0], [11.25, 7.5, 0.0]]), mem))
    assert pol.reasons == ["centroid", "nearest"]
    np.testing.assert_allclose(pol.targets, [[3.75, 7.5], [2.95, 2.95]], atol=1e-9)
    assert set(mem.calls) == {0, 1}


# ---------------------------------------------------------------- tracking and limits


def test_tracking_control_hand_cases():
    """k_p = 1, k_theta = 2, d = 2, limits 0.5 m/s and 1 rad/s."""
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    targets = np.array([[2.3, 0.0], [-5.0, 0.0], [1.5, 0.0], [2.0 + 0.2 * math.sqrt(2), 0.0]])
    out = tracking_control(poses, targets, 2.0, 1.0, 2.0, 0.5, 1.0)
    np.testing.assert_allclose(out[0], [0.3, 0.0], atol=1e-12)  # ahead, beyond the stand-off
    assert out[1, 0] == 0.0 and abs(out[1, 1]) == 1.0  # behind: turn on the spot, saturated
    np.testing.assert_allclose(out[2], [-0.5, 0.0], atol=1e-12)  # too close, facing: back off
    rot = np.array([[0.0, 0.0, math.pi / 4]])
    o = tracking_control(rot, targets[3:], 2.0, 1.0, 2.0, 10.0, 10.0)
    gap = 0.2 * math.sqrt(2)
    np.testing.assert_allclose(o[0], [gap * math.cos(math.pi / 4), -2.0 * math.pi / 4], atol=1e-12)
    # on the target (bearing undefined): straight back, k_p d = 2 saturated at 0.5; no target:
    # stand still
    none = tracking_control(
        poses[:2], np.array([[0.0, 0.0], [np.nan, np.nan]]), 2.0, 1.0, 2.0, 0.5, 1.0
    )
    np.testing.assert_array_equal(none, [[-0.5, 0.0], [0.0, 0.0]])


def test_policy_limits_override_the_default_caps():
    pol, _ = make_policy(["agents.count=1"])
    assert (pol.u_max, pol.w_max) == (0.5, 1.0)  # Options.speed_cap, turn_cap
    pol, grid = make_policy(["agents.count=1", "policy.max_speed=0.2", "policy.max_turn_rate=0.3"])
    assert (pol.u_max, pol.w_max) == (0.2, 0.3)
    mem = FixedMemory([blob_level(grid, (13.0, 13.0), 1.0)])
    for th in (0.0, math.pi / 4, math.pi):
        out = pol.nominal(observe(np.array([[1.0, 1.0, th]]), mem))
        assert abs(out[0, 0]) <= 0.2 + 1e-12 and abs(out[0, 1]) <= 0.3 + 1e-12
    out = pol.nominal(observe(np.array([[1.0, 1.0, math.pi / 4]]), mem))
    assert out[0, 0] == pytest.approx(0.2)  # facing a far target: at the limit


def test_targets_are_recomputed_once_per_period():
    pol, grid = make_policy(["agents.count=1", "policy.cvt.period=1.0"])
    mem = FixedMemory([np.zeros((grid.ny, grid.nx))])
    poses = np.array([[2.0, 2.0, 0.0]])
    seen = []
    for k in range(45):
        pol.nominal(observe(poses, mem, k))
        seen.append(pol.last_update)
    assert sorted(set(seen)) == [0, 20, 40]  # 1 s / 0.05 s = every 20 steps


# ----------------------------------------------------------------------- obstacles


def test_push_out_of_obstacles_closed_form():
    obs = np.array([[7.5, 7.5, 1.0]])
    np.testing.assert_allclose(push_out_of_obstacles(np.array([7.6, 7.5]), obs, 1.5), [10.0, 7.5])
    np.testing.assert_allclose(push_out_of_obstacles(np.array([1.0, 2.0]), obs, 1.5), [1.0, 2.0])


def test_aim_bearing_is_tangent_to_a_blocking_inflated_disc():
    """From the origin to (10, 0) past a disc at (5, 0.5) of radius 1 inflated by 1: the ray
    touches the circle of radius 2 (distance from the centre to the ray = 2) and passes below
    it (the side nearer the goal's bearing 0)."""
    obs = np.array([[5.0, 0.5, 1.0]])
    b = aim_bearing(np.zeros(2), np.array([10.0, 0.0]), obs, 1.0)
    ray = np.array([math.cos(b), math.sin(b)])
    c = np.array([5.0, 0.5])
    dist = abs(ray[0] * c[1] - ray[1] * c[0])  # |ray x c|
    assert dist == pytest.approx(2.0, rel=1e-12)
    assert b < 0
    assert aim_bearing(np.zeros(2), np.array([10.0, 0.0]), np.array([[5.0, 5.0, 1.0]]), 1.0) == 0


def test_agent_detours_round_an_obstacle_and_keeps_its_clearance():
    """A target behind a 1.5 m obstacle (clearance 1 m): the closed loop, with no guard,
    reaches it and never enters the clearance."""
    sets = [
        "agents.count=1",
        "agents.poses=[[2,7.4,0]]",
        "obstacles.circles=[{x=7.5,y=7.5,radius=1.5}]",
        "policy.cvt.aim=position",
        "policy.cvt.idle_share=0",
    ]
    pol, grid = make_policy(sets)
    mem = FixedMemory([blob_level(grid, (13.0, 7.5), 0.5)])
    poses = pol.ctx.setup.initial_poses.copy()
    gap, closest = math.inf, math.inf
    for k in range(round(90 / 0.05)):
        c = pol.nominal(observe(poses, mem, k))
        poses = unicycle_step(poses, c[:, 0], c[:, 1], 0.05)
        gap = min(gap, math.hypot(poses[0, 0] - 7.5, poses[0, 1] - 7.5) - 1.5 - 1.0)
        closest = min(closest, math.hypot(poses[0, 0] - 13.0, poses[0, 1] - 7.5))
    assert gap >= 0
    # it gets there; parked on a level that never rises (a fixed memory), it later gives the
    # cell up (the stall rule of issue 26), so the end pose is not checked
    assert closest < 0.1


# ------------------------------------------------------------------------- options


@pytest.mark.parametrize(
    ("override", "names"),
    [
        ("policy.cvt.bad=1", "bad"),
        ("policy.cvt.period=0", "period"),
        ("policy.cvt.aim=disc", "aim"),
        ("policy.cvt.idle_share=1.5", "idle_share"),
    ],
)
def test_bad_options_are_refused_naming_the_key(override, names):
    with pytest.raises(ScenarioError, match=names):
        load_scenario("paper", ["policy.name=cvt", override])


# ---------------------------------------------------------------------- end to end


def test_end_to_end_run_moves_the_team_safely_and_reproducibly():
    """40 s of `paper` under the loop (guard on). Agents that stood still would cover at most
    the union of their sectors, N alpha R^2 / |D| = 4 x 18.85 / 225 = 0.335 of D; the same
    seed gives the same dataset, another seed another."""
    from anisocov.sim.simulation import Simulation

    scn = load_scenario("paper", ["policy.name=cvt", "simulation.duration=40"])
    a = Simulation(scn, seed=0).run()
    b = Simulation(scn, seed=0).run()
    c = Simulation(
        load_scenario("paper", ["policy.name=cvt", "simulation.duration=5"]), seed=1
    ).run()
    cf = a.dataset["covered_fraction"].values
    assert cf[-1] > 4 * (math.pi / 6) * 36 / 225
    assert np.all(np.diff(cf) >= 0)
    for var in ("pos_x", "pos_y", "theta"):
        np.testing.assert_array_equal(a.dataset[var].values, b.dataset[var].values)
    assert not np.array_equal(
        a.dataset["covered_fraction"].values, c.dataset["covered_fraction"].values
    )
    assert a.summary["min_pair_distance"] >= 3.0
    assert a.summary["steps_outside_domain"] == 0
    assert a.summary["speed_max"] <= 0.5 + 1e-6  # Options.speed_cap, no [policy] limit set
