"""What `--run-timeout` costs a sweep's run: the same runs through `sweep.execute` in this
process (no limit) and through `sweep.execute_limited` (in the child process that a limit puts
them in), alternating, every record checked to be the same but its wall time (docs/sweeps.md,
"Time limit per run").

Prints the median wall time of one run each way (over every run of every round, each run
timed in this process, so the child's pipe and pickling are in it), their
difference, and what starting a new child costs (after a run was killed at its limit).

    python benchmarks/run_timeout_overhead.py                      # 3 s runs, 0.5 m cells
    python benchmarks/run_timeout_overhead.py --set simulation.duration=600 --runs 5
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any


def main() -> None:
    from anisocov.config.sweep_spec import parse_sweep
    from anisocov.study.deadline import Child, close_child
    from anisocov.study.sweep_plan import make_plan
    from anisocov.study.sweep_runs import CHILD_PRELOAD, RunTask, execute, execute_limited

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--set", action="append", default=None,
                    help="overrides (default: simulation.duration=3, domain.cell=0.5)")  # fmt: skip
    ap.add_argument("--runs", type=int, default=10, help="seeds per round")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    overrides = args.set or ["simulation.duration=3", "domain.cell=0.5"]
    spec = parse_sweep({"base": args.scenario, "set": overrides, "seeds": list(range(args.runs))})
    plan = make_plan(spec)

    def task(i: int, timeout: float | None) -> RunTask:
        rid, c, seed = plan.runs[i]
        return RunTask(rid, c, seed, plan.scenarios[c], 1.0, None, timeout)

    def run(t: RunTask) -> dict[str, Any]:
        return execute(t) if t.timeout is None else execute_limited(t)

    def same(a: dict[str, Any], b: dict[str, Any]) -> bool:
        def key(r: dict[str, Any]) -> Any:
            s = {k: v for k, v in r["summary"].items() if k != "wall_time_s"}
            return r["status"], s, r["curve"]

        return key(a) == key(b)

    run(task(0, None))  # warm: numba's kernels loaded in both processes
    run(task(0, 3600.0))
    here: list[float] = []
    child: list[float] = []
    for _ in range(args.rounds):
        for i in range(args.runs):
            t = time.perf_counter()
            a = run(task(i, None))
            here.append(time.perf_counter() - t)
            t = time.perf_counter()
            b = run(task(i, 3600.0))
            child.append(time.perf_counter() - t)
            assert a["status"] == "ok" and same(a, b), (a["error"], b["error"])
    close_child()
    starts = []
    for _ in range(3):
        t = time.perf_counter()
        c = Child(CHILD_PRELOAD)
        starts.append(time.perf_counter() - t)
        c.kill()
    mh, mc = statistics.median(here), statistics.median(child)
    print(f"{len(here)} runs each way ({args.scenario}, {' '.join(overrides)}): records equal")
    print(f"  in this process:     median {mh * 1e3:8.2f} ms per run")
    print(f"  in its child:        median {mc * 1e3:8.2f} ms per run")
    rel = (mc / mh - 1) * 100
    print(f"  difference:          {(mc - mh) * 1e3:+8.2f} ms per run ({rel:+.1f} %)")
    print(f"  starting a child:    median {statistics.median(starts) * 1e3:8.0f} ms (once per "
          "worker thread, and after every run killed at its limit; its first run also loads "
          "numba's kernels)")  # fmt: skip


if __name__ == "__main__":
    main()
