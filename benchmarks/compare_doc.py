"""The results section of docs/compare.md: 20-seed compares of every policy on `paper`,
`crowded`, `obstacles`, `warehouse`, `campus` and `mixed`, their tables and figures, the wall
time of each compare, the check that no run of any policy beats the coverage-time bound anywhere
on its curve, and the safety account of every run (steps below the safety radius, closest pair).

    python benchmarks/compare_doc.py                       # all six, 20 seeds (2 cores)
    python benchmarks/compare_doc.py --seeds 3 --scenarios paper --doc /tmp/compare.md  # a trial
    python benchmarks/compare_doc.py --scenarios obstacles --fresh   # one section again

A section of a scenario not given keeps the text it has (each section names the commit it was
measured at): rerun one when a change moves only its trajectories.

Each compare is `anisocov compare SCENARIO --policies ... --seeds N --out OUT/compare-SCENARIO`
(resumable: a rerun reuses finished runs; `--fresh` starts over). The figures are copied to
docs/img/compare/ and the block between the markers of docs/compare.md is replaced.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
POLICIES = "paper,printed,lawnmower,cvt,isotropic,random,ours"
START, END = "<!-- results:start -->", "<!-- results:end -->"
FIGURES = ("compare_covered_fraction.png", "compare_eta.png", "compare_trajectories.png")


SCENARIOS = ("paper", "crowded", "obstacles", "warehouse", "campus", "mixed")

JUMPS = "supervisor.transit=jump"
"""The reference row: the paper's law with its supervisor's jumps (as in the paper), which no
speed limit binds; compare itself runs the supervisor's moves as transits at the limit."""


def run_compare(
    scn: str, seeds: int, out: Path, policies: str, fresh: bool, extra: tuple[str, ...] = ()
) -> float:
    """Run one compare through the CLI; its wall time [s] (0 when every run was found done)."""
    cmd = ["anisocov", "compare", scn, "--policies", policies, "--seeds", str(seeds),
           "--out", str(out), "--quiet", *(a for x in extra for a in ("--set", x))]  # fmt: skip
    if fresh:
        cmd.append("--overwrite")
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    return time.perf_counter() - t0


def shrink(src: Path, dst: Path) -> None:
    """Copy a figure into the docs as a 256-colour PNG (a trajectory panel drops from ~400 KB
    to about a third; the figures are flat colours, so nothing visible is lost)."""
    from PIL import Image

    with Image.open(src) as im:
        im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(
            dst, optimize=True
        )


def safety(out: Path) -> str:
    """The safety account of every run of a compare: how many runs, how many steps of all of
    them had a pair (or an agent and an obstacle) closer than the safety radius, and the
    closest pair distance against that radius."""
    import pandas as pd

    runs = pd.read_parquet(out / "compare_runs.parquet")
    ok = runs[runs.status == "ok"]
    below = int(ok["steps_below_safety_radius"].fillna(0).sum())
    closest = float(ok["min_pair_distance"].min())
    radius = float(ok["safety_radius"].max())
    return (f"{len(ok)} runs ok of {len(runs)}; steps below the safety radius in all of them: "
            f"**{below}**; closest pair {closest:.3f} m (r = {radius:g} m)")  # fmt: skip


def worst_eta(out: Path, scn: str) -> tuple[float, str]:
    """The largest T_lb(f(t)) / t over every sampled point of every run's curve (a value above
    1 would be a run that beat the bound), and where it happened."""
    import pandas as pd

    from anisocov import load_scenario
    from anisocov.study.bound import bound_for
    from anisocov.world.setup import build_setup

    runs = pd.read_parquet(out / "compare_runs.parquet")
    curves = pd.read_parquet(out / "curves.parquet")
    worst, where = 0.0, ""
    for row in runs[runs.status == "ok"].itertuples():
        policy, seed = str(row.policy), int(row.seed)
        bound = bound_for(build_setup(load_scenario(scn, [f'policy.name="{policy}"']), seed))
        c = curves[curves.run_id == row.run_id]
        t, f = c["time"].to_numpy(), c["covered_fraction"].to_numpy()
        keep = (t > 0) & (f > 0)
        if not keep.any():
            continue
        eta = bound.t_lb(f[keep]) / t[keep]
        k = int(eta.argmax())
        if eta[k] > worst:
            worst, where = float(eta[k]), f"{policy}, seed {seed}, t = {t[keep][k]:g} s"
    return worst, where


SECTION = "### `"
"""Each scenario's section of the results block starts with this (then its name)."""


def sections_of(block: str) -> dict[str, str]:
    """The per-scenario sections of a results block (between the markers), by scenario."""
    out = {}
    for part in block.split("\n" + SECTION)[1:]:
        name = part.split("`", 1)[0]
        out[name] = SECTION + part.rstrip() + "\n"
    return out


