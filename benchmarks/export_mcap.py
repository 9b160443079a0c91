"""How long `anisocov export DIR --format mcap` takes and how large its file is (issue 28;
docs/export.md): median wall and CPU time of N calls of `view.mcap_export.write_mcap` on saved
runs (the dataset already loaded: reading result.nc is timed apart), with the file's size and
message count. Prints a Markdown table.

    python benchmarks/export_mcap.py                     # runs `anisocov run paper` (600 s) once
    python benchmarks/export_mcap.py RUN_DIR [RUN_DIR ...] --runs 5

e.g. on the runs of `benchmarks/identical_datasets.py write DIR` (DIR/paper, DIR/team100, ...).
The export is new (issue 28): there is no before to pair it with. Target: the paper run's
export (12 001 instants, 4 agents) within 5 s of CPU on the project's 2-core machine, a few
times its figures (`save_figures`, about 1 s; benchmarks/figure_timing.py), so that exporting
is never the slow step after a run. Wall and CPU time are both medians: on a shared machine
the CPU time is the steadier of the two.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_CPU_S = 5.0
"""The paper run's export, CPU seconds (the module docstring says why)."""


def paper_run(where: Path) -> Path:
    """A saved 600 s paper run (the built-in scenario as it is), made once."""
    out = where / "paper"
    cmd = [sys.executable, "-m", "anisocov.cli", "run", "paper", "--no-figures", "--quiet"]
    subprocess.run([*cmd, "--out", str(out)], check=True)
    return out


def time_one(run: Path, repeats: int, scratch: Path) -> dict[str, object]:
    """Medians of `repeats` exports of the run in `run` (one untimed call first: imports)."""
    from anisocov.sim.result import load_result
    from anisocov.view.mcap_export import write_mcap

    t0 = time.perf_counter()
    ds = load_result(run)
    load_s = time.perf_counter() - t0
    target = scratch / f"{run.name}.mcap"
    done = write_mcap(ds, target)
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        done = write_mcap(ds, target)
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return {
        "run": run.name,
        "instants": int(ds.sizes["time"]),
        "agents": int(ds.sizes["agent"]),
        "cells": int(ds.sizes["x"] * ds.sizes["y"]),
        "snapshots": int(ds.sizes["snapshot"]),
        "load_s": load_s,
        "wall_s": statistics.median(walls),
        "cpu_s": statistics.median(cpus),
        "mb": done.size / 1e6,
        "messages": sum(done.messages.values()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="*", type=Path, help="run directories (default: a paper run)")
    ap.add_argument("--runs", dest="repeats", type=int, default=3, help="timed calls per run")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp)
        runs = args.runs or [paper_run(scratch)]
        rows = [time_one(r, args.repeats, scratch) for r in runs]
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"machine: {platform.node()}, {os.cpu_count()} CPUs, {platform.python_version()}, "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")  # fmt: skip
    print(f"command: python benchmarks/export_mcap.py {' '.join(map(str, args.runs))} "
          f"--runs {args.repeats}; medians of {args.repeats}\n")  # fmt: skip
    print("| run | instants | agents | cells | snapshots | load result.nc [s] | export wall [s] "
          "| export CPU [s] | target CPU [s] | file [MB] | messages |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        target = f"{TARGET_CPU_S:.0f}" if r["run"] == "paper" else "-"
        print(f"| {r['run']} | {r['instants']} | {r['agents']} | {r['cells']} | {r['snapshots']} "
              f"| {r['load_s']:.2f} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | {target} "
              f"| {r['mb']:.1f} | {r['messages']} |")  # fmt: skip


if __name__ == "__main__":
    main()
