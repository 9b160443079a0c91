"""Occlusion: a camera does not see through obstacles (issue 13; docs/occlusion.md).

A cell p counts as sensed by agent i only if the sight segment from p_i to p misses every
occluder: S_i^vis(q_i, p) = S_i(q_i, p) hard_i(p), hard = 1 if seen, else 0. Occluders
are circles (the scenario's obstacles) and closed polygon rings (polygon obstacles, the
boundary rings of a non-convex domain), flattened by `Occluders.build` into the arrays the
compiled kernel takes.

The law's smooth model of it, the visibility kernel with a softness w > 0 [m]:

    vis(q, p) = hard(q, p) * prod_v f_v(q, p),     f_v = A_v + B_v (1 - A_v),
    A_v = S(l_v / w),   B_v = S((r_v - t_v) / w),  S(x) = 3x^2 - 2x^3 on [0, 1], clamped,

over the silhouette points v seen from q: the two tangent points of each circle and the
polygon vertices whose two neighbours lie strictly on one side of the line q-v. u_v is the unit
vector from q towards v, r_v = |v - q|, and for e = p - q, t_v = e.u_v is the distance along
the ray q -> v and l_v = |e x u_v| the distance from it. hard = 0 when the segment meets an
occluder before its end, else 1 (a cell centre on an obstacle's face is seen from the front).
f_v = 1 - pen_v with pen_v = S(1 - l/w) S(1 + (t - r_v)/w) (the form in docs/occlusion.md;
written this way there is no cancellation): f_v = 0 on the ray
beyond v (the shadow edge) and f_v = 1 farther than w from the ray or more than w in front of
v. So the geometric shadow is exact (vis = 0 there) and the penumbra lies on the lit side;
vis is C^1 in q across every shadow edge (f_v ~ 3 (l/w)^2 next to it). w = 0 is the hard
indicator (its gradient is the a.e. one: the boundary term of the moving shadow edge is lost).

The gradient in closed form (heading does not enter vis): with n_v = perp(u_v) = (-u_y, u_x),
c = e x u_v (l = |c|), grad psi_v and grad r_v the derivatives of the bearing and distance of v,

    d l / dq = sgn(c) (n_v + t grad psi_v),     d (r_v - t) / dq = grad r_v + u_v + c grad psi_v,
    vertex:  grad psi = -n / r,  grad r = -u;
    circle (centre c0, radius rho, d = |c0 - q|, u0 = (c0 - q)/d, r_v = sqrt(d^2 - rho^2)):
             grad psi_pm = -perp(u0) / d  pm  rho / (d r_v) u0,   grad r_v = -(d / r_v) u0.

What is seen, and what is modelled. The camera sees a cell or it does not: the deposit into
Q (Eq. (4)), hence the covered fraction and every recorded error, uses the hard indicator
hard(q, p) (`hidden`), so a seen cell receives exactly S(q, p) and a hidden one nothing. The
smooth kernel vis_w is the control law's model of it: the integrals a_i1, a_i2 of (18) are the
gradient of the smoothed rate sum_k h'(C* - Q_k) S vis_w (a_i0 and the rate -e~ itself use the
hard S). The hard rate's gradient would miss the moving shadow edge's boundary term; the model
trades it for a bias confined to a band of width w on the lit side of each shadow edge
(docs/occlusion.md measures it).

`visibility` (vis_w) and `hidden` (hard) are the vectorised NumPy reference;
`kernels.sample_one_occluded` their compiled twin. Both first keep only the occluders that
can reach the sector (`sector_box`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .geometry import FloatArray


@dataclass(frozen=True)
class Occluders:
    """Occluding geometry as flat float64 arrays (what the compiled kernel takes).

    circles: (K, 3) [cx, cy, rho]; segs: (E, 4) [ax, ay, bx, by], the edges of every ring;
    verts: (V, 2) the ring vertices (silhouette candidates) and nbrs: (V, 4) [prev_x, prev_y,
    next_x, next_y], their two neighbours on the ring.
    """

    circles: FloatArray
    segs: FloatArray
    verts: FloatArray
    nbrs: FloatArray

    @classmethod
    def build(
        cls, circles: ArrayLike | None = None, rings: Sequence[ArrayLike] | None = None
    ) -> Occluders:
        """Occluders from (K, 3) circles [cx, cy, rho] and closed polygon rings, each an
        (n_k, 2) array of its vertices in order, the first not repeated (n_k >= 3)."""
        circ = np.asarray(circles if circles is not None else np.zeros((0, 3)), dtype=np.float64)
        circ = np.ascontiguousarray(circ.reshape(-1, 3))
        if circ.size and not (np.all(np.isfinite(circ)) and np.all(circ[:, 2] > 0)):
            raise ValueError("occluder circles must be finite with radius > 0")
        segs, verts, nbrs = [], [], []
        for k, ring in enumerate(rings or []):
            r = np.asarray(ring, dtype=np.float64).reshape(-1, 2)
            if r.shape[0] >= 2 and np.array_equal(r[0], r[-1]):
                raise ValueError(f"occluder ring {k}: the first vertex must not be repeated")
            if r.shape[0] < 3 or not np.all(np.isfinite(r)):
                raise ValueError(f"occluder ring {k} needs at least 3 finite vertices")
            nxt = np.roll(r, -1, axis=0)
            prv = np.roll(r, 1, axis=0)
            segs.append(np.hstack([r, nxt]))
            verts.append(r)
            nbrs.append(np.hstack([prv, nxt]))
        return cls(
            circ,
            np.ascontiguousarray(np.vstack(segs) if segs else np.zeros((0, 4))),
            np.ascontiguousarray(np.vstack(verts) if verts else np.zeros((0, 2))),
            np.ascontiguousarray(np.vstack(nbrs) if nbrs else np.zeros((0, 4))),
        )

    @property
    def empty(self) -> bool:
        return self.circles.shape[0] == 0 and self.segs.shape[0] == 0


@dataclass(frozen=True)
class Occlusion:
    """What the engines need: the occluders and the softness w >= 0 [m] of the kernel."""

    occluders: Occluders
    softness: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.softness) and self.softness >= 0):
            raise ValueError(
                f"occlusion softness must be a finite number >= 0, got {self.softness}"
            )


def sector_box(
    pose: ArrayLike, radius: float, half_angle: float
) -> tuple[float, float, float, float]:
    """(xmin, ymin, xmax, ymax) of the sector SF_i: apex, arc ends and the axis extremes of
    the circle inside its angle range (the same box as `kernels._sector_box`). A footprint
    without heading (a disc, half_angle >= pi) gets the disc's box."""
    q = np.asarray(pose, dtype=float)
    x, y, th = float(q[0]), float(q[1]), float(q[2])
    if half_angle >= math.pi:
        return x - radius, y - radius, x + radius, y + radius
    xs = [x, x + radius * math.cos(th - half_angle), x + radius * math.cos(th + half_angle)]
    ys = [y, y + radius * math.sin(th - half_angle), y + radius * math.sin(th + half_angle)]
    for k in range(4):
        ext = k * 0.5 * math.pi
        diff = ext - th
        diff -= 2.0 * math.pi * math.floor(diff / (2.0 * math.pi) + 0.5)
        if abs(diff) < half_angle:
            xs.append(x + radius * math.cos(ext))
            ys.append(y + radius * math.sin(ext))
    return min(xs), min(ys), max(xs), max(ys)


