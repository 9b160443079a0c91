"""Which compiled kernels cost a cold run its compile time, function by function (issue 27).

In a fresh process with an EMPTY numba cache (a new `NUMBA_CACHE_DIR`), the scenario is set
up, then the warm-up's two halves (`sim.warmup.HALVES`) run in that one process (no fork, so
every compile is seen), then the run itself for `--steps` steps (a compile there is one the
warm-up misses). numba's event API (`numba.core.event`, kind "numba:compile") reports each
dispatcher's compile of each signature; a compile that triggers another (a callee that is
its own dispatcher, not inlined) nests inside it, so the table gives both the inclusive time
and the self time (inclusive less the nested compiles), all CPU seconds of the compiling
thread (the machine may be shared), and the part of the self time spent in numba's LLVM lock
(event "numba:llvm_lock": optimising, linking the callees' modules in, emitting code); the
rest is numba's typing and lowering.

    python benchmarks/compile_profile.py                  # paper, top 30 by self time
    python benchmarks/compile_profile.py --scenario obstacles --top 50
    python benchmarks/compile_profile.py --before /work/main/src   # both checkouts, in turn

Target (issue 27, target 1): the cold `anisocov run paper` <= 8 s on the project's 2-core
machine (benchmarks/first_run.py); the sum of the self times here is one core's compile.
Prints Markdown tables.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

CHILD = r"""
import json, sys, time
from numba.core import event as ev

clock = time.thread_time  # CPU time: the machine may be shared

class Rec(ev.Listener):
    # Each compile's CPU time, less the compiles nested in it (a callee dispatcher).
    def __init__(self):
        self.stack, self.rows = [], []
    def on_start(self, event):
        d = event.data
        self.stack.append([clock(), 0.0, d["dispatcher"], d["args"], 0.0])
    def on_end(self, event):
        t0, nested, disp, args, llvm = self.stack.pop()
        dur = clock() - t0
        if self.stack:
            self.stack[-1][1] += dur
        py = disp.py_func
        name = f"{py.__module__}.{py.__qualname__}"
        self.rows.append({"name": name, "sig": str(tuple(args))[:200], "incl": dur,
                          "self": dur - nested, "llvm": llvm, "phase": PHASE[0]})

class Llvm(ev.Listener):
    # CPU time in numba's LLVM lock (optimising, linking, emitting), charged to the
    # innermost compile then running (nested LLVM sections counted once).
    def __init__(self, rec):
        self.rec, self.t0, self.depth = rec, 0.0, 0
    def on_start(self, event):
        self.depth += 1
        if self.depth == 1:
            self.t0 = clock()
    def on_end(self, event):
        self.depth -= 1
        if self.depth == 0 and self.rec.stack:
            self.rec.stack[-1][4] += clock() - self.t0

PHASE = ["import"]
rec = Rec()
ev.register("numba:compile", rec)
ev.register("numba:llvm_lock", Llvm(rec))
t = time.perf_counter()
from anisocov import load_scenario
from anisocov.sim import warmup
from anisocov.sim.simulation import Simulation
scenario, steps = sys.argv[1], int(sys.argv[2])
PHASE[0] = "set-up"
sim = Simulation(load_scenario(scenario, []), None)
times = {"set-up": time.perf_counter() - t}
for half in warmup.HALVES:
    PHASE[0] = half.__name__
    t = time.perf_counter()
    half(Simulation(load_scenario(scenario, []), None))
    times[half.__name__] = time.perf_counter() - t
PHASE[0] = "run"
t = time.perf_counter()
sim._start()
for _ in range(min(steps, sim.n_steps)):
    sim.step()
