"""The paper's figures of the model itself, from its parameters (no run): Fig. 2, the
sensing function S_i of Eq. (3) over the forward sector SF_i, and Fig. 4, the conical
avoidance function A_ij of Eq. (13).

Each figure function follows the package's pattern (`drawing.Drawn`): it fills the Figure or
SubFigure given as ``fig=`` (or a new off-screen one) with two panels, the surface and its top
view, and returns what it drew by role; ``plot_sensing`` / ``plot_avoidance`` write it to a
file (``anisocov figure sensing|avoidance``). The sampled values come from the model
(`sensing_grid`, `avoidance_grid`), so the figures draw the equations the simulation uses.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..model.avoidance import AvoidanceParams, pair_avoidance
from ..model.geometry import FloatArray
from ..model.sensing import Footprint, sensing_function
from .drawing import Drawn, PathLike, coverage_colormap, new_figure, sector_polygon

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.colors import Colormap
    from matplotlib.figure import Figure, SubFigure


# -------------------------------------------------------------------------- Fig. 2


def sensing_grid(fp: Footprint, resolution: int = 121) -> tuple[FloatArray, FloatArray, FloatArray]:
    """S_i(q_i, p) of Eq. (3) for an agent at the origin with theta = 0, on a polar mesh of the
    forward sector SF_i: ``resolution`` distances in [R / 1000, R] times ``resolution`` angles
    in [-alpha, alpha] (so the sector's edges are exact). Returns xx, yy, S, each
    (resolution, resolution), computed with ``sensing_function``."""
    if resolution < 8:
        raise ValueError(f"resolution must be >= 8, got {resolution}")
    big_r, alpha = fp.radius, fp.half_angle
    dist = np.linspace(big_r * 1e-3, big_r, resolution)
    phi = np.linspace(-alpha, alpha, resolution)
    dd, pp = np.meshgrid(dist, phi)
    xx, yy = dd * np.cos(pp), dd * np.sin(pp)
    pts = np.stack([xx.ravel(), yy.ravel()], axis=-1)
    return xx, yy, sensing_function(pts, np.zeros(3), fp).reshape(xx.shape)


def sensing_figure(
    fp: Footprint, resolution: int = 121, fig: Figure | SubFigure | None = None
) -> Drawn:
    """The paper's Fig. 2: S_i(q_i, p) of Eq. (3) for an agent at the origin with theta = 0.

    Left, the surface over the forward sector SF_i (sampled on a polar mesh of
    ``resolution`` x ``resolution`` points, `sensing_grid`, so the sector's edges are exact);
    right, the top view with contours. The supremum R^2 alpha / (alpha + 2 R^2), reached as
    d -> 0 along phi = 0, is marked and annotated (the apex itself is excluded, S = 0 there).

    fig: a Figure or SubFigure to fill with the two panels; None: a new off-screen figure.
    artists: ``'surface'``, ``'contours'`` (filled, then lines), ``'outline'`` (SF_i's edge),
    ``'colorbar'``.
    """
    xx, yy, ss = sensing_grid(fp, resolution)
    big_r, alpha = fp.radius, fp.half_angle
    cmap = coverage_colormap()

    fig = fig if fig is not None else new_figure(11.0, 4.8)
    gs = fig.add_gridspec(1, 2, width_ratios=(1.25, 1.0))
    ax3 = fig.add_subplot(gs[0, 0], projection="3d")
    surface = _sensing_surface(ax3, (xx, yy, ss), fp.max_sensing, cmap)
    ax2 = fig.add_subplot(gs[0, 1])
    cs, lines, edge = _sensing_top_view(ax2, (xx, yy, ss), fp, cmap)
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


def _sensing_surface(
    ax3: Any, grid: tuple[FloatArray, FloatArray, FloatArray], s_max: float, cmap: Colormap
) -> Any:
    """Fig. 2's left panel: the surface S over SF_i, its supremum marked and annotated."""
    xx, yy, ss = grid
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
    return surface


def _sensing_top_view(
    ax2: Axes, grid: tuple[FloatArray, FloatArray, FloatArray], fp: Footprint, cmap: Colormap
) -> tuple[Any, Any, list[Any]]:
    """Fig. 2's right panel: filled contours of S, contour lines, SF_i's outline and the agent
    at the apex; (the filled contours, the lines, the outline)."""
    xx, yy, ss = grid
    big_r, alpha, s_max = fp.radius, fp.half_angle, fp.max_sensing
    levels = np.linspace(0.0, s_max, 14)
    cs = ax2.contourf(xx, yy, ss, levels=levels, cmap=cmap, vmin=0.0, vmax=s_max)
    lines = ax2.contour(xx, yy, ss, levels=levels[1:-1:2], colors="k", linewidths=0.4, alpha=0.5)
    outline = sector_polygon(np.zeros(3), big_r, alpha, n=64)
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
    return cs, lines, edge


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
    x in [-2, 10], y in [-6, 6] (`avoidance_grid`). Left, the surface (z from 0 to 1); right,
    the top view with the safety circle r, the detection circle R and the rays at +-beta and
    +-alpha of the forward and rear sectors. As printed in Eq. (7), A_ij = 0 inside r.

    fig: a Figure or SubFigure to fill with the two panels; None: a new off-screen figure.
    artists: ``'surface'``, ``'mesh'`` (the top view, its array A_ij), ``'circles'`` (r, R),
    ``'rays'``, ``'colorbar'``.
    """
    xx, yy, aa = avoidance_grid(params, resolution)
    big_r, small_r = params.detection_radius, params.safety_radius
    alpha, beta = params.half_angle, params.beta
    cmap = coverage_colormap()

    fig = fig if fig is not None else new_figure(11.5, 4.8)
    gs = fig.add_gridspec(1, 2, width_ratios=(1.2, 1.0))
    ax3 = fig.add_subplot(gs[0, 0], projection="3d")
    surface = _avoidance_surface(ax3, (xx, yy, aa), resolution, cmap)
    ax2 = fig.add_subplot(gs[0, 1])
    mesh = ax2.pcolormesh(xx, yy, aa, cmap=cmap, vmin=0.0, vmax=1.0, shading="auto")
    t = np.linspace(0.0, 2.0 * math.pi, 256)
    circles = ax2.plot(
        small_r * np.cos(t), small_r * np.sin(t), "r--", linewidth=1.0, label=f"r = {small_r:g} m"
    )
    circles += ax2.plot(
        big_r * np.cos(t), big_r * np.sin(t), "w--", linewidth=1.0, label=f"R = {big_r:g} m"
    )
    rays = _avoidance_rays(ax2, params)
    _finish_avoidance_top_view(ax2, xx, yy)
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


def _avoidance_surface(
    ax3: Any, grid: tuple[FloatArray, FloatArray, FloatArray], resolution: int, cmap: Colormap
) -> Any:
    """Fig. 4's left panel: the surface A_ij over the grid, z from 0 to 1."""
    xx, yy, aa = grid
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
    return surface


def _avoidance_rays(ax2: Axes, params: AvoidanceParams) -> list[Any]:
    """The rays at +-alpha (solid) and +-beta (dotted) of the forward and rear sectors, out to
    the detection radius R; one legend entry for each angle."""
    big_r, alpha, beta = params.detection_radius, params.half_angle, params.beta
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
    return rays


def _finish_avoidance_top_view(ax2: Axes, xx: FloatArray, yy: FloatArray) -> None:
    """Fig. 4's top view: agent i and its heading, the grid's limits, labels and legend."""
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


def plot_avoidance(
    params: AvoidanceParams, path: PathLike, resolution: int = 241, dpi: float = 150
) -> Path:
    """Write the paper's Fig. 4 (A_ij of Eq. (13)) to ``path``; see ``avoidance_figure``."""
    return avoidance_figure(params, resolution).savefig(path, dpi)
