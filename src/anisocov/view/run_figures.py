"""The figures of a run, from its result Dataset (docs/result-format.md), and the files a run
writes: Fig. 6(a) the pairwise distances d_ij with the r and R lines, Fig. 6(b) the normalised
coverage error E(t)/E(0) of Eq. (6), the agents' trajectories over the final coverage level,
the priority map; `save_figures` writes them with Fig. 5 (`montage`) into a run's folder
(`FIGURE_FILES`).

This module only consumes data; it never runs a simulation. Every figure function follows one
pattern (python-control's ``ctrlplot``, `drawing.Drawn`)::

    drawn = distances_figure(ds)              # a new off-screen Figure (never pyplot's)
    drawn = distances_figure(ds, ax=my_ax)    # drawn on your Axes, nothing else touched
    drawn = priority_figure(ds, fig=my_fig)   # multi-panel ones take a Figure
    drawn.figure, drawn.axes, drawn.artists["pairs"]  # what was drawn, by role

Single-panel figures (distances, error, trajectories) take ``ax=``; multi-panel ones (the
montage, the priority map, the model figures) take ``fig=`` (a Figure or SubFigure) and fill
it. Given an ``ax`` or ``fig``, a function draws there and only there (a colour bar takes its
room from those axes, as ``Figure.colorbar`` does). A ``plot_*`` function builds its figure
off-screen and writes it to a file, returning the path written.

A single-panel figure of our own is placed by measuring the texts around its axes
(`_place_single_axes`: what constrained layout finds, without its drawing pass).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .drawing import (
    OUTSIDE_COLOUR,
    Drawn,
    PathLike,
    agent_sectors,
    backdrop_colormap,
    check_figure_format,
    draw_level,
    draw_obstacles,
    draw_paths,
    figure_path,
    finish_map_axes,
    fmt_time,
    grid_extent,
    masked_level,
    new_figure,
    seconds,
)
from .montage import montage_frame, plot_coverage_montage

if TYPE_CHECKING:
    import xarray as xr
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, SubFigure

#: The file of each figure a run writes (`save_figures`), by the name `save_figure` takes; in
#: another format than PNG its suffix is that format's (`drawing.figure_path`).
FIGURE_FILES = {
    "montage": "fig5_coverage.png",
    "distances": "fig6a_distances.png",
    "error": "fig6b_error.png",
    "trajectories": "trajectories.png",
    "priority": "priority.png",
}


# ------------------------------------------------------------ the layout of one axes


def _single_axes(ax: Axes | None, width: float, height: float) -> tuple[Axes, bool]:
    """(``ax``, False), or (the one axes of a new off-screen figure of width x height inches
    without a layout engine, True): the caller places it with `_place_single_axes`."""
    if ax is not None:
        return ax, False
    return new_figure(width, height, layout="none").add_subplot(), True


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
    t = seconds(ds["time"])
    n_pairs = _draw_distances(ax, ds, t, drawn)
    radii = _draw_radii(ax, ds, drawn)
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


def _draw_distances(ax: Axes, ds: xr.Dataset, t: np.ndarray, drawn: dict[str, list[Any]]) -> int:
    """Fig. 6(a)'s data: one line per pair d_ij(t) with a note of the least; without pair
    distances the nearest-neighbour band (min to median over the agents); for one agent a
    note. Artists added to ``drawn`` by role; the number of pairs drawn."""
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
    return n_pairs


def _draw_radii(ax: Axes, ds: xr.Dataset, drawn: dict[str, list[Any]]) -> list[float]:
    """The safety radius r (red) and each detection radius R (black, one line per sensor of a
    mixed team) as horizontal lines, added to ``drawn['radii']``; the radii R, ascending."""
    drawn["radii"].append(
        ax.axhline(float(ds.attrs["safety_radius"]), color="r", linewidth=1.5, label="Avoidance r")
    )
    radii = sorted(set(agent_sectors(ds)[0].tolist()))  # one line per sensor of a mixed team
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
    return radii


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
    t = seconds(ds["time"])
    err = np.asarray(ds["normalized_error"].values, dtype=float)
    if "activation_time" in ds:
        acts = seconds(ds["activation_time"])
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
            f"t = {fmt_time(float(t[k]))} s\nE/E0 = {err[k]:.4g}",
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
    # both lines share the axis from 0 to 1: the label names both (the covered fraction as a
    # fraction of D, not a percentage)
    covered = " and covered fraction of D (Q ≥ C*)" if drawn["covered"] else ""
    ax.set_ylabel(f"E(t) / E(0){covered}")
    ax.grid(True, alpha=0.3)
    drawn["legend"] = [ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))]
    if own:
        _place_twice(ax, drawn["legend"][0])
    return Drawn(ax.figure, [ax], drawn)


def plot_error(ds: xr.Dataset, path: PathLike, dpi: float = 150) -> Path:
    """Write the paper's Fig. 6(b) (normalised error) to ``path``; see ``error_figure``."""
    return error_figure(ds).savefig(path, dpi)


