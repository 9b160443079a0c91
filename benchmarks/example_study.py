"""The example study of docs/sweeps.md: paper scenario x 50 seeds x k_u x coverage memory.

Runs examples/study_ku_memory.toml (300 runs of the full 600 s scenario) on a local Dask cluster
with one worker per CPU, draws its report, copies the three figures to docs/img/study_*.png and
prints the wall time and the report's table. The sweep is resumable: run the same command again
after an interruption and only the missing runs are done (the wall time printed is then that of
the remainder). Usage:

    python benchmarks/example_study.py                       # all CPUs, out/study_ku_memory
    python benchmarks/example_study.py --workers 2 --no-docs
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import time
from pathlib import Path

from anisocov.study.sweep import run_sweep, sweep_report
from anisocov.study.sweep_report import REPORT_DIR

ROOT = Path(__file__).resolve().parent.parent
FIGURES = ("covered_fraction_bands", "time_to_90_99", "min_distance")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", type=Path, default=ROOT / "examples" / "study_ku_memory.toml")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "study_ku_memory")
    ap.add_argument("--workers", type=int, default=None, help="default: one per CPU")
    ap.add_argument("--no-docs", action="store_true", help="do not copy figures to docs/img")
    args = ap.parse_args()

    t0 = time.perf_counter()
    done = run_sweep(args.sweep, args.out, workers=args.workers, progress=True)
    t_sweep = time.perf_counter() - t0
    paths = sweep_report(args.out)
    t_all = time.perf_counter() - t0

    if not args.no_docs:
        img = ROOT / "docs" / "img"
        img.mkdir(parents=True, exist_ok=True)
        for name in FIGURES:
            shutil.copyfile(args.out / REPORT_DIR / f"{name}.png", img / f"study_{name}.png")
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    ok = len(done.table) - done.failed
    print(
        f"{done.total} runs: {ok} ok, {done.failed} failed; {done.executed} run now, "
        f"{done.reused} found done in {args.out}"
    )
    if done.reused:
        print("  (resumed: the wall time below covers only the runs done now)")
    print(
        f"wall time: sweep {t_sweep:.0f} s ({t_sweep / 60:.1f} min), report "
        f"{t_all - t_sweep:.1f} s; {done.scheduler}; {cpus} CPUs, {platform.processor() or '?'}"
        f", Python {platform.python_version()}"
    )
    if done.executed:
        walls = done.table["wall_time_s"].dropna()
        print(
            f"per run: median {walls.median():.1f} s, min {walls.min():.1f} s, max "
            f"{walls.max():.1f} s; throughput {done.executed / t_sweep * 60:.1f} runs/min"
        )
    print()
    print((args.out / REPORT_DIR / "report.md").read_text(encoding="utf-8"))
    for p in paths:
        print(f"wrote {p}")


if __name__ == "__main__":
    main()
