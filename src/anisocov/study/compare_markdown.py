"""compare.md, the Markdown of a compare (docs/compare.md): what was run, the limits every
policy obeyed and where they came from, the table of one row per policy (median and
inter-quartile range over the seeds), the bound's note, the figures and the failed runs.

The covered-fraction columns follow the runs' real length: the checkpoints (AT_TIMES) the runs
reached, and their end when it is not one of them (`_columns`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..io.statistics import (
    NEVER_TEXT,
    TimeSummary,
    bounded_quantile,
    checkpoint_is_lower_bound,
    stopped_on_covered,
    time_cell,
)
from .compare_table import AT_TIMES, ETA_FRACTION, FRACTIONS, POLICY_KEY


def _fmt(x: float, digits: int = 1) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if math.isinf(x):
        return NEVER_TEXT
    return f"{x:.{digits}f}"


def _med(row: Any, col: str, digits: int = 1, scale: float = 1.0) -> str:
    med, lo, hi = (row[f"{col}_{k}"] * scale for k in ("median", "q25", "q75"))
    if math.isnan(med):
        return "–"
    return f"{_fmt(med, digits)} ({_fmt(lo, digits)}–{_fmt(hi, digits)})"


def _time_cell(row: Any, f: float) -> str:
    """'55.0 (50.1–61.2)', '55.0 (50.1–never), 3 never' or 'never (12 of 20)'
    (`io.statistics.time_cell`, the one text of sweep-report and compare)."""
    ok = int(row["ok"])
    med, lo, hi = (float(row[f"time_to_{f:g}_{k}"]) for k in ("median", "q25", "q75"))
    if not ok or math.isnan(med):
        return "–"
    return time_cell(TimeSummary(med, lo, hi, ok, int(row[f"never_{f:g}"])))


def _seed_text(seeds: Sequence[int]) -> str:
    """'0…19' for a run of consecutive seeds, else the list."""
    s = list(seeds)
    if s and s == list(range(s[0], s[0] + len(s))):
        return f"{s[0]}…{s[-1]}" if len(s) > 1 else f"{s[0]}"
    return ", ".join(str(x) for x in s)


@dataclass(frozen=True)
class _Columns:
    """The covered-fraction columns: the checkpoints `at` the ok runs reached, and a column at
    their end (`end_col`, titled by `end_text`) when it is not the last checkpoint."""

    ok_runs: Any
    at: Sequence[float]
    end_col: bool
    end_text: str
    length: str


def _columns(runs: Any) -> _Columns:
    ok_runs = None
    if runs is not None and "t_final" in runs and "status" in runs:
        ok_runs = runs[(runs["status"] == "ok") & runs["t_final"].notna()]
    ends = np.zeros(0)
    if ok_runs is not None:
        end = ok_runs["t_final"].to_numpy(dtype=float)
        if "duration_s" in ok_runs:  # a run stopped at 99 % holds its fraction to its duration
            end = np.where(stopped_on_covered(ok_runs), ok_runs["duration_s"].astype(float), end)
        ends = np.unique(np.round(end, 9))
    at = [t for t in AT_TIMES if not ends.size or t <= ends.min() + 1e-9]
    end_col = bool(ends.size) and not (ends.size == 1 and at and abs(at[-1] - ends[0]) < 1e-9)
    end_text = (
        f"{ends[0]:g} s"
        if ends.size == 1
        else f"{ends.min():g}–{ends.max():g} s"
        if ends.size
        else ""
    )
    length = f" Runs of {end_text}." if ends.size else ""
    return _Columns(ok_runs, at, end_col, end_text, length)


def _bounded_cell(v: Any, lower: Any) -> str:
    """'98.1 (97.0–≥99.0)': median (IQR) [%] where a '≥' marks a quantile that uses the last
    covered fraction of a run stopped before the column's time (a lower bound; exact else)."""
    if not np.isfinite(v).any():
        return "–"
    cells = []
    for q in (0.5, 0.25, 0.75):
        x, exact = bounded_quantile(v, lower, q)
        cells.append(("" if exact else "≥") + _fmt(x))
    return f"{cells[0]} ({cells[1]}–{cells[2]})"


