"""Polygonal geometry of a scenario read from its keys and its GeoJSON file (docs/shapes.md).

`read_geojson` reads `domain.geojson` as a bounded input (only a regular file, at most
`limits.max_geojson_bytes`, nesting, features and vertices counted before shapely builds
anything) into polygons; `scenario_shapes` turns a scenario's inline polygons and that file
into the validated `model.shapes.Shapes` (`model.shapes.build_shapes`). Reading the file is
loading, so it is here, in the configuration; the geometry itself is pure math in `model`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..model.shapes import (
    DEFAULT_LIMITS,
    GeoPolygons,
    ShapeError,
    Shapes,
    build_shapes,
    check_coordinates,
    checked_polygon,
    quiet_geometry,
)
from .inputs import InputError, read_bounded

if TYPE_CHECKING:  # shapely loads in the functions that use it
    from shapely.geometry import Polygon

GEOJSON_DOMAIN_ROLES = ("domain",)
"""`properties.role` of the GeoJSON feature that is the domain."""
GEOJSON_OBSTACLE_ROLES = ("obstacle", "building")
"""`properties.role` of GeoJSON features that become polygon obstacles."""

GEOJSON_MAX_DEPTH = 64
"""Deepest nesting of arrays and objects in a GeoJSON file (a MultiPolygon feature in a
FeatureCollection nests 7 levels)."""


def _too_deep(data: Any, limit: int) -> bool:
    """Does `data` (parsed JSON) nest arrays and objects deeper than `limit`? (no recursion)"""
    stack: list[tuple[Any, int]] = [(data, 1)]
    while stack:
        node, depth = stack.pop()
        children = node.values() if isinstance(node, dict) else node
        if depth > limit:
            return True
        stack.extend((c, depth + 1) for c in children if isinstance(c, dict | list))
    return False


def _parts_and_vertices(gtype: str, coords: Any) -> tuple[int, int]:
    """(polygons, positions) that a Polygon or MultiPolygon's coordinates declare, counted
    before shapely reads them (malformed nesting counts as what it holds: shapely refuses it)."""
    polys = [coords] if gtype == "Polygon" else coords if isinstance(coords, list) else []
    vertices = 0
    for poly in polys:
        if isinstance(poly, list):
            vertices += sum(len(ring) for ring in poly if isinstance(ring, list))
    return len(polys), vertices


def _features(data: dict[str, Any], what: str, limits: Any) -> list[tuple[str, str, str, Any]]:
    """The features of a parsed GeoJSON object as (where, role, geometry type, geometry),
    each checked for its role and type, and counted (features, polygons, vertices) against
    `limits` before shapely reads any of them."""
    kind = data["type"]
    if kind == "FeatureCollection":
        feats = data.get("features")
        if not isinstance(feats, list):
            raise ShapeError(f"{what}: a FeatureCollection needs a list 'features'")
    elif kind == "Feature":
        feats = [data]
    else:
        feats = [{"type": "Feature", "properties": {"role": "domain"}, "geometry": data}]
    if len(feats) > limits.max_features:
        raise ShapeError(
            f"{what} has {len(feats):,} features; allowed: at most limits.max_features = "
            f"{limits.max_features:,} (a smaller file, or raise limits.max_features)"
        )
    checked = []
    n_polys = n_vertices = 0
    for k, f in enumerate(feats):
        where = f"{what} feature {k}"
        if not isinstance(f, dict) or f.get("type") != "Feature":
            raise ShapeError(f"{where}: not a GeoJSON Feature")
        props = f.get("properties") or {}
        role = props.get("role") if isinstance(props, dict) else None
        if role is None and len(feats) == 1:
            role = "domain"
        allowed = (*GEOJSON_DOMAIN_ROLES, *GEOJSON_OBSTACLE_ROLES)
        if role not in allowed:
            raise ShapeError(
                f"{where}: properties.role = {role!r}; allowed: {', '.join(map(repr, allowed))}"
            )
        geom = f.get("geometry")
        gtype = geom.get("type") if isinstance(geom, dict) else None
        if gtype not in ("Polygon", "MultiPolygon"):
            raise ShapeError(
                f"{where}: geometry is a {gtype}; only Polygon (and MultiPolygon for "
                "obstacles) are accepted"
            )
        coords = geom.get("coordinates") if isinstance(geom, dict) else None
        polys, vertices = _parts_and_vertices(str(gtype), coords)
        n_polys, n_vertices = n_polys + polys, n_vertices + vertices
        checked.append((where, role, gtype, geom))
    if n_polys > limits.max_features:
        raise ShapeError(
            f"{what} has {n_polys:,} polygons (each part of a MultiPolygon counts); allowed: at "
            f"most limits.max_features = {limits.max_features:,} (a smaller file, or raise "
            "limits.max_features)"
        )
    if n_vertices > limits.max_vertices:
        raise ShapeError(
            f"{what} has {n_vertices:,} vertices; allowed: at most limits.max_vertices = "
            f"{limits.max_vertices:,} (simplify the polygons, or raise limits.max_vertices)"
        )
    return checked


def read_geojson(
    path: str | Path, limits: Any = DEFAULT_LIMITS
) -> tuple[Polygon | None, list[Polygon]]:
    """(domain polygon or None, obstacle polygons) of a GeoJSON file (docs/shapes.md).

    Accepted: a Polygon (the domain, its interior rings holes); a Feature or FeatureCollection
    whose features carry `properties.role`: at most one "domain" feature (a Polygon) and any
    number of "obstacle" or "building" features (Polygon or MultiPolygon, each part one
    obstacle). A FeatureCollection of one feature without a role takes it as the domain.
    Coordinates are metres in the scenario's frame (no map projection is applied).

    Sized before it is read (`limits`: `InputLimits` or a scenario's `[limits]`): only a
    regular file of at most max_geojson_bytes is read; nesting deeper than GEOJSON_MAX_DEPTH,
    more than max_features polygons or more than max_vertices vertices are refused before
    shapely builds anything."""
    from shapely.geometry import MultiPolygon, shape

    what = f"domain.geojson '{path}'"
    try:
        raw = read_bounded(
            path, limits.max_geojson_bytes, f"{what}: file", "limits.max_geojson_bytes"
        )
    except InputError as err:
        raise ShapeError(str(err)) from None
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ShapeError(f"{what}: cannot be read as GeoJSON ({err})") from None
    except RecursionError:
        data = None
    if data is None or _too_deep(data, GEOJSON_MAX_DEPTH):
        raise ShapeError(
            f"{what}: arrays and objects nest deeper than {GEOJSON_MAX_DEPTH} levels; GeoJSON "
            "needs 7"
        )
    if not isinstance(data, dict) or "type" not in data:
        raise ShapeError(f"{what}: not a GeoJSON object (no 'type')")
    checked = _features(data, what, limits)
    domain: Polygon | None = None
    obstacles: list[Polygon] = []
    for where, role, gtype, geom in checked:
        try:
            g = shape(geom)
        except Exception as err:  # shapely raises several kinds for malformed coordinates
            raise ShapeError(f"{where}: malformed {gtype} coordinates ({err})") from None
        check_coordinates(g, where)
        parts = list(g.geoms) if isinstance(g, MultiPolygon) else [g]
        parts = [checked_polygon(part, where) for part in parts]
        if role in GEOJSON_DOMAIN_ROLES:
            if domain is not None:
                raise ShapeError(f"{where}: a second 'domain' feature; exactly one is allowed")
            if len(parts) != 1:
                raise ShapeError(f"{where}: the domain must be one Polygon, got {len(parts)}")
            domain = parts[0]
        else:
            obstacles.extend(parts)
    return domain, obstacles


def geojson_path(value: str, base: Path | None) -> Path:
    """The GeoJSON path of `domain.geojson`, relative paths taken from `base`."""
    p = Path(value)
    return p if p.is_absolute() or base is None else base / p


def read_geojson_of(geojson: str | None, limits: Any) -> GeoPolygons | None:
    """The polygons of `domain.geojson` (None when the scenario has no file), read quietly:
    shapely's and NumPy's warnings on bad geometry are replaced by one ShapeError."""
    if geojson is None:
        return None
    with quiet_geometry():
        domain, obstacles = read_geojson(geojson, limits)
    return geojson, domain, obstacles


def scenario_shapes(scn: Any) -> Shapes | None:
    """`build_shapes` of a Scenario's keys (None when it has no polygon geometry)."""
    d, o = scn.domain, scn.obstacles
    if d.boundary is not None and d.geojson is not None:
        raise ShapeError("domain.boundary and domain.geojson both give the domain; use one of them")
    geo = read_geojson_of(d.geojson, scn.limits)
    return build_shapes(d.width, d.height, d.boundary, d.holes, geo, o.polygons, scn.limits)


__all__ = [
    "GEOJSON_DOMAIN_ROLES",
    "GEOJSON_MAX_DEPTH",
    "GEOJSON_OBSTACLE_ROLES",
    "geojson_path",
    "read_geojson",
    "read_geojson_of",
    "scenario_shapes",
]
