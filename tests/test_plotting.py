"""Figures of the paper (Figs. 2, 4, 5, 6) from a synthetic result in the documented schema."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import xarray as xr
from PIL import Image, ImageSequence

from anisocov.model.avoidance import AvoidanceParams
from anisocov.model.sensing import Footprint
from anisocov.view import animation, drawing, model_figures, montage, run_figures

DPI = 40
C_STAR = 1.0
SENSING_R = 3.0
SAFETY_R = 1.5
ALPHA = math.pi / 6
OBSTACLE = (13.0, 13.0, 1.2)  # cx, cy, radius
JUMP_STEP = 25  # agent 2 teleports between time indices 24 and 25


def make_dataset(n_agents: int = 3, n_times: int = 50, n_snap: int = 4) -> xr.Dataset:
    """A small result Dataset with exactly the variables of docs/result-format.md.

    Grid 30 x 30 cells of 0.5 m over [0, 15]^2, one obstacle at (13, 13), agents circling
    (7.5, 7.5) at radius 3 m (so their sectors of R = 3 m stay within 6 m of the centre), agent 2
    jumping once. Snapshot k holds Q = 1.5 C* for x < 3 + 3k and Q = 0 elsewhere.
    """
    cell = 0.5
    xs = (np.arange(30) + 0.5) * cell
    ys = (np.arange(30) + 0.5) * cell
    gx, gy = np.meshgrid(xs, ys)
    in_domain = ((gx - OBSTACLE[0]) ** 2 + (gy - OBSTACLE[1]) ** 2 >= OBSTACLE[2] ** 2).astype(
        np.int8
    )
    dt = 1.0
    t = np.arange(n_times) * dt
    omega = 0.1
    phase0 = 2.0 * np.pi * np.arange(n_agents) / max(n_agents, 1)
    ang = phase0[None, :] + omega * t[:, None]
    ang[JUMP_STEP:, 2 % n_agents] += 2.0  # a supervisor teleport: ~5 m along the circle
    pos_x = 7.5 + 3.0 * np.cos(ang)
    pos_y = 7.5 + 3.0 * np.sin(ang)
    theta = np.angle(np.exp(1j * (ang + np.pi / 2)))  # tangent heading, wrapped
    u = np.full((n_times, n_agents), 3.0 * omega)
    om = np.full((n_times, n_agents), omega)
    mode = np.zeros((n_times, n_agents), dtype=np.int8)
    mode[JUMP_STEP - 1, 2 % n_agents] = 3
    pairs = [(i, j) for i in range(n_agents) for j in range(i + 1, n_agents)]
    pair_i = np.array([p[0] for p in pairs], dtype=np.int64)
    pair_j = np.array([p[1] for p in pairs], dtype=np.int64)
    dist = np.hypot(pos_x[:, pair_i] - pos_x[:, pair_j], pos_y[:, pair_i] - pos_y[:, pair_j])
    err = np.exp(-t / 15.0)
    err[-1] = 0.003921
    snap_t = np.linspace(0.0, t[-1], n_snap)
    snaps = np.zeros((n_snap, ys.size, xs.size))
    for k in range(n_snap):
        snaps[k] = np.where(gx < 3.0 + 3.0 * k, 1.5 * C_STAR, 0.0)
    final = snaps[-1] if n_snap else np.where(gx < 6.0, 0.5 * C_STAR, 0.0)
    frac = np.minimum(1.0, t / t[-1])
    return xr.Dataset(
        data_vars={
            "pos_x": (("time", "agent"), pos_x, {"units": "m"}),
            "pos_y": (("time", "agent"), pos_y, {"units": "m"}),
            "theta": (("time", "agent"), theta, {"units": "rad"}),
            "u": (("time", "agent"), u, {"units": "m/s"}),
            "omega": (("time", "agent"), om, {"units": "rad/s"}),
            "mode": (
                ("time", "agent"),
                mode,
                {
                    "flag_values": np.array([0, 1, 2, 3], dtype=np.int8),
                    "flag_meanings": "coverage avoidance avoidance_cov_omega transit",
                },
            ),
            "pair_distance": (("time", "pair"), dist, {"units": "m"}),
            "normalized_error": (("time",), err),
            "covered_fraction": (("time",), frac),
            "coverage_snapshot": (("snapshot", "y", "x"), snaps),
            "final_coverage": (("y", "x"), final),
            "in_domain": (("y", "x"), in_domain),
            "obstacle_x": (("obstacle",), np.array([OBSTACLE[0]]), {"units": "m"}),
            "obstacle_y": (("obstacle",), np.array([OBSTACLE[1]]), {"units": "m"}),
            "obstacle_radius": (("obstacle",), np.array([OBSTACLE[2]]), {"units": "m"}),
            "activation_time": (("activation",), np.array([20.0, 35.0]), {"units": "s"}),
        },
        coords={
            "time": ("time", t, {"units": "s"}),
            "agent": ("agent", np.arange(n_agents)),
            "x": ("x", xs, {"units": "m"}),
            "y": ("y", ys, {"units": "m"}),
            "pair_i": ("pair", pair_i),
            "pair_j": ("pair", pair_j),
            "snapshot_time": ("snapshot", snap_t, {"units": "s"}),
        },
        attrs={
            "scenario": "[domain]\nwidth = 15.0\nheight = 15.0\n",
            "scenario_name": "synthetic",
            "seed": 0,
            "complete": 1,
            "c_star": C_STAR,
            "sensing_radius": SENSING_R,
            "safety_radius": SAFETY_R,
            "half_angle": ALPHA,
            "beta": ALPHA / 2,
            "dt": dt,
            "cell": cell,
            "domain_width": 15.0,
            "domain_height": 15.0,
            "k_av": 40.0,
            "coverage_law": "ascent",
            "coverage_memory": "shared",
            "anisocov_version": "0.1.0",
        },
    )


@pytest.fixture(scope="module")
def ds() -> xr.Dataset:
    return make_dataset()


def _png_size(path: Path) -> tuple[int, int]:
    assert path.exists() and path.stat().st_size > 1000
    with Image.open(path) as im:
        assert im.format == "PNG"
        return im.size


def _pixel(ax: Any, rgb: np.ndarray, x: float, y: float) -> np.ndarray:
    """RGB of the saved image at data point (x, y) of ``ax`` (figure saved at fig.dpi)."""
    px, py = ax.transData.transform((x, y))
    return rgb[round(rgb.shape[0] - float(py)), round(float(px)), :3].astype(int)


# ------------------------------------------------------------------ colour map


def test_colormap_runs_blue_to_yellow_and_clips_above_c_star() -> None:
    cmap = drawing.coverage_colormap()
    r0, g0, b0, _ = cmap(0.0)
    r1, g1, b1, _ = cmap(1.0)
    assert b0 > r0 + 0.2 and b0 > g0 + 0.2  # blue at Q = 0
    assert r1 > 0.9 and g1 > 0.9 and b1 < 0.2  # yellow at Q = C*
    assert cmap(1.5) == cmap(1.0)  # above C*: yellow


# ------------------------------------------------------------------ Figs. 2 and 4


def test_plot_sensing_writes_png(tmp_path: Path) -> None:
    out = model_figures.plot_sensing(
        Footprint(6.0, math.pi / 6), tmp_path / "fig2.png", 41, dpi=DPI
    )
    w, h = _png_size(out)
    assert 300 <= w <= 800 and 120 <= h <= 400


def test_plot_avoidance_writes_png(tmp_path: Path) -> None:
    params = AvoidanceParams(6.0, 3.0, math.pi / 6, math.pi / 12)
    out = model_figures.plot_avoidance(params, tmp_path / "fig4.png", resolution=61, dpi=DPI)
    w, h = _png_size(out)
    assert 300 <= w <= 800 and 120 <= h <= 400


def test_avoidance_grid_matches_fig4_shape() -> None:
    """A = V near the axis, ~1 just outside r, 0 inside r, beyond R and outside the sector."""
    params = AvoidanceParams(6.0, 3.0, math.pi / 6, math.pi / 12)
    xx, yy, aa = model_figures.avoidance_grid(params, resolution=121)
    assert xx.min() == -2.0 and xx.max() == 10.0 and yy.min() == -6.0 and yy.max() == 6.0
    assert np.all((aa >= 0.0) & (aa <= 1.0))

    def at(x: float, y: float) -> float:
        k = np.unravel_index(np.argmin((xx - x) ** 2 + (yy - y) ** 2), xx.shape)
        return float(aa[k])

    assert at(3.1, 0.0) > 0.99
    assert at(2.0, 0.0) == 0.0 and at(8.0, 0.0) == 0.0 and at(4.0, 4.0) == 0.0
    assert at(3.5, 0.0) > at(5.0, 0.0) > 0.0


# ------------------------------------------------------------------ Fig. 5


def test_montage_has_one_panel_per_snapshot(ds: xr.Dataset) -> None:
    fig = montage.coverage_montage_figure(ds).figure
    panels = [ax for ax in fig.axes if ax.get_visible() and ax.get_images()]
    assert len(panels) == ds.sizes["snapshot"]
    assert panels[0].get_title().startswith("(a) t = 0 s")
    assert panels[3].get_title().startswith("(d) t = 49 s")


@pytest.mark.parametrize(("n", "shape"), [(1, (1, 1)), (4, (1, 4)), (6, (2, 3)), (15, (3, 5))])
def test_montage_layout(n: int, shape: tuple[int, int]) -> None:
    assert montage._montage_shape(n) == shape


def test_montage_colours_follow_coverage_level(ds: xr.Dataset, tmp_path: Path) -> None:
    """Q >= C* is yellow, Q = 0 blue, cells outside D grey, in the written PNG."""
    fig = montage.coverage_montage_figure(ds).figure
    path = tmp_path / "montage.png"
    fig.savefig(path, dpi=fig.dpi)
    rgb = np.asarray(Image.open(path).convert("RGB"))
    panels = [ax for ax in fig.axes if ax.get_visible() and ax.get_images()]
    first, last = panels[0], panels[-1]
    yellow = _pixel(first, rgb, 1.2, 1.2)  # x < 3: Q = 1.5 C*
    assert yellow[0] > 200 and yellow[1] > 200 and yellow[2] < 90, yellow
    blue = _pixel(first, rgb, 14.2, 2.2)  # x > 3 in snapshot (a): Q = 0
    assert blue[2] > blue[0] + 60 and blue[2] > blue[1] + 60, blue
    grey = _pixel(last, rgb, *OBSTACLE[:2])  # inside the obstacle
    assert np.ptp(grey) < 10 and 120 < grey[0] < 200, grey
    yellow_last = _pixel(last, rgb, 10.2, 1.2)  # x < 12 in snapshot (d)
    assert yellow_last[0] > 200 and yellow_last[2] < 90, yellow_last


def _pixels(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im.convert("RGBA"))


def test_montage_in_a_frame_made_ahead_has_the_same_pixels(ds: xr.Dataset, tmp_path: Path) -> None:
    """Issue 27: the output worker makes the montage's figure and panels before the run ends
    (`prepare_figures`); filled, it decodes to the same pixels as a montage drawn from scratch
    (the reference: the montage as it was drawn before). A frame made for another panel count
    is not used (the montage is then the one drawn from scratch, not a mis-sized one)."""
    n = ds.sizes["snapshot"]
    fresh = _pixels(run_figures.save_figure(ds, "montage", tmp_path / "fresh", dpi=DPI))
    ahead = run_figures.prepare_figures(ds, n)["montage"]
    filled = run_figures.save_figure(ds, "montage", tmp_path / "ahead", dpi=DPI, prepared=ahead)
    assert np.array_equal(_pixels(filled), fresh)
    other = run_figures.prepare_figures(ds, n + 7)["montage"]
    assert other.key != ahead.key
    wrong = run_figures.save_figure(ds, "montage", tmp_path / "other", dpi=DPI, prepared=other)
    assert np.array_equal(_pixels(wrong), fresh)


def test_plot_coverage_montage_writes_png(ds: xr.Dataset, tmp_path: Path) -> None:
    w, h = _png_size(montage.plot_coverage_montage(ds, tmp_path / "m.png", dpi=DPI))
    assert 200 <= w <= 1200 and 60 <= h <= 600


# ------------------------------------------------------------------ Fig. 6 and trajectories


def test_a_png_written_at_the_fast_zlib_level_has_matplotlibs_own_pixels(
    ds: xr.Dataset, tmp_path: Path
) -> None:
    """`Drawn.savefig` writes PNGs at zlib level `PNG_COMPRESS_LEVEL` (1): the same RGBA
    pixels as matplotlib's own savefig (Pillow's level 6) of the same figure, in a file that
    is compressed differently (so the level was applied)."""
    drawn = montage.coverage_montage_figure(ds)
    fast = drawn.savefig(tmp_path / "fast.png", dpi=60)
    drawn.figure.savefig(tmp_path / "default.png", dpi=60)
    with Image.open(fast) as a, Image.open(tmp_path / "default.png") as b:
        assert a.mode == b.mode == "RGBA"
        assert np.array_equal(np.asarray(a), np.asarray(b))
    assert drawing.PNG_COMPRESS_LEVEL == 1
    assert fast.read_bytes() != (tmp_path / "default.png").read_bytes()


def test_plot_distances_and_error_write_png(ds: xr.Dataset, tmp_path: Path) -> None:
    for fn in (run_figures.plot_distances, run_figures.plot_error):
        w, h = _png_size(fn(ds, tmp_path / f"{fn.__name__}.png", dpi=DPI))
        assert 200 <= w <= 600 and 100 <= h <= 400


def test_distances_figure_lines(ds: xr.Dataset) -> None:
    ax = run_figures.distances_figure(ds).axes[0]
    labels = [str(line.get_label()) for line in ax.get_lines()]
    assert "Avoidance r" in labels and "Detection R" in labels
    assert sum(lab.startswith("$d_") for lab in labels) == ds.sizes["pair"]
    assert ax.get_title() == "Inter-agent distances"
    assert ax.get_xlabel() == "Time [s]" and ax.get_ylabel() == "Distance [m]"


def test_distances_figure_single_agent() -> None:
    one = make_dataset(n_agents=1)
    assert one.sizes["pair"] == 0
    ax = run_figures.distances_figure(one).axes[0]
    assert [line.get_label() for line in ax.get_lines()] == ["Avoidance r", "Detection R"]
    assert any("no inter-agent" in txt.get_text() for txt in ax.texts)


def test_error_figure_annotates_final_value(ds: xr.Dataset) -> None:
    ax = run_figures.error_figure(ds).axes[0]
    assert ax.get_ylim() == (0.0, 1.0)
    assert ax.get_title() == "Normalized coverage error"
    notes = [t.get_text() for t in ax.texts]
    assert any("t = 49 s" in n and "0.003921" in n for n in notes), notes
    labels = [line.get_label() for line in ax.get_lines()]
    assert labels.count("supervisor activation") == 1
    # two activation lines, the error, the covered fraction and the final-value marker
    assert len(ax.get_lines()) == 5


def test_find_jumps_flags_only_the_teleport(ds: xr.Dataset) -> None:
    jumps = drawing.find_jumps(ds)
    assert jumps.shape == (ds.sizes["time"] - 1, ds.sizes["agent"])
    assert list(zip(*np.nonzero(jumps), strict=True)) == [(JUMP_STEP - 1, 2)]


def test_find_jumps_uses_the_step_speed() -> None:
    """A teleport shorter than the run's top speed x dt is still a jump when u there is ~0."""
    fast = make_dataset()
    u = fast["u"].values.copy()
    u[:, 0] = 10.0  # agent 0 is fast: 2 x 10 m/s x 1 s is more than the ~5 m teleport
    u[JUMP_STEP - 1, 2] = 0.0  # the teleporting agent applies no speed on that step
    fast["u"] = (("time", "agent"), u)
    assert list(zip(*np.nonzero(drawing.find_jumps(fast)), strict=True)) == [(JUMP_STEP - 1, 2)]
    # a record that skips steps falls back to the agent's top speed
    sparse = fast.isel(time=slice(0, None, 2))
    jumps = drawing.find_jumps(sparse)
    assert jumps[:, 2].sum() == 1 and not jumps[:, :2].any()


