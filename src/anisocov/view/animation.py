"""The animated Fig. 5: the agents and their forward sectors SF_i moving over the coverage
level, written as a GIF (and an MP4 where matplotlib finds ffmpeg); `anisocov run --animate`.

The level shown is the run's `coverage_frames` when the dataset has them; otherwise each frame
shows the latest snapshot at or before its time (`_animation_frames`). The figure is laid out
once (constrained layout, then frozen) and each frame only moves the artists.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..model.geometry import FloatArray
from .drawing import (
    PathLike,
    agent_sectors,
    draw_level,
    draw_obstacles,
    finish_map_axes,
    fmt_time,
    masked_level,
    nearest_time_index,
    new_figure,
    poses_at,
    seconds,
    sector_polygon,
    sector_style,
)

if TYPE_CHECKING:
    import xarray as xr
    from matplotlib.figure import Figure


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
        ft = seconds(ds["frame_time"])[pick]
        frames = [np.asarray(fr.values[k], dtype=float) for k in pick]
        return ft, frames, ["" for _ in pick]
    times = seconds(ds["time"])
    pick = np.unique(
        np.linspace(0, times.size - 1, min(times.size, max_frames)).round().astype(int)
    )
    ft = times[pick]
    snap_t = list(seconds(ds["snapshot_time"])) if "snapshot_time" in ds else []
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
            captions.append(f"Q from snapshot at t = {fmt_time(float(st[k]))} s")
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
    fig, update = _animation_figure(ds, ft, levels, captions, dpi)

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


def _animation_figure(
    ds: xr.Dataset, ft: FloatArray, levels: list[np.ndarray], captions: list[str], dpi: float
) -> tuple[Figure, Any]:
    """(the animation's figure, laid out once and frozen; update(f), which moves its artists
    to frame f: the level, each agent's sector and marker, the title)."""
    radii, halves = agent_sectors(ds)
    fig = new_figure(5.6, 5.0)
    ax = fig.add_subplot()
    image = draw_level(ax, ds, levels[0])
    draw_obstacles(ax, ds)
    n_agents = int(ds.sizes["agent"])
    sectors = [ax.plot([], [], zorder=4, **sector_style(0.9))[0] for _ in range(n_agents)]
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
    finish_map_axes(ax, ds)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    fig.colorbar(image, ax=ax, label="coverage level Q", shrink=0.85)
    title = ax.set_title("t = 0 s\ncaption", fontsize=9)
    fig.set_dpi(dpi)
    fig.canvas.draw()  # settle the constrained layout once, then freeze it (much faster frames)
    fig.set_layout_engine("none")

    def update(f: int) -> None:
        image.set_data(masked_level(ds, levels[f]))
        poses = poses_at(ds, nearest_time_index(ds, float(ft[f])))
        for line, pose, radius, half in zip(
            sectors, poses, radii.tolist(), halves.tolist(), strict=True
        ):
            poly = sector_polygon(pose, radius, half)
            line.set_data(poly[:, 0], poly[:, 1])
        dots.set_data(poses[:, 0], poses[:, 1])
        cap = f"\n{captions[f]}" if captions[f] else ""
        title.set_text(f"t = {float(ft[f]):.1f} s{cap}")

    return fig, update