# ----------------------------------------------------------------- trajectories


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
    x0, x1, y0, y1 = grid_extent(ds)
    aspect = (y1 - y0) / (x1 - x0)
    ax, own = _single_axes(ax, 8.0, 1.6 + 5.0 * min(2.0, aspect))
    image = draw_level(ax, ds, ds["final_coverage"].values, cmap=backdrop_colormap())
    drawn: dict[str, list[Any]] = {
        "images": [image],
        "obstacles": draw_obstacles(ax, ds, linewidth=1.2),
    }
    drawn.update(draw_paths(ax, ds))
    # legend proxies for the marker meanings
    ax.plot([], [], "o", color="w", markeredgecolor="k", label="start")
    ax.plot([], [], marker=(3, 0, -90.0), linestyle="none", color="w", markeredgecolor="k",
            label="end (heading)")  # fmt: skip
    if drawn["jumps"]:
        ax.plot([], [], color="k", linestyle=(0, (2, 2)), linewidth=0.9, label="jump (waypoint)")
    finish_map_axes(ax, ds)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    t_end = float(seconds(ds["time"])[-1])
    ax.set_title(f"Agent trajectories over the final coverage level (t = {fmt_time(t_end)} s)")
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


# ----------------------------------------------------------------------- the priority map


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
    x0, x1, y0, y1 = grid_extent(ds)
    aspect = (y1 - y0) / (x1 - x0)
    fig = fig if fig is not None else new_figure(9.0, 4.0 * aspect + 0.9)
    ax_map, ax_fin = fig.subplots(1, 2, sharex=True, sharey=True)
    target = np.asarray(ds["c_star"].values, dtype=float)
    im = ax_map.imshow(
        masked_level(ds, target), origin="lower", extent=grid_extent(ds),
        cmap=colormaps["magma"].with_extremes(bad=OUTSIDE_COLOUR), vmin=0.0,
        vmax=float(target.max()), interpolation="nearest",
    )  # fmt: skip
    bars = [fig.colorbar(im, ax=ax_map, label="C*(p)", shrink=0.9)]
    ax_map.set_title("(a) target level C*(p)", fontsize=10)
    fin = draw_level(ax_fin, ds, ds["final_coverage"].values)
    t_end = float(seconds(ds["time"])[-1])
    bars.append(fig.colorbar(fin, ax=ax_fin, label="Q / C*(p)", shrink=0.9))
    ax_fin.set_title(f"(b) Q / C*(p) at t = {fmt_time(t_end)} s", fontsize=10)
    obstacles = []
    for ax in (ax_map, ax_fin):
        obstacles += draw_obstacles(ax, ds)
        finish_map_axes(ax, ds)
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


# -------------------------------------------------------------------------- all figures


def figure_names(ds: xr.Dataset) -> list[str]:
    """The figures `save_figures` writes for this result, in order (keys of FIGURE_FILES):
    the montage, distances, error and trajectories, and priority for a run with a map."""
    names = ["montage", "distances", "error", "trajectories"]
    return [*names, "priority"] if "c_star" in ds else names


def prepare_figures(ds: xr.Dataset, n_snapshots: int) -> dict[str, Any]:
    """What of the figures can be made before the run ends, by figure name, for
    `save_figure(prepared=...)`: the montage's empty figure and panels (`montage_frame`) for
    ``n_snapshots`` snapshots (the scenario's; 0: the final level alone) of the grid of
    ``ds`` (any record of the run, its initial one included)."""
    return {"montage": montage_frame(max(1, n_snapshots), grid_extent(ds))}


def save_figure(
    ds: xr.Dataset,
    name: str,
    outdir: PathLike,
    dpi: float = 150,
    fmt: str = "png",
    prepared: Any = None,
) -> Path:
    """Write the one figure `name` (a key of FIGURE_FILES) of a result into ``outdir``, in
    format ``fmt`` (`drawing.FIGURE_FORMATS`) at ``dpi``. prepared: what `prepare_figures`
    made ahead for this figure (used once, when it fits this result; None: nothing)."""
    draw = {
        "montage": plot_coverage_montage,
        "distances": plot_distances,
        "error": plot_error,
        "trajectories": plot_trajectories,
        "priority": plot_priority,
    }
    if name not in draw:
        raise ValueError(f"no figure {name!r}; the figures are {', '.join(FIGURE_FILES)}")
    check_figure_format(fmt, dpi)
    path = figure_path(Path(outdir) / FIGURE_FILES[name], fmt)
    if name == "montage" and prepared is not None:
        return plot_coverage_montage(ds, path, dpi=dpi, frame=prepared)
    return draw[name](ds, path, dpi=dpi)


def save_figures(
    ds: xr.Dataset, outdir: PathLike, dpi: float = 150, fmt: str = "png"
) -> list[Path]:
    """Write the result figures of docs/result-format.md into ``outdir``, in format ``fmt``
    (png, pdf or svg) at ``dpi``.

    fig5_coverage (Fig. 5), fig6a_distances (Fig. 6a), fig6b_error (Fig. 6b) and
    trajectories, and priority for a run with a priority map (`figure_names`), each with the
    suffix of ``fmt``. Returns the paths written, in that order.
    """
    check_figure_format(fmt, dpi)
    return [save_figure(ds, name, outdir, dpi, fmt) for name in figure_names(ds)]
