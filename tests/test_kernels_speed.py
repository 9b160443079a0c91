"""The reorganised compiled kernels of issue 16 (large teams) against the paths they replace:
the same cells and the same numbers, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

K = pytest.importorskip("anisocov.kernels")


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
            idx, s, g = np.zeros(cap, np.int32), np.zeros(cap), np.zeros((cap, 3))
            k = fn(pose, radius, alpha, -0.3, 0.2, cell, nx, ny, dom, idx, s, g)
            assert k >= 0
            out.append((k, idx[:k].copy(), s[:k].copy(), g[:k].copy()))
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
        idx, s, g = np.zeros(9000, np.int32), np.zeros(9000), np.zeros((9000, 3))
        k = fn(pose, 4.0, 1.2, 0.0, 0.0, 0.1, nx, ny, dom, idx, s, g)
        res.append((k, _bits(s[:k]).copy()))
    assert res[0][0] == res[1][0] > 0
    assert np.array_equal(res[0][1], res[1][1])
