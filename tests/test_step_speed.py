"""The small-team fast paths of issue 16 (target (a)) give the numbers of the general code.

Each compiled or shortened piece is checked against the reference it replaces, bit for bit:
the pairs of `perception_kernel.close_pairs_small` against `neighbours.close_pairs`, the one-call
serial `integrals_then_deposit` of the numba engine against the base class's two calls,
`geometry.max_abs` against NumPy, and whole runs (perception, mixed teams, obstacles,
polygons, faults) with each fast piece swapped back for its reference.
"""

from __future__ import annotations

import numpy as np
import pytest

from anisocov import guard_kernel, kernels, load_scenario
from anisocov import perception as perception_module
from anisocov.coverage import Grid
from anisocov.engine import Engine, NumbaEngine
from anisocov.geometry import max_abs
from anisocov.neighbours import DENSE_MAX, close_pairs
from anisocov.perception_kernel import close_pairs_small
from anisocov.policies.base import Policy
from anisocov.policies.paper import PaperPolicy
from anisocov.sensing import Footprint
from anisocov.simulation import Simulation
from anisocov.step_kernel import guarded_move


def test_close_pairs_small_is_close_pairs():
    rng = np.random.default_rng(16)
    for _ in range(2000):
        n = int(rng.integers(0, DENSE_MAX + 1))
        pos = rng.uniform(0.0, 10.0, (n, 3))
        if n > 2 and rng.random() < 0.3:  # exact ties: distances equal to the radius
            pos[1, :2] = pos[0, :2] + [3.0, 4.0]
        radius = float(rng.choice([-1.0, 0.0, 5.0, rng.uniform(0.0, 12.0)]))
        ref = close_pairs(pos[:, :2], radius)
        got = close_pairs_small(pos, radius)
        assert got.dtype == ref.dtype
        assert got.shape == ref.shape
        assert np.array_equal(got, ref)


def test_max_abs_is_numpy():
    rng = np.random.default_rng(3)
    cases = [np.zeros(0), np.array([-0.0]), np.array([np.nan, 1.0]), np.array([1.0, np.nan]),
             np.array([-np.inf, 2.0]), np.array([1e308, 1e308]), rng.normal(size=40)]  # fmt: skip
    cases += [rng.normal(size=int(rng.integers(1, 17))) for _ in range(200)]
    for x in cases:
        ref = float(np.max(np.abs(x), initial=0.0))
        got = max_abs(x)
        assert type(got) is float
        assert got == ref or (np.isnan(ref) and np.isnan(got)), x


@pytest.mark.parametrize("target", ["constant", "map"])
def test_serial_integrals_then_deposit_is_the_two_calls(target):
    grid = Grid(0.0, 0.0, 0.1, 120, 100, np.ones((100, 120), dtype=bool))
    fp = Footprint(4.0, 0.5)
    cmap = None
    if target == "map":
        cmap = np.random.default_rng(1).uniform(0.5, 2.0, grid.ny * grid.nx)
    engines = [NumbaEngine(grid, fp, 5, 1.0, own=False, c_star_map=cmap) for _ in range(2)]
    rng = np.random.default_rng(7)
    for _ in range(30):
        poses = np.column_stack(
            [rng.uniform(0, 12, 5), rng.uniform(0, 10, 5), rng.uniform(-3, 3, 5)]
        )
        for e in engines:
            e.sample(poses)
        theta = poses[:, 2]
        fast = engines[0].integrals_then_deposit(theta, 0.025)
        ref = Engine.integrals_then_deposit(engines[1], theta, 0.025)
        assert np.array_equal(fast[0], ref[0])
        assert fast[1] == ref[1]
        assert np.array_equal(engines[0].q_total, engines[1].q_total)
        for e, (_, after) in zip(engines, (fast, ref), strict=True):
            e.commit(after)
            e.deposit(0.025)
        assert (engines[0].error, engines[0].n_covered) == (engines[1].error, engines[1].n_covered)


def _reference_pairs(poses, radius):
    return close_pairs(poses[:, :2], radius)


def _run(name, overrides, seed=0, reference=False):
    sim = Simulation(load_scenario(name, overrides), seed)
    if reference:  # the guard and the end-of-step checks step by step, in NumPy
        sim.integrator.fused = False
    return sim.run()


def _same(a, b):
    da, db = a.dataset, b.dataset
    assert set(da.data_vars) == set(db.data_vars)
    for v in da.data_vars:
        x, y = da[v].values, db[v].values
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), v
        else:
            assert np.array_equal(x, y), v
    sa = {k: v for k, v in a.summary.items() if "wall" not in k}
    sb = {k: v for k, v in b.summary.items() if "wall" not in k}
    assert sa == sb


CASES = [
    ("crowded", ["simulation.duration=20"]),  # perception finds neighbours, avoidance switches
    ("obstacles", ["simulation.duration=10"]),
    ("warehouse", ["simulation.duration=10"]),  # polygons, occlusion
    ("mixed", ["simulation.duration=10"]),
    ("crowded", ["simulation.duration=10", "faults.pose_noise_xy=0.2"]),
    ("paper", ["simulation.duration=20", "coverage.memory=own", "domain.cell=0.2"]),
    ("paper", ["simulation.duration=60", "domain.cell=0.2", "supervisor.stall_rate=0.01"]),
    (
        "paper",
        [
            "simulation.duration=40",
            "domain.cell=0.2",
            "supervisor.transit=simulate",
            "supervisor.stall_rate=0.01",
        ],
    ),
]


