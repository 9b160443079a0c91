"""Figures of the paper from model parameters and simulation results (Figs. 2, 4, 5, 6).

This module only consumes data: the sensing and avoidance parameters for Figs. 2 and 4, and the
result ``xarray.Dataset`` described in ``docs/result-format.md`` for everything else. It never
runs a simulation. matplotlib is imported lazily inside the functions and only through the
object-oriented API (``Figure`` + Agg canvas), so nothing here touches pyplot's global state,
opens a window or depends on the session's backend.

Every figure function follows one pattern (python-control's ``ctrlplot``)::

    drawn = distances_figure(ds)              # a new off-screen Figure (never pyplot's)
    drawn = distances_figure(ds, ax=my_ax)    # drawn on your Axes, nothing else touched
    drawn = coverage_montage_figure(ds, fig=my_fig)   # multi-panel ones take a Figure
    drawn.figure, drawn.axes, drawn.artists["pairs"]  # what was drawn, by role

Single-panel figures (distances, error, trajectories) take ``ax=``; multi-panel ones
(the montage, the priority map, the sensing and avoidance figures) take ``fig=`` (a Figure
or SubFigure) and fill it. Each returns a `Drawn`: the figure, the axes drawn on and the
artists by role. Given an ``ax`` or ``fig``, a function draws there and only there (a colour
bar takes its room from those axes, as ``Figure.colorbar`` does). A ``plot_*`` function builds
its figure off-screen and writes it to a file, returning the path written; ``save_figures``
writes all of a run's.
"""

from __future__ import annotations

import math
import os
import string
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..model.avoidance import AvoidanceParams, pair_avoidance
from ..model.geometry import FloatArray
from ..model.sensing import Footprint, sensing_function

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
#: Agent k's colour in the paths (tab10, as the browser replay's agents).
AGENT_COLOURS: tuple[str, ...] = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
)  # fmt: skip
#: Colour of cells outside D (inside an obstacle).
OUTSIDE_COLOUR = "0.62"
#: The trajectories' backdrop (`backdrop_colormap`): Q = 0 and the cells outside D.
BACKDROP_LOW = "0.72"
BACKDROP_OUTSIDE = "0.38"

#: The file of each figure a run writes (`save_figures`), by the name `save_figure` takes.
FIGURE_FILES = {
    "montage": "fig5_coverage.png",
    "distances": "fig6a_distances.png",
    "error": "fig6b_error.png",
    "trajectories": "trajectories.png",
    "priority": "priority.png",
}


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
        """Write the figure to ``path`` (parent folders created); the path."""
        return _save(self.figure.get_figure(root=True), path, dpi)


def _single_axes(ax: Axes | None, width: float, height: float) -> tuple[Axes, bool]:
    """(``ax``, False), or (the one axes of a new off-screen figure of width x height inches
    without a layout engine, True): the caller places it with `_place_single_axes`."""
    if ax is not None:
        return ax, False
    return _new_figure(width, height, layout="none").add_subplot(), True


def _renderer(fig: Figure) -> Any:
    """The Agg renderer of a figure of our own (measuring texts, no drawing)."""
    return fig.canvas.get_renderer()  # type: ignore[attr-defined]


def _text_size(renderer: Any, text: str, size: Any) -> tuple[float, float]:
    """(width, height) [in] of ``text`` at font size ``size`` (points or 'medium', ...)."""
    from matplotlib.font_manager import FontProperties

    w, h, _ = renderer.get_text_width_height_descent(text, FontProperties(size=size), False)
    return w / renderer.dpi, h / renderer.dpi


def _place_single_axes(
    ax: Axes, legend: Any, aspect: float | None = None, below: float = 0.0
) -> tuple[float, float, float, float]:
    """Place the one axes of a figure of our own by measuring the texts around it (what
    constrained layout finds, without its drawing pass): its tick labels, axis labels and
    title, the legend right of it (anchored at the axes' top right), ``below`` inches of room
    under the x label (a colour bar). aspect: height / width of the axes box (a map), else it
    fills the room. Returns the axes box (left, bottom, width, height) [in]."""
    from matplotlib import rcParams

    fig = ax.get_figure(root=True)
    assert fig is not None
    renderer = _renderer(fig)
    pt = 1.0 / 72.0
    edge = 4.0 * pt

    def tick_labels(axis: Any) -> list[str]:
        lo, hi = sorted(axis.get_view_interval())
        locs = [
            v
            for v in axis.get_majorticklocs()
            if lo - 1e-9 * (hi - lo) <= v <= hi + 1e-9 * (hi - lo)
        ]
        return [t for t in axis.get_major_formatter().format_ticks(locs) if t]

    ysize, xsize = rcParams["ytick.labelsize"], rcParams["xtick.labelsize"]
    y_w = max((_text_size(renderer, t, ysize)[0] for t in tick_labels(ax.yaxis)), default=0.0)
    x_labels = tick_labels(ax.xaxis)
    x_h = max((_text_size(renderer, t, xsize)[1] for t in x_labels), default=0.0)
    x_over = 0.5 * _text_size(renderer, x_labels[-1], xsize)[0] if x_labels else 0.0
    ticks = (rcParams["xtick.major.size"] + rcParams["xtick.major.pad"]) * pt
    label_pad = rcParams["axes.labelpad"] * pt
    lab_h = _text_size(renderer, "Ay", rcParams["axes.labelsize"])[1]
    title_h = _text_size(renderer, "Ay", rcParams["axes.titlesize"])[1] if ax.get_title() else 0.0
    left = edge + (lab_h + label_pad if ax.get_ylabel() else 0.0) + y_w + ticks
    bottom = edge + below + (lab_h + label_pad if ax.get_xlabel() else 0.0) + x_h + ticks
    top = edge + title_h + rcParams["axes.titlepad"] * pt
    width, height = fig.get_size_inches()
    leg_w = legend.get_window_extent(renderer).width / renderer.dpi if legend else 0.0
    anchor_x = (
        float(legend.get_bbox_to_anchor().transformed(ax.transAxes.inverted()).x0)
        if legend
        else 1.0
    )
    pad = (
        float(legend.borderaxespad) * float(legend.prop.get_size_in_points()) * pt
        if legend
        else 0.0
    )
    # width w of the axes: left + w + (anchor - 1) w + pad + legend + edge = figure width
    w = (width - left - max(pad + leg_w, x_over) - edge) / max(anchor_x, 1.0)
    h = height - top - bottom
    if aspect is not None:  # a map: the largest box of that shape, centred in the room
        fit = min(w, h / aspect)
        left, bottom = (
            left + 0.5 * (w - fit) * max(anchor_x, 1.0),
            bottom + 0.5 * (h - fit * aspect),
        )
        w, h = fit, fit * aspect
    ax.set_position((left / width, bottom / height, w / width, h / height))
    return left, bottom, w, h


def _place_twice(
    ax: Axes, legend: Any, aspect: float | None = None, below: float = 0.0
) -> tuple[float, float, float, float]:
    """`_place_single_axes`, then again: the tick labels depend on the axis' length."""
    _place_single_axes(ax, legend, aspect, below)
    return _place_single_axes(ax, legend, aspect, below)


