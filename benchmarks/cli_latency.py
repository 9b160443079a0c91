"""How fast the command line answers: wall time of `anisocov --help`, `validate` and `show`
(each a fresh process, so interpreter start and imports count), median of N runs.

    python benchmarks/cli_latency.py            # 10 runs each
    python benchmarks/cli_latency.py --runs 20

Target (issue 15): each <= 0.3 s on the project's 2-core machine. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time

COMMANDS: dict[str, list[str]] = {
    "anisocov --help": ["--help"],
    "anisocov validate paper": ["validate", "paper"],
    "anisocov show paper": ["show", "paper"],
}


def wall(args: list[str], runs: int) -> list[float]:
    exe = shutil.which("anisocov")
    cmd = [exe, *args] if exe else [sys.executable, "-m", "anisocov.cli", *args]
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - t)
    return times


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    args = ap.parse_args(argv)
    wall(["--help"], 2)  # warm the file cache and the bytecode
    print(f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"median of {args.runs} fresh processes\n")
    print("| command | median [s] | min [s] | max [s] |")
    print("|---|---|---|---|")
    for name, cmd in COMMANDS.items():
        ts = wall(cmd, args.runs)
        print(f"| `{name}` | {statistics.median(ts):.3f} | {min(ts):.3f} | {max(ts):.3f} |")


if __name__ == "__main__":
    main()
