"""Free space for the planning baselines (`lawnmower`, `cvt`): where an agent may drive, what
its camera can see, paths between two points, and the boustrophedon cell decomposition.

Two regions, both shapely geometry built once from the setup (circles and polygons alike):

- the *seen* region F = D minus every obstacle (the cells coverage counts), and
- the *drive* region C = D eroded by `wall_margin` minus every obstacle grown by `inflate`
  (clearance + a margin): where an agent's centre may be planned.

Paths (`FreeSpace.path`): the straight segment when it lies in C, else the shortest path on an
8-connected lattice of C (spacing `LATTICE` m, scipy's Dijkstra), shortened by string pulling
(a vertex is dropped while the chord past it stays in C).

Sight (`FreeSpace.visible`): the hard visibility of `model.occlusion.hidden` (a segment that
meets an occluder is blocked), True everywhere when the scenario has no occlusion.

The decomposition (`boustrophedon_cells`): the boustrophedon cellular decomposition of Choset
(H. Choset, "Coverage of known spaces: the boustrophedon cellular decomposition", Autonomous
Robots 9(3), 2000), built as Fields2Cover's `BoustrophedonDecomposition` builds it from the
trapezoidal one: the region is cut by sweep lines (parallel to the passes) through every vertex
into slabs; the pieces of a slab are trapezoids; a piece is merged with its neighbour in the
next slab when each is the other's only neighbour (no critical point between them). Every cell
is then monotone along the sweep: a line parallel to the passes meets it in one interval, so a
boustrophedon sweep of parallel passes covers it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..model.geometry import FloatArray
from ..model.occlusion import hidden

LATTICE = 0.2
"""Spacing of the path-planning lattice of C [m]."""


def _polygons(geom: Any) -> list[Any]:
    """The polygons of a shapely (Multi)Polygon or GeometryCollection, empty ones dropped."""
    if geom.is_empty:
        return []
    if geom.geom_type == "Polygon":
        return [geom]
    if not hasattr(geom, "geoms"):
        return []
    return [g for part in geom.geoms for g in _polygons(part)]


def obstacle_geometry(circles: FloatArray, polygons: list[Any], grow: float) -> Any:
    """The union of the circles (K, 3) [cx, cy, radius] and the polygons, each grown by
    `grow` [m] (shapely buffers; a circle of radius r becomes the 64-gon circumscribing the
    circle of radius r + grow, so that what lies outside the polygon lies outside the circle)."""
    import shapely

    out = 1.0 / math.cos(math.pi / 64)  # the 64-gon circumscribes the grown circle
    parts = [
        shapely.Point(cx, cy).buffer((rad + grow) * out, quad_segs=16) for cx, cy, rad in circles
    ]
    parts += [p.buffer(grow, quad_segs=8) if grow > 0 else p for p in polygons]
    return shapely.union_all(parts) if parts else shapely.GeometryCollection()


@dataclass
class FreeSpace:
    """The seen region F, the drive region C (module docstring), the planning lattice of C
    and the occluders. Build with `FreeSpace.of_setup`."""

    seen: Any
    drive: Any
    occluders: Any
    nodes: FloatArray
    graph: Any
    cells: dict[tuple[float, ...], list[Any]] = field(default_factory=dict)
    drive_tol: Any = None  # C grown by 1e-7 m: a point computed on C's boundary counts as in C

    def __post_init__(self) -> None:
        import shapely

        self.drive_tol = self.drive.buffer(1e-7)
        shapely.prepare(self.drive_tol)

    @classmethod
    def of_setup(cls, setup: Any, inflate: float, wall_margin: float) -> FreeSpace:
        """F and C of a `world.setup.Setup`: its domain (the polygon, else the grid rectangle),
        its circles and polygon obstacles; C keeps `wall_margin` from the walls and `inflate`
        beyond every obstacle's surface."""
        import shapely

        g = setup.grid
        shapes = setup.shapes
        width, height = g.nx * g.cell, g.ny * g.cell
        domain = shapes.domain if shapes is not None else shapely.box(0.0, 0.0, width, height)
        polys = list(shapes.obstacles) if shapes is not None else []
        circles = np.asarray(setup.obstacles, dtype=float).reshape(-1, 3)
        seen = domain.difference(obstacle_geometry(circles, polys, 0.0))
        drive = domain.buffer(-wall_margin, join_style="mitre").difference(
            obstacle_geometry(circles, polys, inflate)
        )
        shapely.prepare(seen)
        shapely.prepare(drive)
        nodes, graph = _lattice(drive)
        occ = setup.occlusion.occluders if setup.occlusion is not None else None
        return cls(seen, drive, occ, nodes, graph)

    def contains(self, pts: FloatArray) -> np.ndarray:
        """(M,) bool: points (M, 2) in C."""
        import shapely

        p = np.asarray(pts, dtype=float).reshape(-1, 2)
        return np.asarray(shapely.contains_xy(self.drive, p[:, 0], p[:, 1]), dtype=bool)

    def in_seen(self, p: FloatArray) -> bool:
        """Is the point p (2,) in F (in D, outside every obstacle's interior)?"""
        import shapely

        return bool(shapely.intersects_xy(self.seen, float(p[0]), float(p[1])))

    def segment_free(self, a: FloatArray, b: FloatArray) -> bool:
        """Does the segment a-b lie in C?"""
        import shapely

        if abs(a[0] - b[0]) + abs(a[1] - b[1]) < 1e-12:
            return bool(self.contains(np.asarray(a)[None, :])[0])
        return bool(self.drive_tol.covers(shapely.LineString([a, b])))

    def visible(self, q: FloatArray, pts: FloatArray) -> np.ndarray:
        """(M,) bool: the sight segments from q (2,) to the points (M, 2) miss every occluder
        (hard visibility); all True without occlusion."""
        p = np.asarray(pts, dtype=float).reshape(-1, 2)
        if self.occluders is None:
            return np.ones(p.shape[0], dtype=bool)
        inf = math.inf
        box = (-inf, -inf, inf, inf)
        return ~hidden(np.asarray(q, dtype=float), p[:, 0], p[:, 1], self.occluders, box)

    def snap(self, p: FloatArray, strict: bool = False) -> int:
        """Index of the nearest of the 8 lattice nodes nearest to p (2,) that p reaches by
        a segment in C; strict: -1 when none does, else the nearest node."""
        d2 = np.sum((self.nodes - np.asarray(p)[None, :2]) ** 2, axis=1)
        near = np.argsort(d2)[:8]
        for k in near:
            if self.segment_free(np.asarray(p, dtype=float)[:2], self.nodes[k]):
                return int(k)
        return -1 if strict else int(near[0])

    def path(self, a: FloatArray, b: FloatArray) -> FloatArray:
        """(K, 2) corner points of a path from a to b (both included) inside C where it can be:
        the straight segment when it is free, else the lattice's shortest path between the
        nodes nearest to a and b, string-pulled. An end outside C is joined straight to its
        node."""
        from scipy.sparse.csgraph import dijkstra

        a = np.asarray(a, dtype=float)[:2]
        b = np.asarray(b, dtype=float)[:2]
        if self.segment_free(a, b) or self.nodes.shape[0] == 0:
            return np.array([a, b])
        ia, ib = self.snap(a), self.snap(b)
        _, pred = dijkstra(self.graph, indices=ia, return_predecessors=True)
        if ib != ia and pred[ib] < 0:  # not connected: straight (the guard keeps it safe)
            return np.array([a, b])
        chain = [ib]
        while chain[-1] != ia:
            chain.append(int(pred[chain[-1]]))
        pts = np.vstack([a, self.nodes[chain[::-1]], b])
        return self._pull(pts)

    def _pull(self, pts: FloatArray) -> FloatArray:
        """String pulling: from each kept point, jump to the farthest later point that the
        free chord reaches (binary search over a greedy scan)."""
        out = [pts[0]]
        i, m = 0, len(pts)
        while i < m - 1:
            j = m - 1
            while j > i + 1 and not self.segment_free(pts[i], pts[j]):
                j = i + 1 + (j - i - 1) // 2 if j - i > 8 else j - 1
            out.append(pts[j])
            i = j
        return np.array(out)