def test_trajectories_figure(ds: xr.Dataset, tmp_path: Path) -> None:
    fig = run_figures.trajectories_figure(ds).figure
    ax = next(a for a in fig.axes if a.get_images())
    dashed = [
        ln
        for ln in ax.get_lines()
        if ln.get_linestyle() not in ("-", "None") and np.size(ln.get_xdata()) == 2
    ]
    assert len(dashed) == 1  # the one jump, drawn dashed
    legend = ax.get_legend()
    assert legend is not None
    labels = [t.get_text() for t in legend.get_texts()]
    assert {"agent 0", "agent 1", "agent 2", "start", "jump (waypoint)"} <= set(labels)
    w, h = _png_size(run_figures.plot_trajectories(ds, tmp_path / "traj.png", dpi=DPI))
    assert 200 <= w <= 600 and 150 <= h <= 500


def test_save_figures_names(ds: xr.Dataset, tmp_path: Path) -> None:
    paths = run_figures.save_figures(ds, tmp_path / "out", dpi=DPI)
    assert [p.name for p in paths] == [
        "fig5_coverage.png",
        "fig6a_distances.png",
        "fig6b_error.png",
        "trajectories.png",
    ]
    assert all(p.stat().st_size > 1000 for p in paths)


# ------------------------------------------------------------------ what the figures draw


