"""Neighbour search: pairs of agents within a distance, without an N^2 cost for large teams.

For small teams a dense distance matrix is fastest (no tree to build); beyond `DENSE_MAX`
agents `close_pairs` and `nearest_distance` bin the points on a grid (compiled, O(N):
`kernels.neighbours.grid_close_pairs`, `grid_nearest_distance`) when numba is installed, else, and
where the points are too spread out for a grid, a k-d tree (scipy.spatial.cKDTree) answers
the same queries in O(N log N), with the same pairs and distances.
"""

from __future__ import annotations

from functools import lru_cache
from types import ModuleType

import numpy as np

from .geometry import FloatArray

DENSE_MAX = 48
"""Up to this many agents, pairs come from a dense distance matrix."""


@lru_cache(maxsize=64)
def _upper_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays (i, j), i < j, of all pairs of n items (cached: built once per team size)."""
    i, j = np.triu_indices(n, k=1)
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


@lru_cache(maxsize=1)
def _compiled() -> ModuleType | None:
    """The compiled grid search (`kernels.neighbours`), or None without numba."""
    from .. import kernels

    if not kernels.available():
        return None
    from ..kernels import neighbours as grid

    return grid


def _gridded(pos: FloatArray) -> ModuleType | None:
    """The compiled module when it can take these points (finite), else None."""
    fast = _compiled()
    if fast is None or not np.isfinite(pos).all():
        return None
    return fast


def close_pairs(pos: FloatArray, radius: float) -> np.ndarray:
    """(P, 2) index pairs i < j with |p_i - p_j| < radius, sorted. pos: (N, 2)."""
    n = pos.shape[0]
    if n < 2 or radius <= 0:
        return np.zeros((0, 2), dtype=np.intp)
    if n <= DENSE_MAX:
        i, j = _upper_pairs(n)
        d2 = (pos[i, 0] - pos[j, 0]) ** 2 + (pos[i, 1] - pos[j, 1]) ** 2
        keep = d2 < radius * radius
        return np.column_stack([i[keep], j[keep]])
    fast = _gridded(pos)
    if fast is not None:
        found, ok = fast.grid_close_pairs(np.ascontiguousarray(pos, dtype=np.float64), radius)
        if ok:
            return np.asarray(found, dtype=np.intp)
    from scipy.spatial import cKDTree  # here: its import costs `anisocov run` 0.2 s

    pairs = cKDTree(pos).query_pairs(radius, output_type="ndarray")
    if pairs.size:
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    return pairs


def nearest_each(pos: FloatArray) -> FloatArray:
    """(N,) distance from each of the (N, 2) points to its nearest other point (inf if N < 2)."""
    n = pos.shape[0]
    if n < 2:
        return np.full(n, np.inf)
    from scipy.spatial import cKDTree

    dd, _ = cKDTree(pos).query(pos, k=2)
    return np.asarray(dd[:, 1])


def nearest_distance(pos: FloatArray) -> float:
    """Smallest distance between two of the (N, 2) points (inf for N < 2)."""
    n = pos.shape[0]
    if n < 2:
        return float("inf")
    if n <= DENSE_MAX:
        i, j = _upper_pairs(n)
        return float(np.sqrt(((pos[i] - pos[j]) ** 2).sum(axis=1).min()))
    fast = _gridded(pos)
    if fast is not None:
        d, ok = fast.grid_nearest_distance(np.ascontiguousarray(pos, dtype=np.float64))
        if ok:
            return float(d)
    return float(nearest_each(pos).min())
