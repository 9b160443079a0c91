"""Safety under crowding and faults: the acceptance table of docs/safety.md.

For each built-in scenario (paper, crowded, obstacles, frozen, mixed, and the polygonal
warehouse and campus of docs/shapes.md) and each setting (the defaults; the paper's literal
discrete-time law: no guard, v = 0 inside r, no sub-steps; the defaults plus the optional
proximity ring), runs seeds 0..N-1 and prints one Markdown table:

    python benchmarks/safety_table.py                  # 200 seeds (long: hours on 2 cores)
    python benchmarks/safety_table.py --seeds 20 --workers 2
    python benchmarks/safety_table.py --scenarios obstacles --settings defaults literal \
        --runs-out runs.jsonl       # some rows only, keeping every run's summary
    python benchmarks/safety_table.py --scenarios warehouse campus --settings defaults --seeds 50
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from anisocov import load_scenario
from anisocov.sim.simulation import Simulation

SCENARIOS = ("paper", "crowded", "obstacles", "frozen", "mixed", "warehouse", "campus")
SETTINGS: dict[str, list[str]] = {
    "defaults": [],
    "literal": [
        "safety.guard=false",
        "avoidance.inside_safety=printed",
        "avoidance.max_substep=1000",
    ],
    "defaults + ring 4 m": ["safety.ring_radius=4.0"],
}


def one_run(job: tuple[str, str, int]) -> dict[str, Any]:
    scenario, setting, seed = job
    try:
        s = Simulation(load_scenario(scenario, SETTINGS[setting]), seed).run().summary
    except Exception as err:  # a failed run is reported, not hidden
        return {"scenario": scenario, "setting": setting, "seed": seed, "error": repr(err)}
    s.update(scenario=scenario, setting=setting)
    return s


def _med(xs: list[float]) -> float:
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    return statistics.median(xs) if xs else math.nan


def row(scenario: str, setting: str, rows: list[dict[str, Any]]) -> str:
    ok = [r for r in rows if "error" not in r]
    failed = len(rows) - len(ok)
    below = sum(r["steps_below_safety_radius"] for r in ok)
    inside = sum(r["steps_inside_obstacle_clearance"] for r in ok)
    outside = sum(r["steps_outside_domain"] for r in ok)
    dmin = min((r["min_pair_distance"] for r in ok if r["min_pair_distance"] is not None),
               default=math.nan)  # fmt: skip
    gaps = [r["min_obstacle_clearance"] for r in ok if r["min_obstacle_clearance"] is not None]
    gmin = f"{min(gaps):.2f}" if gaps else "–"
    cov = _med([r["coverage_fraction"] for r in ok])
    t99 = [r["time_to_fraction"]["0.99"] for r in ok]
    never = sum(t is None for t in t99)
    t99_med = _med([t for t in t99 if t is not None])
    blind = _med([r["steps_blind_closing"] for r in ok])
    brake = _med([r["steps_guard_braked"] for r in ok])
    wall = _med([r["wall_time_s"] for r in ok])
    return (
        f"| {scenario} | {setting} | {len(ok)}{f' ({failed} failed)' if failed else ''} | "
        f"{below} | {inside} | {outside} | {dmin:.2f} | {gmin} | {cov:.4f} | "
        f"{t99_med:.0f}{f' ({never} never)' if never else ''} | {blind:.0f} | {brake:.0f} | "
        f"{wall:.1f} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    ap.add_argument("--settings", nargs="*", default=list(SETTINGS))
    ap.add_argument("--runs-out", help="also append every run's summary to this JSON-lines file")
    args = ap.parse_args()
    start = time.perf_counter()
    commit = subprocess.run(
        ["git", "-C", os.path.dirname(os.path.abspath(__file__)), "rev-parse", "--short", "HEAD"],
        capture_output=True, text=True, check=False,
    ).stdout.strip() or "unknown"  # fmt: skip
    print(
        f"Commit {commit}; machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; {args.workers} worker processes; seeds 0..{args.seeds - 1}"
        "\n"
    )
    print(
        "| scenario | settings | runs | steps pair < r | steps in obstacle clearance | "
        "steps outside D | min pair distance [m] | min obstacle gap [m] | median covered at end "
        "| median t to 99% [s] | median blind-closing steps | median guard-brake steps | "
        "median wall [s] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    with ProcessPoolExecutor(args.workers) as pool:
        for scenario in args.scenarios:
            for setting in args.settings:
                jobs = [(scenario, setting, s) for s in range(args.seeds)]
                rows = list(pool.map(one_run, jobs, chunksize=4))
                print(row(scenario, setting, rows), flush=True)
                if args.runs_out:
                    with open(args.runs_out, "a", encoding="utf-8") as f:
                        f.writelines(json.dumps(r, default=str) + "\n" for r in rows)
    print(f"\nTotal wall time: {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
