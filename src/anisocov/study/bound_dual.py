"""The weighted (LP-dual) coverage-time bound: cells near walls cost more (issue 26, item 7).

docs/bound.md, "The weighted bound (B4)". Any cell weights w_c >= 0 on the cells of D with

    g(q) = sum_c w_c a S(q, c) <= rho     for every pose q of the plane, every heading   (P)

give, for N agents with the sector of Eq. (3) on the grid (a = cell area, S the simulator's
cell value of `coverage.sample_footprint`, apex disc included),

    T(f) >= (sum of the ceil(f n) smallest w_c C*_c) a / (N rho).                        (B4)

The uniform w_c = 1, rho = `rate` is (B1). Good weights come from the dwell-time LP: on a
lattice of poses (positions on a coarse lattice, a few dozen headings; no dynamics), the least
total dwell time that puts C* on a fraction f of D; its dual is

    max  sum of the m smallest w_c     s.t.  g(q) <= 1 at the lattice poses,  w >= 0,

with w constant on rings of cells by distance to the outside of D (`dual_weights`). The
lattice is not every pose: `certify_weights` then bounds sup g over ALL poses by a branch and
bound over (sub-cell offset box) x (heading interval) and every lattice translation at once: for
one box,
`bound_certificate.box_cell_bounds` gives per-cell upper bounds U_j of S over the box (j the
cell relative to the agent's cell), and sup over the box and every translation z of g is at most
max_z sum_j w_{z+j} a U_j, a correlation of the weight map with U (FFT). The certified rho is
the largest box bound left when the boxes are fine enough (or the budget ends): (B4) divides
by it, so it is a theorem for whatever budget was spent; only its tightness depends on it.

Occlusion only multiplies S by a visibility in [0, 1], so (P) for the unoccluded S covers it.

Pure math on NumPy / SciPy; no loop state.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy import fft as sfft
from scipy import ndimage, optimize, sparse

from ..model.coverage import Grid
from ..model.geometry import FloatArray
from ..model.sensing import Footprint, sector_terms
from .bound_certificate import box_cell_bounds

DEFAULT_DEPTH = 3.0
"""Depth [m] from the nearest cell outside D up to which the weights have one value per ring
of one cell (one value further in)."""

DEFAULT_STEP = 0.5
"""Spacing [m] of the LP's lattice of pose positions."""

DEFAULT_HEADINGS = 24
"""Headings of the LP's pose lattice (and of each cutting-plane round: twice as many)."""

DEFAULT_TOL = 0.02
"""Relative gap at which `certify_weights` stops splitting a box: a box whose bound is below
(1 + tol) x the best pose value found is left as it is."""

DEFAULT_MAX_BOXES = 16000
"""Pose boxes `certify_weights` evaluates at most (the certified rho is valid at any budget)."""


@dataclass(frozen=True)
class WeightCertificate:
    """Outcome of `certify_weights`.

    rho: a proven upper bound on sup over all poses of g(q) = sum_c w_c a S(q, c); attained:
    the largest g found at a pose (box centres), so rho / attained - 1 is the proof's slack;
    boxes: pose boxes evaluated; resolved: True when every box ended within the tolerance.
    """

    rho: float
    attained: float
    boxes: int
    resolved: bool


@dataclass(frozen=True)
class DualWeights:
    """Cell weights for (B4) and their certificate.

    weights: (ny, nx) w_c >= 0 on the cells of D (0 elsewhere), scaled so that the lattice
    poses of the LP have g <= 1; certificate: the proof of sup g <= rho over all poses;
    lp_time: the LP's estimate of T(fraction) [s] for N = 1 with the targets it was given (an
    estimate on the pose lattice, not a bound); fraction: the f the LP optimised; depth: the
    rings' depth [m].
    """

    weights: FloatArray = field(repr=False)
    certificate: WeightCertificate
    lp_time: float
    fraction: float
    depth: float

    def sorted_doses(self, grid: Grid, c_star: float | FloatArray) -> FloatArray:
        """(n,) w_c C*_c a / rho over the cells of D, ascending: T(f) >= their cumulative sum
        up to ceil(f n), divided by N (B4)."""
        cs = np.broadcast_to(np.asarray(c_star, dtype=float), grid.in_domain.shape)
        vals = self.weights[grid.in_domain] * cs[grid.in_domain]
        out: FloatArray = np.sort(vals) * (grid.cell_area / self.certificate.rho)
        return out


