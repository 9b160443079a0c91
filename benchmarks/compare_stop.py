"""Wall time of `anisocov compare` before and after runs stop at 99 % covered (issue 26, item 4):
the same command with two source trees, one after the other on the same machine, and the
median T(f) of each policy from both, which must agree (a stopped run is the full run up to its
stop).

    python benchmarks/compare_stop.py --before /work/wt-core2/src --after src --seeds 4

Each side is `python -m anisocov.cli compare SCENARIO --seeds N --no-figures --quiet --out
OUT/<side>` with PYTHONPATH=<tree>; `--full-duration` is not given (the old code has no such
option: its runs go to the duration). Prints one table (wall seconds, runs' simulated seconds,
the T(99 %) medians) and the machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path


def _run(tree: Path, out: Path, scenario: str, seeds: int, extra: list[str]) -> float:
    env = {**os.environ, "PYTHONPATH": str(tree.resolve()), "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-m", "anisocov.cli", "compare", scenario, "--seeds", str(seeds),
           "--no-figures", "--quiet", "--out", str(out), *extra]  # fmt: skip
    start = time.perf_counter()
    subprocess.run(cmd, env=env, check=False)
    return time.perf_counter() - start


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, required=True, help="source tree of the old code")
    ap.add_argument("--after", type=Path, default=Path("src"), help="source tree of the new code")
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--out", type=Path, default=Path("out/compare-stop"))
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args()
    import pandas as pd

    extra = [x for o in args.overrides for x in ("--set", o)]
    rows = []
    for side, tree in (("before", args.before), ("after", args.after)):
        out = args.out / side
        shutil.rmtree(out, ignore_errors=True)
        wall = _run(tree, out, args.scenario, args.seeds, extra)
        table = pd.read_parquet(out / "compare.parquet").set_index("policy")
        runs = pd.read_parquet(out / "compare_runs.parquet")
        rows.append((side, wall, float(runs["t_final"].sum()), table))
    print(f"machine: {platform.node()}, {os.cpu_count()} CPUs, {platform.processor() or '?'}")
    print(f"command: anisocov compare {args.scenario} --seeds {args.seeds} --no-figures "
          f"{' '.join(extra)}")  # fmt: skip
    print("\n| side | wall [s] | simulated [s], all runs |")
    print("|---|---:|---:|")
    for side, wall, sim, _ in rows:
        print(f"| {side} | {wall:.1f} | {sim:.0f} |")
    before, after = rows[0][3], rows[1][3]
    print("\n| policy | T(90 %) median before / after [s] | T(99 %) median before / after [s] |")
    print("|---|---:|---:|")
    for pol in before.index:
        med = [(before.loc[pol, f"time_to_{f}_median"], after.loc[pol, f"time_to_{f}_median"])
               for f in ("0.9", "0.99")]  # fmt: skip
        cells = [f"{a:.2f} / {b:.2f}" for a, b in med]
        print(f"| {pol} | {cells[0]} | {cells[1]} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