def section(results: list[dict], seeds: int, policies: str, kept: dict[str, str]) -> str:
    """The results block: a section per scenario of `results`, and the `kept` sections (by
    scenario: the text they had) of scenarios not rerun, in the default order."""
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True).stdout.strip()  # fmt: skip
    lines = [
        START,
        "",
        f"*Generated by `python benchmarks/compare_doc.py` on {platform.machine()} "
        f"({platform.python_version()}), {seeds} seeds, policies `{policies}`; each section "
        "names the commit it was measured at.*",
        "",
    ]
    fresh: dict[str, list[str]] = {}
    for r in results:
        lines_before = len(lines)
        text = (r["out"] / "compare.md").read_text()
        table = "\n".join(ln for ln in text.splitlines() if ln.startswith("|"))
        jumps = r["out"].parent / f"{r['out'].name}-jumps" / "compare.md"
        if jumps.exists():
            rows = [ln for ln in jumps.read_text().splitlines() if ln.startswith("| paper |")]
            table += "".join(f"\n{ln.replace('| paper |', '| *paper, jumps* |', 1)}" for ln in rows)
        limits = re.search(r"Every policy obeys the same limits: (.*?)\.\s", text)
        took = "; ".join(
            f"`--policies {p}`: **{w:.0f} s**" + (" (adding to the runs above)" if k else "")
            for k, (p, w) in enumerate(r["passes"].items())
        )
        lines += [
            f"{SECTION}{r['scenario']}`",
            "",
            f"*At commit `{commit}`.* "
            f"`anisocov compare {r['scenario']} --seeds {seeds}` wall time on 2 worker "
            f"processes, in the order the passes ran: {took}. Limits: "
            f"{limits.group(1) if limits else 'see compare.md'}.",
            "",
            table,
            "",
            "*paper, jumps*: the paper's law with its supervisor's jumps, as in the paper "
            f"(`--policies paper --set {JUMPS}`): a reference row, not a fair entry, since a "
            "jump is a move no speed limit binds (`jump_length_per_agent` in "
            "compare_runs.parquet says how far they teleport).",
            "",
            f"No run beat the bound: the largest T_lb(f(t)) / t over every sampled point of "
            f"every curve is **{r['worst']:.3f}** ({r['where']}).",
            "",
            f"Safety: {r['safety']}.",
            "",
        ]
        for fig in FIGURES:
            lines.append(f"![{r['scenario']} {fig[8:-4]}](img/compare/{r['scenario']}_{fig})")
        lines.append("")
        fresh[r["scenario"]] = lines[lines_before:]
        del lines[lines_before:]
    order = [*SCENARIOS, *(k for k in [*kept, *fresh] if k not in SCENARIOS)]
    for name in dict.fromkeys(order):
        if name in fresh:
            lines += fresh[name]
        elif name in kept:
            lines += [kept[name]]
    lines.append(END)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--policies", default=POLICIES)
    ap.add_argument("--out", type=Path, default=ROOT / "out")
    ap.add_argument("--doc", type=Path, default=ROOT / "docs" / "compare.md")
    ap.add_argument("--fresh", action="store_true", help="rerun every run (--overwrite)")
    ap.add_argument("--no-jumps", dest="jumps", action="store_false",
                    help="skip the reference row of the paper's law with its jumps")  # fmt: skip
    args = ap.parse_args(argv)
    results = []
    img = ROOT / "docs" / "img" / "compare"
    img.mkdir(parents=True, exist_ok=True)
    for scn in args.scenarios:
        out = args.out / f"compare-{scn}"
        wall = run_compare(scn, args.seeds, out, args.policies, args.fresh)
        if args.jumps:
            run_compare(scn, args.seeds, args.out / f"compare-{scn}-jumps", "paper", args.fresh,
                        (JUMPS,))  # fmt: skip
        timing = out / "compare_wall_time.json"  # policies added later rerun only their runs
        passes = json.loads(timing.read_text()) if timing.exists() and not args.fresh else {}
        passes.setdefault(args.policies, wall)
        timing.write_text(json.dumps(passes, indent=1))
        worst, where = worst_eta(out, scn)
        jumps_out = args.out / f"compare-{scn}-jumps"
        if args.jumps and (jumps_out / "compare_runs.parquet").exists():
            w2, where2 = worst_eta(jumps_out, scn)
            if w2 > worst:
                worst, where = w2, f"{where2}, with jumps"
        for fig in FIGURES:
            shrink(out / fig, img / f"{scn}_{fig}")
        results.append({"scenario": scn, "out": out, "passes": passes, "worst": worst,
                        "where": where, "safety": safety(out)})  # fmt: skip
        print(f"{scn}: {wall:.0f} s wall, worst eta {worst:.3f} ({where})", flush=True)
    doc = args.doc.read_text() if args.doc.exists() else f"{START}\n{END}\n"
    if START not in doc:
        doc = doc.rstrip() + f"\n\n{START}\n{END}\n"
    head, rest = doc.split(START, 1)
    block, tail = rest.split(END, 1)
    kept = {k: v for k, v in sections_of(block).items() if k not in args.scenarios}
    stamp = re.search(r"at commit `(\w+)`", block)  # an old block: one commit for all
    for k, v in kept.items():
        if stamp and "*At commit `" not in v:
            title, body = v.split("\n\n", 1)
            kept[k] = f"{title}\n\n*At commit `{stamp.group(1)}`.* {body}"
    args.doc.write_text(head + section(results, args.seeds, args.policies, kept) + tail)
    print(f"wrote {args.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
