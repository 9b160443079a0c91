"""The compiled engine equals the NumPy reference (DESIGN.md test layer 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from anisocov.config.loading import load_scenario
from anisocov.model.coverage import Grid
from anisocov.model.occlusion import Occluders, Occlusion
from anisocov.model.sensing import Footprint, sensing_function
from anisocov.sim.engine import NumbaEngine, NumpyEngine, make_engine
from anisocov.sim.simulation import Simulation

pytest.importorskip("numba")

FP = Footprint(6.0, math.pi / 6)


def random_poses(rng: np.random.Generator, n: int, lo: float = -3.0, hi: float = 18.0):
    return np.column_stack(
        [rng.uniform(lo, hi, n), rng.uniform(lo, hi, n), rng.uniform(-math.pi, math.pi, n)]
    )


def dense(engine, i: int, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """Agent i's sample scattered onto the grid: (S, grad) of shapes (ny*nx,), (ny*nx, 3)."""
    smp = engine.sample_of(i) if isinstance(engine, NumbaEngine) else engine.samples[i]
    s = np.zeros(grid.ny * grid.nx)
    g = np.zeros((grid.ny * grid.nx, 3))
    s[smp.flat] = smp.s
    g[smp.flat] = smp.grad
    return s, g


@pytest.mark.parametrize("cell", [0.1, 0.25, 0.37])
def test_samples_agree(cell):
    rng = np.random.default_rng(5)
    obstacles = np.array([[7.0, 7.0, 1.5], [3.0, 12.0, 1.0]])
    width = 15.0 if cell != 0.37 else 14.8
    grid = Grid.rectangle(width, width, cell, obstacles)
    poses = random_poses(rng, 60)
    poses[:4, 2] = [0.0, math.pi / 2, -math.pi, math.pi / 6]  # axis-aligned edge cases
    ref = NumpyEngine(grid, FP, 60, 1.0, own=False)
    fast = NumbaEngine(grid, FP, 60, 1.0, own=False)
    ref.sample(poses)
    fast.sample(poses)
    for i in range(60):
        s_ref, g_ref = dense(ref, i, grid)
        s_fast, g_fast = dense(fast, i, grid)
        assert np.array_equal(s_ref > 0, s_fast > 0), f"cell sets differ for pose {poses[i]}"
        np.testing.assert_allclose(s_fast, s_ref, rtol=1e-10, atol=0)
        np.testing.assert_allclose(g_fast, g_ref, rtol=1e-10, atol=1e-14)


def test_sample_matches_sensing_function_on_whole_grid():
    """The sector-only visit misses no cell: compare with S on every cell of the grid
    (outside the apex disc of one cell side, which the discretisation leaves out)."""
    rng = np.random.default_rng(9)
    grid = Grid.rectangle(15.0, 15.0, 0.2)
    fast = NumbaEngine(grid, FP, 40, 1.0, own=False)
    poses = random_poses(rng, 40)
    fast.sample(poses)
    pts = grid.centres().reshape(-1, 2)
    for i in range(40):
        s_fast, _ = dense(fast, i, grid)
        expected = sensing_function(pts, poses[i], FP)
        expected[np.hypot(*(pts - poses[i, :2]).T) < grid.cell] = 0.0
        np.testing.assert_allclose(s_fast, expected, rtol=1e-10)


OCCLUSION = Occlusion(
    Occluders.build(
        [[7.0, 7.0, 1.5], [3.0, 12.0, 1.0]], [np.array([[10.0, 3.0], [11.5, 3.2], [11.0, 4.5]])]
    ),
    0.2,
)


@pytest.mark.parametrize(("own", "occluded"), [(False, False), (True, False), (False, True),
                                               (True, True)])  # fmt: skip