def _inside(ds: xr.Dataset) -> np.ndarray:
    return np.asarray(ds["in_domain"].values) == 1


def _tick_labels(ax: Any) -> list[Any]:
    """The tick labels matplotlib draws: those at ticks within the view limits."""
    (x0, x1), (y0, y1) = sorted(ax.get_xlim()), sorted(ax.get_ylim())
    xs = [t for t in ax.get_xticklabels() if x0 - 1e-9 <= t.get_position()[0] <= x1 + 1e-9]
    return xs + [t for t in ax.get_yticklabels() if y0 - 1e-9 <= t.get_position()[1] <= y1 + 1e-9]


def test_montage_images_are_the_snapshots(ds: xr.Dataset) -> None:
    """Each panel is one raster image whose array is that snapshot's Q, NaN outside D; its
    sectors and markers are the agents at the recorded time nearest the snapshot."""
    drawn = montage.coverage_montage_figure(ds)
    images = drawn.artists["images"]
    assert len(images) == ds.sizes["snapshot"]
    inside = _inside(ds)
    for k, image in enumerate(images):
        assert image.axes is drawn.axes[k]
        arr = np.ma.filled(image.get_array(), np.nan)
        np.testing.assert_array_equal(arr[inside], ds["coverage_snapshot"].values[k][inside])
        assert np.isnan(arr[~inside]).all() and (~inside).any()
        assert len(image.axes.get_images()) == 1  # one image per panel, no per-cell artists
    n = ds.sizes["agent"]
    assert len(drawn.artists["sectors"]) == n * len(images)
    t_snap, t = ds["snapshot_time"].values, ds["time"].values
    for k, dots in enumerate(drawn.artists["agents"]):
        i = int(np.argmin(np.abs(t - t_snap[k])))
        np.testing.assert_array_equal(dots.get_xdata(), ds["pos_x"].values[i])
        np.testing.assert_array_equal(dots.get_ydata(), ds["pos_y"].values[i])
        apexes = [s.get_xydata()[0] for s in drawn.artists["sectors"][k * n : (k + 1) * n]]
        np.testing.assert_allclose(apexes, np.c_[ds["pos_x"].values[i], ds["pos_y"].values[i]])