def _covered_cell(cols: _Columns, r: Any, t: float) -> str:
    """The covered fraction at checkpoint t of policy r (median (IQR) [%])."""
    ok_runs = cols.ok_runs
    name = f"coverage_at_{t:g}"
    if ok_runs is None or name not in ok_runs:
        return _med(r, name, 1, 100.0)
    sub = ok_runs[ok_runs[POLICY_KEY] == r["policy"]]
    return _bounded_cell(sub[name].to_numpy(float) * 100, checkpoint_is_lower_bound(sub, t))


def _end_cell(cols: _Columns, policy: str) -> str:
    ok_runs = cols.ok_runs
    assert ok_runs is not None
    sub = ok_runs[ok_runs[POLICY_KEY] == policy]
    lower = stopped_on_covered(sub)
    if "duration_s" in sub:
        lower &= sub["t_final"].to_numpy(float) < sub["duration_s"].to_numpy(float) - 1e-9
    return _bounded_cell(sub["coverage_fraction"].to_numpy(float) * 100, lower)


def _head(meta: dict[str, Any], cols: _Columns) -> list[str]:
    """The title, what was run, the limits and the table's header."""
    seeds = meta["seeds"]
    lim = meta["limits"]
    headers = "".join(f"| covered at {t:g} s [%] " for t in cols.at)
    headers += f"| covered at the end, {cols.end_text} [%] " if cols.end_col else ""
    return [
        f"# Compare: scenario `{meta['scenario']}`",
        "",
        f"Policies {', '.join(f'`{p}`' for p in meta['policies'])}; {len(seeds)} seeds "
        f"({_seed_text(seeds)}); overrides: "
        f"{', '.join(f'`{s}`' for s in meta['overrides']) or 'none'}. "
        f"{meta['account']}.{cols.length}",
        "",
        f"Every policy obeys the same limits: |u| ≤ **{lim['max_speed']:.6g} m/s** "
        f"({_SOURCE[lim['speed_source']].format(what=_SPEED_DEFAULT)}) and "
        f"|ω| ≤ **{lim['max_turn_rate']:.6g} rad/s** "
        f"({_SOURCE[lim['turn_source']].format(what=_TURN_DEFAULT)}). Median "
        "(inter-quartile range) over the seeds, ok runs only; a run that never reached a "
        "fraction counts as never (+∞) in the times and as η = 0. Every policy runs under the "
        "memory mode of its row (`coverage.memory`: own = each agent's own Q_i, shared = the "
        "team's Q broadcast instantly to all); *information used* is what the policy reads to "
        'choose its controls (docs/compare.md, "Information").',
        "",
        "| policy | memory | information used | runs | T(50 %) [s] | T(90 %) [s] | T(99 %) [s] "
        f"{headers}| η(90 %) | min pair distance [m] min / median "
        "| guard-limited steps | speed-limited steps | path per agent [m] "
        "| speed mean / max [m/s] | turn rate max [rad/s] |",
        "|---|---|---|---:|---:|---:|---:|" + "---:|" * (len(cols.at) + cols.end_col) + "---:|" * 7,
    ]


def _has_dual(columns: Any) -> bool:
    """True when the table has eta against the weighted bound (B4, docs/bound.md)."""
    return f"eta_dual_{ETA_FRACTION:g}_median" in columns


def _row(r: Any, cols: _Columns) -> str:
    """The table's line of one policy."""
    n_ok = f"{r['ok']}" + (f" ({r['failed']} failed)" if r["failed"] else "")
    times = [_time_cell(r, f) for f in FRACTIONS]
    covered = [_covered_cell(cols, r, t) for t in cols.at]
    covered += [_end_cell(cols, str(r["policy"]))] if cols.end_col else []
    if _has_dual(r.index):
        covered.append(_med(r, f"eta_dual_{ETA_FRACTION:g}", 3))
    return (
        f"| {r['policy']} | {r.get('memory', '–')} | {r.get('information', '–')} | {n_ok} "
        f"| {' | '.join(times)} "
        + "".join(f"| {c} " for c in covered)
        + f"| {_med(r, f'eta_{ETA_FRACTION:g}', 3)} "
        f"| {_fmt(r['min_pair_distance_min'], 3)} / {_fmt(r['min_pair_distance_median'], 3)} "
        f"| {_med(r, 'steps_guard_limited', 0)} | {_med(r, 'steps_speed_limited', 0)} "
        f"| {_med(r, 'path_length_per_agent')} "
        f"| {_fmt(r['speed_mean_median'], 2)} / {_fmt(r['speed_max'], 2)} "
        f"| {_fmt(r['turn_rate_max'], 2)} |"
    )