def test_deposit_and_integrals_agree(own, occluded):
    rng = np.random.default_rng(3)
    occ = OCCLUSION if occluded else None
    grid = Grid.rectangle(15.0, 15.0, 0.1, occ.occluders.circles if occ else None)
    n = 5
    ref = NumpyEngine(grid, FP, n, 1.0, own=own, occlusion=occ)
    fast = NumbaEngine(grid, FP, n, 1.0, own=own, occlusion=occ)
    poses = random_poses(rng, n, 2.0, 13.0)
    for _ in range(30):  # overlapping footprints, levels crossing C*
        for eng in (ref, fast):
            eng.sample(poses)
            eng.deposit(0.9)
        poses[:, :2] += rng.normal(0, 0.3, (n, 2))
        poses[:, 2] += rng.normal(0, 0.2, n)
    # issue 5 asks for relative 1e-10; S = c2 (...) near a sector edge inherits the ulp-level
    # difference of the two atan implementations divided by alpha - phi, so no tighter
    np.testing.assert_allclose(fast.q_total, ref.q_total, rtol=1e-10, atol=0)
    if own:
        np.testing.assert_allclose(fast.q_own, ref.q_own, rtol=1e-10, atol=0)
    assert fast.error == pytest.approx(ref.error, rel=1e-10)
    assert fast.n_covered == ref.n_covered > 0
    for eng in (ref, fast):
        eng.sample(poses)
    np.testing.assert_allclose(
        fast.integrals(poses[:, 2]), ref.integrals(poses[:, 2]), rtol=1e-10, atol=1e-13
    )
    ref.resync()
    assert fast.error == pytest.approx(ref.error, rel=1e-9)