times["run"] = time.perf_counter() - t
times["process CPU"] = time.process_time()
print("JSON" + json.dumps({"rows": rec.rows, "times": times}))
"""


def profile(src: str, scenario: str, steps: int) -> dict[str, Any]:
    """{"rows": [one per compile], "times": {phase: wall [s]}} of a fresh process, empty cache."""
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "cache"), PYTHONPATH=src)
        env.pop("NUMBA_DISABLE_JIT", None)
        out = subprocess.run([sys.executable, "-c", CHILD, scenario, str(steps)], env=env,
                             check=True, capture_output=True, text=True)  # fmt: skip
    line = [x for x in out.stdout.splitlines() if x.startswith("JSON")][-1]
    result: dict[str, Any] = json.loads(line[4:])
    return result


def table(res: dict[str, Any], top: int) -> None:
    """Print the per-function table (top `top` by self time) and the totals."""
    rows = sorted(res["rows"], key=lambda r: -r["self"])
    total = sum(r["self"] for r in rows)
    llvm = sum(r["llvm"] for r in rows)
    by_name: dict[str, int] = {}
    for r in rows:
        by_name[r["name"]] = by_name.get(r["name"], 0) + 1
    print(f"{len(rows)} compiles of {len(by_name)} functions; self time {total:.2f} s "
          f"(LLVM {llvm:.2f} s) of CPU; phases (wall, but process CPU): "
          + ", ".join(f"{k} {v:.2f} s" for k, v in res["times"].items()))  # fmt: skip
    phases: dict[str, list[float]] = {}
    for r in rows:
        acc = phases.setdefault(r["phase"], [0, 0.0, 0.0])
        acc[0] += 1
        acc[1] += r["self"]
        acc[2] += r["llvm"]
    print("\n| phase | compiles | self CPU [s] | of it LLVM [s] |\n|---|---:|---:|---:|")
    for ph, (k, cpu, lv) in phases.items():
        print(f"| {ph} | {k} | {cpu:.2f} | {lv:.2f} |")
    print()
    print(
        "| # | function | phase | self CPU [s] | incl. CPU [s] | of self: LLVM [s] | share "
        "| signature |"
    )
    print("|---|---|---|---:|---:|---:|---:|---|")
    for i, r in enumerate(rows[:top], 1):
        name = r["name"].removeprefix("anisocov.")
        sig = r["sig"].replace("|", "/")[:90]
        print(f"| {i} | {name} | {r['phase']} | {r['self']:.2f} | {r['incl']:.2f} | "
              f"{r['llvm']:.2f} | {100 * r['self'] / total:.1f} % | `{sig}` |")  # fmt: skip
    twice = {n: k for n, k in by_name.items() if k > 1}
    if twice:
        print(
            "\ncompiled more than once (specialisations): "
            + ", ".join(f"{n.removeprefix('anisocov.')} x{k}" for n, k in twice.items())
        )
    print(f"\ntarget (issue 27, 1): the cold `anisocov run paper` <= 8 s wall "
          f"(benchmarks/first_run.py); today's compile here: {total:.2f} s of one core, "
          "split over the warm-up's two forked copies")  # fmt: skip
    late = [r for r in rows if r["phase"] == "run"]
    if late:
        print(
            f"\ncompiled in the run (missed by the warm-up): {len(late)}, "
            f"{sum(r['self'] for r in late):.2f} s: "
            + ", ".join(r["name"].removeprefix("anisocov.") for r in late)
        )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper", help="a built-in scenario or a TOML file")
    ap.add_argument("--steps", type=int, default=200, help="run steps after the warm-up")
    ap.add_argument("--top", type=int, default=30, help="rows of the table")
    ap.add_argument("--before", metavar="SRC", help="also profile another checkout's src")
    args = ap.parse_args(argv)
    if args.steps < 0 or args.top < 1:
        ap.error(f"--steps must be >= 0 and --top >= 1, not {args.steps} and {args.top}")
    here = str(Path(__file__).resolve().parents[1] / "src")
    sides = {"after": here} if not args.before else {"before": args.before, "after": here}
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; load average {os.getloadavg()[0]:.2f} at the start; "
          f"`{args.scenario}`, one fresh process each, empty NUMBA_CACHE_DIR\n")  # fmt: skip
    for side, src in sides.items():
        t = time.perf_counter()
        res = profile(src, args.scenario, args.steps)
        print(f"## {side}: PYTHONPATH={src} ({time.perf_counter() - t:.1f} s wall)\n")
        table(res, args.top)
        print()
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
