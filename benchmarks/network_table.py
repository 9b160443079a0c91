"""What the network does to coverage (issue 29 item 5, docs/network.md): T(90 %), T(99 %),
safety and bytes sent for the paper policy and `ours` on the paper scenario, under network
delay, loss and range (the `[network]` section, `world/network.py`), against the one-process
`own` and `shared` memories. One command, one Markdown table stamped with the commit:

    python benchmarks/network_table.py                          # 10 seeds, 2 workers
    python benchmarks/network_table.py --seeds 3 --output /tmp/net.md

One sweep (`anisocov.sweep`) per condition, policy x seeds, all on one local cluster of
--workers processes: the memory baselines `own` and `shared`, then the network conditions.
Every run stops at 99 % covered (`simulation.stop_at_covered`) or at --duration.
"Unlimited" range is given as 1e6 m, beyond the 21.2 m diagonal of the domain (the same runs
as leaving it unset). Times: median (q25–q75) over the seeds, never as io/statistics.py has
it (later than every time); safety as `anisocov compare` reports it (closest approach min /
median, the median of guard-limited steps) plus the steps with a pair closer than r summed
over the runs; bytes: a message counted once (a broadcast), per agent and simulated second.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from anisocov import load_scenario, sweep
from anisocov.io.statistics import time_cell, time_summary

POLICIES = ("paper", "ours")
UNLIMITED = 1e6
NO_DIVISION = "shared memory, no division (ours share = 1)"


def conditions(big_r: float) -> list[tuple[str, dict[str, float]]]:
    """(label, network keys) of each network condition; R: the scenario's sensing range."""

    def net(delay: float = 0.0, loss: float = 0.0, rng: float = UNLIMITED, period: float = 0.05):
        return {"network.delay": delay, "network.loss": loss, "network.range": rng,
                "network.period": period}  # fmt: skip

    return [
        ("perfect: delay 0, loss 0, range unlimited", net()),
        ("delay 0.05 s", net(delay=0.05)),
        ("delay 0.2 s", net(delay=0.2)),
        ("loss 0.1", net(loss=0.1)),
        ("loss 0.3", net(loss=0.3)),
        (f"range R = {big_r:g} m", net(rng=big_r)),
        (f"range 2R = {2 * big_r:g} m", net(rng=2 * big_r)),
        ("perfect, period 0.5 s", net(period=0.5)),
    ]


def commit() -> str:
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty"], capture_output=True, text=True,
            cwd=Path(__file__).resolve().parent, check=True,
        )  # fmt: skip
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def run_sweeps(args: argparse.Namespace, where: Path) -> tuple[Any, list[str]]:
    """One sweep per condition (policy x seeds), all on one local cluster of --workers
    processes; returns the runs (one table, a `condition` column) and the conditions' order."""
    from dask.distributed import Client, LocalCluster

    conds = conditions(load_scenario("paper").sensing.radius)
    base_set = [f"simulation.duration={args.duration:g}", "simulation.stop_at_covered=0.99"]
    plans = [(f"{m} memory, one process", [f"coverage.memory={m}"], POLICIES)
             for m in ("own", "shared")]  # fmt: skip
    # ours divides the uncovered mass only under shared memory (it reads every pose): the
    # shared run without the division separates what the network changes from what it does
    plans.append((NO_DIVISION, ["coverage.memory=shared", "policy.ours.share=1.0"], ("ours",)))
    plans += [(label, [f"{k}={v!r}" for k, v in keys.items()], POLICIES) for label, keys in conds]
    tables = []
    with (
        LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True) as cluster,
        Client(cluster) as client,
    ):
        for k, (label, sets, policies) in enumerate(plans):
            spec = {"name": label, "base": "paper", "set": [*base_set, *sets],
                    "seeds": {"start": 0, "stop": args.seeds},
                    "vary": {"policy.name": list(policies)}}  # fmt: skip
            table = sweep(spec, where / f"c{k}", scheduler=client, progress=not args.quiet)
            tables.append(table.assign(condition=label))
    import pandas as pd

    return pd.concat(tables, ignore_index=True), [label for label, _, _ in plans]


def row(sub: Any, policy: str, condition: str) -> str:
    ok = sub[sub["status"] == "ok"]
    failed = len(sub) - len(ok)
    t90 = time_cell(time_summary(ok["time_to_0.9"].astype(float)))
    t99 = time_cell(time_summary(ok["time_to_0.99"].astype(float)))
    d = ok["min_pair_distance"].astype(float).to_numpy()
    guard = ok["steps_guard_limited"].astype(float).median()
    below = int(ok["steps_below_safety_radius"].astype(float).sum())
    col = "network_bytes_per_agent_second"
    bps = ok[col].astype(float).median() if col in ok else math.nan
    bytes_text = "–" if not np.isfinite(bps) else f"{bps / 1e3:.0f}"
    return (
        f"| {policy} | {condition} | {len(ok)}{f' ({failed} failed)' if failed else ''} "
        f"| {t90} | {t99} | {np.nanmin(d):.3f} / {np.nanmedian(d):.3f} | {guard:.0f} | {below} "
        f"| {bytes_text} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default 10)")
    ap.add_argument("--workers", type=int, default=2, help="sweep processes (default 2)")
    ap.add_argument("--duration", type=float, default=300.0, help="longest run [s] (300)")
    ap.add_argument("--output", default="network_table.md", help="where the table is written")
    ap.add_argument("--keep", help="keep the sweeps' directories here (default: a temp dir)")
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    args = ap.parse_args()
    started = time.perf_counter()
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        where = Path(args.keep) if args.keep else Path(tmp)
        runs, order = run_sweeps(args, where)
    wall = time.perf_counter() - started
    lines = [
        f"Paper scenario, seeds 0–{args.seeds - 1}, stop at 99 % covered or {args.duration:g} s; "
        f"commit {commit()}; {platform.machine()} {os.cpu_count()} CPUs, "
        f"{args.workers} workers, load {load[0]:.2f} at the start; {wall:.0f} s wall; "
        f"`{' '.join([Path(sys.executable).name, *sys.argv])}`.",
        "",
        "| policy | condition | runs | T(90 %) [s] | T(99 %) [s] | min pair distance [m] "
        "min / median | guard-limited steps | steps below r | kB per agent-second |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for policy in POLICIES:
        for condition in order:
            sub = runs[(runs["policy.name"] == policy) & (runs["condition"] == condition)]
            if sub.empty:  # a condition run for the other policy only
                continue
            lines.append(row(sub, policy, condition))
    text = "\n".join(lines) + "\n"
    print(text)
    Path(args.output).write_text(text, encoding="utf-8")
    print(f"written to {args.output}")


if __name__ == "__main__":
    main()