def test_parallel_sampling_equals_serial():
    rng = np.random.default_rng(4)
    grid = Grid.rectangle(60.0, 60.0, 0.1)
    n = 80
    poses = random_poses(rng, n, 0.0, 60.0)
    a = NumbaEngine(grid, FP, n, 1.0, own=False)
    b = NumbaEngine(grid, FP, n, 1.0, own=False)
    a.sample(poses)  # n >= PARALLEL_MIN_AGENTS: parallel kernel
    b.sample(poses, list(range(n // 2)))  # fewer agents: serial kernel
    b.sample(poses, list(range(n // 2, n)))
    assert np.array_equal(a.counts, b.counts)
    for i in range(n):
        k = a.counts[i]
        assert np.array_equal(a.idx[i, :k], b.idx[i, :k])
        assert np.array_equal(a.s[i, :k], b.s[i, :k])


def test_parallel_deposit_and_integrals_equal_serial():
    """Many agents take the banded parallel deposit and the parallel integrals: Q is bit-for-bit
    the serial kernel's (each cell gets its deposits in the same order), and the reference
    NumPy engine agrees to rounding, with footprints overlapping across band boundaries."""
    from anisocov.kernels import coverage as kernels
    from anisocov.kernels import engine as engine_kernels

    rng = np.random.default_rng(5)
    grid = Grid.rectangle(40.0, 40.0, 0.1)
    n = 96  # >= PARALLEL_MIN_AGENTS, crowded: sectors overlap and straddle bands
    fast = NumbaEngine(grid, FP, n, 0.05, own=False)
    assert fast._parallel()
    ref = NumpyEngine(grid, FP, n, 0.05, own=False)
    q_serial = np.zeros_like(fast.q_total)
    poses = random_poses(rng, n, 0.0, 40.0)
    for _ in range(4):
        for eng in (fast, ref):
            eng.sample(poses)
            eng.deposit(0.6)
        engine_kernels.deposit_all(q_serial, fast.idx, fast.s, fast.counts, 0.6, 0.05)
        poses[:, :2] += rng.normal(0, 1.0, (n, 2))
    assert np.array_equal(fast.q_total, q_serial)
    np.testing.assert_allclose(fast.q_total, ref.q_total, rtol=1e-10, atol=0)
    assert fast.n_covered == ref.n_covered > 0
    assert fast.error == pytest.approx(ref.error, rel=1e-10)
    for eng in (fast, ref):
        eng.sample(poses)
    serial = np.zeros((n, 3))
    engine_kernels.gather_shared(fast.q_total, fast.idx, fast.counts, fast._levels)
    kernels.integrals_all(
        fast._levels, fast.idx, fast.s, fast.g, fast.counts, poses[:, 2].copy(), 0.05,
        grid.cell_area, serial,
    )  # fmt: skip
    got = fast.integrals(poses[:, 2])
    assert np.array_equal(got, serial)
    np.testing.assert_allclose(got, ref.integrals(poses[:, 2]), rtol=1e-10, atol=1e-13)


@pytest.mark.parametrize("n", [5, 96])  # serial path; fused banded pass (n >= 64)
def test_integrals_then_deposit_equals_integrals_and_deposit(n):
    """The fused read-then-deposit pass gives the integrals of Q before the deposit, Q after it
    bit for bit, and E / covered count unchanged until `commit`."""
    rng = np.random.default_rng(6)
    grid = Grid.rectangle(40.0, 40.0, 0.1)
    fused = NumbaEngine(grid, FP, n, 0.05, own=False)
    plain = NumbaEngine(grid, FP, n, 0.05, own=False)
    poses = random_poses(rng, n, 0.0, 40.0)
    for eng in (fused, plain):
        eng.sample(poses)
        eng.deposit(0.7)  # some cells covered, so levels and h' vary
    poses[:, :2] += rng.normal(0, 1.0, (n, 2))
    for eng in (fused, plain):
        eng.sample(poses)
    e0, n0 = fused.error, fused.n_covered
    a, after = fused.integrals_then_deposit(poses[:, 2], 0.6)
    assert (fused.error, fused.n_covered) == (e0, n0)  # not yet committed
    expected = plain.integrals(poses[:, 2])
    plain.deposit(0.6)
    assert np.array_equal(a, expected)
    assert np.array_equal(fused.q_total, plain.q_total)
    fused.commit(after)
    assert fused.n_covered == plain.n_covered > n0
    assert fused.error == pytest.approx(plain.error, rel=1e-12)


@pytest.mark.parametrize("c_star_map", [False, True])
def test_a_team_at_rest_on_covered_ground_skips_the_gather_with_the_same_bits(c_star_map):
    """Issue 27: once every sample cell has Q >= C*, the serial opening call makes only the
    deposits and returns the integrals (18) as zeros. Against an engine that always runs the
    full kernel (gather, integrals, deposits), step after step with a pending close: the same
    integrals, Q, E and covered count bit for bit (`kernels.deposit_covered` against
    `deposit_all`); the shortcut is taken (no gather: the levels stay as they were), and not
    while a cell is uncovered or after resampling."""
    rng = np.random.default_rng(11)
    grid = Grid.rectangle(20.0, 20.0, 0.25)
    cmap = rng.uniform(0.5, 1.0, grid.ny * grid.nx) if c_star_map else None
    fast = NumbaEngine(grid, FP, 3, 1.0, own=False, c_star_map=cmap)
    full = NumbaEngine(grid, FP, 3, 1.0, own=False, c_star_map=cmap)
    full._samples_covered = lambda: False  # type: ignore[method-assign]
    poses = random_poses(rng, 3, 2.0, 18.0)
    for eng in (fast, full):
        eng.sample(poses)

    def step(eng, weight):
        a, after = eng.integrals_then_deposit(poses[:, 2], weight)
        eng.commit(after)
        eng.deposit(weight)  # pending close, made by the next opening call
        return a

    for _ in range(3):  # little deposited: uncovered cells, nonzero integrals
        assert np.array_equal(step(fast, 0.05), step(full, 0.05))
    assert not fast._covered_samples
    for _ in range(100):  # 2 * 25 * S a step: the smallest S (~7e-4) covered in ~30 steps
        assert np.array_equal(step(fast, 25.0), step(full, 25.0))
        if fast._covered_samples:
            break
    assert fast._covered_samples and not full._covered_samples
    fast._levels[:] = np.nan  # a skipped gather leaves them so
    for _ in range(5):
        a = step(fast, 25.0)
        assert np.array_equal(a, step(full, 25.0))
    assert not a.any() and np.isnan(fast._levels).all()
    assert np.array_equal(fast.q_total, full.q_total)
    assert (fast.error, fast.n_covered) == (full.error, full.n_covered)
    poses[0, :2] += 1.0  # resampled: the full kernel again
    for eng in (fast, full):
        eng.sample(poses)
    assert not fast._covered_samples
    assert np.array_equal(step(fast, 25.0), step(full, 25.0))


def test_simulation_paths_agree_over_a_short_run():
    """The first steps of the paper scenario: both engines give the same trajectories.

    Over longer horizons rounding differences (1e-16) grow, as in any chaotic closed loop: the
    midpoint sums of (18) jump when a cell enters the sector, so a1 is not smooth in the pose.
    """
    base = ["domain.cell=0.1", "simulation.duration=0.25"]
    a = Simulation(load_scenario("paper", [*base, "simulation.kernel=numpy"]), 0).run()
    b = Simulation(load_scenario("paper", [*base, "simulation.kernel=numba"]), 0).run()
    assert a.summary["kernel"] == "numpy" and b.summary["kernel"] == "numba"
    for name in ("pos_x", "pos_y", "theta", "normalized_error", "final_coverage"):
        np.testing.assert_allclose(b.dataset[name], a.dataset[name], rtol=1e-9, atol=1e-12)


def test_make_engine_choice():
    grid = Grid.rectangle(15.0, 15.0, 0.5)
    assert make_engine("numpy", grid, FP, 2, 1.0, False).name == "numpy"
    assert make_engine("auto", grid, FP, 2, 1.0, False).name == "numba"


def test_coverage_rate_agrees():
    rng = np.random.default_rng(8)
    grid = Grid.rectangle(15.0, 15.0, 0.1)
    ref = NumpyEngine(grid, FP, 3, 1.0, own=False)
    fast = NumbaEngine(grid, FP, 3, 1.0, own=False)
    q = rng.uniform(0.0, 1.5, grid.ny * grid.nx)
    ref.q_total[:] = q
    fast.q_total[:] = q
    for pose in random_poses(rng, 20, 0.0, 15.0):
        assert fast.coverage_rate(pose) == pytest.approx(ref.coverage_rate(pose), rel=1e-10)
    assert ref.coverage_rate(np.array([7.5, 7.5, 0.3])) > 0


def test_own_tiles_bound_memory_and_grow():
    """Own levels live in tiles: memory follows the area seen, not N full grids; the pool grows
    on demand and the levels still equal the dense reference."""
    rng = np.random.default_rng(12)
    grid = Grid.rectangle(200.0, 200.0, 0.1)  # 4 million cells
    n = 6
    fast = NumbaEngine(grid, FP, n, 1.0, own=True)
    fast.memory.pool = fast.memory.pool[:1].copy()  # force the growth path
    ref = NumpyEngine(grid, FP, n, 1.0, own=True)
    poses = random_poses(rng, n, 10.0, 190.0)
    for _ in range(5):
        for eng in (ref, fast):
            eng.sample(poses)
            eng.deposit(0.7)
        poses[:, :2] += rng.normal(0, 2.0, (n, 2))
    assert fast.memory.pool.shape[0] > 1
    dense_bytes = n * grid.nx * grid.ny * 8
    assert fast.own_memory_bytes < dense_bytes / 20
    np.testing.assert_allclose(fast.q_own, ref.q_own, rtol=1e-10, atol=0)
    np.testing.assert_allclose(
        fast.integrals(poses[:, 2]), ref.integrals(poses[:, 2]), rtol=1e-10, atol=1e-13
    )


def test_fast_atan_is_accurate_to_a_few_ulp():
    """The sampling kernel's atan (Cephes' rational approximation) against NumPy's arctan over
    the reduction branches (|x| <= 0.66, <= tan(3 pi / 8), beyond) and extreme magnitudes."""
    import numba as nb

    from anisocov.kernels.fastmath import fast_atan

    @nb.njit
    def evaluate(x, out):
        for k in range(x.size):
            out[k] = fast_atan(x[k])

    mags = np.geomspace(1e-300, 1e300, 20_001)
    x = np.concatenate([np.linspace(-5.0, 5.0, 400_001), mags, -mags, [0.0, 0.66, 2.41421356]])
    out = np.empty_like(x)
    evaluate(x, out)
    ref = np.arctan(x)
    assert np.all(np.abs(out - ref) <= 2.5 * np.spacing(np.abs(ref)) + 1e-320)
    assert np.all(np.sign(out) == np.sign(ref))


def test_compiled_resync_equals_reference_on_a_large_grid():
    """From RESYNC_COMPILED_MIN_CELLS cells E and the covered count are recomputed by a compiled
    parallel pass; they equal the NumPy sums (with an obstacle, so cells outside D exist)."""
    from anisocov.sim.engine import RESYNC_COMPILED_MIN_CELLS

    grid = Grid.rectangle(120.0, 100.0, 0.1, np.array([[60.0, 50.0, 5.0]]))
    assert grid.nx * grid.ny >= RESYNC_COMPILED_MIN_CELLS
    rng = np.random.default_rng(8)
    fast = NumbaEngine(grid, FP, 1, 1.0, own=False)
    ref = NumpyEngine(grid, FP, 1, 1.0, own=False)
    q = rng.uniform(0.0, 1.5, grid.nx * grid.ny)
    q[rng.random(q.size) < 0.1] = 1.0  # exactly C*: covered, h = 0
    for eng in (fast, ref):
        eng.q_total[:] = q
        eng.resync()
    assert fast.n_covered == ref.n_covered
    assert 0 < fast.n_covered < int(grid.in_domain.sum())
    assert fast.error == pytest.approx(ref.error, rel=1e-12)
