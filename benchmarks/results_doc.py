"""Write docs/results.md: every number on that page comes from this one command.

    python benchmarks/results_doc.py            # about 30-40 minutes on 2 cores
    python benchmarks/results_doc.py --seeds 5 --coarse-seeds 2 --out /tmp/results.md  # a try

It runs (1) `benchmarks/paper_seeds.py`'s four variants of the paper scenario over the seeds,
(2) `benchmarks/ulp_sensitivity.py`'s one-ulp perturbation, (3)
`benchmarks/timeline_calibration.py`'s search of the open choices against the paper's timeline
(its sweep directories resume, so a second call reuses finished runs) and (4) the built-in
`paper-timeline` scenario over the seeds, and writes the page with the commit and machine.
`tests/test_docs.py` reruns seed 0 of the default row and fails when the page drifts from
the code.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import paper_seeds
import timeline_calibration as tc
import ulp_sensitivity

ROOT = Path(__file__).resolve().parents[1]


def med(rows: list[dict[str, Any]], f: Any) -> float:
    return float(statistics.median(f(r) for r in rows))


def t99(r: dict[str, Any]) -> float:
    t = r["time_to_fraction"]["0.99"]
    return math.inf if t is None else t


def fmt_t(t: float) -> str:
    return "never" if t == math.inf else f"{t:.0f} s"


def summary_table(variants: list[tuple[str, list[dict[str, Any]]]]) -> str:
    lines = [
        "| variant (seeds) | covered @50 s (median) | covered @600 s (median / min) | "
        "E/E(0) @600 s (median) | activations (median) | time to 99 % (median) | "
        "steps with a pair < r | steps outside D |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, rows in variants:
        cov = [r["coverage_fraction"] for r in rows]
        lines.append(
            f"| {name} ({len(rows)}) | {med(rows, lambda r: r['coverage_at']['50']):.3f} | "
            f"{statistics.median(cov):.4f} / {min(cov):.4f} | "
            f"{med(rows, lambda r: r['normalized_error']):.2g} | "
            f"{med(rows, lambda r: len(r['supervisor_activations'])):g} | "
            f"{fmt_t(med(rows, t99))} | "
            f"{sum(r['steps_below_safety_radius'] for r in rows)} | "
            f"{sum(r['steps_outside_domain'] for r in rows)} |"
        )
    return "\n".join(lines)


def ulp_section(res: list[dict[str, Any]], seeds: int) -> tuple[str, dict[str, float]]:
    ch = ulp_sensitivity.changes(res, seeds)
    d50, d600, dt, same = ch["d50"], ch["d600"], ch["dt99"], ch["same"]
    first = next((s for s in range(seeds) if d50[s] > 0), None)
    stats = {
        "d50_med": statistics.median(d50), "d50_max": max(d50),
        "d600_med": statistics.median(d600), "dt_med": statistics.median(dt) if dt else 0.0,
        "dt_max": max(dt) if dt else 0.0, "same": same,
    }  # fmt: skip
    lines = [
        "| seed | covered @50 s | with x₀ + 1 ulp | time to 99 % | with x₀ + 1 ulp |",
        "|---|---|---|---|---|",
    ]
    for s in range(min(seeds, 10)):
        a, b = res[2 * s], res[2 * s + 1]
        lines.append(
            f"| {s} | {a['coverage_at']['50']:.4f} | {b['coverage_at']['50']:.4f} | "
            f"{fmt_t(t99(a))} | {fmt_t(t99(b))} |"
        )
    text = (
        f"Moving agent 0's initial x by one ulp (about 2·10⁻¹⁵ m) changes the covered fraction "
        f"at 50 s by a median {stats['d50_med']:.4f} (max {stats['d50_max']:.4f}) over "
        f"{seeds} seeds, the time to 99 % by a median {stats['dt_med']:.1f} s (max "
        f"{stats['dt_max']:.1f} s), and leaves the supervisor's activation times unchanged in "
        f"{same} of {seeds} seeds"
        + (f" (seed {first} is the first that moves at 50 s)." if first is not None else ".")
        + " A seed's numbers are exact for this code on this machine and build (the test "
        "below reruns one), but an ulp is what another compiler, libm or summation order can "
        "change: the per-seed rows are exact checks; the medians over seeds are the statistics "
        "to quote.\n\n" + "\n".join(lines)
    )
    return text, stats


def timeline_rows(shipped: list[dict[str, Any]], cal: dict[str, Any]) -> str:
    lines = [
        "| | seeds | first activation [s] | activations < 250 s | covered @50 s | "
        "1 − E/E0 @50 s | E/E0 @600 s | distance D |",
        "|---|---|---|---|---|---|---|---|",
        "| **the paper (one run)** | 1 | 50 | 8 | ≈ 0.55 | ≈ 0.55 | 0.003921 | 0 |",
    ]
    for name, rows in (("`paper-timeline` (shipped)", shipped), ("`paper` (default)",
                                                                 cal["default"][1])):  # fmt: skip
        m = tc.medians(rows)
        lo = {k: float(np.percentile([tc.metrics(r)[k] for r in rows], 25)) for k in tc.PAPER}
        hi = {k: float(np.percentile([tc.metrics(r)[k] for r in rows], 75)) for k in tc.PAPER}
        lines.append(
            f"| {name} | {len(rows)} | {m['t1']:g} ({lo['t1']:g}–{hi['t1']:g}) | "
            f"{m['n250']:g} ({lo['n250']:g}–{hi['n250']:g}) | "
            f"{m['f50']:.3f} ({lo['f50']:.3f}–{hi['f50']:.3f}) | "
            f"{m['g50']:.3f} ({lo['g50']:.3f}–{hi['g50']:.3f}) | "
            f"{m['e600']:.2e} ({lo['e600']:.1e}–{hi['e600']:.1e}) | {tc.distance(m):.2f} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--coarse-seeds", type=int, default=4)
    ap.add_argument("--top", type=int, default=4)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--calibration-dir", type=Path, default=ROOT / "out" / "timeline_calibration")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "results.md")
    ap.add_argument(
        "--figure", type=Path, default=ROOT / "docs" / "img" / "timeline_calibration.png"
    )
    args = ap.parse_args()
    start = time.perf_counter()
    variants = paper_seeds.run_variants(args.seeds, [], args.workers)
    with ProcessPoolExecutor(args.workers) as pool:
        ulp = list(
            pool.map(
                ulp_sensitivity.one,
                [("paper", s, n) for s in range(args.seeds) for n in (False, True)],
            )
        )
        shipped = list(
            pool.map(
                paper_seeds.one_run, [(s, tc.SET, "paper-timeline") for s in range(args.seeds)]
            )
        )
    cal = tc.calibrate(args.coarse_seeds, args.seeds, args.top, args.workers, args.calibration_dir)
    tc.figure(("paper-timeline", shipped), cal["default"], args.figure)
    wall = time.perf_counter() - start
    ulp_text, _ = ulp_section(ulp, args.seeds)
    by = dict(variants)
    asc, prn = by["ascent law (default)"], by["printed law of Eq. (19)"]
    loc = by["ascent law, local control only (no supervisor)"]
    ploc = by["printed law, local control only"]
    dmin = min(r["min_pair_distance"] for _, rows in variants for r in rows
               if r["min_pair_distance"] is not None)  # fmt: skip
    best_c = cal["best"][0]
    from anisocov import load_scenario

    scn = load_scenario("paper-timeline")
    shipped_c = tc.setup_of(scn)
    same = shipped_c == best_c
    terms = tc.terms(tc.medians(shipped))
    hardest = max(terms, key=terms.get)
    figure_rel = os.path.relpath(args.figure, args.out.parent)
    runs = [r for _, rows in cal["coarse"] + cal["fine"] for r in rows]
    half = [tc.metrics(r)["g50"] for r in runs if tc.metrics(r)["f50"] >= 0.5]
    low = [r for r in runs if tc.metrics(r)["g50"] <= 0.6]
    both = (
        f"In all {len(half)} calibration runs that covered at least half of D by 50 s, "
        f"1 − E/E(0) at 50 s was at least {min(half):.2f}."
    )
    ms = tc.medians(shipped)
    f55 = min(cal["fine"], key=lambda r: abs(tc.medians(r[1])["f50"] - 0.55))
    near = [tc.medians(rows)["f50"] for _, rows in cal["coarse"] + cal["fine"]
            if 40 <= tc.medians(rows)["t1"] <= 60]  # fmt: skip
    if low:
        laws = sorted({r["coverage_law"] for r in low})
        both += (
            f" The {len(low)} runs with 1 − E/E(0) ≤ 0.6 at 50 s covered a median "
            f"{statistics.median(tc.metrics(r)['f50'] for r in low):.0%} of D (law: "
            f"{', '.join(laws)})."
        )
    mismatch = (
        ""
        if same
        else (f" (This regeneration found {tc.label(best_c)} closest: update the scenario file.)")
    )
    coarse_head = f"The coarse search ({len(cal['coarse'])} set-ups × {args.coarse_seeds} seeds)"
    page = (
        f"""# Sec. VI reproduced across seeds, and the paper's timeline

