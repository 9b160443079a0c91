"""Lock-step speed of the distributed run (issue 29): steps per second of the world's loop with
every agent its own process over Zenoh on this machine, beside the same run in one process,
and the bytes each agent and the world publish per agent-second.

    python benchmarks/distributed_speed.py                       # 4, 16, 64 agents
    python benchmarks/distributed_speed.py --agents 4,16 --runs 3 --duration 5

Each case is `paper` with agents.count = N on a square domain grown with the team (side
15 sqrt(N / 4) m, so the random starts fit), `simulation.duration` (default 5 s, 100 steps),
under `coverage.memory` = own and shared (shared is left out from 64 agents: every agent then
installs 63 peers' footprints per step and the router carries N (N - 1) samples a step, a load
this 2-core machine cannot measure fairly). Rounds alternate the two sides (in-process first
on even rounds, distributed first on odd ones) so both see the same load; medians of `--runs`.
The in-process figure is `Simulation.wall_time` (the step loop); the distributed one is the
world's step loop from step 1 on (the first step waits for the agents' compiled kernels to
load), not the start of the N processes, which is reported apart (median, s). The two runs
are checked to hold the same numbers (every variable of the dataset, bit for bit).

Bytes: what each agent published (CMD, HELLO, MEMORY; a MEMORY message counted once however
many peers receive it) and what the world published to it (SENSE), per agent and per
simulated second. Target (issue 29): none is set; the table is the measurement. Prints a
Markdown table with the machine, the load and the command.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import platform
import shlex
import statistics
import sys
import tempfile
import uuid
from typing import Any

import numpy as np


def _case(n: int, memory: str, duration: float) -> list[str]:
    side = 15.0 * math.sqrt(n / 4)
    return [
        f"agents.count={n}", f"domain.width={side:g}", f"domain.height={side:g}",
        f"simulation.duration={duration:g}", f"coverage.memory='{memory}'",
    ]  # fmt: skip


def _in_process(sets: list[str]) -> tuple[float, Any]:
    from anisocov.config.loading import load_scenario
    from anisocov.sim.simulation import Simulation

    sim = Simulation(load_scenario("paper", sets))
    result = sim.run()
    return sim.step_index / sim.wall_time, result


def _distributed(sets: list[str], out: str) -> tuple[float, float, float, float, Any]:
    """(steps/s of the world's loop, agent bytes and world bytes per agent-second, the agents'
    start [s], the dataset)."""
    from anisocov.distributed import launch, transport
    from anisocov.sim.result import load_result
    from anisocov.study import runner

    endpoint, run_id = transport.free_endpoint(), uuid.uuid4().hex[:8]
    options = launch.WorldOptions(endpoint, run_id, agent_timeout=60.0)  # a loaded machine
    with contextlib.ExitStack() as stack:
        run = runner.prepare_run(
            "paper", out, overrides=sets, options=runner.RunOptions(no_figures=True),
            stack=stack, overwrite=True,
        )  # fmt: skip
        agents: list[Any] = []

        def listening() -> None:
            extra = ("--world-timeout", "120")
            agents.append(launch.start_agents(run.sim.n, endpoint, run_id, extra))

        try:
            outcome, report = launch.serve_world(run, options, None, listening)
        finally:
            problems = launch.stop_agents(agents[0]) if agents else ["agents not started"]
        if problems or outcome.status != "complete":
            raise SystemExit(f"distributed run failed: {outcome.status}; {problems}")
        n, t = run.sim.n, report.steps * run.sim.dt
        per_agent = sum(report.agent_bytes) / n / t
        per_world = report.world_bytes / n / t
        ds = load_result(f"{out}/result.nc")
        return report.steady_sps, per_agent, per_world, report.start_s, ds


def _same(a: Any, b: Any) -> bool:
    return all(
        np.array_equal(a[v].values, b[v].values, equal_nan=a[v].dtype.kind == "f")
        for v in a.data_vars
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", default="4,16,64", help="team sizes (default 4,16,64)")
    ap.add_argument("--runs", type=int, default=2, help="rounds per case (default 2)")
    ap.add_argument("--duration", type=float, default=5.0, help="simulated s (default 5)")
    ap.add_argument("--out", default=None, help="scratch directory (default: a temporary one)")
    args = ap.parse_args(argv)
    scratch = args.out or tempfile.mkdtemp(prefix="anisocov-dist-bench-")
    sizes = [int(s) for s in args.agents.split(",")]
    rows = []
    _in_process(_case(4, "own", 1.0))  # compile / load the kernels once, outside the rounds
    for n in sizes:
        for memory in ("own", "shared") if n < 64 else ("own",):
            sets = _case(n, memory, args.duration)
            one, dist, ab, wb, starts, same = [], [], [], [], [], True
            for r in range(args.runs):
                order = (0, 1) if r % 2 == 0 else (1, 0)
                for side in order:
                    if side == 0:
                        sps, res = _in_process(sets)
                        one.append(sps)
                        ref = res.dataset
                    else:
                        sps, pa, pw, st, ds = _distributed(sets, f"{scratch}/n{n}-{memory}-{r}")
                        dist.append(sps)
                        ab.append(pa)
                        wb.append(pw)
                        starts.append(st)
                        got = ds
                same = same and _same(ref, got)
            rows.append((n, memory, statistics.median(one), statistics.median(dist),
                         statistics.median(ab), statistics.median(wb),
                         statistics.median(starts), same))  # fmt: skip
            print(f"  done: {n} agents, {memory}", file=sys.stderr)
    load = os.getloadavg()
    print(f"machine: {platform.node()}, {os.cpu_count()} CPUs, {platform.processor() or '?'}; "
          f"load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (1, 5, 15 min) at the end")  # fmt: skip
    given = sys.argv[1:] if argv is None else argv
    print("command: python benchmarks/distributed_speed.py " + shlex.join(given))
    print(f"paper, {args.duration:g} simulated s ({round(args.duration / 0.05)} steps), "
          f"medians of {args.runs} rounds; target: none set (issue 29 asks for the "
          "measurement)\n")  # fmt: skip
    print("| agents | memory | one process [steps/s] | lock-step over Zenoh [steps/s] | ratio "
          "| agent start [s] | sent by an agent [kB per agent-s] | sent by the world [kB per "
          "agent-s] | same numbers |")  # fmt: skip
    print("|---:|---|---:|---:|---:|---:|---:|---:|---|")
    for n, memory, a, b, pa, pw, st, same in rows:
        print(f"| {n} | {memory} | {a:.0f} | {b:.1f} | {a / b:.1f}x | {st:.1f} | "
              f"{pa / 1000:.1f} | {pw / 1000:.1f} | {'yes' if same else 'NO'} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
