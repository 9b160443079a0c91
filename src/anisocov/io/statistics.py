"""The one statistic of times to a covered fraction (issue 26): how "never" is stored, counted
and written, for every table and page (compare.md, sweep-report, `anisocov view`, the Parquet
tables).

- Stored form: T(f) of an ok run that never reached f is **+inf** (`NEVER`) in every table
  (results.parquet/.csv, compare_runs.parquet, compare.parquet); a value that does not exist
  (a failed run, or a fraction above the one a stopped run stopped at) is missing (NaN, a Parquet
  null). summary.json keeps JSON's null for never (JSON has no inf); `stored_times` turns a
  table's nulls into +inf where they mean never.
- Order statistic: never is later than every time. `time_quantile` is the linear interpolation
  between order statistics (numpy's default, type 7 of Hyndman and Fan) where a neighbour that is
  +inf makes the result +inf: so the median is "never" when more than half never got there, and
  DuckDB's `median` / `quantile_cont` and pandas' `Series.median` on the stored column give the
  same numbers (pandas' `Series.quantile` does not: numpy's interpolation computes inf - inf).
- Text: `NEVER_TEXT` ("never"), `time_text` for one value, `time_cell` for a median with its
  inter-quartile range and the count of never-runs.

Pure NumPy (pandas only where a table is handed in); no layer above is imported.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

NEVER = math.inf
"""T(f) of a run that never reached f, as stored in every table."""
NEVER_TEXT = "never"
"""The one text form of a never in compare.md, sweep-report and the view pages."""
MISSING_TEXT = "–"
"""The text of a value that does not exist (no ok run, a column a run has not)."""

_TIME_COLUMN = re.compile(r"^time_to_(?P<f>[0-9.eE+-]+)$")


def time_quantile(values: Any, q: float) -> float:
    """The q-quantile (q in [0, 1]) of times with never (+inf) later than every time: linear
    interpolation between the order statistics v_(lo), v_(hi) at position q (n - 1) (numpy's
    default), +inf when a neighbour it needs is +inf; NaN values (no value) are dropped, NaN
    when none is left."""
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"quantile q = {q} must lie in [0, 1]")
    v = np.sort(np.asarray(values, dtype=float).ravel())
    v = v[~np.isnan(v)]
    if v.size == 0:
        return math.nan
    pos = q * (v.size - 1)
    lo, hi = math.floor(pos), math.ceil(pos)
    frac = pos - lo
    if lo == hi or frac == 0.0:
        return float(v[lo])
    if math.isinf(v[hi]) or math.isinf(v[lo]):
        return float(v[hi]) if math.isinf(v[hi]) else float(v[lo])
    return float(v[lo] + (v[hi] - v[lo]) * frac)


@dataclass(frozen=True)
class TimeSummary:
    """Median, q25 and q75 of times to f over n runs with a value (`time_quantile`), of which
    `never` never reached f (+inf)."""

    median: float
    q25: float
    q75: float
    n: int
    never: int


def time_summary(values: Any) -> TimeSummary:
    """The `TimeSummary` of times (+inf: never; NaN: no value, dropped)."""
    v = np.asarray(values, dtype=float).ravel()
    v = v[~np.isnan(v)]
    return TimeSummary(
        time_quantile(v, 0.5),
        time_quantile(v, 0.25),
        time_quantile(v, 0.75),
        int(v.size),
        int(np.isposinf(v).sum()),
    )


def time_text(x: float | None, digits: int = 1) -> str:
    """One time as text: 'never' for +inf, '–' for a missing value, else `digits` decimals."""
    if x is None or math.isnan(x):
        return MISSING_TEXT
    if math.isinf(x):
        return NEVER_TEXT
    return f"{x:.{digits}f}"


def time_cell(s: TimeSummary, digits: int = 1) -> str:
    """A table cell: '55.0 (50.1–61.2)', '55.0 (50.1–never), 3 never' or, when the median is
    never, 'never (12 of 20)'; '–' without runs."""
    if s.n == 0:
        return MISSING_TEXT
    if math.isinf(s.median):
        return f"{NEVER_TEXT} ({s.never} of {s.n})"
    text = f"{time_text(s.median, digits)} ({time_text(s.q25, digits)}–{time_text(s.q75, digits)})"
    return text + (f", {s.never} {NEVER_TEXT}" if s.never else "")


def time_columns(table: Any) -> dict[str, float]:
    """The T(f) columns of a table: name -> f (time_to_0.9 -> 0.9)."""
    out = {}
    for name in table.columns:
        m = _TIME_COLUMN.match(str(name))
        if m:
            out[str(name)] = float(m["f"])
    return out


def stored_times(table: Any) -> Any:
    """The table with every T(f) in its stored form: a missing T(f) of an ok run is +inf
    (never) unless the run stopped on reaching a smaller fraction (`stop_at_covered` < f with
    `stop_reason` "covered": not known, stays missing). Failed runs stay missing. Idempotent; a
    table written before issue 26 (never as NaN) reads the same as a new one."""
    cols = time_columns(table)
    if not cols or "status" not in table:
        return table
    table = table.copy()
    ok = (table["status"] == "ok").to_numpy(dtype=bool)
    stop_f = np.full(len(table), np.inf)
    if "stop_at_covered" in table and "stop_reason" in table:
        covered = (table["stop_reason"] == "covered").fillna(False).to_numpy(dtype=bool)
        f_stop = table["stop_at_covered"].astype(float).to_numpy()
        stop_f = np.where(covered & ~np.isnan(f_stop), f_stop, np.inf)
    for name, f in cols.items():
        v = table[name].astype(float).to_numpy()
        never = ok & np.isnan(v) & (f <= stop_f + 1e-12)
        table[name] = np.where(never, NEVER, v)
    return table


# ------------------------------------------------- runs that stopped when f was reached
# A run with `simulation.stop_at_covered` ends at the first step its covered fraction reaches
# it. Nothing uncovers a cell (Q only grows, C* is fixed), so after its stop its covered
# fraction is at least its last value: that value is a *lower bound* there, exact before.


def stopped_on_covered(table: Any) -> Any:
    """(rows,) bool: the ok runs that ended on reaching `stop_at_covered`."""
    if "stop_reason" not in table or "status" not in table:
        return np.zeros(len(table), dtype=bool)
    return (
        ((table["status"] == "ok") & (table["stop_reason"] == "covered"))
        .fillna(False)
        .to_numpy(dtype=bool)
    )


def pad_stopped_checkpoints(table: Any) -> Any:
    """The table with the missing `coverage_at_<t>` of a run stopped on reaching its fraction,
    for t after its stop and up to its planned duration, set to its final covered fraction (a
    lower bound: `checkpoint_is_lower_bound` says which)."""
    stopped = stopped_on_covered(table)
    if not stopped.any():
        return table
    table = table.copy()
    end = table["t_final"].astype(float).to_numpy()
    planned = table["duration_s"].astype(float).to_numpy() if "duration_s" in table else end
    final = table["coverage_fraction"].astype(float).to_numpy()
    for name in table.columns:
        if str(name).startswith("coverage_at_"):
            t = float(str(name).removeprefix("coverage_at_"))
            v = table[name].astype(float).to_numpy()
            pad = stopped & np.isnan(v) & (t > end + 1e-9) & (t <= planned + 1e-9)
            table[name] = np.where(pad, final, v)
    return table


def checkpoint_is_lower_bound(table: Any, t: float) -> Any:
    """(rows,) bool: `coverage_at_<t>` of the row is its covered fraction at its stop, before t
    (a lower bound of the fraction at t)."""
    end = table["t_final"].astype(float).to_numpy() if "t_final" in table else np.zeros(0)
    return stopped_on_covered(table) & (t > end + 1e-9)


def bounded_quantile(values: Any, lower: Any, q: float) -> tuple[float, bool]:
    """(the q-quantile as `time_quantile` computes it, exact): values flagged `lower` are lower
    bounds of the true ones; the quantile is a lower bound of the true quantile (it does not
    decrease in any value), and exact when the order statistics it uses are exact values."""
    v = np.asarray(values, dtype=float).ravel()
    low = np.asarray(lower, dtype=bool).ravel()
    keep = ~np.isnan(v)
    v, low = v[keep], low[keep]
    if v.size == 0:
        return math.nan, True
    order = np.argsort(v, kind="stable")
    v, low = v[order], low[order]
    pos = q * (v.size - 1)
    lo, hi = math.floor(pos), math.ceil(pos)
    used = [lo] if lo == hi or pos == lo else [lo, hi]
    # with ties, a lower bound anywhere among the equal values could sort in at a used place
    exact = not any(low[v == v[i]].any() for i in used)
    return time_quantile(v, q), exact


def pad_stopped_curves(wide: Any, stopped: Any) -> tuple[Any, Any]:
    """(the array, the rows to draw) for a (T, S) array of covered fractions (rows: times,
    columns: runs; NaN where a run has no sample): the columns of `stopped` runs held at their
    last value after their end (a lower bound there, see above); the rows to draw are those
    where no run has a gap inside its own span (the off-grid final sample of one run, which
    the others lack, would make a spike)."""
    w = np.array(wide, dtype=float, copy=True)
    for j in np.flatnonzero(np.asarray(stopped, dtype=bool)):
        col = w[:, j]
        has = np.flatnonzero(~np.isnan(col))
        if has.size:
            col[has[-1] + 1 :] = col[has[-1]]
    nan = np.isnan(w)
    later = np.flip(np.logical_or.accumulate(np.flip(~nan, axis=0), axis=0), axis=0)
    earlier = np.logical_or.accumulate(~nan, axis=0)
    keep = ~np.any(nan & later & earlier, axis=1) if w.size else np.ones(w.shape[0], bool)
    return w, keep


__all__ = [
    "MISSING_TEXT",
    "NEVER",
    "NEVER_TEXT",
    "TimeSummary",
    "bounded_quantile",
    "checkpoint_is_lower_bound",
    "pad_stopped_checkpoints",
    "pad_stopped_curves",
    "stopped_on_covered",
    "stored_times",
    "time_cell",
    "time_columns",
    "time_quantile",
    "time_summary",
    "time_text",
]