@pytest.mark.parametrize("shape", [(4, 30, 30), (1, 30, 30), (15, 20, 60), (6, 60, 20)])
def test_montage_fixed_layout_keeps_every_text_inside(shape: tuple[int, int, int]) -> None:
    """The montage is laid out without a layout engine: every title, label and tick label
    lies inside the figure, no panel title overlaps a panel, the colour bar overlaps none."""
    n_snap, ny, nx = shape
    base = make_dataset(n_snap=n_snap)
    small = base.isel(y=slice(0, ny // 2 + 1), x=slice(0, nx // 2 + 1)) if ny != nx else base
    drawn = montage.coverage_montage_figure(small)
    fig = drawn.figure
    assert fig.get_layout_engine() is None or type(fig.get_layout_engine()).__name__ == (
        "PlaceHolderLayoutEngine"
    )
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    panels = drawn.axes[:-1]
    texts = [t for ax in drawn.axes for t in (ax.title, ax.xaxis.label, ax.yaxis.label)]
    texts += [t for ax in drawn.axes for t in _tick_labels(ax)]
    texts += drawn.artists["title"]
    for text in texts:
        if text.get_visible() and text.get_text():
            ext = text.get_window_extent(renderer)
            assert box.x0 - 1 <= ext.x0 and ext.x1 <= box.x1 + 1, text.get_text()
            assert box.y0 - 1 <= ext.y0 and ext.y1 <= box.y1 + 1, text.get_text()
    for ax in panels:
        title = ax.title.get_window_extent(renderer)
        for other in drawn.axes:
            assert not title.overlaps(other.get_window_extent(renderer)), ax.get_title()
    cbar = drawn.axes[-1].get_window_extent(renderer)
    assert not any(cbar.overlaps(ax.get_window_extent(renderer)) for ax in panels)


@pytest.mark.parametrize("name", ["distances", "error", "trajectories"])
@pytest.mark.parametrize("n_agents", [1, 3, 8])
def test_single_panel_layout_keeps_texts_inside_and_legend_clear(name: str, n_agents: int) -> None:
    """The one-panel figures are placed by measuring their texts: every text lies in the
    figure, the legend (right of the axes) and the colour bar overlap neither the axes nor
    its tick labels."""
    drawn = getattr(run_figures, f"{name}_figure")(make_dataset(n_agents=n_agents))
    fig, ax = drawn.figure, drawn.axes[0]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    texts = [ax.title, ax.xaxis.label, ax.yaxis.label, *_tick_labels(ax)]
    (legend,) = drawn.artists["legend"]
    texts += list(legend.get_texts())
    for bar in drawn.artists.get("colorbar", []):
        texts += [bar.ax.xaxis.label, *bar.ax.get_xticklabels()]
    for text in texts:
        if text.get_visible() and text.get_text():
            ext = text.get_window_extent(renderer)
            assert box.x0 - 1 <= ext.x0 and ext.x1 <= box.x1 + 1, text.get_text()
            assert box.y0 - 1 <= ext.y0 and ext.y1 <= box.y1 + 1, text.get_text()
    frame = ax.get_window_extent(renderer)
    labels = [t.get_window_extent(renderer) for t in _tick_labels(ax) if t.get_text()]
    for other in [legend.get_window_extent(renderer)] + [
        b.ax.get_tightbbox(renderer) for b in drawn.artists.get("colorbar", [])
    ]:
        assert not other.overlaps(frame)
        assert not any(other.overlaps(lab) for lab in labels)


def test_distance_lines_are_the_pair_distances(ds: xr.Dataset) -> None:
    drawn = run_figures.distances_figure(ds)
    pairs = drawn.artists["pairs"]
    assert len(pairs) == ds.sizes["pair"]
    for k, line in enumerate(pairs):
        np.testing.assert_array_equal(line.get_xdata(), ds["time"].values)
        np.testing.assert_array_equal(line.get_ydata(), ds["pair_distance"].values[:, k])
        i, j = int(ds["pair_i"].values[k]), int(ds["pair_j"].values[k])
        assert line.get_label() == f"$d_{{{i}{j}}}$"
    r_line, big_r_line = drawn.artists["radii"]
    assert r_line.get_ydata()[0] == SAFETY_R and big_r_line.get_ydata()[0] == SENSING_R


def test_error_line_is_the_normalised_error(ds: xr.Dataset) -> None:
    drawn = run_figures.error_figure(ds)
    (line,) = drawn.artists["error"]
    np.testing.assert_array_equal(line.get_xdata(), ds["time"].values)
    np.testing.assert_array_equal(line.get_ydata(), ds["normalized_error"].values)
    (cov,) = drawn.artists["covered"]
    np.testing.assert_array_equal(cov.get_ydata(), ds["covered_fraction"].values)
    assert [a.get_xdata()[0] for a in drawn.artists["activations"]] == [20.0, 35.0]


def test_trajectory_paths_are_the_poses(ds: xr.Dataset) -> None:
    """Each agent's solid pieces, end to end, are its recorded poses; the one jump is one
    dashed segment between the poses either side of it."""
    drawn = run_figures.trajectories_figure(ds)
    pieces: dict[str, list[Any]] = {}
    for line in drawn.artists["paths"]:
        pieces.setdefault(str(line.get_color()), []).append(line)
    assert len(pieces) == ds.sizes["agent"]
    for a, lines in enumerate(pieces.values()):
        assert lines[0].get_label() == f"agent {a}"
        xs = np.concatenate([ln.get_xdata() for ln in lines])
        ys = np.concatenate([ln.get_ydata() for ln in lines])
        np.testing.assert_array_equal(xs, ds["pos_x"].values[:, a])
        np.testing.assert_array_equal(ys, ds["pos_y"].values[:, a])
        assert len(lines) == (2 if a == 2 else 1)  # agent 2 jumps once
    (jump,) = drawn.artists["jumps"]
    np.testing.assert_array_equal(
        jump.get_xdata(), ds["pos_x"].values[JUMP_STEP - 1 : JUMP_STEP + 1, 2]
    )


def test_trajectories_backdrop_is_light_grey_under_strong_paths(ds: xr.Dataset) -> None:
    """The backdrop is the final Q (NaN outside D) in greys without hue, white where covered;
    every agent's colour stands out from it (contrast against its lightest and darkest grey
    inside D), unlike the Fig. 5 colours the paths used to lie on."""
    from matplotlib.colors import to_rgb

    drawn = run_figures.trajectories_figure(ds)
    (image,) = drawn.artists["images"]
    arr = np.ma.filled(image.get_array(), np.nan)
    inside = _inside(ds)
    np.testing.assert_array_equal(arr[inside], ds["final_coverage"].values[inside])
    assert np.isnan(arr[~inside]).all()
    cmap = image.get_cmap()
    for v in np.linspace(0.0, 1.0, 11):
        r, g, b, _ = cmap(v)
        assert r == pytest.approx(g) == pytest.approx(b)  # grey
    assert cmap(1.0)[:3] == (1.0, 1.0, 1.0) and min(cmap(0.0)[:3]) > 0.6  # light

    def luminance(rgb: tuple[float, ...]) -> float:
        return 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]

    light, dark = luminance(cmap(1.0)), luminance(cmap(0.0))
    for line in drawn.artists["paths"]:
        lum = luminance(to_rgb(line.get_color()))
        assert light - lum > 0.25 and dark - lum > 0.1, line.get_color()


def test_figures_draw_on_a_given_axes_and_leave_pyplot_alone(ds: xr.Dataset) -> None:
    """Given ax=, a figure function draws there: its artists live on that axes, no pyplot
    figure is opened or made current, the backend stays."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3)
    before, current, backend = plt.get_fignums(), plt.gcf(), matplotlib.get_backend()
    try:
        for ax, fn in zip(
            axes,
            (
                run_figures.distances_figure,
                run_figures.error_figure,
                run_figures.trajectories_figure,
            ),
            strict=True,
        ):
            drawn = fn(ds, ax=ax)
            assert drawn.figure is fig and drawn.axes[0] is ax
            for artists in drawn.artists.values():
                for artist in artists:
                    owner = getattr(artist, "axes", None) or getattr(artist, "ax", None)
                    assert owner in drawn.axes, (fn.__name__, artist)
        (line,) = run_figures.error_figure(ds, ax=axes[1]).artists["error"]
        assert line in axes[1].lines
        np.testing.assert_array_equal(line.get_ydata(), ds["normalized_error"].values)
        assert plt.get_fignums() == before and plt.gcf() is current
        assert matplotlib.get_backend() == backend
        assert len(fig.axes) == 4  # the three panels and the trajectories' colour bar
    finally:
        plt.close(fig)


def test_multi_panel_figures_fill_a_given_figure(ds: xr.Dataset) -> None:
    """fig= (a Figure or SubFigure): the montage, the priority map and the model figures fill
    it, drawing nothing elsewhere."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 8))
    left, right = fig.subfigures(1, 2)
    drawn = montage.coverage_montage_figure(ds, fig=left)
    assert drawn.figure is left and all(ax.figure is left for ax in drawn.axes)
    inside = _inside(ds)
    last = np.ma.filled(drawn.artists["images"][-1].get_array(), np.nan)
    np.testing.assert_array_equal(last[inside], ds["coverage_snapshot"].values[-1][inside])
    c_star = np.where(np.arange(ds.sizes["x"])[None, :] < 10, 0.5, 1.0) * np.ones((30, 1))
    prio = ds.assign(c_star=(("y", "x"), c_star))
    drawn = run_figures.priority_figure(prio, fig=right)
    assert drawn.figure is right and left.axes[0].figure is not right
    target, fraction = (np.ma.filled(im.get_array(), np.nan) for im in drawn.artists["images"])
    np.testing.assert_array_equal(target[inside], c_star[inside])
    q = ds["final_coverage"].values
    np.testing.assert_allclose(fraction[inside], (q / c_star)[inside])
    assert len(fig.axes) == len(left.axes) + len(right.axes)

    other = Figure()
    fp = Footprint(SENSING_R, ALPHA)
    sensing = model_figures.sensing_figure(fp, resolution=21, fig=other)
    assert sensing.figure is other and len(other.axes) == 3  # surface, top view, colour bar
    params = AvoidanceParams(6.0, 3.0, math.pi / 6, math.pi / 12)
    avoid = model_figures.avoidance_figure(params, resolution=21, fig=Figure())
    aa = model_figures.avoidance_grid(params, resolution=21)[2]
    np.testing.assert_array_equal(avoid.artists["mesh"][0].get_array().reshape(aa.shape), aa)


def test_figure_functions_without_axes_open_no_pyplot_figure(ds: xr.Dataset) -> None:
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    for fn in (
        montage.coverage_montage_figure,
        run_figures.distances_figure,
        run_figures.error_figure,
        run_figures.trajectories_figure,
    ):
        assert fn(ds).figure.canvas.get_default_filetype() == "png"
    assert plt.get_fignums() == before


# ------------------------------------------------------------------ animation


def _gif_frames(path: Path) -> int:
    with Image.open(path) as im:
        assert im.format == "GIF"
        return sum(1 for _ in ImageSequence.Iterator(im))


def test_animate_from_snapshots(ds: xr.Dataset, tmp_path: Path) -> None:
    written = animation.animate(ds, tmp_path / "cov.gif", fps=5, max_frames=5, dpi=30)
    assert written[0] == tmp_path / "cov.gif"
    assert all(p.suffix in (".gif", ".mp4") for p in written)
    assert _gif_frames(written[0]) > 1


def test_animate_uses_coverage_frames(ds: xr.Dataset, tmp_path: Path) -> None:
    frames = np.stack([np.full((ds.sizes["y"], ds.sizes["x"]), v) for v in (0.0, 0.5, 1.0)])
    with_frames = ds.assign(
        coverage_frames=(("frame", "y", "x"), frames),
    ).assign_coords(frame_time=("frame", np.array([0.0, 20.0, 40.0])))
    ft, levels, captions = animation._animation_frames(with_frames, max_frames=10)
    assert list(ft) == [0.0, 20.0, 40.0] and float(levels[2].max()) == 1.0
    assert captions == ["", "", ""]
    written = animation.animate(
        with_frames, tmp_path / "f.gif", fps=5, max_frames=10, dpi=30, hold_s=0.0
    )
    assert _gif_frames(written[0]) == 3


def test_animation_snapshot_nearest_before(ds: xr.Dataset) -> None:
    ft, levels, captions = animation._animation_frames(ds, max_frames=50)
    snap_t = ds["snapshot_time"].values
    for t, q, cap in zip(ft, levels, captions, strict=True):
        k = int(np.searchsorted(snap_t, t + 1e-9, side="right")) - 1
        np.testing.assert_array_equal(q, ds["coverage_snapshot"].values[k])
        assert cap.startswith("Q from snapshot at t = ")


# ------------------------------------------------------------------ edge cases


def test_figures_from_netcdf_round_trip(ds: xr.Dataset, tmp_path: Path) -> None:
    """The figures read a result.nc written and re-opened with xarray."""
    nc = tmp_path / "result.nc"
    ds.to_netcdf(nc)
    with xr.open_dataset(nc) as back:
        paths = run_figures.save_figures(back, tmp_path / "nc", dpi=DPI)
    assert all(p.stat().st_size > 1000 for p in paths)


def test_figures_with_one_agent_no_snapshots_no_activations(tmp_path: Path) -> None:
    bare = make_dataset(n_agents=1, n_snap=0).isel(activation=slice(0, 0))
    assert bare.sizes["snapshot"] == 0 and bare.sizes["activation"] == 0
    paths = run_figures.save_figures(bare, tmp_path, dpi=DPI)
    assert all(p.stat().st_size > 1000 for p in paths)
    written = animation.animate(bare, tmp_path / "a.gif", fps=5, max_frames=3, dpi=30)
    assert _gif_frames(written[0]) == 3


def test_timedelta_times_are_read_as_seconds(ds: xr.Dataset) -> None:
    td = ds.assign_coords(time=("time", (ds["time"].values * 1e9).astype("timedelta64[ns]")))
    ax = run_figures.error_figure(td).axes[0]
    assert ax.get_xlim() == (0.0, 49.0)
    assert not drawing.find_jumps(td)[:, :2].any()


def test_result_nc_opened_by_plain_xarray_plots_in_seconds(tmp_path: Path) -> None:
    """result.nc stores time in plain seconds (units "s"), so a plain xarray.open_dataset reads
    floats; a file of before issue 28 stored CF `seconds since 1970-01-01` (the epoch is t = 0),
    which a plain open decodes to datetime64: the figures read seconds from both."""
    import shutil

    import netCDF4

    import anisocov

    res = anisocov.run("paper", overrides=["domain.cell=0.5", "simulation.duration=4"])
    res.save(tmp_path / "r")
    nc, old = tmp_path / "r" / "result.nc", tmp_path / "old.nc"
    shutil.copy(nc, old)
    with netCDF4.Dataset(old, "a") as f:
        f.variables["time"].setncatts({"units": "seconds since 1970-01-01 00:00:00"})
    for path, kind in ((nc, "f"), (old, "M")):
        with xr.open_dataset(path) as plain:
            assert plain["time"].dtype.kind == kind
            ax = run_figures.error_figure(plain).axes[0]
            assert ax.get_xlim() == (0.0, 4.0)


def test_importing_the_figure_modules_does_not_import_matplotlib() -> None:
    import subprocess
    import sys

    modules = "drawing, run_figures, montage, model_figures, animation, compare_plots"
    code = f"import sys; from anisocov.view import {modules}; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_bad_arguments_are_rejected(ds: xr.Dataset, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="resolution"):
        model_figures.sensing_figure(Footprint(6.0, math.pi / 6), resolution=3)
    with pytest.raises(ValueError, match="max_frames"):
        animation.animate(ds, tmp_path / "x.gif", max_frames=0)


def test_stored_jumps_match_the_inferred_ones() -> None:
    """The loop's record of who jumped agrees with the geometric inference from the poses
    (a jump is longer than twice what |u| dt allows), on a paper run with activations."""
    from anisocov import load_scenario
    from anisocov.sim.simulation import Simulation

    ds = Simulation(load_scenario("paper", ["simulation.duration=120"])).run().dataset
    assert ds.sizes["activation"] >= 1 and int(ds["jumped"].sum()) >= 1
    inferred = drawing.find_jumps(ds.drop_vars("jumped"))
    np.testing.assert_array_equal(drawing.find_jumps(ds), inferred)
