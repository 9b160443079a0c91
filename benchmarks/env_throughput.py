"""Throughput of the batched learning environment (issue 14, docs/rl.md).

Env-steps per second and agent-steps per second of `anisocov.env.batched.BatchedCoverageEnv`
for 1, 16 and 64 worlds of 4 agents on a 15 m square at 0.25 m cells (the paper's scenario at
the benchmark resolution: R = 6 m, alpha = pi/6, guard on, random actions in the box), side by
side in the same run with MPE2's `simple_spread_v4` (PyPI `mpe2`, the successor of
PettingZoo's `simple_spread_v3`; 4 agents, continuous actions, parallel API, one world) and,
when it imports, VMAS's `simple_spread` (4 agents, `num_envs` = 1, 16, 64 batched on the CPU
with torch, one intra-op thread unless --torch-threads). Actions are drawn before the clock
starts; every environment is built and warmed first (compilation excluded), then the repeats
go round all of them in turn, so that a change of the machine's load falls on all alike; each
figure is the median of `--repeats` timed runs of `--seconds` each.

    python benchmarks/env_throughput.py [--repeats 5] [--seconds 1.0] [--json out.json]

numba's threading layer is `workqueue` unless NUMBA_THREADING_LAYER says otherwise: on a busy
machine OpenMP's spin-waiting makes a ~100 us parallel step cost milliseconds
(docs/rl.md).
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

import argparse
import json
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

WORLDS = (1, 16, 64)
AGENTS = 4
OVERRIDES = ["domain.cell=0.25", f"agents.count={AGENTS}"]


def _timed(step: Callable[[int], Any], seconds: float, k0: int) -> tuple[float, float, int]:
    """(calls per wall second, CPU seconds of the process per call, calls made) of one run of
    at least `seconds` from call k0."""
    n = 0
    t0 = time.perf_counter()
    c0 = time.process_time()
    while True:
        for _ in range(20):
            step(k0 + n)
            n += 1
        el = time.perf_counter() - t0
        if el >= seconds:
            return n / el, (time.process_time() - c0) / n, n


Stepper = tuple[str, int, Callable[[int], Any]]
"""(name, worlds, step(k)): one environment ready to be timed."""


def bench_ours(worlds: int) -> Stepper:
    from anisocov.env.batched import BatchedCoverageEnv

    env = BatchedCoverageEnv("paper", worlds, overrides=OVERRIDES)
    env.reset(seed=0)
    env.action_space.seed(0)
    pool = [env.action_space.sample() for _ in range(64)]
    for a in pool[:5]:  # compile and warm
        env.step(a)
    return f"anisocov batched, {worlds} world(s)", worlds, lambda k: env.step(pool[k % 64])


def bench_mpe() -> Stepper | str:
    try:
        from mpe2 import simple_spread_v4
    except ImportError as err:
        return f"mpe2 not available ({err})"
    env = simple_spread_v4.parallel_env(N=AGENTS, continuous_actions=True, max_cycles=10**9)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    shape = env.action_space(env.agents[0]).shape
    pool = [{a: rng.uniform(0, 1, shape).astype(np.float32) for a in env.agents} for _ in range(64)]
    for a in pool[:5]:
        env.step(a)
    return "MPE2 simple_spread_v4 (PettingZoo parallel)", 1, lambda k: env.step(pool[k % 64])


def bench_vmas(worlds: int, threads: int) -> Stepper | str:
    try:
        import torch
        import vmas
    except Exception as err:  # ImportError, or a torch build that cannot load
        return f"VMAS not available ({type(err).__name__}: {err})"
    torch.set_num_threads(threads)
    env = vmas.make_env(
        "simple_spread", num_envs=worlds, device="cpu", continuous_actions=True,
        n_agents=AGENTS, seed=0,
    )  # fmt: skip
    env.reset()
    gen = torch.Generator().manual_seed(0)
    pool = [
        [torch.rand(worlds, 2, generator=gen) * 2 - 1 for _ in range(AGENTS)] for _ in range(64)
    ]
    for a in pool[:5]:
        env.step(a)
    name = f"VMAS simple_spread (torch CPU, {threads} thread(s)), {worlds} world(s)"
    return name, worlds, lambda k: env.step(pool[k % 64])


def _row(name: str, worlds: int, calls_per_s: list[float], cpu: list[float]) -> dict[str, Any]:
    med = statistics.median(calls_per_s)
    return {
        "cpu_us_per_env_step": statistics.median(cpu) / worlds * 1e6,
        "name": name,
        "worlds": worlds,
        "env_steps_per_s": med * worlds,
        "agent_steps_per_s": med * worlds * AGENTS,
        "spread": [min(calls_per_s) * worlds, max(calls_per_s) * worlds],
    }


def machine() -> dict[str, Any]:
    import numba

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
        "python": platform.python_version(),
        "numba": numba.__version__,
        "numba_threads": numba.get_num_threads(),
        "threading_layer_requested": os.environ.get("NUMBA_THREADING_LAYER"),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=1.0, help="length of one timed run [s]")
    ap.add_argument("--json", help="also write the rows here")
    ap.add_argument("--no-vmas", action="store_true", help="skip VMAS")
    ap.add_argument(
        "--torch-threads", type=int, default=1,
        help="torch intra-op threads for VMAS (2 on the busy 2-core machine: ~100x slower)",
    )  # fmt: skip
    args = ap.parse_args(argv)
    info = machine()
    notes: list[str] = []
    steppers = [bench_ours(b) for b in WORLDS]
    candidates: list[Stepper | str] = [bench_mpe()]
    if not args.no_vmas:
        candidates += [bench_vmas(b, args.torch_threads) for b in WORLDS]
    for c in candidates:
        if isinstance(c, str):
            if c not in notes:
                notes.append(c)
        else:
            steppers.append(c)
    rates: list[list[float]] = [[] for _ in steppers]
    cpu: list[list[float]] = [[] for _ in steppers]
    calls = [0] * len(steppers)
    for _ in range(args.repeats):  # round-robin: the load of the moment falls on all alike
        for j, (_, _, step) in enumerate(steppers):
            rate, c, n = _timed(step, args.seconds, calls[j])
            rates[j].append(rate)
            cpu[j].append(c)
            calls[j] += n
    rows = [_row(name, w, r, c) for (name, w, _), r, c in zip(steppers, rates, cpu, strict=True)]
    mpe = next((r for r in rows if r["name"].startswith("MPE2")), None)
    import numba

    info["threading_layer"] = numba.threading_layer()
    info["load_average_end"] = os.getloadavg()
    print(f"machine: {info}")
    print(
        "| environment | worlds | env-steps/s | agent-steps/s | min-max env-steps/s "
        "| CPU us per env-step |"
    )
    print("|---|---:|---:|---:|---:|---:|")
    for r in rows:
        lo, hi = r["spread"]
        print(
            f"| {r['name']} | {r['worlds']} | {r['env_steps_per_s']:,.0f} | "
            f"{r['agent_steps_per_s']:,.0f} | {lo:,.0f}-{hi:,.0f} | "
            f"{r['cpu_us_per_env_step']:,.1f} |"
        )
    ours64 = next(r for r in rows if r["name"].startswith("anisocov") and r["worlds"] == 64)
    if mpe is not None:
        ratio = ours64["env_steps_per_s"] / mpe["env_steps_per_s"]
        print(f"batched 64 worlds / MPE2 simple_spread per env-step: {ratio:.1f}x (target 3x)")
    print(f"batched 64 worlds: {ours64['env_steps_per_s']:,.0f} env-steps/s (target 15,000)")
    for n in notes:
        print(f"note: {n}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": info, "rows": rows, "notes": notes}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