<!-- Generated by `python benchmarks/results_doc.py`: edit that script, not this page. -->

Every number on this page is regenerated by one command ({wall / 60:.0f} minutes on this
machine, both cores, with the calibration's finished sweeps found in `--calibration-dir`; from
nothing, the calibration's 500 runs add about 25 minutes):

```bash
python benchmarks/results_doc.py
```

Measured at {tc.stamp()}, numpy {np.__version__}, on
{_dt.date.today().isoformat()}. `tests/test_docs.py::test_results_doc_reproduces_at_head`
reruns the first row of the per-seed table of the default variant and fails when this page
drifts from the code.

The paper reports one run: about 55 % of D covered at t = 50 s by local control alone, the
supervisor first at 50 s, and E/E(0) = 0.003921 (99.61 %) at 600 s, with every pairwise distance
above r. anisocov runs the same set-up (the built-in `paper` scenario: N = 4, 15 m square,
C* = 1, R = 6, r = 3, α = π/6, k_u = 0.535, k_ω = 0.05, and the documented choices of
[guide.md](guide.md#choices-the-paper-leaves-open)) over {args.seeds} seeds (random starts), with
the corrected (ascent) coverage law and with the law as printed, each with and without the
supervisor.

## Summary

{summary_table(variants)}

What this shows:

- **Local control alone matches the paper's narrative**: with the supervisor off, the ascent law
  covers a median {med(loc, lambda r: r["coverage_at"]["50"]):.0%} of D by t = 50 s (the paper's
  "about 55 % at t = 50 s, all by local control"), then stalls
  ({med(loc, lambda r: r["coverage_fraction"]):.0%} at 600 s): the supervisor is needed, as
  Sec. V says.
- **The printed sign of (19) steers the cameras towards covered area** (errata 1): alone it
  covers a median {med(ploc, lambda r: r["coverage_fraction"]):.0%} by 600 s; at 50 s it has
  covered {med(ploc, lambda r: r["coverage_at"]["50"]):.0%} against
  {med(loc, lambda r: r["coverage_at"]["50"]):.0%} for the ascent law. Our supervisor rescues it
  ({med(prn, lambda r: r["coverage_fraction"]):.4f} at 600 s) by jumping the agents onto
  uncovered area every time coverage stalls:
  {med(prn, lambda r: len(r["supervisor_activations"])):g} activations instead of
  {med(asc, lambda r: len(r["supervisor_activations"])):g}, and a median
  {fmt_t(med(prn, t99))} instead of {fmt_t(med(asc, t99))} to reach 99 %.
- **The default is faster than the paper's run**: with our supervisor choices (waypoint placed
  R/2 behind the target, the heading that covers fastest) 99 % is reached in a median
  {fmt_t(med(asc, t99))}, and E/E(0) at 600 s is a median
  {med(asc, lambda r: r["normalized_error"]):.2g}; the paper reports 0.003921. The calibrated
  `paper-timeline` scenario below is slower on purpose, to match the paper's timeline.
- **No pair ever came closer than r** (closest {dmin:.2f} m over all runs; the discrete-time
  guard holds pairs at r; [safety.md](safety.md)).

## How exact is one seed's number?

{ulp_text}

## The paper's timeline: a calibrated scenario

The paper gives its supervisor's activations (50, 100, 130, 150, 180, 200, 220, 240 s, …), about
55 % covered at 50 s and E/E(0) = 0.003921 at 600 s. It does not give the stall level, the
coverage memory, the initial poses, or which sign of (19) it ran. The default set-up fires
earlier and covers everything well before 600 s. `benchmarks/timeline_calibration.py` searches
those open choices with `anisocov.sweep`: stall level
{", ".join(f"{v:g}" for v in tc.CHOICES["supervisor.stall_rate"])} s⁻¹, memory shared or own,
law ascent or printed, random starts at least R = 6 m or r = 3 m apart, and the waypoint rule
(ours: R/2 behind the target, the best of 16 headings; or the paper's words: on the target, a
random heading). That is
{len(cal["coarse"])} set-ups × {args.coarse_seeds} seeds, then the {args.top} closest and the
default over {args.seeds} seeds. It scores the medians over seeds by

    D = |t1 − 50|/50 + |n250 − 8|/8 + |f50 − 0.55|/0.55 + |g50 − 0.55|/0.55
        + |log10 max(E600, 1e-6) − log10 0.003921|

Here t1 is the first activation (600 if none), n250 the activations before 250 s, f50 the
covered fraction and g50 = 1 − E/E(0) at 50 s, and E600 = E/E(0) at 600 s. Every term is 0 at
the paper's value; the last one counts decades. The closest set-up is shipped as the built-in
scenario `paper-timeline` (`anisocov run paper-timeline`):
**{tc.label(shipped_c)}**.{mismatch}

Over {args.seeds} seeds (median, interquartile range in brackets):

{timeline_rows(shipped, cal)}

![E/E0 over time: the paper's points, paper-timeline and the default]({figure_rel})

Reading: the largest remaining term for `paper-timeline` is **{hardest}** ({terms[hardest]:.2f}
of D = {tc.distance(tc.medians(shipped)):.2f}). The terms are
{", ".join(f"{k} {v:.2f}" for k, v in terms.items())}. The paper's two "55 % at 50 s" cannot
both hold with h(w) = max(0, w)³: E weighs a half-covered point at (1/2)³ = 1/8 of an untouched
one, so once half of D is covered, 1 − E/E(0) is close to 1. {both} So the paper's 55 % is most
likely the covered fraction (Q ≥ C*), while its 99.61 % at 600 s is 1 − E/E(0). The rest of the
timeline is close: the first activation at a median {ms["t1"]:g} s, {ms["n250"]:g} activations
before 250 s, and a plateau of E/E(0) ({ms["e600"]:.1e} at 600 s) that the paper's waypoint rule
leaves (an agent placed on its target does not see it: the camera's apex is blind, SPEC §5).
What no set-up matches together is the covered fraction at 50 s and the number of
activations: the set-ups whose supervisor first fires between 40 and 60 s (median) cover
{min(near):.0%}–{max(near):.0%} by then, against the paper's 55 %; the one closest to 55 %
among the {len(cal["fine"])} of the fine stage ({tc.label(f55[0])}) covers
{tc.medians(f55[1])["f50"]:.0%} but fires {tc.medians(f55[1])["n250"]:g} times before 250 s
(the paper: 8).

The {args.top} closest set-ups and the default, {args.seeds} seeds each:

{tc.table(cal["fine"])}

<details><summary>{coarse_head}</summary>

{tc.table(cal["coarse"])}

</details>

## Per variant and per seed

"""
        + "\n\n".join(paper_seeds.table(name, rows) for name, rows in variants)
        + "\n"
    )
    args.out.write_text(page, encoding="utf-8")
    print(f"wrote {args.out} and {args.figure} in {wall:.0f} s")


if __name__ == "__main__":
    main()
