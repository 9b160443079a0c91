"""The lawnmower's swath derivation with numbers (docs/baselines/lawnmower.md).

Prints L(y) = int S(xi, y) dxi of Eq. (3) for the paper's sensor (R = 6, alpha = pi/6,
C* = 1), the area-rate optimum (w*, v*), the plan of a 3.75 x 15 m strip (the paper's square
cut for 4 agents), and the dose that the simulator's discrete deposit (`sample_footprint`,
midpoint rule in space, trapezoid in time, apex disc left out) gives a column of cells during
one straight pass, against the continuous L(y) / v. Run: python benchmarks/lawnmower_swath.py

With --runs N it also runs the policy on the built-in scenarios for seeds 0 .. N-1 and prints
the covered fraction over time and the times to 50/90/99 % (the tables of the page).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from anisocov.config.loading import load_scenario
from anisocov.model.coverage import Grid, sample_footprint
from anisocov.model.sensing import Footprint
from anisocov.policies.boustrophedon import line_dose, optimal_swath, plan_swath
from anisocov.sim.simulation import Simulation


def discrete_dose(fp: Footprint, v: float, dt: float, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """(offsets (M,), dose (M,)) of the cells in the column x = 10.05 of a 20 x 8 m grid
    swept by an agent at y = 4 heading +x at speed v, trapezoid in time with step dt."""
    g = Grid.rectangle(20.0, 8.0, cell)
    col = round((10.05 - cell / 2) / cell)
    q = np.zeros(g.ny * g.nx)
    x0, x1 = 10.05 - fp.radius - 0.5, 10.6
    n = math.ceil((x1 - x0) / (v * dt))
    prev = None
    for k in range(n + 1):
        smp = sample_footprint(g, np.array([x0 + k * v * dt, 4.0, 0.0]), fp)
        cur = np.zeros_like(q)
        cur[smp.flat] = smp.s
        if prev is not None:
            q += 0.5 * dt * (prev + cur)
        prev = cur
    rows = np.arange(g.ny)
    return g.ys - 4.0, q.reshape(g.ny, g.nx)[rows, col]


TIMES = (10, 20, 30, 40, 50, 60, 80, 100, 150, 200, 300)


def runs(seeds: int) -> None:
    """Covered fraction over time and T(50/90/99 %) per scenario and seed (300 s runs)."""
    print(
        "\n| scenario | seed | " + " | ".join(f"{t} s" for t in TIMES) + " | T50 | T90 | T99 |"
        " guard-braked steps | max u |"
    )
    print("|---" * (len(TIMES) + 7) + "|")
    for name in ("paper", "crowded", "obstacles", "frozen", "paper-timeline"):
        scn = load_scenario(name, ["policy.name=lawnmower", "simulation.duration=300"])
        for seed in range(seeds):
            ds = Simulation(scn, seed=seed).run()
            t = ds.dataset["time"].values
            cf = ds.dataset["covered_fraction"].values
            at = [f"{cf[np.searchsorted(t, x - 1e-9)]:.3f}" for x in TIMES]
            hit = [t[np.argmax(cf >= f)] if (cf >= f).any() else math.nan for f in (0.5, 0.9, 0.99)]
            s = ds.summary
            umax = float(np.abs(ds.dataset["u"].values).max())
            print(
                f"| {name} | {seed} | "
                + " | ".join(at)
                + " | "
                + " | ".join(f"{h:.1f}" for h in hit)
                + f" | {s['steps_guard_braked']} | {umax:.2f} |"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=0, help="also run seeds 0 .. N-1")
    args = ap.parse_args()
    fp = Footprint(6.0, math.pi / 6)
    c_star = 1.0
    ys = np.array([0.0, 0.25, 0.5, 0.75, 0.9375, 1.0, 1.04, 1.25, 1.5, 2.0, 2.5, 2.9])
    print("L(y) = int S(xi, y) dxi  [paper's sensor]")
    for y, lv in zip(ys, line_dose(ys, fp), strict=True):
        print(f"  y = {y:6.4f} m   L = {lv:.4f}")
    for margin in (0.0, 0.05):
        w, v = optimal_swath(fp, c_star, margin)
        print(f"margin {margin:.2f}: w* = {w:.4f} m, v* = {v:.4f} m/s, v* w* = {v * w:.4f} m^2/s")
    w, v = optimal_swath(fp, c_star, 0.05, max_speed=0.5)
    print(f"max_speed 0.5: w = {w:.4f} m at v = {v:.4f} m/s")
    plan = plan_swath(3.75, 15.0, fp, c_star, 0.05, 0.3, None, 2.0)
    print(f"paper strip 3.75 x 15 m: {plan}")
    ints = float(2 * np.trapezoid(line_dose(np.linspace(0, 3, 3001), fp), dx=0.001))
    print(
        f"int S dp = {ints:.4f} m^2/s per agent (the bound's rate) vs one pass's v w = "
        f"{plan.speed * plan.spacing:.4f}: a pass uses {plan.speed * plan.spacing / ints:.1%}"
    )
    v = plan.speed
    off, dose = discrete_dose(fp, v, 0.05, 0.1)
    cont = line_dose(off, fp) / v
    keep = np.abs(off) <= 0.5 * plan.spacing + 1e-9
    rel = (dose[keep] - cont[keep]) / cont[keep]
    print(
        f"discrete deposit vs L(y)/v in the swath |y| <= {0.5 * plan.spacing}: relative "
        f"difference {rel.min():+.2e} .. {rel.max():+.2e} (the 5 % margin covers it)"
    )
    if args.runs:
        runs(args.runs)


if __name__ == "__main__":
    main()
