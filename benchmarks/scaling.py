"""Scaling of a step with the team size: ms per step against N = 10 ... 10,000 (issue 16 (e)).

The team keeps the density of case (e) (10,000 agents on a 1 km square: 100 m^2 per agent),
so the square's side is 10 sqrt(N) m, on 0.25 m cells, shared Q, the `paper` scenario
otherwise. Each N runs in a fresh process (its peak memory is its own) after a short warm-up
run that loads the compiled kernels; a step's time is the median over the measured steps
(the first step of the run is left out), and so is each part's. Where the time goes is
measured by wrapping, for the measured run only, the compiled kernels (`kernels.*`:
sampling, the banded deposit passes, the integrals (18), the E resync), the neighbour
searches (`neighbours.close_pairs`, `nearest_each`, `nearest_distance`: the grid or k-d tree
for N > 48, labelled "neighbour search") and the compiled guard
(`guard_kernel.*`, less the neighbour search it calls; the compiled moves of `step_kernel`,
which search their own pairs, count as the guard); the rest of the step is Python
(perception, the policy, the loop, the recorder). The wrappers time exclusive spans, so no
second is counted twice.

    python benchmarks/scaling.py                          # N = 10 ... 10,000, the figure
    python benchmarks/scaling.py --n 10 100 1000 --figure /tmp/s.png --json /tmp/s.json
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import platform
import resource
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

SIZES = [10, 30, 100, 300, 1000, 3000, 10000]
AREA_PER_AGENT = 100.0  # [m^2] 10,000 agents on a 1 km square
CELL = 0.25  # [m]
PARTS: dict[str, tuple[str, ...]] = {
    "sampling": (
        "sample_all", "sample_all_parallel", "sample_all_each", "sample_all_each_parallel",
        "sample_all_occluded", "sample_all_occluded_parallel", "sample_one",
    ),
    "banded deposit": (
        "deposit_banded", "gather_deposit_banded", "close_gather_deposit_banded", "deposit_all",
        "gather_shared",
    ),
    "integrals (18)": ("integrals_all", "integrals_all_parallel", "gather_integrals_parallel"),
    "E resync": ("error_and_covered",),
}  # fmt: skip
TREE = ("close_pairs", "nearest_each", "nearest_distance")
ORDER = [
    "neighbour search", "guard", "sampling", "banded deposit", "integrals (18)", "E resync",
    "Python",
]  # fmt: skip
COLOURS = ["#8c564b", "#9467bd", "#1f77b4", "#ff7f0e", "#2ca02c", "#7f7f7f", "#d62728"]


def overrides(n: int) -> list[str]:
    side = round(math.sqrt(n * AREA_PER_AGENT))
    return [
        f"agents.count={n}",
        f"domain.width={side}",
        f"domain.height={side}",
        f"domain.cell={CELL}",
        "coverage.memory=shared",
        "simulation.snapshot_times=[0]",
        "simulation.record_every=10",
    ]


def steps_for(n: int) -> int:
    return max(8, min(200, 4000 // n))


class _Timer:
    """Exclusive time per part: a wrapped call inside another is taken off its caller's."""

    def __init__(self) -> None:
        self.total: dict[str, float] = {}
        self.stack: list[list[float]] = []  # [start, time spent in nested wrapped calls]

    def wrap(self, part: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            self.stack.append([time.perf_counter(), 0.0])
            try:
                return fn(*args, **kwargs)
            finally:
                start, nested = self.stack.pop()
                span = time.perf_counter() - start
                self.total[part] = self.total.get(part, 0.0) + span - nested
                if self.stack:
                    self.stack[-1][1] += span

        return timed


def _instrument(timer: _Timer) -> None:
    """Replace the kernels, neighbour searches and guard functions by timed wrappers, in every
    loaded anisocov module that holds them."""
    from anisocov.kernels import coverage, engine, occlusion
    from anisocov.kernels import neighbours as grid_search
    from anisocov.kernels import safety as guard_kernel
    from anisocov.model import neighbours
    from anisocov.model import safety as model_safety

    originals: dict[int, tuple[str, Callable[..., Any]]] = {}
    for part, names in PARTS.items():
        for name in names:
            for kernels in (coverage, engine, occlusion, grid_search):
                fn = getattr(kernels, name, None)  # None: a kernel this version does not have
                if fn is not None:
                    originals[id(fn)] = (part, fn)
    for name in TREE:
        fn = getattr(neighbours, name)
        originals[id(fn)] = ("neighbour search", fn)
    for module in (guard_kernel, model_safety):
        for name in ("guard", "guard_tree", "guard_shapes", "safety_state"):
            fn = getattr(module, name, None)
            if fn is not None:
                originals[id(fn)] = ("guard", fn)
    # the compiled moves (issue 16, round three on): the guard with its own pair search and
    # the move's books in one call, counted as the guard; perception's compiled pair search
    for mod, part, names in (
        ("kernels.integrator", "guard", ("guarded_move", "tree_move", "tree_reach")),
        ("kernels.perception", "neighbour search", ("grid_pairs", "close_pairs_small")),
    ):
        module = sys.modules.get(f"anisocov.{mod}")
        for name in names:
            fn = getattr(module, name, None) if module is not None else None
            if fn is not None:
                originals[id(fn)] = (part, fn)
    wrapped = {key: timer.wrap(part, fn) for key, (part, fn) in originals.items()}
    for mod_name, mod in list(sys.modules.items()):
        if not mod_name.startswith("anisocov") or mod is None:
            continue
        for attr, value in list(vars(mod).items()):
            if id(value) in wrapped and originals[id(value)][1] is value:
                setattr(mod, attr, wrapped[id(value)])


def _child(n: int, queue: Any) -> None:
    from anisocov import load_scenario
    from anisocov.sim.simulation import Simulation

    steps = steps_for(n)
    dt = 0.05
    ov = overrides(n)
    Simulation(load_scenario("paper", [*ov, f"simulation.duration={2 * dt}"]), 0).run()
    t0 = time.perf_counter()
    sim = Simulation(load_scenario("paper", [*ov, f"simulation.duration={steps * dt}"]), 1)
    setup_s = time.perf_counter() - t0
    timer = _Timer()
    _instrument(timer)
    marks: list[float] = []
    parts_at: list[dict[str, float]] = []

    def tick(s: Simulation) -> None:
        marks.append(time.perf_counter())
        parts_at.append(dict(timer.total))

    sim.run(progress=tick, every=1)
    # marks[k] follows step k+1; the last mark is the final progress call after the loop
    per_step = [marks[k] - marks[k - 1] for k in range(1, steps)]
    each: dict[str, list[float]] = {p: [] for p in ORDER}
    for k in range(1, steps):  # per step, so a step stalled by another process is an outlier
        spent = {p: parts_at[k].get(p, 0.0) - parts_at[k - 1].get(p, 0.0) for p in ORDER[:-1]}
        spent["Python"] = max(0.0, per_step[k - 1] - sum(spent.values()))
        for p in ORDER:
            each[p].append(spent[p])
    parts = {p: statistics.median(v) for p, v in each.items()}
    queue.put(
        {
            "n": n,
            "side_m": float(ov[1].split("=")[1]),
            "cells": sim.setup.grid.nx * sim.setup.grid.ny,
            "steps": steps - 1,
            "ms_per_step": 1e3 * statistics.median(per_step),
            "ms_parts_sum": 1e3 * sum(parts.values()),
            "parts_ms": {p: 1e3 * v for p, v in parts.items()},
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "setup_s": setup_s,
            "threads": _threads(),
        }
    )


def _threads() -> int:
    """Threads of the compiled parallel kernels (NUMBA_NUM_THREADS; 1 without numba)."""
    try:
        import numba
    except ImportError:
        return 1
    return int(numba.get_num_threads())


def run_size(n: int) -> dict[str, Any]:
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(n, queue))
    proc.start()
    out = queue.get()
    proc.join()
    return dict(out)