def _lattice(drive: Any) -> tuple[FloatArray, Any]:
    """Nodes (M, 2) of the LATTICE-spaced points of C and their 8-neighbour graph (a scipy
    CSR matrix of edge lengths; an edge is kept when both ends and its midpoint are in C)."""
    import shapely
    from scipy.sparse import csr_matrix

    if drive.is_empty:
        return np.zeros((0, 2)), csr_matrix((0, 0))
    x0, y0, x1, y1 = drive.bounds
    xs = np.arange(x0, x1 + LATTICE, LATTICE)
    ys = np.arange(y0, y1 + LATTICE, LATTICE)
    gx, gy = np.meshgrid(xs, ys)
    inside = shapely.contains_xy(drive, gx, gy)
    idx = -np.ones(inside.shape, dtype=np.int64)
    idx[inside] = np.arange(int(inside.sum()))
    nodes = np.column_stack([gx[inside], gy[inside]])
    graph = _edges(drive, idx, nodes)
    # keep the largest component: pockets behind necks narrower than the lattice are left
    # out (passes there are dropped, `free_strip_path`; the camera sees them from outside)
    from scipy.sparse.csgraph import connected_components

    _, lab = connected_components(graph, directed=False)
    main = lab == np.argmax(np.bincount(lab))
    idx[inside] = np.where(main, np.cumsum(main) - 1, -1)
    nodes = nodes[main]
    return nodes, _edges(drive, idx, nodes)


