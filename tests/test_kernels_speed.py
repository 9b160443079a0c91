"""The reorganised compiled kernels of issue 16 (large teams) against the paths they replace:
the same cells and the same numbers, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from anisocov.sim.engine import NumbaEngine

K = pytest.importorskip("anisocov.kernels.coverage")
E = pytest.importorskip("anisocov.kernels.engine")
N = pytest.importorskip("anisocov.kernels.neighbours")


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a).view(np.int64)


def test_row_vectorised_sampling_is_bit_identical_to_cell_by_cell() -> None:
    """`_sample_one_rows` (branch-free per row) == `_sample_one_cells` (the exact per-cell
    test) on random sectors, grids, cells and domains, headings on the axes included."""
    rng = np.random.default_rng(7)
    nx, ny, cap = 160, 120, 6000
    dom = rng.random(nx * ny) > 0.05
    cells = 0
    for trial in range(400):
        radius, alpha = rng.uniform(0.3, 6.0), rng.uniform(0.05, K.ALPHA_ROWS_MAX)
        cell = (0.1, 0.05, 0.25, 1.0)[trial % 4]
        heading = rng.uniform(-7, 7) if trial % 5 else (0.0, np.pi / 2, np.pi, -alpha)[trial % 4]
        pose = np.array([rng.uniform(-1, nx * cell + 1), rng.uniform(-1, ny * cell + 1), heading])
        out = []
        for fn in (K._sample_one_rows, K._sample_one_cells):
            idx, s, g = np.zeros(cap, np.int32), np.zeros(cap), np.zeros((3, cap))
            k = fn(pose, radius, alpha, -0.3, 0.2, cell, nx, ny, dom, idx, s, g)
            assert k >= 0
            out.append((k, idx[:k].copy(), s[:k].copy(), g[:, :k].copy()))
        (ka, ia, sa, ga), (kb, ib, sb, gb) = out
        assert ka == kb
        assert np.array_equal(ia, ib)
        assert np.array_equal(_bits(sa), _bits(sb))
        assert np.array_equal(_bits(ga), _bits(gb))
        cells += ka
    assert cells > 10_000  # the sectors did meet the grid


def test_sample_one_takes_the_cell_path_for_wide_sectors() -> None:
    """Beyond ALPHA_ROWS_MAX `sample_one` gives the cell-by-cell numbers (the reduced atan)."""
    nx = ny = 100
    dom = np.ones(nx * ny, dtype=bool)
    pose = np.array([5.0, 5.0, 0.4])
    res = []
    for fn in (K.sample_one, K._sample_one_cells):
        idx, s, g = np.zeros(9000, np.int32), np.zeros(9000), np.zeros((3, 9000))
        k = fn(pose, 4.0, 1.2, 0.0, 0.0, 0.1, nx, ny, dom, idx, s, g)
        res.append((k, _bits(s[:k]).copy()))
    assert res[0][0] == res[1][0] > 0
    assert np.array_equal(res[0][1], res[1][1])


def _random_samples(
    n: int, nx: int, ny: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(idx (n, M), s (n, M), counts (n,), dom) of n sectors sampled at random poses."""
    rng = np.random.default_rng(seed)
    cap, cell = 3000, 0.1
    dom = np.ones(nx * ny, dtype=bool)
    idx, s = np.zeros((n, cap), np.int32), np.zeros((n, cap))
    g, counts = np.zeros((n, 3, cap)), np.zeros(n, np.int64)
    poses = np.column_stack(
        [rng.uniform(0, nx * cell, n), rng.uniform(0, ny * cell, n), rng.uniform(-4, 4, n)]
    )
    K.sample_all(poses, np.arange(n), 3.0, 0.5, 0.0, 0.0, cell, nx, ny, dom, idx, s, g, counts)
    counts[3] = 0  # an agent with no cell in D
    return idx, s, counts, dom


