"""The figures of `anisocov compare` (docs/compare.md).

- `plot_covered_bands`: covered fraction of D over time, median and inter-quartile band over
  the seeds per policy, with the bound's curve f_ub(t) (the largest f with T_lb(f) <= t, the
  least T_lb over the policies' set-ups: `lowest_bound`);
- `plot_eta`: eta(f) = T_lb(f) / T(f) of every run, per policy, for f = 50 / 90 / 99 %;
- `plot_trajectory`: one run's paths over its final coverage level (the first seed's run of
  each policy in `compare_trajectories.png`).

Every plot function takes `ax=` (a new pyplot figure when None) and returns the artists it
drew; given an `ax` it draws there and touches nothing else of pyplot. matplotlib is imported
lazily; `write_figures` draws on off-screen figures (`drawing.Offscreen`), no `matplotlib.use`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..io.statistics import pad_stopped_curves, stopped_on_covered
from ..model.geometry import FloatArray
from .drawing import (
    Offscreen,
    backdrop_colormap,
    draw_level,
    draw_obstacles,
    draw_paths,
    figure_path,
    find_jumps,
    finish_map_axes,
    save_figure,
)

FIG_BANDS = "compare_covered_fraction.png"
FIG_ETA = "compare_eta.png"
FIG_TRAJECTORIES = "compare_trajectories.png"

FRACTION_STYLE = {0.5: ("o", "tab:blue"), 0.9: ("s", "tab:orange"), 0.99: ("^", "tab:green")}


def _axes(ax: Any, size: tuple[float, float]) -> Any:
    """ax, or the axes of a new pyplot figure (shown where pyplot shows figures)."""
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    _, new = plt.subplots(figsize=size, layout="constrained")
    return new


def policy_colors(policies: Sequence[str]) -> dict[str, Any]:
    """A fixed colour per policy, in the order given (tab10)."""
    cmap = Offscreen.get_cmap("tab10")
    return {p: cmap(k % 10) for k, p in enumerate(policies)}


def curve_bands(
    curves: Any, run_ids: Sequence[str], stopped: Sequence[str] = (), times: Any = None
) -> tuple[FloatArray, FloatArray]:
    """(t (T,), fraction (T, S)): the covered-fraction curves of runs `run_ids` on their common
    sample times (curves.parquet: run_id, time, covered_fraction); NaN where a run has no
    sample at a time, except after the end of a run in `stopped` (ended on reaching its
    fraction), held at its last value up to the last of `times` (all sample times; default
    the runs' own): a lower bound there (`io.statistics.pad_stopped_curves`); a time only some
    runs have a sample at (an off-grid final sample) is left out."""
    sub = curves[curves["run_id"].isin(list(run_ids))]
    if sub.empty:
        return np.zeros(0), np.zeros((0, 0))
    wide = sub.pivot_table(index="time", columns="run_id", values="covered_fraction")
    if times is not None and len(stopped):
        wide = wide.reindex(np.union1d(wide.index.to_numpy(dtype=float), times))
    held = set(stopped)
    frac, keep = pad_stopped_curves(wide.to_numpy(dtype=float), [c in held for c in wide.columns])
    return wide.index.to_numpy(dtype=float)[keep], frac[keep]


def bound_curve(bound: Any, n: int = 401) -> tuple[FloatArray, FloatArray]:
    """(t_lb(f) (n,), f (n,)) for f in [0, 1]: read as a curve f_ub(t), no strategy covers more
    than f_ub(t) by t."""
    f = np.linspace(0.0, 1.0, n)
    return np.array([float(bound.t_lb(x)) for x in f]), f


def plot_covered_bands(
    bands: dict[str, tuple[FloatArray, FloatArray]],
    bound: tuple[FloatArray, FloatArray] | None = None,
    colors: dict[str, Any] | None = None,
    ax: Any = None,
) -> list[Any]:
    """Median line and inter-quartile band of the covered fraction [%] per policy; `bands`:
    policy -> (t (T,), fraction (T, S)) of its S seeds; `bound`: the bound's curve (t (n,),
    f (n,)), dashed black (`lowest_bound` of several policies' bounds)."""
    ax = _axes(ax, (7.5, 4.4))
    colors = colors or policy_colors(list(bands))
    artists: list[Any] = []
    t_end = 0.0
    for pol, (t, frac) in bands.items():
        if t.size == 0:
            continue
        vals = 100.0 * frac
        lo, med, hi = (np.nanquantile(vals, q, axis=1) for q in (0.25, 0.5, 0.75))
        artists.append(ax.fill_between(t, lo, hi, color=colors[pol], alpha=0.18, linewidth=0))
        (line,) = ax.plot(t, med, color=colors[pol], lw=1.6, label=f"{pol} (n = {frac.shape[1]})")
        artists.append(line)
        top = np.flatnonzero(lo >= np.nanmax(lo) - 1e-9)
        t_end = max(t_end, float(t[top[0]]) if top.size else float(t[-1]))
    t_max = max((float(t[-1]) for t, _ in bands.values() if t.size), default=0.0)
    if bound is not None:
        tb, fb = bound
        keep = tb <= max(t_max, 1e-9)
        (line,) = ax.plot(
            tb[keep], 100.0 * fb[keep], color="k", ls="--", lw=1.2, label="bound: T_lb(f) = t"
        )
        artists.append(line)
    if t_end > 0:
        ax.set_xlim(0, min(t_max, 1.15 * t_end + 1.0))
    ax.set_ylim(0, 101)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("covered fraction of D [%]")
    ax.set_title("Covered fraction: median and inter-quartile band over seeds", fontsize=11)
    ax.grid(alpha=0.3)
    if artists:
        artists.append(ax.legend(fontsize=8, loc="lower right", frameon=True))
    return artists


def lowest_bound(bounds: Sequence[Any], n: int = 401) -> tuple[FloatArray, FloatArray] | None:
    """(t (n,), f (n,)): the pointwise least T_lb(f) of several bounds (each policy's set-up
    has its own, e.g. the isotropic disc's); it bounds every one of them: no policy covers a
    fraction f before t(f). None without bounds."""
    curves = [bound_curve(b, n) for b in bounds]
    if not curves:
        return None
    return np.min([t for t, _ in curves], axis=0), curves[0][1]


def plot_eta(
    etas: dict[str, dict[float, FloatArray]],
    ax: Any = None,
    rng: np.random.Generator | None = None,
) -> list[Any]:
    """eta(f) of every run (dots, jittered) and its median (bar) per policy and fraction;
    `etas`: policy -> {f: (S,) eta of its runs}, NaN entries left out. eta = 1 is the bound."""
    ax = _axes(ax, (max(5.0, 1.2 * len(etas) + 2.0), 4.2))
    rng = rng or np.random.default_rng(0)  # jitter of the dots only
    artists: list[Any] = []
    fracs = sorted({f for d in etas.values() for f in d})
    width = 0.7 / max(1, len(fracs))
    for x, (_, by_f) in enumerate(etas.items()):
        for j, f in enumerate(fracs):
            v = np.asarray(by_f.get(f, []), dtype=float)
            v = v[np.isfinite(v)]
            if not v.size:
                continue
            marker, color = FRACTION_STYLE.get(f, ("o", "tab:gray"))
            pos = x + (j - (len(fracs) - 1) / 2) * width
            artists.append(
                ax.scatter(
                    pos + rng.uniform(-0.3, 0.3, v.size) * width,
                    v,
                    s=12,
                    marker=marker,
                    color=color,
                    alpha=0.55,
                    label=f"f = {100 * f:g} %" if x == 0 else None,
                    zorder=3,
                )
            )
            artists.append(
                ax.hlines(
                    float(np.median(v)),
                    pos - 0.45 * width,
                    pos + 0.45 * width,
                    colors="k",
                    lw=1.6,
                    zorder=4,
                )
            )
    artists.append(ax.axhline(1.0, color="tab:red", ls="--", lw=1.0, label="bound (η = 1)"))
    ax.set_xticks(range(len(etas)))
    ax.set_xticklabels(list(etas), rotation=0 if len(etas) <= 6 else 30)
    ax.set_xlim(-0.6, len(etas) - 0.4)
    ax.set_xlabel("policy (dots: runs, one per seed; f: covered fraction of D)")
    ax.set_ylim(0.0, 1.08)
    ax.set_ylabel("η(f) = T_lb(f) / T(f)")
    ax.set_title("Efficiency against the coverage-time bound (bars: medians)", fontsize=11)
    ax.grid(alpha=0.3, axis="y")
    artists.append(ax.legend(fontsize=8, loc="upper right"))
    return artists


def plot_trajectory(
    ds: Any, title: str | None = None, ax: Any = None, x_label: bool = True, y_label: bool = True
) -> list[Any]:
    """One run's agent paths (solid, broken at supervisor jumps) over its final coverage level
    in light greys, obstacles outlined, start (circle) and end (triangle along the final
    heading): the backdrop and the paths of `run_figures.trajectories_figure`, smaller, with
    its axes in metres (x_label, y_label: name them; a grid of panels names the outer ones
    only). The first artist is the backdrop image (its array Q, NaN outside D)."""
    ax = _axes(ax, (5.0, 5.0))
    levels = ds["final_coverage"].values
    artists: list[Any] = [draw_level(ax, ds, levels, cmap=backdrop_colormap())]
    artists += draw_obstacles(ax, ds)
    for drawn in draw_paths(ax, ds, linewidth=1.1, marker_size=5.0, labels=False).values():
        artists += drawn
    finish_map_axes(ax, ds)
    ax.tick_params(labelsize=7)
    if x_label:
        ax.set_xlabel("x [m]", fontsize=8)
    if y_label:
        ax.set_ylabel("y [m]", fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    return artists


def trajectory_legend(fig: Any, jumps: bool) -> Any:
    """The legend of the trajectory panels (below them): what the markers and lines mean; the
    colours are the agents' (`drawing.AGENT_COLOURS`, as in the run's trajectories.png)."""
    from matplotlib.lines import Line2D

    grey: dict[str, Any] = {"color": "w", "markeredgecolor": "k", "linestyle": "none"}
    handles = [
        Line2D([], [], color="tab:blue", lw=1.1, label="path (one colour per agent)"),
        Line2D([], [], marker="o", markersize=5, **grey, label="start"),
        Line2D([], [], marker=(3, 0, -90), markersize=7, **grey, label="end (heading)"),
    ]
    if jumps:
        handles.append(Line2D([], [], color="k", ls=(0, (2, 2)), lw=0.7,
                              label="supervisor jump (waypoint)"))  # fmt: skip
    return fig.legend(handles=handles, loc="outside lower center", ncol=len(handles),
                      fontsize=8, frameon=False)  # fmt: skip


def _failed_panel(ax: Any, title: str, error: str) -> list[Any]:
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=9)
    text = error if len(error) < 160 else error[:157] + "..."
    return [ax.text(0.5, 0.5, "run failed:\n" + text, ha="center", va="center", wrap=True,
                    fontsize=7, transform=ax.transAxes)]  # fmt: skip


def _save(fig: Any, path: Path, fmt: str = "png", dpi: float = 110) -> Path:
    """Write `fig` to `path` with the suffix of `fmt` (`drawing.save_figure`; a PNG at
    matplotlib's default zlib level, as the compare's figures always were) and release it; the
    path written."""
    written = save_figure(fig, figure_path(path, fmt), dpi, png_level=None)
    Offscreen.close(fig)
    return written


def write_figures(
    out: Path,
    runs: Any,
    curves: Any,
    policies: Sequence[str],
    bounds: dict[str, Any],
    datasets: dict[str, Any],
    seed: int,
    fractions: Sequence[float] = (0.5, 0.9, 0.99),
    policy_key: str = "policy.name",
    fmt: str = "png",
    dpi: float = 110,
) -> list[Path]:
    """compare_covered_fraction, compare_eta and compare_trajectories in `out`, as `fmt` (png,
    pdf or svg: the suffix) at `dpi`.

    runs: the per-run table (with eta_<f>); curves: curves.parquet's table; bounds: policy ->
    CoverageBound (may be empty); datasets: policy -> the dataset of its run of `seed`, or the
    error of that failed run; fractions: the f of the eta_<f> columns; policy_key: the runs'
    policy column."""
    plt = Offscreen
    colors = policy_colors(policies)
    ok = runs[runs["status"] == "ok"]
    stopped = runs.loc[stopped_on_covered(runs), "run_id"].astype(str).tolist()
    all_times = np.unique(curves["time"].to_numpy(dtype=float))
    bands = {
        p: curve_bands(curves, ids, stopped, all_times)
        for p in policies
        for ids in [ok.loc[ok[policy_key] == p, "run_id"].astype(str).tolist()]
    }
    fig, ax = plt.subplots(figsize=(7.5, 4.4), layout="constrained")
    plot_covered_bands(bands, lowest_bound(list(bounds.values())), colors, ax=ax)
    written = [_save(fig, out / FIG_BANDS, fmt, dpi)]

    etas = {
        p: {
            f: ok.loc[ok[policy_key] == p, f"eta_{f:g}"].astype(float).to_numpy() for f in fractions
        }
        for p in policies
    }
    fig, ax = plt.subplots(figsize=(max(5.0, 1.2 * len(policies) + 2.0), 4.2), layout="constrained")
    plot_eta(etas, ax=ax)
    written.append(_save(fig, out / FIG_ETA, fmt, dpi))

    shown = [p for p in policies if p in datasets]
    if shown:
        cols = min(3, len(shown))
        rows = math.ceil(len(shown) / cols)
        fig, axes = plt.subplots(
            rows, cols, figsize=(3.4 * cols, 3.5 * rows), squeeze=False, layout="constrained"
        )
        image, jumps = None, False
        for k, ax in enumerate(axes.ravel()):
            if k >= len(shown):
                ax.set_axis_off()
                continue
            pol = shown[k]
            data = datasets[pol]
            if isinstance(data, str):
                _failed_panel(ax, f"{pol}, seed {seed}", data)
            else:
                t = float(np.asarray(data["time"].values)[-1])
                below = k + cols >= len(shown)  # no panel under this one: name x
                drawn = plot_trajectory(data, f"{pol}, seed {seed}, t = {t:g} s", ax=ax,
                                        x_label=below, y_label=k % cols == 0)  # fmt: skip
                image = drawn[0]
                jumps = jumps or bool(find_jumps(data).any())
        if image is not None:
            fig.colorbar(image, ax=axes, label="final coverage level Q", shrink=0.8)
            trajectory_legend(fig, jumps)
        fig.suptitle("Trajectories over the final coverage level Q", fontsize=11)
        written.append(_save(fig, out / FIG_TRAJECTORIES, fmt, dpi))
    return written


__all__ = [
    "bound_curve",
    "curve_bands",
    "lowest_bound",
    "plot_covered_bands",
    "plot_eta",
    "plot_trajectory",
    "policy_colors",
    "trajectory_legend",
    "write_figures",
]
