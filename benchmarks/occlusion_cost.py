"""What occlusion costs (issue 13's target: a step of `obstacles` with occlusion <= 1.5x one
without). Prints a table of medians for docs/occlusion.md.

  whole step: `obstacles` run for --duration s, wall time per step, occlusion off / on (w = 0.2)
              / on hard (w = 0); the variants are interleaved, --repeats times each;
  sampling:   the footprint sampling alone (`Engine.sample`, the part occlusion changes), on
              the poses of one run, for the same variants, and for 100 agents in a 100 m square
              with 60 circles and 20 square polygons (polygon rings exercise the segment tests).

    python benchmarks/occlusion_cost.py                 # 120 s runs, 5 repeats
    python benchmarks/occlusion_cost.py --duration 30 --repeats 3
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

import numpy as np

VARIANTS = {
    "off": ["occlusion.enabled=false"],
    "on, w = 0.2": [],
    "on, w = 0 (hard)": ["occlusion.softness=0"],
}


def whole_step(duration: float, repeats: int) -> dict[str, float]:
    from anisocov import load_scenario
    from anisocov.sim.simulation import Simulation

    for ov in VARIANTS.values():  # compile every kernel first
        Simulation(load_scenario("obstacles", [*ov, "simulation.duration=0.5"])).run()
    times: dict[str, list[float]] = {k: [] for k in VARIANTS}
    for _ in range(repeats):
        for name, ov in VARIANTS.items():
            sim = Simulation(load_scenario("obstacles", [*ov, f"simulation.duration={duration}"]))
            t0 = time.perf_counter()
            sim.run()
            times[name].append((time.perf_counter() - t0) / sim.n_steps * 1e3)
    return {k: statistics.median(v) for k, v in times.items()}


def _poses(n: int, side: float, rng: np.random.Generator) -> np.ndarray:
    return np.column_stack(
        [rng.uniform(1, side - 1, n), rng.uniform(1, side - 1, n), rng.uniform(-np.pi, np.pi, n)]
    )


def sampling(repeats: int) -> list[tuple[str, str, float]]:
    from anisocov import load_scenario
    from anisocov.model.coverage import Grid
    from anisocov.model.occlusion import Occluders, Occlusion
    from anisocov.model.sensing import Footprint
    from anisocov.sim.engine import NumbaEngine
    from anisocov.world.setup import build_setup

    rows = []
    rng = np.random.default_rng(0)
    su = build_setup(load_scenario("obstacles"))
    fp = su.footprint
    cases = []
    poses4 = [_poses(4, 15.0, rng) for _ in range(400)]
    circ = su.obstacles
    cases.append(("obstacles (4 agents, 5 circles)", su.grid, circ, [], poses4))
    big = np.column_stack([rng.uniform(5, 95, 60), rng.uniform(5, 95, 60), np.full(60, 1.0)])
    squares = []
    for _ in range(20):
        cx, cy = rng.uniform(5, 95, 2)
        squares.append(np.array([[cx, cy], [cx + 2, cy], [cx + 2, cy + 1], [cx, cy + 1]]))
    grid100 = Grid.rectangle(100.0, 100.0, 0.1, big)
    poses100 = [_poses(100, 100.0, rng) for _ in range(40)]
    cases.append(("100 agents, 60 circles + 20 squares", grid100, big, squares, poses100))
    for label, grid, circles, rings, poses in cases:
        n = poses[0].shape[0]
        for name, w in (("off", None), ("on, w = 0.2", 0.2), ("on, w = 0 (hard)", 0.0)):
            occ = None if w is None else Occlusion(Occluders.build(circles, rings), w)
            sector = Footprint(fp.radius, fp.half_angle)
            eng = NumbaEngine(grid, sector, n, 1.0, False, occlusion=occ)
            eng.sample(poses[0])  # compile
            per = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                for p in poses:
                    eng.sample(p)
                per.append((time.perf_counter() - t0) / len(poses) * 1e3)
            rows.append((label, name, statistics.median(per)))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")  # fmt: skip
    print(f"command: python benchmarks/occlusion_cost.py {' '.join(sys.argv[1:])}".rstrip())
    step = whole_step(args.duration, args.repeats)
    print(f"\nwhole step, `obstacles`, {args.duration:g} s, median of {args.repeats}")
    print("| variant | ms / step | x off |\n|---|---:|---:|")
    for name, ms in step.items():
        print(f"| {name} | {ms:.3f} | {ms / step['off']:.2f} |")
    rows = sampling(args.repeats)
    print(f"\nfootprint sampling alone (Engine.sample, numba), median of {args.repeats}")
    print("| case | variant | ms / call | x off |\n|---|---|---:|---:|")
    base = {label: ms for label, name, ms in rows if name == "off"}
    for label, name, ms in rows:
        print(f"| {label} | {name} | {ms:.3f} | {ms / base[label]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
