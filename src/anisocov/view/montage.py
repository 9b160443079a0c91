"""The paper's Fig. 5, the montage: the global coverage level Q at every snapshot time, one
panel each, with the agents and their forward sectors SF_i; and `render_state`, one such
panel as an image (the learning environment's ``render``).

A montage of our own figure is laid out in fixed margins measured in points (`_MONTAGE_PT`,
`_montage_grid`), drawn with fixed font sizes, so it needs no layout engine: constrained
layout's extra drawing pass cost as much as the drawing itself. Given a Figure or SubFigure
(``fig=``), its own layout applies.
"""

from __future__ import annotations

import math
import string
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..model.geometry import FloatArray
from .drawing import (
    Drawn,
    PathLike,
    draw_agents,
    draw_level,
    draw_obstacles,
    finish_map_axes,
    fmt_time,
    grid_extent,
    map_limits,
    nearest_time_index,
    new_figure,
    poses_at,
    seconds,
)

if TYPE_CHECKING:
    import xarray as xr
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, SubFigure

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


def _panel_label(k: int) -> str:
    """'(a)', '(b)', ... as in Fig. 5(a)-(o); numbers past (z)."""
    return f"({string.ascii_lowercase[k]})" if k < 26 else f"({k + 1})"


def _montage_shape(n: int, max_cols: int = 5) -> tuple[int, int]:
    """(rows, cols) for ``n`` panels, at most ``max_cols`` wide, filled evenly (15 -> 3 x 5)."""
    rows = max(1, math.ceil(n / max_cols))
    cols = max(1, math.ceil(n / rows))
    return rows, cols


@dataclass(frozen=True)
class MontageFrame:
    """A montage's empty figure and panels, made ahead (`montage_frame`), before the dataset
    it will show exists: the output worker makes it while the run simulates, for
    `coverage_montage_figure` to fill. Made by the same calls in the same order as the
    montage makes them itself, so the filled figure has the same pixels. Filled once.

    key: (panels, grid extent (x0, x1, y0, y1) [m], panel size [in]), the figure's only
    inputs; figure: the Figure; axes: (rows, cols) Axes; cbar_rect: the colour bar's
    [left, bottom, width, height] in figure fractions; size: (width, height) [in].
    """

    key: tuple[int, tuple[float, float, float, float], float]
    figure: Figure
    axes: Any
    cbar_rect: tuple[float, float, float, float]
    size: tuple[float, float]


def montage_frame(
    n: int, extent: tuple[float, float, float, float], panel_size: float = 2.5
) -> MontageFrame:
    """The empty figure of a montage of ``n`` panels of a grid of ``extent`` (`grid_extent`:
    x0, x1, y0, y1 [m]), panels ``panel_size`` inches wide, laid out in the fixed margins of
    `_montage_grid`; see `MontageFrame`."""
    x0, x1, y0, y1 = extent
    rows, cols = _montage_shape(n)
    size, grid, cbar_rect = _montage_grid(
        rows, cols, (y1 - y0) / (x1 - x0), panel_size, _tick_label_width(y0, y1, 7.0)
    )
    fig = new_figure(*size, layout="none")
    axes = fig.add_gridspec(rows, cols, **grid).subplots(sharex=True, sharey=True, squeeze=False)
    ticks = _map_ticks(x0, x1), _map_ticks(y0, y1)
    for ax in axes.flat[:n]:  # the tick objects, matplotlib's costliest part of a panel,
        map_limits(ax, extent)  # and the limits (on shared axes: each set on all)
        ax.tick_params(labelsize=7)
        ax.xaxis.get_major_ticks(len(ticks[0]))
        ax.yaxis.get_major_ticks(len(ticks[1]))
    return MontageFrame((n, extent, panel_size), fig, axes, cbar_rect, size)


