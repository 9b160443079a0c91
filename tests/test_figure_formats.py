"""Figures for papers (issue 28): `--format png|pdf|svg` and `--dpi` on run, plot, figure and
compare, the labels of the figures it fixed, and the animation's frame times.

The formats are checked by their files' own signatures (PNG magic bytes, the PDF header, an
SVG's XML root), the dpi by the PNG's pHYs chunk read back with Pillow and by its pixel size
(figure inches x dpi), the labels by the matplotlib artists drawn, the animation's frames by
the times picked against the dataset's covered fraction and by the GIF's frame durations.
"""

from __future__ import annotations

import argparse
import logging
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from PIL import Image, ImageSequence

from anisocov.cli import figure_options, main
from anisocov.view import animation, compare_plots, drawing, run_figures

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def ds() -> xr.Dataset:
    from test_plotting import make_dataset

    return make_dataset()


def _format_of(path: Path) -> str:
    """The format a file's bytes say it is: png, pdf or svg (else 'unknown')."""
    head = path.read_bytes()[:8]
    if head == PNG_MAGIC:
        return "png"
    if head.startswith(b"%PDF-"):
        return "pdf"
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError:
        return "unknown"
    return "svg" if root.tag == "{http://www.w3.org/2000/svg}svg" else "unknown"


def test_the_cli_helper_names_the_formats_and_range_of_the_drawing_layer() -> None:
    """The parser cannot import the drawing layer (tests/test_cli_fast.py): its copy agrees."""
    assert figure_options.FORMATS == drawing.FIGURE_FORMATS
    assert (figure_options.DPI_MIN, figure_options.DPI_MAX) == drawing.DPI_RANGE


@pytest.mark.parametrize("fmt", ["png", "pdf", "svg"])
def test_save_figures_writes_each_format(ds: xr.Dataset, tmp_path: Path, fmt: str) -> None:
    paths = run_figures.save_figures(ds, tmp_path, dpi=40, fmt=fmt)
    stems = [Path(f).stem for f in run_figures.FIGURE_FILES.values()]
    assert [p.name for p in paths] == [f"{s}.{fmt}" for s in stems[: len(paths)]]
    assert all(_format_of(p) == fmt for p in paths)


def test_a_pdf_or_svg_is_the_same_bytes_when_drawn_again(ds: xr.Dataset, tmp_path: Path) -> None:
    """No creation date in the file: the same figure gives the same bytes."""
    for fmt in ("pdf", "svg"):
        a = run_figures.save_figure(ds, "error", tmp_path / "a", dpi=40, fmt=fmt)
        b = run_figures.save_figure(ds, "error", tmp_path / "b", dpi=40, fmt=fmt)
        assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize("dpi", [72, 150, 300])
def test_png_dpi_is_read_back(ds: xr.Dataset, tmp_path: Path, dpi: int) -> None:
    """The pHYs chunk says dpi (Pillow rounds pixels per metre back to inches), and the image
    is the figure's size in inches times dpi (Fig. 6a: 8.2 x 4.2 in)."""
    path = run_figures.save_figure(ds, "distances", tmp_path, dpi=dpi)
    with Image.open(path) as im:
        assert im.format == "PNG"
        assert im.info["dpi"] == pytest.approx((dpi, dpi), abs=0.05)
        assert im.size == (round(8.2 * dpi), round(4.2 * dpi))