# ------------------------------------------------------------------------------ helpers


def coverage_colormap() -> Colormap:
    """Blue (Q = 0) to yellow (Q = C*) colormap of Fig. 5, parula-like.

    Values above the top of the scale (Q > C*) are drawn yellow, masked values (cells outside
    D) grey.
    """
    from matplotlib.colors import LinearSegmentedColormap

    cmap = LinearSegmentedColormap.from_list("anisocov_parula", list(PARULA_ANCHORS), N=256)
    return cmap.with_extremes(over=PARULA_ANCHORS[-1], under=PARULA_ANCHORS[0], bad=OUTSIDE_COLOUR)


class Offscreen:
    """The part of pyplot the reports draw with (`subplots`, `close`, `get_cmap`), on Agg
    canvases of their own: no global backend is chosen (library code never calls
    `matplotlib.use`, so a notebook keeps its backend) and no figure enters pyplot's state."""

    @staticmethod
    def subplots(nrows: int = 1, ncols: int = 1, **kwargs: Any) -> tuple[Figure, Any]:
        fig_kw = {k: kwargs.pop(k) for k in ("figsize", "layout", "dpi") if k in kwargs}
        fig = _new_figure(*fig_kw.pop("figsize", (6.4, 4.8)), **fig_kw)
        return fig, fig.subplots(nrows, ncols, **kwargs)

    @staticmethod
    def close(fig: Figure) -> None:
        """Nothing to release: the figure is not registered with pyplot."""

    @staticmethod
    def get_cmap(name: str) -> Colormap:
        from matplotlib import colormaps

        return colormaps[name]


def _new_figure(width: float, height: float, **kwargs: Any) -> Figure:
    """A Figure with an Agg canvas attached (no pyplot, no GUI)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    kwargs.setdefault("layout", "constrained")
    fig = Figure(figsize=(width, height), **kwargs)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: PathLike, dpi: float) -> Path:
    """Write ``fig`` to ``path`` (creating parent folders) and return the path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out


