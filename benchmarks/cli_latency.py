"""How fast the command line answers: wall time of `anisocov --help`, `validate`, `show` and
(with --run) the whole `anisocov run paper`, each a fresh process, so interpreter start and
imports count; median of N runs.

    python benchmarks/cli_latency.py                          # 10 runs each
    python benchmarks/cli_latency.py --run --runs 5           # and `anisocov run` end to end
    python benchmarks/cli_latency.py --run --before /tmp/old/src   # before/after, interleaved

The command is the `anisocov` entry point installed beside this interpreter (not a shell shim
found on PATH: pyenv's shims add 0.2-0.3 s of bash before Python starts). `python -c pass` is
the floor that no command can go below. Python may write its bytecode cache (this project's VM
sets PYTHONDONTWRITEBYTECODE, which would recompile every module of anisocov on every start:
+0.1 s for validate, +0.4 s for run; a pip install or any first run writes it).

`--before SRC` runs every command a second time with PYTHONPATH=SRC (another checkout's
`src`), alternating the two so both see the same load (the `after` side imports anisocov as this
process's environment does: with PYTHONPATH=<this checkout>/src when the installed one is
another checkout; the header says which each side imports); both sides then start as
`python -c <the console script's body>`. `anisocov run` writes into a fresh temporary directory
each time, figures included, after one untimed run that fills numba's cache.

With --run it also prints, for each run, the phases `anisocov run` records in summary.json
(`phase_times_s`: setup, simulation, writing, figures), the whole command's wall time over its
simulation phase, the simulation's milliseconds per step and the CPU time of all the command's
processes (steadier than wall time on a shared machine, but blind to work done side by side);
and the cost of numba's first compiled call in a fresh process (`NUMBA_FIRST`: anisocov's
kernels imported, then the first call of a small cached kernel, `integrator.moved_agents`, which
loads numba's typing and lowering registries; and whether that imported scipy.linalg). Each side
of --before gets its own columns, the runs alternating.

Targets (issue 15): --help, validate and show <= 0.3 s, `anisocov run` <= 4 s; (issue 27, warm
numba cache) the simulation phase <= 1.0 s, numba's first compiled call <= 0.1 s, the whole
command <= 1.5 x its simulation phase; on the project's 2-core machine. Prints Markdown tables.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMMANDS: dict[str, list[str]] = {
    "python -c pass": [],
    "anisocov --help": ["--help"],
    "anisocov validate paper": ["validate", "paper"],
    "anisocov show paper": ["show", "paper"],
}
RUN = ["run", "paper"]  # as a user types it: the progress bar is drawn (to stderr)
PHASES = ("setup", "simulation", "writing", "figures")

#: Issue 27's targets for `anisocov run paper` with a warm cache, and the figures of the
#: project's 2-core machine before it (docs/performance.md, 2026-12-22).
TARGETS = (
    ("simulation phase [s]", "<= 1.0", "1.83-1.91"),
    ("numba first compiled call [s]", "<= 0.1", "0.35-0.4"),
    ("whole command / simulation phase", "<= 1.5", "1.9 (3.6 s / 1.91 s)"),
)

#: A fresh process: anisocov's kernels imported (numba with them), then the first call of a
#: small cached kernel timed; prints the seconds and whether scipy.linalg got imported.
NUMBA_FIRST = """
import sys, time
import numpy as np
from anisocov.kernels import integrator
before, after = np.zeros((4, 3)), np.ones((4, 3))
t = time.perf_counter()
integrator.moved_agents(before, after)
first = time.perf_counter() - t
print(first, int("scipy.linalg" in sys.modules))
"""


def entry_point() -> list[str]:
    """The installed `anisocov` script of this interpreter, or `python -m anisocov.cli`."""
    beside = Path(sys.executable).with_name("anisocov")
    if beside.is_file():
        return [str(beside)]
    exe = shutil.which("anisocov")
    return [exe] if exe else [sys.executable, "-m", "anisocov.cli"]


#: The console script's body, for a checkout given by --before (whose entry point may differ:
#: `console` since issue 15, `main` before it).
SCRIPT = "import sys; from anisocov import cli; sys.exit(getattr(cli, 'console', cli.main)())"


def child_env(src: str | None) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # as on a user's machine: bytecode is cached
    if src is not None:
        env["PYTHONPATH"] = src
    return env


def once(args: list[str], src: str | None) -> tuple[float, dict[str, float]]:
    """Wall time [s] of one fresh process of the command, and (for `run`) the phases its
    summary.json records (`phase_times_s`, with `steps`) and `cpu`, the CPU time [s] (user and
    system) of the command's processes: the run, its output worker and the worker's forked
    copy, each waited for by its parent, so counted in this process's children's usage."""
    if not args:
        cmd = [sys.executable, "-c", "pass"]
    elif src is not None:
        cmd = [sys.executable, "-c", SCRIPT, *args]
    else:
        cmd = [*entry_point(), *args]
    phases: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        if args[:1] == ["run"]:
            cmd = [*cmd, "--out", str(out)]
        used = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        subprocess.run(
            cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            env=child_env(src),
        )  # fmt: skip
        wall = time.perf_counter() - t
        now = resource.getrusage(resource.RUSAGE_CHILDREN)
        if args[:1] == ["run"]:
            summary = json.loads((out / "summary.json").read_text())
            phases = dict(summary.get("phase_times_s", {}))
            phases["steps"] = float(summary["steps"])
            phases["cpu"] = now.ru_utime - used.ru_utime + now.ru_stime - used.ru_stime
    return wall, phases


def numba_first(src: str | None) -> tuple[float, bool]:
    """numba's first compiled call in a fresh process [s] (`NUMBA_FIRST`), and whether it
    imported scipy.linalg."""
    done = subprocess.run(
        [sys.executable, "-c", NUMBA_FIRST], check=True, capture_output=True, text=True,
        env=child_env(src),
    )  # fmt: skip
    first, scipy_linalg = done.stdout.split()
    return float(first), scipy_linalg == "1"


def _cell(ts: list[float], digits: int = 3) -> str:
    return f"{statistics.median(ts):.{digits}f} ({min(ts):.{digits}f}-{max(ts):.{digits}f})"


def run_tables(sides: dict[str, str | None], runs: int) -> None:
    """`anisocov run paper`, the sides alternating: one row per run and side (wall time, the
    phases of summary.json, total / simulation, ms per step), the medians, numba's first
    call, and the targets beside the medians."""
    print("\n`anisocov run paper` (600 s, figures), each run a fresh process:\n")
    print("| run | side | whole [s] | " + " | ".join(f"{p} [s]" for p in PHASES)
          + " | whole / simulation | ms per step | CPU, all processes [s] |")  # fmt: skip
    print("|---|---|" + "---:|" * (len(PHASES) + 4))
    got: dict[str, dict[str, list[float]]] = {side: {} for side in sides}
    for k in range(runs):
        for side, src in sides.items():
            wall, ph = once(RUN, src)
            sim = ph.get("simulation", float("nan"))
            row = {"whole": wall, **{p: ph.get(p, float("nan")) for p in PHASES}}
            row["ratio"] = wall / sim
            row["ms_step"] = 1e3 * sim / ph.get("steps", float("nan"))
            row["cpu"] = ph["cpu"]
            for key, v in row.items():
                got[side].setdefault(key, []).append(v)
            cells = " | ".join(f"{v:.3f}" if key != "ratio" else f"{v:.2f}"
                               for key, v in row.items())  # fmt: skip
            print(f"| {k + 1} | {side} | {cells} |", flush=True)
    firsts: dict[str, list[float]] = {side: [] for side in sides}
    scipy_seen: dict[str, bool] = {side: False for side in sides}
    for _ in range(runs):
        for side, src in sides.items():
            first, seen = numba_first(src)
            firsts[side].append(first)
            scipy_seen[side] |= seen
    print("\nMedians (min-max):\n")
    print("| quantity | " + " | ".join(sides) + " |")
    print("|---|" + "---|" * len(sides))
    names = {"whole": "whole command [s]", **{p: f"{p} [s]" for p in PHASES}}
    names |= {"ratio": "whole / simulation", "ms_step": "simulation, ms per step"}
    names |= {"cpu": "CPU time of the command's processes [s]"}
    for key, name in names.items():
        print(f"| {name} | " + " | ".join(_cell(got[s][key]) for s in sides) + " |")
    print("| numba first compiled call, fresh process [s] | "
          + " | ".join(f"{_cell(firsts[s])}, scipy.linalg "
                       f"{'imported' if scipy_seen[s] else 'not imported'}" for s in sides)
          + " |")  # fmt: skip
    now = {
        "simulation phase [s]": statistics.median(got["after"]["simulation"]),
        "numba first compiled call [s]": statistics.median(firsts["after"]),
        "whole command / simulation phase": statistics.median(got["after"]["ratio"]),
    }
    print("\nIssue 27's targets (this checkout, `after`):\n")
    print("| quantity | target | before issue 27 | today |")
    print("|---|---|---|---|")
    for name, target, before in TARGETS:
        print(f"| {name} | {target} | {before} | {now[name]:.2f} |")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--run", action="store_true", help="also time `anisocov run paper`")
    ap.add_argument("--before", metavar="SRC", help="another checkout's src, run alternately")
    args = ap.parse_args(argv)
    sides: dict[str, str | None] = {"after": None}
    if args.before:
        sides = {"before": args.before, "after": None}
    for src in sides.values():  # warm the file cache, the bytecode and numba's cache
        once(["--help"], src)
        if args.run:
            once(RUN, src)
    load = os.getloadavg()[0]
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    print(f"{machine}, load average {load:.2f} at the start; median of {args.runs} runs")
    for side, src in sides.items():  # the `after` side is what PYTHONPATH (or the install) gives
        where = subprocess.run(
            [sys.executable, "-c", "import anisocov; print(anisocov.__file__)"],
            check=True, capture_output=True, text=True, env=child_env(src),
        ).stdout.strip()  # fmt: skip
        print(f"{side}: {where}")
    print()
    head = " | ".join(f"{side} median [s] (min-max)" for side in sides)
    print(f"| command | {head} |")
    print("|---|" + "---|" * len(sides))
    for name, cmd in COMMANDS.items():
        times: dict[str, list[float]] = {side: [] for side in sides}
        for _ in range(args.runs):
            for side, src in sides.items():
                times[side].append(once(cmd, src)[0])
        cells = " | ".join(_cell(ts) for ts in times.values())
        print(f"| `{name}` | {cells} |", flush=True)
    if args.run:
        run_tables(sides, args.runs)
    print(f"\nload average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