def coverage_montage_figure(
    ds: xr.Dataset,
    fig: Figure | SubFigure | None = None,
    panel_size: float = 2.5,
    frame: MontageFrame | None = None,
) -> Drawn:
    """The paper's Fig. 5: the global coverage level Q at every ``snapshot_time``.

    One panel per snapshot (3 x 5 for the paper's 15), titled "(a) t = ... s", each one raster
    image of Q (``artists['images']``; its array Q with NaN outside D). Colours run from blue
    (Q = 0) to yellow (Q = C*, ``ds.attrs['c_star']``); Q > C* is clipped to yellow, cells
    outside D grey, obstacles outlined. Agents are drawn at the recorded time nearest each
    snapshot with their forward sensing sector (``'sectors'``, one line per agent and panel;
    ``'agents'``, the markers). One colour bar is shared by all panels.

    fig: a Figure or SubFigure to fill (its own layout applies); None: a new off-screen figure,
    laid out in fixed margins, with panels ``panel_size`` inches wide: ``frame``'s figure
    (`montage_frame`, made ahead) when its key is this montage's, else a new one.
    """
    levels, times, labels = _montage_panels(ds)
    n = len(levels)
    rows, cols = _montage_shape(n)
    x0, x1, y0, y1 = extent = grid_extent(ds)
    ticks = _map_ticks(x0, x1), _map_ticks(y0, y1)
    cbar_rect, size = None, (0.0, 0.0)
    if fig is None:
        if frame is None or frame.key != (n, extent, panel_size):
            frame = montage_frame(n, extent, panel_size)
        fig, axes, cbar_rect, size = frame.figure, frame.axes, frame.cbar_rect, frame.size
        limits_set = True
    else:
        axes = fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True)
        limits_set = False
    drawn: dict[str, list[Any]] = {"images": [], "sectors": [], "agents": [], "obstacles": []}
    panels = []
    for k, ax in enumerate(axes.flat):
        if k >= n:
            ax.set_visible(False)
            continue
        panels.append(ax)
        _draw_panel(ax, ds, levels[k], float(times[k]), labels[k], ticks, drawn, limits_set)
    for ax in axes[-1, :]:
        ax.set_xlabel("x [m]", fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("y [m]", fontsize=8)
    cbar = _montage_colorbar(fig, ds, drawn, axes, cbar_rect, size[1])
    drawn["colorbar"] = [cbar]
    return Drawn(fig, [*panels, cbar.ax], drawn)


def _montage_panels(ds: xr.Dataset) -> tuple[list[Any], list[float], list[str]]:
    """(levels, times [s], titles) of the montage's panels: the snapshots, or the final level
    alone when no snapshot was recorded."""
    levels = list(ds["coverage_snapshot"].values) if "coverage_snapshot" in ds else []
    times = list(seconds(ds["snapshot_time"])) if levels else []
    labels = [f"{_panel_label(k)} t = {fmt_time(t)} s" for k, t in enumerate(times)]
    if not levels:  # no snapshots recorded: show the final level alone
        t_end = float(seconds(ds["time"])[-1])
        levels, times = [ds["final_coverage"].values], [t_end]
        labels = [f"final, t = {fmt_time(t_end)} s (no snapshots)"]
    return levels, times, labels


def _draw_panel(
    ax: Axes,
    ds: xr.Dataset,
    level: Any,
    t: float,
    title: str,
    ticks: tuple[list[float], list[float]],
    drawn: dict[str, list[Any]],
    limits_set: bool = False,
) -> None:
    """One panel of the montage: the level, the obstacles, the agents at the recorded time
    nearest ``t`` with their sectors, the title and the fixed ticks; its artists are added to
    ``drawn`` by role. limits_set: the axes' limits and aspect are already those of
    `finish_map_axes` (a `MontageFrame`'s panel)."""
    from matplotlib.ticker import FixedLocator

    drawn["images"].append(draw_level(ax, ds, level))
    drawn["obstacles"] += draw_obstacles(ax, ds)
    sectors, dots = draw_agents(ax, ds, poses_at(ds, nearest_time_index(ds, t)))
    drawn["sectors"] += sectors
    drawn["agents"].append(dots)
    if not limits_set:
        finish_map_axes(ax, ds)
    # y given: the title is not moved above tick labels the panel has none of on top (for
    # the inner panels, whose labels sharex hides, that search measured every tick)
    ax.set_title(title, fontsize=9, y=1.0)
    ax.tick_params(labelsize=7)
    ax.xaxis.set_major_locator(FixedLocator(ticks[0]))
    ax.yaxis.set_major_locator(FixedLocator(ticks[1]))


def _montage_colorbar(
    fig: Figure | SubFigure,
    ds: xr.Dataset,
    drawn: dict[str, list[Any]],
    axes: Any,
    rect: tuple[float, float, float, float] | None,
    height: float,
) -> Any:
    """The colour bar shared by all panels (of the last panel's image) and the suptitle
    (``drawn['title']``): at ``rect`` with a fixed title position in a figure of our own
    ``height`` inches high, else where the given figure's layout puts them."""
    image = drawn["images"][-1]
    if "c_star" in ds:  # a priority map: the share of each cell's own target
        label = "Q / C*(p)"
        title = "Coverage level over the cell's target, Q / C*(p) (yellow = covered)"
    else:
        label = "coverage level Q"
        c_star = float(ds.attrs.get("c_star", 1.0))
        title = f"Coverage level Q (blue = 0, yellow = C* = {c_star:g})"
    if rect is None:
        cbar = fig.colorbar(image, ax=axes.ravel().tolist(), label=label, shrink=0.9)
        drawn["title"] = [fig.suptitle(title)]
    else:
        cbar = fig.colorbar(image, cax=fig.add_axes(rect), label=label)
        y_title = 1.0 - _MONTAGE_PT["edge"] / 72.0 / height
        drawn["title"] = [fig.suptitle(title, y=y_title, fontsize=12)]
    return cbar


def plot_coverage_montage(
    ds: xr.Dataset, path: PathLike, dpi: float = 150, frame: MontageFrame | None = None
) -> Path:
    """Write the paper's Fig. 5 (snapshots) to ``path``; see ``coverage_montage_figure``
    (``frame``: its figure made ahead, `montage_frame`)."""
    return coverage_montage_figure(ds, frame=frame).savefig(path, dpi)


def render_state(
    ds: xr.Dataset, level: FloatArray, poses: FloatArray, size: float = 4.0, dpi: float = 80
) -> np.ndarray:
    """(H, W, 3) uint8 image of one montage panel: the level Q (ny, nx) of the dataset's grid
    with the agents at ``poses`` (N, 3) and their sectors, drawn offscreen (the learning env's
    ``render``)."""
    fig = new_figure(size, size, dpi=dpi)
    ax = fig.add_subplot()
    draw_level(ax, ds, level)
    draw_obstacles(ax, ds)
    draw_agents(ax, ds, np.asarray(poses, dtype=float))
    finish_map_axes(ax, ds)
    ax.set_xticks([])
    ax.set_yticks([])
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())  # type: ignore[attr-defined]
    return np.ascontiguousarray(rgba[..., :3])
