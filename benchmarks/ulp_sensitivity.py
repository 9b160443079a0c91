"""How much does one ulp move a run? The per-seed sensitivity quoted in docs/results.md.

    python benchmarks/ulp_sensitivity.py [--seeds 20] [--scenario paper]

For each seed, the run as drawn and the same run with agent 0's initial x moved by one ulp
(numpy.nextafter), everything else (the random stream included) untouched. It prints, per
seed and as medians, how far the covered fraction at 50 s and 600 s, the time to 99 % and the
supervisor's activations moved. A seed's numbers are exact on one machine and build; an ulp
is what a different compiler, libm or summation order can change, so the spread here says
which documented figures are statistics (to be read across seeds) and which are exact.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from anisocov import load_scenario
from anisocov.sim.simulation import Simulation


def one(job: tuple[str, int, bool]) -> dict[str, Any]:
    scenario, seed, nudge = job
    sim = Simulation(load_scenario(scenario), seed)
    if nudge:
        sim.poses[0, 0] = np.nextafter(sim.poses[0, 0], np.inf)
    return sim.run().summary


def changes(res: list[dict[str, Any]], seeds: int) -> dict[str, Any]:
    """What one ulp moved, from `res` = [run, run + 1 ulp] per seed: per-seed |change| of the
    covered fraction at 50 s (d50) and 600 s (d600), of the time to 99 % where both reach it
    (dt99), and how many seeds kept the same activation times (same)."""
    d50, d600, dt99, same = [], [], [], 0
    for s in range(seeds):
        a, b = res[2 * s], res[2 * s + 1]
        t_a, t_b = a["time_to_fraction"]["0.99"], b["time_to_fraction"]["0.99"]
        same += a["supervisor_activations"] == b["supervisor_activations"]
        d50.append(abs(a["coverage_at"]["50"] - b["coverage_at"]["50"]))
        d600.append(abs(a["coverage_fraction"] - b["coverage_fraction"]))
        if t_a is not None and t_b is not None:
            dt99.append(abs(t_a - t_b))
    return {"d50": d50, "d600": d600, "dt99": dt99, "same": same}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    jobs = [(args.scenario, s, nudge) for s in range(args.seeds) for nudge in (False, True)]
    with ProcessPoolExecutor(args.workers) as pool:
        res = list(pool.map(one, jobs))
    print(
        f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"numpy {np.__version__}; scenario {args.scenario}, agent 0's x + 1 ulp\n"
    )
    print("| seed | covered @50 s | + 1 ulp | covered @600 s | + 1 ulp | t99 [s] | + 1 ulp | "
          "activations equal |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for s in range(args.seeds):
        a, b = res[2 * s], res[2 * s + 1]
        t_a, t_b = a["time_to_fraction"]["0.99"], b["time_to_fraction"]["0.99"]
        eq = a["supervisor_activations"] == b["supervisor_activations"]
        print(
            f"| {s} | {a['coverage_at']['50']:.4f} | {b['coverage_at']['50']:.4f} | "
            f"{a['coverage_fraction']:.4f} | {b['coverage_fraction']:.4f} | {t_a} | {t_b} | "
            f"{'yes' if eq else 'no'} |"
        )
    ch = changes(res, args.seeds)
    d50, d600, dt99, same = ch["d50"], ch["d600"], ch["dt99"], ch["same"]
    print(
        f"\nMedian |change| from one ulp: covered @50 s {statistics.median(d50):.4f} "
        f"(max {max(d50):.4f}); covered @600 s {statistics.median(d600):.4f}; "
        f"t99 {statistics.median(dt99) if dt99 else float('nan'):.1f} s "
        f"(max {max(dt99) if dt99 else float('nan'):.1f} s); "
        f"activation times unchanged in {same} of {args.seeds} seeds"
    )


if __name__ == "__main__":
    main()
