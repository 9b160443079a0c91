"""The grid's a_i1 against the continuous bound |u_cov| <= 3 k_u C*^2 int |dS/ds| (docs/errata.md).

    python benchmarks/apex_bound.py [--poses 400]

For each cell size: (1) apexes 1e-2 ... 1e-6 m from a cell centre, the largest k_u |a_i1| over
three coverage fields (none, smooth, ramp); (2) random poses, the discrete L1 norm
sum |dS/ds| cell^2 (what an adversarial coverage field could make of a_i1 / (3 C*^2)), whose
continuum value is ~1.995. Both engines give the same numbers; the NumPy one is used here.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from anisocov.model.coverage import Grid, footprint_integrals, sample_footprint
from anisocov.model.sensing import Footprint

FP = Footprint(6.0, math.pi / 6)
K_U, C_STAR, L1_CONT = 0.535, 1.0, 1.995


def fields(x: np.ndarray, y: np.ndarray) -> list[np.ndarray]:
    return [np.zeros_like(x), 0.5 + 0.3 * np.sin(0.4 * x + 0.2) * np.cos(0.3 * y), 0.08 * x]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=400)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    print(f"continuous bound 3 k_u C*^2 int|dS/ds| = {3 * K_U * C_STAR**2 * L1_CONT:.3f}")
    print("| cell [m] | eps [m] | max k_u abs(a_i1) near the apex | discrete L1 max (median) |")
    print("|---|---|---|---|")
    for cell in (0.2, 0.1, 0.05):
        g = Grid.rectangle(30.0, 30.0, cell)
        l1 = []
        for _ in range(args.poses):
            x, y = rng.uniform(10, 20, 2)
            th = rng.uniform(-math.pi, math.pi)
            smp = sample_footprint(g, np.array([x, y, th]), FP)
            along = smp.grad[:, 0] * math.cos(th) + smp.grad[:, 1] * math.sin(th)
            l1.append(float(np.abs(along).sum()) * g.cell_area)
        for eps in (1e-2, 1e-4, 1e-6):
            worst = 0.0
            for _ in range(args.poses // 8):
                cx, cy = rng.integers(int(10 / cell), int(20 / cell), 2)
                b = rng.uniform(-math.pi, math.pi)
                th = b + rng.uniform(-0.9, 0.9) * FP.half_angle
                x, y = (cx + 0.5) * cell - eps * math.cos(b), (cy + 0.5) * cell - eps * math.sin(b)
                smp = sample_footprint(g, np.array([x, y, th]), FP)
                px, py = (smp.cols + 0.5) * cell, (smp.rows + 0.5) * cell
                for q in fields(px, py):
                    a1 = footprint_integrals(q, smp, th, C_STAR, g.cell_area)[1]
                    worst = max(worst, K_U * abs(a1))
            print(
                f"| {cell} | {eps:g} | {worst:.3f} | {max(l1):.3f} ({float(np.median(l1)):.3f}) |"
            )


if __name__ == "__main__":
    main()