def _rel_cells(h: float, fp: Footprint) -> tuple[int, FloatArray, FloatArray]:
    """n and the (2n+1)^2 relative cell centres (x = col h, y = row h), n = ceil(R/h) + 2."""
    n = math.ceil(fp.radius / h) + 2
    jr, jc = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1), indexing="ij")
    return n, (jc * h).ravel().astype(float), (jr * h).ravel().astype(float)


def _exact_kernel(h: float, fp: Footprint, offset: tuple[float, float], theta: float) -> FloatArray:
    """(2n+1, 2n+1) a S((offset, theta), j): the deposit of one pose on the cells j relative to
    the cell the agent's offset is measured from (the simulator's value, apex disc left out)."""
    n, cx, cy = _rel_cells(h, fp)
    inside, s, _ = sector_terms(cx - offset[0], cy - offset[1], float(theta), fp, apex=h)
    k = np.zeros(cx.size)
    k[inside] = s * (h * h)
    return k.reshape(2 * n + 1, 2 * n + 1)


class _Correlator:
    """max over every lattice translation z of sum_j W[z + j] K[j], by FFT (W fixed)."""

    def __init__(self, weights: FloatArray, n: int) -> None:
        ny, nx = weights.shape
        self.full = (ny + 2 * n, nx + 2 * n)
        self.shape = (sfft.next_fast_len(self.full[0]), sfft.next_fast_len(self.full[1], True))
        self.fw = sfft.rfft2(weights, self.shape)
        # FFT rounding: |error| <= ~1e-13 of sum_j W_max K_j; 1e-9 of it is a generous cover
        self.w_max = float(weights.max())

    def values(self, kernel: FloatArray) -> FloatArray:
        fk = sfft.rfft2(kernel[::-1, ::-1], self.shape)
        g: FloatArray = sfft.irfft2(self.fw * fk, self.shape)[: self.full[0], : self.full[1]]
        return g

    def max(self, kernel: FloatArray) -> float:
        return float(self.values(kernel).max())

    def slack(self, kernel: FloatArray) -> float:
        return 1e-9 * self.w_max * float(kernel.sum())


def _ring_ids(grid: Grid, rings: int) -> tuple[NDArray[np.int64], int, NDArray[np.int64]]:
    """(ny, nx) ring index of each cell of D (-1 elsewhere): k for the cells whose centre is
    k to k + 1 cells from the nearest cell outside D (the grid's edge counts as outside),
    `rings` for every cell further in; the number of rings + 1 and the (rings + 1,) count of
    cells of D per ring."""
    dist = ndimage.distance_transform_edt(np.pad(grid.in_domain, 1))[1:-1, 1:-1]
    ring = np.minimum(np.floor(dist - 0.5).astype(np.int64), rings)
    ids = np.where(grid.in_domain, ring, -1).astype(np.int64)
    counts = np.bincount(ids[grid.in_domain], minlength=rings + 1).astype(np.int64)
    return ids, rings + 1, counts


def _pose_rows(
    ids: NDArray[np.int64], n_groups: int, kernel: FloatArray, z: NDArray[np.int64]
) -> FloatArray:
    """(len(z), n_groups) M_B(q) = sum over the cells c of group B (a ring) of a S(q, c), for
    the poses at lattice cells z (rows, cols; may lie outside the grid) with the kernel's
    offset and heading."""
    n = (kernel.shape[0] - 1) // 2
    jr, jc = np.nonzero(kernel)
    val = kernel[jr, jc]
    jr, jc = jr - n, jc - n
    ny, nx = ids.shape
    out = np.zeros((len(z), n_groups))
    for k0 in range(0, len(z), 256):
        zz = z[k0 : k0 + 256]
        r = zz[:, :1] + jr[None, :]
        c = zz[:, 1:] + jc[None, :]
        ok = (r >= 0) & (r < ny) & (c >= 0) & (c < nx)
        b = np.where(ok, ids[np.clip(r, 0, ny - 1), np.clip(c, 0, nx - 1)], -1)
        good = b >= 0
        pose = np.broadcast_to(np.arange(len(zz))[:, None], b.shape)
        flat = np.bincount(
            (pose[good] * n_groups + b[good]),
            weights=np.broadcast_to(val, b.shape)[good],
            minlength=len(zz) * n_groups,
        )
        out[k0 : k0 + len(zz)] = flat.reshape(len(zz), n_groups)
    return out


