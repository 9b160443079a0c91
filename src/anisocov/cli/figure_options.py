"""`--format` and `--dpi`: how the figures of `run`, `plot`, `figure` and `compare` are written
(issue 28). One helper adds both to a command's parser, so the four commands spell, check and
explain them alike; the commands read them back with `figure_options`.

Parsing imports nothing of the library (tests/test_cli_fast.py): the formats and the dpi range
are those of `view.drawing.FIGURE_FORMATS` and `DPI_RANGE`, repeated here and checked equal by
tests/test_figure_formats.py.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from .common import UsageError

FORMATS: tuple[str, ...] = ("png", "pdf", "svg")
"""The figure formats (`view.drawing.FIGURE_FORMATS`)."""
DPI_MIN, DPI_MAX = 10, 2400
"""The dpi a figure may be written at (`view.drawing.DPI_RANGE`)."""


def _dpi(text: str) -> float:
    """The value of --dpi: a number from DPI_MIN to DPI_MAX (argparse turns the error into one
    line naming the option)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and DPI_MIN <= value <= DPI_MAX):
        raise argparse.ArgumentTypeError(
            f"expected dots per inch, a number from {DPI_MIN} to {DPI_MAX}, got {text!r}"
        )
    return value


def add_figure_args(p: argparse.ArgumentParser, default_dpi: int = 150) -> None:
    """Add --format (png, pdf, svg; default png) and --dpi (default `default_dpi`, the
    command's usual resolution) to a command's parser."""
    p.add_argument(
        "--format",
        dest="figure_format",
        choices=FORMATS,
        default=None,
        help="file format of the figures: png (default), pdf or svg (vector; maps embedded "
        "as images at --dpi)",
    )
    p.add_argument(
        "--dpi",
        type=_dpi,
        default=default_dpi,
        metavar="N",
        help=f"resolution of the figures in dots per inch, {DPI_MIN} to {DPI_MAX} "
        f"(default: {default_dpi:g})",
    )


def figure_options(args: argparse.Namespace, out: Path | None = None) -> tuple[str, float]:
    """(format, dpi) of a command parsed with `add_figure_args`. `out`: the one file a command
    writes (`figure --out`): without --format, its suffix names the format when it is one of
    FORMATS; a suffix that contradicts --format is refused (UsageError)."""
    fmt = args.figure_format
    suffix = out.suffix.lower().lstrip(".") if out is not None else ""
    if out is not None and fmt is None and suffix in FORMATS:
        fmt = suffix
    fmt = fmt or "png"
    if out is not None and suffix and suffix != fmt:
        raise UsageError(
            f"--out {out} ends in .{suffix} but --format is {fmt}: give a path ending in "
            f".{fmt}, or no --format (the suffix then names it: one of {', '.join(FORMATS)})"
        )
    return fmt, float(args.dpi)


__all__ = ["DPI_MAX", "DPI_MIN", "FORMATS", "add_figure_args", "figure_options"]