def _edges(drive: Any, idx: np.ndarray, nodes: FloatArray) -> Any:
    """The 8-neighbour graph (CSR, edge lengths) of the lattice nodes numbered by idx
    (ny, nx; -1: no node); an edge is kept when its midpoint is in C."""
    import shapely
    from scipy.sparse import csr_matrix

    rows, cols, lens = [], [], []
    ny, nx = idx.shape
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = idx[0 : ny - di, max(0, -dj) : nx - max(0, dj)]
        b = idx[di:ny, max(0, dj) : nx - max(0, -dj)]
        ok = (a >= 0) & (b >= 0)
        ea, eb = a[ok], b[ok]
        mid = 0.5 * (nodes[ea] + nodes[eb])
        keep = shapely.contains_xy(drive, mid[:, 0], mid[:, 1])
        rows.append(ea[keep])
        cols.append(eb[keep])
        lens.append(np.full(int(keep.sum()), LATTICE * math.hypot(di, dj)))
    r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(lens)
    m = nodes.shape[0]
    graph = csr_matrix(
        (np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(m, m)
    )
    return graph


# ------------------------------------------------------------------ decomposition


def boustrophedon_cells(region: Any, along: int = 1, tol: float = 1e-9) -> list[Any]:
    """The boustrophedon cells (shapely Polygons) of a (Multi)Polygon region, for passes
    along axis `along` (1: passes along y, sweep lines x = const; 0: passes along x).

    Slabs between consecutive distinct vertex coordinates on the sweep axis; each slab's
    pieces (region n slab) are trapezoids; pieces of neighbouring slabs that share a stretch of
    their common sweep line are adjacent, and merged when each is the other's only neighbour.
    The cells' interiors are pairwise disjoint and their union is the region."""
    import shapely

    ax = 1 - along  # the sweep axis: cells are cut by lines ax = const
    polys = _polygons(region)
    cells: list[Any] = []
    for poly in polys:
        coords = np.vstack(
            [np.asarray(poly.exterior.coords)] + [np.asarray(r.coords) for r in poly.interiors]
        )
        cuts = np.unique(coords[:, ax])  # exact: a vertex must lie on its cut line
        keep = np.concatenate([[True], np.diff(cuts) > 1e-12])
        cuts = cuts[keep]
        x0, y0, x1, y1 = poly.bounds
        slabs: list[list[Any]] = []
        for lo, hi in itertools.pairwise(cuts):
            box = (
                shapely.box(lo, y0 - 1, hi, y1 + 1)
                if ax == 0
                else shapely.box(x0 - 1, lo, x1 + 1, hi)
            )
            pieces = [p for p in _polygons(poly.intersection(box)) if p.area > tol]
            slabs.append([q for p in pieces for q in _unpinch(p, ax) if q.area > tol])
        # adjacency between slab k and k + 1 along the cut line cuts[k + 1]
        groups: list[list[Any]] = []
        open_of: dict[int, int] = {}  # piece index in the previous slab -> its group
        prev_spans: list[tuple[float, float]] = []
        for k, pieces in enumerate(slabs):
            spans_lo = [_span(p, ax, float(cuts[k])) for p in pieces]
            right: list[list[int]] = [[] for _ in prev_spans]
            left: list[list[int]] = [[] for _ in pieces]
            for a, (a0, a1) in enumerate(prev_spans):
                for b, (b0, b1) in enumerate(spans_lo):
                    if min(a1, b1) - max(a0, b0) > 1e-6:
                        right[a].append(b)
                        left[b].append(a)
            new_open: dict[int, int] = {}
            for b, pb in enumerate(pieces):
                if len(left[b]) == 1 and len(right[left[b][0]]) == 1:
                    gi = open_of[left[b][0]]
                    groups[gi].append(pb)
                else:
                    gi = len(groups)
                    groups.append([pb])
                new_open[b] = gi
            open_of = new_open
            prev_spans = [_span(p, ax, float(cuts[k + 1])) for p in pieces]
        for grp in groups:
            cell = shapely.union_all(grp) if len(grp) > 1 else grp[0]
            cells += _polygons(cell.buffer(0))
    return cells


def _unpinch(piece: Any, ax: int) -> list[Any]:
    """The trapezoids of a slab piece: a hole of a slab piece touches both cut lines or one
    of them at a vertex (an obstacle's extreme point on a cut line), and is split off by a
    line across the slab through a point of the hole (shapely's split)."""
    from shapely.geometry import LineString
    from shapely.ops import split

    if not piece.interiors:
        return [piece]
    c = piece.interiors[0].centroid
    b = piece.bounds
    v = c.x if ax == 1 else c.y
    if ax == 1:
        line = LineString([(v, b[1] - 1), (v, b[3] + 1)])
    else:
        line = LineString([(b[0] - 1, v), (b[2] + 1, v)])
    parts = _polygons(split(piece, line))
    if len(parts) < 2:
        return [piece]
    return [q for p in parts for q in _unpinch(p, ax)]


def _span(p: Any, ax: int, at: float) -> tuple[float, float]:
    """(lo, hi) of the stretch of the cut line (axis ax = at) on the piece's boundary, (0, 0)
    when it touches the line in at most a point."""
    c = np.asarray(p.exterior.coords)
    on = np.abs(c[:, ax] - at) < 1e-9
    if np.count_nonzero(on) < 2:
        return (0.0, 0.0)
    v = c[on, 1 - ax]
    return (float(v.min()), float(v.max()))


def cell_passes(cell: Any, offsets: FloatArray, along: int) -> list[tuple[float, float, float]]:
    """The passes of one cell: (offset c on the sweep axis, lo, hi along the pass) for each
    offset in `offsets` (sorted) that meets the cell; one pass at the cell's middle when none
    does. A pass is the longest stretch of the line (sweep axis = c) inside the cell."""
    import shapely

    ax = 1 - along
    b = cell.bounds
    c_lo, c_hi = (b[0], b[2]) if ax == 0 else (b[1], b[3])
    inside = [float(c) for c in offsets if c_lo + 1e-6 < c < c_hi - 1e-6]
    if not inside:
        inside = [0.5 * (c_lo + c_hi)]
    out: list[tuple[float, float, float]] = []
    for c in inside:
        if ax == 0:
            line = shapely.LineString([(c, b[1] - 1), (c, b[3] + 1)])
        else:
            line = shapely.LineString([(b[0] - 1, c), (b[2] + 1, c)])
        seg = cell.intersection(line)
        parts = [seg] if seg.geom_type == "LineString" else list(getattr(seg, "geoms", []))
        parts = [p for p in parts if p.geom_type == "LineString" and p.length > 0]
        if not parts:
            continue
        best = max(parts, key=lambda p: p.length)
        v = np.asarray(best.coords)[:, along]
        out.append((c, float(v.min()), float(v.max())))
    return out


__all__ = [
    "LATTICE",
    "FreeSpace",
    "boustrophedon_cells",
    "cell_passes",
    "obstacle_geometry",
]
