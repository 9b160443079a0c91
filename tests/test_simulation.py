"""Invariants of a run, determinism, the coverage-law erratum, supervisor and result files."""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

from anisocov import load_result, load_scenario
from anisocov.model.coverage import Grid, h_prime, sample_footprint
from anisocov.model.sensing import Footprint, sensing_function
from anisocov.model.supervisor import WaypointRules, is_stalled, select_waypoints, waypoint_cost
from anisocov.sim.result import drop_write_attrs
from anisocov.sim.simulation import Simulation

FAST = ["domain.cell=0.2"]


@pytest.fixture(scope="module")
def short_run():
    """40 s of the paper scenario on a 0.2 m grid, supervisor firing early."""
    scn = load_scenario(
        "paper",
        [
            *FAST,
            "simulation.duration=40",
            "supervisor.stall_rate=0.01",
            "simulation.snapshot_times=[0, 10, 20, 30, 40]",
        ],
    )
    return Simulation(scn, 3).run()


def test_run_invariants(short_run):
    ds = short_run.dataset
    snaps = ds["coverage_snapshot"].values
    assert np.all(np.diff(snaps, axis=0) >= 0), "Q must never decrease"
    assert np.all(ds["final_coverage"].values >= snaps[-1] - 1e-12)
    err = ds["normalized_error"].values
    assert err[0] == pytest.approx(1.0)
    assert np.all(np.diff(err) <= 1e-9), "E must never increase"
    th = ds["theta"].values
    assert np.all((th > -math.pi) & (th <= math.pi))
    for name in ("pos_x", "pos_y", "theta", "u", "omega", "pair_distance", "normalized_error"):
        assert np.all(np.isfinite(ds[name].values)), name
    w, hgt = ds.attrs["domain_width"], ds.attrs["domain_height"]
    assert np.all((ds["pos_x"].values >= 0) & (ds["pos_x"].values <= w))
    assert np.all((ds["pos_y"].values >= 0) & (ds["pos_y"].values <= hgt))
    assert float(ds["pair_distance"].min()) > ds.attrs["safety_radius"]
    s = short_run.summary
    assert s["steps_below_safety_radius"] == 0 and s["steps_outside_domain"] == 0
    assert s["steps"] == round(40 / 0.05)
    assert s["coverage_fraction"] == pytest.approx(float(ds["covered_fraction"][-1]))
    assert 0 < s["coverage_fraction"] <= 1


def test_summary_fraction_matches_final_map(short_run):
    ds = short_run.dataset
    q = ds["final_coverage"].values[ds["in_domain"].values == 1]
    assert short_run.summary["coverage_fraction"] == pytest.approx(np.mean(q >= 1.0))
    # E/E0 from the map, independently of the running sum
    e = np.sum(np.maximum(0, 1 - q) ** 3) / q.size
    assert short_run.summary["normalized_error"] == pytest.approx(e, rel=1e-9, abs=1e-12)


def test_determinism():
    scn = load_scenario("paper", [*FAST, "simulation.duration=8"])
    a = Simulation(scn, 11).run().dataset
    b = Simulation(scn, 11).run().dataset
    c = Simulation(scn, 12).run().dataset
    xr.testing.assert_identical(drop_write_attrs(a), drop_write_attrs(b))
    assert not np.array_equal(a["pos_x"].values, c["pos_x"].values)


def test_result_round_trip(short_run, tmp_path):
    nc, _ = short_run.save(tmp_path)
    back = load_result(nc)
    xr.testing.assert_allclose(back, short_run.dataset)
    assert back.attrs["scenario_name"] == "paper"
    assert back["pos_x"].attrs["units"] == "m"
    assert load_scenario("paper").to_toml() != back.attrs["scenario"]  # FAST overrides kept
    assert not list(tmp_path.glob(".*.tmp")), "no temporary files left behind"


