"""Polygonal obstacles and non-convex domains with holes (docs/shapes.md).

The grid stays the rectangle [0, width] x [0, height] of `domain.cell` cells. A scenario may
give the domain D a polygonal boundary (`domain.boundary`, or a GeoJSON file,
`domain.geojson`), holes (`domain.holes`) and polygonal obstacles (`obstacles.polygons`, and
the GeoJSON's obstacle features). `Shapes` holds them as shapely polygons, validated once
(`build_shapes`), and

- rasterises them once onto the grid (`Shapes.rasterise`: a cell is in D when its centre lies in
  the closed domain polygon and not inside a polygon obstacle; circles as before);
- answers the true-shape questions of the run: inside the domain (`inside_domain`), the signed
  distance from a point to each polygon obstacle (`polygon_gaps`), the nearest surface point
  (`nearest_points`), whether a segment crosses a wall (`first_crossing`);
- carries the same geometry as flat edge arrays (`ShapeArrays`) for the guard and its compiled
  twin (`guard_kernel`), which cannot call shapely;
- lists every closed ring (`Shapes.rings`) for visibility (occlusion).

Pure geometry: no run state.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .edges import ShapeArrays, inside_edges, polygon_gaps, ring_edges, rings_of
from .geometry import FloatArray

if TYPE_CHECKING:  # shapely loads in the functions that use it: runs without polygons
    from shapely.geometry import Polygon  # (and `anisocov validate`) never import it

GeoPolygons = tuple[str, "Polygon | None", "list[Polygon]"]
"""The polygons of a GeoJSON file: (its name for messages, the domain polygon or None, the
obstacle polygons)."""

ROLE_BOUNDARY, ROLE_HOLE, ROLE_OBSTACLE = 0, 1, 2
"""Kinds of ring (`Shapes.ring_roles`, the dataset's `polygon_ring_role`)."""

MAX_COORDINATE = 1e9
"""Largest |x| or |y| of a vertex [m]: far beyond any grid (domain.width <= 1e5) and small
enough that squared distances stay finite (1e308 overflowed them)."""


@dataclass(frozen=True, slots=True)
class InputLimits:
    """Bounds on the polygonal input, the `[limits]` keys of the same names (their defaults;
    a scenario's `limits` section can stand in for this class): max_geojson_bytes: size of the
    GeoJSON file; max_vertices: vertices of all polygons (inline and GeoJSON); max_features:
    polygons of the GeoJSON file (each part of a MultiPolygon counts)."""

    max_geojson_bytes: int = 50_000_000
    max_vertices: int = 250_000
    max_features: int = 10_000


DEFAULT_LIMITS = InputLimits()


class ShapeError(ValueError):
    """Geometry that cannot be used; the message names what is wrong and what is allowed."""


# ----------------------------------------------------------------------------- parsing


def polygon_from_vertices(vertices: Sequence[Sequence[float]], what: str) -> Polygon:
    """A valid shapely polygon from a vertex list [[x, y], ...] (closing vertex optional).

    `what` names the key in messages ("obstacles.polygons[2]"). Refuses fewer than 3 distinct
    vertices, non-finite coordinates, zero area and self-intersections (shapely's
    `explain_validity` says where)."""
    from shapely.geometry import Polygon

    pts = [tuple(float(c) for c in v) for v in vertices]
    if any(len(p) != 2 for p in pts):
        raise ShapeError(f"{what}: every vertex must be [x, y], got {list(vertices)[:4]!r}...")
    if len(pts) > 1 and pts[0] == pts[-1]:
        pts = pts[:-1]
    if len(set(pts)) < 3:
        raise ShapeError(
            f"{what}: a polygon needs at least 3 distinct vertices [x, y], got {len(set(pts))}"
        )
    if not all(math.isfinite(c) and abs(c) <= MAX_COORDINATE for p in pts for c in p):
        raise ShapeError(
            f"{what}: vertices must be finite numbers of at most {MAX_COORDINATE:g} m in magnitude"
        )
    poly = Polygon(pts)
    return checked_polygon(poly, what)


@contextmanager
def quiet_geometry() -> Iterator[None]:
    """Shapely's and NumPy's RuntimeWarnings (overflow, invalid value) silenced: geometry
    that causes them is refused with one ShapeError, which says what is wrong."""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        yield


def checked_polygon(poly: Polygon, what: str) -> Polygon:
    """`poly` if it is a valid polygon of positive area, else ShapeError naming the problem."""
    import shapely
    from shapely.validation import explain_validity

    if not poly.is_valid:
        raise ShapeError(
            f"{what}: not a simple polygon ({explain_validity(poly)}); the edges must not "
            "cross or touch each other (list the vertices in order around the polygon)"
        )
    if poly.area <= 0.0:
        raise ShapeError(f"{what}: the polygon has zero area")
    return shapely.geometry.polygon.orient(poly, 1.0)


def check_coordinates(geom: Any, what: str) -> None:
    """Every coordinate of `geom` finite and at most MAX_COORDINATE in magnitude."""
    import shapely

    xy = shapely.get_coordinates(geom)
    if xy.size and not (np.all(np.isfinite(xy)) and np.abs(xy).max() <= MAX_COORDINATE):
        raise ShapeError(
            f"{what}: vertices must be finite numbers of at most {MAX_COORDINATE:g} m in magnitude"
        )


# ------------------------------------------------------------------------------ Shapes


@dataclass(frozen=True)
class Shapes:
    """The polygonal geometry of a scenario (validated; docs/shapes.md).

    domain: the domain polygon with its holes (the grid rectangle when no boundary is given);
    custom_domain: a boundary or holes were given (else the rectangle tests of today apply);
    obstacles: polygon obstacles (no holes of their own are needed; interiors are kept).
    """

    width: float
    height: float
    domain: Polygon
    custom_domain: bool
    obstacles: tuple[Polygon, ...]
    arrays: ShapeArrays = field(repr=False)

    @classmethod
    def make(
        cls, width: float, height: float, domain: Polygon | None, obstacles: Sequence[Polygon]
    ) -> Shapes:
        import shapely

        rect = shapely.box(0.0, 0.0, width, height)
        custom = domain is not None
        dom = shapely.geometry.polygon.orient(domain, 1.0) if domain is not None else rect
        walls = np.vstack([ring_edges(r) for r in rings_of(dom)]) if custom else np.zeros((0, 4))
        edges = [np.vstack([ring_edges(r) for r in rings_of(p)]) for p in obstacles]
        start = np.zeros(len(edges) + 1, dtype=np.int64)
        start[1:] = np.cumsum([e.shape[0] for e in edges])
        poly_edges = np.vstack(edges) if edges else np.zeros((0, 4))
        arrays = ShapeArrays(np.ascontiguousarray(walls), np.ascontiguousarray(poly_edges), start)
        shapely.prepare(dom)
        for p in obstacles:
            shapely.prepare(p)
        return cls(float(width), float(height), dom, custom, tuple(obstacles), arrays)

    def __getstate__(self) -> dict[str, Any]:
        """Pickled as rings of NumPy arrays (a checkpoint admits no shapely class)."""
        return {
            "width": self.width,
            "height": self.height,
            "domain": rings_of(self.domain) if self.custom_domain else None,
            "obstacles": [rings_of(p) for p in self.obstacles],
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        from shapely.geometry import Polygon

        dom = state["domain"]
        made = Shapes.make(
            state["width"],
            state["height"],
            Polygon(dom[0], dom[1:]) if dom is not None else None,
            [Polygon(r[0], r[1:]) for r in state["obstacles"]],
        )
        for name in ("width", "height", "domain", "custom_domain", "obstacles", "arrays"):
            object.__setattr__(self, name, getattr(made, name))

    # ---------------------------------------------------------------- for the occlusion

    def rings(self) -> list[FloatArray]:
        """Every closed ring, (n, 2) float arrays with the first vertex not repeated: each
        polygon obstacle's exterior (and interiors), then the domain's boundary and holes when
        D is not the plain rectangle. Roles in `ring_roles()`."""
        out: list[FloatArray] = []
        for p in self.obstacles:
            out += rings_of(p)
        if self.custom_domain:
            out += rings_of(self.domain)
        return out

    def ring_roles(self) -> list[int]:
        """ROLE_OBSTACLE / ROLE_BOUNDARY / ROLE_HOLE of each ring of `rings()`, in order."""
        roles: list[int] = []
        for p in self.obstacles:
            roles += [ROLE_OBSTACLE] * (1 + len(p.interiors))
        if self.custom_domain:
            roles += [ROLE_BOUNDARY] + [ROLE_HOLE] * len(self.domain.interiors)
        return roles

    # --------------------------------------------------------------------- raster

    def rasterise(self, xs: FloatArray, ys: FloatArray) -> np.ndarray:
        """(ny, nx) bool: cell centres (xs (nx,), ys (ny,)) in the closed domain polygon and
        outside every polygon obstacle (a centre on an obstacle's edge stays in D, as a centre
        on a circle does)."""
        import shapely

        gx, gy = np.meshgrid(xs, ys)
        mask = np.ones(gx.shape, dtype=bool)
        if self.custom_domain:
            mask &= shapely.intersects_xy(self.domain, gx, gy)
        for p in self.obstacles:  # only the centres in p's bounding box can be inside p
            x0, y0, x1, y1 = p.bounds
            c0, c1 = np.searchsorted(xs, x0, "left"), np.searchsorted(xs, x1, "right")
            r0, r1 = np.searchsorted(ys, y0, "left"), np.searchsorted(ys, y1, "right")
            if c0 < c1 and r0 < r1:
                box = (slice(r0, r1), slice(c0, c1))
                mask[box] &= ~shapely.contains_xy(p, gx[box], gy[box])
        return mask

    # ------------------------------------------------------------------ point tests

    def inside_domain(self, points: FloatArray) -> np.ndarray:
        """(N,) points (N, >= 2) inside the domain polygon (holes excluded), by the same
        even-odd edge test the guard uses; the rectangle's test when D is the rectangle."""
        x, y = points[:, 0], points[:, 1]
        rect = (x >= 0) & (x <= self.width) & (y >= 0) & (y <= self.height)
        if not self.custom_domain:
            return np.asarray(rect)
        return np.asarray(rect & inside_edges(points, self.arrays.walls))

    def wall_distance(self, points: FloatArray) -> FloatArray:
        """(N,) distance from each point to the domain's boundary and holes (the rectangle's
        sides when D is the rectangle)."""
        import shapely

        return np.asarray(shapely.distance(self.domain.boundary, shapely.points(points[:, :2])))

    def admits_indexed(
        self, points: FloatArray, wall_margin: float, clearance: float
    ) -> np.ndarray:
        """`admits`, point for point the same answer, in time that grows with log(edges)
        instead of edges (for placing starts and seeded obstacles among many polygons or
        along a long boundary).

        R-trees (`_index`) of short runs of edges give each point's distance to the nearest
        wall and to the nearest polygon obstacle's edge, computed by GEOS, up to the
        threshold; a point farther than that from every obstacle edge is inside an obstacle
        only if GEOS's point-in-polygon test says so. Where a distance is farther than `_pad`
        from its threshold the answer follows from it (`admits`' arithmetic and GEOS's differ
        by rounding only, far below the pad); the few points within the pad of a threshold
        are answered by `admits`' own tests."""
        import shapely

        pts = np.asarray(points, dtype=float)[:, :2]
        ok = np.ones(pts.shape[0], dtype=bool)
        if not pts.shape[0]:
            return ok
        index = self._index
        geoms = shapely.points(pts)
        if self.custom_domain:
            ok &= shapely.contains_xy(self.domain, pts[:, 0], pts[:, 1])
            far, _ = self._beyond(
                index.walls, geoms, pts, wall_margin, lambda q: self.wall_distance(q) > wall_margin
            )
            ok &= far
        if self.obstacles:
            far, exact = self._beyond(
                index.edges,
                geoms,
                pts,
                clearance,
                lambda q: np.all(polygon_gaps(q, self.arrays) > clearance, axis=1),
            )
            ok &= far
            unsure = far & ~exact  # far from every edge: outside, unless inside an obstacle
            pt, poly = index.boxes.query(geoms[unsure])  # obstacles whose box holds the point
            if pt.size:
                rows = np.flatnonzero(unsure)[pt]
                inside = shapely.contains_xy(index.polygons[poly], pts[rows, 0], pts[rows, 1])
                ok[rows[inside]] = False
        return ok

    def _beyond(
        self,
        tree: Any,
        geoms: np.ndarray,
        pts: FloatArray,
        threshold: float,
        exact: Any,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(N,) distance to the nearest item of the R-tree > threshold, decided by `exact`
        within the pad of it, and (N,) where `exact` decided. The search ends at
        threshold + pad: a point with nothing that close passes at once."""
        pad = self._pad(pts, threshold)
        hit, dist = tree.query_nearest(
            geoms, max_distance=threshold + pad, return_distance=True, all_matches=False
        )
        near = np.full(pts.shape[0], np.inf)
        near[hit[0]] = dist
        out = near > threshold + pad
        close = np.abs(near - threshold) <= pad
        if np.any(close):
            out[close] = exact(pts[close])
        return out, close

    def _pad(self, pts: FloatArray, threshold: float) -> float:
        """The band around a threshold [m] where rounding could tell GEOS's distances from
        `admits`' ones: 1e-9 of the largest coordinate (both err by a few 1e-16 of it)."""
        scale = max(1.0, self.width, self.height, float(np.abs(pts).max()), abs(threshold))
        return 1e-9 * scale

    @functools.cached_property
    def _index(self) -> _ShapeIndex:
        return _ShapeIndex.build(self)

    def admits(self, points: FloatArray, wall_margin: float, clearance: float) -> np.ndarray:
        """(N,) points inside D farther than wall_margin from every wall (only checked when D is
        not the rectangle: the rectangle's margins stay with their callers) and farther than
        clearance from every polygon obstacle (strictly, like the circles' rule)."""
        import shapely

        pts = np.asarray(points, dtype=float)[:, :2]
        ok = np.ones(pts.shape[0], dtype=bool)
        if self.custom_domain:
            ok &= shapely.contains_xy(self.domain, pts[:, 0], pts[:, 1])
            ok &= self.wall_distance(pts) > wall_margin
        if self.obstacles:
            ok &= np.all(polygon_gaps(pts, self.arrays) > clearance, axis=1)
        return ok


_RUN = 32
"""Edges per R-tree item of `_ShapeIndex` (a run of consecutive edges of one ring): fewer items
to search than single edges, few edges to measure in each."""


def _edge_runs(rings: list[FloatArray]) -> list[Any]:
    """LineStrings of up to _RUN consecutive edges of each closed ring ((n, 2), first vertex
    not repeated): together exactly the rings' edges."""
    from shapely.geometry import LineString

    out = []
    for ring in rings:
        closed = np.vstack([ring, ring[:1]])
        out += [LineString(closed[a : a + _RUN + 1]) for a in range(0, ring.shape[0], _RUN)]
    return out


@dataclass(frozen=True)
class _ShapeIndex:
    """R-trees (shapely STRtree) of a `Shapes` for `admits_indexed`: walls: runs of the domain's
    boundary and hole edges (None when D is the rectangle); edges: runs of the polygon
    obstacles' edges; boxes: the obstacles' bounding boxes, polygons: the obstacles (prepared),
    in the order of `Shapes.obstacles` (None without obstacles)."""

    walls: Any
    edges: Any
    boxes: Any
    polygons: Any

    @classmethod
    def build(cls, shapes: Shapes) -> _ShapeIndex:
        import shapely

        walls = edges = boxes = polygons = None
        if shapes.custom_domain:
            walls = shapely.STRtree(_edge_runs(rings_of(shapes.domain)))
        if shapes.obstacles:
            edges = shapely.STRtree(_edge_runs([r for p in shapes.obstacles for r in rings_of(p)]))
            polygons = np.array(shapes.obstacles, dtype=object)
            shapely.prepare(polygons)
            boxes = shapely.STRtree(polygons)
        return cls(walls, edges, boxes, polygons)


# ------------------------------------------------------------------- from a scenario


def build_shapes(
    width: float,
    height: float,
    boundary: Sequence[Sequence[float]] | None,
    holes: Sequence[Sequence[Sequence[float]]],
    geojson: GeoPolygons | None,
    polygons: Sequence[Sequence[Sequence[float]]],
    limits: Any = DEFAULT_LIMITS,
) -> Shapes | None:
    """The validated `Shapes` of the scenario keys, or None when none is given (the grid
    rectangle and circles only: today's code paths). ShapeError names the key and problem.
    geojson: the polygons of `domain.geojson`, as `config.geojson.read_geojson` read them;
    limits: `InputLimits` or a scenario's `[limits]` (all vertices)."""
    if boundary is None and not holes and geojson is None and not polygons:
        return None
    inline = (
        (len(boundary) if boundary is not None else 0)
        + sum(len(h) for h in holes)
        + sum(len(p) for p in polygons)
    )
    if inline > limits.max_vertices:
        raise ShapeError(
            f"domain.boundary, domain.holes and obstacles.polygons have {inline:,} vertices; "
            f"allowed: at most limits.max_vertices = {limits.max_vertices:,} (simplify the "
            "polygons, or raise limits.max_vertices)"
        )
    with quiet_geometry():
        return _build_shapes(width, height, boundary, holes, geojson, polygons, limits, inline)


def _build_shapes(
    width: float,
    height: float,
    boundary: Sequence[Sequence[float]] | None,
    holes: Sequence[Sequence[Sequence[float]]],
    geojson: GeoPolygons | None,
    polygons: Sequence[Sequence[Sequence[float]]],
    limits: Any,
    inline: int,
) -> Shapes:
    import shapely
    from shapely.geometry import Polygon

    domain: Polygon | None = None
    obstacles: list[Polygon] = []
    if boundary is not None and geojson is not None:
        raise ShapeError("domain.boundary and domain.geojson both give the domain; use one of them")
    if boundary is not None:
        domain = polygon_from_vertices(boundary, "domain.boundary")
    if geojson is not None:
        name, domain, obstacles = geojson
        obstacles = list(obstacles)
        read = int(shapely.get_num_coordinates([domain, *obstacles]).sum())
        if inline + read > limits.max_vertices:
            raise ShapeError(
                f"domain.geojson '{name}' ({read:,} vertices) with domain.holes and "
                f"obstacles.polygons ({inline:,}) has {inline + read:,} vertices; allowed: at "
                f"most limits.max_vertices = {limits.max_vertices:,} (simplify the polygons, "
                "or raise limits.max_vertices)"
            )
    rect = shapely.box(0.0, 0.0, width, height)
    if domain is not None and not rect.buffer(1e-9 * max(width, height)).covers(domain):
        x0, y0, x1, y1 = domain.bounds
        raise ShapeError(
            f"the domain polygon (bounds x {x0:g}..{x1:g}, y {y0:g}..{y1:g}) must lie inside the "
            f"grid rectangle [0, {width:g}] x [0, {height:g}] (domain.width, domain.height)"
        )
    outer = domain if domain is not None else rect
    hole_polys = [polygon_from_vertices(h, f"domain.holes[{k}]") for k, h in enumerate(holes)]
    shell = Polygon(outer.exterior)
    for k, hp in enumerate(hole_polys):
        if not shell.contains_properly(hp):
            raise ShapeError(
                f"domain.holes[{k}] must lie strictly inside the domain's boundary (it may not "
                "touch or cross it)"
            )
    if hole_polys:
        merged = shell.difference(
            shapely.union_all(hole_polys + [Polygon(r) for r in outer.interiors])
        )
        if not isinstance(merged, Polygon):
            raise ShapeError(
                "domain.holes split the domain into several parts; the domain must stay one "
                "connected polygon"
            )
        domain = merged
    for k, hp in enumerate(hole_polys):
        for j in range(k):
            if hp.intersects(hole_polys[j]):
                raise ShapeError(
                    f"domain.holes[{k}] overlaps domain.holes[{j}]; holes may not touch"
                )
    start = len(obstacles)
    obstacles += [
        polygon_from_vertices(p, f"obstacles.polygons[{k}]") for k, p in enumerate(polygons)
    ]
    dom = domain if domain is not None else rect
    shapely.prepare(dom)  # many obstacles: each test below is then a quick indexed one
    for k, p in enumerate(obstacles):
        name = f"obstacles.polygons[{k - start}]" if k >= start else f"GeoJSON obstacle {k}"
        inside = dom.contains(p)  # then the overlap is p itself, of positive area
        if not inside and (not dom.intersects(p) or dom.intersection(p).area <= 0.0):
            raise ShapeError(
                f"{name} lies entirely outside the domain D (or in a hole); an obstacle must "
                "overlap D"
            )
    return Shapes.make(width, height, domain, obstacles)


def check_starts(shapes: Shapes, poses: Sequence[Sequence[float]], clearance: float) -> None:
    """Explicit start poses must be inside D (not in a hole, not past a wall) and farther than
    clearance from every polygon obstacle (as from circles); ShapeError names the first bad
    one."""
    import shapely
    from shapely.geometry import Polygon

    if not poses:
        return
    pts = np.array([[p[0], p[1]] for p in poses], dtype=float)
    inside = shapely.contains_xy(shapes.domain, pts[:, 0], pts[:, 1])
    gaps = polygon_gaps(pts, shapes.arrays)
    for k, (x, y) in enumerate(pts.tolist()):
        if shapes.custom_domain and not inside[k]:
            where = (
                "in a hole of"
                if Polygon(shapes.domain.exterior).contains(shapely.Point(x, y))
                else "outside"
            )
            raise ShapeError(
                f"agents.poses[{k}] = ({x}, {y}) is {where} the domain polygon; agents must "
                "start inside D"
            )
        for j in range(gaps.shape[1]):
            if gaps[k, j] <= clearance:
                what = (
                    "inside"
                    if gaps[k, j] < 0
                    else "within obstacles.clearance = " + str(clearance) + " of"
                )
                raise ShapeError(
                    f"agents.poses[{k}] = ({x}, {y}) is {what} polygon obstacle {j} (gap "
                    f"{gaps[k, j]:.3f} m); agents must start farther than the clearance from it"
                )


def check_circles(shapes: Shapes, circles: Sequence[tuple[float, float, float]]) -> None:
    """Circles must overlap D (the domain polygon minus holes)."""
    import shapely

    if not shapes.custom_domain:
        return
    for k, (x, y, r) in enumerate(circles):
        if shapes.domain.intersection(shapely.Point(x, y).buffer(r)).area <= 0.0:
            raise ShapeError(
                f"obstacles.circles[{k}] = (x {x}, y {y}, radius {r}) lies entirely outside the "
                "domain polygon (or in a hole); an obstacle must overlap D"
            )


__all__ = [
    "DEFAULT_LIMITS",
    "MAX_COORDINATE",
    "ROLE_BOUNDARY",
    "ROLE_HOLE",
    "ROLE_OBSTACLE",
    "GeoPolygons",
    "InputLimits",
    "ShapeError",
    "Shapes",
    "build_shapes",
    "check_circles",
    "check_coordinates",
    "check_starts",
    "checked_polygon",
    "polygon_from_vertices",
    "quiet_geometry",
]
