"""What writing a run's result costs: `RunResult.save` (result.nc and summary.json, each written
atomically: since issue 28 with fsync of the file and of the directory, and with the CF/ACDD
metadata) on the result of one short run, repeated; the median wall time.

    python benchmarks/result_write.py [--repeat 15] [--duration 120]

Run it under the old and the new tree in turn to pair the figures (the machine's speed
drifts), e.g.

    for i in 1 2 3; do for src in /work/main/src src; do
        PYTHONPATH=$src python benchmarks/result_write.py; done; done

Uses only the public API (`anisocov.run`, `RunResult.save`), so it runs on older commits too.
Target (issue 28): the fsync and the metadata add no more than 10 ms per run to the paper
scenario's write.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

TARGET_MS = 10.0
"""The most the fsync and metadata may add to one write (issue 28), in milliseconds."""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15, help="writes to time (default 15)")
    ap.add_argument("--duration", type=float, default=120.0, help="simulated s (default 120)")
    args = ap.parse_args(argv)
    import anisocov

    res = anisocov.run("paper", 0, [f"simulation.duration={args.duration:g}"])
    res.save(tempfile.mkdtemp(prefix="anisocov-write-warm-"))  # imports, netCDF4 first use
    times = []
    with tempfile.TemporaryDirectory(prefix="anisocov-write-", dir=os.getcwd()) as tmp:
        for k in range(args.repeat):
            out = Path(tmp) / f"r{k}"
            t0 = time.perf_counter()
            nc, _ = res.save(out)
            times.append(time.perf_counter() - t0)
        size = nc.stat().st_size
    src = Path(anisocov.__file__).resolve().parents[1]
    med = statistics.median(times) * 1e3
    print("| tree | scenario | file | writes | median [ms] | min [ms] | target |")
    print("|---|---|---|---|---|---|---|")
    print(f"| {src} | paper, {args.duration:g} s | {size / 1e6:.2f} MB | {args.repeat} | "
          f"{med:.1f} | {min(times) * 1e3:.1f} | new - old <= {TARGET_MS:g} ms |")  # fmt: skip
    print(f"machine: {platform.node()}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}; "
          f"python {platform.python_version()}; command: {' '.join(sys.argv)}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
