"""The Foxglove messages of a run's scene (issue 28; docs/export.md): what `mcap_export` writes
once or at the coverage snapshots, built from a result dataset (docs/result-format.md) as
serialised protobuf messages of `foxglove_schemas_protobuf` (an optional package: the `export`
extra, imported inside the functions).

- `obstacles_update`: foxglove.SceneUpdate of the known obstacles: flat cylinders of the
  circles, LINE_LOOPs of the polygon rings (domain boundary, holes, polygon obstacles), and
  the grid's outline where there is no polygon boundary;
- `sectors_update`: foxglove.SceneUpdate of each agent's forward sector SF_i (a triangle fan
  and its outline) and rear sector SB_i (outline) of Sec. II, radius R_i, half-angle alpha_i,
  in the agent's own frame `agent_k` (frame-locked: they follow its transform);
- `grid_message`: a foxglove.Grid over the result's cells (`coverage_grid` of a snapshot of Q,
  `domain_grid` of in_domain and C*(p));
- `coverage_image`: foxglove.RawImage of a snapshot in Fig. 5's colours (the viewers' image
  views; Rerun decodes RawImage, not Grid).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from .drawing import (
    AGENT_COLOURS,
    agent_sectors,
    coverage_colormap,
    dataset_rings,
    grid_extent,
    masked_level,
    sector_polygon,
)

if TYPE_CHECKING:
    import xarray as xr

WORLD_FRAME = "world"
"""The fixed frame: metres, the domain's x and y, z up."""
SECTOR_POINTS = 24
"""Arc points of a sector (as the figures' `drawing.sector_polygon`)."""
LINE_STRIP, LINE_LOOP = 0, 1
"""foxglove.LinePrimitive.Type values."""
UINT8, FLOAT64 = 1, 8
"""foxglove.PackedElementField.NumericType values the grids use."""
RING_GREY = {0: 0.1, 1: 0.8, 2: 0.55}
"""Grey level of a polygon ring by role: wall of D, hole, polygon obstacle (as the figures)."""


def agent_frame(k: int) -> str:
    """The frame of agent k: x along its heading theta_k, origin at its position."""
    return f"agent_{k}"


def rgba(hex_colour: str, alpha: float = 1.0) -> dict[str, float]:
    """foxglove.Color fields (0..1) of '#rrggbb' with opacity alpha."""
    h = hex_colour.lstrip("#")
    r, g, b = (int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4))
    return {"r": r, "g": g, "b": b, "a": alpha}


def agent_colour(k: int, alpha: float = 1.0) -> dict[str, float]:
    """Agent k's colour (`drawing.AGENT_COLOURS`, as in the paths and the replay)."""
    return rgba(AGENT_COLOURS[k % len(AGENT_COLOURS)], alpha)


def obstacles_update(ds: xr.Dataset, ns: int) -> bytes:
    """Serialised foxglove.SceneUpdate: one entity `obstacles` in `world` at log time ns."""
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    update = SceneUpdate()
    obst = update.entities.add(id="obstacles", frame_id=WORLD_FRAME)
    obst.timestamp.FromNanoseconds(ns)
    if "obstacle_x" in ds.variables:
        for cx, cy, rad in zip(
            np.atleast_1d(ds["obstacle_x"].values).tolist(),
            np.atleast_1d(ds["obstacle_y"].values).tolist(),
            np.atleast_1d(ds["obstacle_radius"].values).tolist(),
            strict=True,
        ):
            cyl = obst.cylinders.add(bottom_scale=1.0, top_scale=1.0)
            cyl.pose.position.x, cyl.pose.position.y, cyl.pose.position.z = cx, cy, 0.05
            cyl.pose.orientation.w = 1.0
            cyl.size.x, cyl.size.y, cyl.size.z = 2.0 * rad, 2.0 * rad, 0.1
            cyl.color.r = cyl.color.g = cyl.color.b = 0.55
            cyl.color.a = 0.9
    rings = dataset_rings(ds)
    outlines = [(ring.tolist(), RING_GREY.get(role, 0.5)) for ring, role in rings]
    if not any(role == 0 for _, role in rings):
        x0, x1, y0, y1 = grid_extent(ds)
        outlines.append(([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], 0.0))
    for points, grey in outlines:
        line = obst.lines.add(type=LINE_LOOP, thickness=0.05)
        line.pose.orientation.w = 1.0
        line.color.r = line.color.g = line.color.b = grey
        line.color.a = 1.0
        for x, y in points:
            line.points.add(x=x, y=y)
    return bytes(update.SerializeToString())


