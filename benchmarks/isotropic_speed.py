"""The isotropic baseline's speed: its disc sampled by the NumPy reference or by the compiled
twin (`kernels.sensing_disc`, issue 26), with and without occlusion, paired with another
checkout (e.g. the commit before, where the disc always ran on NumPy).

Each variant runs in its own subprocess (its own PYTHONPATH): one short warm-up run (numba's
compilation and cache loading), then `--repeats` timed runs of `policy.name=isotropic` for
`--duration` seconds of simulated time; variants are interleaved repeat by repeat, and the
table gives the median wall time per step.

    python benchmarks/isotropic_speed.py --old /work/wt-core2/src
    python benchmarks/isotropic_speed.py --old OLD_SRC --duration 60 --repeats 5
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
from pathlib import Path

CHILD = """
import json, sys, time
from anisocov import load_scenario
from anisocov.sim.simulation import Simulation
name, kernel, duration = sys.argv[1], sys.argv[2], float(sys.argv[3])
ov = ["policy.name=isotropic", f"simulation.kernel={kernel}"]
Simulation(load_scenario(name, ov + ["simulation.duration=1"])).run()
sim = Simulation(load_scenario(name, ov + [f"simulation.duration={duration}"]))
t0 = time.perf_counter()
res = sim.run()
wall = time.perf_counter() - t0
print(json.dumps({"wall": wall, "steps": res.summary["steps"], "engine": sim.engine.name,
                  "covered": res.summary["coverage_fraction"]}))
"""


def run_child(src: str, scenario: str, kernel: str, duration: float) -> dict:
    env = dict(os.environ, PYTHONPATH=src, MPLBACKEND="Agg")
    out = subprocess.run(
        [sys.executable, "-c", CHILD, scenario, kernel, str(duration)],
        env=env, check=True, capture_output=True, text=True,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", help="src/ of the checkout to pair with (optional)")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenarios", nargs="+", default=["paper", "obstacles"])
    args = ap.parse_args(argv)
    here = str(Path(__file__).resolve().parents[1] / "src")
    variants = [("this tree, kernel=numpy", here, "numpy"), ("this tree, auto", here, "auto")]
    if args.old:
        variants.insert(0, ("old checkout, auto", args.old, "auto"))
    print(f"command: python benchmarks/isotropic_speed.py {' '.join(sys.argv[1:])}".rstrip())
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; {args.duration:g} s simulated, median of "
          f"{args.repeats} interleaved repeats\n")  # fmt: skip
    print("| scenario | variant | engine | ms / step | x first | covered at end |")
    print("|---|---|---|---:|---:|---:|")
    for scn in args.scenarios:
        times: dict[str, list[float]] = {v[0]: [] for v in variants}
        info: dict[str, dict] = {}
        for _ in range(args.repeats):
            for label, src, kernel in variants:
                r = run_child(src, scn, kernel, args.duration)
                times[label].append(1e3 * r["wall"] / max(1, r["steps"]))
                info[label] = r
        base = statistics.median(times[variants[0][0]])
        for label, _src, _k in variants:
            ms = statistics.median(times[label])
            print(f"| {scn} | {label} | {info[label]['engine']} | {ms:.3f} | "
                  f"{ms / base:.2f} | {info[label]['covered']:.4f} |", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
