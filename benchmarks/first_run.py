"""The first `anisocov run` after a fresh install: numba compiles the kernels it needs (issue 27).

Each round gives every side an EMPTY numba cache (a new temporary `NUMBA_CACHE_DIR`, which
numba's `cache=True` kernels write to instead of `__pycache__` beside the sources), runs the
command once cold (compiling) and once warm (loading that cache), each in a fresh process, end
to end as a user types it (figures drawn, into a new `--out`). Wall time and the CPU time of the
process and its children (the output worker, the compile helpers) are reported, medians of
`--runs` rounds; the kernels the cold run wrote into the cache are counted, which also checks
that the cache directory is honoured (a kernel that wrote elsewhere would load warm from there:
a count of 0 or a warm run as slow as the cold one says so).

    python benchmarks/first_run.py                           # paper, 3 rounds
    python benchmarks/first_run.py --before /work/main/src   # paired with another checkout
    python benchmarks/first_run.py --cases paper,obstacles,compare --runs 3
    python benchmarks/first_run.py --halves --cases paper,obstacles  # the warm-up's two halves

`--halves` measures what the cold run's warm-up (`sim.warmup`, this checkout only) does on an
idle 2-core machine: in a fresh process with an empty cache, the CPU time of each half in its
own forked copy (the two at once, as `anisocov run` does), and in another fresh process with
an empty cache the CPU time of both halves in one copy (what one process compiles alone). On
an idle machine the compile takes the longer half's time; on a loaded one (other sessions'
processes on the same cores, Linux's autogroup scheduling) the session's share of the CPU
does not grow with its processes, so the wall times of the main table show little of it.

`--before SRC` runs every case a second time with PYTHONPATH=SRC, alternating the two sides
(and which goes first) round by round, so both see the same load. Cases: `paper` and
`obstacles` are `anisocov run NAME`; `compare` is `anisocov compare paper --seeds 1 --policies
paper,lawnmower --workers 1 --no-figures` (a compare-style run: two policies in a worker).

Target (issue 27, target 1): the cold `anisocov run paper` <= 8 s on the project's 2-core
machine (22.5 s at the start of issue 27; the warm run 3.6 s). Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

#: The console script's body, for any checkout on PYTHONPATH.
SCRIPT = "import sys; from anisocov import cli; sys.exit(getattr(cli, 'console', cli.main)())"

CASES: dict[str, list[str]] = {
    "paper": ["run", "paper"],
    "obstacles": ["run", "obstacles"],
    "compare": [
        "compare",
        "paper",
        "--seeds",
        "1",
        "--policies",
        "paper,lawnmower",
        "--workers",
        "1",
        "--no-figures",
        "--quiet",
    ],
}
TARGET_S = 8.0
BASELINE_S = 22.5  # the cold `anisocov run paper` when issue 27 was opened


def once(args: list[str], src: str | None, cache: Path, tmp: Path) -> tuple[float, float]:
    """(wall [s], CPU [s] of the process and its children) of one `anisocov ARGS --out ...`."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # as on a user's machine: bytecode is cached
    env["NUMBA_CACHE_DIR"] = str(cache)
    env["MPLBACKEND"] = "Agg"
    if src is not None:
        env["PYTHONPATH"] = src
    out = tempfile.mkdtemp(dir=tmp)
    cmd = [sys.executable, "-c", SCRIPT, *args, "--out", str(Path(out) / "o")]
    before = os.times()
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    wall = time.perf_counter() - t
    after = os.times()
    cpu = (after.children_user - before.children_user) + (
        after.children_system - before.children_system
    )
    return wall, cpu


HALVES = """
import json, os, sys, time
from anisocov import load_scenario
from anisocov.sim import warmup
from anisocov.sim.simulation import Simulation

sim = Simulation(load_scenario(sys.argv[1], []), None)
works = [[h] for h in warmup.HALVES] if sys.argv[2] == "apart" else [list(warmup.HALVES)]
t, pids, cpu = time.perf_counter(), [], []
if hasattr(warmup, "load_registries"):  # as warm_kernels does before forking
    warmup.load_registries()
for ws in works:
    pid = os.fork()
    if pid == 0:
        try:
            for w in ws:
                w(sim)
        finally:
            os._exit(0)
    pids.append(pid)
for pid in pids:
    ru = os.wait4(pid, 0)[2]
    cpu.append(ru.ru_utime + ru.ru_stime)
print(json.dumps({"cpu": cpu, "wall": time.perf_counter() - t}))
"""