def _bound_note(table: Any, meta: dict[str, Any]) -> str:
    """What T_lb(90 %) was, or why eta is empty."""
    t_lb = table[f"t_lb_{ETA_FRACTION:g}"].astype(float).to_numpy()
    t_lb = t_lb[np.isfinite(t_lb)]
    if not meta.get("bound"):
        return "No coverage bound was available: η and T_lb are empty."
    if not t_lb.size:
        return "No run is ok: η and T_lb are empty."
    lo, hi = float(t_lb.min()), float(t_lb.max())
    spread = f" ({lo:.2f}–{hi:.2f} over the policies' set-ups)" if hi > lo * 1.005 else ""
    return (
        f"T_lb(90 %) = {float(np.median(t_lb)):.2f} s{spread}, the coverage-time bound of "
        "docs/bound.md; η(f) = T_lb(f) / T(f)."
    )


def _stop_note(runs: Any) -> str:
    """How the runs ended, when some ended on reaching `simulation.stop_at_covered`."""
    if runs is None or "stop_at_covered" not in runs:
        return ""
    ok = runs[runs["status"] == "ok"]
    f = ok["stop_at_covered"].astype(float).dropna().unique()
    if not f.size:
        return "Every run went to its duration (`--full-duration` or no `stop_at_covered`)."
    n = int(stopped_on_covered(ok).sum())
    return (
        f"A run ended at the first step its covered fraction reached {100 * f.max():g} % "
        f"({n} of {len(ok)} ok runs; `simulation.stop_at_covered`, `--full-duration` runs "
        "them to the end) or at its duration (never). Nothing uncovers a cell, so such a run's "
        "covered fraction at a later checkpoint is at least its last value: a quantile that "
        "uses one is marked ≥. Path length, speeds, the guard's and limits' counts and the "
        "closest approach are over the simulated time."
    )


def markdown(table: Any, meta: dict[str, Any], runs: Any = None) -> str:
    """compare.md: what was run, the limits, the table and the figures. `runs` (the per-run
    table, with t_final and coverage_fraction) gives the runs' real length: the covered
    fraction is tabled at the checkpoints (AT_TIMES) the runs reached and at their end."""
    cols = _columns(runs)
    lines = _head(meta, cols)
    if _has_dual(table.columns):  # one more column, before η(90 %): η against max(B2, B4)
        lines[-2] = lines[-2].replace("| η(90 %) ", "| η(90 %) vs B4 | η(90 %) ", 1)
        lines[-1] += "---:|"
    lines += [_row(r, cols) for _, r in table.iterrows()]
    lines += ["", _bound_note(table, meta), ""]
    lines += [_stop_note(runs), ""] if _stop_note(runs) else []
    lines += [f"![{Path(p).stem}]({Path(p).name})\n" for p in meta.get("figures", [])]
    if meta.get("failed_errors"):
        lines += ["## Failed runs", ""]
        lines += [f"- {n} run(s): {err}" for err, n in meta["failed_errors"].items()]
        lines.append("")
    return "\n".join(lines)


_SOURCE = {
    "option": "given",
    "scenario": "the scenario's [policy] value",
    "bound": "default: {what}, docs/compare.md",
}
_SPEED_DEFAULT = "the paper's coverage-mode bound k_u·3C*²·∫|∂S/∂s|"
_TURN_DEFAULT = "max(avoidance.omega_max, the coverage-mode bound k_ω·3C*²·∫|∂S/∂θ|)"


__all__ = ["markdown"]
