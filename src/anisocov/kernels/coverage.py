"""Compiled (numba) footprint kernels: the same arithmetic as `coverage.sample_footprint`,
`coverage.footprint_integrals` and the simulation's deposit, batched over agents.

Only the cells of the sector are visited: for every grid row the sector (a convex set, since
2 alpha < pi) meets the row's centre line in one interval, found in closed form from the disk and
the two edge half-planes, padded by one cell on each side; each visited cell then gets the exact
membership test of the NumPy path (d^2 < R^2, d > 0, |phi| < alpha, in D), so both paths keep
the same cells and the same values. Importing this module requires numba.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, overload

# Rational approximation of atan on [0, 0.66] with Cephes' range reduction (S. L. Moshier,
# Cephes Math Library, atan.c): relative error ~2e-16 on the whole line. Inside a sector of
# half-angle alpha < pi/2 the body-frame x is positive, so phi = atan(y/x) and no quadrant logic
# is needed; this is several times cheaper than libm's atan2 and, being branch-light, keeps the
# sampling loop fast (atan2 was ~60% of it).
_AT_P = (-8.750608600031904122785e-01, -1.615753718733365076637e01, -7.500855792314704667340e01,
         -1.228866684490136173410e02, -6.485021904942025371773e01)  # fmt: skip
_AT_Q = (2.485846490142306297962e01, 1.650270098316988542046e02, 4.328810604912902668951e02,
         4.853903996359136964868e02, 1.945506571482613964425e02)  # fmt: skip
_TAN_3PI_8 = 2.41421356237309504880
_PIO2_LO = 6.123233995736765886130e-17  # pi/2 - fl(pi/2)


def _prefetch_intrinsic(write: int):  # type: ignore[no-untyped-def]
    """An intrinsic f(arr, i) that asks the CPU to bring the cache line of arr[i] (1-D,
    0 <= i < arr.size) into its caches (`llvm.prefetch`, high locality; write: 1 for a line
    that will be written, 0 for one only read). It changes no value, only when the memory is
    read: the deposits and the sampler touch Q and the domain mask in short row segments of
    sectors, each line once per pass, so without it much of their time went to waiting for
    those lines."""

    @intrinsic
    def prefetch(typingctx, arr, i):  # type: ignore[no-untyped-def]
        sig = types.void(arr, i)

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            aryty = signature.args[0]
            ary = context.make_array(aryty)(context, builder, args[0])
            ptr = cgutils.get_item_pointer(
                context, builder, aryty, ary, [args[1]], wraparound=False
            )
            i8p = ir.IntType(8).as_pointer()
            i32 = ir.IntType(32)
            fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
            fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
            builder.call(fn, [builder.bitcast(ptr, i8p), i32(write), i32(3), i32(1)])
            return context.get_dummy_value()

        return sig, codegen

    return prefetch


_prefetch = _prefetch_intrinsic(1)
_prefetch_read = _prefetch_intrinsic(0)


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _atan_core(x: float) -> float:
    """atan(x) for |x| <= 0.66 by the rational form of `fast_atan` (no reduction)."""
    z = x * x
    p = (((_AT_P[0] * z + _AT_P[1]) * z + _AT_P[2]) * z + _AT_P[3]) * z + _AT_P[4]
    q = ((((z + _AT_Q[0]) * z + _AT_Q[1]) * z + _AT_Q[2]) * z + _AT_Q[3]) * z + _AT_Q[4]
    return x * (z * p / q) + x


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def fast_atan(x: float) -> float:
    """atan(x) for finite x, to within ~2 ulp of the correctly rounded value."""
    if abs(x) <= 0.66:  # every cell of a sector with alpha <= 33 deg: no reduction, and the
        # rational form is odd in x, so no sign either (the same numbers as the path below)
        return _atan_core(x)
    sign = 1.0
    if x < 0.0:
        x = -x
        sign = -1.0
    if x > _TAN_3PI_8:
        y = 0.5 * math.pi
        f = _PIO2_LO
        x = -1.0 / x
    elif x > 0.66:
        y = 0.25 * math.pi
        f = 0.5 * _PIO2_LO
        x = (x - 1.0) / (x + 1.0)
    else:
        y = 0.0
        f = 0.0
    return sign * (y + (_atan_core(x) + f))


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sector_frame(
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
def _row_columns(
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
def _sector_terms(
    dx: float, dy: float, d2: float, phi: float, r2: float, alpha: float
) -> tuple[float, float, float, float]:
    """S of Eq. (3) at a cell inside the sector and its gradient: (S, dS/dx_i, dS/dy_i, a) with
    dS/dtheta_i = -a, from the offset (dx, dy) of the cell, d^2 and the body bearing phi; the
    one home of this arithmetic for `sample_one` and `sample_one_occluded`.

    Six divisions per cell instead of ten: reciprocals formed once and reused (equal to within a
    few ulp to the NumPy path's quotients)."""
    i1 = 1.0 / (r2 - d2)
    i2 = 1.0 / (alpha - phi)
    i3 = 1.0 / (alpha + phi)
    sv = 1.0 / (i1 + i2 + i3)
    f1 = sv * i1
    f2 = sv * i2
    f3 = sv * i3
    g1 = f1 * f1
    ang = f3 * f3 - f2 * f2
    if d2 > 1e-200:
        t = ang / d2
        return sv, 2.0 * g1 * dx + t * dy, 2.0 * g1 * dy - t * dx, ang
    # ang / d^2 would overflow where dy / d^2 does not
    return sv, 2.0 * g1 * dx + ang * (dy / d2), 2.0 * g1 * dy - ang * (dx / d2), ang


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
    """`_sample_one_cells` in two passes per grid row: a branch-free pass computes S, its
    gradient and the membership test for every candidate cell of the row (a loop the compiler
    vectorises: most of the cost of sampling is its seven divisions per cell), then the members
    are kept: copied as whole vectors where they form one run (`_copy_run`: most rows), else
    one by one. Every kept cell gets the same operations in the same order as in
    `_sample_one_cells` (no fused multiply-add: numba compiles without fastmath), so the same
    bits; needs alpha <= ALPHA_ROWS_MAX (only the unreduced form of `fast_atan` is formed) and
    cell^2 > 1e-200 (kept cells have d^2 >= cell^2, so `_sector_terms`' d^2 branch is moot)."""
    px, py, th = pose[0], pose[1], pose[2]
    c, s_, e1x, e1y, e2x, e2y, r2, apex2, row_lo, row_hi = _sector_frame(
        py, th, radius, alpha, y0, cell, ny
    )
    width = min(nx, math.ceil(2.0 * radius / cell) + 8)
    lanes = width + VECTOR_PAD  # room for a row padded to whole vectors
    r_sv = np.empty(lanes)
    r_gx = np.empty(lanes)
    r_gy = np.empty(lanes)
    r_an = np.empty(lanes)
    r_in = np.empty(lanes, dtype=np.bool_)
    k = 0
    for row in range(row_lo, row_hi + 1):
        yc = y0 + (row + 0.5) * cell
        dy = yc - py
        c_lo, c_hi = _row_columns(px, dy, r2, e1x, e1y, e2x, e2y, x0, cell, nx)
        if c_lo > c_hi:
            continue
        base = row * nx
        if row + 2 <= row_hi:  # the domain flags of two rows on, before they are read
            _prefetch_read(in_domain, base + 2 * nx + c_lo)
            _prefetch_read(in_domain, base + 2 * nx + c_hi)
        m = c_hi - c_lo + 1
        if m > width:  # cannot happen for a sector on the grid; the exact path if it did
            return _sample_one_cells(
                pose, radius, alpha, x0, y0, cell, nx, ny, in_domain, out_idx, out_s, out_g
            )
        # whole vectors: the lanes past m (cells of the row beyond c_hi, in the grid, never
        # kept) take the place of a scalar remainder loop of up to VECTOR_PAD - 1 cells
        mv = min(-(-m // VECTOR_PAD) * VECTOR_PAD, nx - c_lo)
        members = 0  # how many, the first and the last (one run when last - first + 1 = members)
        first = lanes
        last = -1
        for t in range(mv):  # branch-free: vectorised
            col = c_lo + t
            dx = x0 + (col + 0.5) * cell - px
            d2 = dx * dx + dy * dy
            bx = c * dx + s_ * dy
            x = (c * dy - s_ * dx) / bx
            phi = _atan_core(x)
            i1 = 1.0 / (r2 - d2)
            i2 = 1.0 / (alpha - phi)
            i3 = 1.0 / (alpha + phi)
            sv = 1.0 / (i1 + i2 + i3)
            f1 = sv * i1
            f2 = sv * i2
            f3 = sv * i3
            g1 = f1 * f1
            ang = f3 * f3 - f2 * f2
            tt = ang / d2
            r_sv[t] = sv
            r_gx[t] = 2.0 * g1 * dx + tt * dy
            r_gy[t] = 2.0 * g1 * dy - tt * dx
            r_an[t] = -ang
            member = (
                (t < m)
                & in_domain[base + col]
                & (d2 < r2)
                & (d2 >= apex2)
                & (bx > 0.0)
                & (abs(x) <= 0.66)
                & (abs(phi) < alpha)
            )
            r_in[t] = member
            members += member
            first = min(first, t if member else lanes)
            last = max(last, t if member else -1)
        if members == 0:
            continue
        if k + members > out_idx.shape[0]:
            return -1  # buffer too small: the caller raises
        if last - first + 1 == members:  # one run (most rows): copied as whole vectors
            _copy_run(
                out_idx, out_s, out_g, k, base + c_lo + first, r_sv, r_gx, r_gy, r_an, first,
                members,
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
def _copy_run(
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
) -> None:
    """out_idx[k:k+n] = cells cell0.., out_s[k:k+n], out_g[:, k:k+n] = the row's values
    first..first+n-1: views indexed from 0 (no wraparound test), so each copy is vectorised;
    out_g planar (3, M), so no scatter."""
    oi = out_idx[k : k + n]
    for t in range(n):
        oi[t] = cell0 + t
    os_, rs_ = out_s[k : k + n], r_sv[first : first + n]
    for t in range(n):
        os_[t] = rs_[t]
    ox, rx = out_g[0, k : k + n], r_gx[first : first + n]
    for t in range(n):
        ox[t] = rx[t]
    oy, ry = out_g[1, k : k + n], r_gy[first : first + n]
    for t in range(n):
        oy[t] = ry[t]
    oa, ra = out_g[2, k : k + n], r_an[first : first + n]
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
    c, s_, e1x, e1y, e2x, e2y, r2, apex2, row_lo, row_hi = _sector_frame(
        py, th, radius, alpha, y0, cell, ny
    )
    k = 0
    for row in range(row_lo, row_hi + 1):
        yc = y0 + (row + 0.5) * cell
        dy = yc - py
        c_lo, c_hi = _row_columns(px, dy, r2, e1x, e1y, e2x, e2y, x0, cell, nx)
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
            sv, gx, gy, ang = _sector_terms(dx, dy, d2, phi, r2, alpha)
            if k >= out_idx.shape[0]:
                return -1  # buffer too small: the caller raises
            out_idx[k] = base + col
            out_s[k] = sv
            out_g[0, k] = gx
            out_g[1, k] = gy
            out_g[2, k] = -ang
            k += 1
    return k


@nb.njit(cache=True, nogil=True, error_model="numpy")
def sample_all(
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
    """`sample_one` for each listed agent, serially; buffers (N, M), (N, M), (N, 3, M)."""
    for t in range(agents.shape[0]):
        i = agents[t]
        counts[i] = sample_one(
            poses[i], radius, alpha, x0, y0, cell, nx, ny, in_domain, idx[i], s[i], g[i]
        )


@nb.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def sample_all_parallel(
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
    """The same over all cores (many agents). A separate function, not a second compilation
    of the serial one: numba's on-disk cache is keyed by function, so the two must not share."""
    for t in nb.prange(agents.shape[0]):
        i = agents[t]
        counts[i] = sample_one(
            poses[i], radius, alpha, x0, y0, cell, nx, ny, in_domain, idx[i], s[i], g[i]
        )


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


# ------------------------------------------------------------ mixed teams (docs/mixed.md)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def sample_all_each(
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
    """`sample_all` with each agent's own sector: radius, alpha (N,) R_i and alpha_i (a mixed
    team); buffers sized by the largest sector."""
    for t in range(agents.shape[0]):
        i = agents[t]
        counts[i] = sample_one(
            poses[i], radius[i], alpha[i], x0, y0, cell, nx, ny, in_domain, idx[i], s[i], g[i]
        )


@nb.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def sample_all_each_parallel(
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
    """`sample_all_each` over all cores (a separate function for numba's cache, as
    `sample_all_parallel`)."""
    for t in nb.prange(agents.shape[0]):
        i = agents[t]
        counts[i] = sample_one(
            poses[i], radius[i], alpha[i], x0, y0, cell, nx, ny, in_domain, idx[i], s[i], g[i]
        )


# ------------------------------------------------------------------------ occluded sampling
# The occluded twin of `sample_one`: the same cells and S, times the visibility kernel of
# `occlusion.visibility` (docs/occlusion.md), computed here per cell. `sample_one` itself is
# untouched, so runs without occluders take exactly the path (and the numbers) they always had.


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _sector_box(
    px: float, py: float, th: float, radius: float, alpha: float
) -> tuple[float, float, float, float]:
    """(xmin, ymin, xmax, ymax) of the sector: `occlusion.sector_box`."""
    xa = px + radius * math.cos(th - alpha)
    xb = px + radius * math.cos(th + alpha)
    ya = py + radius * math.sin(th - alpha)
    yb = py + radius * math.sin(th + alpha)
    x0 = min(px, min(xa, xb))
    x1 = max(px, max(xa, xb))
    y0 = min(py, min(ya, yb))
    y1 = max(py, max(ya, yb))
    for k in range(4):
        ext = k * 0.5 * math.pi
        diff = ext - th
        diff -= 2.0 * math.pi * math.floor(diff / (2.0 * math.pi) + 0.5)
        if abs(diff) < alpha:
            ex = px + radius * math.cos(ext)
            ey = py + radius * math.sin(ext)
            x0 = min(x0, ex)
            x1 = max(x1, ex)
            y0 = min(y0, ey)
            y1 = max(y1, ey)
    return x0, y0, x1, y1


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _select_occluders(
    px: float,
    py: float,
    box: tuple[float, float, float, float],
    radius: float,
    w: float,
    circles: np.ndarray,
    segs: np.ndarray,
    verts: np.ndarray,
    nbrs: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The occluders that can reach the sector (`occlusion.hidden`, `occlusion.silhouettes`):
    circles (kc, 3) and segments (ks, 4) whose box meets the sector's, and silhouette points
    (kv, 7) [ux, uy, r_v, gpsi_x, gpsi_y, gr_x, gr_y] whose penumbra can reach it."""
    x0, y0, x1, y1 = box
    kc = 0
    csel = np.empty((circles.shape[0], 3))
    for j in range(circles.shape[0]):
        cx, cy, rho = circles[j, 0], circles[j, 1], circles[j, 2]
        if cx + rho < x0 or cx - rho > x1 or cy + rho < y0 or cy - rho > y1:
            continue
        csel[kc, 0] = cx
        csel[kc, 1] = cy
        csel[kc, 2] = rho
        kc += 1
    ks = 0
    ssel = np.empty((segs.shape[0], 4))
    for j in range(segs.shape[0]):
        ax, ay, bx, by = segs[j, 0], segs[j, 1], segs[j, 2], segs[j, 3]
        if max(ax, bx) < x0 or min(ax, bx) > x1 or max(ay, by) < y0 or min(ay, by) > y1:
            continue
        for m in range(4):
            ssel[ks, m] = segs[j, m]
        ks += 1
    kv = 0
    vsel = np.empty((2 * circles.shape[0] + verts.shape[0], 7))
    if w > 0.0:
        mg = 2.0 * w
        for j in range(circles.shape[0]):
            cx, cy, rho = circles[j, 0], circles[j, 1], circles[j, 2]
            dx = cx - px
            dy = cy - py
            d2 = dx * dx + dy * dy
            if d2 <= rho * rho:
                continue
            d = math.sqrt(d2)
            rv = math.sqrt(d2 - rho * rho)
            ux0 = dx / d
            uy0 = dy / d
            cb = rv / d
            sb = rho / d
            for sgn in (1.0, -1.0):
                ux = ux0 * cb - sgn * uy0 * sb
                uy = sgn * ux0 * sb + uy0 * cb
                vx = px + rv * ux
                vy = py + rv * uy
                if not (rv < radius + w and vx > x0 - mg and vx < x1 + mg):
                    continue
                if not (vy > y0 - mg and vy < y1 + mg):
                    continue
                vsel[kv, 0] = ux
                vsel[kv, 1] = uy
                vsel[kv, 2] = rv
                vsel[kv, 3] = uy0 / d + sgn * rho / (d * rv) * ux0
                vsel[kv, 4] = -ux0 / d + sgn * rho / (d * rv) * uy0
                vsel[kv, 5] = -(d / rv) * ux0
                vsel[kv, 6] = -(d / rv) * uy0
                kv += 1
        for j in range(verts.shape[0]):
            vx, vy = verts[j, 0], verts[j, 1]
            ex = vx - px
            ey = vy - py
            s1 = ex * (nbrs[j, 1] - vy) - ey * (nbrs[j, 0] - vx)
            s2 = ex * (nbrs[j, 3] - vy) - ey * (nbrs[j, 2] - vx)
            if not s1 * s2 > 0.0:
                continue
            r = math.sqrt(ex * ex + ey * ey)
            if not (r < radius + w and vx > x0 - mg and vx < x1 + mg):
                continue
            if not (vy > y0 - mg and vy < y1 + mg):
                continue
            ux = ex / r
            uy = ey / r
            vsel[kv, 0] = ux
            vsel[kv, 1] = uy
            vsel[kv, 2] = r
            vsel[kv, 3] = uy / r
            vsel[kv, 4] = -ux / r
            vsel[kv, 5] = -ux
            vsel[kv, 6] = -uy
            kv += 1
    return csel[:kc], ssel[:ks], vsel[:kv]


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _smoothstep(x: float) -> tuple[float, float]:
    """S(x) = 3x^2 - 2x^3 clamped to [0, 1] and S'(x)."""
    xc = min(1.0, max(0.0, x))
    return xc * xc * (3.0 - 2.0 * xc), 6.0 * xc * (1.0 - xc)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _cell_visibility(
    px: float,
    py: float,
    xc: float,
    yc: float,
    ex: float,
    ey: float,
    csel: np.ndarray,
    ssel: np.ndarray,
    vsel: np.ndarray,
    w: float,
) -> tuple[float, float, float]:
    """(vis, dvis/dx_i, dvis/dy_i) of the cell centre (xc, yc) at offset (ex, ey) from
    q = (px, py)."""
    ee = ex * ex + ey * ey
    for j in range(csel.shape[0]):
        # the segment meets the disc: q is in it, or the line passes within rho of the centre,
        # ahead of q, and the foot lies on the segment or p itself is in the disc
        dx = csel[j, 0] - px
        dy = csel[j, 1] - py
        rho2 = csel[j, 2] * csel[j, 2]
        if dx * dx + dy * dy <= rho2:
            return 0.0, 0.0, 0.0
        dot = dx * ex + dy * ey
        if dot <= 0.0:
            continue
        cr = dx * ey - dy * ex
        if cr * cr > rho2 * ee:
            continue
        if dot <= ee:
            return 0.0, 0.0, 0.0
        fx = ex - dx
        fy = ey - dy
        if fx * fx + fy * fy < rho2:  # p on the circle itself is seen from the front
            return 0.0, 0.0, 0.0
    qx1 = xc
    qy1 = yc
    for j in range(ssel.shape[0]):
        ax, ay, bx, by = ssel[j, 0], ssel[j, 1], ssel[j, 2], ssel[j, 3]
        sx = bx - ax
        sy = by - ay
        d1 = sx * (py - ay) - sy * (px - ax)
        d2 = sx * (qy1 - ay) - sy * (qx1 - ax)
        d3 = ex * (ay - py) - ey * (ax - px)
        d4 = ex * (by - py) - ey * (bx - px)
        # blocked when agent and cell lie strictly on opposite sides of the edge's line: a
        # cell whose centre lies on an obstacle's face (a grid-aligned rack) stays visible
        if d1 * d2 < 0.0 and d3 * d4 <= 0.0:
            return 0.0, 0.0, 0.0
    prod = 1.0
    relx = 0.0
    rely = 0.0
    for j in range(vsel.shape[0]):
        ux, uy, rv = vsel[j, 0], vsel[j, 1], vsel[j, 2]
        t = ex * ux + ey * uy
        c = ex * uy - ey * ux
        ell = abs(c)
        if not (ell < w and t > rv - w):
            continue
        gpx, gpy, grx, gry = vsel[j, 3], vsel[j, 4], vsel[j, 5], vsel[j, 6]
        a, da = _smoothstep(ell / w)
        b, db = _smoothstep((rv - t) / w)
        f = a + b * (1.0 - a)
        sg = 1.0 if c > 0.0 else (-1.0 if c < 0.0 else 0.0)
        dax = da / w * sg * (-uy + t * gpx)
        day = da / w * sg * (ux + t * gpy)
        dbx = db / w * (grx + ux + c * gpx)
        dby = db / w * (gry + uy + c * gpy)
        dfx = dax * (1.0 - b) + dbx * (1.0 - a)
        dfy = day * (1.0 - b) + dby * (1.0 - a)
        prod *= f
        if f > 0.0:
            relx += dfx / f
            rely += dfy / f
    return prod, relx * prod, rely * prod


@nb.njit(cache=True, nogil=True, error_model="numpy")
def sample_one_occluded(
    pose: np.ndarray,
    radius: float,
    alpha: float,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    ny: int,
    in_domain: np.ndarray,
    circles: np.ndarray,
    segs: np.ndarray,
    verts: np.ndarray,
    nbrs: np.ndarray,
    softness: float,
    out_idx: np.ndarray,
    out_s: np.ndarray,
    out_g: np.ndarray,
) -> int:
    """`sample_one` with occlusion: S^vis = S vis and its gradient vis dS/dq + S dvis/dq on
    the cells of D n SF_i whose sight segment misses every occluder (vis > 0); the compiled
    twin of `coverage.sample_footprint(..., occlusion)`. circles (K, 3), segs (E, 4), verts
    (V, 2), nbrs (V, 4): `occlusion.Occluders`; softness: w [m] (0: hard visibility)."""
    px, py, th = pose[0], pose[1], pose[2]
    csel, ssel, vsel = _select_occluders(
        px, py, _sector_box(px, py, th, radius, alpha), radius, softness, circles, segs,
        verts, nbrs,
    )  # fmt: skip
    c, s_, e1x, e1y, e2x, e2y, r2, apex2, row_lo, row_hi = _sector_frame(
        py, th, radius, alpha, y0, cell, ny
    )
    k = 0
    for row in range(row_lo, row_hi + 1):
        yc = y0 + (row + 0.5) * cell
        dy = yc - py
        c_lo, c_hi = _row_columns(px, dy, r2, e1x, e1y, e2x, e2y, x0, cell, nx)
        if c_lo > c_hi:
            continue
        base = row * nx
        for col in range(c_lo, c_hi + 1):
            if not in_domain[base + col]:
                continue
            xc = x0 + (col + 0.5) * cell
            dx = xc - px
            d2 = dx * dx + dy * dy
            if d2 >= r2 or d2 < apex2:
                continue
            bx = c * dx + s_ * dy
            if bx <= 0.0:
                continue
            phi = fast_atan((c * dy - s_ * dx) / bx)
            if abs(phi) >= alpha:
                continue
            vis, vgx, vgy = _cell_visibility(px, py, xc, yc, dx, dy, csel, ssel, vsel, softness)
            if vis <= 0.0:
                continue
            sv, gx, gy, ang = _sector_terms(dx, dy, d2, phi, r2, alpha)
            if k >= out_idx.shape[0]:
                return -1
            out_idx[k] = base + col
            out_s[k] = sv * vis
            out_g[0, k] = gx * vis + sv * vgx
            out_g[1, k] = gy * vis + sv * vgy
            out_g[2, k] = -ang * vis
            k += 1
    return k


@nb.njit(cache=True, nogil=True, error_model="numpy")
def sample_all_occluded(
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
    circles: np.ndarray,
    segs: np.ndarray,
    verts: np.ndarray,
    nbrs: np.ndarray,
    softness: float,
    idx: np.ndarray,
    s: np.ndarray,
    g: np.ndarray,
    counts: np.ndarray,
) -> None:
    """`sample_one_occluded` for each listed agent, serially (`sample_all_each`'s twin):
    radius, alpha (N,) each agent's R_i, alpha_i (all equal for a uniform team)."""
    for t in range(agents.shape[0]):
        i = agents[t]
        counts[i] = sample_one_occluded(
            poses[i], radius[i], alpha[i], x0, y0, cell, nx, ny, in_domain, circles, segs,
            verts, nbrs, softness, idx[i], s[i], g[i],
        )  # fmt: skip


@nb.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def sample_all_occluded_parallel(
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
    circles: np.ndarray,
    segs: np.ndarray,
    verts: np.ndarray,
    nbrs: np.ndarray,
    softness: float,
    idx: np.ndarray,
    s: np.ndarray,
    g: np.ndarray,
    counts: np.ndarray,
) -> None:
    """The same over all cores (`sample_all_parallel`'s twin)."""
    for t in nb.prange(agents.shape[0]):
        i = agents[t]
        counts[i] = sample_one_occluded(
            poses[i], radius[i], alpha[i], x0, y0, cell, nx, ny, in_domain, circles, segs,
            verts, nbrs, softness, idx[i], s[i], g[i],
        )  # fmt: skip


# ------------------------------------------------------------------ neighbour search (grid)
# `neighbours.close_pairs` and `neighbours.nearest_distance` for large teams, compiled (here,
# not in `guard_kernel`, whose `guard_tree` asks `neighbours`: no import circle): the
# points are binned on a square grid (counting sort) and each bin is compared with itself and
# four of its eight neighbours (each pair of bins once). Pair for pair the same test as the
# k-d tree's query (d^2 = dx^2 + dy^2 against r^2, d <= r), the same output (pairs i < j,
# sorted), and for the nearest distance the same sqrt of the same smallest d^2.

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


@nb.njit(cache=True, nogil=True, error_model="numpy")
def grid_close_pairs(pos: np.ndarray, radius: float) -> tuple[np.ndarray, bool]:
    """((P, 2) pairs i < j with dx^2 + dy^2 <= radius^2, sorted by (i, j); True), or an empty
    array and False when the points spread over too many bins of side `radius`. pos (N, 2)
    finite, N >= 2, radius > 0."""
    n = pos.shape[0]
    order, start, nbx, nby = _bins(pos, radius, 16 * n + 1024)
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


# ------------------------------------------------------------------------------ deposit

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
                _prefetch(q, jj)
            _prefetch(q, ja + rn[r + 2] - 1)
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
def _run_scratch(cells: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(rk, rj, rn, term) for the runs of up to `cells` samples (each run has a sample)."""
    size = max(cells, 1)
    return (
        np.empty(size, dtype=np.int64), np.empty(size, dtype=np.int64),
        np.empty(size, dtype=np.int64), np.empty(size),
    )  # fmt: skip


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _deposit_span(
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
    the buffers of `_run_scratch(k1 - k0)` or larger (callers that deposit many spans allocate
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
    scratch = _run_scratch(idx.shape[1])
    for i in range(counts.shape[0]):
        d_e, d_n = _deposit_span(q, idx[i], s[i], 0, counts[i], weight, c_star, scratch)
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
    """`_deposit_span` of every agent, in index order, restricted to the cells in [lo, hi)."""
    de = 0.0
    dn = 0
    scratch = _run_scratch(idx.shape[1])
    for i in range(counts.shape[0]):
        k0, k1 = _band_span(idx, counts, i, lo, hi)
        d_e, d_n = _deposit_span(q, idx[i], s[i], k0, k1, weight, c_star, scratch)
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
    rk, rj, rn, term = _run_scratch(cells)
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


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _integrals_one(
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


@nb.njit(cache=True, nogil=True, error_model="numpy")
def integrals_all(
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
    """
    for i in range(counts.shape[0]):
        _integrals_one(levels, idx, s, g, counts, theta, c_star, cell_area, out, i)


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
    same arithmetic per agent, so the same numbers)."""
    for i in nb.prange(counts.shape[0]):
        for k in range(counts[i]):
            levels[i, k] = q[idx[i, k]]
        _integrals_one(levels, idx, s, g, counts, theta, c_star, cell_area, out, i)


@nb.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def integrals_all_parallel(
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
    """`integrals_all`, one agent per task over all cores."""
    for i in nb.prange(counts.shape[0]):
        _integrals_one(levels, idx, s, g, counts, theta, c_star, cell_area, out, i)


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