def sectors_update(ds: xr.Dataset, ns: int) -> bytes:
    """Serialised foxglove.SceneUpdate: entity `agent_k/sector` in frame `agent_k` per agent,
    a triangle fan over SF_i (the apex, then SECTOR_POINTS arc points at angles -alpha_i ..
    alpha_i at distance R_i) and the outlines of SF_i and SB_i (its mirror, axis pi)."""
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    update = SceneUpdate()
    radii, halves = agent_sectors(ds)
    for k, (radius, half) in enumerate(zip(radii.tolist(), halves.tolist(), strict=True)):
        ent = update.entities.add(id=f"{agent_frame(k)}/sector", frame_id=agent_frame(k))
        ent.timestamp.FromNanoseconds(ns)
        ent.frame_locked = True
        front = sector_polygon(np.zeros(3), radius, half, SECTOR_POINTS)
        rear = sector_polygon(np.array([0.0, 0.0, math.pi]), radius, half, SECTOR_POINTS)
        fan = ent.triangles.add(color=agent_colour(k, 0.25))
        fan.pose.orientation.w = 1.0
        for x, y in front[:-1].tolist():  # the apex, then the arc
            fan.points.add(x=x, y=y)
        for j in range(1, SECTOR_POINTS):
            fan.indices.extend((0, j, j + 1))
        for outline, alpha in ((front, 1.0), (rear, 0.5)):  # each closed at the apex
            line = ent.lines.add(type=LINE_STRIP, thickness=0.04, color=agent_colour(k, alpha))
            line.pose.orientation.w = 1.0
            for x, y in outline.tolist():
                line.points.add(x=x, y=y)
    return bytes(update.SerializeToString())


def grid_message(ds: xr.Dataset, ns: int, fields: list[tuple[str, int, Any]]) -> bytes:
    """Serialised foxglove.Grid over the result's ny x nx cells in `world` at log time ns:
    fields (name, UINT8 or FLOAT64, (ny, nx) values) packed cell after cell, little-endian;
    row 0 the lowest y, column 0 the lowest x; its pose the grid's lower-left corner."""
    from foxglove_schemas_protobuf.Grid_pb2 import Grid

    nx, ny = int(ds.sizes["x"]), int(ds.sizes["y"])
    x0, x1, y0, y1 = grid_extent(ds)
    grid = Grid(frame_id=WORLD_FRAME, column_count=nx)
    grid.timestamp.FromNanoseconds(ns)
    grid.pose.position.x, grid.pose.position.y = x0, y0
    grid.pose.orientation.w = 1.0
    grid.cell_size.x, grid.cell_size.y = (x1 - x0) / nx, (y1 - y0) / ny
    cells = np.empty((ny, nx), dtype=[(n, "<f8" if t == FLOAT64 else "u1") for n, t, _ in fields])
    offset = 0
    for name, kind, values in fields:
        cells[name] = values
        grid.fields.add(name=name, offset=offset, type=kind)
        offset += cells.dtype[name].itemsize
    grid.cell_stride, grid.row_stride = offset, offset * nx
    grid.data = cells.tobytes()
    return bytes(grid.SerializeToString())


def coverage_image(ds: xr.Dataset, s: int, ns: int) -> bytes:
    """Serialised foxglove.RawImage (rgb8, nx x ny) of coverage snapshot s in Fig. 5's colours
    (`drawing.coverage_colormap`: blue Q = 0 .. yellow Q = C*, or Q / C*(p) with a priority
    map, 1 where C*(p) = 0; grey outside D); row 0 the highest y, as images are read. For the
    viewers' image views (Foxglove's Image panel, Rerun's 2-D view)."""
    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

    q = np.asarray(ds["coverage_snapshot"].values[s], dtype=float)
    if "c_star" in ds.variables:
        target = np.asarray(ds["c_star"].values, dtype=float)
        q = np.where(target > 0, q / np.where(target > 0, target, 1.0), 1.0)
    else:
        q = q / float(ds.attrs.get("c_star", 1.0))
    level = masked_level(ds, q)  # NaN outside D: the map's grey
    rgb = coverage_colormap()(level[::-1], bytes=True)[..., :3]
    ny, nx = level.shape
    image = RawImage(frame_id=WORLD_FRAME, width=nx, height=ny, encoding="rgb8", step=3 * nx)
    image.timestamp.FromNanoseconds(ns)
    image.data = np.ascontiguousarray(rgb, dtype=np.uint8).tobytes()
    return bytes(image.SerializeToString())


def domain_grid(ds: xr.Dataset, ns: int) -> bytes:
    """The grid of `in_domain` (UINT8, 1 in D), with a priority map also `c_star` (FLOAT64)."""
    shape = (int(ds.sizes["y"]), int(ds.sizes["x"]))
    inside = ds["in_domain"].values if "in_domain" in ds.variables else np.ones(shape)
    fields: list[tuple[str, int, Any]] = [("in_domain", UINT8, np.asarray(inside))]
    if "c_star" in ds.variables:
        fields.append(("c_star", FLOAT64, np.asarray(ds["c_star"].values, dtype=float)))
    return grid_message(ds, ns, fields)


def coverage_grid(ds: xr.Dataset, s: int, ns: int) -> bytes:
    """The grid of coverage snapshot s: Q (FLOAT64 field `coverage`), exactly as stored."""
    level = np.asarray(ds["coverage_snapshot"].values[s], dtype=float)
    return grid_message(ds, ns, [("coverage", FLOAT64, level)])


__all__ = [
    "SECTOR_POINTS",
    "WORLD_FRAME",
    "agent_colour",
    "agent_frame",
    "coverage_grid",
    "coverage_image",
    "domain_grid",
    "grid_message",
    "obstacles_update",
    "rgba",
    "sectors_update",
]
