"""Cost of one `control.agent_control` call, compiled and reference, on a run's own calls.

Records the calls a run makes (by default case (b) of benchmarks/performance.py: 100 agents in
a 100 m square, 20 s), then times `agent_control` (the compiled path, `avoidance_kernel`) and
`agent_control_reference` (the NumPy one) on those same calls, in alternating rounds, and
checks that both give the same numbers. Prints microseconds per call (the median over rounds
of each round's mean) and the distribution of neighbours and modes.

    python benchmarks/agent_control_speed.py
    python benchmarks/agent_control_speed.py --scenario crowded --set simulation.duration=20
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main() -> None:
    from performance import CASES

    from anisocov import load_scenario
    from anisocov.model import control
    from anisocov.policies import paper
    from anisocov.sim.simulation import Simulation

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--set", action="append", default=None, help="overrides (default: case b)")
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args()
    overrides = CASES["b"][1] if args.set is None else args.set

    calls: list[tuple[Any, ...]] = []
    real = paper.agent_control

    def recording(*a: Any) -> tuple[float, float, int]:
        calls.append(a)
        return real(*a)

    paper.agent_control = recording  # type: ignore[assignment]
    Simulation(load_scenario(args.scenario, overrides), 0).run()
    paper.agent_control = real  # type: ignore[assignment]
    if not calls:
        raise SystemExit("the run made no agent_control call")

    fast, ref = control.agent_control, control.agent_control_reference
    modes = Counter()
    for a in calls:
        out = fast(*a)
        if out != ref(*a):
            raise SystemExit(f"compiled and reference differ: {out} != {ref(*a)}")
        modes[out[2]] += 1
    rounds: dict[str, list[float]] = {"compiled": [], "reference": []}
    for _ in range(args.rounds):
        for name, f in (("compiled", fast), ("reference", ref)):
            start = time.perf_counter()
            for a in calls:
                f(*a)
            rounds[name].append(1e6 * (time.perf_counter() - start) / len(calls))
    ks = Counter(len(a[2]) for a in calls)
    print(f"{args.scenario} {' '.join(overrides)}")
    print(f"{len(calls)} calls; neighbours {dict(sorted(ks.items()))}; modes "
          f"{ {control.MODE_NAMES[m]: n for m, n in sorted(modes.items())} }")  # fmt: skip
    for name, t in rounds.items():
        print(f"{name:>9}: {statistics.median(t):7.1f} us per call (min {min(t):.1f})")


if __name__ == "__main__":
    main()
