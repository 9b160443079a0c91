"""Polygon geometry as flat edge arrays: what the guard, perception and the recorder ask of
polygons every step, in NumPy (the compiled twin of the guard, `kernels.safety`, takes the same
arrays, since it cannot call shapely; docs/shapes.md).

`ShapeArrays` holds the domain's walls and each polygon obstacle's edges; the functions answer
point-in-polygon (even-odd crossings), distances to edges, the signed gap to each obstacle,
the nearest surface point and the first crossing of a chord. Pure geometry: no run state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .geometry import FloatArray

if TYPE_CHECKING:
    from shapely.geometry import Polygon


def ring_edges(ring: FloatArray) -> FloatArray:
    """(n, 4) edges [x0, y0, x1, y1] of a closed ring given as (n, 2), first vertex once."""
    return np.column_stack([ring, np.roll(ring, -1, axis=0)])


def rings_of(poly: Polygon) -> list[FloatArray]:
    """Exterior then interior rings of `poly` as (n, 2) arrays (closing vertex dropped)."""
    out = [np.asarray(poly.exterior.coords, dtype=float)[:-1]]
    out += [np.asarray(r.coords, dtype=float)[:-1] for r in poly.interiors]
    return out


@dataclass(frozen=True)
class ShapeArrays:
    """The shapes as flat edge arrays for per-step tests (NumPy and compiled).

    walls: (E, 4) [x0, y0, x1, y1] edges of the domain's boundary and holes (empty when D is
    the grid rectangle without holes); poly_edges: (F, 4) edges of the polygon obstacles,
    polygon k owning rows poly_start[k]:poly_start[k + 1]; poly_start: (P + 1,) int64.
    """

    walls: FloatArray
    poly_edges: FloatArray
    poly_start: np.ndarray

    @classmethod
    def empty(cls) -> ShapeArrays:
        return cls(np.zeros((0, 4)), np.zeros((0, 4)), np.zeros(1, dtype=np.int64))

    @property
    def n_polygons(self) -> int:
        return int(self.poly_start.size - 1)

    def astuple(self) -> tuple[FloatArray, FloatArray, np.ndarray]:
        return self.walls, self.poly_edges, self.poly_start


def inside_edges(points: FloatArray, edges: FloatArray) -> np.ndarray:
    """(N,) even-odd (crossing-number) test of (N, >= 2) points against the closed rings whose
    edges are `edges` (E, 4): inside the domain and outside its holes, or inside a polygon."""
    x = points[:, 0:1]
    y = points[:, 1:2]
    x0, y0, x1, y1 = (edges[None, :, k] for k in range(4))
    straddle = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = (x1 - x0) * (y - y0) / (y1 - y0) + x0
    cross = straddle & (x < xc)
    return np.asarray(np.count_nonzero(cross, axis=1) % 2 == 1)


def edge_distances(points: FloatArray, edges: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(N, E) distances from points (N, >= 2) to edges (E, 4) and (N, E, 2) nearest points."""
    px = points[:, 0:1]
    py = points[:, 1:2]
    x0, y0, x1, y1 = (edges[None, :, k] for k in range(4))
    ex, ey = x1 - x0, y1 - y0
    ll = ex * ex + ey * ey
    t = np.clip(((px - x0) * ex + (py - y0) * ey) / np.where(ll > 0, ll, 1.0), 0.0, 1.0)
    nx_, ny_ = x0 + t * ex, y0 + t * ey
    return np.hypot(px - nx_, py - ny_), np.stack([nx_, ny_], axis=-1)


def polygon_gaps(points: FloatArray, arrays: ShapeArrays) -> FloatArray:
    """(N, P) signed distances from points (N, >= 2) to the polygon obstacles' surfaces:
    positive outside, negative inside (the polygon analogue of `safety.obstacle_gaps`)."""
    n, npoly = points.shape[0], arrays.n_polygons
    out = np.empty((n, npoly))
    if not npoly or not n:
        return out
    dist, _ = edge_distances(points, arrays.poly_edges)
    for k in range(npoly):
        a, b = int(arrays.poly_start[k]), int(arrays.poly_start[k + 1])
        d = dist[:, a:b].min(axis=1)
        inside = inside_edges(points, arrays.poly_edges[a:b])
        out[:, k] = np.where(inside, -d, d)
    return out


def nearest_points(points: FloatArray, arrays: ShapeArrays) -> tuple[FloatArray, FloatArray]:
    """(N, P, 2) nearest surface point of each polygon obstacle to each point and (N, P) their
    distances."""
    n, npoly = points.shape[0], arrays.n_polygons
    near = np.empty((n, npoly, 2))
    dmin = np.empty((n, npoly))
    if not npoly or not n:
        return near, dmin
    dist, pts = edge_distances(points, arrays.poly_edges)
    rows = np.arange(n)
    for k in range(npoly):
        a, b = int(arrays.poly_start[k]), int(arrays.poly_start[k + 1])
        j = a + np.argmin(dist[:, a:b], axis=1)
        near[:, k] = pts[rows, j]
        dmin[:, k] = dist[rows, j]
    return near, dmin


def first_crossing(p0: FloatArray, p1: FloatArray, edges: FloatArray) -> FloatArray:
    """(N,) smallest t in [0, 1] at which the segment p0 + t (p1 - p0) meets an edge (E, 4),
    or 2.0 where it meets none (parallel edges are ignored: the end-point test covers them)."""
    n = p0.shape[0]
    if not edges.size or not n:
        return np.full(n, 2.0)
    dx = (p1[:, 0] - p0[:, 0])[:, None]
    dy = (p1[:, 1] - p0[:, 1])[:, None]
    ex = (edges[:, 2] - edges[:, 0])[None, :]
    ey = (edges[:, 3] - edges[:, 1])[None, :]
    ax_ = edges[None, :, 0] - p0[:, 0:1]
    ay_ = edges[None, :, 1] - p0[:, 1:2]
    den = dx * ey - dy * ex
    ok = den != 0.0
    safe = np.where(ok, den, 1.0)
    t = (ax_ * ey - ay_ * ex) / safe
    s = (ax_ * dy - ay_ * dx) / safe
    hit = ok & (t >= 0.0) & (t <= 1.0) & (s >= 0.0) & (s <= 1.0)
    return np.asarray(np.where(hit, t, 2.0).min(axis=1))


__all__ = [
    "ShapeArrays",
    "edge_distances",
    "first_crossing",
    "inside_edges",
    "nearest_points",
    "polygon_gaps",
    "ring_edges",
    "rings_of",
]
