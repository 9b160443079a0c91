"""Calibrate the paper's open choices to the timeline it reports (docs/results.md).

    python benchmarks/timeline_calibration.py                  # coarse search, then 20 seeds
    python benchmarks/timeline_calibration.py --coarse-seeds 4 --seeds 20 --top 4

The paper (Sec. VI) reports for one run: the supervisor first at t = 50 s, then at 100, 130,
150, 180, 200, 220, 240 s (8 activations before 250 s); about 55 % of D covered at 50 s by
local control alone; E/E(0) = 0.003921 at 600 s. It does not give the stall level, the
coverage memory, the initial poses, or (by its sign erratum) which law it ran. This script
searches those choices with the project's own sweep machinery (`anisocov.sweep`, a local Dask
cluster) in two stages:

1. coarse: every combination of the open choices below, `--coarse-seeds` seeds each;
2. fine: the `--top` closest set-ups and the default set-up, `--seeds` seeds each.

For each set-up it takes the median over seeds of five numbers and scores the distance

    D = |t1 - 50| / 50 + |n250 - 8| / 8 + |f50 - 0.55| / 0.55 + |g50 - 0.55| / 0.55
        + |log10 max(E600, 1e-6) - log10 0.003921|

(t1: first activation [s], 600 if none; n250: activations before 250 s; f50: covered fraction
at 50 s; g50: 1 - E/E(0) at 50 s; E600: E/E(0) at 600 s). Each term is 0 on the paper's value;
the first four are relative errors, the last one counts decades. It prints both tables (stamped
with the commit and the machine), and draws docs/img/timeline_calibration.png: E/E(0) over time,
median and interquartile band over seeds, of the best set-up and of the default, with the
paper's reported points.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

import anisocov

ROOT = Path(__file__).resolve().parents[1]
PAPER = {"t1": 50.0, "n250": 8, "f50": 0.55, "g50": 0.55, "e600": 0.003921}
PAPER_ACTIVATIONS = [50, 100, 130, 150, 180, 200, 220, 240]
CHOICES: dict[str, list[Any]] = {
    "supervisor.stall_rate": [0.0025, 0.0015, 0.001, 0.0005, 0.0002],
    "coverage.memory": ["shared", "own"],
    "coverage.law": ["ascent", "printed"],
    "agents.start_separation": [6.0, 3.0],
}
# the waypoint rule: ours (R/2 behind the target, the best of 16 headings) or the paper's words
# (on the target, a random heading); two keys that go together, so each is a sweep of its own
WAYPOINTS: list[dict[str, Any]] = [
    {"supervisor.standoff": 3.0, "supervisor.headings": 16},
    {"supervisor.standoff": 0.0, "supervisor.headings": 1},
]
DEFAULT = {"supervisor.stall_rate": 0.0025, "coverage.memory": "shared",
           "coverage.law": "ascent", "agents.start_separation": 6.0, **WAYPOINTS[0]}  # fmt: skip
KEYS = [*CHOICES, *WAYPOINTS[0]]
TIMES = list(range(0, 601, 10))
SET = [f"simulation.checkpoints=[{', '.join(str(t) for t in TIMES)}]"]


def metrics(summary: dict[str, Any]) -> dict[str, float]:
    acts = summary["supervisor_activations"]
    return {
        "t1": acts[0] if acts else 600.0,
        "n250": float(sum(1 for t in acts if t < 250)),
        "f50": summary["coverage_at"]["50"],
        "g50": 1.0 - summary["error_at"]["50"],
        "e600": summary["error_at"]["600"],
    }


def distance(m: dict[str, float]) -> float:
    return (
        abs(m["t1"] - PAPER["t1"]) / PAPER["t1"]
        + abs(m["n250"] - PAPER["n250"]) / PAPER["n250"]
        + abs(m["f50"] - PAPER["f50"]) / PAPER["f50"]
        + abs(m["g50"] - PAPER["g50"]) / PAPER["g50"]
        + abs(math.log10(max(m["e600"], 1e-6)) - math.log10(PAPER["e600"]))
    )


def run_stage(
    name: str,
    vary: dict[str, list[Any]],
    seeds: int,
    out: Path,
    workers: int,
    fixed: dict[str, Any] | None = None,
) -> list[tuple[dict[str, Any], list[dict[str, Any]]]]:
    """Sweep every combination of `vary` x seeds, with the `fixed` values set in every run;
    returns [(set-up, [complete run summaries])], a set-up holding the fixed values too."""
    fixed = fixed or {}
    spec = {
        "name": name,
        "base": "paper",
        "set": [*SET, *(f"{k}={v}" for k, v in fixed.items())],
        "seeds": {"start": 0, "stop": seeds},
        "mode": "grid",
        "vary": vary,
    }
    df = anisocov.sweep(spec, out=out, workers=workers, progress=True)
    records = {}
    for p in (out / "runs").glob("*.json"):
        rec = json.loads(p.read_text(encoding="utf-8"))
        records[rec["run_id"]] = rec
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for row in df.to_dict("records"):
        key = tuple(row[k] for k in vary)
        rec = records[row["run_id"]]
        groups.setdefault(key, [])
        if rec["status"] == "ok" and rec["summary"]["complete"]:
            groups[key].append(rec["summary"])
    return [({**dict(zip(vary, key, strict=True)), **fixed}, summ) for key, summ in groups.items()]


def medians(summaries: list[dict[str, Any]]) -> dict[str, float]:
    ms = [metrics(s) for s in summaries]
    return {k: statistics.median(m[k] for m in ms) for k in PAPER}


def label(c: dict[str, Any]) -> str:
    way = (
        "waypoints on the target, random heading"
        if c["supervisor.standoff"] == 0
        else f"waypoints {c['supervisor.standoff']:g} m behind, "
        f"best of {c['supervisor.headings']} headings"
    )
    return (
        f"stall {c['supervisor.stall_rate']:g}, {c['coverage.memory']}, {c['coverage.law']}, "
        f"starts >= {c['agents.start_separation']:g} m, {way}"
    )


def table(rows: list[tuple[dict[str, Any], list[dict[str, Any]]]]) -> str:
    lines = [
        "| set-up | seeds | first activation [s] | activations < 250 s | covered @50 s | "
        "1 - E/E0 @50 s | E/E0 @600 s | distance D |",
        "|---|---|---|---|---|---|---|---|",
        f"| **paper (one run)** | 1 | {PAPER['t1']:g} | {PAPER['n250']} | {PAPER['f50']} | "
        f"{PAPER['g50']} | {PAPER['e600']} | 0 |",
    ]
    scored = sorted(rows, key=lambda r: distance(medians(r[1])))
    for c, summ in scored:
        m = medians(summ)
        tag = " (default)" if c == DEFAULT else ""
        lines.append(
            f"| {label(c)}{tag} | {len(summ)} | {m['t1']:g} | {m['n250']:g} | {m['f50']:.3f} | "
            f"{m['g50']:.3f} | {m['e600']:.2e} | {distance(m):.2f} |"
        )
    return "\n".join(lines)


def figure(
    first: tuple[Any, list[dict[str, Any]]], default: tuple[Any, list[dict[str, Any]]], path: Path
) -> None:
    """E/E(0) over time (median and IQR over seeds) of `first` (a set-up, or a scenario name)
    and of the default, with the paper's reported points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.2), dpi=120)
    for (c, summ), colour in ((first, "C0"), (default, "C1")):
        e = np.array([[s["error_at"][f"{t:g}"] for t in TIMES] for s in summ])
        lo, med, hi = np.percentile(e, [25, 50, 75], axis=0)
        ax.fill_between(TIMES, lo, hi, color=colour, alpha=0.25, lw=0)
        name = c if isinstance(c, str) else label(c)
        if c == DEFAULT:
            name = f"paper (default): {name}"
        ax.plot(TIMES, med, color=colour, lw=2, label=f"{name} (median, IQR)")
    ax.plot([50, 600], [1 - PAPER["g50"], PAPER["e600"]], "k*", ms=12,
            label="paper: ~55 % at 50 s, 0.003921 at 600 s")  # fmt: skip
    for t in PAPER_ACTIVATIONS:
        ax.axvline(t, color="0.6", lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_ylim(1e-4, 1.2)
    ax.set_xlim(0, 615)
    ax.set_xlabel("t [s] (dotted: the paper's supervisor activations)")
    ax.set_ylabel("E(t) / E(0)")
    ax.set_title(f"The paper's timeline and the calibrated scenario ({len(first[1])} seeds)")
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def stamp() -> str:
    try:
        commit = subprocess.run(
            ["git", "-C", str(Path(anisocov.__file__).parents[2]), "rev-parse", "--short", "HEAD"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    return (
        f"commit {commit}, {platform.machine()} with {os.cpu_count()} cores, "
        f"Python {platform.python_version()}"
    )


def setup_of(scn: Any) -> dict[str, Any]:
    """A scenario's values of the calibrated keys (KEYS), derived defaults resolved."""
    out = {}
    for key in KEYS:
        section, leaf = key.split(".")
        value = getattr(getattr(scn, section), leaf)
        out[key] = getattr(scn, leaf) if value is None else value
    return out


def terms(m: dict[str, float]) -> dict[str, float]:
    """The five terms of the distance D, by name."""
    return {
        "first activation": abs(m["t1"] - PAPER["t1"]) / PAPER["t1"],
        "activations < 250 s": abs(m["n250"] - PAPER["n250"]) / PAPER["n250"],
        "covered @50 s": abs(m["f50"] - PAPER["f50"]) / PAPER["f50"],
        "1 - E/E0 @50 s": abs(m["g50"] - PAPER["g50"]) / PAPER["g50"],
        "E/E0 @600 s (decades)": abs(math.log10(max(m["e600"], 1e-6)) - math.log10(PAPER["e600"])),
    }


def calibrate(coarse_seeds: int, seeds: int, top: int, workers: int, out: Path) -> dict[str, Any]:
    """Both stages; returns the coarse and fine rows [(set-up, summaries)], the best and the
    default row of the fine stage. Sweep directories under `out` resume."""
    coarse = []
    for k, way in enumerate(WAYPOINTS):
        coarse += run_stage(f"timeline-coarse-{k}", CHOICES, coarse_seeds, out / f"coarse{k}",
                            workers, fixed=way)  # fmt: skip
    ranked = sorted(coarse, key=lambda r: distance(medians(r[1])))
    pick = [c for c, _ in ranked[:top]]
    if DEFAULT not in pick:
        pick.append(DEFAULT)
    fine = []
    for k, c in enumerate(pick):  # one sweep per set-up: its values as one-value lists
        vary = {key: [v] for key, v in c.items()}
        fine += run_stage(f"timeline-fine-{k}", vary, seeds, out / f"fine{k}", workers)
    best = min(fine, key=lambda r: distance(medians(r[1])))
    default = next(r for r in fine if r[0] == DEFAULT)
    return {"coarse": coarse, "fine": fine, "best": best, "default": default}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--coarse-seeds", type=int, default=4)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--top", type=int, default=4)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "timeline_calibration")
    ap.add_argument(
        "--figure", type=Path, default=ROOT / "docs" / "img" / "timeline_calibration.png"
    )
    args = ap.parse_args()
    cal = calibrate(args.coarse_seeds, args.seeds, args.top, args.workers, args.out)
    print(f"Coarse search, {args.coarse_seeds} seeds per set-up ({stamp()}):\n")
    print(table(cal["coarse"]))
    print(f"\nThe closest set-ups and the default, {args.seeds} seeds each ({stamp()}):\n")
    print(table(cal["fine"]))
    best = cal["best"]
    print(f"\nClosest: {label(best[0])}")
    print(
        "Terms of D for it: "
        + ", ".join(f"{k} {v:.2f}" for k, v in terms(medians(best[1])).items())
    )
    seed0 = next((s for s in best[1] if s["seed"] == 0), None)
    print(f"Seed 0 activations: {seed0['supervisor_activations'] if seed0 else 'not run'}")
    figure(best, cal["default"], args.figure)
    print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
