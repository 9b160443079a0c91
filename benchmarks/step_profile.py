"""Where a step goes: wall time of each compiled kernel call and of the loop's Python pieces.

Runs one case of `performance.py` (after a warm-up run that compiles the kernels) with a timer
around every public numba kernel of `kernels`, `guard_kernel`, `step_kernel` and
`perception_kernel`, and around the loop's own pieces (`Simulation` methods, the engine's
calls, the policy's law and reaction, perception, the avoidance law), then prints ms per step
for each, largest first. A kernel called from inside a timed Python piece is counted in both
(the table is a breakdown of two views, not a sum); "Python and NumPy" is the whole step less
every kernel call made from Python. Each timer costs ~0.3 us per call, so the pieces called
many times per step read a little high.

    python benchmarks/step_profile.py --case b
    NUMBA_NUM_THREADS=1 python benchmarks/step_profile.py --case c
    python benchmarks/step_profile.py --case a --scenario obstacles --compare paper --clock cpu

--scenario runs the case's overrides on another built-in scenario; --compare POLICY runs it as
`anisocov compare` runs that policy (its common limits, simulated transit, the stop at 99 %:
`study.compare.plan_compare`), so the profile is that of one run of the compare (issue 26).
"""

from __future__ import annotations

import argparse
import collections
import os
import platform
import time
from typing import Any

from performance import CASES

CLOCK = {"wall": time.perf_counter, "cpu": time.process_time}
TARGET_A_MS = 0.075
"""Issue 27, target 2: case (a)'s warm ms per step (12,000 steps in <= 1 s, numba's cache
loading aside), on an idle machine."""


def _wrap(
    obj: Any,
    name: str,
    label: str,
    acc: dict[str, float],
    cnt: collections.Counter[str],
    clock: Any = time.perf_counter,
) -> None:
    fn = getattr(obj, name)

    def timed(*args: Any, **kwargs: Any) -> Any:
        t = clock()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[label] += clock() - t
            cnt[label] += 1

    setattr(obj, name, timed)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="b", choices=sorted(CASES))
    ap.add_argument("--scenario", default="paper", help="a built-in scenario (default paper)")
    ap.add_argument(
        "--compare", metavar="POLICY", help="run as `anisocov compare` runs this policy"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--clock",
        choices=sorted(CLOCK),
        default="wall",
        help="wall: time.perf_counter; cpu: time.process_time (the process's CPU time, which "
        "a shared, loaded machine inflates far less)",
    )
    args = ap.parse_args()
    from anisocov import load_scenario
    from anisocov.kernels import coverage, engine, neighbours, occlusion
    from anisocov.kernels import integrator as step_kernel
    from anisocov.kernels import perception as perception_kernel
    from anisocov.kernels import safety as guard_kernel
    from anisocov.policies import paper as paper_module
    from anisocov.sim import simulation as simulation_module

    clock = CLOCK[args.clock]
    overrides = list(CASES[args.case][1])
    if args.compare:
        from anisocov.study.compare import plan_compare

        spec = plan_compare(args.scenario, args.compare, 1, overrides)[0]
        overrides = [*spec["set"], f"policy.name={args.compare}"]
    warm = "simulation.duration=0.1" if args.case == "e" else "simulation.duration=0.5"
    simulation_module.Simulation(load_scenario(args.scenario, [*overrides, warm]), 0).run()

    kern_acc: dict[str, float] = collections.defaultdict(float)
    kern_cnt: collections.Counter[str] = collections.Counter()
    for mod in (
        coverage,
        engine,
        occlusion,
        neighbours,
        guard_kernel,
        step_kernel,
        perception_kernel,
    ):
        short = mod.__name__.rsplit(".", 1)[-1]
        for name in dir(mod):
            if not name.startswith("_") and hasattr(getattr(mod, name), "py_func"):
                _wrap(mod, name, f"{short}.{name}", kern_acc, kern_cnt, clock)
    py_acc: dict[str, float] = collections.defaultdict(float)
    py_cnt: collections.Counter[str] = collections.Counter()
    sim = simulation_module.Simulation(load_scenario(args.scenario, overrides), args.seed)
    pieces: list[tuple[Any, str, str]] = [
        (sim, "_supervise", "supervisor"),
        (sim.engine, "integrals_then_deposit", "engine: integrals (18) and opening deposit"),
        (sim.policy, "nominal", "policy: nominal law (19)"),
        (sim, "_react", "perception, reaction, limits (per sub-step)"),
        (simulation_module, "perceive", "  perception"),
        (sim.policy, "react", "  policy reaction (switching, Theorem 2)"),
        (paper_module, "agent_control", "    avoidance law (22)/(32) of one agent"),
        (sim, "_reach", "sub-step count (whole-step guard)"),
        (sim, "_move", "guarded move and its books (per sub-step)"),
        (sim.integrator, "moved", "end-of-step checks"),
        (simulation_module, "blind_closing", "blind-closing check"),
        (sim.engine, "sample", "engine: sampling S_i"),
        (sim.engine, "deposit", "engine: closing deposit"),
        (sim, "_record", "recorder"),
        (sim, "_observe", "recorder: observe Q"),
    ]
    for obj, name, label in pieces:
        _wrap(obj, name, label, py_acc, py_cnt, clock)
    start = clock()
    sim.advance()
    wall = clock() - start
    steps = sim.step_index
    threads = os.environ.get("NUMBA_NUM_THREADS", "all")
    print(
        f"case ({args.case}) {CASES[args.case][0]} on {args.scenario}"
        f"{f' as compare runs {args.compare}' if args.compare else ''}, seed {args.seed}: "
        f"{steps} steps, {1e3 * wall / steps:.3f} ms "
        f"per step; {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, NUMBA_NUM_THREADS={threads}, {args.clock} clock, "
        f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )

    if (
        args.case == "a" and args.scenario == "paper" and not args.compare
    ):  # issue 27, target 2: `anisocov run paper`'s simulation phase <= 1 s
        today = 1e3 * wall / steps
        print(f"target (issue 27): <= {TARGET_A_MS} ms per step warm; today {today:.3f}")

    def table(title: str, acc: dict[str, float], cnt: collections.Counter[str]) -> None:
        print(f"\n| {title} | ms/step | calls/step | us/call |\n|---|---|---|---|")
        for label, total in sorted(acc.items(), key=lambda kv: -kv[1]):
            print(
                f"| {label} | {1e3 * total / steps:.3f} | {cnt[label] / steps:.2f} | "
                f"{1e6 * total / cnt[label]:.1f} |"
            )

    table("compiled kernel", kern_acc, kern_cnt)
    inside = sum(kern_acc.values())
    print(
        f"| Python and NumPy (the step less every kernel call) | "
        f"{1e3 * (wall - inside) / steps:.3f} | | |"
    )
    table("loop piece (kernels included)", py_acc, py_cnt)


if __name__ == "__main__":
    main()
