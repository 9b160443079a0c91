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
`src`), alternating the two so both see the same load; both sides then start as
`python -c <the console script's body>`. `anisocov run` writes into a fresh temporary directory
each time, figures included, after one untimed run that fills numba's cache.

Targets (issue 15): --help, validate and show <= 0.3 s, `anisocov run` <= 4 s, on the
project's 2-core machine. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import platform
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


def once(args: list[str], src: str | None) -> float:
    if not args:
        cmd = [sys.executable, "-c", "pass"]
    elif src is not None:
        cmd = [sys.executable, "-c", SCRIPT, *args]
    else:
        cmd = [*entry_point(), *args]
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # as on a user's machine: bytecode is cached
    if src is not None:
        env["PYTHONPATH"] = src
    with tempfile.TemporaryDirectory() as tmp:
        if args[:1] == ["run"]:
            cmd = [*cmd, "--out", str(Path(tmp) / "out")]
        t = time.perf_counter()
        subprocess.run(
            cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env
        )
        return time.perf_counter() - t


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--run", action="store_true", help="also time `anisocov run paper`")
    ap.add_argument("--before", metavar="SRC", help="another checkout's src, run alternately")
    args = ap.parse_args(argv)
    commands = dict(COMMANDS)
    if args.run:
        commands["anisocov run paper (600 s, figures)"] = RUN
    sides: dict[str, str | None] = {"after": None}
    if args.before:
        sides = {"before": args.before, "after": None}
    for src in sides.values():  # warm the file cache, the bytecode and numba's cache
        once(["--help"], src)
        if args.run:
            once(RUN, src)
    load = os.getloadavg()[0]
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    print(f"{machine}, load average {load:.2f} at the start; median of {args.runs} runs\n")
    head = " | ".join(f"{side} median [s] (min-max)" for side in sides)
    print(f"| command | {head} |")
    print("|---|" + "---|" * len(sides))
    for name, cmd in commands.items():
        times: dict[str, list[float]] = {side: [] for side in sides}
        for _ in range(args.runs):
            for side, src in sides.items():
                times[side].append(once(cmd, src))
        cells = " | ".join(
            f"{statistics.median(ts):.3f} ({min(ts):.3f}-{max(ts):.3f})" for ts in times.values()
        )
        print(f"| `{name}` | {cells} |", flush=True)


if __name__ == "__main__":
    main()
