"""Compiled (numba) twin of `model.neighbours`: the neighbour search on a grid.

`grid_close_pairs` and `grid_nearest_distance` are `neighbours.close_pairs` and
`neighbours.nearest_distance` for large teams: the points are binned on a square grid
(counting sort) and each bin is compared with itself and four of its eight neighbours (each pair
of bins once); the bins of the pair search are at least the radius wide, up to twice it where
the points are sparse (`_pair_bin_side`). Pair for pair the same test as the k-d tree's query
(d^2 = dx^2 + dy^2 against r^2, d <= r), the same output (pairs i < j, sorted), and for the
nearest distance the same sqrt of the same smallest d^2. Where the points spread over too many
bins the answer says so and the caller asks the tree. Importing this module requires numba.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import fastmath  # noqa: F401  (its import runs skip_blas_probe: numba without scipy.linalg)

_HALF_STENCIL = ((0, 0), (1, -1), (1, 0), (1, 1), (0, 1))


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _bins(pos: np.ndarray, side: float, max_bins: int) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Points binned in squares of `side` from their lower left: (order, start, nbx, nby); bin b
    holds the points order[start[b]:start[b+1]] in index order; nbx = 0 if more than max_bins
    bins would be needed (the caller falls back to the tree)."""
    n = pos.shape[0]
    x0 = pos[0, 0]
    y0 = pos[0, 1]
    x1 = x0
    y1 = y0
    for i in range(n):
        x0 = min(x0, pos[i, 0])
        x1 = max(x1, pos[i, 0])
        y0 = min(y0, pos[i, 1])
        y1 = max(y1, pos[i, 1])
    fx = (x1 - x0) / side
    fy = (y1 - y0) / side
    empty = np.zeros(0, dtype=np.int64)
    if not (fx < max_bins and fy < max_bins and (fx + 1.0) * (fy + 1.0) <= max_bins):
        return empty, empty, 0, 0
    nbx = int(fx) + 1
    nby = int(fy) + 1
    of_bin = np.empty(n, dtype=np.int64)
    start = np.zeros(nbx * nby + 1, dtype=np.int64)
    for i in range(n):
        bx = min(nbx - 1, int((pos[i, 0] - x0) / side))
        by = min(nby - 1, int((pos[i, 1] - y0) / side))
        of_bin[i] = by * nbx + bx
        start[of_bin[i] + 1] += 1
    for b in range(nbx * nby):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[of_bin[i]]] = i
        fill[of_bin[i]] += 1
    return order, start, nbx, nby


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _binned_pairs(
    pos: np.ndarray, order: np.ndarray, start: np.ndarray, nbx: int, nby: int, r2: float
) -> tuple[np.ndarray, np.ndarray]:
    """Every pair of points in the same or adjacent bins (each pair once, via the half
    stencil) with dx^2 + dy^2 <= r2: (P,) keys min(i, j) * N + max(i, j), unsorted, and their
    (P,) dx^2 + dy^2."""
    n = pos.shape[0]
    keys = np.empty(64, dtype=np.int64)
    d2s = np.empty(64)
    m = 0
    for by in range(nby):
        for bx in range(nbx):
            b = by * nbx + bx
            for a in range(start[b], start[b + 1]):
                i = order[a]
                for ox, oy in _HALF_STENCIL:
                    cx = bx + ox
                    cy = by + oy
                    if cx < 0 or cx >= nbx or cy < 0 or cy >= nby:
                        continue
                    c = cy * nbx + cx
                    first = a + 1 if c == b else start[c]
                    for e in range(first, start[c + 1]):
                        j = order[e]
                        dx = pos[i, 0] - pos[j, 0]
                        dy = pos[i, 1] - pos[j, 1]
                        d2 = dx * dx + dy * dy
                        if d2 <= r2:
                            if m == keys.shape[0]:
                                grown = np.empty(2 * m, dtype=np.int64)
                                grown[:m] = keys
                                keys = grown
                                grown_d = np.empty(2 * m)
                                grown_d[:m] = d2s
                                d2s = grown_d
                            keys[m] = min(i, j) * n + max(i, j)
                            d2s[m] = d2
                            m += 1
    return keys[:m], d2s[:m]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _binned_min_d2(
    pos: np.ndarray, order: np.ndarray, start: np.ndarray, nbx: int, nby: int, r2: float
) -> tuple[float, bool]:
    """(smallest dx^2 + dy^2 <= r2, True) over the pairs of `_binned_pairs`, or (inf, False)
    when it finds none: the same pairs and the same d^2 (dx = pos[i] - pos[j], squared), as a
    running minimum instead of a list (a minimum does not depend on the order, and finite
    points give no NaN d^2)."""
    best = math.inf
    found = False
    for by in range(nby):
        for bx in range(nbx):
            b = by * nbx + bx
            for a in range(start[b], start[b + 1]):
                i = order[a]
                xi = pos[i, 0]
                yi = pos[i, 1]
                for ox, oy in _HALF_STENCIL:
                    cx = bx + ox
                    cy = by + oy
                    if cx < 0 or cx >= nbx or cy < 0 or cy >= nby:
                        continue
                    c = cy * nbx + cx
                    first = a + 1 if c == b else start[c]
                    for e in range(first, start[c + 1]):
                        j = order[e]
                        dx = xi - pos[j, 0]
                        dy = yi - pos[j, 1]
                        d2 = dx * dx + dy * dy
                        if d2 <= r2:
                            found = True
                            if d2 < best:
                                best = d2
    return best, found


