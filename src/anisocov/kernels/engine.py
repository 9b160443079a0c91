"""Compiled (numba) twin of `sim.engine`: the passes over Q of the compiled engine.

The deposit Q += weight * S_i of every agent with the change of E (6) and of the covered count
(`NumpyEngine.deposit`), serial (`deposit_all`) or in row bands over all cores
(`deposit_banded`, and its fusions with the gather of the levels: `gather_deposit_banded`,
`close_gather_deposit_banded`); the gathers of each agent's level at its sample cells (shared Q
or the own levels Q_i on tiles: `tiles_alloc`, `deposit_own_tiled`, `gather_tiled`, the twin of
`DenseOwnMemory`); the gathers fused with the integrals (18) of `kernels.coverage`; and E and
the covered count recounted from Q (`Engine.exact`); the network memory's dense rows
(`deposit_network`, `gather_rows`). Importing this module requires numba.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .coverage import integrals_all, integrals_one, target_at
from .fastmath import prefetch

PREFETCH_MIN_CELLS = 1 << 18
"""From this many cells of Q (2 MB, about the L2 caches of the project's VM) the deposits and
gathers prefetch; a smaller Q stays in the caches, where the hints only cost time."""


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _find_runs(
    idx_i: np.ndarray,
    k0: int,
    k1: int,
    rk: np.ndarray,
    rj: np.ndarray,
    rn: np.ndarray,
    nr: int,
) -> int:
    """Append the runs of samples k0..k1-1 to (rk, rj, rn) from entry nr on; returns the new
    count. A run is a longest stretch of samples on consecutive cells (a footprint's row, as
    the samplers list them): its first sample rk, its first cell rj = idx_i[rk], its length rn.
    Each run is found eight samples at a time (idx_i[k + e] - e equal to its first cell), then
    one at a time."""
    k = k0
    while k < k1:
        iv = idx_i[k:k1]  # a view indexed from 0: no wraparound test, so the loops vectorise
        j0 = iv[0]
        m = k1 - k
        e = 1
        while e + 8 <= m:
            same = True
            for t in range(8):
                same &= iv[e + t] - (e + t) == j0
            if not same:
                break
            e += 8
        while e < m and iv[e] - e == j0:
            e += 1
        rk[nr] = k
        rj[nr] = j0
        rn[nr] = e
        nr += 1
        k += e
    return nr


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _deposit_runs(
    q: np.ndarray,
    s_i: np.ndarray,
    rk: np.ndarray,
    rj: np.ndarray,
    rn: np.ndarray,
    r0: int,
    r1: int,
    r_end: int,
    weight: float,
    c_star: float | np.ndarray,
    term: np.ndarray,
) -> tuple[float, int]:
    """Q += weight * S_i on one agent's runs r0..r1-1 (`_find_runs`); returns (dE / cell_area,
    covered +). c_star: C*, or the per-cell map C*(p) (ny*nx,) (`target_at`); term: scratch of
    at least the longest run's length; r_end: the end of the run list (what to prefetch).

    Per cell, with a = C* - Q before and b = C* - Q after, dE gains h(b) - h(a) (h(x) = x^3
    for x > 0, else 0) and the count gains 1 when Q crosses C* upwards (old < C* <= new, i.e.
    a > 0 and new >= C*). The terms of a run are formed in one branch-free loop that the
    compiler vectorises (its cells are distinct and consecutive), then added to dE one by one
    in sample order, so dE is the same sum as cell by cell. A covered cell (a <= 0, b <= 0)
    gives the term 0.0 - 0.0 = +0.0, and a <= 0 < b gives hb - 0.0 == hb: adding +0.0 leaves
    every sum but -0.0 unchanged, and the sum is never -0.0 (it starts at +0.0; a sum of two
    floats is -0.0 only when both are, and no term is: hb - ha with hb, ha >= +0.0); a run
    whose every cell is covered before and after adds nothing at all. So Q, dE and the count
    are the bits of the cell-by-cell loop that skipped covered cells (and of the one before it:
    tests/test_step_speed.py keeps both as references).

    From PREFETCH_MIN_CELLS cells of Q on, each run first asks for the cache lines of the run
    two ahead in the list (Q is touched once per pass, in short row segments)."""
    de = 0.0
    dn = 0
    far = q.shape[0] >= PREFETCH_MIN_CELLS
    for r in range(r0, r1):
        if far and r + 2 < r_end:
            ja = rj[r + 2]
            for jj in range(ja, ja + rn[r + 2], 8):
                prefetch(q, jj)
            prefetch(q, ja + rn[r + 2] - 1)
        k = rk[r]
        j0 = rj[r]
        n = rn[r]
        qv = q[j0 : j0 + n]  # views indexed from 0 (see `_find_runs`)
        sv = s_i[k : k + n]
        uncovered = False
        for t in range(n):
            old = qv[t]
            new = old + weight * sv[t]
            qv[t] = new
            cs = target_at(c_star, j0 + t)
            a = cs - old
            b = cs - new
            term[t] = (b * b * b if b > 0.0 else 0.0) - (a * a * a if a > 0.0 else 0.0)
            dn += (a > 0.0) & (new >= cs)
            uncovered |= (a > 0.0) | (b > 0.0)
        if uncovered:  # else every term is +0.0 (a run covered before and after: late runs)
            for t in range(n):
                de += term[t]
    return de, dn


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _gather_runs(
    q: np.ndarray,
    levels_i: np.ndarray,
    rk: np.ndarray,
    rj: np.ndarray,
    rn: np.ndarray,
    r0: int,
    r1: int,
) -> None:
    """levels_i[k] = Q at sample k's cell for the samples of runs r0..r1-1 (`_find_runs`)."""
    for r in range(r0, r1):
        qv = q[rj[r] : rj[r] + rn[r]]
        lv = levels_i[rk[r] : rk[r] + rn[r]]
        for t in range(rn[r]):
            lv[t] = qv[t]


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def run_scratch(cells: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(rk, rj, rn, term) for the runs of up to `cells` samples (each run has a sample)."""
    size = max(cells, 1)
    return (
        np.empty(size, dtype=np.int64), np.empty(size, dtype=np.int64),
        np.empty(size, dtype=np.int64), np.empty(size),
    )  # fmt: skip


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def deposit_span(
    q: np.ndarray,
    idx_i: np.ndarray,
    s_i: np.ndarray,
    k0: int,
    k1: int,
    weight: float,
    c_star: float | np.ndarray,
    scratch: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> tuple[float, int]:
    """Q += weight * S_i on one agent's samples k0..k1-1 (`_find_runs`, `_deposit_runs`) with
    the buffers of `run_scratch(k1 - k0)` or larger (callers that deposit many spans allocate
    them once); returns (dE / cell_area, covered +)."""
    rk, rj, rn, term = scratch
    nr = _find_runs(idx_i, k0, k1, rk, rj, rn, 0)
    return _deposit_runs(q, s_i, rk, rj, rn, 0, nr, nr, weight, c_star, term)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def deposit_all(
    q: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    counts: np.ndarray,
    weight: float,
    c_star: float | np.ndarray,
) -> tuple[float, int]:
    """Q += weight * S_i for every agent in turn (overlaps add up); returns (dE / cell_area,
    change of the covered count), exactly as the NumPy deposit."""
    de = 0.0
    dn = 0
    scratch = run_scratch(idx.shape[1])
    for i in range(counts.shape[0]):
        d_e, d_n = deposit_span(q, idx[i], s[i], 0, counts[i], weight, c_star, scratch)
        de += d_e
        dn += d_n
    return de, dn


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _band_span(idx: np.ndarray, counts: np.ndarray, i: int, lo: int, hi: int) -> tuple[int, int]:
    """Agent i's samples k0..k1-1 whose cells lie in the flat range [lo, hi) ((0, 0) if none).
    Samples are sorted by flat index (rows, then columns, in increasing order), so the range is
    found by binary search."""
    k = counts[i]
    if k == 0 or idx[i, 0] >= hi or idx[i, k - 1] < lo:
        return 0, 0
    row = idx[i, :k]
    return int(np.searchsorted(row, lo)), int(np.searchsorted(row, hi))


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _deposit_band(
    q: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    counts: np.ndarray,
    weight: float,
    c_star: float | np.ndarray,
    lo: int,
    hi: int,
) -> tuple[float, int]:
    """`deposit_span` of every agent, in index order, restricted to the cells in [lo, hi)."""
    de = 0.0
    dn = 0
    scratch = run_scratch(idx.shape[1])
    for i in range(counts.shape[0]):
        k0, k1 = _band_span(idx, counts, i, lo, hi)
        d_e, d_n = deposit_span(q, idx[i], s[i], k0, k1, weight, c_star, scratch)
        de += d_e
        dn += d_n
    return de, dn


@nb.njit(cache=True, nogil=True, error_model="numpy")
def band_spans(
    idx: np.ndarray, counts: np.ndarray, band_cells: int, nbands: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Which agents' samples fall in which band, as lists per band (compressed rows):
    (start (nbands+1,), agent (P,), k0 (P,), k1 (P,)): band b holds the pairs
    start[b]..start[b+1]-1, agent[p]'s samples k0[p]..k1[p]-1, agents in index order.

    An agent meets only the bands from its first sample's to its last's (samples are sorted
    by flat index), so the banded passes visit ~3 (agent, band) pairs per agent instead of
    testing all N agents in each of the bands (N * nbands scattered reads of idx)."""
    n = counts.shape[0]
    start = np.zeros(nbands + 1, dtype=np.int64)
    for i in range(n):
        k = counts[i]
        if k <= 0:
            continue
        for b in range(idx[i, 0] // band_cells, idx[i, k - 1] // band_cells + 1):
            start[b + 1] += 1
    for b in range(nbands):
        start[b + 1] += start[b]
    total = start[nbands]
    agent = np.empty(total, dtype=np.int64)
    k0 = np.empty(total, dtype=np.int64)
    k1 = np.empty(total, dtype=np.int64)
    fill = start[:nbands].copy()
    for i in range(n):
        k = counts[i]
        if k <= 0:
            continue
        row = idx[i, :k]
        b0 = idx[i, 0] // band_cells
        b1 = idx[i, k - 1] // band_cells
        lo = 0
        for b in range(b0, b1 + 1):
            hi = k if b == b1 else int(np.searchsorted(row, (b + 1) * band_cells))
            p = fill[b]
            agent[p] = i
            k0[p] = lo
            k1[p] = hi
            fill[b] = p + 1
            lo = hi
    return start, agent, k0, k1


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _band_runs(
    idx: np.ndarray, start: np.ndarray, agent: np.ndarray, k0: np.ndarray, k1: np.ndarray, b: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The runs (`_find_runs`) of band b's spans (`band_spans`), found once for all the band's
    passes: (rk, rj, rn, rs, term), span p's runs being rs[p - start[b]]..rs[p - start[b] + 1]-1
    of the list, the band's runs in the order of its spans."""
    p0, p1 = start[b], start[b + 1]
    cells = 0
    for p in range(p0, p1):
        cells += k1[p] - k0[p]
    rk, rj, rn, term = run_scratch(cells)
    rs = np.empty(p1 - p0 + 1, dtype=np.int64)
    nr = 0
    for p in range(p0, p1):
        rs[p - p0] = nr
        nr = _find_runs(idx[agent[p]], k0[p], k1[p], rk, rj, rn, nr)
    rs[p1 - p0] = nr
    return rk, rj, rn, rs, term


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _deposit_band_runs(
    q: np.ndarray,
    s: np.ndarray,
    weight: float,
    c_star: float | np.ndarray,
    start: np.ndarray,
    agent: np.ndarray,
    b: int,
    runs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> tuple[float, int]:
    """The deposits of band b's spans, in order, each span's dE summed on its own and then
    added (as `_deposit_band` does agent by agent), over the runs of `_band_runs`."""
    rk, rj, rn, rs, term = runs
    p0 = start[b]
    r_end = rs[start[b + 1] - p0]
    de = 0.0
    dn = 0
    for p in range(p0, start[b + 1]):
        d_e, d_n = _deposit_runs(
            q, s[agent[p]], rk, rj, rn, rs[p - p0], rs[p - p0 + 1], r_end, weight, c_star, term
        )
        de += d_e
        dn += d_n
    return de, dn


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _gather_band_runs(
    q: np.ndarray,
    levels: np.ndarray,
    start: np.ndarray,
    agent: np.ndarray,
    b: int,
    runs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> None:
    """Every span's levels of band b (`_gather_runs`)."""
    rk, rj, rn, rs, _ = runs
    p0 = start[b]
    for p in range(p0, start[b + 1]):
        _gather_runs(q, levels[agent[p]], rk, rj, rn, rs[p - p0], rs[p - p0 + 1])


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _deposit_band_spans(
    q: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    weight: float,
    c_star: float | np.ndarray,
    start: np.ndarray,
    agent: np.ndarray,
    k0: np.ndarray,
    k1: np.ndarray,
    b: int,
) -> tuple[float, int]:
    """`_deposit_band` from the band's (agent, k0, k1) list of `band_spans`: the same deposits
    in the same order (an agent with no sample in the band added 0 there), so the same bits."""
    runs = _band_runs(idx, start, agent, k0, k1, b)
    return _deposit_band_runs(q, s, weight, c_star, start, agent, b, runs)


@nb.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def deposit_banded(
    q: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    counts: np.ndarray,
    weight: float,
    c_star: float | np.ndarray,
    band_cells: int,
    nbands: int,
) -> tuple[float, int]:
    """`deposit_all` over all cores: the grid is cut into `nbands` bands of `band_cells`
    consecutive flat cells (whole rows), each band is one task, and within a band the agents
    are taken in index order. A cell lies in one band, so no two threads write it, and every
    cell receives its deposits in the same order as in `deposit_all`: Q is bit-for-bit the
    same; only the order in which dE is summed differs. The agents of each band come from
    `band_spans` (the same pass as `_deposit_band`, without testing every agent)."""
    start, agent, k0, k1 = band_spans(idx, counts, band_cells, nbands)
    de = np.zeros(nbands)
    dn = np.zeros(nbands, dtype=np.int64)
    for b in nb.prange(nbands):
        de[b], dn[b] = _deposit_band_spans(q, idx, s, weight, c_star, start, agent, k0, k1, b)
    return de.sum(), dn.sum()


@nb.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def gather_deposit_banded(
    q: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    counts: np.ndarray,
    weight: float,
    c_star: float | np.ndarray,
    band_cells: int,
    nbands: int,
    levels: np.ndarray,
) -> tuple[float, int]:
    """`gather_shared` then `deposit_banded` in one pass over Q: in each band every agent's
    levels are read first, then the band's deposits are made, so each band of Q is visited
    while it is still in cache. levels (N, M) is what `gather_shared` gives before the
    deposit, Q after it is `deposit_banded`'s, bit for bit; returns (dE / cell_area, covered +).
    """
    start, agent, k0, k1 = band_spans(idx, counts, band_cells, nbands)
    de = np.zeros(nbands)
    dn = np.zeros(nbands, dtype=np.int64)
    for b in nb.prange(nbands):
        runs = _band_runs(idx, start, agent, k0, k1, b)
        _gather_band_runs(q, levels, start, agent, b, runs)
        de[b], dn[b] = _deposit_band_runs(q, s, weight, c_star, start, agent, b, runs)
    return de.sum(), dn.sum()


@nb.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def close_gather_deposit_banded(
    q: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    counts: np.ndarray,
    w_close: float,
    w_open: float,
    c_star: float | np.ndarray,
    band_cells: int,
    nbands: int,
    levels: np.ndarray,
) -> tuple[float, int, float, int]:
    """`deposit_banded(w_close)` then `gather_deposit_banded(w_open)` with the same samples, in
    one pass over Q: in each band the closing deposits of all agents, then their levels, then
    the opening deposits. Every cell sees the same operations in the same order as in the two
    passes and each band's sums are formed as there, so Q, levels and both (dE / cell_area,
    covered +) are the same bits: returns (dE_close, dn_close, dE_open, dn_open)."""
    start, agent, k0, k1 = band_spans(idx, counts, band_cells, nbands)
    dc = np.zeros(nbands)
    nc = np.zeros(nbands, dtype=np.int64)
    de = np.zeros(nbands)
    dn = np.zeros(nbands, dtype=np.int64)
    for b in nb.prange(nbands):
        runs = _band_runs(idx, start, agent, k0, k1, b)  # found once for the three passes
        dc[b], nc[b] = _deposit_band_runs(q, s, w_close, c_star, start, agent, b, runs)
        _gather_band_runs(q, levels, start, agent, b, runs)
        de[b], dn[b] = _deposit_band_runs(q, s, w_open, c_star, start, agent, b, runs)
    return dc.sum(), nc.sum(), de.sum(), dn.sum()


@nb.njit(cache=True, nogil=True, error_model="numpy")
def tiles_alloc(
    table: np.ndarray,
    used: np.ndarray,
    idx: np.ndarray,
    counts: np.ndarray,
    nx: int,
    tile: int,
    ntx: int,
    capacity: int,
) -> int:
    """Give every (agent, tile) its sample touches a slot in the tile pool.

    table: (N, n_tiles) int32, -1 = no tile yet; used: (1,) slots in use. Returns how many tiles
    could not get a slot because the pool (capacity slots) is full (0 = all allocated).
    """
    missing = 0
    for i in range(counts.shape[0]):
        for k in range(counts[i]):
            j = idx[i, k]
            r = j // nx
            t = (r // tile) * ntx + (j - r * nx) // tile
            if table[i, t] < 0:
                if used[0] < capacity:
                    table[i, t] = used[0]
                    used[0] += 1
                else:
                    missing += 1
    return missing


@nb.njit(cache=True, nogil=True, error_model="numpy")
def deposit_own_tiled(
    table: np.ndarray,
    pool: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    counts: np.ndarray,
    weight: float,
    nx: int,
    tile: int,
    ntx: int,
) -> None:
    """Q_i += weight * S_i on each agent's own level, stored in tiles: pool (slots, tile^2)."""
    for i in range(counts.shape[0]):
        for k in range(counts[i]):
            j = idx[i, k]
            r = j // nx
            c = j - r * nx
            slot = table[i, (r // tile) * ntx + c // tile]
            pool[slot, (r % tile) * tile + c % tile] += weight * s[i, k]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def deposit_network(
    q: np.ndarray,
    delta: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    counts: np.ndarray,
    weight: float,
) -> None:
    """Q_i += weight * S_i and delta_i += weight * S_i on dense rows q, delta (N, cells): the
    network memory's own part (`DenseNetworkMemory`'s twin)."""
    for i in range(counts.shape[0]):
        for k in range(counts[i]):
            j = idx[i, k]
            add = weight * s[i, k]
            q[i, j] += add
            delta[i, j] += add


@nb.njit(cache=True, nogil=True, error_model="numpy")
def gather_rows(q: np.ndarray, idx: np.ndarray, counts: np.ndarray, levels: np.ndarray) -> None:
    """levels[i, k] = Q_i at agent i's k-th sample cell, Q_i dense rows q (N, cells)."""
    for i in range(counts.shape[0]):
        for k in range(counts[i]):
            levels[i, k] = q[i, idx[i, k]]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def gather_shared(q: np.ndarray, idx: np.ndarray, counts: np.ndarray, levels: np.ndarray) -> None:
    """levels[i, k] = Q at agent i's k-th sample cell (shared memory)."""
    for i in range(counts.shape[0]):
        for k in range(counts[i]):
            levels[i, k] = q[idx[i, k]]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def gather_tiled(
    table: np.ndarray,
    pool: np.ndarray,
    idx: np.ndarray,
    counts: np.ndarray,
    nx: int,
    tile: int,
    ntx: int,
    levels: np.ndarray,
) -> None:
    """levels[i, k] = Q_i at agent i's k-th sample cell (own memory, tiled)."""
    for i in range(counts.shape[0]):
        for k in range(counts[i]):
            j = idx[i, k]
            r = j // nx
            c = j - r * nx
            slot = table[i, (r // tile) * ntx + c // tile]
            levels[i, k] = pool[slot, (r % tile) * tile + c % tile] if slot >= 0 else 0.0


@nb.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def gather_integrals_parallel(
    q: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    g: np.ndarray,
    counts: np.ndarray,
    theta: np.ndarray,
    c_star: float | np.ndarray,
    cell_area: float,
    levels: np.ndarray,
    out: np.ndarray,
) -> None:
    """`gather_shared` then `integrals_all`, one agent per task over all cores (shared Q; the
    same arithmetic per agent, so the same numbers). No serial twin: the serial path is those
    two calls (the gather of the shared or the tiled levels, then the integrals)."""
    for i in nb.prange(counts.shape[0]):
        for k in range(counts[i]):
            levels[i, k] = q[idx[i, k]]
        integrals_one(levels, idx, s, g, counts, theta, c_star, cell_area, out, i)


@nb.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def error_and_covered(
    q: np.ndarray, in_domain: np.ndarray, c_star: float | np.ndarray, chunk: int
) -> tuple[float, int]:
    """(sum of h(C* - Q) over the cells of D, count of cells of D with Q >= C*): E / cell area
    and the covered count of `Engine.resync`, in one pass over all cores. Cells are summed in
    chunks of `chunk` and the chunks in order, so the result does not depend on the threads."""
    n = q.shape[0]
    nchunks = (n + chunk - 1) // chunk
    sums = np.zeros(nchunks)
    counts = np.zeros(nchunks, dtype=np.int64)
    for c in nb.prange(nchunks):
        acc = 0.0
        cnt = 0
        for j in range(c * chunk, min(n, (c + 1) * chunk)):
            if not in_domain[j]:
                continue
            w = target_at(c_star, j) - q[j]
            if w > 0.0:
                acc += w * w * w
            else:
                cnt += 1
        sums[c] = acc
        counts[c] = cnt
    total = 0.0
    for c in range(nchunks):
        total += sums[c]
    return total, counts.sum()


# ---- small teams (issue 16, helper A)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def deposit_covered(
    q: np.ndarray, idx: np.ndarray, s: np.ndarray, counts: np.ndarray, weights: np.ndarray
) -> None:
    """`deposit_all(weight)` for each of weights (1-D, in turn) where every sample cell has
    Q >= C* and weight * S >= 0 (issue 27): Q += weight * S_i agent by agent with the same
    expression (`_deposit_runs`: old + weight * s), so the same bits; no dE or count, which
    are then +0.0 and 0 (a covered cell gives the term 0.0 and never crosses C*)."""
    for w in range(weights.shape[0]):
        weight = weights[w]
        for i in range(counts.shape[0]):
            for k in range(counts[i]):
                j = idx[i, k]
                q[j] = q[j] + weight * s[i, k]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def integrals_deposit_shared(
    q: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    g: np.ndarray,
    counts: np.ndarray,
    theta: np.ndarray,
    c_star: float | np.ndarray,
    cell_area: float,
    weight: float,
    levels: np.ndarray,
    out: np.ndarray,
) -> tuple[float, int]:
    """`gather_shared`, `integrals_all`, then `deposit_all` in one call (serial, shared Q,
    weight >= 0): the integrals (18) of every agent from Q into out (N, 3), then
    Q += weight * S_i; returns the deposit's (dE / cell_area, change of the covered count).
    The same functions in the same order as the three calls, so the same numbers; one launch
    instead of three (the launches cost more than the gather for the few agents of a small
    team)."""
    gather_shared(q, idx, counts, levels)
    integrals_all(levels, idx, s, g, counts, theta, c_star, cell_area, out)
    return deposit_all(q, idx, s, counts, weight, c_star)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def close_integrals_deposit_shared(
    q: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    g: np.ndarray,
    counts: np.ndarray,
    theta: np.ndarray,
    c_star: float | np.ndarray,
    cell_area: float,
    close_weight: float,
    weight: float,
    levels: np.ndarray,
    out: np.ndarray,
) -> tuple[float, int, float, int]:
    """`deposit_all(close_weight)` (the closing half of the previous step, on the samples that
    are still current), then `integrals_deposit_shared(weight)`, in one call (serial, shared Q,
    issue 27): returns (dE / cell_area, covered +) of the close, then those of the opening
    deposit. The same functions in the same order as the two calls, so the same numbers; one
    launch instead of two."""
    dc, nc = deposit_all(q, idx, s, counts, close_weight, c_star)
    de, dn = integrals_deposit_shared(
        q, idx, s, g, counts, theta, c_star, cell_area, weight, levels, out
    )
    return dc, nc, de, dn


__all__ = [
    "PREFETCH_MIN_CELLS", "band_spans", "close_gather_deposit_banded",
    "close_integrals_deposit_shared", "deposit_all", "deposit_banded",
    "deposit_covered", "deposit_own_tiled", "deposit_span", "error_and_covered",
    "gather_deposit_banded", "gather_integrals_parallel", "gather_shared", "gather_tiled",
    "integrals_deposit_shared", "run_scratch", "tiles_alloc",
]  # fmt: skip