def halves(scenario: str, how: str, src: str) -> dict[str, Any]:
    """{"cpu": [s] of each forked copy, "wall": [s] until both ended} of the warm-up's halves
    of `scenario`, `how` = "apart" (two copies at once) or "together" (one copy, in turn),
    in a fresh process with an empty numba cache."""
    import json

    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "cache"), PYTHONPATH=src)
        out = subprocess.run([sys.executable, "-c", HALVES, scenario, how], env=env,
                             check=True, capture_output=True, text=True)  # fmt: skip
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def halves_table(cases: list[str], runs: int, src: str) -> None:
    """Print the --halves table (medians of `runs`)."""
    print(
        "| scenario | one process, both halves: CPU [s] | first half CPU [s] | second half "
        "CPU [s] | the longer (idle 2 cores: the compile's wall) [s] | wall now [s] |"
    )
    print("|---|---|---|---|---|---|")
    for case in cases:
        name = CASES[case][1] if CASES[case][0] == "run" else "paper"
        one, a, b, walls = [], [], [], []
        for _ in range(runs):
            together = halves(name, "together", src)
            apart = halves(name, "apart", src)
            one.append(float(together["cpu"][0]))
            second, first = apart["cpu"]  # HALVES: (second_half, first_half)
            a.append(float(first))
            b.append(float(second))
            walls.append(float(apart["wall"]))
        longer = [max(x, y) for x, y in zip(a, b, strict=True)]
        print(f"| {name} | {cell(one)} | {cell(a)} | {cell(b)} | {cell(longer)} | "
              f"{cell(walls)} |", flush=True)  # fmt: skip


def kernels_cached(cache: Path) -> int:
    """Index files (one per compiled function) numba wrote under `cache`."""
    return sum(1 for _ in cache.rglob("*.nbi"))


def cell(xs: list[float]) -> str:
    return f"{statistics.median(xs):.2f} ({min(xs):.2f}-{max(xs):.2f})"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="rounds (medians of these)")
    ap.add_argument("--cases", default="paper", help=f"comma-separated, of {', '.join(CASES)}")
    ap.add_argument("--before", metavar="SRC", help="another checkout's src, run alternately")
    ap.add_argument("--halves", action="store_true", help="time the warm-up's halves instead")
    args = ap.parse_args(argv)
    cases = args.cases.split(",")
    for c in cases:
        if c not in CASES:
            ap.error(f"--cases: unknown case {c!r}; allowed: {', '.join(CASES)}")
    if args.runs < 1:
        ap.error(f"--runs must be at least 1, not {args.runs}")
    here = str(Path(__file__).resolve().parents[1] / "src")
    sides: dict[str, str] = {"after": here}
    if args.before:
        sides = {"before": args.before, "after": here}
    cpu = platform.processor() or platform.machine()
    print(f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"load average {os.getloadavg()[0]:.2f} at the start; medians of {args.runs} rounds "
          f"(min-max), each side with an empty NUMBA_CACHE_DIR\n")  # fmt: skip
    if args.halves:
        print(f"- PYTHONPATH={here}; scenario with an empty NUMBA_CACHE_DIR per process\n")
        halves_table(cases, args.runs, here)
        print(f"\nload average {os.getloadavg()[0]:.2f} at the end")
        return
    for side, src in sides.items():
        print(f"- {side}: PYTHONPATH={src}")
    print(
        f"- command: python -c '<console script>' ARGS --out NEW_DIR "
        f"(target: cold `run paper` <= {TARGET_S:g} s; {BASELINE_S:g} s when issue 27 opened)\n"
    )
    print(
        "| case | side | cold wall [s] | cold CPU [s] | warm wall [s] | warm CPU [s] "
        "| kernels cached | target |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for case in cases:
        res: dict[str, dict[str, list[float]]] = {
            s: {"cw": [], "cc": [], "ww": [], "wc": [], "n": []} for s in sides
        }
        for r in range(args.runs):
            order = list(sides.items())
            if r % 2:
                order.reverse()
            for side, src in order:
                with tempfile.TemporaryDirectory() as tmp:
                    cache = Path(tmp) / "numba-cache"
                    cw, cc = once(CASES[case], src, cache, Path(tmp))
                    n = kernels_cached(cache)
                    ww, wc = once(CASES[case], src, cache, Path(tmp))
                d = res[side]
                for k, v in (("cw", cw), ("cc", cc), ("ww", ww), ("wc", wc), ("n", n)):
                    d[k].append(v)
        for side, d in res.items():
            target = f"<= {TARGET_S:g} s" if case == "paper" else "-"
            n = int(statistics.median(d["n"]))
            print(f"| {case} | {side} | {cell(d['cw'])} | {cell(d['cc'])} | {cell(d['ww'])} | "
                  f"{cell(d['wc'])} | {n} | {target} |", flush=True)  # fmt: skip
    print(f"\nload average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
