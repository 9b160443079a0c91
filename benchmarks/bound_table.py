"""The coverage-time bound against the paper's law: the tables of docs/bound.md.

    python benchmarks/bound_table.py [--seeds 20] [--scenarios paper,crowded,obstacles]
                                     [--duration 200] [--certify]

For each scenario: the bound's ingredients (int S, the deposit-rate bound, cells of D) and
T_lb at 50 / 90 / 99 %, then the default policy over seeds 0..S-1: the median time T(f) to each
fraction, the median efficiency eta(f) = T_lb(f) / T(f), and the largest eta of any run (> 1
would mean a run beat the bound). --certify also runs the branch-and-bound proof that the
deposit-rate bound of the paper's sector on its 0.1 m grid is >= the sup over all poses.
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
from anisocov.study.bound import (
    DEFAULT_POSES,
    bound_for,
    footprint_mass,
    sampled_masses,
)
from anisocov.study.bound_certificate import certify_sector_rate

FRACTIONS = (0.5, 0.9, 0.99)


def first_time(t: np.ndarray, f: np.ndarray, level: float) -> float:
    """First recorded time with covered fraction >= level, inf when never (eta is then 0)."""
    hit = np.flatnonzero(f >= level)
    return float(t[hit[0]]) if hit.size else math.inf


def refine(starts: int = 10) -> None:
    """Nelder-Mead on M(offset, heading) from the best of 3000 random poses: how far the
    sampled max of deposit_rate is below a local sup (the margin must cover the gap)."""
    from scipy import optimize

    from anisocov.model.coverage import Grid, sample_footprint
    from anisocov.model.sensing import Footprint

    fp, h = Footprint(6.0, math.pi / 6), 0.1
    g = Grid.rectangle(14.0, 14.0, h)

    def mass(p: np.ndarray) -> float:
        q = [7.0 + p[0] % h, 7.0 + p[1] % h, p[2]]
        return float(sample_footprint(g, q, fp).s.sum()) * h * h

    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(0, h, (3000, 2)), rng.uniform(0, math.pi / 2, 3000)])
    vals = np.array([mass(p) for p in pts])
    best = vals.max()
    for i in np.argsort(vals)[-starts:]:
        simplex = pts[i] + np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.003]])
        r = optimize.minimize(
            lambda p: -mass(p),
            pts[i],
            method="Nelder-Mead",
            options={"xatol": 1e-6, "fatol": 1e-9, "initial_simplex": simplex},
        )
        best = max(best, -float(r.fun))
    s = sampled_masses(g, fp, DEFAULT_POSES, 0)
    print(
        f"\nmax of 3000 random poses {vals.max():.6f}, after Nelder-Mead from the best "
        f"{starts}: {best:.6f} ({best / vals.max() - 1:+.4%}); the Halton set's max "
        f"{s.mass_max:.6f}, min {s.mass_min:.6f}, std {s.mass_std:.6f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="0: no runs (e.g. --seeds 0 --certify)")
    ap.add_argument("--scenarios", default="paper,crowded,obstacles")
    ap.add_argument("--duration", type=float, default=200.0)
    ap.add_argument("--certify", action="store_true")
    ap.add_argument("--refine", action="store_true", help="local search from the best samples")
    args = ap.parse_args()
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    print(
        f"<!-- benchmarks/bound_table.py --seeds {args.seeds} --duration {args.duration:g}, "
        f"commit {commit}, {platform.machine()} -->\n"
    )
    print(
        "| scenario | N | cells of D | int S [m²/s] | sampled max / mean of the grid's "
        "mass [m²/s] | rate [m²/s] | T_lb one cell (B2) [s] | T_lb 50 / 90 / 99 % [s] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    names = args.scenarios.split(",")
    for name in names:
        su = build_setup(load_scenario(name))
        b = bound_for(su)
        s = sampled_masses(su.grid, su.footprint, DEFAULT_POSES, 0)
        tl = " / ".join(f"{b.t_lb(f):.2f}" for f in FRACTIONS)
        print(
            f"| {name} (seed 0) | {b.n_agents} | {b.n_cells} | {footprint_mass(su.footprint):.4f} "
            f"| {s.mass_max:.4f} / {s.mass_mean:.4f} | {b.rate:.4f} | {b.t_lb(1 / b.n_cells):.3f} "
            f"| {tl} |"
        )
    if args.seeds > 0:
        print(
            "\n| scenario | runs | median T(f) 50 / 90 / 99 % [s] | median η(f) 50 / 90 / 99 % | "
            "max η of any record | never reached 99 % |"
        )
        print("|---|---|---|---|---|---|")
    for name in names if args.seeds > 0 else []:
        scn = load_scenario(name, [f"simulation.duration={args.duration:g}"])
        times, etas, never = [], [], 0
        worst = (0.0, 0.0, 0.0, -1)  # (eta, f, t, seed) of the largest eta of any record
        for seed in range(args.seeds):
            b = bound_for(build_setup(scn, seed))
            ds = Simulation(scn, seed).run().dataset
            t, f = ds["time"].values, ds["covered_fraction"].values
            pos = f > 0
            eta = b.efficiency(f[pos], t[pos])
            k = int(np.argmax(eta))
            worst = max(worst, (float(eta[k]), float(f[pos][k]), float(t[pos][k]), seed))
            tf = [first_time(t, f, lv) for lv in FRACTIONS]
            never += int(math.isinf(tf[-1]))
            times.append(tf)
            etas.append([b.efficiency(lv, x) for lv, x in zip(FRACTIONS, tf, strict=True)])
        med_t = np.median(np.array(times), axis=0)
        med_e = np.median(np.array(etas), axis=0)
        print(
            f"| {name} | {args.seeds} | {' / '.join(f'{x:.1f}' for x in med_t)} | "
            f"{' / '.join(f'{x:.3f}' for x in med_e)} | "
            f"{worst[0]:.3f} (f = {worst[1]:.4f} at {worst[2]:.2f} s, seed {worst[3]}) | {never} |"
        )
    if args.refine:
        refine()
    if args.certify:
        su = build_setup(load_scenario("paper"))
        b = bound_for(su)
        t0 = time.perf_counter()
        cert = certify_sector_rate(su.grid.cell, su.footprint, b.rate, max_boxes=2_000_000)
        print(
            f"\ncertificate for the paper's sector, cell {su.grid.cell}: sup M <= {b.rate:.6f} "
            f"proven = {cert.proven} ({cert.boxes} boxes, {time.perf_counter() - t0:.0f} s)"
        )


if __name__ == "__main__":
    main()
