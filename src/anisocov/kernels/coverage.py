"""Compiled (numba) twin of `model.coverage`: footprint sampling and the integrals (18).

`sample_one` is `coverage.sample_footprint` for one sector, `integrals_all` is
`coverage.footprint_integrals`, batched over agents. Only the cells of the sector are visited:
for every grid row the sector (a convex set, since 2 alpha < pi) meets the row's centre line in
one interval, found in closed form from the disk and the two edge half-planes, padded by one cell
on each side; each visited cell then gets the exact membership test of the NumPy path (d^2 < R^2,
d > 0, |phi| < alpha, in D), so both paths keep the same cells and the same values. The occluded
sampler is `kernels.occlusion`; the deposits into Q are `kernels.engine`. Importing this module
requires numba.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba import types
from numba.extending import overload

from .fastmath import atan_core, fast_atan, prefetch_read, serial_and_parallel


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def sector_frame(
    py: float, th: float, radius: float, alpha: float, y0: float, cell: float, ny: int
) -> tuple[float, float, float, float, float, float, float, float, int, int]:
    """What the samplers' row scans need of a sector of radius R and half-angle alpha with
    heading th and apex at height py: (cos th, sin th, the directions (cos, sin) of its edges
    th - alpha and th + alpha, R^2, the apex disc's cell^2, the first and last grid row it
    can touch)."""
    return (
        np.cos(th), np.sin(th), math.cos(th - alpha), math.sin(th - alpha),
        math.cos(th + alpha), math.sin(th + alpha), radius * radius, cell * cell,
        max(0, math.floor((py - radius - y0) / cell) - 1),
        min(ny - 1, math.floor((py + radius - y0) / cell) + 1),
    )  # fmt: skip


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def row_columns(
    px: float,
    dy: float,
    r2: float,
    e1x: float,
    e1y: float,
    e2x: float,
    e2y: float,
    x0: float,
    cell: float,
    nx: int,
) -> tuple[int, int]:
    """The grid columns c_lo..c_hi of the row at dy above the apex whose cells the sector can
    touch: `_row_interval` widened by a cell or two, clipped to the grid (c_lo > c_hi: none)."""
    lo, hi = _row_interval(px, dy, r2, e1x, e1y, e2x, e2y)
    if lo > hi:
        return 1, 0
    c_lo = max(0, math.floor((lo - x0) / cell - 0.5) - 1)
    c_hi = min(nx - 1, math.floor((hi - x0) / cell - 0.5) + 2)
    return c_lo, c_hi


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _row_interval(
    px: float, dy: float, r2: float, e1x: float, e1y: float, e2x: float, e2y: float
) -> tuple[float, float]:
    """x-interval of the line y = py + dy inside the closed sector (empty if lo > hi)."""
    rem = r2 - dy * dy
    if rem < 0.0:
        return 1.0, -1.0
    s = math.sqrt(rem)
    lo = px - s
    hi = px + s
    # H1: e1x*dy - e1y*(x - px) >= 0 ; H2: e2y*(x - px) - dy*e2x >= 0
    if e1y > 0.0:
        hi = min(hi, px + e1x * dy / e1y)
    elif e1y < 0.0:
        lo = max(lo, px + e1x * dy / e1y)
    elif e1x * dy < 0.0:
        return 1.0, -1.0
    if e2y > 0.0:
        lo = max(lo, px + dy * e2x / e2y)
    elif e2y < 0.0:
        hi = min(hi, px + dy * e2x / e2y)
    elif dy * e2x > 0.0:
        return 1.0, -1.0
    return lo, hi


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def sector_parts(d2: float, phi: float, r2: float, alpha: float) -> tuple[float, float, float]:
    """The parts of S of Eq. (3) at a cell at squared distance d^2 and body bearing phi that
    every sampler forms: (S, g1, a) with S = 1 / (1/(R^2 - d^2) + 1/(alpha - phi) + 1/(alpha +
    phi)), g1 = (S/(R^2 - d^2))^2 and a = (S/(alpha + phi))^2 - (S/(alpha - phi))^2, so that
    dS/dx_i = 2 g1 dx + a dy / d^2, dS/dy_i = 2 g1 dy - a dx / d^2, dS/dtheta_i = -a; the one
    home of this arithmetic (`sector_terms`, `sector_lane`, and through them every sampler).

    The reciprocals are formed once and reused (equal to within a few ulp to the NumPy path's
    quotients); a caller that needs S only leaves g1 and a to dead-code elimination."""
    i1 = 1.0 / (r2 - d2)
    i2 = 1.0 / (alpha - phi)
    i3 = 1.0 / (alpha + phi)
    sv = 1.0 / (i1 + i2 + i3)
    f1 = sv * i1
    f2 = sv * i2
    f3 = sv * i3
    return sv, f1 * f1, f3 * f3 - f2 * f2


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def sector_terms(
    dx: float, dy: float, d2: float, phi: float, r2: float, alpha: float
) -> tuple[float, float, float, float]:
    """S of Eq. (3) at a cell inside the sector and its gradient: (S, dS/dx_i, dS/dy_i, a) with
    dS/dtheta_i = -a, from the offset (dx, dy) of the cell, d^2 and the body bearing phi
    (`sector_parts`); the cell-by-cell samplers' form, safe for d^2 -> 0."""
    sv, g1, ang = sector_parts(d2, phi, r2, alpha)
    if d2 > 1e-200:
        t = ang / d2
        return sv, 2.0 * g1 * dx + t * dy, 2.0 * g1 * dy - t * dx, ang
    # ang / d^2 would overflow where dy / d^2 does not
    return sv, 2.0 * g1 * dx + ang * (dy / d2), 2.0 * g1 * dy - ang * (dx / d2), ang


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def sector_lane(
    dx: float, dy: float, c: float, s_: float, r2: float, apex2: float, alpha: float, pre: bool
) -> tuple[float, float, float, float, bool]:
    """One cell of the branch-free (vectorised) samplers, for a sector with heading (cos th,
    sin th) = (c, s_): (S, g1, a, d^2, inside) (`sector_parts`) with inside = pre (the
    caller's own conditions: the cell in the row, in D) and the membership test of the
    cell-by-cell path, d^2 < R^2, d^2 >= cell^2 (the apex disc), the cell ahead
    of the apex and |phi| < alpha, where phi = atan(x), x = (c dy - s_ dx) / (c dx + s_ dy),
    is formed by `atan_core` and trusted only for |x| <= 0.66 (hence alpha <= ALPHA_ROWS_MAX).
    Computed for every cell, member or not (values of a non-member are never kept)."""
    d2 = dx * dx + dy * dy
    bx = c * dx + s_ * dy
    x = (c * dy - s_ * dx) / bx
    phi = atan_core(x)
    sv, g1, ang = sector_parts(d2, phi, r2, alpha)
    inside = pre & (d2 < r2) & (d2 >= apex2) & (bx > 0.0) & (abs(x) <= 0.66) & (abs(phi) < alpha)
    return sv, g1, ang, d2, inside