@pytest.mark.parametrize(
    ("fmt", "dpi", "wrong"),
    [("jpg", 150, "'jpg' is not one of png, pdf, svg"), ("png", 0, "from 10 to 2400, got 0"),
     ("png", float("nan"), "got nan"), ("svg", 5000, "got 5000")],
)  # fmt: skip
def test_bad_format_or_dpi_is_refused(ds: xr.Dataset, tmp_path: Path, fmt, dpi, wrong) -> None:
    with pytest.raises(ValueError, match=wrong):
        run_figures.save_figures(ds, tmp_path, dpi=dpi, fmt=fmt)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--format", "jpg"], "argument --format: invalid choice: 'jpg'"),
        (["--dpi", "abc"], "argument --dpi: expected dots per inch, a number from 10 to 2400"),
        (["--dpi", "0"], "got '0'"),
        (["--dpi", "inf"], "got 'inf'"),
    ],
)  # fmt: skip
@pytest.mark.parametrize("command", ["run", "plot", "figure", "compare"])
def test_the_cli_refuses_bad_values_in_one_line(capsys, command, argv, message) -> None:
    first = {"run": [], "plot": ["nowhere"], "figure": ["sensing"], "compare": []}[command]
    assert main([command, *first, *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("anisocov: error: ")
    assert message in err
    assert ("'png', 'pdf', 'svg'" in err) if "format" in message else ("10 to 2400" in err)


def test_the_defaults_are_png_at_each_commands_dpi() -> None:
    """Nothing changes for current users: PNG, 150 dpi (compare: its 110)."""
    from anisocov.cli.parser import build_parser

    for command, first, dpi in [("run", [], 150), ("plot", ["r"], 150),
                                ("figure", ["sensing"], 150), ("compare", [], 110)]:  # fmt: skip
        args = build_parser().parse_args([command, *first])
        assert figure_options.figure_options(args) == ("png", dpi)


def test_figure_out_suffix_names_the_format_and_a_contradiction_is_refused(tmp_path) -> None:
    ns = argparse.Namespace(figure_format=None, dpi=150.0)
    assert figure_options.figure_options(ns, tmp_path / "a.svg") == ("svg", 150.0)
    assert figure_options.figure_options(ns, tmp_path / "a") == ("png", 150.0)
    ns.figure_format = "pdf"
    with pytest.raises(figure_options.UsageError, match=r"ends in \.png but --format is pdf"):
        figure_options.figure_options(ns, tmp_path / "a.png")


@pytest.mark.parametrize("fmt", ["pdf", "svg"])
def test_figure_and_plot_commands_write_the_format(ds, tmp_path, capsys, fmt) -> None:
    out = tmp_path / "sensing"
    assert main(["figure", "sensing", "--out", str(out), "--format", fmt, "--dpi", "60"]) == 0
    assert _format_of(out.with_suffix(f".{fmt}")) == fmt
    run = tmp_path / "run"
    run.mkdir()
    near = ds["pair_distance"].values[:, :2].copy()  # any (time, agent) distances will do
    ds.assign(nearest_distance=(("time", "agent"), np.c_[near, near[:, :1]])).to_netcdf(
        run / "result.nc"
    )
    assert main(["plot", str(run), "--format", fmt]) == 0
    stems = ("fig5_coverage", "fig6a_distances", "fig6b_error", "trajectories")
    written = sorted(p.name for p in run.iterdir() if p.suffix == f".{fmt}")
    assert written == sorted(f"{s}.{fmt}" for s in stems)
    assert all(_format_of(run / name) == fmt for name in written)
    assert not list(run.glob("*.png"))


# ----------------------------------------------------------------------- the labels fixed


def test_fig6b_y_label_names_the_covered_fraction(ds: xr.Dataset) -> None:
    drawn = run_figures.error_figure(ds)
    label = drawn.axes[0].get_ylabel()
    assert "E(t) / E(0)" in label and "covered fraction" in label
    bare = run_figures.error_figure(ds.drop_vars("covered_fraction"))
    assert bare.axes[0].get_ylabel() == "E(t) / E(0)"  # only what it plots


def test_eta_figure_has_an_x_axis_title() -> None:
    _, ax = drawing.Offscreen.subplots()
    compare_plots.plot_eta({"a": {0.5: np.array([0.4, 0.5])}, "b": {0.5: np.array([0.3])}}, ax=ax)
    assert ax.get_xlabel().startswith("policy")
    assert [t.get_text() for t in ax.get_xticklabels()] == ["a", "b"]


def test_compare_trajectories_have_ticks_units_and_a_legend(ds: xr.Dataset, tmp_path) -> None:
    """The panels of compare_trajectories: tick labels in metres on the outer axes, and a
    legend saying what the start, end and jump marks are (the dataset has a jump)."""
    fig, axes = drawing.Offscreen.subplots(1, 2, squeeze=False)
    compare_plots.plot_trajectory(ds, "a", ax=axes[0, 0])
    compare_plots.plot_trajectory(ds, "b", ax=axes[0, 1], y_label=False)
    legend = compare_plots.trajectory_legend(fig, jumps=True)
    fig.canvas.draw()
    for ax in axes[0]:
        assert ax.get_xlabel() == "x [m]" and len(ax.get_xticks()) >= 3
        assert any(t.get_text() for t in ax.get_xticklabels())
    assert axes[0, 0].get_ylabel() == "y [m]" and axes[0, 1].get_ylabel() == ""
    names = [t.get_text() for t in legend.get_texts()]
    assert names == ["path (one colour per agent)", "start", "end (heading)",
                     "supervisor jump (waypoint)"]  # fmt: skip


# ------------------------------------------------------------------------- the animation


def _with_covered(ds: xr.Dataset, t_full: float) -> xr.Dataset:
    """ds with a covered fraction rising linearly to 0.97 at t_full, flat after."""
    t = ds["time"].values.astype(float)
    return ds.assign(covered_fraction=("time", 0.97 * np.minimum(1.0, t / t_full)))


def test_coverage_end_is_the_first_instant_of_the_largest_covered_fraction(ds) -> None:
    assert animation.coverage_end(_with_covered(ds, 20.0)) == 20.0
    assert animation.coverage_end(_with_covered(ds, 20.5)) == 21.0  # recorded every 1 s
    flat = ds.assign(covered_fraction=("time", np.zeros(ds.sizes["time"])))
    assert animation.coverage_end(flat) == 49.0  # never rises: the whole run


def test_frames_are_evenly_spaced_until_full_coverage(ds: xr.Dataset) -> None:
    """The frame times: 0 to 20 s (full coverage at 20 s of the 49 s run), evenly spaced:
    all 21 recorded instants with room for 30 frames, every other one with room for 11."""
    early = _with_covered(ds, 20.0)
    ft, levels, _ = animation._animation_frames(early, max_frames=30)
    np.testing.assert_array_equal(ft, np.arange(21.0))
    assert len(levels) == 21
    ft, _, _ = animation._animation_frames(early, max_frames=11)
    np.testing.assert_array_equal(ft, np.arange(0.0, 21.0, 2.0))


def test_the_gif_holds_the_last_frame_and_its_durations_add_up(ds, tmp_path, monkeypatch):
    """A GIF at 5 fps of the 11 frames to full coverage at 20 s, then a hold of 1.6 s (8
    frames at 200 ms, merged by the GIF writer into one frame of 1600 ms, its caption the end
    of the run); progress is called once per frame written (no MP4 here: 19 in all)."""
    from matplotlib import animation as mpl_animation

    monkeypatch.setattr(mpl_animation.writers, "is_available", lambda name: False)
    calls: list[tuple[int, int]] = []
    gif = animation.animate(
        _with_covered(ds, 20.0), tmp_path / "a.gif", fps=5, max_frames=11, dpi=30,
        hold_s=1.6, progress=lambda d, n: calls.append((d, n)),
    )[0]  # fmt: skip
    with Image.open(gif) as im:
        durations = [frame.info["duration"] for frame in ImageSequence.Iterator(im)]
    assert durations == [200] * 11 + [1600]
    assert calls == [(k, 19) for k in range(1, 20)]


def test_no_ffmpeg_is_one_warning_line(ds, tmp_path, caplog, monkeypatch) -> None:
    from matplotlib import animation as mpl_animation

    monkeypatch.setattr(mpl_animation.writers, "is_available", lambda name: False)
    with caplog.at_level(logging.WARNING, logger="anisocov.animation"):
        written = animation.animate(ds, tmp_path / "c.gif", fps=5, max_frames=3, dpi=30)
    assert [p.name for p in written] == ["c.gif"]
    (record,) = caplog.records
    message = record.getMessage()
    assert "\n" not in message and "c.mp4 not written" in message and "ffmpeg" in message


def test_the_output_workers_forked_copy_honours_the_format(ds, tmp_path) -> None:
    """`anisocov run`'s worker draws the montage in a forked copy (`render._draw`): it too
    writes the format asked."""
    from anisocov.view import render

    names = run_figures.figure_names(ds)
    paths = [Path(p) for p in render._draw(run_figures, ds, tmp_path, names, 40, "svg")]
    assert [p.suffix for p in paths] == [".svg"] * len(names)
    assert all(_format_of(p) == "svg" for p in paths)


def test_run_writes_its_figures_in_the_format_through_the_output_worker(tmp_path) -> None:
    """`anisocov run` of 2000 steps (`render.MIN_STEPS`: the output worker writes and draws,
    its forked copy the montage) with --format svg --dpi 60: every figure an SVG, no PNG."""
    from anisocov.view import render

    out = tmp_path / "run"
    argv = ["run", "paper", "--set", "simulation.duration=100", "--quiet", "--out", str(out),
            "--format", "svg", "--dpi", "60"]  # fmt: skip
    assert render.MIN_STEPS <= 100 / 0.05
    assert main(argv) == 0
    stems = [Path(f).stem for f in run_figures.FIGURE_FILES.values()][:4]
    assert sorted(p.name for p in out.glob("*.svg")) == sorted(f"{s}.svg" for s in stems)
    assert all(_format_of(out / f"{s}.svg") == "svg" for s in stems)
    assert not list(out.glob("*.png"))