def figure(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ns = np.array([r["n"] for r in rows], dtype=float)
    ms = np.array([r["ms_per_step"] for r in rows])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax.loglog(ns, ms, "o-", color="k", label="ms per step (median)")
    ref = ms[-1] * ns / ns[-1]
    ax.loglog(ns, ref, ":", color="0.5", label="proportional to N")
    for part, colour in zip(ORDER, COLOURS, strict=True):
        vals = np.array([r["parts_ms"].get(part, 0.0) for r in rows])
        if np.any(vals > 0):
            ax.loglog(ns, np.maximum(vals, 1e-3), ".--", color=colour, lw=0.8, label=part)
    ax.set_xlabel("agents N (100 m$^2$ each, 0.25 m cells, shared Q)")
    ax.set_ylabel("ms per step")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    bottom = np.zeros(len(rows))
    xs = np.arange(len(rows))
    for part, colour in zip(ORDER, COLOURS, strict=True):
        share = np.array([r["parts_ms"].get(part, 0.0) / r["ms_parts_sum"] for r in rows]) * 100
        bx.bar(xs, share, bottom=bottom, color=colour, label=part)
        bottom += share
    bx.set_xticks(xs, [f"{int(n):,}" for n in ns])
    bx.set_xlabel("agents N")
    bx.set_ylabel("share of a step [%]")
    bx.set_ylim(0, 100)
    bx.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    threads = rows[0].get("threads", 1)
    fig.suptitle(
        f"A step against the team size (benchmarks/scaling.py; {threads} thread(s), "
        f"{os.cpu_count()} cores)"
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", nargs="*", type=int, default=SIZES)
    ap.add_argument("--figure", type=Path, default=Path("docs/figures/scaling.png"))
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    print(
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; load average at start {os.getloadavg()[0]:.2f}; "
        f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'default')}\n"
    )
    head = " | ".join(ORDER)
    print(f"| N | side [m] | cells | ms per step | peak [MB] | {head} |")
    print("|" + "---|" * (5 + len(ORDER)))
    rows = []
    for n in args.n:
        r = run_size(n)
        rows.append(r)
        share = " | ".join(f"{r['parts_ms'].get(p, 0.0):.2f}" for p in ORDER)
        print(
            f"| {n:,} | {r['side_m']:.0f} | {r['cells']:,} | {r['ms_per_step']:.2f} | "
            f"{r['peak_mb']:.0f} | {share} |",
            flush=True,
        )
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))
    figure(rows, args.figure)
    print(f"\nparts: medians over the steps [ms]; figure: {args.figure}")


if __name__ == "__main__":
    main()
