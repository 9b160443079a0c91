"""A proof that the sampled deposit rate of the sector bounds every pose (docs/bound.md,
"Proof for the sector").

`bound.deposit_rate` estimates sup over poses of the discrete footprint mass
M(pose) = sum_c S(pose, c) a_cell by sampling poses and adding a margin. For the sector of
Eq. (3) this module proves that estimate: `certify_sector_rate` covers the whole pose space
(sub-cell offset x heading) by boxes, bounds M over each box by interval arithmetic
(`box_bounds`) and halves the boxes whose bound is above the target until none is, a branch and
bound. On the paper's sector and 0.1 m grid it proves the default rate (tests/test_bound.py).

Pure math on NumPy arrays; no loop state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.geometry import FloatArray
from ..model.sensing import Footprint, body_bearing


def box_cell_bounds(
    boxes: FloatArray, cx: FloatArray, cy: FloatArray, h: float, fp: Footprint
) -> FloatArray:
    """(B, C) upper bounds on S(pose, cell) over pose boxes, for the sector of Eq. (3).

    boxes: (B, 6) [ox0, ox1, oy0, oy1, t0, t1], the agent at offset (ox, oy) from a cell centre
    at the origin with heading t; cx, cy: (C,) lattice cell centres (multiples of h) around it.
    For each cell and every pose of the box: d^2 >= dmin^2 (distance from the cell centre to
    the offset rectangle), the body bearing lies within w = asin(rho / d_c) + (t1 - t0)/2 of
    its value at the box centre (rho: the rectangle's half diagonal, d_c: the distance from
    its centre), so c1 <= R^2 - dmin^2, c2 <= min(2 alpha, alpha - phi_lo), c3 <= min(2 alpha,
    alpha + phi_hi); S = 1/(1/c1 + 1/c2 + 1/c3) increases in each c_k, which bounds the cell's
    value; a cell that no pose of the box puts in the sample (d >= R, d < h for the apex
    disc, or the bearing interval outside (-alpha, alpha)) gets 0.
    """
    r2, a = fp.radius**2, fp.half_angle
    ox0, ox1, oy0, oy1, t0, t1 = (boxes[:, k : k + 1] for k in range(6))
    vx0, vx1, vy0, vy1 = cx - ox1, cx - ox0, cy - oy1, cy - oy0
    mx = np.where(vx0 > 0, vx0, np.where(vx1 < 0, -vx1, 0.0))
    my = np.where(vy0 > 0, vy0, np.where(vy1 < 0, -vy1, 0.0))
    dmin2 = mx * mx + my * my
    dmax2 = np.maximum(vx0 * vx0, vx1 * vx1) + np.maximum(vy0 * vy0, vy1 * vy1)
    vcx, vcy = cx - 0.5 * (ox0 + ox1), cy - 0.5 * (oy0 + oy1)
    dc = np.hypot(vcx, vcy)
    rho = 0.5 * np.hypot(ox1 - ox0, oy1 - oy0)
    tc = 0.5 * (t0 + t1)
    phic = body_bearing(vcx, vcy, tc)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(dc > rho, np.arcsin(np.minimum(1.0, rho / dc)), np.pi) + 0.5 * (t1 - t0)
    full = w > 0.5 * np.pi  # no bearing constraint (and no wrap-around issue below)
    lo, hi = phic - w, phic + w
    keep = (dmin2 < r2) & (dmax2 >= h * h) & (full | ((hi > -a) & (lo < a)))
    c1 = r2 - dmin2
    c2 = np.where(full, 2 * a, np.minimum(2 * a, a - lo))
    c3 = np.where(full, 2 * a, np.minimum(2 * a, a + hi))
    with np.errstate(divide="ignore", invalid="ignore"):
        val: FloatArray = np.where(keep, 1.0 / (1.0 / c1 + 1.0 / c2 + 1.0 / c3), 0.0)
    return val


def box_bounds(
    boxes: FloatArray, cx: FloatArray, cy: FloatArray, h: float, fp: Footprint
) -> FloatArray:
    """Upper bounds on M(pose) over pose boxes, for the sector of Eq. (3) (interval arithmetic):
    the (B,) sums over the cells of `box_cell_bounds` x h^2."""
    out: FloatArray = box_cell_bounds(boxes, cx, cy, h, fp).sum(axis=1) * (h * h)
    return out


@dataclass(frozen=True)
class Certificate:
    """Outcome of `certify_sector_rate`: proven says sup M <= target; bound is then the
    largest box bound (itself a proven sup bound); boxes: pose boxes evaluated."""

    proven: bool
    target: float
    bound: float
    boxes: int


def certify_sector_rate(
    cell: float, fp: Footprint, target: float, max_boxes: int = 400_000, batch: int = 128
) -> Certificate:
    """Prove sup over all poses of the discrete mass M <= target, by branch and bound.

    The pose space is sub-cell offset [0, h)^2 x heading [0, pi/4]: quarter turns about a cell
    centre and the reflection y -> -y map the lattice to itself, and S depends on the bearing
    only through |phi| (c2 and c3 swap), so every pose has a twin there with the same sample.
    Boxes are bounded by `box_bounds` (x (1 + 1e-9) for rounding); a box above the target is
    halved along the side that loosens its bound most (about 3.6 x offset width vs 6 x heading
    width on the paper's sector). Proven when every box ends below the target; gives up
    (proven False) after max_boxes boxes.
    """
    h = float(cell)
    n = math.ceil(fp.radius / h) + 2
    ii, jj = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1))
    cx, cy = (ii * h).ravel(), (jj * h).ravel()
    dist = np.hypot(cx, cy)
    near = dist <= fp.radius + 2 * h
    cx, cy, dist = cx[near], cy[near], dist[near]
    ang = np.arctan2(cy, cx)
    k0 = 4
    edges = np.linspace(0.0, h, k0 + 1)
    tk = np.linspace(0.0, 0.25 * math.pi, 33)
    frontier = np.array(
        [
            [edges[i], edges[i + 1], edges[j], edges[j + 1], tk[k], tk[k + 1]]
            for i in range(k0)
            for j in range(k0)
            for k in range(tk.size - 1)
        ]
    )
    evaluated, best = 0, 0.0
    while frontier.size:
        if evaluated + len(frontier) > max_boxes:
            return Certificate(False, target, math.inf, evaluated)
        frontier = frontier[np.argsort(frontier[:, 4] + frontier[:, 5])]
        over = []
        for b0 in range(0, len(frontier), batch):
            part = frontier[b0 : b0 + batch]
            # cells whose bearing can fall in the cone for some heading of this batch
            lo_t, hi_t = part[:, 4].min(), part[:, 5].max()
            slack = np.arcsin(np.minimum(1.0, 2 * h / np.maximum(dist, 1e-300)))
            mid = 0.5 * (lo_t + hi_t)
            off = np.abs(np.remainder(ang - mid + math.pi, 2 * math.pi) - math.pi)
            sel = (dist < 3 * h) | (off < 0.5 * (hi_t - lo_t) + fp.half_angle + slack + 1e-9)
            u = box_bounds(part, cx[sel], cy[sel], h, fp) * (1.0 + 1e-9)
            evaluated += len(part)
            ok = u <= target
            if np.any(ok):
                best = max(best, float(u[ok].max()))
            over.append(part[~ok])
        rest = np.concatenate(over) if over else np.zeros((0, 6))
        if not rest.size:
            break
        wo = np.maximum(rest[:, 1] - rest[:, 0], rest[:, 3] - rest[:, 2])
        wt = rest[:, 5] - rest[:, 4]
        kids = []
        for box, split_off in zip(rest, 3.6 * wo > 6.0 * wt, strict=True):
            a_, b_ = box.copy(), box.copy()
            if split_off:
                k = 0 if box[1] - box[0] >= box[3] - box[2] else 2
            else:
                k = 4
            m = 0.5 * (box[k] + box[k + 1])
            a_[k + 1] = m
            b_[k] = m
            kids += [a_, b_]
        frontier = np.array(kids)
    return Certificate(True, target, best, evaluated)


__all__ = ["Certificate", "box_bounds", "box_cell_bounds", "certify_sector_rate"]
