"""Compiled (numba) twin of `model.occlusion`: the occluded footprint sampler.

`sample_one_occluded` is `kernels.coverage.sample_one` with occlusion: the seen cells (hard
visibility) with their S, and the gradient of S times the smoothed kernel of
`occlusion.visibility` (the law's model, docs/occlusion.md), computed here per cell; the
compiled twin of `coverage.sample_footprint(..., occlusion)`. `sample_one` itself is
untouched, so runs without occluders take exactly the path (and the numbers) they always had.
Importing this module requires numba.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .coverage import (
    ALPHA_ROWS_MAX,
    copy_run,
    row_columns,
    row_lanes,
    row_pass,
    sector_frame,
    sector_terms,
)
from .fastmath import fast_atan, serial_and_parallel
from .sensing_disc import disc_terms, disc_window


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
    return (
        _boxed_circles(box, circles),
        _boxed_segments(box, segs),
        _silhouettes(px, py, box, radius, w, circles, verts, nbrs),
    )


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _boxed_circles(box: tuple[float, float, float, float], circles: np.ndarray) -> np.ndarray:
    """The circles (kc, 3) whose bounding box meets the sector's `box`."""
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
    return csel[:kc]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _boxed_segments(box: tuple[float, float, float, float], segs: np.ndarray) -> np.ndarray:
    """The segments (ks, 4) whose bounding box meets the sector's `box`."""
    x0, y0, x1, y1 = box
    ks = 0
    ssel = np.empty((segs.shape[0], 4))
    for j in range(segs.shape[0]):
        ax, ay, bx, by = segs[j, 0], segs[j, 1], segs[j, 2], segs[j, 3]
        if max(ax, bx) < x0 or min(ax, bx) > x1 or max(ay, by) < y0 or min(ay, by) > y1:
            continue
        for m in range(4):
            ssel[ks, m] = segs[j, m]
        ks += 1
    return ssel[:ks]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _silhouettes(
    px: float,
    py: float,
    box: tuple[float, float, float, float],
    radius: float,
    w: float,
    circles: np.ndarray,
    verts: np.ndarray,
    nbrs: np.ndarray,
) -> np.ndarray:
    """The silhouette points (kv, 7) [ux, uy, r_v, gpsi_x, gpsi_y, gr_x, gr_y] seen from
    q = (px, py) whose penumbra of width w can reach the sector's `box`: the two tangent points
    of each circle q is outside, and the polygon vertices whose neighbours lie on one side of
    the sight line (`occlusion.silhouettes`); none for w = 0 (hard visibility)."""
    x0, y0, x1, y1 = box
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
    return vsel[:kv]


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _smoothstep(x: float) -> tuple[float, float]:
    """S(x) = 3x^2 - 2x^3 clamped to [0, 1] and S'(x)."""
    xc = min(1.0, max(0.0, x))
    return xc * xc * (3.0 - 2.0 * xc), 6.0 * xc * (1.0 - xc)


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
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
) -> tuple[bool, float, float, float]:
    """(seen, vis_w, dvis_w/dx_i, dvis_w/dy_i) of the cell centre (xc, yc) at offset (ex, ey)
    from q = (px, py): the hard indicator (`occlusion.hidden`'s negation) and the smoothed
    kernel with its gradient (`occlusion.visibility`; 0 where not seen)."""
    ee = ex * ex + ey * ey
    for j in range(csel.shape[0]):
        # the segment meets the disc: q is in it, or the line passes within rho of the centre,
        # ahead of q, and the foot lies on the segment or p itself is in the disc
        dx = csel[j, 0] - px
        dy = csel[j, 1] - py
        rho2 = csel[j, 2] * csel[j, 2]
        if dx * dx + dy * dy <= rho2:
            return False, 0.0, 0.0, 0.0
        dot = dx * ex + dy * ey
        if dot <= 0.0:
            continue
        cr = dx * ey - dy * ex
        if cr * cr > rho2 * ee:
            continue
        if dot <= ee:
            return False, 0.0, 0.0, 0.0
        fx = ex - dx
        fy = ey - dy
        if fx * fx + fy * fy < rho2:  # p on the circle itself is seen from the front
            return False, 0.0, 0.0, 0.0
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
            return False, 0.0, 0.0, 0.0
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
    return True, prod, relx * prod, rely * prod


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
    """`sample_one` with occlusion: on the cells of D n SF_i whose sight segment misses every
    occluder (hard visibility), S itself (the deposit) and the law's gradient of S vis_w,
    vis_w dS/dq + S dvis_w/dq; the compiled twin of `coverage.sample_footprint(...,
    occlusion)`. circles (K, 3), segs (E, 4), verts (V, 2), nbrs (V, 4): `occlusion.
    Occluders`; softness: w [m] of the law's kernel (0: the hard gradient).

    alpha <= ALPHA_ROWS_MAX (the paper's 30 deg): `_sample_one_occluded_rows`, else
    `_sample_one_occluded_cells`; the two give the same cells and the same numbers, bit for
    bit (tests/test_occlusion.py), as `coverage.sample_one`'s two paths."""
    if alpha <= ALPHA_ROWS_MAX and cell * cell > 1e-200:
        return _sample_one_occluded_rows(
            pose, radius, alpha, x0, y0, cell, nx, ny, in_domain, circles, segs, verts, nbrs,
            softness, out_idx, out_s, out_g,
        )  # fmt: skip
    return _sample_one_occluded_cells(
        pose, radius, alpha, x0, y0, cell, nx, ny, in_domain, circles, segs, verts, nbrs,
        softness, out_idx, out_s, out_g,
    )  # fmt: skip


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _sample_one_occluded_rows(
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
    """`_sample_one_occluded_cells` in two passes per grid row (issue 26), as
    `coverage._sample_one_rows` does without occlusion and with its pass: `coverage.row_pass`,
    branch-free and vectorised, computes S, its gradient and the membership test (D n SF_i,
    the apex disc) for every candidate cell of the row; then each member's visibility
    (`_cell_visibility`, the part with early exits) and, where seen, its outputs (one run with
    nothing occluding: `coverage.copy_run`). Every kept cell gets the same operations in the
    same order as in `_sample_one_occluded_cells` (no fused multiply-add),
    so the same bits; needs alpha <= ALPHA_ROWS_MAX (only the unreduced form of `fast_atan`
    is formed) and cell^2 > 1e-200 (kept cells have d^2 >= cell^2, so `sector_terms`' d^2
    branch is moot)."""
    px, py, th = pose[0], pose[1], pose[2]
    csel, ssel, vsel = _select_occluders(
        px, py, _sector_box(px, py, th, radius, alpha), radius, softness, circles, segs,
        verts, nbrs,
    )  # fmt: skip
    c, s_, e1x, e1y, e2x, e2y, r2, apex2, row_lo, row_hi = sector_frame(
        py, th, radius, alpha, y0, cell, ny
    )
    # no occluder reaches the sector: every member is seen with vis_w = 1 and a zero
    # gradient of it (`_cell_visibility` over empty lists), so its outputs are formed in vectors
    clear = csel.shape[0] == 0 and ssel.shape[0] == 0 and vsel.shape[0] == 0
    width, r_sv, r_gx, r_gy, r_an, r_in = row_lanes(radius, cell, nx)
    k = 0
    for row in range(row_lo, row_hi + 1):
        members, yc, dy, c_lo, base, first, last = row_pass(
            row, px, py, c, s_, e1x, e1y, e2x, e2y, r2, apex2, row_hi, alpha, x0, y0, cell, nx,
            in_domain, width, r_sv, r_gx, r_gy, r_an, r_in,
        )  # fmt: skip
        if members == 0:
            continue
        if members < 0:  # cannot happen for a sector on the grid; the exact path if it did
            return _sample_one_occluded_cells(
                pose, radius, alpha, x0, y0, cell, nx, ny, in_domain, circles, segs, verts,
                nbrs, softness, out_idx, out_s, out_g,
            )  # fmt: skip
        if clear and last - first + 1 == members:  # nothing occludes and one run: vectors
            if k + members > out_idx.shape[0]:
                return -1  # every member is seen: the cell path fails at the same cell
            copy_run(
                out_idx, out_s, out_g, k, base + c_lo + first, r_sv, r_gx, r_gy, r_an, first,
                members, True,
            )  # fmt: skip
            k += members
            continue
        for t in range(first, last + 1):
            if not r_in[t]:
                continue
            xc = x0 + (c_lo + t + 0.5) * cell
            seen, vis, vgx, vgy = _cell_visibility(
                px, py, xc, yc, xc - px, dy, csel, ssel, vsel, softness
            )
            if not seen:
                continue
            if k >= out_idx.shape[0]:
                return -1
            sv = r_sv[t]
            out_idx[k] = base + c_lo + t
            out_s[k] = sv  # the hard truth: a seen cell receives its S
            out_g[0, k] = r_gx[t] * vis + sv * vgx
            out_g[1, k] = r_gy[t] * vis + sv * vgy
            out_g[2, k] = r_an[t] * vis  # (-a) vis, as the cell path forms it
            k += 1
    return k


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _sample_one_occluded_cells(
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
    """`sample_one_occluded` cell by cell (any alpha < pi/2): the exact membership test of
    the NumPy path on each candidate cell of each row, then its visibility."""
    px, py, th = pose[0], pose[1], pose[2]
    csel, ssel, vsel = _select_occluders(
        px, py, _sector_box(px, py, th, radius, alpha), radius, softness, circles, segs,
        verts, nbrs,
    )  # fmt: skip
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
            seen, vis, vgx, vgy = _cell_visibility(
                px, py, xc, yc, dx, dy, csel, ssel, vsel, softness
            )
            if not seen:
                continue
            sv, gx, gy, ang = sector_terms(dx, dy, d2, phi, r2, alpha)
            if k >= out_idx.shape[0]:
                return -1
            out_idx[k] = base + col
            out_s[k] = sv  # the hard truth: a seen cell receives its S
            out_g[0, k] = gx * vis + sv * vgx
            out_g[1, k] = gy * vis + sv * vgy
            out_g[2, k] = -ang * vis
            k += 1
    return k


def _sample_all_occluded(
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
    """`sample_one_occluded` for each listed agent (`coverage.sample_all_each`'s twin): radius,
    alpha (N,) each agent's R_i, alpha_i (all equal for a uniform team). Compiled as
    `sample_all_occluded` (serial) and `sample_all_occluded_parallel` (over all cores), as
    `coverage.sample_all`."""
    for t in nb.prange(agents.shape[0]):
        i = agents[t]
        counts[i] = sample_one_occluded(
            poses[i], radius[i], alpha[i], x0, y0, cell, nx, ny, in_domain, circles, segs,
            verts, nbrs, softness, idx[i], s[i], g[i],
        )  # fmt: skip


sample_all_occluded, sample_all_occluded_parallel = serial_and_parallel(_sample_all_occluded)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def sample_one_disc_occluded(
    pose: np.ndarray,
    radius: float,
    peak: float,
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
    """`sensing_disc.sample_one_disc` with occlusion, the disc's twin of
    `sample_one_occluded`: on the seen cells (hard visibility) S itself, and the law's
    gradient of S vis_w (`coverage.sample_footprint(grid, pose, disc, occlusion)`)."""
    px, py = pose[0], pose[1]
    box = (px - radius, py - radius, px + radius, py + radius)  # `occlusion.sector_box`
    csel, ssel, vsel = _select_occluders(px, py, box, radius, softness, circles, segs, verts, nbrs)
    r0, r1, c0, c1 = disc_window(px, py, radius, x0, y0, cell, nx, ny)
    r2 = radius * radius
    k = peak / (r2 * r2)
    n = 0
    for row in range(r0, r1):
        yc = y0 + (row + 0.5) * cell
        dy = yc - py
        base = row * nx
        for col in range(c0, c1):
            xc = x0 + (col + 0.5) * cell
            dx = xc - px
            w, s, gx, gy = disc_terms(dx, dy, r2, k)
            if not w > 0.0 or not in_domain[base + col]:
                continue
            seen, vis, vgx, vgy = _cell_visibility(
                px, py, xc, yc, dx, dy, csel, ssel, vsel, softness
            )
            if not seen:
                continue
            if n >= out_idx.shape[0]:
                return -1
            out_idx[n] = base + col
            out_s[n] = s  # the hard truth: a seen cell receives its S
            out_g[0, n] = gx * vis + s * vgx
            out_g[1, n] = gy * vis + s * vgy
            out_g[2, n] = 0.0
            n += 1
    return n


def _sample_all_disc_occluded(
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
    """`sample_one_disc_occluded` for each listed agent; compiled as
    `sample_all_disc_occluded` (serial) and `sample_all_disc_occluded_parallel`."""
    for t in nb.prange(agents.shape[0]):
        i = agents[t]
        counts[i] = sample_one_disc_occluded(
            poses[i], radius, peak, x0, y0, cell, nx, ny, in_domain, circles, segs, verts,
            nbrs, softness, idx[i], s[i], g[i],
        )  # fmt: skip


sample_all_disc_occluded, sample_all_disc_occluded_parallel = serial_and_parallel(
    _sample_all_disc_occluded
)


__all__ = [
    "sample_all_disc_occluded", "sample_all_disc_occluded_parallel", "sample_all_occluded",
    "sample_all_occluded_parallel", "sample_one_disc_occluded", "sample_one_occluded",
]  # fmt: skip
