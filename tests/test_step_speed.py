"""The small-team fast paths of issue 16 (target (a)) give the numbers of the general code.

Each compiled or shortened piece is checked against the reference it replaces, bit for bit:
the pairs of `perception_kernel.close_pairs_small` against `neighbours.close_pairs`, the one-call
serial `integrals_then_deposit` of the numba engine against the base class's two calls,
`geometry.max_abs` against NumPy, and whole runs (perception, mixed teams, obstacles,
polygons, faults) with each fast piece swapped back for its reference; and the covered-cell
skip of `kernels.engine._deposit_runs` against the arithmetic it replaced (kept here), in every
kernel and engine path that deposits into Q.
"""

from __future__ import annotations

from types import SimpleNamespace

import numba as nb
import numpy as np
import pytest

from anisocov import load_scenario
from anisocov.kernels import coverage as kernels
from anisocov.kernels import engine as engine_kernels
from anisocov.kernels import safety as guard_kernel
from anisocov.kernels.coverage import target_at
from anisocov.kernels.integrator import guarded_move
from anisocov.kernels.perception import close_pairs_small
from anisocov.model.coverage import Grid
from anisocov.model.geometry import max_abs
from anisocov.model.neighbours import DENSE_MAX, close_pairs
from anisocov.model.safety import GuardDomain
from anisocov.model.sensing import Footprint
from anisocov.policies.base import Policy
from anisocov.policies.paper import PaperPolicy
from anisocov.sim import perception as perception_module
from anisocov.sim.engine import Engine, NumbaEngine
from anisocov.sim.simulation import Simulation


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
        sim.integrator.step_by_step()
    return sim.run()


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
def test_runs_with_the_reference_pieces_are_identical(monkeypatch, name, overrides, same_run):
    fast = _run(name, overrides)
    monkeypatch.setattr(perception_module, "_pairs", _reference_pairs)
    monkeypatch.setattr(
        NumbaEngine, "_integrals_then_deposit_serial", Engine.integrals_then_deposit
    )
    monkeypatch.setattr(PaperPolicy, "supervises", Policy.supervises)
    monkeypatch.setattr(engine_kernels, "deposit_all", _old_deposit_all)
    same_run(fast, _run(name, overrides, reference=True))


def test_guarded_move_is_the_guard_and_its_books():
    rng = np.random.default_rng(5)
    for trial in range(300):
        n = int(rng.integers(0, 9))
        poses = np.column_stack([rng.uniform(0, 8, n), rng.uniform(0, 8, n), rng.uniform(-3, 3, n)])
        u = rng.normal(0.0, 2.0, n) * (rng.random(n) < 0.8)
        w = rng.normal(0.0, 1.0, n)
        obstacles = rng.uniform(0.5, 7.5, (int(rng.integers(0, 3)), 3)) * [1, 1, 0.2]
        domain = GuardDomain.of(8.0, 8.0, obstacles, 0.3).packed
        args = (poses, u, w, 0.05 * (1 + trial % 3), 1.0, domain)
        safe, by_pair, new_ref = guard_kernel.guard(*args)
        guarded = rng.random(n) < 0.2
        guarded_ref = guarded | (safe != u)
        path = rng.uniform(0, 5, n)
        path_ref = path + np.abs(safe) * args[3]
        new, applied, any_pair, any_cut, smax, tmax = guarded_move(*args, guarded, path)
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
    from anisocov.model.control import ControlGains, local_coverage_control

    gains = ControlGains(0.535, 0.05, 40.0, 1.0, law)
    rng = np.random.default_rng(2)
    a = rng.normal(size=(9, 3)) * 10.0 ** rng.uniform(-12, 12, (9, 3))
    out = np.empty((9, 2))
    np.multiply(a[:, 1:3], local_coverage_control(1.0, 1.0, gains), out=out)
    u, w = local_coverage_control(a[:, 1], a[:, 2], gains)  # type: ignore[arg-type]
    assert np.array_equal(out[:, 0], u)
    assert np.array_equal(out[:, 1], w)


def test_moved_agents_is_numpy():
    from anisocov.kernels.integrator import moved_agents

    rng = np.random.default_rng(11)
    for trial in range(500):  # small teams and those beyond DENSE_MAX (the tree move)
        n = int(rng.integers(0, 10) if trial % 2 else rng.integers(DENSE_MAX + 1, 160))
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


# ---- the runs of consecutive cells the deposits and gathers visit (`kernels.engine._find_runs`)


