"""How much of what a camera sees the smooth visibility kernel vis_w would credit it with
(docs/occlusion.md): the deposit is the hard truth (a seen cell receives S), the law's model
is S vis_w; their gap is the penumbra on the lit side of each shadow edge.

Two measurements, per width w: (1) one agent (the paper's sector, R = 6 m, alpha = pi/6) at
the origin, heading 0, with one circle of radius 1 m on its axis at distance d, the lost
share 1 - sum S vis_w / sum S over the seen cells; (2) the same share summed over `--poses`
seeded random poses in the `obstacles` world (seed 0), counting only the poses whose sector
holds a shadow (some seen cell has vis_w < 1).

    python benchmarks/occlusion_penumbra.py                  # 400 poses
    python benchmarks/occlusion_penumbra.py --poses 2000
"""

from __future__ import annotations

import argparse
import platform
import sys

import numpy as np


def lost_share(grid, pose, fp, occluders, w) -> tuple[float, float]:
    """(sum S over the seen cells, sum S vis_w over them) at one pose."""
    from anisocov.model.coverage import sample_footprint
    from anisocov.model.occlusion import Occlusion

    occ = Occlusion(occluders, w)
    hard = sample_footprint(grid, pose, fp, occ)
    soft = sample_footprint(grid, pose, fp, occ, smoothed=True)
    return float(hard.s.sum()), float(soft.s.sum())


def main(argv: list[str] | None = None) -> int:
    from anisocov import load_scenario
    from anisocov.model.coverage import Grid
    from anisocov.model.occlusion import Occluders
    from anisocov.world.setup import build_setup

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=400)
    ap.add_argument("--widths", type=float, nargs="+", default=[0.01, 0.05, 0.1, 0.2, 0.5])
    args = ap.parse_args(argv)
    print(f"command: python benchmarks/occlusion_penumbra.py {' '.join(sys.argv[1:])}".rstrip())
    print(f"machine: {platform.machine()}, Python {platform.python_version()}\n")
    su = build_setup(load_scenario("obstacles"), 0)
    fp, cell = su.footprint, su.grid.cell
    print(f"(1) one circle of radius 1 m on the axis of a sector R = {fp.radius:g} m, "
          f"alpha = {fp.half_angle:.4f}, grid cell {cell:g} m: share of the seen deposit "
          "the model vis_w leaves out\n")  # fmt: skip
    dists = (2.0, 3.0, 4.0)
    print("| w [m] | " + " | ".join(f"d = {d:g} m" for d in dists) + " |")
    print("|---:|" + "---:|" * len(dists))
    for w in args.widths:
        row = []
        for d in dists:
            c = [[10.0 + d, 10.0, 1.0]]
            grid = Grid.rectangle(25.0, 20.0, cell, c)
            seen, model = lost_share(grid, np.array([10.0, 10.0, 0.0]), fp, Occluders.build(c), w)
            row.append(f"{100 * (1 - model / seen):.2f} %")
        print(f"| {w:g} | " + " | ".join(row) + " |")
    rng = np.random.default_rng(0)
    g = su.grid
    occl = su.occlusion.occluders if su.occlusion is not None else Occluders.build()
    poses = []
    while len(poses) < args.poses:
        x, y = rng.uniform(0, g.nx * g.cell), rng.uniform(0, g.ny * g.cell)
        r, c = int(y / g.cell), int(x / g.cell)
        if g.in_domain[r, c]:
            poses.append(np.array([x, y, rng.uniform(-np.pi, np.pi)]))
    print(f"\n(2) `obstacles` seed 0 ({occl.circles.shape[0]} circles), {args.poses} seeded "
          "random poses in D: the seen deposit the model leaves out, over the poses whose "
          "sector holds a penumbra\n")  # fmt: skip
    print("| w [m] | poses with a penumbra | share left out | worst pose |")
    print("|---:|---:|---:|---:|")
    for w in args.widths:
        tot_s = tot_m = 0.0
        worst, hit = 0.0, 0
        for q in poses:
            s, m = lost_share(g, q, fp, occl, w)
            if s > 0 and m < s * (1 - 1e-12):
                hit += 1
                tot_s += s
                tot_m += m
                worst = max(worst, 1 - m / s)
        share = 100 * (1 - tot_m / tot_s) if tot_s else 0.0
        print(f"| {w:g} | {hit} | {share:.2f} % | {100 * worst:.1f} % |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