def _old_banded(
    q: np.ndarray, idx: np.ndarray, s: np.ndarray, counts: np.ndarray, w: float, c: float,
    band_cells: int, nbands: int,
) -> tuple[float, int]:  # fmt: skip
    """The banded deposit as it was: every agent tested in every band (`_deposit_band`)."""
    de = np.zeros(nbands)
    dn = np.zeros(nbands, dtype=np.int64)
    for b in range(nbands):
        lo = b * band_cells
        de[b], dn[b] = E._deposit_band(q, idx, s, counts, w, c, lo, lo + band_cells)
    return float(de.sum()), int(dn.sum())


@pytest.mark.parametrize("nbands", [1, 7, 64])
def test_banded_passes_from_band_lists_match_the_all_agents_scan(nbands: int) -> None:
    """`deposit_banded` and `gather_deposit_banded`, which visit each band's agents from
    `band_spans`, give the Q, levels, dE and covered count of the scan over all agents."""
    nx, ny = 180, 150
    idx, s, counts, _ = _random_samples(90, nx, ny, seed=nbands)
    rows = -(-ny // nbands)
    band_cells, nb_ = rows * nx, -(-ny // rows)
    q0 = np.random.default_rng(1).uniform(0, 1.2, nx * ny)
    q_ref = q0.copy()
    lev_ref = np.zeros_like(s)
    E.gather_shared(q_ref, idx, counts, lev_ref)
    ref = _old_banded(q_ref, idx, s, counts, 0.3, 1.0, band_cells, nb_)
    q_new = q0.copy()
    lev_new = np.zeros_like(s)
    got = E.gather_deposit_banded(q_new, idx, s, counts, 0.3, 1.0, band_cells, nb_, lev_new)
    assert (float(got[0]), int(got[1])) == ref
    assert np.array_equal(_bits(q_new), _bits(q_ref))
    for i in range(counts.shape[0]):
        k = counts[i]
        assert np.array_equal(_bits(lev_new[i, :k]), _bits(lev_ref[i, :k]))
    ref2 = _old_banded(q_ref, idx, s, counts, 0.3, 1.0, band_cells, nb_)
    got2 = E.deposit_banded(q_new, idx, s, counts, 0.3, 1.0, band_cells, nb_)
    assert (float(got2[0]), int(got2[1])) == ref2
    assert np.array_equal(_bits(q_new), _bits(q_ref))


def test_grid_neighbour_search_matches_the_k_d_tree() -> None:
    """`neighbours.close_pairs` / `nearest_distance` for large teams (the compiled grid) give
    the k-d tree's pairs, in its sorted order, and its smallest distance, bit for bit; also
    with ties, duplicates and a cluster in a wide spread (the tree fallback)."""
    from scipy.spatial import cKDTree

    from anisocov.model import neighbours

    rng = np.random.default_rng(3)
    for t in range(60):
        n = int(rng.integers(neighbours.DENSE_MAX + 1, 1500))
        pos = rng.uniform(0, rng.uniform(5, 400), (n, 2))
        if t % 3 == 0:
            pos = np.round(pos, 1)  # ties and duplicate points
        if t % 4 == 0:
            pos[: n // 2] *= 1e-3  # a tight cluster in a wide spread
        radius = float(rng.uniform(0.1, 15))
        ref = cKDTree(pos).query_pairs(radius, output_type="ndarray").reshape(-1, 2)
        ref = ref[np.lexsort((ref[:, 1], ref[:, 0]))]
        got = neighbours.close_pairs(pos, radius)
        assert got.dtype == np.intp
        assert np.array_equal(got, ref)
        nearest = float(cKDTree(pos).query(pos, k=2)[0][:, 1].min())
        assert neighbours.nearest_distance(pos) == nearest


def test_close_gather_open_in_one_pass_is_the_two_passes() -> None:
    """`close_gather_deposit_banded` == `deposit_banded` then `gather_deposit_banded`."""
    nx, ny = 170, 140
    idx, s, counts, _ = _random_samples(80, nx, ny, seed=11)
    rows = -(-ny // 16)
    band_cells, nbands = rows * nx, -(-ny // rows)
    q0 = np.random.default_rng(2).uniform(0, 1.1, nx * ny)
    q_ref, lev_ref = q0.copy(), np.zeros_like(s)
    c_ref = E.deposit_banded(q_ref, idx, s, counts, 0.02, 1.0, band_cells, nbands)
    o_ref = E.gather_deposit_banded(q_ref, idx, s, counts, 0.03, 1.0, band_cells, nbands, lev_ref)
    q_new, lev_new = q0.copy(), np.zeros_like(s)
    got = E.close_gather_deposit_banded(
        q_new, idx, s, counts, 0.02, 0.03, 1.0, band_cells, nbands, lev_new
    )
    assert (got[0], got[1]) == (c_ref[0], c_ref[1])
    assert (got[2], got[3]) == (o_ref[0], o_ref[1])
    assert np.array_equal(_bits(q_new), _bits(q_ref))
    for i in range(counts.shape[0]):
        assert np.array_equal(_bits(lev_new[i, : counts[i]]), _bits(lev_ref[i, : counts[i]]))


def test_close_integrals_deposit_shared_is_the_two_calls() -> None:
    """`close_integrals_deposit_shared` == `deposit_all` (the close), then
    `integrals_deposit_shared` (the opening), bit for bit: Q, the integrals (18), the levels
    and both (dE, covered +), on a partly covered Q with overlapping footprints."""
    eng, poses = _team_engine(5)
    poses[1] = poses[0] + np.array([0.3, 0.2, 0.4])  # two footprints overlap
    eng.sample(poses)
    k = eng.counts.max()
    q0 = np.random.default_rng(3).uniform(0, 1.1, eng.grid.nx * eng.grid.ny)
    theta = np.ascontiguousarray(poses[:, 2])
    args = (eng.idx, eng.s, eng.g, eng.counts, theta, 1.0, eng.grid.cell_area)
    q_ref, lev_ref, out_ref = q0.copy(), np.zeros_like(eng.s), np.zeros((5, 3))
    c_ref = E.deposit_all(q_ref, eng.idx, eng.s, eng.counts, 0.02, 1.0)
    o_ref = E.integrals_deposit_shared(q_ref, *args, 0.03, lev_ref, out_ref)
    q_new, lev_new, out_new = q0.copy(), np.zeros_like(eng.s), np.zeros((5, 3))
    got = E.close_integrals_deposit_shared(q_new, *args, 0.02, 0.03, lev_new, out_new)
    assert (got[0], got[1]) == (c_ref[0], c_ref[1])
    assert (got[2], got[3]) == (o_ref[0], o_ref[1])
    assert c_ref[1] > 0 and o_ref[1] > 0  # both deposits cover cells: the counts are tested
    assert np.array_equal(_bits(q_new), _bits(q_ref))
    assert np.array_equal(_bits(out_new), _bits(out_ref))
    assert np.array_equal(_bits(lev_new[:, :k]), _bits(lev_ref[:, :k]))


def _team_engine(n: int) -> tuple[NumbaEngine, np.ndarray]:
    from anisocov.model.coverage import Grid
    from anisocov.model.sensing import Footprint

    rng = np.random.default_rng(5)
    grid = Grid.rectangle(40.0, 30.0, 0.1)
    poses = np.column_stack([rng.uniform(0, 40, n), rng.uniform(0, 30, n), rng.uniform(-3, 3, n)])
    return NumbaEngine(grid, Footprint(3.0, 0.5), n, 1.0, own=False), poses


@pytest.mark.parametrize("parallel", [True, False])
def test_pending_close_gives_the_numbers_of_an_immediate_close(parallel: bool) -> None:
    """A shared-Q engine defers its closing deposit (many agents: the banded passes; a few:
    the serial calls, issue 27); reading Q in between (which makes it at once) or not (the
    fused call) gives the same Q, E, covered count and integrals (18), bit for bit, over a
    few steps with moves and a partial resample."""
    from anisocov.sim.engine import PARALLEL_MIN_AGENTS

    n = PARALLEL_MIN_AGENTS + 6 if parallel else 5
    runs = []
    for read_between in (True, False):
        eng, poses = _team_engine(n)
        eng.sample(poses)
        out = []
        for step in range(4):
            a, after = eng.integrals_then_deposit(poses[:, 2], 0.05)
            eng.commit(after)
            poses = poses + np.array([0.07, -0.04, 0.05])
            who = None if step % 2 == 0 else list(range(0, n, 3))
            eng.sample(poses, who)
            eng.deposit(0.05)
            assert eng._pending == 0.05
            if read_between:
                _ = eng.q_total
            out.append(a)
        q = eng.q_total.copy()
        runs.append((np.array(out), q, eng.error, eng.n_covered))
    (a1, q1, e1, n1), (a2, q2, e2, n2) = runs
    assert np.array_equal(_bits(a1), _bits(a2))
    assert np.array_equal(_bits(q1), _bits(q2))
    assert (e1, n1) == (e2, n2)


def _old_grid_nearest_distance(pos: np.ndarray) -> tuple[float, bool]:
    """`kernels.grid_nearest_distance` as it was (75a3909): the list of binned pairs, then its
    smallest d^2."""
    import math

    n = pos.shape[0]
    x0, y0 = pos[:, 0].min(), pos[:, 1].min()
    w, h = pos[:, 0].max() - x0, pos[:, 1].max() - y0
    side = 2.0 * math.sqrt(max(w * h, max(w, h) ** 2 / n, 1e-300) / n)
    order, start, nbx, nby = N._bins(pos, side, 16 * n + 1024)
    if nbx == 0:
        return math.inf, False
    _, d2s = N._binned_pairs(pos, order, start, nbx, nby, side * side)
    if d2s.shape[0] == 0:
        return math.inf, False
    return math.sqrt(d2s.min()), True


def test_grid_nearest_distance_is_the_minimum_of_the_binned_pairs() -> None:
    """The running minimum of `_binned_min_d2` == the smallest d^2 of the pair list it
    replaced, bit for bit, and the same 'found' answer: uniform, clustered, rounded (ties,
    duplicates), on a line, two points, and a spread with no pair within one bin side."""
    rng = np.random.default_rng(12)
    cases = [np.array([[0.0, 0.0], [3.0, 4.0]]), np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]])]
    cases.append(np.column_stack([np.arange(50.0) ** 2, np.zeros(50)]))  # no pair within a side
    cases.append(np.column_stack([np.linspace(0, 10, 80), np.full(80, 2.0)]))  # a line
    for t in range(200):
        n = int(rng.integers(2, 1500))
        pos = rng.uniform(0, rng.uniform(0.1, 400), (n, 2))
        if t % 3 == 0:
            pos = np.round(pos, 1)
        if t % 4 == 0:
            pos[: n // 2] *= 1e-3
        cases.append(pos)
    found = 0
    for pos in cases:
        ref = _old_grid_nearest_distance(pos)
        got = N.grid_nearest_distance(pos)
        assert got[1] == ref[1]
        assert np.float64(got[0]).tobytes() == np.float64(ref[0]).tobytes()
        found += ref[1]
    assert 0 < found < len(cases)  # both answers occur


def test_padded_row_vectors_keep_the_cells_at_the_right_edge() -> None:
    """`_sample_one_rows` computes whole vectors of VECTOR_PAD cells per row, clipped at the
    grid's last column: on grids narrower than a sector and sectors across the right edge,
    every width from 1 to 40 columns, the cells and bits are `_sample_one_cells`'."""
    rng = np.random.default_rng(21)
    cap = 4000
    for nx in range(1, 41):
        ny = int(rng.integers(1, 60))
        dom = rng.random(nx * ny) > 0.1
        for _ in range(6):
            pose = np.array(
                [rng.uniform(-1.0, nx * 0.1 + 1.0), rng.uniform(0, ny * 0.1), rng.uniform(-4, 4)]
            )
            out = []
            for fn in (K._sample_one_rows, K._sample_one_cells):
                idx, s, g = np.zeros(cap, np.int32), np.zeros(cap), np.zeros((3, cap))
                k = fn(pose, 2.5, 0.55, 0.0, 0.0, 0.1, nx, ny, dom, idx, s, g)
                out.append((k, idx[:k].copy(), _bits(s[:k]).copy(), _bits(g[:, :k]).copy()))
            (ka, ia, sa, ga), (kb, ib, sb, gb) = out
            assert ka == kb
            assert np.array_equal(ia, ib) and np.array_equal(sa, sb) and np.array_equal(ga, gb)
