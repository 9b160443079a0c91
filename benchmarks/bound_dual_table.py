"""The weighted bound (B4) against the uniform one (B2) and against runs: docs/bound.md, issue 26.

    python benchmarks/bound_dual_table.py [--scenarios paper,crowded,obstacles] [--seeds 3]
                                          [--duration 150] [--boxes 16000]

For each scenario (its seed 0): the uniform bound T_lb (B2) at 50 / 90 / 99 %, the LP's lattice
estimate of the best ring-weighted bound (not a bound), the certified rho and the best pose
found, (B4) and max(B2, B4), and the seconds the LP and the proof took. Then the default policy
over seeds 0..S-1 (each with its own set-up's bounds): median T(f), median eta against (B2) and
against max(B2, B4), and the largest eta of any record against max(B2, B4) (> 1 would be a run
beating the bound).
"""

from __future__ import annotations

import argparse
import math
import platform
import subprocess
import time

import numpy as np

from anisocov import load_scenario
from anisocov.sim.simulation import Simulation, build_setup
from anisocov.study.bound import bound_for
from anisocov.study.bound_dual import cached_dual_weights

FRACTIONS = (0.5, 0.9, 0.99)


def first_time(t: np.ndarray, f: np.ndarray, level: float) -> float:
    hit = np.flatnonzero(f >= level)
    return float(t[hit[0]]) if hit.size else math.inf


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="paper,crowded,obstacles")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--duration", type=float, default=150.0)
    ap.add_argument("--boxes", type=int, default=16000)
    args = ap.parse_args()
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    print(f"commit {commit}; {platform.machine()} {platform.processor() or ''}; command:")
    print(
        f"python benchmarks/bound_dual_table.py --scenarios {args.scenarios} "
        f"--seeds {args.seeds} --duration {args.duration:g} --boxes {args.boxes}\n"
    )
    head = (
        "| scenario | N | T_lb (B2) 50 / 90 / 99 % [s] | LP estimate 99 % [s] "
        "| rho proven / best pose | B4 50 / 90 / 99 % [s] | max(B2, B4) 99 % [s] | time [s] |"
    )
    rows, runs = [head, "|---|---|---|---|---|---|---|---|"], []
    for name in args.scenarios.split(","):
        scn = load_scenario(name, [f"simulation.duration={args.duration}"])
        su = build_setup(scn)
        t0 = time.perf_counter()
        b = bound_for(su, dual=True, dual_boxes=args.boxes)
        took = time.perf_counter() - t0
        cmap = getattr(su, "c_star_map", None)
        cs = np.asarray(cmap, dtype=float) if cmap is not None else b.c_star
        w = cached_dual_weights(su.grid, su.footprint, c_star=cs, max_boxes=args.boxes)
        c = w.certificate
        lp = w.lp_time / b.n_agents
        rows.append(
            f"| {name} | {b.n_agents} | "
            + " / ".join(f"{b.t_lb(f):.2f}" for f in FRACTIONS)
            + f" | {lp:.2f} | {c.rho:.4f} / {c.attained:.4f} ({c.boxes} boxes) | "
            + " / ".join(f"{b.t_lb_weighted(f):.2f}" for f in FRACTIONS)
            + f" | {b.t_lb_dual(0.99):.2f} | {took:.0f} |"
        )
        for seed in range(args.seeds):
            sb = (
                b
                if seed == 0
                else bound_for(build_setup(scn, seed), dual=True, dual_boxes=args.boxes)
            )
            ds = Simulation(scn, seed=seed).run().dataset
            t, f = ds["time"].values, ds["covered_fraction"].values
            times = [first_time(t, f, lv) for lv in FRACTIONS]
            eta = [
                0.0 if math.isinf(x) else sb.t_lb(lv) / x
                for lv, x in zip(FRACTIONS, times, strict=True)
            ]
            eta_d = [
                0.0 if math.isinf(x) else sb.t_lb_dual(lv) / x
                for lv, x in zip(FRACTIONS, times, strict=True)
            ]
            pos = f > 0
            worst = float(np.max(sb.t_lb_dual(f[pos]) / t[pos])) if pos.any() else 0.0
            runs.append((name, times, eta, eta_d, worst))
    print("\n".join(rows))
    print(
        "\n| scenario | runs | median T 50 / 90 / 99 % [s] | median η vs B2 50 / 90 / 99 % "
        "| median η vs max(B2, B4) 50 / 90 / 99 % | max η vs max(B2, B4) of any record |"
    )
    print("|---|---|---|---|---|---|")
    for name in args.scenarios.split(","):
        sub = [r for r in runs if r[0] == name]
        med = [float(np.median([r[1][k] for r in sub])) for k in range(3)]
        e1 = [float(np.median([r[2][k] for r in sub])) for k in range(3)]
        e2 = [float(np.median([r[3][k] for r in sub])) for k in range(3)]
        print(
            f"| {name} | {len(sub)} | "
            + " / ".join("never" if math.isinf(x) else f"{x:.1f}" for x in med)
            + " | "
            + " / ".join(f"{x:.3f}" for x in e1)
            + " | "
            + " / ".join(f"{x:.3f}" for x in e2)
            + f" | {max(r[4] for r in sub):.3f} |"
        )


if __name__ == "__main__":
    main()
