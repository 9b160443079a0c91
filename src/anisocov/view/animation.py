"""The animated Fig. 5: the agents and their forward sectors SF_i moving over the coverage
level, written as a GIF (and an MP4 where matplotlib finds ffmpeg; where it does not, one
warning says so); `anisocov run --animate`.

The frames are spread evenly over the part of the run where the map changes: from the start
to the first instant the covered fraction reaches its largest value (`coverage_end`; the whole
run if it never rises), then the last of them is held for a short while (`hold_s`), so the GIF
is not mostly a finished map (issue 28). The level shown is the run's `coverage_frames` when
the dataset has them; otherwise each frame shows the latest snapshot at or before its time
(`_animation_frames`). The figure is laid out once (constrained layout, then frozen) and each
frame only moves the artists.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable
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

log = logging.getLogger("anisocov.animation")

FrameProgress = Callable[[int, int], None]
"""Called after each frame written: (frames written so far, frames in all)."""


def coverage_end(ds: xr.Dataset) -> float:
    """The time [s] the animation runs to: the first recorded instant at which the covered
    fraction (``covered_fraction``) reaches its largest value over the run, after which the
    coverage map no longer changes its covered part; the last recorded time when the covered
    fraction never rises above its start (or the dataset has none)."""
    times = seconds(ds["time"])
    if "covered_fraction" not in ds or times.size == 0:
        return float(times[-1]) if times.size else 0.0
    frac = np.asarray(ds["covered_fraction"].values, dtype=float)
    finite = np.isfinite(frac)
    if not finite.any() or np.nanmax(frac) <= frac[finite][0]:
        return float(times[-1])
    return float(times[int(np.flatnonzero(finite & (frac >= np.nanmax(frac)))[0])])


def _until(times: FloatArray, end: float, max_frames: int) -> np.ndarray:
    """Indices into ``times`` (ascending) of at most ``max_frames`` evenly spaced instants from
    the first to the first one at or after ``end`` (the last instant if none is)."""
    last = min(int(np.searchsorted(times, end - 1e-9, side="left")), times.size - 1)
    return np.unique(np.linspace(0, last, min(last + 1, max_frames)).round().astype(int))


def tqdm_progress(name: str) -> FrameProgress:
    """A progress hook that shows the frames written as a tqdm bar on stderr, named ``name``
    (closed after the last frame)."""
    from tqdm import tqdm

    bar: list[Any] = []

    def update(done: int, total: int) -> None:
        if not bar:
            bar.append(tqdm(total=total, unit="frame", desc=name, file=sys.stderr, leave=True))
        bar[0].update(done - bar[0].n)
        if done >= total:
            bar[0].close()

    return update


def _animation_frames(
    ds: xr.Dataset, max_frames: int, end: float | None = None
) -> tuple[FloatArray, list[np.ndarray], list[str]]:
    """Frame times, coverage levels and coverage captions for ``animate``: at most
    ``max_frames`` frames evenly spaced from the start to ``end`` [s] (default
    `coverage_end`), the last frame the first one at or after it.

    With a ``coverage_frames(frame, y, x)`` variable (coordinate ``frame_time``) those frames are
    used. Otherwise the frames are recorded instants and each shows the latest coverage
    snapshot at or before it (``final_coverage`` counts as a snapshot at the last recorded
    time; before the first snapshot, Q = 0 is shown).
    """
    end = coverage_end(ds) if end is None else end
    if "coverage_frames" in ds:
        fr = ds["coverage_frames"]
        pick = _until(seconds(ds["frame_time"]), end, max_frames)
        ft = seconds(ds["frame_time"])[pick]
        frames = [np.asarray(fr.values[k], dtype=float) for k in pick]
        return ft, frames, ["" for _ in pick]
    times = seconds(ds["time"])
    pick = _until(times, end, max_frames)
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
    hold_s: float = 1.5,
    progress: FrameProgress | None = None,
) -> list[Path]:
    """Animated Fig. 5: agents and their sensing sectors moving over the coverage level.

    Writes a GIF (PillowWriter) at ``path_gif`` and, where ffmpeg is available to matplotlib,
    an MP4 with the same stem next to it; where it is not, one warning on the
    "anisocov.animation" logger says the MP4 was not written and why. Returns the paths
    written.

    At most ``max_frames`` frames evenly spaced from the start to `coverage_end` (the first
    instant of the largest covered fraction), then the last one held for ``hold_s`` seconds
    of the GIF (``round(hold_s * fps)`` repeats, its caption the time the run ends). The
    coverage level shown is ``coverage_frames(frame, y, x)`` at ``frame_time`` when the
    dataset has it (``anisocov run --animate``); otherwise the result only holds Q at the
    snapshot instants, so each frame shows the latest snapshot at or before its time (named in
    the frame's title) while the agents move at every frame. progress(done, total) is called
    after each frame written (`tqdm_progress`: a bar).
    """
    from matplotlib import animation

    if max_frames < 1:
        raise ValueError(f"max_frames must be >= 1, got {max_frames}")
    if fps < 1:
        raise ValueError(f"fps must be >= 1, got {fps}")
    if not hold_s >= 0:
        raise ValueError(f"hold_s must be >= 0 seconds, got {hold_s}")
    ft, levels, captions = _animation_frames(ds, max_frames)
    fig, update = _animation_figure(ds, ft, levels, captions, dpi)
    t_last = float(seconds(ds["time"])[-1])
    hold = round(hold_s * fps)
    mp4_ok = animation.writers.is_available("ffmpeg")
    total = (len(ft) + hold) * (2 if mp4_ok else 1)
    done = [0]

    def write(writer: animation.AbstractMovieWriter, out: Path) -> None:
        # one draw per frame (FuncAnimation.save would draw each frame twice)
        with writer.saving(fig, str(out), dpi):
            for f in range(len(ft)):
                update(f)
                grab(writer)
            if hold and float(ft[-1]) < t_last - 1e-9:
                update(
                    len(ft) - 1,
                    f"largest covered fraction reached; the run ends at t = {t_last:.1f} s",
                )
            for _ in range(hold):
                grab(writer)

    def grab(writer: animation.AbstractMovieWriter) -> None:
        writer.grab_frame()
        done[0] += 1
        if progress is not None:
            progress(done[0], total)

    gif = Path(path_gif)
    gif.parent.mkdir(parents=True, exist_ok=True)
    write(animation.PillowWriter(fps=fps), gif)
    written = [gif]
    mp4 = gif.with_suffix(".mp4")
    if mp4_ok:
        write(animation.FFMpegWriter(fps=fps), mp4)
        written.append(mp4)
    else:
        log.warning(
            "%s not written: matplotlib finds no ffmpeg (install it, e.g. `apt-get install "
            "ffmpeg`, for the MP4); %s is written",
            mp4.name,
            gif.name,
        )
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

    def update(f: int, caption: str | None = None) -> None:
        image.set_data(masked_level(ds, levels[f]))
        poses = poses_at(ds, nearest_time_index(ds, float(ft[f])))
        for line, pose, radius, half in zip(
            sectors, poses, radii.tolist(), halves.tolist(), strict=True
        ):
            poly = sector_polygon(pose, radius, half)
            line.set_data(poly[:, 0], poly[:, 1])
        dots.set_data(poses[:, 0], poses[:, 1])
        text = captions[f] if caption is None else caption
        cap = f"\n{text}" if text else ""
        title.set_text(f"t = {float(ft[f]):.1f} s{cap}")

    return fig, update
