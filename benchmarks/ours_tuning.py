"""The `ours` policy against the others under the common limits of `anisocov compare`.

For each scenario and policy, runs seeds 0..N-1 with `policy.max_speed` and
`policy.max_turn_rate` set to `anisocov.study.compare.common_limits` (the defaults every policy of a
compare obeys) and, as compare does, the supervisor's waypoints sent by simulated transit at
the speed limit (`supervisor.transit`, `supervisor.transit_speed`). It prints one Markdown
table: median [IQR] of the time to 50/90/99 % covered, the covered fraction at 50 s, the least
pair distance, and eta(99 %) = T_lb(0.99) / median T99 with T_lb from `anisocov.study.bound`. A run
that never reaches f counts as +inf (so a median can be "never"). docs/baselines/ours.md shows
its output.

    python benchmarks/ours_tuning.py --seeds 10
    python benchmarks/ours_tuning.py --scenarios paper --policies ours \\
        --variant horizon=1.0 --variant horizon=2.5 --seeds 10      # a tuning sweep
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from anisocov import load_scenario
from anisocov.sim.simulation import Simulation
from anisocov.study.bound import bound_for
from anisocov.study.compare import TRANSIT, common_limits
from anisocov.world.setup import build_setup

FRACTIONS = ("0.5", "0.9", "0.99")


def one_run(args: tuple[str, str, list[str], int, float, bool]) -> dict[str, float]:
    """Time to each fraction (inf: never), f(50 s), min pair distance and wall time of one run
    (stop: end it at 99 % covered, `_stepped`)."""
    scenario, policy, options, seed, duration, stop = args
    base = load_scenario(scenario)
    lim = common_limits(base)
    over = [
        f"policy.name={policy}",
        f"policy.max_speed={lim.max_speed!r}",
        f"policy.max_turn_rate={lim.max_turn_rate!r}",
        # as compare: the supervisor's waypoints (paper) are simulated transits at the limit
        f'supervisor.transit="{TRANSIT}"',
        f"supervisor.transit_speed={lim.max_speed!r}",
        f"simulation.duration={duration}",
        *options,
    ]
    t0 = time.perf_counter()
    if stop:
        return _stepped(Simulation(load_scenario(scenario, over), seed), t0)
    res = Simulation(load_scenario(scenario, over), seed).run()
    wall = time.perf_counter() - t0
    sm = res.summary
    out = {f: (sm["time_to_fraction"].get(f) or math.inf) for f in FRACTIONS}
    out["f50"] = float(sm["coverage_at"]["50"])
    out["dmin"] = float(sm["min_pair_distance"])
    out["wall"] = wall
    return out


class _Reached(Exception):
    """Raised from the progress hook to end a run at 99 % covered."""


def _stepped(sim: Simulation, t0: float) -> dict[str, float]:
    """--stop: watch a run step by step (`Simulation.advance`'s progress hook) and end it at 99 %
    covered (the times are the same; f(50 s) is the fraction at 50 s or at the stop, min d
    the least pair distance at the steps)."""
    out: dict[str, float] = {f: math.inf for f in FRACTIONS}
    seen = {"dmin": math.inf, "f50": math.nan, "f": 0.0}

    def hook(s: Simulation) -> None:
        t, f = s.step_index * s.dt, s.covered_fraction
        p = s.poses[:, :2]
        d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
        seen["dmin"] = min(seen["dmin"], float(d[np.triu_indices(len(p), 1)].min()))
        seen["f"] = f
        for key in FRACTIONS:
            if f >= float(key) and math.isinf(out[key]):
                out[key] = t
        if abs(t - 50.0) < 0.5 * s.dt:
            seen["f50"] = f
        if f >= 0.99:
            raise _Reached

    with contextlib.suppress(_Reached):
        sim.advance(progress=hook, every=1)
    out["f50"] = seen["f"] if math.isnan(seen["f50"]) else seen["f50"]
    out["dmin"] = seen["dmin"]
    out["wall"] = time.perf_counter() - t0
    return out


def _fmt(values: list[float], digits: int = 1) -> str:
    arr = np.array(values, dtype=float)
    q1, med, q3 = np.quantile(arr, [0.25, 0.5, 0.75], method="inverted_cdf")
    if not math.isfinite(med):
        return "never"

    def f(x: float) -> str:
        return f"{x:.{digits}f}" if math.isfinite(x) else "∞"

    return f"{f(med)} [{f(q1)}, {f(q3)}]"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="paper,crowded,obstacles")
    ap.add_argument("--policies", default="ours,paper,lawnmower,cvt,isotropic,random")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--duration", type=float, default=200.0, help="simulated seconds per run")
    ap.add_argument(
        "--variant",
        action="append",
        default=[],
        help="ours option(s) k=v[,k=v] for an extra row 'ours[k=v]' (repeatable)",
    )
    ap.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help='an override for every run, e.g. coverage.memory="own" (repeatable)',
    )
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--stop", action="store_true", help="end each run at 99 %% covered")
    args = ap.parse_args(argv)
    print(f"command: python benchmarks/ours_tuning.py {' '.join(argv or sys.argv[1:])}")
    print(f"machine: {platform.node()}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}")
    rows: list[tuple[str, str, list[str]]] = []
    for scn in args.scenarios.split(","):
        for pol in args.policies.split(","):
            rows.append((scn, pol, list(args.overrides)))
        for var in args.variant:
            opts = [f"policy.ours.{kv}" for kv in var.split(",")]
            rows.append((scn, f"ours[{var}]", [*args.overrides, *opts]))
    tasks = []
    for scn, label, opts in rows:
        pol = "ours" if label.startswith("ours[") else label
        tasks += [(scn, pol, opts, s, args.duration, args.stop) for s in range(args.seeds)]
    with ProcessPoolExecutor(args.jobs) as ex:
        results = list(ex.map(one_run, tasks))
    print(
        "| scenario | policy | T50 [s] | T90 [s] | T99 [s] | f(50 s) | min d [m] | "
        "η(99 %) | reached 99 % | wall/run [s] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    k = 0
    for scn, label, _ in rows:
        res = results[k : k + args.seeds]
        k += args.seeds
        t_lb = bound_for(build_setup(load_scenario(scn))).t_lb(0.99)
        med99 = float(np.quantile([r["0.99"] for r in res], 0.5, method="inverted_cdf"))
        eta = f"{t_lb / med99:.2f}" if math.isfinite(med99) else "0"
        print(
            f"| {scn} (T_lb99 = {t_lb:.1f} s) | {label} | "
            + " | ".join(_fmt([r[f] for r in res]) for f in FRACTIONS)
            + f" | {_fmt([r['f50'] for r in res], 3)} | {min(r['dmin'] for r in res):.3f} | "
            + f"{eta} | {sum(math.isfinite(r['0.99']) for r in res)} of {len(res)} | "
            + f"{np.median([r['wall'] for r in res]):.1f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
