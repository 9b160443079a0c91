"""Compiled (numba) twin of `model.sensing_disc`: the isotropic disc's footprint sampler.

`sample_one_disc` is `coverage.sample_footprint(grid, pose, disc)` for a `DiscFootprint`
S = M / r^4 (r^2 - d^2)^2 (Hussein and Stipanovic 2007): the cells of D whose centre lies in
the open disc d < r, in the row-major order of the disc's bounding window (`Grid.
disc_window`), with S and dS/dq_i = 4 M / r^4 (r^2 - d^2) (p - q_i), dS/dtheta_i = 0
(`sensing_disc.disc_terms`), the same operations in the same order, so the same bits
(tests/test_isotropic.py). The occluded twin is `kernels.occlusion.sample_one_disc_occluded`.
Importing this module requires numba.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .fastmath import serial_and_parallel


@nb.njit(cache=True, nogil=True, error_model="numpy")
def disc_window(
    px: float, py: float, radius: float, x0: float, y0: float, cell: float, nx: int, ny: int
) -> tuple[int, int, int, int]:
    """(r0, r1, c0, c1): the rows r0 <= row < r1 and columns c0 <= col < c1 of the box
    [x -+ r] x [y -+ r] (`coverage.Grid.disc_window`)."""
    c0 = max(0, math.floor((px - radius - x0) / cell))
    c1 = min(nx, math.floor((px + radius - x0) / cell) + 1)
    r0 = max(0, math.floor((py - radius - y0) / cell))
    r1 = min(ny, math.floor((py + radius - y0) / cell) + 1)
    return r0, max(r0, r1), c0, max(c0, c1)


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def disc_terms(dx: float, dy: float, r2: float, k: float) -> tuple[float, float, float, float]:
    """(w, S, dS/dx_i, dS/dy_i) at offset (dx, dy) = p - q_i: w = r^2 - d^2 (inside: w > 0),
    S = k w^2, dS/dq_i = 4 k w (dx, dy), k = M / r^4 (`sensing_disc.disc_terms`)."""
    w = r2 - (dx * dx + dy * dy)
    return w, k * w * w, 4.0 * k * w * dx, 4.0 * k * w * dy


@nb.njit(cache=True, nogil=True, error_model="numpy")
def sample_one_disc(
    pose: np.ndarray,
    radius: float,
    peak: float,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    ny: int,
    in_domain: np.ndarray,
    out_idx: np.ndarray,
    out_s: np.ndarray,
    out_g: np.ndarray,
) -> int:
    """S and dS/dq_i of the disc (radius r, peak M) on the cells of D with centre in d < r:
    writes out_idx (cap,) flat indices, out_s (cap,), out_g (3, cap) rows dS/dx_i, dS/dy_i,
    dS/dtheta_i = 0; returns the count (-1: the buffer is too small). in_domain: (ny*nx,)."""
    px, py = pose[0], pose[1]
    r0, r1, c0, c1 = disc_window(px, py, radius, x0, y0, cell, nx, ny)
    r2 = radius * radius
    k = peak / (r2 * r2)
    n = 0
    for row in range(r0, r1):
        dy = y0 + (row + 0.5) * cell - py
        base = row * nx
        for col in range(c0, c1):
            dx = x0 + (col + 0.5) * cell - px
            w, s, gx, gy = disc_terms(dx, dy, r2, k)
            if not w > 0.0 or not in_domain[base + col]:
                continue
            if n >= out_idx.shape[0]:
                return -1
            out_idx[n] = base + col
            out_s[n] = s
            out_g[0, n] = gx
            out_g[1, n] = gy
            out_g[2, n] = 0.0
            n += 1
    return n


@nb.njit(cache=True, nogil=True, error_model="numpy")
def rate_gradient(
    idx: np.ndarray,
    s: np.ndarray,
    g: np.ndarray,
    k: int,
    level: np.ndarray,
    target_map: np.ndarray,
    target: float,
) -> tuple[float, float, float]:
    """(sum h'(C* - Q) S, sum h'(C* - Q) dS/dx_i, sum h'(C* - Q) dS/dy_i) over the first k
    cells of a sample (idx (cap,), s (cap,), g (3, cap)), h'(w) = 3 max(0, w)^2, Q = level
    (ny*nx,) and C* = target_map (ny*nx,), or the constant `target` when target_map is empty:
    the isotropic law's rate and gradient sums (`policies.isotropic`), in cell order."""
    rate = 0.0
    gx = 0.0
    gy = 0.0
    for j in range(k):
        c = idx[j]
        e = (target_map[c] if target_map.shape[0] > 0 else target) - level[c]
        if e > 0.0:
            hp = 3.0 * e * e
            rate += hp * s[j]
            gx += hp * g[0, j]
            gy += hp * g[1, j]
    return rate, gx, gy


def _sample_all_disc(
    poses: np.ndarray,
    agents: np.ndarray,
    radius: float,
    peak: float,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    ny: int,
    in_domain: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    g: np.ndarray,
    counts: np.ndarray,
) -> None:
    """`sample_one_disc` for each listed agent (rows of idx (N, cap), s (N, cap), g (N, 3,
    cap), counts (N,)); compiled as `sample_all_disc` (serial) and `sample_all_disc_parallel`."""
    for t in nb.prange(agents.shape[0]):
        i = agents[t]
        counts[i] = sample_one_disc(
            poses[i], radius, peak, x0, y0, cell, nx, ny, in_domain, idx[i], s[i], g[i]
        )


sample_all_disc, sample_all_disc_parallel = serial_and_parallel(_sample_all_disc)


__all__ = [
    "disc_terms", "disc_window", "rate_gradient", "sample_all_disc", "sample_all_disc_parallel",
    "sample_one_disc",
]  # fmt: skip
