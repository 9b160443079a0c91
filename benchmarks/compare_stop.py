"""Wall time of `anisocov compare` with two source trees, paired (issue 26, items 4 and 5): the
same command with the old tree and the new, alternated --repeats times on the same machine,
the median wall time of each side, its projection to the full compare (--project seeds) beside
the target, and the median T(f) of each policy from both sides, which must agree (a stopped
run is the full run up to its stop; a pure speed change leaves every run as it was).

    python benchmarks/compare_stop.py --before /work/wt-core2/src --after src --seeds 4
    python benchmarks/compare_stop.py --before /work/main/src --scenario obstacles --seeds 4 \\
        --repeats 2 --target 300

Each side is `python -m anisocov.cli compare SCENARIO --seeds N --no-figures --quiet --out
OUT/<side>-<repeat>` with PYTHONPATH=<tree>; `--full-duration` is not given (the old code of
item 4 has no such option: its runs go to the duration). The projection is the median wall
time times --project / --seeds: the runs of a compare are independent and the seeds alike, so
its wall time grows with the number of runs (the start-up of the workers, a few seconds, is
counted --project / --seeds times: the projection errs high), and the CPU time of the command
and its workers (user + system, `RUSAGE_CHILDREN`) divided by the workers, which a loaded
machine inflates far less than the wall time. Prints the tables, the machine,
the command and the load (`os.getloadavg`) before and after: the machine is shared, so only
the paired figures compare.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path


def _run(tree: Path, out: Path, scenario: str, seeds: int, extra: list[str]) -> tuple[float, float]:
    """(wall [s], CPU [s]) of one compare: the CPU time (user + system) of the command and of
    every process it waited for (its workers), from `resource.getrusage(RUSAGE_CHILDREN)`."""
    env = {**os.environ, "PYTHONPATH": str(tree.resolve()), "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-m", "anisocov.cli", "compare", scenario, "--seeds", str(seeds),
           "--no-figures", "--quiet", "--out", str(out), *extra]  # fmt: skip
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(cmd, env=env, check=False)
    wall = time.perf_counter() - start
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def _load() -> str:
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, required=True, help="source tree of the old code")
    ap.add_argument("--after", type=Path, default=Path("src"), help="source tree of the new code")
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=1, help="before/after pairs, alternated")
    ap.add_argument(
        "--project", type=int, default=20, help="seeds of the full compare to project to"
    )
    ap.add_argument("--target", type=float, help="target wall time of the full compare [s]")
    ap.add_argument("--workers", type=int, help="as `anisocov compare --workers`")
    ap.add_argument("--out", type=Path, default=Path("out/compare-stop"))
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args()
    if args.seeds < 1 or args.repeats < 1 or args.project < 1:
        ap.error("--seeds, --repeats and --project must be at least 1")
    import pandas as pd

    extra = [x for o in args.overrides for x in ("--set", o)]
    if args.workers is not None:
        extra += ["--workers", str(args.workers)]
    nan = math.nan
    load_before = _load()
    walls: dict[str, list[float]] = {"before": [], "after": []}
    cpus: dict[str, list[float]] = {"before": [], "after": []}
    cpu: dict[str, list[float]] = {"before": [], "after": []}
    sims: dict[str, float] = {}
    tables = {}
    run_rows = {}
    for r in range(args.repeats):
        for side, tree in (("before", args.before), ("after", args.after)):
            out = args.out / f"{side}-{r}"
            shutil.rmtree(out, ignore_errors=True)
            wall, cpu_s = _run(tree, out, args.scenario, args.seeds, extra)
            walls[side].append(wall)
            cpus[side].append(cpu_s)
            tables[side] = pd.read_parquet(out / "compare.parquet").set_index("policy")
            runs = pd.read_parquet(out / "compare_runs.parquet")
            run_rows[side] = runs
            cpu[side].append(float(runs["wall_time_s"].sum()) if "wall_time_s" in runs else nan)
            sims[side] = float(runs["t_final"].sum())
    print(f"machine: {platform.node()}, {os.cpu_count()} CPUs, {platform.processor() or '?'}; "
          f"load average (1, 5, 15 min) before {load_before}, after {_load()}")  # fmt: skip
    print(f"command: anisocov compare {args.scenario} --seeds {args.seeds} --no-figures "
          f"{' '.join(extra)}; {args.repeats} before/after pair(s), alternated")  # fmt: skip
    scale = args.project / args.seeds
    target = f"{args.target:.0f}" if args.target is not None else "-"
    workers = args.workers or os.cpu_count() or 1
    print(f"\n| side | wall [s], median (each) | CPU [s], median (each) | runs' wall_time_s "
          f"sum [s] | simulated [s] | projected to {args.project} seeds: wall, CPU / "
          f"{workers} workers [s] | target [s] |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|---:|")
    for side in ("before", "after"):
        med, cmed = statistics.median(walls[side]), statistics.median(cpus[side])
        each = ", ".join(f"{w:.1f}" for w in walls[side])
        ceach = ", ".join(f"{c:.1f}" for c in cpus[side])
        print(f"| {side} | {med:.1f} ({each}) | {cmed:.1f} ({ceach}) | "
              f"{statistics.median(cpu[side]):.1f} | {sims[side]:.0f} | {med * scale:.0f}, "
              f"{cmed * scale / workers:.0f} | {target} |")  # fmt: skip
    for name, d in (("wall", walls), ("CPU", cpus)):
        ratio = statistics.median(d["before"]) / statistics.median(d["after"])
        print(f"before / after, {name}: {ratio:.2f}x")
    print(
        "(CPU / workers is the wall time of an idle machine whose workers are never idle; "
        "on a shared machine the wall time is not the code's)"
    )
    before, after = tables["before"], tables["after"]
    print("\n| policy | T(90 %) median before / after [s] | T(99 %) median before / after [s] |")
    print("|---|---:|---:|")
    same = True
    for pol in before.index:
        med = [(before.loc[pol, f"time_to_{f}_median"], after.loc[pol, f"time_to_{f}_median"])
               for f in ("0.9", "0.99")]  # fmt: skip
        same &= all(a == b or (a != a and b != b) for a, b in med)  # NaN: never, on both
        cells = [f"{a:.2f} / {b:.2f}" for a, b in med]
        print(f"| {pol} | {cells[0]} | {cells[1]} |")
    print(f"\nT(f) medians equal on both sides: {'yes' if same else 'NO'}")
    # every run's row, but for its wall time: a pure speed change leaves them all as they were
    key = ["policy.name", "seed"]
    rb, ra = (run_rows[s].sort_values(key).reset_index(drop=True) for s in ("before", "after"))
    cols = [c for c in rb.columns if c in ra.columns and c != "wall_time_s"]
    diff = [c for c in cols if not rb[c].equals(ra[c])]
    print(f"runs' rows equal (every column of compare_runs.parquet but wall_time_s, "
          f"{len(rb)} runs): {'yes' if not diff else 'NO: ' + ', '.join(diff)}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
