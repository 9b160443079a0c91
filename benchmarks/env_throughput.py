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
        [--before SRC]

`--before SRC` pairs a before/after comparison: the batched envs are built a second time in a
child process whose `anisocov` is imported from SRC (e.g. /work/main/src), and the round-robin
goes over those too (each repeat times the before and the after envs one after the other), so
that both sides see the same load. The table ends with the targets of issue 27 beside today's
figures: 64 batched worlds >= 25x MPE2's env-steps/s (measured in the same run; ~30,000
env-steps/s) and >= 2x VMAS's at 64 worlds on the CPU where VMAS installs.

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
import shlex
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from typing import IO, Any

import numpy as np

WORLDS = (1, 16, 64)
AGENTS = 4
OVERRIDES = ["domain.cell=0.25", f"agents.count={AGENTS}"]
TARGET_VS_MPE = 25.0
"""Issue 27: 64 batched worlds give at least this many times MPE2's env-steps/s."""
TARGET_VS_VMAS = 2.0
"""Issue 27: ... and at least this many times VMAS's at 64 worlds (CPU), where VMAS installs."""
TARGET_STEPS = 30_000
"""Issue 27: about 25x MPE2's ~1,150 env-steps/s on the 2-core machine."""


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


class Remote:
    """The batched envs of another `anisocov` (the --before SRC): a child process running this
    script with --worker, driven one timed run at a time over its stdin/stdout."""

    def __init__(self, src_dir: str) -> None:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([src_dir, env.get("PYTHONPATH", "")])
        self.proc = subprocess.Popen(
            [sys.executable, __file__, "--worker"], env=env, stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        self.src = src_dir
        self.names: list[str] = self._ask({"cmd": "build"})

    def _ask(self, msg: dict[str, Any]) -> Any:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps(msg) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the --before worker ({self.src}) stopped")
        return json.loads(line)

    def run(self, j: int, seconds: float) -> tuple[float, float, int]:
        rate, cpu, n = self._ask({"cmd": "run", "j": j, "seconds": seconds})
        return rate, cpu, n

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def worker(inp: IO[str], out: IO[str]) -> int:
    """--worker: build and warm the batched envs, then answer 'run' requests (one timed run of
    stepper j) until stdin closes; replies are JSON lines."""
    import anisocov

    steppers: list[Stepper] = []
    calls: list[int] = []
    for line in inp:
        msg = json.loads(line)
        if msg["cmd"] == "build":
            steppers = [bench_ours(b) for b in WORLDS]
            calls = [0] * len(steppers)
            where = os.path.dirname(os.path.dirname(anisocov.__file__))
            reply: Any = [f"{name} [before: {where}]" for name, _, _ in steppers]
        else:
            j = msg["j"]
            rate, cpu, n = _timed(steppers[j][2], msg["seconds"], calls[j])
            calls[j] += n
            reply = [rate, cpu, n]
        out.write(json.dumps(reply) + "\n")
        out.flush()
    return 0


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
        "--before", metavar="SRC",
        help="also time the batched envs of the anisocov under SRC (a src/ folder), paired",
    )  # fmt: skip
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument(
        "--torch-threads", type=int, default=1,
        help="torch intra-op threads for VMAS (2 on the busy 2-core machine: ~100x slower)",
    )  # fmt: skip
    args = ap.parse_args(argv)
    if args.worker:
        return worker(sys.stdin, sys.stdout)
    if args.repeats < 1 or not args.seconds > 0:
        ap.error(f"--repeats must be >= 1 and --seconds > 0, got {args.repeats}, {args.seconds}")
    if args.before is not None and not os.path.isdir(os.path.join(args.before, "anisocov")):
        ap.error(f"--before must be a folder holding the anisocov package, got {args.before!r}")
    info = machine()
    notes: list[str] = []
    remote = Remote(args.before) if args.before is not None else None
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
    # what the round-robin times: (name, worlds, one timed run of `seconds` from call k)
    runs: list[tuple[str, int, Callable[[float, int], tuple[float, float, int]]]] = []
    for j, (name, w, _) in enumerate(steppers[: len(WORLDS)]):
        runs.append((name, w, lambda sec, k, j=j: _timed(steppers[j][2], sec, k)))
        if remote is not None:  # the before twin right after its after env
            runs.append((remote.names[j], w, lambda sec, k, j=j: remote.run(j, sec)))
    for name, w, step in steppers[len(WORLDS) :]:
        runs.append((name, w, lambda sec, k, step=step: _timed(step, sec, k)))
    rates: list[list[float]] = [[] for _ in runs]
    cpu: list[list[float]] = [[] for _ in runs]
    calls = [0] * len(runs)
    for _ in range(args.repeats):  # round-robin: the load of the moment falls on all alike
        for j, (_, _, run) in enumerate(runs):
            rate, c, n = run(args.seconds, calls[j])
            rates[j].append(rate)
            cpu[j].append(c)
            calls[j] += n
    if remote is not None:
        remote.close()
    rows = [_row(name, w, r, c) for (name, w, _), r, c in zip(runs, rates, cpu, strict=True)]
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
    print()
    targets = target_lines(rows, mpe)
    for line in targets:
        print(line)
    for n in notes:
        print(f"note: {n}")
    print(f"command: {shlex.join([sys.executable, *sys.argv])}")
    if args.json:
        with open(args.json, "w") as f:
            out = {"machine": info, "rows": rows, "notes": notes, "targets": targets}
            json.dump(out, f, indent=1)
    return 0


