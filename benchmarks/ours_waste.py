"""Where the deposit of `ours` goes until 99 % of D is covered (issue 26, item 7's question:
what limits it).

Runs seeds 0..N-1 of a scenario under compare's common limits (`ours_tuning.one_run`'s
overrides), ends each run at 99 % covered and splits the team's deposit N int S t_99
(`study.bound.footprint_mass`: what the sectors deposit per second, everywhere, in the
continuum) into: useful (sum over D of min(Q, C*) a), above C* (sum over D of (Q - C*)+ a) and
outside D or hidden (the rest: over the walls, inside obstacles, behind occluders). It also
counts the agent-seconds spent turning on the spot (u = 0 applied). One Markdown table:

    python benchmarks/ours_waste.py --scenario paper --seeds 5
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import sys

import numpy as np

from anisocov import load_scenario
from anisocov.sim.simulation import Simulation
from anisocov.study.bound import footprint_mass
from anisocov.study.compare import TRANSIT, common_limits


class _Reached(Exception):
    """Raised from the progress hook at 99 % covered."""


def one(scenario: str, seed: int, extra: list[str]) -> dict[str, float]:
    """t_99 and the split of the deposit of one run (fractions of N int S t_99)."""
    lim = common_limits(load_scenario(scenario))
    over = [
        "policy.name=ours",
        f"policy.max_speed={lim.max_speed!r}",
        f"policy.max_turn_rate={lim.max_turn_rate!r}",
        f'supervisor.transit="{TRANSIT}"',
        f"supervisor.transit_speed={lim.max_speed!r}",
        *extra,
    ]
    sim = Simulation(load_scenario(scenario, over), seed)
    spins = [0]

    def hook(s: Simulation) -> None:
        spins[0] += int(np.sum(np.abs(s.u) < 1e-9))
        if s.covered_fraction >= 0.99:
            raise _Reached

    with contextlib.suppress(_Reached):
        sim.advance(progress=hook, every=1)
    su = sim.setup
    t = sim.step_index * sim.dt
    total = su.initial_poses.shape[0] * footprint_mass(su.footprint) * t
    q = np.asarray(sim.q_total).reshape(su.grid.ny, su.grid.nx)[su.grid.in_domain]
    c = su.c_star_field
    c_d = np.asarray(c).reshape(su.grid.ny, su.grid.nx)[su.grid.in_domain] if np.ndim(c) else c
    a = su.grid.cell_area
    useful = float(np.minimum(q, c_d).sum()) * a
    above = float(np.maximum(q - c_d, 0.0).sum()) * a
    return {
        "t99": t,
        "useful": useful / total,
        "above": above / total,
        "outside": 1.0 - (useful + above) / total,
        "spin": spins[0] * sim.dt / (su.initial_poses.shape[0] * t),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    print(f"command: python benchmarks/ours_waste.py {' '.join(argv or sys.argv[1:])}")
    print(f"machine: {platform.node()}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}")
    rows = [one(args.scenario, s, args.overrides) for s in range(args.seeds)]
    print("| seed | T99 [s] | useful | above C* | outside D / hidden | time turning on the spot |")
    print("|---|---|---|---|---|---|")
    for s, r in enumerate(rows):
        print(f"| {s} | {r['t99']:.1f} | {r['useful']:.1%} | {r['above']:.1%} | "
              f"{r['outside']:.1%} | {r['spin']:.1%} |")  # fmt: skip
    med = {k: float(np.median([r[k] for r in rows])) for k in rows[0]}
    print(f"| median | {med['t99']:.1f} | {med['useful']:.1%} | {med['above']:.1%} | "
          f"{med['outside']:.1%} | {med['spin']:.1%} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
