"""Speed and scale: the table of docs/performance.md (issue 5 cases a-c, issue 16 case e).

Each case runs in a fresh process (so peak memory is its own), after one warm-up run that
compiles the numba kernels, `--repeats` times; the table gives medians.

  (a) the `paper` scenario, 600 s at dt = 0.05 s on a 0.1 m grid (whole-run wall time);
  (b) 100 agents in a 100 m square, 0.1 m grid (ms per step over a short run);
  (c) 1,000 agents in a 300 m square, 0.1 m grid, shared Q (ms per step over a short run);
  (e) 10,000 agents in a 1 km square, 0.25 m grid (16 M cells), shared Q (ms per step over
      8 steps; the curve over N is benchmarks/scaling.py);
  (p) case (a) with a priority map C*(p) (a Gaussian hot spot and a low zone): the map path
      of the kernels (docs/priority.md).

    python benchmarks/performance.py                    # all cases, 3 repeats
    python benchmarks/performance.py --cases a --repeats 5
    python benchmarks/compare_irsim.py                  # case (d), side by side with IR-SIM

Before/after on a machine whose speed drifts: `--checkouts DIR [DIR ...] --rounds R` runs every
case once per checkout (a git worktree of another commit, or its `src`), the checkouts
alternating, R rounds, each child with PYTHONPATH set to that checkout's `src`, and prints one
median per round for each (the table of docs/performance.md, "Round four"):

    python benchmarks/performance.py --cases a b c --repeats 2 --rounds 3 \
        --checkouts . /tmp/base-fa50 /tmp/base-0075

On a machine shared with other jobs, wall times of the parallel kernels wait on descheduled
threads; `NUMBA_NUM_THREADS=1 ... --checkouts A B --cpu` adds each run's process CPU time per
step ("cpu", the loop alone, as `wall_time_s`), which other jobs move far less (issue 27).
"""

from __future__ import annotations

import argparse
import gc
import multiprocessing as mp
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

CASES: dict[str, tuple[str, list[str]]] = {
    "a": ("paper scenario, 600 s, 4 agents, 15 m square", []),
    "b": (
        "100 agents, 100 m square, 20 s",
        [
            "agents.count=100",
            "domain.width=100",
            "domain.height=100",
            "simulation.duration=20",
            "simulation.snapshot_times=[0, 20]",
            "simulation.checkpoints=[20]",
        ],
    ),
    "c": (
        "1,000 agents, 300 m square, shared Q, 5 s",
        [
            "agents.count=1000",
            "domain.width=300",
            "domain.height=300",
            "simulation.duration=5",
            "simulation.record_every=10",
            "simulation.snapshot_times=[0, 5]",
            "simulation.checkpoints=[5]",
            "coverage.memory=shared",
        ],
    ),
    "e": (
        "10,000 agents, 1 km square, 0.25 m cells, shared Q, 0.4 s",
        [
            "agents.count=10000",
            "domain.width=1000",
            "domain.height=1000",
            "domain.cell=0.25",
            "simulation.duration=0.4",
            "simulation.record_every=10",
            "simulation.snapshot_times=[0.4]",
            "simulation.checkpoints=[0.4]",
            "coverage.memory=shared",
        ],
    ),
    "p": (
        "paper scenario with a priority map, 600 s",
        [
            'priority.presets=[{kind="gaussian",x=4.0,y=11.0,sigma=1.5,peak=2.0},'
            '{kind="zone",x0=9.0,y0=0.0,x1=15.0,y1=5.0,level=0.3}]'
        ],
    ),
}

TARGETS: dict[str, tuple[float | None, float | None, str]] = {
    "a": (0.10, None, "issue 16"),
    "b": (1.8, None, "issue 27"),
    "c": (18.0, 1000.0, "issue 27"),
    "e": (60.0, None, "issue 27"),
    "p": (None, None, ""),
}
"""Per case: (target ms per step, target peak memory [MB], the issue that set them); None: none."""


def _target(case: str) -> str:
    """The case's targets as the tables print them ("<= 1.8 ms (issue 27)"), or "-"."""
    ms, mb, issue = TARGETS[case]
    parts = ([f"<= {ms:g} ms"] if ms is not None else []) + (
        [f"<= {mb:,.0f} MB"] if mb is not None else []
    )
    return f"{', '.join(parts)} ({issue})" if parts else "-"


def _met(case: str, ms: float, mb: float) -> str:
    """ "yes" / "no" for a measured median and peak against the case's targets ("-": none)."""
    t_ms, t_mb, _ = TARGETS[case]
    if t_ms is None and t_mb is None:
        return "-"
    ok = (t_ms is None or ms <= t_ms) and (t_mb is None or mb <= t_mb)
    return "yes" if ok else "no"