PAIR_BIN_WIDEST = 2.0
"""`grid_close_pairs` takes bins of up to this many times its radius (`_pair_bin_side`)."""

PAIR_BINS_PER_POINT = 3.0
"""... and, where its radius is short against the points' spacing, about this many bins a
point at most (`_pair_bin_side`)."""


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _pair_bin_side(pos: np.ndarray, radius: float) -> float:
    """The bin side of `grid_close_pairs`: the side of PAIR_BINS_PER_POINT bins a point over
    the points' bounding box (area A: sqrt(A / (3 N))), held between radius and
    PAIR_BIN_WIDEST * radius.

    Any side >= radius finds every pair within radius in the same or adjacent bins, and the
    pairs come out filtered by the same d^2 test and sorted, so the side changes how many
    candidates are tested, never the answer. Bins of the radius alone are many more than the
    points where the radius is short against the spacing (a sub-step's guard reach of ~3 m
    among agents 10 m apart: ~11 bins a point), and the pass over them and their two count
    arrays (0.9 MB for 10,000 points, page-faulted afresh on many calls: 1.2 ms against 0.47
    at this side, tests on the VM of issue 27) then cost more than the pairs. At most twice the
    radius, a side keeps the candidates per point within 4x those of the radius's bins; a
    grid that fits `_bins`' bound at the radius fits at this side (fewer bins)."""
    x0 = x1 = pos[0, 0]
    y0 = y1 = pos[0, 1]
    for i in range(pos.shape[0]):
        x0 = min(x0, pos[i, 0])
        x1 = max(x1, pos[i, 0])
        y0 = min(y0, pos[i, 1])
        y1 = max(y1, pos[i, 1])
    side = math.sqrt((x1 - x0) * (y1 - y0) / (PAIR_BINS_PER_POINT * pos.shape[0]))
    if not side > radius:  # also a NaN: the radius itself
        return radius
    return min(side, PAIR_BIN_WIDEST * radius)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def grid_close_pairs(pos: np.ndarray, radius: float) -> tuple[np.ndarray, bool]:
    """((P, 2) pairs i < j with dx^2 + dy^2 <= radius^2, sorted by (i, j); True), or an empty
    array and False when the points spread over too many bins of side `radius`. pos (N, 2)
    finite, N >= 2, radius > 0."""
    n = pos.shape[0]
    order, start, nbx, nby = _bins(pos, _pair_bin_side(pos, radius), 16 * n + 1024)
    if nbx == 0:
        return np.zeros((0, 2), dtype=np.int64), False
    keys, _ = _binned_pairs(pos, order, start, nbx, nby, radius * radius)
    keys = np.sort(keys)
    m = keys.shape[0]
    out = np.empty((m, 2), dtype=np.int64)
    for p in range(m):
        out[p, 0] = keys[p] // n
        out[p, 1] = keys[p] % n
    return out, True


@nb.njit(cache=True, nogil=True, error_model="numpy")
def grid_nearest_distance(pos: np.ndarray) -> tuple[float, bool]:
    """(smallest pair distance sqrt(dx^2 + dy^2), True), or (inf, False) when no pair within
    one bin side was found (then the caller asks the tree). pos (N, 2) finite, N >= 2. The
    bin side is twice the spacing of N points spread evenly over their bounding box, so in a
    team that fills its domain every agent has neighbours in adjacent bins; a pair at most
    one side apart is always in adjacent bins, so a smallest distance <= side is exact."""
    n = pos.shape[0]
    x0 = pos[:, 0].min()
    y0 = pos[:, 1].min()
    w = pos[:, 0].max() - x0
    h = pos[:, 1].max() - y0
    side = 2.0 * math.sqrt(max(w * h, max(w, h) ** 2 / n, 1e-300) / n)
    order, start, nbx, nby = _bins(pos, side, 16 * n + 1024)
    if nbx == 0:
        return math.inf, False
    d2, found = _binned_min_d2(pos, order, start, nbx, nby, side * side)
    if not found:
        return math.inf, False
    return math.sqrt(d2), True


__all__ = ["grid_close_pairs", "grid_nearest_distance"]