def test_stationary_agent_accumulates_exactly():
    """With (u, omega) ~ 0 the trapezoidal accumulation gives Q(T, p) = T S(q0, p) (Eq. (4))."""
    scn = load_scenario(
        "paper",
        [
            *FAST,
            "agents.count=1",
            "agents.poses=[[3.0, 7.5, 0.3]]",
            "coverage.k_u=1e-12",
            "coverage.k_omega=1e-12",
            "supervisor.enabled=false",
            "simulation.duration=3",
        ],
    )
    sim = Simulation(scn, 0)
    res = sim.run()
    q = res.dataset["final_coverage"].values
    g = sim.setup.grid
    pts = g.centres().reshape(-1, 2)
    expected = 3.0 * sensing_function(pts, np.array([3.0, 7.5, 0.3]), sim.setup.footprint)
    expected[np.hypot(pts[:, 0] - 3.0, pts[:, 1] - 7.5) < g.cell] = 0.0  # the apex disc
    np.testing.assert_allclose(q.ravel(), expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_default_law_covers_more_than_printed(seed):
    """The coverage-law erratum, by simulation: after 30 s the ascent form (default) covers
    clearly more of D than Eq. (19) as printed (docs/errata.md)."""
    common = [*FAST, "simulation.duration=30", "supervisor.enabled=false"]
    asc = Simulation(load_scenario("paper", common), seed).run().summary
    prt = Simulation(load_scenario("paper", [*common, "coverage.law=printed"]), seed).run().summary
    assert asc["coverage_fraction"] > 0.25
    assert asc["coverage_fraction"] > 1.5 * prt["coverage_fraction"]


def test_own_memory_uses_own_level():
    scn = load_scenario("paper", [*FAST, "simulation.duration=5", "coverage.memory=own"])
    sim = Simulation(scn, 2)
    sim.run()
    assert sim.q_own is not None
    np.testing.assert_allclose(sim.q_own.sum(axis=0), sim.q_total, rtol=1e-12, atol=1e-12)


def test_is_stalled():
    assert is_stalled(0.5, 0.5005, 10.0, 1.0, 1e-3)  # rate 5e-5 < 1e-3
    assert not is_stalled(0.5, 0.6, 10.0, 1.0, 1e-3)  # rate 1e-2
    assert not is_stalled(0.0, 0.0, 10.0, 1.0, 1e-3)  # E = 0: nothing left to cover


def test_select_waypoints_is_argmin_of_eq23():
    grid = Grid.rectangle(15.0, 15.0, 0.5)
    rng = np.random.default_rng(0)
    q = rng.uniform(0, 1.4, (grid.ny, grid.nx))
    poses = np.array([[2.0, 2.0, 0.0], [12.0, 12.0, 1.0]])
    fp = Footprint(6.0, math.pi / 6)
    rules = WaypointRules(
        1.0,
        1.0,
        exclusion=3.0,
        fallback_exclusion=3.0,
        clearance=1.0,
        standoff=0.0,
        headings=8,
        wall_margin=0.0,
    )
    chosen = select_waypoints(q, grid, poses, [0, 1], np.zeros((0, 3)), fp, 1.0, rules, rng)
    # brute force for agent 0: uncovered cells, >= 3 m from agent 1
    pts = grid.centres().reshape(-1, 2)
    qv = q.ravel()
    ok = (qv < 1.0) & (np.hypot(pts[:, 0] - 12, pts[:, 1] - 12) >= 3.0)
    cost = waypoint_cost(pts[ok], poses[0, :2], qv[ok], 1.0, rules)
    np.testing.assert_allclose(chosen[0][:2], pts[ok][np.argmin(cost)])
    # agent 1 keeps away from agent 0's new waypoint
    assert np.hypot(*(chosen[1][:2] - chosen[0][:2])) >= 3.0


def test_exclusion_by_brute_force_is_the_k_d_trees_test():
    """`supervisor._clear` without a tree (a few other agents) keeps exactly the candidates
    that scipy's cKDTree.query(distance_upper_bound=d) finds no neighbour for: candidates on
    circles of radius d (1 ulp in and out) around the others, ties included, and random ones."""
    from scipy.spatial import cKDTree

    from anisocov.model.supervisor import _clear

    rng = np.random.default_rng(7)
    for _ in range(60):
        others = rng.uniform(0.0, 15.0, (int(rng.integers(1, 10)), 2))
        d = float(rng.choice([3.0, 2.5, 0.30000000000000004, 4.2]))
        k = rng.integers(0, others.shape[0], 600)
        ang = rng.uniform(0.0, 2 * math.pi, 600)
        r = d * (1.0 + rng.choice([0.0, 2.2e-16, -2.2e-16, 1e-12], 600))
        cand = others[k] + np.c_[r * np.cos(ang), r * np.sin(ang)]
        cand = np.vstack([cand, rng.uniform(0.0, 15.0, (200, 2))])
        tree = _clear(cand, others, cKDTree(others), d)
        assert np.array_equal(_clear(cand, others, None, d), tree)
        assert 0 < tree.sum() < tree.size
    one = np.array([[5.0, 5.0]])
    ties = np.array([[8.0, 5.0], [5.0, 2.0], [2.0, 5.0], [7.4, 6.8]])  # 3 m away
    assert _clear(ties, one, cKDTree(one), 3.0).all() and _clear(ties, one, None, 3.0).all()


def test_select_waypoints_is_the_same_with_the_k_d_tree(monkeypatch):
    from anisocov.model import supervisor

    grid = Grid.rectangle(15.0, 15.0, 0.25)
    q = np.random.default_rng(3).uniform(0, 1.2, (grid.ny, grid.nx))
    poses = np.array([[2.0, 2.0, 0.0], [12.0, 12.0, 1.0], [7.5, 7.0, 2.0], [3.0, 12.0, 3.0]])
    fp = Footprint(6.0, math.pi / 6)
    rules = WaypointRules(1.0, 1.0, 3.0, 2.0, 1.0, standoff=1.0, headings=8, wall_margin=0.5)
    args = (q, grid, poses, [0, 1, 2, 3], np.zeros((0, 3)), fp, 1.0, rules)
    brute = select_waypoints(*args, np.random.default_rng(5))
    monkeypatch.setattr(supervisor, "TREE_MIN", 0)
    tree = select_waypoints(*args, np.random.default_rng(5))
    assert brute.keys() == tree.keys() == {0, 1, 2, 3}
    assert all(np.array_equal(brute[i], tree[i]) for i in brute)


def test_waypoint_pose_looks_at_target():
    grid = Grid.rectangle(15.0, 15.0, 0.25)
    q = np.ones((grid.ny, grid.nx)) * 2.0
    q[20:28, 40:48] = 0.0  # one uncovered patch around (11, 6)
    fp = Footprint(6.0, math.pi / 6)
    rules = WaypointRules(1.0, 1.0, 3.0, 3.0, 1.0, standoff=3.0, headings=16, wall_margin=0.5)
    poses = np.array([[2.0, 12.0, 0.0]])
    chosen = select_waypoints(
        q, grid, poses, [0], np.zeros((0, 3)), fp, 1.0, rules, np.random.default_rng(1)
    )
    pose = chosen[0]
    patch = grid.centres()[20:28, 40:48].reshape(-1, 2)
    assert np.mean(sensing_function(patch, pose, fp) > 0) > 0.8  # the patch is in view
    smp = sample_footprint(grid, pose, fp)
    score = float(np.dot(h_prime(1.0 - q[smp.rows, smp.cols]), smp.s))
    assert score > 0


def test_random_obstacles_are_placed_for_every_seed():
    """The `obstacles` scenario (5 circles of radius 1 m, 1 m clearance, 15 m square) places
    for every seed of the safety table, each circle clear of the others and the walls by twice
    the clearance; random sequential placement alone jams in about 5% of the seeds."""
    from anisocov.config.sections import ScenarioError
    from anisocov.sim.simulation import build_setup

    scn = load_scenario("obstacles")
    for seed in range(200):
        obs = build_setup(scn, seed).obstacles
        assert obs.shape == (5, 3)
        x, y, r = obs.T
        assert np.all((x - r >= 2.0) & (x + r <= 13.0) & (y - r >= 2.0) & (y + r <= 13.0))
        d = np.hypot(x[:, None] - x[None], y[:, None] - y[None]) + np.eye(5) * 99
        assert d.min() > 2.0 + 2.0
    # 12 centres 4 m apart do not fit the 9 m square they may lie in (even 10 points in a unit
    # square are at most 0.42 apart, and 4 / 9 = 0.44 is needed): this one must fail, and say so
    with pytest.raises(ScenarioError, match=r"cannot place obstacles\.random_count = 12"):
        build_setup(load_scenario("obstacles", ["obstacles.random_count=12"]), 0)


def test_an_empty_team_is_refused_at_the_scenario():
    """The pure kernels accept N = 0 (tests/test_safety.py); a run needs at least one agent,
    and a scenario asking for none is refused with a message naming the key and the bound."""
    from anisocov.config.sections import ScenarioError

    with pytest.raises(ScenarioError, match=r"agents\.count.*greater than or equal to 1"):
        load_scenario("paper", ["agents.count=0"])


def test_summary_error_at_matches_the_recorded_error():
    """summary['error_at'] holds E/E(0) at the checkpoint instants, the same numbers as the
    dataset's normalized_error there (and 1 at t = 0 is not among them)."""
    scn = load_scenario(
        "paper", [*FAST, "simulation.duration=6", "simulation.checkpoints=[2, 4.5, 6]"]
    )
    res = Simulation(scn, 1).run()
    err = res.dataset["normalized_error"]
    assert set(res.summary["error_at"]) == {"2", "4.5", "6"}
    for t, v in res.summary["error_at"].items():
        assert v == pytest.approx(float(err.sel(time=float(t), method="nearest")), rel=1e-12)
    assert 0 < res.summary["error_at"]["6"] < res.summary["error_at"]["2"] < 1