def _solve_lp(
    rows: FloatArray,
    class_ring: NDArray[np.int64],
    class_target: FloatArray,
    class_count: NDArray[np.int64],
    m: int,
) -> tuple[FloatArray, float]:
    """max sum of the m smallest w_c C*_c s.t. rows @ w <= 1, w >= 0, w one value per ring.

    The cells of D fall in classes k of equal (ring, C*): class_count[k] cells of value
    class_target[k] w[class_ring[k]]. Variables [w (nR), mu, nu (nK)]: the sum of the m
    smallest values is max over mu of m mu - sum_k count_k max(0, mu - C*_k w_ring(k)) (the LP
    dual of choosing m cells).
    """
    nr, nk = rows.shape[1], class_ring.size
    c = np.concatenate([np.zeros(nr), [-float(m)], class_count.astype(float)])
    a_pose = sparse.hstack(
        [sparse.csr_matrix(rows), sparse.csr_matrix((rows.shape[0], nk + 1))], format="csr"
    )
    pick = sparse.csr_matrix((-class_target, (np.arange(nk), class_ring)), shape=(nk, nr))
    a_mu = sparse.hstack(
        [pick, sparse.csr_matrix(np.ones((nk, 1))), -sparse.identity(nk, format="csr")],
        format="csr",
    )
    a_ub = sparse.vstack([a_pose, a_mu], format="csr")
    b_ub = np.concatenate([np.ones(rows.shape[0]), np.zeros(nk)])
    bounds = [(0, None)] * nr + [(None, None)] + [(0, None)] * nk
    res = optimize.linprog(c, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs-ipm")
    if res.status != 0:
        raise ArithmeticError(f"the dwell-time LP failed: {res.message}")
    return np.maximum(res.x[:nr], 0.0), float(-res.fun)


def dual_weights(
    grid: Grid,
    fp: Footprint,
    fraction: float = 0.99,
    *,
    c_star: float | FloatArray = 1.0,
    depth: float = DEFAULT_DEPTH,
    step: float = DEFAULT_STEP,
    headings: int = DEFAULT_HEADINGS,
    rounds: int = 3,
    tol: float = DEFAULT_TOL,
    max_boxes: int = DEFAULT_MAX_BOXES,
) -> DualWeights:
    """Weights for (B4) from the dwell-time LP's dual at `fraction`, certified over all poses.

    The weights depend only on a cell's distance to the nearest cell outside D (walls and
    obstacles alike), in rings one cell wide up to `depth`, one weight further in: what the
    walls change is how much of a footprint can lie in D. The LP's poses: positions on a
    lattice of spacing `step` over D's bounding box grown by R / 4 (poses further out see D
    only with the far part of the sector), `headings` headings. Cutting planes: after each
    solve, g is evaluated at every lattice translation for 2 x `headings` headings and two
    sub-cell offsets (FFT), and up to 64 most violated poses per heading join the LP (`rounds`
    times). Then `certify_weights` proves sup g <= rho over every pose of the plane.
    """
    if not isinstance(fp, Footprint):
        raise TypeError(f"dual_weights needs a sensing.Footprint, got {type(fp).__name__}")
    if not (0.0 < fraction <= 1.0):
        raise ValueError(f"fraction must be in (0, 1], got {fraction}")
    if not (depth > 0 and step > 0 and headings >= 4):
        raise ValueError(
            f"depth and step must be > 0 and headings >= 4, got {depth}, {step}, {headings}"
        )
    h = grid.cell
    ids, nb, counts = _ring_ids(grid, max(1, min(200, round(depth / h))))
    n_cells = int(counts.sum())
    m = max(1, math.ceil(fraction * n_cells - 1e-6))
    cs = np.broadcast_to(np.asarray(c_star, dtype=float), grid.in_domain.shape)
    if not np.all(np.isfinite(cs[grid.in_domain])) or np.any(cs[grid.in_domain] < 0):
        raise ValueError("c_star must be finite and >= 0 on the cells of D")
    pairs = np.column_stack([ids[grid.in_domain].astype(float), cs[grid.in_domain]])
    cls, class_count = np.unique(pairs, axis=0, return_counts=True)
    lp = (cls[:, 0].astype(np.int64), cls[:, 1].copy(), class_count.astype(np.int64), m)
    n = math.ceil(fp.radius / h) + 2
    pad = math.ceil(0.25 * fp.radius / h)
    sc = max(1, round(step / h))
    zr, zc = np.meshgrid(
        np.arange(-pad, grid.ny + pad, sc), np.arange(-pad, grid.nx + pad, sc), indexing="ij"
    )
    z0 = np.column_stack([zr.ravel(), zc.ravel()]).astype(np.int64)
    off0 = (0.5 * h, 0.5 * h)
    lattice_rows = [
        _pose_rows(ids, nb, _exact_kernel(h, fp, off0, t), z0)
        for t in np.linspace(0.0, 2 * math.pi, headings, endpoint=False)
    ]
    rows = np.concatenate(lattice_rows)
    rows = rows[rows.sum(axis=1) > 0]
    w_b, obj = _solve_lp(rows, *lp)
    checks = [
        (o, t)
        for t in np.linspace(0.0, 2 * math.pi, 2 * headings, endpoint=False) + 0.5 / headings
        for o in ((0.25 * h, 0.75 * h), (0.75 * h, 0.25 * h))
    ]
    attained = 0.0
    for _ in range(rounds):
        wmap = np.where(ids >= 0, w_b[np.maximum(ids, 0)], 0.0)
        cor = _Correlator(wmap, n)
        new = []
        attained = 0.0
        for o, t in checks:
            k = _exact_kernel(h, fp, o, t)
            g = cor.values(k)
            attained = max(attained, float(g.max()))
            top = np.argsort(g, axis=None)[::-1][:64]
            top = top[g.ravel()[top] > 1.0 + 1e-6]
            if top.size:
                zz = np.column_stack(np.unravel_index(top, g.shape)).astype(np.int64) - n
                new.append(_pose_rows(ids, nb, k, zz))
        if not new:
            break
        rows = np.concatenate([rows, *new])
        w_b, obj = _solve_lp(rows, *lp)
        attained = 0.0  # found for the weights before this solve
    wmap = np.where(ids >= 0, w_b[np.maximum(ids, 0)], 0.0)
    cert = certify_weights(grid.cell, wmap, fp, tol=tol, max_boxes=max_boxes, attained=attained)
    return DualWeights(wmap, cert, obj * grid.cell_area, float(fraction), depth)


def _square_symmetric(w: FloatArray) -> bool:
    """True when the weight map is invariant under the square's 8 symmetries (quarter turns
    and mirrors of the array about its centre)."""
    return (
        w.shape[0] == w.shape[1]
        and np.array_equal(w, w.T)
        and np.array_equal(w, w[::-1])
        and np.array_equal(w, w[:, ::-1])
    )


def certify_weights(
    cell: float,
    weights: FloatArray,
    fp: Footprint,
    *,
    tol: float = DEFAULT_TOL,
    max_boxes: int = DEFAULT_MAX_BOXES,
    attained: float = 0.0,
    batch: int = 64,
) -> WeightCertificate:
    """Prove sup over every pose of the plane of g(q) = sum_c w_c a S(q, c) <= rho.

    A pose is (z + o, theta): z a lattice cell centre (any, inside the grid or not), o in
    [0, h)^2, theta in [0, 2 pi). For a box O x Theta of (o, theta), `box_cell_bounds` gives
    U_j >= S over the box on each relative cell j, and sup over the box and all z of g is at
    most max_z sum_j w_{z+j} a U_j (w >= 0): one FFT correlation bounds a box at every
    translation. When the map is invariant under the square's symmetries (quarter turns and
    mirrors about its centre map cell centres to cell centres, and S depends on the bearing
    only through |phi|), every pose has a twin with the same g and theta in [0, pi/4]; else
    theta covers [0, 2 pi). Start: 2 x 2 offset boxes x 16 (or 128) heading intervals of
    pi/64; a box whose bound exceeds
    (1 + tol) x the best g found is halved (along the offset or the heading, whichever loosens
    the bound more: about 3.6 x offset width vs 6 x heading width on the paper's sector),
    the largest bounds first, until none is or `max_boxes` boxes were evaluated. attained:
    the largest g the caller found at some pose (the tolerance's reference; g at 16 more
    poses is added to it). rho is the largest bound over the final boxes (x (1 + 1e-9) and
    an FFT-rounding slack): valid at any budget.
    """
    h = float(cell)
    w = np.asarray(weights, dtype=float)
    if w.ndim != 2 or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be a finite (ny, nx) array >= 0")
    n, cx, cy = _rel_cells(h, fp)
    cor = _Correlator(w, n)
    side = 2 * n + 1

    def evaluate(boxes: FloatArray) -> FloatArray:
        ub = np.empty(len(boxes))
        for b0 in range(0, len(boxes), batch):
            part = boxes[b0 : b0 + batch]
            vals = box_cell_bounds(part, cx, cy, h, fp) * (h * h)
            for k in range(len(part)):
                ker = vals[k].reshape(side, side)
                ub[b0 + k] = cor.max(ker) * (1.0 + 1e-9) + cor.slack(ker)
        return ub

    # what g reaches at a few poses: the box centres' reference for the tolerance
    attained = max(
        [attained]
        + [
            cor.max(_exact_kernel(h, fp, (0.3 * h, 0.6 * h), t))
            for t in np.linspace(0.0, 2 * math.pi, 16, endpoint=False)
        ]
    )
    k0 = 2
    sym = _square_symmetric(w)
    t_hi, nt = (0.25 * math.pi, 16) if sym else (2 * math.pi, 128)
    edges = np.linspace(0.0, h, k0 + 1)
    tk = np.linspace(0.0, t_hi, nt + 1)
    boxes = np.array(
        [
            [edges[i], edges[i + 1], edges[j], edges[j + 1], tk[k], tk[k + 1]]
            for i in range(k0)
            for j in range(k0)
            for k in range(nt)
        ]
    )
    ub = evaluate(boxes)
    evaluated = len(boxes)
    while True:
        cand = np.flatnonzero(ub > attained * (1.0 + tol))
        room = (max_boxes - evaluated) // 2
        if not cand.size or room < 1:
            break
        cand = cand[np.argsort(ub[cand])[::-1][:room]]  # the worst boxes first
        over = np.zeros(len(boxes), dtype=bool)
        over[cand] = True
        rest = boxes[over]
        wo = np.maximum(rest[:, 1] - rest[:, 0], rest[:, 3] - rest[:, 2])
        wt = rest[:, 5] - rest[:, 4]
        kids = []
        for box, split_off in zip(rest, 3.6 * wo > 6.0 * wt, strict=True):
            a_, b_ = box.copy(), box.copy()
            k = (0 if box[1] - box[0] >= box[3] - box[2] else 2) if split_off else 4
            mid = 0.5 * (box[k] + box[k + 1])
            a_[k + 1] = mid
            b_[k] = mid
            kids += [a_, b_]
        kid_boxes = np.array(kids)
        kub = evaluate(kid_boxes)
        evaluated += len(kid_boxes)
        boxes = np.concatenate([boxes[~over], kid_boxes])
        ub = np.concatenate([ub[~over], kub])
    resolved = not np.any(ub > attained * (1.0 + tol))
    return WeightCertificate(float(ub.max()), float(attained), evaluated, resolved)


_CACHE: dict[str, DualWeights] = {}


def cached_dual_weights(
    grid: Grid,
    fp: Footprint,
    fraction: float = 0.99,
    *,
    c_star: float | FloatArray = 1.0,
    max_boxes: int = DEFAULT_MAX_BOXES,
) -> DualWeights:
    """`dual_weights` with the default options, cached in the process per (cells of D, cell,
    sensor, targets, f, budget)."""
    cs = np.ascontiguousarray(np.asarray(c_star, dtype=float))
    digest = hashlib.sha1(np.packbits(grid.in_domain).tobytes() + cs.tobytes()).hexdigest()
    key = (
        f"{grid.ny}x{grid.nx}:{grid.cell!r}:{grid.x0!r}:{grid.y0!r}:{digest}:{cs.shape}:"
        f"{fp!r}:{fraction!r}:{max_boxes}"
    )
    if key not in _CACHE:
        if len(_CACHE) >= 32:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = dual_weights(grid, fp, fraction, c_star=c_star, max_boxes=max_boxes)
    return _CACHE[key]


__all__ = [
    "DEFAULT_DEPTH",
    "DEFAULT_HEADINGS",
    "DEFAULT_MAX_BOXES",
    "DEFAULT_STEP",
    "DEFAULT_TOL",
    "DualWeights",
    "WeightCertificate",
    "cached_dual_weights",
    "certify_weights",
    "dual_weights",
]