def _child(case: str, repeats: int, queue: Any, src: str | None = None) -> None:
    if src is not None:  # spawn gives the child the parent's sys.path, whatever PYTHONPATH says
        sys.path.insert(0, src)
    from anisocov import load_scenario
    from anisocov.sim.simulation import Simulation

    overrides = CASES[case][1]
    warm = "simulation.duration=0.1" if case == "e" else "simulation.duration=0.5"
    Simulation(load_scenario("paper", [*overrides, warm]), 0).run()
    walls, per_step, cpu_step, kernels = [], [], [], set()
    for rep in range(repeats):
        sim = Simulation(load_scenario("paper", overrides), rep)
        start = time.perf_counter()
        cpu = time.process_time()
        sim.advance()  # what `run` does: advance, then the result
        cpu = time.process_time() - cpu
        res = sim.partial_result()
        wall = time.perf_counter() - start
        walls.append(wall)
        per_step.append(1e3 * res.summary["wall_time_s"] / res.summary["steps"])
        cpu_step.append(1e3 * cpu / res.summary["steps"])
        kernels.add(res.summary["kernel"])
        del sim, res  # the peak is one run's: not this run's and the next one's together
        gc.collect()
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    queue.put(
        {"walls": walls, "per_step": per_step, "cpu_step": cpu_step, "peak_mb": peak_mb,
         "kernel": kernels}
    )  # fmt: skip


def run_case(case: str, repeats: int, src: str | None = None) -> dict[str, Any]:
    """One case in a fresh process; src: the `src` folder it imports anisocov from (None: this
    interpreter's anisocov)."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    saved = os.environ.get("PYTHONPATH")
    if src is not None:  # the spawned interpreter reads it at start
        os.environ["PYTHONPATH"] = src
    try:
        proc = ctx.Process(target=_child, args=(case, repeats, queue, src))
        proc.start()
    finally:
        if saved is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = saved
    out = queue.get()
    proc.join()
    return dict(out)


def _src_of(checkout: str) -> str:
    """The `src` folder of a checkout (given as its root or as its `src`), absolute."""
    path = Path(checkout).resolve()
    src = path if (path / "anisocov").is_dir() else path / "src"
    if not (src / "anisocov" / "__init__.py").is_file():
        raise SystemExit(f"--checkouts: {checkout!r} has no src/anisocov (give a checkout's root)")
    return str(src)


def compare(
    cases: list[str], repeats: int, rounds: int, checkouts: list[str], cpu: bool = False
) -> None:
    """`--checkouts`: each case for each checkout in turn, `rounds` times; one median each
    (cpu: and the CPU time per step beside it, `--cpu`)."""
    srcs = [_src_of(c) for c in checkouts]
    names = [_describe(s) for s in srcs]
    got: dict[tuple[str, int], list[str]] = {}
    for r in range(rounds):
        for case in cases:
            for k, src in enumerate(srcs):
                res = run_case(case, repeats, src)
                got.setdefault((case, k), []).append(
                    f"{statistics.median(res['per_step']):.3f}"
                    + (f" [cpu {statistics.median(res['cpu_step']):.3f}]" if cpu else "")
                    + (f" ({res['peak_mb']:.0f} MB)" if case in ("c", "e") else "")
                )
                print(
                    f"round {r + 1}, ({case}), {names[k]}: {got[(case, k)][-1]} "
                    f"(load {os.getloadavg()[0]:.2f}, {time.strftime('%H:%M:%S')})",
                    flush=True,
                )
    print("\n| case | target | " + " | ".join(names) + " |")
    print("|---|---|" + "---|" * len(names))
    for case in cases:
        cells = [", ".join(got[(case, k)]) for k in range(len(srcs))]
        print(f"| ({case}) {CASES[case][0]} | {_target(case)} | " + " | ".join(cells) + " |")
    print(
        "\nOne median per round; the rounds of each case alternate the checkouts in the order "
        "given."
    )


def _describe(src: str) -> str:
    """The commit a `src` folder belongs to (its short hash), or the folder."""
    try:
        out = subprocess.run(
            ["git", "-C", src, "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
            check=True,
        )  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return src
    return out.stdout.strip()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--checkouts", nargs="*", default=None, help="checkouts to alternate")
    ap.add_argument("--rounds", type=int, default=1, help="rounds of --checkouts")
    ap.add_argument(
        "--cpu", action="store_true",
        help="--checkouts: also the process CPU time per step [ms] (with NUMBA_NUM_THREADS=1 "
        "the figure least moved by other jobs on a shared machine)",
    )  # fmt: skip
    args = ap.parse_args()
    bad = [c for c in args.cases if c not in CASES]
    if bad:
        raise SystemExit(f"--cases: unknown {bad}; the cases are {sorted(CASES)}")
    print(
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; load average at start "
        f"{os.getloadavg()[0]:.2f}; NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'all')}"
        f"; {args.repeats} repeats per case (medians)\nCommand: {' '.join(sys.argv)}\n"
    )
    if args.checkouts:
        compare(args.cases, args.repeats, args.rounds, args.checkouts, args.cpu)
        return
    print(
        "| case | what | target | ms per step | whole run [s] | peak memory [MB] | met? | kernel |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for case in args.cases:
        r = run_case(case, args.repeats)
        ms = statistics.median(r["per_step"])
        print(
            f"| ({case}) | {CASES[case][0]} | {_target(case)} | {ms:.3f} "
            f"(min {min(r['per_step']):.3f}) | {statistics.median(r['walls']):.2f} | "
            f"{r['peak_mb']:.0f} | {_met(case, ms, r['peak_mb'])} | "
            f"{', '.join(sorted(r['kernel']))} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