def _runs_reference(cells: np.ndarray) -> list[tuple[int, int, int]]:
    """(first sample, first cell, length) of each longest stretch of consecutive cells."""
    if cells.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(cells.astype(np.int64)) != 1) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [cells.size]])
    return [(int(a), int(cells[a]), int(b - a)) for a, b in zip(starts, ends, strict=True)]


def test_find_runs_cuts_at_every_gap():
    """Runs of every length around the eight-at-a-time scan (1..40), gaps of one cell and more,
    descending and repeated cells (not what the samplers give, but still runs), from any k0."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        lengths = rng.choice([1, 2, 7, 8, 9, 15, 16, 17, 24, 40], size=rng.integers(0, 12))
        parts, at = [], int(rng.integers(0, 50))
        for n in lengths:
            parts.append(np.arange(at, at + n))
            at += int(n) + int(rng.choice([1, 2, 5, -3, -int(n)]))  # a gap, a step back, a repeat
        cells = (np.concatenate(parts) if parts else np.zeros(0)).astype(np.int32)
        k0 = int(rng.integers(0, min(3, cells.size) + 1))
        k1 = int(rng.integers(k0, cells.size + 1))
        rk, rj, rn = (np.full(cells.size + 1, -1, dtype=np.int64) for _ in range(3))
        nr = engine_kernels._find_runs(cells, k0, k1, rk, rj, rn, 0)
        got = list(zip(rk[:nr].tolist(), rj[:nr].tolist(), rn[:nr].tolist(), strict=True))
        want = [(a + k0, j, n) for a, j, n in _runs_reference(cells[k0:k1])]
        assert got == want


# ---- the covered-cell skip of `kernels.engine._deposit_runs` against the arithmetic it replaced


@nb.njit(error_model="numpy")
def _old_deposit_range(q, idx_i, s_i, k0, k1, weight, c_star):  # type: ignore[no-untyped-def]
    """`kernels.engine._deposit_range` before the covered-cell skip (commit 75a3909), verbatim."""
    de = 0.0
    dn = 0
    for k in range(k0, k1):
        j = idx_i[k]
        old = q[j]
        new = old + weight * s_i[k]
        cs = target_at(c_star, j)
        a = cs - old
        b = cs - new
        ha = a * a * a if a > 0.0 else 0.0
        hb = b * b * b if b > 0.0 else 0.0
        de += hb - ha
        if new >= cs and old < cs:
            dn += 1
        q[j] = new
    return de, dn


@nb.njit(error_model="numpy")
def _old_deposit_all(q, idx, s, counts, weight, c_star):  # type: ignore[no-untyped-def]
    de = 0.0
    dn = 0
    for i in range(counts.shape[0]):
        d_e, d_n = _old_deposit_range(q, idx[i], s[i], 0, counts[i], weight, c_star)
        de += d_e
        dn += d_n
    return de, dn


@nb.njit(error_model="numpy")
def _old_band_spans(q, idx, s, weight, c_star, start, agent, k0, k1, b):  # type: ignore[no-untyped-def]
    de = 0.0
    dn = 0
    for p in range(start[b], start[b + 1]):
        i = agent[p]
        d_e, d_n = _old_deposit_range(q, idx[i], s[i], k0[p], k1[p], weight, c_star)
        de += d_e
        dn += d_n
    return de, dn


@nb.njit(error_model="numpy", parallel=True)
def _old_deposit_banded(q, idx, s, counts, weight, c_star, band_cells, nbands):  # type: ignore[no-untyped-def]
    start, agent, k0, k1 = engine_kernels.band_spans(idx, counts, band_cells, nbands)
    de = np.zeros(nbands)
    dn = np.zeros(nbands, dtype=np.int64)
    for b in nb.prange(nbands):
        de[b], dn[b] = _old_band_spans(q, idx, s, weight, c_star, start, agent, k0, k1, b)
    return de.sum(), dn.sum()


@nb.njit(error_model="numpy", parallel=True)
def _old_gather_deposit_banded(q, idx, s, counts, weight, c_star, band_cells, nbands, levels):  # type: ignore[no-untyped-def]
    start, agent, k0, k1 = engine_kernels.band_spans(idx, counts, band_cells, nbands)
    de = np.zeros(nbands)
    dn = np.zeros(nbands, dtype=np.int64)
    for b in nb.prange(nbands):
        for p in range(start[b], start[b + 1]):
            i = agent[p]
            for k in range(k0[p], k1[p]):
                levels[i, k] = q[idx[i, k]]
        de[b], dn[b] = _old_band_spans(q, idx, s, weight, c_star, start, agent, k0, k1, b)
    return de.sum(), dn.sum()


@nb.njit(error_model="numpy", parallel=True)
def _old_close_gather_deposit_banded(  # type: ignore[no-untyped-def]
    q, idx, s, counts, w_close, w_open, c_star, band_cells, nbands, levels
):
    start, agent, k0, k1 = engine_kernels.band_spans(idx, counts, band_cells, nbands)
    dc = np.zeros(nbands)
    nc = np.zeros(nbands, dtype=np.int64)
    de = np.zeros(nbands)
    dn = np.zeros(nbands, dtype=np.int64)
    for b in nb.prange(nbands):
        dc[b], nc[b] = _old_band_spans(q, idx, s, w_close, c_star, start, agent, k0, k1, b)
        for p in range(start[b], start[b + 1]):
            i = agent[p]
            for k in range(k0[p], k1[p]):
                levels[i, k] = q[idx[i, k]]
        de[b], dn[b] = _old_band_spans(q, idx, s, w_open, c_star, start, agent, k0, k1, b)
    return dc.sum(), nc.sum(), de.sum(), dn.sum()


@nb.njit(error_model="numpy")
def _old_integrals_deposit_shared(  # type: ignore[no-untyped-def]
    q, idx, s, g, counts, theta, c_star, cell_area, weight, levels, out
):
    engine_kernels.gather_shared(q, idx, counts, levels)
    kernels.integrals_all(levels, idx, s, g, counts, theta, c_star, cell_area, out)
    return _old_deposit_all(q, idx, s, counts, weight, c_star)


OLD_KERNELS = {
    "deposit_all": _old_deposit_all,
    "deposit_banded": _old_deposit_banded,
    "gather_deposit_banded": _old_gather_deposit_banded,
    "close_gather_deposit_banded": _old_close_gather_deposit_banded,
    "integrals_deposit_shared": _old_integrals_deposit_shared,
}
"""Every compiled kernel that deposits into Q (`_deposit_runs`), with the old arithmetic."""


def _old_kernels() -> SimpleNamespace:
    return SimpleNamespace(**{**vars(engine_kernels), **OLD_KERNELS})


def _bits(x) -> bytes:  # type: ignore[no-untyped-def]
    """The exact bits of a float (or array): +0.0 and -0.0 differ, NaN payloads count."""
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64)).tobytes()


def _levels(n, nx, ny, rng):  # type: ignore[no-untyped-def]
    """Samples of n agents crowded on an nx x ny grid (many overlapping deposits per cell)."""
    cap, cell = 3000, 0.1
    dom = rng.random(nx * ny) > 0.05
    idx, s = np.zeros((n, cap), np.int32), np.zeros((n, cap))
    g, counts = np.zeros((n, 3, cap)), np.zeros(n, np.int64)
    poses = np.column_stack(
        [rng.uniform(0, nx * cell, n), rng.uniform(0, ny * cell, n), rng.uniform(-4, 4, n)]
    )
    kernels.sample_all(
        poses, np.arange(n), 2.5, 0.6, 0.0, 0.0, cell, nx, ny, dom, idx, s, g, counts
    )
    counts[1] = 0  # an agent with no cell in D
    return idx, s, counts


def _mixed_q(c_star, size, rng):  # type: ignore[no-untyped-def]
    """Q with covered cells, cells exactly at C*, just below and just above it (so that the
    deposits cross C* both ways), at zero, and anywhere in between."""
    cs = np.broadcast_to(np.asarray(c_star, dtype=np.float64), (size,))
    q = rng.uniform(0.0, 1.6, size) * cs
    roll = rng.random(size)
    q[roll < 0.15] = cs[roll < 0.15]  # exactly at C*
    near = (roll >= 0.15) & (roll < 0.35)
    q[near] = cs[near] + rng.normal(0.0, 0.02, near.sum())  # either side of C*
    q[(roll >= 0.35) & (roll < 0.4)] = 0.0
    return q


WEIGHTS = [0.025, -0.025, 0.3, -0.3, 0.0, -0.0, 5e-324, -5e-324, 1e-300, 2.0, -2.0]


def _targets(size, rng):  # type: ignore[no-untyped-def]
    cmap = rng.uniform(0.0, 2.0, size)
    cmap[rng.random(size) < 0.1] = 0.0  # C*(p) = 0: covered from t = 0
    return [1.0, 0.37, cmap]


GRIDS = [(120, 90), (640, 420)]
"""A Q in the caches, and one of more than `kernels.engine.PREFETCH_MIN_CELLS` cells (the deposits
and gathers prefetch)."""


def test_grids_take_both_paths():
    assert (
        GRIDS[0][0] * GRIDS[0][1] < engine_kernels.PREFETCH_MIN_CELLS <= GRIDS[1][0] * GRIDS[1][1]
    )


@pytest.mark.parametrize(("nx", "ny"), GRIDS)
def test_deposit_skip_is_the_old_arithmetic_bit_for_bit(nx, ny):
    """`deposit_all`, `integrals_deposit_shared` and, band by band, `_deposit_band_spans` and
    `_deposit_band` (whose `_deposit_runs` skips covered cells) == the old arithmetic, on
    random levels around C* with positive and negative weights, a constant C* and a map."""
    rng = np.random.default_rng(16)
    n = 60 if nx * ny < engine_kernels.PREFETCH_MIN_CELLS else 400
    idx, s, counts = _levels(n, nx, ny, rng)
    g = rng.normal(size=(idx.shape[0], 3, idx.shape[1]))
    theta = rng.uniform(-3, 3, idx.shape[0])
    crossed = 0
    for c_star in _targets(nx * ny, rng):
        for weight in WEIGHTS:
            q0 = _mixed_q(c_star, nx * ny, rng)
            q, q_ref = q0.copy(), q0.copy()
            got = engine_kernels.deposit_all(q, idx, s, counts, weight, c_star)
            ref = _old_deposit_all(q_ref, idx, s, counts, weight, c_star)
            assert _bits(got[0]) == _bits(ref[0]) and got[1] == ref[1], (weight, c_star)
            assert _bits(q) == _bits(q_ref)
            crossed += ref[1]
            q, q_ref = q0.copy(), q0.copy()
            out, out_ref = np.zeros((idx.shape[0], 3)), np.zeros((idx.shape[0], 3))
            lev, lev_ref = np.zeros_like(s), np.zeros_like(s)
            got = engine_kernels.integrals_deposit_shared(
                q, idx, s, g, counts, theta, c_star, 0.01, weight, lev, out
            )
            ref = _old_integrals_deposit_shared(
                q_ref, idx, s, g, counts, theta, c_star, 0.01, weight, lev_ref, out_ref
            )
            assert _bits(got[0]) == _bits(ref[0]) and got[1] == ref[1]
            assert _bits(q) == _bits(q_ref) and _bits(out) == _bits(out_ref)
            band_cells, nbands = 7 * nx, -(-ny // 7)
            start, agent, k0, k1 = engine_kernels.band_spans(idx, counts, band_cells, nbands)
            q, q_ref, q_scan = q0.copy(), q0.copy(), q0.copy()
            for b in range(nbands):
                got = engine_kernels._deposit_band_spans(
                    q, idx, s, weight, c_star, start, agent, k0, k1, b
                )
                ref = _old_band_spans(q_ref, idx, s, weight, c_star, start, agent, k0, k1, b)
                scan = engine_kernels._deposit_band(
                    q_scan, idx, s, counts, weight, c_star, b * band_cells, (b + 1) * band_cells
                )
                assert _bits(got[0]) == _bits(ref[0]) == _bits(scan[0]) and got[1] == ref[1]
                assert scan[1] == ref[1]
            assert _bits(q) == _bits(q_ref) == _bits(q_scan)
    assert crossed > 1000  # the deposits did cover cells


@pytest.mark.parametrize(("nbands", "nx", "ny"), [(1, 150, 130), (5, 150, 130), (64, 150, 130),
                                                  (7, 640, 420), (64, 640, 420)])  # fmt: skip
def test_banded_deposits_with_the_skip_are_the_old_arithmetic(nbands, nx, ny):
    """`deposit_banded`, `gather_deposit_banded` and `close_gather_deposit_banded` == their
    copies with the old `_deposit_range` and gathers (no prefetch): Q, levels, dE and the
    covered counts, bit for bit."""
    rng = np.random.default_rng(nbands)
    idx, s, counts = _levels(
        120 if nx * ny < engine_kernels.PREFETCH_MIN_CELLS else 500, nx, ny, rng
    )
    rows = -(-ny // nbands)
    band_cells, nb_ = rows * nx, -(-ny // rows)
    for c_star in _targets(nx * ny, rng):
        for w_close, w_open in [(0.025, 0.025), (-0.3, 0.3), (0.3, -0.3), (-2.0, -0.0)]:
            q0 = _mixed_q(c_star, nx * ny, rng)
            q, q_ref = q0.copy(), q0.copy()
            got = engine_kernels.deposit_banded(q, idx, s, counts, w_close, c_star, band_cells, nb_)
            ref = _old_deposit_banded(q_ref, idx, s, counts, w_close, c_star, band_cells, nb_)
            assert _bits(got[0]) == _bits(ref[0]) and got[1] == ref[1]
            assert _bits(q) == _bits(q_ref)
            lev, lev_ref = np.zeros_like(s), np.zeros_like(s)
            args = (idx, s, counts, w_open, c_star, band_cells, nb_)
            got = engine_kernels.gather_deposit_banded(q, *args, lev)
            ref = _old_gather_deposit_banded(q_ref, *args, lev_ref)
            assert _bits(got[0]) == _bits(ref[0]) and got[1] == ref[1]
            assert _bits(q) == _bits(q_ref) and _bits(lev) == _bits(lev_ref)
            args = (idx, s, counts, w_close, w_open, c_star, band_cells, nb_)
            got = engine_kernels.close_gather_deposit_banded(q, *args, lev)
            ref = _old_close_gather_deposit_banded(q_ref, *args, lev_ref)
            assert [_bits(got[0]), got[1], _bits(got[2]), got[3]] == [
                _bits(ref[0]), ref[1], _bits(ref[2]), ref[3]
            ]  # fmt: skip
            assert _bits(q) == _bits(q_ref) and _bits(lev) == _bits(lev_ref)


@pytest.mark.parametrize(
    ("n", "own", "target", "nx", "ny"),
    [
        (6, False, "constant", 100, 80),
        (6, True, "map", 100, 80),
        (70, False, "map", 100, 80),
        (70, True, "constant", 100, 80),
        (6, False, "map", 700, 400),  # Q of more than PREFETCH_MIN_CELLS cells
        (70, False, "constant", 700, 400),
    ],
)
def test_engines_with_the_skip_are_the_old_arithmetic(n, own, target, nx, ny):
    """Whole engine steps (serial or banded, shared Q or tiled own Q, the pending close)
    with the new kernels == with the old `_deposit_range` in all of them: Q, own levels, E,
    covered count and integrals (18), bit for bit, over steps that cover and uncover cells."""
    grid = Grid(0.0, 0.0, 0.1, nx, ny, np.ones((ny, nx), dtype=bool))
    rng = np.random.default_rng(n + own)
    cmap = rng.uniform(0.0, 0.05, grid.ny * grid.nx) if target == "map" else None
    engines = [NumbaEngine(grid, Footprint(3.0, 0.6), n, 0.03, own=own, c_star_map=cmap)]
    engines.append(NumbaEngine(grid, Footprint(3.0, 0.6), n, 0.03, own=own, c_star_map=cmap))
    engines[1]._k = _old_kernels()
    poses = np.column_stack(
        [rng.uniform(0, nx / 10, n), rng.uniform(0, ny / 10, n), rng.uniform(-3, 3, n)]
    )
    for step in range(25):
        weight = 0.02 if step % 5 else -0.03  # every fifth step uncovers cells
        outs = []
        for e in engines:
            e.sample(poses)
            a, after = e.integrals_then_deposit(poses[:, 2], weight)
            e.commit(after)
            e.sample(
                poses + np.array([0.05, -0.03, 0.1]), None if step % 2 else list(range(0, n, 2))
            )
            e.deposit(weight)
            if step % 3 == 0:  # a read in between: the pending close made at once
                _ = e.error
            outs.append((a, e.q_total.copy(), e.error, e.n_covered, e.memory.dense(e)))
        (a1, q1, e1, n1, d1), (a2, q2, e2, n2, d2) = outs
        assert _bits(a1) == _bits(a2) and _bits(q1) == _bits(q2)
        assert _bits(e1) == _bits(e2) and n1 == n2
        assert (d1 is None and d2 is None) or _bits(d1) == _bits(d2)
        poses = poses + rng.normal(0.0, 0.3, poses.shape)
    covered = engines[0].q_total >= (cmap if cmap is not None else 0.03)
    assert engines[0].n_covered > 0 and 0 < covered.sum() < covered.size
