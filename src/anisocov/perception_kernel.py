"""Compiled (numba) neighbour pairs for small teams (issue 16, target (a)).

`neighbours.close_pairs` is the reference: for up to `neighbours.DENSE_MAX` agents it forms
the N (N - 1) / 2 squared distances with a handful of NumPy calls, which for the four agents
of the paper costs some ten microseconds per call, twice a step (perception and the blind-
closing check), more than the footprint deposit of one agent. `close_pairs_small` is the same
test, d^2 = (x_i - x_j)^2 + (y_i - y_j)^2 < radius^2 in the same floating-point operations, as
a loop over the pairs i < j in the order of `numpy.triu_indices`, so it returns the same
(P, 2) array (tests/test_step_speed.py checks it against the reference bit for bit).
Importing this module requires numba.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True, error_model="numpy")
def close_pairs_small(pos: np.ndarray, radius: float) -> np.ndarray:
    """(P, 2) intp index pairs i < j with |p_i - p_j| < radius, in row-major (i, then j)
    order; pos: (N, 2) or (N, >= 2) (columns 0 and 1 are read). Empty for N < 2 or
    radius <= 0, as `neighbours.close_pairs`."""
    n = pos.shape[0]
    if n < 2 or radius <= 0:
        return np.zeros((0, 2), dtype=np.intp)
    r2 = radius * radius
    out = np.empty((n * (n - 1) // 2, 2), dtype=np.intp)
    p = 0
    for i in range(n - 1):
        xi = pos[i, 0]
        yi = pos[i, 1]
        for j in range(i + 1, n):
            dx = xi - pos[j, 0]
            dy = yi - pos[j, 1]
            if dx * dx + dy * dy < r2:
                out[p, 0] = i
                out[p, 1] = j
                p += 1
    return out[:p].copy()


__all__ = ["close_pairs_small"]