def _grid_extent(ds: xr.Dataset) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) of the grid: cell centres padded by half a cell."""
    xs = np.asarray(ds["x"].values, dtype=float)
    ys = np.asarray(ds["y"].values, dtype=float)
    cell = float(ds.attrs.get("cell", xs[1] - xs[0] if xs.size > 1 else 1.0))
    h = 0.5 * cell
    return float(xs[0] - h), float(xs[-1] + h), float(ys[0] - h), float(ys[-1] + h)


def _masked_level(ds: xr.Dataset, level: Any) -> FloatArray:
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


def backdrop_colormap() -> Colormap:
    """Light neutral map under the agents' paths (trajectories figure): mid grey (Q = 0) to
    white (Q = C*), values above white, cells outside D dark grey. No hue, so the paths keep
    every colour for themselves and stay visible on covered (white) and uncovered (grey) cells
    alike."""
    from matplotlib.colors import LinearSegmentedColormap

    cmap = LinearSegmentedColormap.from_list("anisocov_backdrop", [BACKDROP_LOW, "1.0"], N=256)
    return cmap.with_extremes(over="1.0", under=BACKDROP_LOW, bad=BACKDROP_OUTSIDE)


def _draw_level(
    ax: Axes, ds: xr.Dataset, level: Any, cmap: Colormap | None = None, **kwargs: Any
) -> AxesImage:
    """Coverage level as one raster image on ``ax``: blue 0 .. yellow C*, grey outside D
    (NaN cells; or ``cmap``'s colours). With a priority map (``ds['c_star']``) the image is
    Q / C*(p): blue 0 .. yellow 1 (covered)."""
    c_star = float(ds.attrs.get("c_star", 1.0))
    if "c_star" in ds:
        level, c_star = _target_fraction(ds, level), 1.0
    return ax.imshow(
        _masked_level(ds, level),
        origin="lower",
        extent=_grid_extent(ds),
        cmap=cmap if cmap is not None else coverage_colormap(),
        vmin=0.0,
        vmax=c_star,
        interpolation="nearest",
        **kwargs,
    )


def _draw_obstacles(ax: Axes, ds: xr.Dataset, **kwargs: Any) -> list[Any]:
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


def _finish_map_axes(ax: Axes, ds: xr.Dataset) -> None:
    x0, x1, y0, y1 = _grid_extent(ds)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")


def _seconds(var: Any) -> FloatArray:
    """1-D float seconds of a time-like variable: float seconds, timedelta64, or datetime64
    (result.nc's `seconds since 1970-01-01`, decoded by a plain `xarray.open_dataset`: the
    epoch stands for t = 0)."""
    vals = np.atleast_1d(np.asarray(getattr(var, "values", var)))
    if vals.dtype.kind == "M":
        vals = vals - np.datetime64("1970-01-01T00:00:00", "ns")
    if vals.dtype.kind == "m":
        return vals / np.timedelta64(1, "s")
    return vals.astype(float)


def _nearest_time_index(ds: xr.Dataset, t: float) -> int:
    """Index of the recorded time nearest to ``t``."""
    times = _seconds(ds["time"])
    return int(np.argmin(np.abs(times - t)))


def _poses_at(ds: xr.Dataset, k: int) -> FloatArray:
    """(N, 3) poses [x, y, theta] at time index ``k``."""
    return np.stack(
        [
            np.asarray(ds["pos_x"].values[k], dtype=float),
            np.asarray(ds["pos_y"].values[k], dtype=float),
            np.asarray(ds["theta"].values[k], dtype=float),
        ],
        axis=-1,
    )


def _sector_polygon(pose: FloatArray, radius: float, half_angle: float, n: int = 24) -> FloatArray:
    """(n + 2, 2) closed outline of the forward sector SF_i of ``pose`` [x, y, theta]."""
    x, y, th = (float(v) for v in pose)
    ang = np.linspace(th - half_angle, th + half_angle, n)
    pts = np.empty((n + 2, 2))
    pts[0] = pts[-1] = (x, y)
    pts[1:-1, 0] = x + radius * np.cos(ang)
    pts[1:-1, 1] = y + radius * np.sin(ang)
    return pts


def _agent_sectors(ds: xr.Dataset) -> tuple[FloatArray, FloatArray]:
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


def _draw_agents(
    ax: Axes, ds: xr.Dataset, poses: FloatArray, marker_size: float = 3.0
) -> tuple[list[Any], Any]:
    """Agents as small markers with their forward sensing sector outlines (each its own R_i,
    alpha_i); (the sector lines, one per agent, the markers' line). The markers are the last
    line added."""
    radii, halves = _agent_sectors(ds)
    style = _sector_style(0.7)
    sectors = []
    for pose, radius, half in zip(poses, radii.tolist(), halves.tolist(), strict=True):
        poly = _sector_polygon(pose, radius, half)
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


def _panel_label(k: int) -> str:
    """'(a)', '(b)', ... as in Fig. 5(a)-(o); numbers past (z)."""
    return f"({string.ascii_lowercase[k]})" if k < 26 else f"({k + 1})"


def _montage_shape(n: int, max_cols: int = 5) -> tuple[int, int]:
    """(rows, cols) for ``n`` panels, at most ``max_cols`` wide, filled evenly (15 -> 3 x 5)."""
    rows = max(1, math.ceil(n / max_cols))
    cols = max(1, math.ceil(n / rows))
    return rows, cols


def _fmt_time(t: float) -> str:
    """Seconds without a trailing '.0' and with at most two decimals: 50, 16.33."""
    return f"{t:.0f}" if abs(t - round(t)) < 1e-9 else f"{t:.2f}".rstrip("0").rstrip(".")


def _sector_style(width: float) -> dict[str, Any]:
    """White sector outline with a thin dark halo, visible on both blue and yellow."""
    from matplotlib import patheffects

    halo = [patheffects.withStroke(linewidth=width + 1.0, foreground="0.1")]
    return {"color": "w", "linewidth": width, "path_effects": halo}


# -------------------------------------------------------------------------- Fig. 2


def sensing_figure(
    fp: Footprint, resolution: int = 121, fig: Figure | SubFigure | None = None
) -> Drawn:
    """The paper's Fig. 2: S_i(q_i, p) of Eq. (3) for an agent at the origin with theta = 0.

    Left, the surface over the forward sector SF_i (sampled on a polar mesh of
    ``resolution`` x ``resolution`` points, so the sector's edges are exact); right, the top view
    with contours. The supremum R^2 alpha / (alpha + 2 R^2), reached as d -> 0 along phi = 0, is
    marked and annotated (the apex itself is excluded, S = 0 there).

    fig: a Figure or SubFigure to fill with the two panels; None: a new off-screen figure.
    artists: ``'surface'``, ``'contours'`` (filled, then lines), ``'outline'`` (SF_i's edge),
    ``'colorbar'``.
    """
    if resolution < 8:
        raise ValueError(f"resolution must be >= 8, got {resolution}")
    big_r, alpha = fp.radius, fp.half_angle
    dist = np.linspace(big_r * 1e-3, big_r, resolution)
    phi = np.linspace(-alpha, alpha, resolution)
    dd, pp = np.meshgrid(dist, phi)
    xx, yy = dd * np.cos(pp), dd * np.sin(pp)
    pts = np.stack([xx.ravel(), yy.ravel()], axis=-1)
    ss = sensing_function(pts, np.zeros(3), fp).reshape(xx.shape)
    s_max = fp.max_sensing
    cmap = coverage_colormap()

    fig = fig if fig is not None else _new_figure(11.0, 4.8)
    gs = fig.add_gridspec(1, 2, width_ratios=(1.25, 1.0))
    ax3 = fig.add_subplot(gs[0, 0], projection="3d")
    surface = ax3.plot_surface(
        xx,
        yy,
        ss,
        cmap=cmap,
        vmin=0.0,
        vmax=s_max,
        rcount=60,
        ccount=60,
        linewidth=0.1,
        edgecolor=(0, 0, 0, 0.15),
        antialiased=True,
    )
    ax3.scatter([0.0], [0.0], [s_max], color="r", s=18, depthshade=False)
    ax3.text(0.0, 0.0, 1.06 * s_max, "max", color="r", fontsize=8)
    ax3.text2D(
        0.02,
        0.95,
        rf"max $S = \frac{{R^2\alpha}}{{\alpha + 2R^2}} = {s_max:.3f}$"
        "\n"
        r"(supremum at $\varphi = 0$, $d \to 0$)",
        transform=ax3.transAxes,
        fontsize=9,
        va="top",
        bbox={"boxstyle": "round,pad=0.3", "facecolor": "white", "edgecolor": "0.6"},
    )
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("S")
    ax3.set_zlim(0.0, 1.15 * s_max)
    ax3.view_init(elev=30, azim=-60)
    ax3.set_title("surface over the forward sector $SF_i$", fontsize=10)

    ax2 = fig.add_subplot(gs[0, 1])
    levels = np.linspace(0.0, s_max, 14)
    cs = ax2.contourf(xx, yy, ss, levels=levels, cmap=cmap, vmin=0.0, vmax=s_max)
    lines = ax2.contour(xx, yy, ss, levels=levels[1:-1:2], colors="k", linewidths=0.4, alpha=0.5)
    outline = _sector_polygon(np.zeros(3), big_r, alpha, n=64)
    edge = ax2.plot(outline[:, 0], outline[:, 1], color="k", linewidth=1.0)
    ax2.plot([0.0], [0.0], marker="o", color="r", markersize=4, label="agent i (apex)")
    ax2.annotate(
        "",
        xy=(0.25 * big_r, 0.0),
        xytext=(0.0, 0.0),
        arrowprops={"arrowstyle": "-|>", "color": "r", "linewidth": 1.2},
    )
    ax2.legend(loc="upper left", fontsize=8)
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    ax2.set_aspect("equal")
    pad = 0.08 * big_r
    ax2.set_xlim(-pad, big_r + pad)
    ax2.set_ylim(-big_r * math.sin(alpha) - pad, big_r * math.sin(alpha) + pad)
    ax2.set_title("top view", fontsize=10)
    bar = fig.colorbar(cs, ax=ax2, label="S", shrink=0.85)
    fig.suptitle(
        rf"Sensing function $S_i(q_i, p)$, Eq. (3): $R$ = {big_r:g} m, "
        rf"$\alpha$ = {math.degrees(alpha):.4g}°, agent at the origin, $\theta_i = 0$"
    )
    return Drawn(
        fig,
        [ax3, ax2, bar.ax],
        {"surface": [surface], "contours": [cs, lines], "outline": edge, "colorbar": [bar]},
    )


def plot_sensing(fp: Footprint, path: PathLike, resolution: int = 121, dpi: float = 150) -> Path:
    """Write the paper's Fig. 2 (S_i of Eq. (3) over SF_i) to ``path``; see ``sensing_figure``."""
    return sensing_figure(fp, resolution).savefig(path, dpi)


# -------------------------------------------------------------------------- Fig. 4


def avoidance_grid(
    params: AvoidanceParams,
    resolution: int = 241,
    x_range: tuple[float, float] = (-2.0, 10.0),
    y_range: tuple[float, float] = (-6.0, 6.0),
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """A_ij of Eq. (13) for agent i at the origin, theta_i = 0, and agent j at each grid point.

    Returns xx, yy, A, each (resolution, resolution), computed with ``pair_avoidance``.
    """
    if resolution < 8:
        raise ValueError(f"resolution must be >= 8, got {resolution}")
    xs = np.linspace(*x_range, resolution)
    ys = np.linspace(*y_range, resolution)
    xx, yy = np.meshgrid(xs, ys)
    p_j = np.stack([xx.ravel(), yy.ravel()], axis=-1)
    p_i = np.zeros_like(p_j)
    res = pair_avoidance(p_i, np.zeros(p_j.shape[0]), p_j, params)
    return xx, yy, res.A.reshape(xx.shape)


def avoidance_figure(
    params: AvoidanceParams, resolution: int = 241, fig: Figure | SubFigure | None = None
) -> Drawn:
    """The paper's Fig. 4: the conical avoidance function A_ij of Eq. (13).

    Agent i sits at the origin with theta_i = 0; agent j is placed at every point of
    x in [-2, 10], y in [-6, 6]. Left, the surface (z from 0 to 1); right, the top view with the
    safety circle r, the detection circle R and the rays at +-beta and +-alpha of the forward and
    rear sectors. As printed in Eq. (7), A_ij = 0 inside r.

    fig: a Figure or SubFigure to fill with the two panels; None: a new off-screen figure.
    artists: ``'surface'``, ``'mesh'`` (the top view, its array A_ij), ``'circles'`` (r, R),
    ``'rays'``, ``'colorbar'``.
    """
    xx, yy, aa = avoidance_grid(params, resolution)
    big_r, small_r = params.detection_radius, params.safety_radius
    alpha, beta = params.half_angle, params.beta
    cmap = coverage_colormap()

    fig = fig if fig is not None else _new_figure(11.5, 4.8)
    gs = fig.add_gridspec(1, 2, width_ratios=(1.2, 1.0))
    ax3 = fig.add_subplot(gs[0, 0], projection="3d")
    surface = ax3.plot_surface(
        xx,
        yy,
        aa,
        cmap=cmap,
        vmin=0.0,
        vmax=1.0,
        rcount=resolution,
        ccount=resolution,
        linewidth=0,
        antialiased=False,
    )
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel(r"$A_{ij} = \sigma_{ij}P_{ij} + (1-\sigma_{ij})V_{ij}$")
    ax3.set_zlim(0.0, 1.0)
    ax3.set_xlim(float(xx.min()), float(xx.max()))
    ax3.set_ylim(float(yy.min()), float(yy.max()))
    ax3.view_init(elev=30, azim=-50)
    ax3.set_title("surface", fontsize=10)

    ax2 = fig.add_subplot(gs[0, 1])
    mesh = ax2.pcolormesh(xx, yy, aa, cmap=cmap, vmin=0.0, vmax=1.0, shading="auto")
    t = np.linspace(0.0, 2.0 * math.pi, 256)
    circles = ax2.plot(
        small_r * np.cos(t), small_r * np.sin(t), "r--", linewidth=1.0, label=f"r = {small_r:g} m"
    )
    circles += ax2.plot(
        big_r * np.cos(t), big_r * np.sin(t), "w--", linewidth=1.0, label=f"R = {big_r:g} m"
    )
    rays = []
    for axis in (0.0, math.pi):
        for sign in (-1.0, 1.0):
            for ang, style, name in ((alpha, "-", "alpha"), (beta, ":", "beta")):
                a = axis + sign * ang
                rays += ax2.plot(
                    [0.0, big_r * math.cos(a)],
                    [0.0, big_r * math.sin(a)],
                    color="w",
                    linestyle=style,
                    linewidth=1.0,
                    label=(
                        rf"$\pm\{name}$ = {math.degrees(ang):.4g}°"
                        if axis == 0.0 and sign > 0
                        else None
                    ),
                )
    ax2.annotate(
        "",
        xy=(1.2, 0.0),
        xytext=(0.0, 0.0),
        arrowprops={"arrowstyle": "-|>", "color": "r", "linewidth": 1.2},
    )
    ax2.plot([0.0], [0.0], "o", color="r", markersize=4, label="agent i, $\\theta_i$ = 0")
    ax2.set_xlim(float(xx.min()), float(xx.max()))
    ax2.set_ylim(float(yy.min()), float(yy.max()))
    ax2.set_aspect("equal")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    ax2.set_title("top view", fontsize=10)
    leg = ax2.legend(loc="upper right", fontsize=7, framealpha=0.85)
    leg.get_frame().set_facecolor("0.85")
    bar = fig.colorbar(mesh, ax=ax2, label=r"$A_{ij}$", shrink=0.85)
    fig.suptitle(
        r"Conical avoidance function $A_{ij}$, Eq. (13): agent $i$ at the origin, "
        rf"$\theta_i = 0$ (R = {big_r:g} m, r = {small_r:g} m, "
        rf"$\alpha$ = {math.degrees(alpha):.4g}°, $\beta$ = {math.degrees(beta):.4g}°)"
    )
    return Drawn(
        fig,
        [ax3, ax2, bar.ax],
        {"surface": [surface], "mesh": [mesh], "circles": circles, "rays": rays, "colorbar": [bar]},
    )


def plot_avoidance(
    params: AvoidanceParams, path: PathLike, resolution: int = 241, dpi: float = 150
) -> Path:
    """Write the paper's Fig. 4 (A_ij of Eq. (13)) to ``path``; see ``avoidance_figure``."""
    return avoidance_figure(params, resolution).savefig(path, dpi)


# -------------------------------------------------------------------------- Fig. 5


#: Fixed layout of the montage, in points (1/72 in): the room around the panels for the
#: tick marks and labels, titles, the shared colour bar. Drawn with these font sizes (panel
#: titles 9, tick labels 7, axis labels 8, suptitle 12, colour bar 10), so the figure needs no
#: layout engine, whose extra drawing pass cost as much as the drawing itself.
_MONTAGE_PT = {"tick": 7.0, "label": 14.0, "title": 19.0, "top": 22.0, "hgap": 10.0,
               "vgap": 7.0, "cbar_gap": 16.0, "cbar_text": 48.0, "edge": 4.0}  # fmt: skip


def _map_ticks(lo: float, hi: float) -> list[float]:
    """The montage's ticks on [lo, hi]: MaxNLocator(4)'s, only those in view (matplotlib
    makes a tick object, the costliest part of drawing a panel, for each one it is given)."""
    from matplotlib.ticker import MaxNLocator

    slack = 1e-9 * (hi - lo)
    return [float(v) for v in MaxNLocator(4).tick_values(lo, hi) if lo - slack <= v <= hi + slack]


def _tick_label_width(lo: float, hi: float, fontsize: float) -> float:
    """Width [pt] of the widest montage tick label on [lo, hi] (DejaVu Sans digits are
    0.64 em wide)."""
    chars = max((len(f"{v:g}") for v in _map_ticks(lo, hi)), default=1)
    return 0.64 * fontsize * chars


def _montage_grid(
    rows: int, cols: int, aspect: float, panel: float, ylabel_w: float
) -> tuple[tuple[float, float], dict[str, float], tuple[float, float, float, float]]:
    """((width, height) [in], the gridspec's left/right/bottom/top/wspace/hspace, the colour
    bar's [left, bottom, width, height] in figure fractions) for rows x cols panels of
    ``panel`` x ``panel * aspect`` inches."""
    pt = {k: v / 72.0 for k, v in _MONTAGE_PT.items()}
    left = pt["tick"] + ylabel_w / 72.0 + pt["label"] + pt["edge"]
    bottom = pt["tick"] + 9.0 / 72.0 + pt["label"] + pt["edge"]
    top = pt["top"] + pt["title"]
    ph = panel * aspect
    span_w = cols * panel + (cols - 1) * pt["hgap"]
    span_h = rows * ph + (rows - 1) * (pt["vgap"] + pt["title"])
    cbar_len = 0.9 * span_h
    cbar_w = cbar_len / 20.0
    width = left + span_w + pt["cbar_gap"] + cbar_w + pt["cbar_text"]
    height = bottom + span_h + top
    grid = {
        "left": left / width,
        "right": (left + span_w) / width,
        "bottom": bottom / height,
        "top": (bottom + span_h) / height,
        "wspace": pt["hgap"] / panel,
        "hspace": (pt["vgap"] + pt["title"]) / ph,
    }
    cbar = (
        (left + span_w + pt["cbar_gap"]) / width,
        (bottom + 0.05 * span_h) / height,
        cbar_w / width,
        cbar_len / height,
    )
    return (width, height), grid, cbar


def coverage_montage_figure(
    ds: xr.Dataset, fig: Figure | SubFigure | None = None, panel_size: float = 2.5
) -> Drawn:
    """The paper's Fig. 5: the global coverage level Q at every ``snapshot_time``.

    One panel per snapshot (3 x 5 for the paper's 15), titled "(a) t = ... s", each one raster
    image of Q (``artists['images']``; its array Q with NaN outside D). Colours run from blue
    (Q = 0) to yellow (Q = C*, ``ds.attrs['c_star']``); Q > C* is clipped to yellow, cells
    outside D grey, obstacles outlined. Agents are drawn at the recorded time nearest each
    snapshot with their forward sensing sector (``'sectors'``, one line per agent and panel;
    ``'agents'``, the markers). One colour bar is shared by all panels.

    fig: a Figure or SubFigure to fill (its own layout applies); None: a new off-screen figure,
    laid out in fixed margins, with panels ``panel_size`` inches wide.
    """
    from matplotlib.ticker import FixedLocator

    levels = list(ds["coverage_snapshot"].values) if "coverage_snapshot" in ds else []
    times = list(_seconds(ds["snapshot_time"])) if levels else []
    labels = [f"{_panel_label(k)} t = {_fmt_time(t)} s" for k, t in enumerate(times)]
    if not levels:  # no snapshots recorded: show the final level alone
        t_end = float(_seconds(ds["time"])[-1])
        levels, times = [ds["final_coverage"].values], [t_end]
        labels = [f"final, t = {_fmt_time(t_end)} s (no snapshots)"]
    n = len(levels)
    rows, cols = _montage_shape(n)
    x0, x1, y0, y1 = _grid_extent(ds)
    aspect = (y1 - y0) / (x1 - x0)
    x_ticks, y_ticks = _map_ticks(x0, x1), _map_ticks(y0, y1)
    cbar_rect, size = None, (0.0, 0.0)
    if fig is None:
        size, grid, cbar_rect = _montage_grid(
            rows, cols, aspect, panel_size, _tick_label_width(y0, y1, 7.0)
        )
        fig = _new_figure(*size, layout="none")
        axes = fig.add_gridspec(rows, cols, **grid).subplots(
            sharex=True, sharey=True, squeeze=False
        )
    else:
        axes = fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True)
    drawn: dict[str, list[Any]] = {"images": [], "sectors": [], "agents": [], "obstacles": []}
    panels = []
    for k, ax in enumerate(axes.flat):
        if k >= n:
            ax.set_visible(False)
            continue
        panels.append(ax)
        drawn["images"].append(_draw_level(ax, ds, levels[k]))
        drawn["obstacles"] += _draw_obstacles(ax, ds)
        sectors, dots = _draw_agents(
            ax, ds, _poses_at(ds, _nearest_time_index(ds, float(times[k])))
        )
        drawn["sectors"] += sectors
        drawn["agents"].append(dots)
        _finish_map_axes(ax, ds)
        # y given: the title is not moved above tick labels the panel has none of on top (for
        # the inner panels, whose labels sharex hides, that search measured every tick)
        ax.set_title(labels[k], fontsize=9, y=1.0)
        ax.tick_params(labelsize=7)
        ax.xaxis.set_major_locator(FixedLocator(x_ticks))
        ax.yaxis.set_major_locator(FixedLocator(y_ticks))
    for ax in axes[-1, :]:
        ax.set_xlabel("x [m]", fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("y [m]", fontsize=8)
    image = drawn["images"][-1]
    if "c_star" in ds:  # a priority map: the share of each cell's own target
        label = "Q / C*(p)"
        title = "Coverage level over the cell's target, Q / C*(p) (yellow = covered)"
    else:
        label = "coverage level Q"
        c_star = float(ds.attrs.get("c_star", 1.0))
        title = f"Coverage level Q (blue = 0, yellow = C* = {c_star:g})"
    if cbar_rect is None:
        cbar = fig.colorbar(image, ax=axes.ravel().tolist(), label=label, shrink=0.9)
        drawn["title"] = [fig.suptitle(title)]
    else:
        cbar = fig.colorbar(image, cax=fig.add_axes(cbar_rect), label=label)
        y_title = 1.0 - _MONTAGE_PT["edge"] / 72.0 / size[1]
        drawn["title"] = [fig.suptitle(title, y=y_title, fontsize=12)]
    drawn["colorbar"] = [cbar]
    return Drawn(fig, [*panels, cbar.ax], drawn)


def priority_figure(ds: xr.Dataset, fig: Figure | SubFigure | None = None) -> Drawn:
    """The priority map of a run (``ds['c_star']``, docs/priority.md): (a) the target C*(p)
    of every cell of D (grey outside D, obstacles outlined); (b) at the final time, the cells
    covered (Q >= C*(p), yellow) and the rest coloured by Q / C*(p).

    fig: a Figure or SubFigure to fill with the two panels; None: a new off-screen figure.
    artists: ``'images'`` (C*(p), then Q / C*(p), NaN outside D), ``'colorbars'``,
    ``'obstacles'``."""
    from matplotlib import colormaps

    if "c_star" not in ds:
        raise ValueError("the dataset has no priority map (variable 'c_star'): C* is constant")
    x0, x1, y0, y1 = _grid_extent(ds)
    aspect = (y1 - y0) / (x1 - x0)
    fig = fig if fig is not None else _new_figure(9.0, 4.0 * aspect + 0.9)
    ax_map, ax_fin = fig.subplots(1, 2, sharex=True, sharey=True)
    target = np.asarray(ds["c_star"].values, dtype=float)
    im = ax_map.imshow(
        _masked_level(ds, target), origin="lower", extent=_grid_extent(ds),
        cmap=colormaps["magma"].with_extremes(bad=OUTSIDE_COLOUR), vmin=0.0,
        vmax=float(target.max()), interpolation="nearest",
    )  # fmt: skip
    bars = [fig.colorbar(im, ax=ax_map, label="C*(p)", shrink=0.9)]
    ax_map.set_title("(a) target level C*(p)", fontsize=10)
    fin = _draw_level(ax_fin, ds, ds["final_coverage"].values)
    t_end = float(_seconds(ds["time"])[-1])
    bars.append(fig.colorbar(fin, ax=ax_fin, label="Q / C*(p)", shrink=0.9))
    ax_fin.set_title(f"(b) Q / C*(p) at t = {_fmt_time(t_end)} s", fontsize=10)
    obstacles = []
    for ax in (ax_map, ax_fin):
        obstacles += _draw_obstacles(ax, ds)
        _finish_map_axes(ax, ds)
        ax.set_xlabel("x [m]")
    ax_map.set_ylabel("y [m]")
    return Drawn(
        fig,
        [ax_map, ax_fin, *(c.ax for c in bars)],
        {"images": [im, fin], "colorbars": list(bars), "obstacles": obstacles},
    )


def plot_priority(ds: xr.Dataset, path: PathLike, dpi: float = 150) -> Path:
    """Write the priority map figure to ``path``; see ``priority_figure``."""
    return priority_figure(ds).savefig(path, dpi)


def plot_coverage_montage(ds: xr.Dataset, path: PathLike, dpi: float = 150) -> Path:
    """Write the paper's Fig. 5 (snapshots) to ``path``; see ``coverage_montage_figure``."""
    return coverage_montage_figure(ds).savefig(path, dpi)


def render_state(
    ds: xr.Dataset, level: FloatArray, poses: FloatArray, size: float = 4.0, dpi: float = 80
) -> np.ndarray:
    """(H, W, 3) uint8 image of one montage panel: the level Q (ny, nx) of the dataset's grid
    with the agents at ``poses`` (N, 3) and their sectors, drawn offscreen (the learning env's
    ``render``)."""
    fig = _new_figure(size, size, dpi=dpi)
    ax = fig.add_subplot()
    _draw_level(ax, ds, level)
    _draw_obstacles(ax, ds)
    _draw_agents(ax, ds, np.asarray(poses, dtype=float))
    _finish_map_axes(ax, ds)
    ax.set_xticks([])
    ax.set_yticks([])
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())  # type: ignore[attr-defined]
    return np.ascontiguousarray(rgba[..., :3])


# -------------------------------------------------------------------------- Fig. 6


def distances_figure(ds: xr.Dataset, ax: Axes | None = None) -> Drawn:
    """The paper's Fig. 6(a): every pairwise distance d_ij over time, with the r and R lines.

    The safety radius r is red ("Avoidance r"), the detection radius R black dashed ("Detection R").
    With fewer than two agents there is no pair: only the two lines and a note are drawn.
    Teams without pair distances (more than 16 agents) show the nearest-neighbour band.

    ax: the Axes to draw on; None: a new off-screen figure. artists: ``'pairs'`` (one line per
    pair, its data (time [s], d_ij)), ``'radii'`` (r, then each R), ``'notes'``, ``'legend'``.
    """
    ax, own = _single_axes(ax, 8.2, 4.2)
    drawn: dict[str, list[Any]] = {"pairs": [], "radii": [], "notes": []}
    t = _seconds(ds["time"])
    n_pairs = int(ds.sizes.get("pair", 0)) if "pair_distance" in ds else 0
    if n_pairs:
        dist = np.asarray(ds["pair_distance"].values, dtype=float)
        pi_ = np.asarray(ds["pair_i"].values) if "pair_i" in ds.coords else np.arange(n_pairs)
        pj_ = np.asarray(ds["pair_j"].values) if "pair_j" in ds.coords else np.arange(n_pairs)
        for k in range(n_pairs):
            label = f"$d_{{{int(pi_[k])}{int(pj_[k])}}}$"
            drawn["pairs"] += ax.plot(t, dist[:, k], linewidth=1.0, label=label)
        d_min = float(np.nanmin(dist))
        drawn["notes"].append(
            ax.text(
                0.99,
                0.02,
                f"min d = {d_min:.3g} m",
                transform=ax.transAxes,
                ha="right",
                va="bottom",
                fontsize=8,
            )
        )
    elif "nearest_distance" in ds and int(ds.sizes.get("agent", 0)) > 1:
        near = np.asarray(ds["nearest_distance"].values, dtype=float)
        drawn["nearest"] = [
            ax.fill_between(t, near.min(axis=1), np.median(near, axis=1), color="C0", alpha=0.3,
                            label="nearest neighbour: min to median"),
            *ax.plot(t, near.min(axis=1), color="C0", linewidth=1.0),
        ]  # fmt: skip
        drawn["notes"].append(ax.text(0.99, 0.02, f"min d = {float(np.nanmin(near)):.3g} m",
                                      transform=ax.transAxes, ha="right", va="bottom",
                                      fontsize=8))  # fmt: skip
    else:
        drawn["notes"].append(
            ax.text(
                0.5,
                0.75,
                "single agent: no inter-agent distances",
                transform=ax.transAxes,
                ha="center",
                va="center",
                color="0.4",
            )
        )
    drawn["radii"].append(
        ax.axhline(float(ds.attrs["safety_radius"]), color="r", linewidth=1.5, label="Avoidance r")
    )
    radii = sorted(set(_agent_sectors(ds)[0].tolist()))  # one line per sensor of a mixed team
    for k, big_r in enumerate(radii):
        drawn["radii"].append(
            ax.axhline(
                big_r,
                color="k",
                linestyle=("--", ":", "-.")[k % 3],
                linewidth=1.5,
                label="Detection R" if len(radii) == 1 else f"Detection R = {big_r:g} m",
            )
        )
    if t.size > 1:
        ax.set_xlim(float(t[0]), float(t[-1]))
    ax.set_ylim(0.0, max(ax.get_ylim()[1], 1.15 * max(radii)))
    ax.set_title("Inter-agent distances")
    ax.set_xlabel("Time [s]")
    ax.set_ylabel("Distance [m]")
    ax.grid(True, alpha=0.3)
    legend = ax.legend(
        fontsize=8, ncol=2 if n_pairs > 12 else 1, loc="upper left", bbox_to_anchor=(1.01, 1.0)
    )
    drawn["legend"] = [legend]
    if own:
        _place_twice(ax, legend)
    return Drawn(ax.figure, [ax], drawn)


def plot_distances(ds: xr.Dataset, path: PathLike, dpi: float = 150) -> Path:
    """Write the paper's Fig. 6(a) (pairwise distances) to ``path``; see ``distances_figure``."""
    return distances_figure(ds).savefig(path, dpi)


def error_figure(ds: xr.Dataset, ax: Axes | None = None) -> Drawn:
    """The paper's Fig. 6(b): normalised global coverage error E(t)/E(0) of Eq. (6).

    The final value is annotated like the paper's data tip ("X: 600 Y: 0.003921"), the
    supervisor's activation instants (``activation_time``) are light vertical lines, and the
    plain covered fraction (share of D with Q >= C*) is a second, dashed line.

    ax: the Axes to draw on; None: a new off-screen figure. artists: ``'error'`` (the E/E0
    line, its data (time [s], E/E0)), ``'covered'``, ``'activations'``, ``'final'`` (marker and
    note), ``'legend'``.
    """
    ax, own = _single_axes(ax, 8.2, 4.2)
    drawn: dict[str, list[Any]] = {"activations": [], "covered": [], "final": []}
    t = _seconds(ds["time"])
    err = np.asarray(ds["normalized_error"].values, dtype=float)
    if "activation_time" in ds:
        acts = _seconds(ds["activation_time"])
        for k, ta in enumerate(acts):
            line = ax.axvline(
                float(ta),
                color="0.6",
                linewidth=0.8,
                alpha=0.5,
                zorder=0,
                label="supervisor activation" if k == 0 else None,
            )
            drawn["activations"].append(line)
    drawn["error"] = ax.plot(t, err, color="tab:blue", linewidth=1.6, label="E(t)/E(0)")
    if "covered_fraction" in ds:
        drawn["covered"] = ax.plot(
            t,
            np.asarray(ds["covered_fraction"].values, dtype=float),
            color="tab:orange",
            linestyle="--",
            linewidth=1.2,
            label="covered fraction (Q ≥ C*)",
        )
    finite = np.flatnonzero(np.isfinite(err))
    if finite.size:
        k = int(finite[-1])
        drawn["final"] = ax.plot([t[k]], [err[k]], "o", color="tab:blue", markersize=4)
        note = ax.annotate(
            f"t = {_fmt_time(float(t[k]))} s\nE/E0 = {err[k]:.4g}",
            xy=(float(t[k]), float(err[k])),
            xytext=(-10, 40),
            textcoords="offset points",
            ha="right",
            fontsize=8,
            bbox={"boxstyle": "round,pad=0.3", "facecolor": "white", "edgecolor": "0.5"},
            arrowprops={"arrowstyle": "-", "color": "0.3"},
        )
        drawn["final"].append(note)
    if t.size > 1:
        ax.set_xlim(float(t[0]), float(t[-1]))
    ax.set_ylim(0.0, 1.0)
    ax.set_title("Normalized coverage error")
    ax.set_xlabel("Time [s]")
    ax.set_ylabel("E(t) / E(0)")
    ax.grid(True, alpha=0.3)
    drawn["legend"] = [ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))]
    if own:
        _place_twice(ax, drawn["legend"][0])
    return Drawn(ax.figure, [ax], drawn)


def plot_error(ds: xr.Dataset, path: PathLike, dpi: float = 150) -> Path:
    """Write the paper's Fig. 6(b) (normalised error) to ``path``; see ``error_figure``."""
    return error_figure(ds).savefig(path, dpi)


# ----------------------------------------------------------------- trajectories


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
    gap = np.diff(_seconds(ds["time"]))[:, None]
    if "u" not in ds:
        return np.asarray(step > tol)
    speed = np.abs(np.nan_to_num(np.asarray(ds["u"].values, dtype=float)))
    sim_dt = float(ds.attrs.get("dt", 0.0))
    every_step = gap <= 1.5 * sim_dt if sim_dt > 0 else np.zeros_like(gap, dtype=bool)
    reach = np.where(every_step, speed[:-1], speed.max(axis=0, initial=0.0)[None, :]) * gap
    return np.asarray(step > factor * reach + tol)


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


def trajectories_figure(ds: xr.Dataset, ax: Axes | None = None, colorbar: bool = True) -> Drawn:
    """Agent paths over the final coverage level (companion of Figs. 5-6).

    The backdrop is ``final_coverage`` in light greys (`backdrop_colormap`: white where
    covered, Q >= C*, grey where Q = 0, dark grey outside D; Q / C*(p) with a priority map) and
    the paths are drawn in strong colours over it (`draw_paths`): the Fig. 5 colours would end
    a successful run fully yellow, under orange and yellow paths. Obstacles are outlined.

    ax: the Axes to draw on (the colour bar, if any, takes its room from it); None: a new
    off-screen figure. artists: ``'images'`` (the backdrop, its array Q with NaN outside D),
    the roles of `draw_paths`, ``'obstacles'``, ``'legend'``, ``'colorbar'``.
    """
    x0, x1, y0, y1 = _grid_extent(ds)
    aspect = (y1 - y0) / (x1 - x0)
    ax, own = _single_axes(ax, 8.0, 1.6 + 5.0 * min(2.0, aspect))
    image = _draw_level(ax, ds, ds["final_coverage"].values, cmap=backdrop_colormap())
    drawn: dict[str, list[Any]] = {
        "images": [image],
        "obstacles": _draw_obstacles(ax, ds, linewidth=1.2),
    }
    drawn.update(draw_paths(ax, ds))
    # legend proxies for the marker meanings
    ax.plot([], [], "o", color="w", markeredgecolor="k", label="start")
    ax.plot([], [], marker=(3, 0, -90.0), linestyle="none", color="w", markeredgecolor="k",
            label="end (heading)")  # fmt: skip
    if drawn["jumps"]:
        ax.plot([], [], color="k", linestyle=(0, (2, 2)), linewidth=0.9, label="jump (waypoint)")
    _finish_map_axes(ax, ds)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    t_end = float(_seconds(ds["time"])[-1])
    ax.set_title(f"Agent trajectories over the final coverage level (t = {_fmt_time(t_end)} s)")
    drawn["legend"] = [
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    ]
    axes = [ax]
    label = "Q / C*(p)" if "c_star" in ds else "coverage level Q"
    if own:
        from matplotlib import rcParams

        fig = ax.get_figure(root=True)
        assert fig is not None
        renderer = _renderer(fig)
        pt = 1.0 / 72.0
        ticks = (rcParams["xtick.major.size"] + rcParams["xtick.major.pad"]) * pt
        tick_h = _text_size(renderer, "0.0", rcParams["xtick.labelsize"])[1]
        lab_h = _text_size(renderer, "Ay", rcParams["axes.labelsize"])[1]
        under = ticks + tick_h + rcParams["axes.labelpad"] * pt + lab_h  # the bar's texts
        bar_h, gap = 0.13, 0.3
        left, _, w, _ = _place_twice(
            ax, drawn["legend"][0], aspect, below=gap + bar_h + under if colorbar else 0.0
        )
        if colorbar:
            width, height = fig.get_size_inches()
            bar_w = min(4.5, 0.85 * w)
            rect = ((left + 0.5 * (w - bar_w)) / width, (4.0 * pt + under) / height,
                    bar_w / width, bar_h / height)  # fmt: skip
            bar = fig.colorbar(image, cax=fig.add_axes(rect), label=label, orientation="horizontal")
            drawn["colorbar"] = [bar]
            axes.append(bar.ax)
    elif colorbar:
        bar = ax.figure.colorbar(
            image, ax=ax, label=label, shrink=0.6, location="bottom", aspect=40
        )
        drawn["colorbar"] = [bar]
        axes.append(bar.ax)
    return Drawn(ax.figure, axes, drawn)


def plot_trajectories(ds: xr.Dataset, path: PathLike, dpi: float = 150) -> Path:
    """Write the trajectories figure to ``path``; see ``trajectories_figure``."""
    return trajectories_figure(ds).savefig(path, dpi)


# -------------------------------------------------------------------------- animation


def _animation_frames(
    ds: xr.Dataset, max_frames: int
) -> tuple[FloatArray, list[np.ndarray], list[str]]:
    """Frame times, coverage levels and coverage captions for ``animate``.

    With a ``coverage_frames(frame, y, x)`` variable (coordinate ``frame_time``) those frames are
    used (subsampled evenly to ``max_frames``). Otherwise the frames are recorded instants and
    each shows the latest coverage snapshot at or before it (``final_coverage`` counts as a
    snapshot at the last recorded time; before the first snapshot, Q = 0 is shown).
    """
    if "coverage_frames" in ds:
        fr = ds["coverage_frames"]
        n = int(fr.sizes["frame"])
        pick = np.unique(np.linspace(0, n - 1, min(n, max_frames)).round().astype(int))
        ft = _seconds(ds["frame_time"])[pick]
        frames = [np.asarray(fr.values[k], dtype=float) for k in pick]
        return ft, frames, ["" for _ in pick]
    times = _seconds(ds["time"])
    pick = np.unique(
        np.linspace(0, times.size - 1, min(times.size, max_frames)).round().astype(int)
    )
    ft = times[pick]
    snap_t = list(_seconds(ds["snapshot_time"])) if "snapshot_time" in ds else []
    snap_q = list(ds["coverage_snapshot"].values) if snap_t else []
    if "final_coverage" in ds:
        snap_t.append(float(times[-1]))
        snap_q.append(ds["final_coverage"].values)
    order = np.argsort(snap_t, kind="stable")
    st = np.asarray(snap_t, dtype=float)[order]
    levels: list[np.ndarray] = []
    captions: list[str] = []
    zero = np.zeros((int(ds.sizes["y"]), int(ds.sizes["x"])))
    for t in ft:
        k = int(np.searchsorted(st, t + 1e-9, side="right")) - 1
        if k < 0:
            levels.append(zero)
            captions.append("no snapshot yet")
        else:
            levels.append(np.asarray(snap_q[order[k]], dtype=float))
            captions.append(f"Q from snapshot at t = {_fmt_time(float(st[k]))} s")
    return ft, levels, captions


def animate(
    ds: xr.Dataset,
    path_gif: PathLike,
    fps: int = 10,
    max_frames: int = 200,
    dpi: float = 80,
) -> list[Path]:
    """Animated Fig. 5: agents and their sensing sectors moving over the coverage level.

    Writes a GIF (PillowWriter) at ``path_gif`` and, where ffmpeg is available to matplotlib,
    an MP4 with the same stem next to it. Returns the paths written.

    The coverage level shown is ``coverage_frames(frame, y, x)`` at ``frame_time`` when the
    dataset has it (``anisocov run --animate``); otherwise the result only holds Q at the
    snapshot instants, so each frame shows the latest snapshot at or before its time (named in
    the frame's title) while the agents move at every frame. At most ``max_frames`` frames.
    """
    from matplotlib import animation

    if max_frames < 1:
        raise ValueError(f"max_frames must be >= 1, got {max_frames}")
    if fps < 1:
        raise ValueError(f"fps must be >= 1, got {fps}")
    ft, levels, captions = _animation_frames(ds, max_frames)
    radii, halves = _agent_sectors(ds)

    fig = _new_figure(5.6, 5.0)
    ax = fig.add_subplot()
    image = _draw_level(ax, ds, levels[0])
    _draw_obstacles(ax, ds)
    n_agents = int(ds.sizes["agent"])
    sectors = [ax.plot([], [], zorder=4, **_sector_style(0.9))[0] for _ in range(n_agents)]
    (dots,) = ax.plot(
        [],
        [],
        linestyle="none",
        marker="o",
        markersize=4,
        markerfacecolor="r",
        markeredgecolor="k",
        markeredgewidth=0.5,
        zorder=5,
    )
    _finish_map_axes(ax, ds)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    fig.colorbar(image, ax=ax, label="coverage level Q", shrink=0.85)
    title = ax.set_title("t = 0 s\ncaption", fontsize=9)
    fig.set_dpi(dpi)
    fig.canvas.draw()  # settle the constrained layout once, then freeze it (much faster frames)
    fig.set_layout_engine("none")

    def update(f: int) -> None:
        image.set_data(_masked_level(ds, levels[f]))
        poses = _poses_at(ds, _nearest_time_index(ds, float(ft[f])))
        for line, pose, radius, half in zip(
            sectors, poses, radii.tolist(), halves.tolist(), strict=True
        ):
            poly = _sector_polygon(pose, radius, half)
            line.set_data(poly[:, 0], poly[:, 1])
        dots.set_data(poses[:, 0], poses[:, 1])
        cap = f"\n{captions[f]}" if captions[f] else ""
        title.set_text(f"t = {float(ft[f]):.1f} s{cap}")

    def write(writer: animation.AbstractMovieWriter, out: Path) -> None:
        # one draw per frame (FuncAnimation.save would draw each frame twice)
        with writer.saving(fig, str(out), dpi):
            for f in range(len(ft)):
                update(f)
                writer.grab_frame()

    gif = Path(path_gif)
    gif.parent.mkdir(parents=True, exist_ok=True)
    write(animation.PillowWriter(fps=fps), gif)
    written = [gif]
    if animation.writers.is_available("ffmpeg"):
        mp4 = gif.with_suffix(".mp4")
        write(animation.FFMpegWriter(fps=fps), mp4)
        written.append(mp4)
    return written


# -------------------------------------------------------------------------- all figures


def figure_names(ds: xr.Dataset) -> list[str]:
    """The figures `save_figures` writes for this result, in order (keys of FIGURE_FILES):
    the montage, distances, error and trajectories, and priority for a run with a map."""
    names = ["montage", "distances", "error", "trajectories"]
    return [*names, "priority"] if "c_star" in ds else names


def save_figure(ds: xr.Dataset, name: str, outdir: PathLike, dpi: float = 150) -> Path:
    """Write the one figure `name` (a key of FIGURE_FILES) of a result into ``outdir``."""
    draw = {
        "montage": plot_coverage_montage,
        "distances": plot_distances,
        "error": plot_error,
        "trajectories": plot_trajectories,
        "priority": plot_priority,
    }
    if name not in draw:
        raise ValueError(f"no figure {name!r}; the figures are {', '.join(FIGURE_FILES)}")
    return draw[name](ds, Path(outdir) / FIGURE_FILES[name], dpi=dpi)


def save_figures(ds: xr.Dataset, outdir: PathLike, dpi: float = 150) -> list[Path]:
    """Write the result figures of docs/result-format.md into ``outdir``.

    fig5_coverage.png (Fig. 5), fig6a_distances.png (Fig. 6a), fig6b_error.png (Fig. 6b) and
    trajectories.png, and priority.png for a run with a priority map (`figure_names`).
    Returns the paths written, in that order.
    """
    return [save_figure(ds, name, outdir, dpi) for name in figure_names(ds)]
