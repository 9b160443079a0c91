"""Sec. VI reproduced across seeds: the acceptance table of docs/results.md.

Runs the built-in `paper` scenario for seeds 0..N-1 with the default (ascent) coverage law and
with the printed law of Eq. (19), and prints one Markdown table per variant plus the per-seed
rows. Usage:

    python benchmarks/paper_seeds.py                 # 20 seeds, both laws, with and without
                                                     # the supervisor, all cores
    python benchmarks/paper_seeds.py --seeds 5 --set coverage.memory=own
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from anisocov import load_scenario
from anisocov.sim.simulation import Simulation


def one_run(job: tuple[int, list[str]] | tuple[int, list[str], str]) -> dict[str, Any]:
    """The summary of one run: (seed, overrides) of `paper`, or (seed, overrides, scenario)."""
    seed, overrides, *name = job
    res = Simulation(load_scenario(name[0] if name else "paper", overrides), seed).run()
    return res.summary


def variants(overrides: list[str], printed: bool = True, local: bool = True) -> list[tuple]:
    """(name, overrides) of the variants: the default law, the printed law, each without the
    supervisor."""
    out = [("ascent law (default)", [*overrides])]
    if printed:
        out.append(("printed law of Eq. (19)", [*overrides, "coverage.law=printed"]))
    if local:
        off = "supervisor.enabled=false"
        out.append(("ascent law, local control only (no supervisor)", [*overrides, off]))
        if printed:
            out.append(
                ("printed law, local control only", [*overrides, off, "coverage.law=printed"])
            )
    return out


def run_variants(
    seeds: int, overrides: list[str], workers: int, printed: bool = True, local: bool = True
) -> list[tuple[str, list[dict[str, Any]]]]:
    """[(variant name, run summaries of seeds 0..seeds-1)], on `workers` processes."""
    with ProcessPoolExecutor(workers) as pool:
        return [
            (name, list(pool.map(one_run, [(s, ov) for s in range(seeds)])))
            for name, ov in variants(overrides, printed, local)
        ]


def first_time_at(summary: dict[str, Any], level: str) -> str:
    t = summary["time_to_fraction"][level]
    return "never" if t is None else f"{t:.1f}"


def table(name: str, rows: list[dict[str, Any]]) -> str:
    cov = [r["coverage_fraction"] for r in rows]
    at50 = [r["coverage_at"].get("50", float("nan")) for r in rows]
    err = [r["normalized_error"] for r in rows]
    dmin = [r["min_pair_distance"] for r in rows]
    below = sum(r["steps_below_safety_radius"] for r in rows)
    outside = sum(r["steps_outside_domain"] for r in rows)
    wall = [r["wall_time_s"] for r in rows]
    acts = [len(r["supervisor_activations"]) for r in rows]
    lines = [
        f"### {name} ({len(rows)} seeds)",
        "",
        "| quantity | median | min | max |",
        "|---|---|---|---|",
        f"| covered fraction at 600 s | {statistics.median(cov):.4f} | {min(cov):.4f} | "
        f"{max(cov):.4f} |",
        f"| covered fraction at 50 s | {statistics.median(at50):.3f} | {min(at50):.3f} | "
        f"{max(at50):.3f} |",
        f"| E/E(0) at 600 s | {statistics.median(err):.2e} | {min(err):.2e} | {max(err):.2e} |",
        f"| min pair distance [m] (r = 3) | {statistics.median(dmin):.2f} | {min(dmin):.2f} | "
        f"{max(dmin):.2f} |",
        f"| supervisor activations | {statistics.median(acts):g} | {min(acts)} | {max(acts)} |",
        f"| wall time per run [s] | {statistics.median(wall):.1f} | {min(wall):.1f} | "
        f"{max(wall):.1f} |",
        "",
        f"Steps with a pair below r, summed over seeds: {below}. "
        f"Steps with an agent outside D: {outside}.",
        "",
        "| seed | covered @50 s | @100 s | @200 s | @600 s | E/E0 @600 s | min d [m] | "
        "first t with >= 99% |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        c = r["coverage_at"]
        lines.append(
            f"| {r['seed']} | {c.get('50', 0):.3f} | {c.get('100', 0):.3f} | "
            f"{c.get('200', 0):.3f} | {r['coverage_fraction']:.4f} | "
            f"{r['normalized_error']:.2e} | {r['min_pair_distance']:.2f} | "
            f"{first_time_at(r, '0.99')} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--no-printed", action="store_true", help="skip the printed-law variant")
    ap.add_argument(
        "--no-local", action="store_true", help="skip the variants without the supervisor"
    )
    args = ap.parse_args()
    start = time.perf_counter()
    print(
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; {args.workers} worker processes; "
        f"overrides: {args.overrides or 'none'}\n"
    )
    for name, rows in run_variants(
        args.seeds, args.overrides, args.workers, not args.no_printed, not args.no_local
    ):
        print(table(name, rows))
        print()
    print(f"Total wall time: {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
