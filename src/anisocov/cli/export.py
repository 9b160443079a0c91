"""`anisocov export DIR --format mcap|rrd`: a run's result as a log for the robotics viewers
(Foxglove, Rerun; docs/export.md). The work is `view.mcap_export`'s, imported when the command
runs; this module adds the sub-parser and turns the export's refusals into UsageError."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .common import EXIT_OK, UsageError


def add_export(sub: Any) -> None:
    """The `export` sub-parser (sub: what `add_subparsers` returned)."""
    p = sub.add_parser(
        "export",
        help="write a run as an MCAP log for Foxglove or Rerun (docs/export.md)",
        description="Write the run in DIR (its result.nc) as an MCAP log: poses, sensing "
        "sectors, trails, coverage grids, distances and modes on Foxglove schemas, stamped "
        "with simulation time (docs/export.md). Needs `pip install 'anisocov[export]'`.",
    )
    p.add_argument("dir", type=Path, help="a run's --out directory (result.nc), or its result.nc")
    p.add_argument(
        "--format",
        choices=["mcap", "rrd"],
        default="mcap",
        help="mcap (default), or rrd: Rerun's recording, the MCAP log converted by "
        "`rerun mcap convert` (needs `pip install rerun-sdk`; Rerun opens run.mcap as it is)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="PATH",
        help="file to write (default: DIR/run.mcap, or DIR/run.rrd with --format rrd)",
    )
    p.add_argument("--force", action="store_true", help="replace the file if it exists")


def cmd_export(args: argparse.Namespace) -> int:
    from ..view.mcap_export import ExportError, export_run

    try:
        done = export_run(args.dir, args.out, force=args.force, fmt=args.format)
    except ExportError as err:
        raise UsageError(str(err)) from None
    except OSError as err:
        raise UsageError(f"cannot write {args.out or args.dir}: {err.strerror or err}") from None
    total = sum(done.messages.values())
    how = " of the MCAP log, converted by `rerun mcap convert`" if args.format == "rrd" else ""
    print(
        f"wrote {done.path} ({done.size / 1e6:.1f} MB, {total} messages on "
        f"{len(done.messages)} channels{how})"
    )
    return EXIT_OK


__all__ = ["add_export", "cmd_export"]
