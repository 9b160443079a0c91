"""The shared drawing vocabulary of the figures (docs/result-format.md's dataset, drawn):
what every figure module of this package draws with, public so that each imports it by name.

- the pattern: `Drawn` (what a figure function drew, python-control's ``ControlPlot``),
  `new_figure` (a Figure on an Agg canvas of its own: no pyplot, no GUI, no backend chosen)
  and `Offscreen` (the part of pyplot the reports draw with, on such figures: the one lazy
  "pyplot" of the package);
- the colours: `PARULA_ANCHORS` and `coverage_colormap` (Fig. 5's blue Q = 0 to yellow
  Q = C*), `backdrop_colormap` (the trajectories' greys), `AGENT_COLOURS` (agent k's colour in
  the paths and the pages);
- reading a result: `seconds` of a time axis (floats, timedelta64 or the datetime64 of a
  plain `xarray.open_dataset`), `nearest_time_index`, `poses_at`, `agent_sectors` (each
  agent's R_i, alpha_i), `dataset_rings`, `find_jumps` (the supervisor's teleports, Sec. V);
- drawing a map: `grid_extent`, `masked_level` and `draw_level` (Q, or Q / C*(p) with a
  priority map), `draw_obstacles`, `finish_map_axes`; agents with their forward sectors SF_i
  (`sector_polygon`, `sector_style`, `draw_agents`) and their paths (`draw_paths`).

matplotlib is imported lazily inside the functions (importing this module does not import
it) and only through the object-oriented API, so nothing here touches pyplot's global state.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..model.geometry import FloatArray

if TYPE_CHECKING:
    import xarray as xr
    from matplotlib.axes import Axes
    from matplotlib.colors import Colormap
    from matplotlib.figure import Figure, SubFigure
    from matplotlib.image import AxesImage


PathLike = str | os.PathLike[str]

#: Anchor colours of a MATLAB-parula-like map: dark blue (0) -> cyan/green -> yellow (1).
PARULA_ANCHORS: tuple[tuple[float, float, float], ...] = (
    (0.208, 0.166, 0.529),
    (0.012, 0.388, 0.882),
    (0.078, 0.580, 0.831),
    (0.024, 0.706, 0.690),
    (0.333, 0.769, 0.467),
    (0.706, 0.741, 0.259),
    (0.973, 0.729, 0.239),
    (0.976, 0.984, 0.055),
)
#: Agent k's colour in the paths, the replay and the sweep page's bands (tab10).
AGENT_COLOURS: tuple[str, ...] = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
)  # fmt: skip
#: Colour of cells outside D (inside an obstacle).
OUTSIDE_COLOUR = "0.62"
#: The trajectories' backdrop (`backdrop_colormap`): Q = 0 and the cells outside D.
BACKDROP_LOW = "0.72"
BACKDROP_OUTSIDE = "0.38"


# ------------------------------------------------------------------------- the pattern


@dataclass(frozen=True, slots=True)
class Drawn:
    """What a figure function drew (python-control's ``ControlPlot``).

    figure: the Figure (or SubFigure) drawn into; axes: the axes drawn on, panels first in
    reading order (a colour bar's axes last); artists: role -> the artists of that role in
    drawing order, e.g. ``"images"`` (one ``AxesImage`` per map panel, its array the level
    drawn, NaN outside D), ``"pairs"`` (one line per pair of Fig. 6a), ``"paths"``.
    """

    figure: Figure | SubFigure
    axes: list[Axes]
    artists: dict[str, list[Any]]

    def savefig(self, path: PathLike, dpi: float = 150) -> Path:
        """Write the figure to ``path`` (parent folders created), in the format its suffix
        names (.png, .pdf, .svg: `FIGURE_FORMATS`); the path."""
        return save_figure(self.figure.get_figure(root=True), path, dpi)


def new_figure(width: float, height: float, **kwargs: Any) -> Figure:
    """A Figure with an Agg canvas attached (no pyplot, no GUI)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    kwargs.setdefault("layout", "constrained")
    fig = Figure(figsize=(width, height), **kwargs)
    FigureCanvasAgg(fig)
    return fig


#: zlib's level for the PNGs written here (Pillow's default: 6). The pixels are the same at
#: every level; at 1 the Fig. 5 montage of `anisocov run paper` encodes in about 0.07 s less
#: (a tenth of its drawing, on the run's critical path) and is 13 % larger (684 kB, not 605 kB).
PNG_COMPRESS_LEVEL = 1


#: The file formats a figure is written in (`anisocov run/plot/figure/compare --format`): PNG
#: (raster, at the dpi asked), PDF and SVG (vector; the maps' cell images are embedded as
#: rasters at that dpi).
FIGURE_FORMATS: tuple[str, ...] = ("png", "pdf", "svg")
#: The dpi a figure may be written at (`check_figure_format`).
DPI_RANGE: tuple[int, int] = (10, 2400)


def check_figure_format(fmt: str, dpi: float) -> None:
    """ValueError naming what is wrong and what is allowed, unless ``fmt`` is one of
    `FIGURE_FORMATS` and ``dpi`` a finite number in `DPI_RANGE`."""
    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"figure format {fmt!r} is not one of {', '.join(FIGURE_FORMATS)}")
    lo, hi = DPI_RANGE
    if not (isinstance(dpi, int | float) and math.isfinite(dpi) and lo <= dpi <= hi):
        raise ValueError(f"figure dpi must be a number from {lo} to {hi}, got {dpi!r}")


def vector_reproducible() -> Any:
    """A context in which matplotlib writes an SVG's element ids from a fixed salt (not a
    random one), so the same figure gives the same bytes (`rcParams['svg.hashsalt']`)."""
    from matplotlib import rc_context

    return rc_context({"svg.hashsalt": "anisocov"})


def figure_path(path: PathLike, fmt: str) -> Path:
    """``path`` with the suffix of format ``fmt`` (fig6a_distances.png -> .pdf)."""
    return Path(path).with_suffix(f".{fmt}")


def save_figure(
    fig: Figure, path: PathLike, dpi: float, png_level: int | None = PNG_COMPRESS_LEVEL
) -> Path:
    """Write ``fig`` to ``path`` atomically (`io.atomic.write_atomic`; parent folders created)
    in the format its suffix names, and return the path: a PNG at zlib level `png_level`
    (None: matplotlib's default), a PDF or SVG without a creation date and with the fixed SVG
    salt (the same figure gives the same bytes). The one figure writer of the package."""
    from ..io.atomic import write_atomic

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fmt = out.suffix.lower().lstrip(".") or "png"
    kwargs: dict[str, Any] = {"dpi": dpi, "format": fmt}
    if fmt == "png" and png_level is not None:
        kwargs["pil_kwargs"] = {"compress_level": png_level}
    elif fmt in ("pdf", "svg"):
        kwargs["metadata"] = {"CreationDate" if fmt == "pdf" else "Date": None}
    with vector_reproducible():
        write_atomic(out, lambda tmp: fig.savefig(tmp, **kwargs))
    return out


class Offscreen:
    """The part of pyplot the reports draw with (`subplots`, `close`, `get_cmap`), on Agg
    canvases of their own: no global backend is chosen (library code never calls
    `matplotlib.use`, so a notebook keeps its backend) and no figure enters pyplot's state."""

    @staticmethod
    def subplots(nrows: int = 1, ncols: int = 1, **kwargs: Any) -> tuple[Figure, Any]:
        fig_kw = {k: kwargs.pop(k) for k in ("figsize", "layout", "dpi") if k in kwargs}
        fig = new_figure(*fig_kw.pop("figsize", (6.4, 4.8)), **fig_kw)
        return fig, fig.subplots(nrows, ncols, **kwargs)

    @staticmethod
    def close(fig: Figure) -> None:
        """Nothing to release: the figure is not registered with pyplot."""

    @staticmethod
    def get_cmap(name: str) -> Colormap:
        from matplotlib import colormaps

        return colormaps[name]


# ------------------------------------------------------------------------------ colours


def coverage_colormap() -> Colormap:
    """Blue (Q = 0) to yellow (Q = C*) colormap of Fig. 5, parula-like.

    Values above the top of the scale (Q > C*) are drawn yellow, masked values (cells outside
    D) grey.
    """
    from matplotlib.colors import LinearSegmentedColormap

    cmap = LinearSegmentedColormap.from_list("anisocov_parula", list(PARULA_ANCHORS), N=256)
    return cmap.with_extremes(over=PARULA_ANCHORS[-1], under=PARULA_ANCHORS[0], bad=OUTSIDE_COLOUR)


def backdrop_colormap() -> Colormap:
    """Light neutral map under the agents' paths (trajectories figure): mid grey (Q = 0) to
    white (Q = C*), values above white, cells outside D dark grey. No hue, so the paths keep
    every colour for themselves and stay visible on covered (white) and uncovered (grey) cells
    alike."""
    from matplotlib.colors import LinearSegmentedColormap

    cmap = LinearSegmentedColormap.from_list("anisocov_backdrop", [BACKDROP_LOW, "1.0"], N=256)
    return cmap.with_extremes(over="1.0", under=BACKDROP_LOW, bad=BACKDROP_OUTSIDE)


# ---------------------------------------------------------------------- reading a result


def seconds(var: Any) -> FloatArray:
    """1-D float seconds of a time-like variable: float seconds, timedelta64, or datetime64
    (result.nc's `seconds since 1970-01-01`, decoded by a plain `xarray.open_dataset`: the
    epoch stands for t = 0)."""
    vals = np.atleast_1d(np.asarray(getattr(var, "values", var)))
    if vals.dtype.kind == "M":
        vals = vals - np.datetime64("1970-01-01T00:00:00", "ns")
    if vals.dtype.kind == "m":
        return vals / np.timedelta64(1, "s")
    return vals.astype(float)


def nearest_time_index(ds: xr.Dataset, t: float) -> int:
    """Index of the recorded time nearest to ``t``."""
    times = seconds(ds["time"])
    return int(np.argmin(np.abs(times - t)))


def poses_at(ds: xr.Dataset, k: int) -> FloatArray:
    """(N, 3) poses [x, y, theta] at time index ``k``."""
    return np.stack(
        [
            np.asarray(ds["pos_x"].values[k], dtype=float),
            np.asarray(ds["pos_y"].values[k], dtype=float),
            np.asarray(ds["theta"].values[k], dtype=float),
        ],
        axis=-1,
    )


def agent_sectors(ds: xr.Dataset) -> tuple[FloatArray, FloatArray]:
    """(N,) sensing radius R_i and half-angle alpha_i of each agent: the dataset's per-agent
    variables (a mixed team, docs/mixed.md), or the scenario-wide attributes of older files."""
    n = int(ds.sizes["agent"])
    if "agent_sensing_radius" in ds.variables and "agent_half_angle" in ds.variables:
        return (
            np.asarray(ds["agent_sensing_radius"].values, dtype=float),
            np.asarray(ds["agent_half_angle"].values, dtype=float),
        )
    return (
        np.full(n, float(ds.attrs["sensing_radius"])),
        np.full(n, float(ds.attrs["half_angle"])),
    )


def fmt_time(t: float) -> str:
    """Seconds without a trailing '.0' and with at most two decimals: 50, 16.33."""
    return f"{t:.0f}" if abs(t - round(t)) < 1e-9 else f"{t:.2f}".rstrip("0").rstrip(".")


def dataset_rings(ds: xr.Dataset) -> list[tuple[FloatArray, int]]:
    """(ring (n, 2) without the closing vertex, role) of every polygon ring the dataset holds
    (role 0 domain boundary, 1 hole, 2 obstacle; docs/result-format.md); [] without them."""
    if "polygon_vertex_x" not in ds:
        return []
    xy = np.column_stack(
        [np.asarray(ds["polygon_vertex_x"].values), np.asarray(ds["polygon_vertex_y"].values)]
    )
    ring_of = np.asarray(ds["polygon_vertex_ring"].values)
    roles = np.atleast_1d(np.asarray(ds["polygon_ring_role"].values))
    return [(xy[ring_of == k], int(role)) for k, role in enumerate(roles)]


def find_jumps(ds: xr.Dataset, factor: float = 2.0, tol: float = 1e-6) -> np.ndarray:
    """(T - 1, N) bool: True where an agent's step between recorded instants is a jump.

    A step k -> k + 1 is a jump (a supervisor teleport, Sec. V) when it is longer than
    ``factor`` times the distance the unicycle can travel in that interval, plus ``tol`` [m].
    u[k] is applied over [t_k, t_k + dt), so where consecutive instants are one ``dt`` apart
    (attribute ``dt``; every step recorded) that distance is |u[k]| (t_{k+1} - t_k); where the
    record skips steps it is the agent's largest |u| over the run times the interval.
    Results that store ``jumped`` (the loop's own account of who jumped, since the policy
    redesign) are read instead of inferred: jumped[k] flags the interval ending at instant k.
    """
    if "jumped" in ds:
        return np.asarray(ds["jumped"].values[1:], dtype=bool)
    px = np.asarray(ds["pos_x"].values, dtype=float)
    py = np.asarray(ds["pos_y"].values, dtype=float)
    if px.shape[0] < 2:
        return np.zeros((0, px.shape[1] if px.ndim == 2 else 0), dtype=bool)
    step = np.hypot(np.diff(px, axis=0), np.diff(py, axis=0))
    gap = np.diff(seconds(ds["time"]))[:, None]
    if "u" not in ds:
        return np.asarray(step > tol)
    speed = np.abs(np.nan_to_num(np.asarray(ds["u"].values, dtype=float)))
    sim_dt = float(ds.attrs.get("dt", 0.0))
    every_step = gap <= 1.5 * sim_dt if sim_dt > 0 else np.zeros_like(gap, dtype=bool)
    reach = np.where(every_step, speed[:-1], speed.max(axis=0, initial=0.0)[None, :]) * gap
    return np.asarray(step > factor * reach + tol)


# ------------------------------------------------------------------------------ the map


def grid_extent(ds: xr.Dataset) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) of the grid: cell centres padded by half a cell."""
    xs = np.asarray(ds["x"].values, dtype=float)
    ys = np.asarray(ds["y"].values, dtype=float)
    cell = float(ds.attrs.get("cell", xs[1] - xs[0] if xs.size > 1 else 1.0))
    h = 0.5 * cell
    return float(xs[0] - h), float(xs[-1] + h), float(ys[0] - h), float(ys[-1] + h)


def masked_level(ds: xr.Dataset, level: Any) -> FloatArray:
    """(ny, nx) coverage level as floats, NaN at the cells outside D (drawn in the map's
    'bad' colour)."""
    q = np.array(level, dtype=float)
    if "in_domain" in ds:
        q[np.asarray(ds["in_domain"].values) == 0] = np.nan
    return q


def _target_fraction(ds: xr.Dataset, level: Any) -> FloatArray:
    """Q / C*(p) (1 where C*(p) = 0: nothing is needed there) for a dataset with a priority
    map (variable `c_star`)."""
    cmap = np.asarray(ds["c_star"].values, dtype=float)
    q = np.asarray(level, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(cmap > 0, q / np.where(cmap > 0, cmap, 1.0), 1.0)


def draw_level(
    ax: Axes, ds: xr.Dataset, level: Any, cmap: Colormap | None = None, **kwargs: Any
) -> AxesImage:
    """Coverage level as one raster image on ``ax``: blue 0 .. yellow C*, grey outside D
    (NaN cells; or ``cmap``'s colours). With a priority map (``ds['c_star']``) the image is
    Q / C*(p): blue 0 .. yellow 1 (covered)."""
    c_star = float(ds.attrs.get("c_star", 1.0))
    if "c_star" in ds:
        level, c_star = _target_fraction(ds, level), 1.0
    return ax.imshow(
        masked_level(ds, level),
        origin="lower",
        extent=grid_extent(ds),
        cmap=cmap if cmap is not None else coverage_colormap(),
        vmin=0.0,
        vmax=c_star,
        interpolation="nearest",
        **kwargs,
    )


def draw_obstacles(ax: Axes, ds: xr.Dataset, **kwargs: Any) -> list[Any]:
    """Outline every known obstacle of the dataset on ``ax`` (circles, and the polygon
    obstacles, the domain's boundary and its holes where the dataset has them); the
    patches."""
    from matplotlib.patches import Circle

    if "obstacle_x" not in ds:
        return []
    style: dict[str, Any] = {"fill": False, "edgecolor": "k", "linewidth": 1.0, "zorder": 3}
    style.update(kwargs)
    patches = [
        ax.add_patch(Circle((float(cx), float(cy)), float(rad), **style))
        for cx, cy, rad in zip(
            np.atleast_1d(ds["obstacle_x"].values),
            np.atleast_1d(ds["obstacle_y"].values),
            np.atleast_1d(ds["obstacle_radius"].values),
            strict=True,
        )
    ]
    return patches + _draw_rings(ax, ds, style)


def _draw_rings(ax: Axes, ds: xr.Dataset, style: dict[str, Any]) -> list[Any]:
    """Polygon obstacles hatched outlines, the domain's boundary and holes as walls."""
    from matplotlib.patches import Polygon as PolygonPatch

    out = []
    for ring, role in dataset_rings(ds):
        ring_style = dict(style)
        if role == 0:  # the wall of D: a heavier line
            ring_style["linewidth"] = 1.5 * float(style.get("linewidth", 1.0))
        else:  # obstacles dark grey, holes (not in D, no walls of their own) lighter
            ring_style.update(fill=True, facecolor="0.55" if role == 2 else "0.8", alpha=0.9)
        out.append(ax.add_patch(PolygonPatch(ring, closed=True, **ring_style)))
    return out


def finish_map_axes(ax: Axes, ds: xr.Dataset) -> None:
    """A map's axes: limits on the grid's extent (`grid_extent`), equal aspect."""
    map_limits(ax, grid_extent(ds))


def map_limits(ax: Axes, extent: tuple[float, float, float, float]) -> None:
    """`finish_map_axes` of a grid of ``extent`` (x0, x1, y0, y1 [m]; `grid_extent`): a
    map's limits on it and equal aspect, before its dataset exists."""
    x0, x1, y0, y1 = extent
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")


# --------------------------------------------------------------------- agents and paths


def sector_polygon(pose: FloatArray, radius: float, half_angle: float, n: int = 24) -> FloatArray:
    """(n + 2, 2) closed outline of the forward sector SF_i of ``pose`` [x, y, theta]."""
    x, y, th = (float(v) for v in pose)
    ang = np.linspace(th - half_angle, th + half_angle, n)
    pts = np.empty((n + 2, 2))
    pts[0] = pts[-1] = (x, y)
    pts[1:-1, 0] = x + radius * np.cos(ang)
    pts[1:-1, 1] = y + radius * np.sin(ang)
    return pts


def sector_style(width: float) -> dict[str, Any]:
    """White sector outline with a thin dark halo, visible on both blue and yellow."""
    from matplotlib import patheffects

    halo = [patheffects.withStroke(linewidth=width + 1.0, foreground="0.1")]
    return {"color": "w", "linewidth": width, "path_effects": halo}


def draw_agents(
    ax: Axes, ds: xr.Dataset, poses: FloatArray, marker_size: float = 3.0
) -> tuple[list[Any], Any]:
    """Agents as small markers with their forward sensing sector outlines (each its own R_i,
    alpha_i); (the sector lines, one per agent, the markers' line). The markers are the last
    line added."""
    radii, halves = agent_sectors(ds)
    style = sector_style(0.7)
    sectors = []
    for pose, radius, half in zip(poses, radii.tolist(), halves.tolist(), strict=True):
        poly = sector_polygon(pose, radius, half)
        sectors += ax.plot(poly[:, 0], poly[:, 1], zorder=4, **style)
    (dots,) = ax.plot(
        poses[:, 0],
        poses[:, 1],
        linestyle="none",
        marker="o",
        markersize=marker_size,
        markerfacecolor="r",
        markeredgecolor="k",
        markeredgewidth=0.4,
        zorder=5,
    )
    return sectors, dots


def draw_paths(
    ax: Axes, ds: xr.Dataset, linewidth: float = 1.5, marker_size: float = 7.0, labels: bool = True
) -> dict[str, list[Any]]:
    """Each agent's path (``pos_x``, ``pos_y``) on ``ax`` in its colour (`AGENT_COLOURS`, as in
    the browser replay): solid, broken at jumps (`find_jumps`), each jump a thin dashed segment;
    a circle marks the start, a triangle pointing along the final heading the end.

    Returns role -> artists: ``'paths'`` (the solid pieces, in agent order, each piece's data
    the poses between two jumps), ``'jumps'``, ``'starts'``, ``'ends'``. labels: name each
    agent's first piece "agent k" (for a legend)."""
    px = np.asarray(ds["pos_x"].values, dtype=float)
    py = np.asarray(ds["pos_y"].values, dtype=float)
    th = np.asarray(ds["theta"].values, dtype=float)
    jumps = find_jumps(ds)  # (T - 1, N): the step k -> k + 1 was a jump
    drawn: dict[str, list[Any]] = {"paths": [], "jumps": [], "starts": [], "ends": []}
    for a in range(px.shape[1]):
        col = AGENT_COLOURS[a % len(AGENT_COLOURS)]
        cuts = np.flatnonzero(jumps[:, a]) + 1 if jumps.size else np.zeros(0, dtype=int)
        for s, e in zip(np.r_[0, cuts], np.r_[cuts, px.shape[0]], strict=True):
            label = f"agent {a}" if labels and s == 0 else None
            drawn["paths"] += ax.plot(
                px[s:e, a], py[s:e, a], color=col, linewidth=linewidth, zorder=4, label=label
            )
        for c in cuts:
            drawn["jumps"] += ax.plot(
                px[c - 1 : c + 1, a],
                py[c - 1 : c + 1, a],
                color=col,
                linestyle=(0, (2, 2)),
                linewidth=0.65 * linewidth,
                zorder=4,
            )
        drawn["starts"] += ax.plot(
            px[0, a], py[0, a], "o", markersize=marker_size, color=col, markeredgecolor="k",
            zorder=6,
        )  # fmt: skip
        drawn["ends"] += ax.plot(
            px[-1, a], py[-1, a], marker=(3, 0, math.degrees(th[-1, a]) - 90.0),
            markersize=1.4 * marker_size, color=col, markeredgecolor="k", zorder=6,
        )  # fmt: skip
    return drawn
