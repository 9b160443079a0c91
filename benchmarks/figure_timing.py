"""How long the figures of a run take: median of N wall times of each `plot_*` figure function
(built and written to PNG at the CLI's dpi) and of `save_figures`, on a saved paper run (600 s).
Prints a Markdown table.

    python benchmarks/figure_timing.py                  # runs `anisocov run paper` once first
    python benchmarks/figure_timing.py RUN_DIR          # a saved run (its result.nc)
    python benchmarks/figure_timing.py --runs 9

Only functions that every version of the library has are timed (`plot_*`, `save_figures`,
found in `anisocov.view.run_figures` and `.montage` since issue 25, in `anisocov.view.plotting`
or `anisocov.plotting` before), so the same script measures before and after a change: run it
at two commits, e.g. with
`git worktree add --detach /tmp/old <commit>` and
`PYTHONPATH=/tmp/old/src python benchmarks/figure_timing.py RUN_DIR` (the script of this
commit, the library of the other).

In-process rows are warm (matplotlib imported, fonts cached: one untimed call first). The last
row is `save_figures` in a fresh interpreter, imports included: what `anisocov run` pays in its
"figures" phase. Wall and CPU time (of the process) are both medians: on a shared machine the
CPU time is the steadier of the two. Target (issue 15): `save_figures` about 1 s on the
project's 2-core machine.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

FIGURE_MODULES = (
    "anisocov.view.run_figures",
    "anisocov.view.montage",
    "anisocov.view.plotting",
    "anisocov.plotting",
)
"""Where the figure functions are, newest layout first (the first module found that has one)."""

FRESH = """
import importlib, sys, time
import anisocov
ds = anisocov.load_result(sys.argv[1]).load()
t, c = time.perf_counter(), time.process_time()
importlib.import_module(sys.argv[3]).save_figures(ds, sys.argv[2])
print(time.perf_counter() - t, time.process_time() - c)
"""


def figure_function(name: str) -> Callable[..., Any]:
    """The figure function `name` of this library's layout (FIGURE_MODULES)."""
    for module in FIGURE_MODULES:
        try:
            found = importlib.import_module(module)
        except ImportError:
            continue
        if hasattr(found, name):
            return getattr(found, name)  # type: ignore[no-any-return]
    raise SystemExit(f"no {name} in {', '.join(FIGURE_MODULES)}")


def median_wall(fn: Callable[[], Any], runs: int) -> tuple[float, float]:
    """(median wall, median CPU time of this process) [s] of ``runs`` calls after a warm-up."""
    fn()  # warm-up: imports, font cache, colormaps
    wall, cpu = [], []
    for _ in range(runs):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu)


def fresh_save_figures(run_dir: Path, out: Path, runs: int) -> tuple[float, float]:
    args = [str(run_dir), str(out), figure_function("save_figures").__module__]
    wall, cpu = [], []
    for _ in range(runs):
        res = subprocess.run(
            [sys.executable, "-c", FRESH, *args],
            check=True,
            capture_output=True,
            text=True,
        )
        w, c = (float(v) for v in res.stdout.split())
        wall.append(w)
        cpu.append(c)
    return statistics.median(wall), statistics.median(cpu)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", nargs="?", type=Path, help="a saved run (default: run paper)")
    ap.add_argument("--runs", type=int, default=5, help="timed calls per row (median)")
    ap.add_argument("--dpi", type=float, default=150, help="dpi of the PNGs (the CLI's: 150)")
    args = ap.parse_args(argv)

    from anisocov import load_result

    with tempfile.TemporaryDirectory() as tmp:
        run_dir = args.run_dir
        if run_dir is None:
            run_dir = Path(tmp) / "paper"
            from anisocov.cli import main as cli

            if cli(["run", "paper", "--out", str(run_dir), "--no-figures", "--quiet"]) != 0:
                raise SystemExit("anisocov run paper failed")
        ds = load_result(run_dir).load()
        out = Path(tmp) / "figs"
        rows: list[tuple[str, tuple[float, float]]] = []
        for name in ("coverage_montage", "distances", "error", "trajectories", "priority"):
            if name == "priority" and "c_star" not in ds:
                continue
            call = functools.partial(
                figure_function(f"plot_{name}"), ds, out / f"{name}.png", dpi=args.dpi
            )
            rows.append((f"`plot_{name}`", median_wall(call, args.runs)))
        call = functools.partial(figure_function("save_figures"), ds, out, dpi=args.dpi)
        rows.append(("`save_figures`", median_wall(call, args.runs)))
        rows.append(
            (
                "`save_figures`, fresh process (imports included)",
                fresh_save_figures(run_dir, out, args.runs),
            )
        )

    import matplotlib

    print(
        f"Figures of `{ds.attrs.get('scenario_name', '?')}` "
        f"(t = {float(ds['snapshot_time'].values[-1]) if 'snapshot_time' in ds else 0:g} s, "
        f"{ds.sizes['snapshot'] if 'snapshot' in ds.sizes else 0} snapshots, "
        f"{ds.sizes['y']} x {ds.sizes['x']} cells), dpi {args.dpi:g}, median of {args.runs}; "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, matplotlib {matplotlib.__version__}\n"
    )
    print("| figure | wall [s] | CPU [s] |")
    print("|---|---:|---:|")
    for name, (wall, cpu) in rows:
        print(f"| {name} | {wall:.3f} | {cpu:.3f} |")


if __name__ == "__main__":
    main()