@pytest.mark.parametrize(("name", "overrides"), CASES)
def test_runs_with_the_reference_pieces_are_identical(monkeypatch, name, overrides):
    fast = _run(name, overrides)
    monkeypatch.setattr(perception_module, "_pairs", _reference_pairs)
    monkeypatch.setattr(
        NumbaEngine, "_integrals_then_deposit_serial", Engine.integrals_then_deposit
    )
    monkeypatch.setattr(PaperPolicy, "supervises", Policy.supervises)
    monkeypatch.setattr(kernels, "deposit_all_uncovered", kernels.deposit_all)
    _same(fast, _run(name, overrides, reference=True))


def test_guarded_move_is_the_guard_and_its_books():
    rng = np.random.default_rng(5)
    no_edges = np.zeros((0, 4))
    for trial in range(300):
        n = int(rng.integers(0, 9))
        poses = np.column_stack([rng.uniform(0, 8, n), rng.uniform(0, 8, n), rng.uniform(-3, 3, n)])
        u = rng.normal(0.0, 2.0, n) * (rng.random(n) < 0.8)
        w = rng.normal(0.0, 1.0, n)
        obstacles = rng.uniform(0.5, 7.5, (int(rng.integers(0, 3)), 3)) * [1, 1, 0.2]
        args = (poses, u, w, 0.05 * (1 + trial % 3), 1.0, obstacles, 0.3, 8.0, 8.0)
        safe, by_pair, new_ref = guard_kernel.guard(*args)
        guarded = rng.random(n) < 0.2
        guarded_ref = guarded | (safe != u)
        path = rng.uniform(0, 5, n)
        path_ref = path + np.abs(safe) * args[3]
        new, applied, any_pair, any_cut, smax, tmax = guarded_move(
            *args, no_edges, no_edges, np.zeros(1, dtype=np.int64), guarded, path
        )
        assert np.array_equal(new, new_ref)
        assert np.array_equal(applied, np.column_stack([safe, w]))
        assert any_pair == bool(np.any(by_pair))
        assert any_cut == bool(np.any(safe != u))
        assert np.array_equal(guarded, guarded_ref)
        assert np.array_equal(path, path_ref)
        assert smax == float(np.max(np.abs(safe), initial=0.0))
        assert tmax == float(np.max(np.abs(w), initial=0.0))


@pytest.mark.parametrize("law", ["ascent", "printed"])
def test_nominal_product_is_law_19(law):
    from anisocov.control import ControlGains, local_coverage_control

    gains = ControlGains(0.535, 0.05, 40.0, 1.0, law)
    rng = np.random.default_rng(2)
    a = rng.normal(size=(9, 3)) * 10.0 ** rng.uniform(-12, 12, (9, 3))
    out = np.empty((9, 2))
    np.multiply(a[:, 1:3], local_coverage_control(1.0, 1.0, gains), out=out)
    u, w = local_coverage_control(a[:, 1], a[:, 2], gains)  # type: ignore[arg-type]
    assert np.array_equal(out[:, 0], u)
    assert np.array_equal(out[:, 1], w)


def test_moved_agents_is_numpy():
    from anisocov.step_kernel import moved_agents

    rng = np.random.default_rng(11)
    for _ in range(500):
        n = int(rng.integers(0, 10))
        before = rng.normal(size=(n, 3))
        after = before.copy()
        for i in range(n):
            roll = rng.random()
            if roll < 0.3:
                after[i, int(rng.integers(0, 3))] += rng.normal()
            elif roll < 0.35:
                after[i, int(rng.integers(0, 3))] = rng.choice([np.nan, np.inf, -np.inf])
            elif roll < 0.4:
                after[i, 2] = -0.0 if before[i, 2] == 0.0 else after[i, 2]
        finite, moved_xy, idx = moved_agents(before, after)
        changed = after != before
        assert finite == bool(np.all(np.isfinite(after)))
        assert moved_xy == bool(np.any(changed[:, :2]))
        assert np.array_equal(idx, np.flatnonzero(np.any(changed, axis=1)))
        assert idx.dtype == np.intp


@pytest.mark.parametrize("target", ["constant", "map"])
def test_deposit_all_uncovered_is_deposit_all(target):
    grid = Grid(0.0, 0.0, 0.1, 90, 80, np.ones((80, 90), dtype=bool))
    eng = NumbaEngine(grid, Footprint(3.0, 0.6), 6, 1.0, own=False)
    rng = np.random.default_rng(9)
    c_star = rng.uniform(0.0, 2.0, grid.nx * grid.ny) if target == "map" else 1.0
    if target == "map":
        c_star[rng.random(c_star.size) < 0.1] = 0.0  # cells with C*(p) = 0: covered from t = 0
    for trial in range(40):
        poses = np.column_stack([rng.uniform(0, 9, 6), rng.uniform(0, 8, 6), rng.uniform(-3, 3, 6)])
        eng.sample(poses)
        q = rng.uniform(0.0, 1.5, grid.nx * grid.ny) * (rng.random() < 0.8)
        q[rng.random(q.size) < 0.2] = 1.0  # exactly at C* = 1
        weight = [0.0, 0.025, 5e-324, 0.3][trial % 4]
        q_ref = q.copy()
        got = kernels.deposit_all_uncovered(q, eng.idx, eng.s, eng.counts, weight, c_star)
        ref = kernels.deposit_all(q_ref, eng.idx, eng.s, eng.counts, weight, c_star)
        assert got == ref
        assert np.array_equal(q, q_ref)