# Largest half-angle alpha for which `sample_one` takes the row-vectorised path: every cell
# of such a sector has |tan phi| < tan(alpha) <= 0.66, the argument range in which `fast_atan`
# uses its unreduced rational form (the only one the vectorised loop computes); a cell with
# |tan phi| > 0.66 has |phi| > atan(0.66) = 0.5829 > alpha and is left out either way.
ALPHA_ROWS_MAX = 0.58
VECTOR_PAD = 8  # `_sample_one_rows` computes each row in whole vectors of this many cells


@nb.njit(cache=True, nogil=True, error_model="numpy")
def sample_one(
    pose: np.ndarray,
    radius: float,
    alpha: float,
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
    """S_i and dS_i/dq_i on the cells of D n SF_i for one pose; returns the cell count K.

    Cells whose centre lies within one cell side of the apex are left out, as in
    `coverage.sample_footprint` (the apex disc; docs/errata.md).
    pose: (3,); in_domain: (ny*nx,) bool; out_idx: (M,) int32 flat indices; out_s: (M,);
    out_g: (3, M), planar (dS/dx_i, dS/dy_i, dS/dtheta_i rows). Returns -1 if the sector has
    more than M cells.

    alpha <= ALPHA_ROWS_MAX (the paper's 30 deg): `_sample_one_rows`, else `_sample_one_cells`;
    the two give the same cells and the same numbers, bit for bit (tests/test_kernels_speed.py).
    """
    if alpha <= ALPHA_ROWS_MAX and cell * cell > 1e-200:
        return _sample_one_rows(
            pose, radius, alpha, x0, y0, cell, nx, ny, in_domain, out_idx, out_s, out_g
        )
    return _sample_one_cells(
        pose, radius, alpha, x0, y0, cell, nx, ny, in_domain, out_idx, out_s, out_g
    )


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def row_lanes(
    radius: float, cell: float, nx: int
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The lane buffers of the row samplers (`row_pass`): (width, S, dS/dx_i, dS/dy_i, a,
    member), the widest run of candidates a row of the sector can have and five buffers of
    width + VECTOR_PAD lanes (room for a row padded to whole vectors)."""
    width = min(nx, math.ceil(2.0 * radius / cell) + 8)
    lanes = width + VECTOR_PAD
    return (
        width, np.empty(lanes), np.empty(lanes), np.empty(lanes), np.empty(lanes),
        np.empty(lanes, dtype=np.bool_),
    )  # fmt: skip


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def row_pass(
    row: int,
    px: float,
    py: float,
    c: float,
    s_: float,
    e1x: float,
    e1y: float,
    e2x: float,
    e2y: float,
    r2: float,
    apex2: float,
    row_hi: int,
    alpha: float,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    in_domain: np.ndarray,
    width: int,
    r_sv: np.ndarray,
    r_gx: np.ndarray,
    r_gy: np.ndarray,
    r_an: np.ndarray,
    r_in: np.ndarray,
) -> tuple[int, float, float, int, int, int, int]:
    """The branch-free pass of the row samplers (`_sample_one_rows`,
    `kernels.occlusion.sample_one_occluded`'s row path) over one grid row of the sector
    (`sector_frame`'s values: c, s_ = cos th, sin th, the edges' directions, R^2, the apex
    disc's cell^2, the last row): for every candidate cell t of the row (`row_columns`),
    padded to whole vectors of VECTOR_PAD cells (the lanes past the row's m candidates, cells
    of the row beyond c_hi, in the grid, never kept, take the place of a scalar remainder
    loop), `sector_lane` into the lane buffers (`row_lanes`): r_sv S, r_gx, r_gy dS/dx_i,
    dS/dy_i, r_an dS/dtheta_i = -a, r_in the membership (in D as well). A loop the compiler
    vectorises: most of the cost of sampling is its divisions.

    Returns (members, yc, dy, c_lo, base, first, last): the member count (0: none, -1: the
    row has more candidates than `width`, which cannot happen for a sector on the grid), the
    row's centre height and its offset from the apex, its first candidate column, the flat
    index of its first cell, and the first and last member lane (one run when last - first
    + 1 = members). Prefetches the domain flags of the row two rows on."""
    lanes = r_in.shape[0]
    yc = y0 + (row + 0.5) * cell
    dy = yc - py
    c_lo, c_hi = row_columns(px, dy, r2, e1x, e1y, e2x, e2y, x0, cell, nx)
    base = row * nx
    if c_lo > c_hi:
        return 0, yc, dy, c_lo, base, lanes, -1
    if row + 2 <= row_hi:  # the domain flags of two rows on, before they are read
        prefetch_read(in_domain, base + 2 * nx + c_lo)
        prefetch_read(in_domain, base + 2 * nx + c_hi)
    m = c_hi - c_lo + 1
    if m > width:
        return -1, yc, dy, c_lo, base, lanes, -1
    mv = min(-(-m // VECTOR_PAD) * VECTOR_PAD, nx - c_lo)
    members = 0
    first = lanes
    last = -1
    for t in range(mv):  # branch-free: vectorised
        col = c_lo + t
        dx = x0 + (col + 0.5) * cell - px
        sv, g1, ang, d2, member = sector_lane(
            dx, dy, c, s_, r2, apex2, alpha, (t < m) & in_domain[base + col]
        )
        tt = ang / d2
        r_sv[t] = sv
        r_gx[t] = 2.0 * g1 * dx + tt * dy
        r_gy[t] = 2.0 * g1 * dy - tt * dx
        r_an[t] = -ang
        r_in[t] = member
        members += member
        first = min(first, t if member else lanes)
        last = max(last, t if member else -1)
    return members, yc, dy, c_lo, base, first, last


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _sample_one_rows(
    pose: np.ndarray,
    radius: float,
    alpha: float,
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
    """`_sample_one_cells` in two passes per grid row: the branch-free `row_pass` computes
    S, its gradient and the membership test for every candidate cell of the row, then the
    members are kept: copied as whole vectors where they form one run (`copy_run`: most
    rows), else one by one. Every kept cell gets the same operations in the same order as in
    `_sample_one_cells` (no fused multiply-add: numba compiles without fastmath), so the same
    bits; needs alpha <= ALPHA_ROWS_MAX (only the unreduced form of `fast_atan` is formed) and
    cell^2 > 1e-200 (kept cells have d^2 >= cell^2, so `sector_terms`' d^2 branch is moot)."""
    px, py, th = pose[0], pose[1], pose[2]
    c, s_, e1x, e1y, e2x, e2y, r2, apex2, row_lo, row_hi = sector_frame(
        py, th, radius, alpha, y0, cell, ny
    )
    width, r_sv, r_gx, r_gy, r_an, r_in = row_lanes(radius, cell, nx)
    k = 0
    for row in range(row_lo, row_hi + 1):
        members, _, _, c_lo, base, first, last = row_pass(
            row, px, py, c, s_, e1x, e1y, e2x, e2y, r2, apex2, row_hi, alpha, x0, y0, cell, nx,
            in_domain, width, r_sv, r_gx, r_gy, r_an, r_in,
        )  # fmt: skip
        if members == 0:
            continue
        if members < 0:  # cannot happen for a sector on the grid; the exact path if it did
            return _sample_one_cells(
                pose, radius, alpha, x0, y0, cell, nx, ny, in_domain, out_idx, out_s, out_g
            )
        if k + members > out_idx.shape[0]:
            return -1  # buffer too small: the caller raises
        if last - first + 1 == members:  # one run (most rows): copied as whole vectors
            copy_run(
                out_idx, out_s, out_g, k, base + c_lo + first, r_sv, r_gx, r_gy, r_an, first,
                members, False,
            )  # fmt: skip
            k += members
            continue
        for t in range(first, last + 1):  # holes: the apex disc, cells outside D
            if not r_in[t]:
                continue
            out_idx[k] = base + c_lo + t
            out_s[k] = r_sv[t]
            out_g[0, k] = r_gx[t]
            out_g[1, k] = r_gy[t]
            out_g[2, k] = r_an[t]
            k += 1
    return k


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def copy_run(
    out_idx: np.ndarray,
    out_s: np.ndarray,
    out_g: np.ndarray,
    k: int,
    cell0: int,
    r_sv: np.ndarray,
    r_gx: np.ndarray,
    r_gy: np.ndarray,
    r_an: np.ndarray,
    first: int,
    n: int,
    seen: bool,
) -> None:
    """out_idx[k:k+n] = cells cell0.., out_s[k:k+n], out_g[:, k:k+n] = the row's values
    first..first+n-1 of `row_pass`' lanes: S, dS/dx_i, dS/dy_i, dS/dtheta_i. With `seen` (the
    occluded sampler's cells with vis_w = 1, dvis_w = 0) the gradient is formed as its member
    loop forms it, dS * 1.0 + S * 0.0 (so the same bits, -0.0 + 0.0 included) and dS/dtheta_i
    * 1.0; else the copies are plain (which the compiler turns into memcpy).
    Views indexed from 0 (no wraparound test), so each copy is vectorised; out_g planar
    (3, M), so no scatter."""
    oi = out_idx[k : k + n]
    for t in range(n):
        oi[t] = cell0 + t
    os_, rs_ = out_s[k : k + n], r_sv[first : first + n]
    for t in range(n):
        os_[t] = rs_[t]
    ox, rx = out_g[0, k : k + n], r_gx[first : first + n]
    oy, ry = out_g[1, k : k + n], r_gy[first : first + n]
    oa, ra = out_g[2, k : k + n], r_an[first : first + n]
    if seen:
        for t in range(n):
            ox[t] = rx[t] * 1.0 + rs_[t] * 0.0
        for t in range(n):
            oy[t] = ry[t] * 1.0 + rs_[t] * 0.0
        for t in range(n):
            oa[t] = ra[t] * 1.0
        return
    for t in range(n):
        ox[t] = rx[t]
    for t in range(n):
        oy[t] = ry[t]
    for t in range(n):
        oa[t] = ra[t]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _sample_one_cells(
    pose: np.ndarray,
    radius: float,
    alpha: float,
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
    """`sample_one` cell by cell (any alpha < pi/2): the exact membership test of the NumPy
    path (d^2 < R^2, d >= cell, |phi| < alpha, in D) on each candidate cell of each row."""
    px, py, th = pose[0], pose[1], pose[2]
    c, s_, e1x, e1y, e2x, e2y, r2, apex2, row_lo, row_hi = sector_frame(
        py, th, radius, alpha, y0, cell, ny
    )
    k = 0
    for row in range(row_lo, row_hi + 1):
        yc = y0 + (row + 0.5) * cell
        dy = yc - py
        c_lo, c_hi = row_columns(px, dy, r2, e1x, e1y, e2x, e2y, x0, cell, nx)
        if c_lo > c_hi:
            continue
        base = row * nx
        for col in range(c_lo, c_hi + 1):
            if not in_domain[base + col]:
                continue
            dx = x0 + (col + 0.5) * cell - px
            d2 = dx * dx + dy * dy
            if d2 >= r2 or d2 < apex2:
                continue
            bx = c * dx + s_ * dy
            if bx <= 0.0:
                continue  # |phi| >= pi/2 > alpha
            phi = fast_atan((c * dy - s_ * dx) / bx)
            if abs(phi) >= alpha:
                continue
            sv, gx, gy, ang = sector_terms(dx, dy, d2, phi, r2, alpha)
            if k >= out_idx.shape[0]:
                return -1  # buffer too small: the caller raises
            out_idx[k] = base + col
            out_s[k] = sv
            out_g[0, k] = gx
            out_g[1, k] = gy
            out_g[2, k] = -ang
            k += 1
    return k


def _sample_all(
    poses: np.ndarray,
    agents: np.ndarray,
    radius: float,
    alpha: float,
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
    """`sample_one` for each listed agent; buffers (N, M), (N, M), (N, 3, M). Compiled as
    `sample_all` (serial) and `sample_all_parallel` (over all cores, for many agents): an agent
    writes only its own rows, so the two give the same numbers (`serial_and_parallel`)."""
    for t in nb.prange(agents.shape[0]):
        i = agents[t]
        counts[i] = sample_one(
            poses[i], radius, alpha, x0, y0, cell, nx, ny, in_domain, idx[i], s[i], g[i]
        )


sample_all, sample_all_parallel = serial_and_parallel(_sample_all)


def _sample_all_each(
    poses: np.ndarray,
    agents: np.ndarray,
    radius: np.ndarray,
    alpha: np.ndarray,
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
    """`sample_all` with each agent's own sector (a mixed team, docs/mixed.md): radius, alpha
    (N,) R_i and alpha_i; buffers sized by the largest sector. Compiled as `sample_all_each`
    and `sample_all_each_parallel`, as `sample_all`."""
    for t in nb.prange(agents.shape[0]):
        i = agents[t]
        counts[i] = sample_one(
            poses[i], radius[i], alpha[i], x0, y0, cell, nx, ny, in_domain, idx[i], s[i], g[i]
        )


sample_all_each, sample_all_each_parallel = serial_and_parallel(_sample_all_each)


# ---------------------------------------------------------------------- the integrals (18)


def target_at(c_star: float | np.ndarray, j: int) -> float:
    """C* of flat cell j: the constant C*, or c_star[j] for a per-cell map (ny*nx,) (issue 13,
    `priority.py`). Compiled kernels take either; numba specialises each kernel on the type,
    so the constant case compiles to the code it had before the maps (the same numbers, bit
    for bit, and no extra load per cell)."""
    if isinstance(c_star, np.ndarray):
        return float(c_star[j])
    return float(c_star)


@overload(target_at, inline="always")
def _target_at_compiled(c_star, j):  # type: ignore[no-untyped-def]
    if isinstance(c_star, types.Array):
        return lambda c_star, j: c_star[j]
    return lambda c_star, j: c_star


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def integrals_one(
    levels: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    g: np.ndarray,
    counts: np.ndarray,
    theta: np.ndarray,
    c_star: float | np.ndarray,
    cell_area: float,
    out: np.ndarray,
    i: int,
) -> None:
    """a_i0, a_i1, a_i2 of Eq. (18) for agent i into out[i]; C* at the k-th sample is
    target_at(c_star, idx[i, k]) (idx is not read for a constant C*)."""
    ct = math.cos(theta[i])
    st = math.sin(theta[i])
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for k in range(counts[i]):
        w = target_at(c_star, idx[i, k]) - levels[i, k]
        if w <= 0.0:
            continue
        hp = 3.0 * w * w
        sv = s[i, k]
        a0 += 6.0 * w * sv * sv
        a1 += hp * (g[i, 0, k] * ct + g[i, 1, k] * st)
        a2 += hp * g[i, 2, k]
    out[i, 0] = a0 * cell_area
    out[i, 1] = a1 * cell_area
    out[i, 2] = a2 * cell_area


def _integrals_all(
    levels: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    g: np.ndarray,
    counts: np.ndarray,
    theta: np.ndarray,
    c_star: float | np.ndarray,
    cell_area: float,
    out: np.ndarray,
) -> None:
    """a_i0, a_i1, a_i2 of Eq. (18) for every agent into out (N, 3).

    levels: (N, M) the coverage level each agent is given at its sample cells (Q or Q_i).
    Compiled as `integrals_all` (serial) and `integrals_all_parallel` (one agent per task over
    all cores), as `sample_all`.
    """
    for i in nb.prange(counts.shape[0]):
        integrals_one(levels, idx, s, g, counts, theta, c_star, cell_area, out, i)


integrals_all, integrals_all_parallel = serial_and_parallel(_integrals_all)


__all__ = [
    "ALPHA_ROWS_MAX",
    "VECTOR_PAD",
    "copy_run",
    "integrals_all",
    "integrals_all_parallel",
    "integrals_one",
    "row_columns",
    "row_lanes",
    "row_pass",
    "sample_all",
    "sample_all_each",
    "sample_all_each_parallel",
    "sample_all_parallel",
    "sample_one",
    "sector_frame",
    "sector_lane",
    "sector_parts",
    "sector_terms",
    "target_at",
]
