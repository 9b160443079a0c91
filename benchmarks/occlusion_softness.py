"""How the visibility kernel's width w changes coverage (docs/occlusion.md): the `obstacles`
scenario for several seeds with occlusion off, hard (w = 0) and w = 0.05, 0.2, 0.5 m; the table
gives, per variant, the median over seeds of the time to 90 % and 99 % of D covered
(summary `time_to_fraction`; 'never' counts as the duration) and of the covered fraction at
the end.

    python benchmarks/occlusion_softness.py                  # seeds 0-2, 600 s
    python benchmarks/occlusion_softness.py --seeds 0 1 2 3 4 --duration 300
"""

from __future__ import annotations

import argparse
import statistics
import sys

VARIANTS = {
    "off": ["occlusion.enabled=false"],
    "w = 0 (hard)": ["occlusion.softness=0"],
    "w = 0.05": ["occlusion.softness=0.05"],
    "w = 0.2 (default)": ["occlusion.softness=0.2"],
    "w = 0.5": ["occlusion.softness=0.5"],
}


def main(argv: list[str] | None = None) -> int:
    from anisocov import load_scenario
    from anisocov.sim.simulation import Simulation

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--duration", type=float, default=600.0)
    args = ap.parse_args(argv)
    print(f"command: python benchmarks/occlusion_softness.py {' '.join(sys.argv[1:])}".rstrip())
    print(f"`obstacles`, {args.duration:g} s, seeds {args.seeds}; medians over seeds\n")
    print("| variant | t(90 %) [s] | t(99 %) [s] | covered at end |\n|---|---:|---:|---:|")
    for name, ov in VARIANTS.items():
        t90, t99, end = [], [], []
        for seed in args.seeds:
            scn = load_scenario("obstacles", [*ov, f"simulation.duration={args.duration}"])
            s = Simulation(scn, seed).run().summary
            ttf = s["time_to_fraction"]
            t90.append(ttf.get("0.9") or args.duration)
            t99.append(ttf.get("0.99") or args.duration)
            end.append(s["coverage_fraction"])
        print(f"| {name} | {statistics.median(t90):.1f} | {statistics.median(t99):.1f} | "
              f"{statistics.median(end):.4f} |", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