def _smooth(x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """S(x) = 3x^2 - 2x^3 clamped to [0, 1], and S'(x) (0 outside (0, 1))."""
    xc = np.clip(x, 0.0, 1.0)
    return xc * xc * (3.0 - 2.0 * xc), 6.0 * xc * (1.0 - xc)


def silhouettes(
    q: FloatArray, occ: Occluders, box: tuple[float, float, float, float], reach: float, w: float
) -> FloatArray:
    """(J, 9) silhouette points seen from q = (x, y) whose penumbra can reach the box:
    rows [ux, uy, r_v, gpsi_x, gpsi_y, gr_x, gr_y, vx, vy] (unit vector to v, its distance,
    the gradients of its bearing and distance with respect to q, and v itself).
    reach: the footprint's radius (points farther than reach + w never matter)."""
    qx, qy = float(q[0]), float(q[1])
    rows = []
    for cx, cy, rho in occ.circles:
        dx, dy = cx - qx, cy - qy
        d2 = dx * dx + dy * dy
        if d2 <= rho * rho:
            continue  # q inside: every sight line is blocked (hard test)
        d = math.sqrt(d2)
        rv = math.sqrt(d2 - rho * rho)
        ux0, uy0 = dx / d, dy / d
        cb, sb = rv / d, rho / d
        for sgn in (1.0, -1.0):
            ux = ux0 * cb - sgn * uy0 * sb
            uy = sgn * ux0 * sb + uy0 * cb
            rows.append(
                (ux, uy, rv, uy0 / d + sgn * rho / (d * rv) * ux0,
                 -ux0 / d + sgn * rho / (d * rv) * uy0, -(d / rv) * ux0, -(d / rv) * uy0,
                 qx + rv * ux, qy + rv * uy)
            )  # fmt: skip
    for (vx, vy), (ax, ay, bx, by) in zip(occ.verts, occ.nbrs, strict=True):
        ex, ey = vx - qx, vy - qy
        s1 = ex * (ay - vy) - ey * (ax - vx)
        s2 = ex * (by - vy) - ey * (bx - vx)
        if not s1 * s2 > 0.0:
            continue
        r = math.sqrt(ex * ex + ey * ey)
        ux, uy = ex / r, ey / r
        rows.append((ux, uy, r, uy / r, -ux / r, -ux, -uy, vx, vy))
    out = np.array(rows, dtype=np.float64).reshape(-1, 9)
    x0, y0, x1, y1 = box
    m = 2.0 * w
    keep = (
        (out[:, 2] < reach + w)
        & (out[:, 7] > x0 - m) & (out[:, 7] < x1 + m)
        & (out[:, 8] > y0 - m) & (out[:, 8] < y1 + m)
    )  # fmt: skip
    return out[keep]


def hidden(
    q: FloatArray,
    px: FloatArray,
    py: FloatArray,
    occ: Occluders,
    box: tuple[float, float, float, float],
) -> np.ndarray:
    """(M,) bool: the segment from q = (x, y) to (px, py) meets an occluder before its end (a
    point on a face or on a circle is seen from its side; `docs/occlusion.md`), for
    points inside `box`; only occluders whose bounding box meets it are tested.
    q may also be (M, 2+), one viewpoint per point (box then bounds viewpoints and points)."""
    qa = np.asarray(q, dtype=float)
    qx, qy = (float(qa[0]), float(qa[1])) if qa.ndim == 1 else (qa[:, 0], qa[:, 1])
    x0, y0, x1, y1 = box
    ex, ey = px - qx, py - qy
    ee = ex * ex + ey * ey
    out = np.zeros(px.shape, dtype=bool)
    for cx, cy, rho in occ.circles:
        if cx + rho < x0 or cx - rho > x1 or cy + rho < y0 or cy - rho > y1:
            continue
        # q is in the disc, or the line passes within rho of the centre, ahead of q, and the
        # foot lies on the segment or p itself is in the disc (`kernels._cell_visibility`)
        dx, dy = cx - qx, cy - qy
        rho2 = rho * rho
        dot = dx * ex + dy * ey
        cr = dx * ey - dy * ex
        fx, fy = ex - dx, ey - dy
        near = (dot > 0.0) & (cr * cr <= rho2 * ee)
        out |= near & ((dot <= ee) | (fx * fx + fy * fy < rho2))
        out |= dx * dx + dy * dy <= rho2  # q in the disc: everything is hidden
    for ax, ay, bx, by in occ.segs:
        if max(ax, bx) < x0 or min(ax, bx) > x1 or max(ay, by) < y0 or min(ay, by) > y1:
            continue
        sx, sy = bx - ax, by - ay
        d1 = sx * (qy - ay) - sy * (qx - ax)
        d2 = sx * (py - ay) - sy * (px - ax)
        d3 = ex * (ay - qy) - ey * (ax - qx)
        d4 = ex * (by - qy) - ey * (bx - qx)
        # strictly opposite sides of the edge's line: a point on an obstacle's face (a cell
        # centre on a grid-aligned rack) is seen from the front; a sight line along a face
        # only grazes it
        out |= (d1 * d2 < 0.0) & (d3 * d4 <= 0.0)
    return out


def sees(occlusion: Occlusion | None, pose: ArrayLike, point: ArrayLike) -> bool:
    """Does the sight segment from the pose's position to `point` (2,) miss every occluder?
    (True without occlusion.) The supervisor's waypoints must see their target."""
    if occlusion is None:
        return True
    q = np.asarray(pose, dtype=float)
    p = np.asarray(point, dtype=float).reshape(1, 2)
    inf = math.inf
    box = (-inf, -inf, inf, inf)
    return not bool(hidden(q, p[:, 0], p[:, 1], occlusion.occluders, box)[0])


def visibility(
    q: ArrayLike,
    px: ArrayLike,
    py: ArrayLike,
    occlusion: Occlusion,
    box: tuple[float, float, float, float],
    reach: float,
) -> tuple[FloatArray, FloatArray]:
    """The smoothed visibility vis_w (M,) and dvis_w/d(x_i, y_i) (M, 2) at points (px, py)
    inside `box` (the footprint's bounding box, `sector_box`) for an agent at q = (x, y, ...):
    the law's model of what is seen, not what is deposited (the hard indicator, `hidden`).
    reach: the footprint's radius."""
    qa = np.asarray(q, dtype=float)
    px = np.asarray(px, dtype=float)
    py = np.asarray(py, dtype=float)
    seen = ~hidden(qa, px, py, occlusion.occluders, box)
    return smoothed_visibility(qa, px, py, occlusion, box, reach, seen)


def smoothed_visibility(
    q: FloatArray,
    px: FloatArray,
    py: FloatArray,
    occlusion: Occlusion,
    box: tuple[float, float, float, float],
    reach: float,
    seen: np.ndarray,
) -> tuple[FloatArray, FloatArray]:
    """`visibility` given the hard indicator `seen` (M,) bool (not `hidden`): vis_w (M,) and
    its gradient (M, 2), 0 where not seen."""
    qa = np.asarray(q, dtype=float)
    occ, w = occlusion.occluders, occlusion.softness
    vis = np.where(seen, 1.0, 0.0)
    grad = np.zeros((px.size, 2))
    if w <= 0.0:
        return vis, grad
    ex, ey = px - qa[0], py - qa[1]
    lit = vis > 0.0
    # prod_v f_v and sum_v (df_v / f_v) over the lit points (f_v > 0 there)
    prod = np.ones(px.size)
    rel = np.zeros((px.size, 2))
    for ux, uy, rv, gpx, gpy, grx, gry, _vx, _vy in silhouettes(qa, occ, box, reach, w):
        t = ex * ux + ey * uy
        c = ex * uy - ey * ux
        ell = np.abs(c)
        act = lit & (ell < w) & (t > rv - w)
        if not np.any(act):
            continue
        a, da = _smooth(ell[act] / w)
        b, db = _smooth((rv - t[act]) / w)
        f = a + b * (1.0 - a)
        ca, tt = c[act], t[act]
        sg = np.sign(ca)
        # dA/dq = S'(l/w)/w sgn(c) (n + t grad psi), n = (-uy, ux)
        dax = da / w * sg * (-uy + tt * gpx)
        day = da / w * sg * (ux + tt * gpy)
        # dB/dq = S'(b)/w (grad r + u + c grad psi)
        dbx = db / w * (grx + ux + ca * gpx)
        dby = db / w * (gry + uy + ca * gpy)
        dfx = dax * (1.0 - b) + dbx * (1.0 - a)
        dfy = day * (1.0 - b) + dby * (1.0 - a)
        prod[act] *= f
        pos = f > 0.0
        idx = np.flatnonzero(act)
        rel[idx[pos], 0] += dfx[pos] / f[pos]
        rel[idx[pos], 1] += dfy[pos] / f[pos]
    vis = vis * prod
    grad = rel * vis[:, None]
    return vis, grad


__all__ = [
    "Occluders", "Occlusion", "hidden", "sector_box", "sees", "silhouettes",
    "smoothed_visibility", "visibility",
]  # fmt: skip