def target_lines(rows: list[dict[str, Any]], mpe: dict[str, Any] | None) -> list[str]:
    """The targets of issue 27 beside today's figures, for the after envs and (--before) the
    before envs: a markdown table, then the before/after speed-up per batch size."""

    def ours(before: bool, worlds: int) -> dict[str, Any] | None:
        return next(
            (
                r for r in rows
                if r["name"].startswith("anisocov") and r["worlds"] == worlds
                and ("[before:" in r["name"]) == before
            ),
            None,
        )  # fmt: skip

    vmas64 = next((r for r in rows if r["name"].startswith("VMAS") and r["worlds"] == 64), None)
    out = ["| target (issue 27) | side | today | ratio | met |", "|---|---|---:|---:|---|"]
    for before in (False, True):
        r64 = ours(before, 64)
        if r64 is None:
            continue
        side = "before" if before else "after"
        rate = r64["env_steps_per_s"]
        out.append(
            f"| >= {TARGET_STEPS:,} env-steps/s, 64 worlds | {side} | {rate:,.0f} | "
            f"{rate / TARGET_STEPS:.2f} of it | {'yes' if rate >= TARGET_STEPS else 'no'} |"
        )
        for what, ref, target in (
            ("MPE2", mpe, TARGET_VS_MPE),
            ("VMAS 64", vmas64, TARGET_VS_VMAS),
        ):
            if ref is None:
                out.append(f"| >= {target:g}x {what} | {side} | {what} not measured | - | - |")
                continue
            ratio = rate / ref["env_steps_per_s"]
            out.append(
                f"| >= {target:g}x {what} ({ref['env_steps_per_s']:,.0f}) | {side} | "
                f"{rate:,.0f} | {ratio:.1f}x | {'yes' if ratio >= target else 'no'} |"
            )
            # CPU seconds per env-step: what the load of other jobs moves least (a wall rate
            # of two threads falls further than a one-thread rate on a busy machine)
            cpu_ratio = ref["cpu_us_per_env_step"] / r64["cpu_us_per_env_step"]
            out.append(
                f"| (the same by CPU per env-step: {ref['cpu_us_per_env_step']:,.1f} us) | "
                f"{side} | {r64['cpu_us_per_env_step']:,.1f} us | {cpu_ratio:.1f}x | "
                f"{'yes' if cpu_ratio >= target else 'no'} |"
            )
    for w in WORLDS:
        a, b = ours(False, w), ours(True, w)
        if a is not None and b is not None:
            out.append(
                f"after / before, {w} world(s): {a['env_steps_per_s'] / b['env_steps_per_s']:.2f}x "
                f"env-steps/s, CPU per env-step {b['cpu_us_per_env_step']:.1f} -> "
                f"{a['cpu_us_per_env_step']:.1f} us"
            )
    return out


if __name__ == "__main__":
    raise SystemExit(main())
