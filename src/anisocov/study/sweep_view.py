"""The data of the page of a sweep or compare directory (`anisocov view DIR`; docs/view.md),
built here in the study layer and drawn by `anisocov.view.sweep_page`: one covered-fraction
band per configuration (per policy for a compare: median and inter-quartile range over the
seeds, `quantile_band`), one table row each (T(f), the covered fraction, the least pair
distance, T_lb(90 %) and eta(90 %)), and the coverage-time bound (docs/bound.md) of each
configuration's set-up, remade from sweep.json (`make_plan`; `_bounds`), drawn as the least
T_lb(f) over them.

`write_sweep_view(where, html)` is the entry point of the command line's `view` command.
"""

from __future__ import annotations

import json
import logging
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..io.statistics import (
    pad_stopped_curves,
    stopped_on_covered,
    stored_times,
    time_cell,
    time_summary,
)
from ..model.geometry import FloatArray
from ..view.sweep_page import Band, SweepViewData, write_sweep_page

log = logging.getLogger("anisocov.view.replay")

MAX_BOUND_CONFIGS = 24
"""The bound is computed for at most this many configurations (one set-up each)."""
FRACTIONS = (0.5, 0.9, 0.99)


def quantile_band(wide: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(q25, median, q75) over the columns (runs) of a (T, S) array, ignoring NaN; NaN rows
    where no run has a value."""
    w = np.asarray(wide, dtype=float)
    out = np.full((3, w.shape[0]), np.nan)
    has = np.isfinite(w).any(axis=1)
    if has.any():
        out[:, has] = np.nanquantile(w[has], [0.25, 0.5, 0.75], axis=1)
    return out[0], out[1], out[2]


def _median(values: Any) -> float:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else math.nan


def _bounds(plan: dict[str, Any], configs: list[int]) -> tuple[list[Any], str]:
    """The CoverageBound of each configuration's first seed (None where it cannot be had) and a
    note on what was not computed."""
    from ..config.loading import scenario_from_dict
    from ..config.sweep_spec import parse_sweep
    from ..world.setup import build_setup
    from .bound import bound_for
    from .sweep import make_plan

    if len(configs) > MAX_BOUND_CONFIGS:
        return [], f"no bound drawn: more than {MAX_BOUND_CONFIGS} configurations"
    try:
        spec = parse_sweep({**plan["spec"], "base": plan.get("base", plan["spec"].get("base"))})
        remade = make_plan(spec)
    except Exception as err:  # the base scenario moved or changed since the sweep ran
        return [], f"no bound drawn: the sweep's scenarios cannot be rebuilt ({err})"
    planned = {r["run_id"] for r in plan.get("runs", [])}
    if not {r for r, _, _ in remade.runs} <= planned:
        return [], "no bound drawn: the base scenario changed since the sweep ran"
    seeds = list(spec.seeds)
    out: list[Any] = []
    cache: dict[str, Any] = {}
    for c in configs:
        text = json.dumps(remade.scenarios[c], sort_keys=True, default=str)
        if text not in cache:
            try:
                scn = scenario_from_dict(remade.scenarios[c])
                cache[text] = bound_for(build_setup(scn, int(seeds[0])))
            except Exception as err:
                log.warning("no bound for configuration %d: %s", c, err)
                cache[text] = None
        out.append(cache[text])
    return out, ""


def sweep_view_data(out: str | os.PathLike[str], with_bound: bool = True) -> SweepViewData:
    """The page's data of a sweep or compare directory (sweep.json, results.parquet,
    curves.parquet; compare_runs.parquet for a compare's eta)."""
    from ..io.sweep_store import describe_configuration, load_sweep_dir

    where = Path(out)
    plan, table, curves = load_sweep_dir(where)
    keys: list[str] = plan["keys"]
    configs: list[dict[str, Any]] = plan["configurations"]
    compare_meta = _compare_meta(where)
    is_compare = keys == ["policy.name"]
    labels = [
        str(cfg["policy.name"]) if is_compare else describe_configuration(keys, cfg)
        for cfg in configs
    ]
    runs = _compare_runs(where, table) if is_compare else table
    config_of = dict(zip(table["run_id"], table["config"], strict=True))
    curves = curves.assign(config=curves["run_id"].map(config_of))
    present = [c for c in range(len(configs)) if (table["config"] == c).any()]
    bounds, note = _bounds(plan, present) if with_bound else ([], "no bound requested")
    stopped = set(table.loc[stopped_on_covered(table), "run_id"])
    bands = [_band(curves, c, labels[c], stopped) for c in present]
    rows = _table(runs, present, labels, bounds)
    bound = _least_bound(bounds)
    if bound is None and not note:
        note = "no bound drawn: none of the configurations' set-ups gave one"
    base = plan.get("spec", {}).get("base", plan.get("base", "?"))
    what = "compare" if is_compare else "sweep"
    return SweepViewData(
        title=f"anisocov {what}: {Path(str(base)).name}, {len(present)} "
        f"{'policies' if is_compare else 'configurations'}, {len(table)} runs",
        kind=what,
        bands=bands,
        table=rows,
        columns=_columns(is_compare),
        bound=bound,
        bound_note=note,
        meta=compare_meta,
    )


def _compare_meta(where: Path) -> dict[str, Any]:
    """compare.json of a compare directory ({} where there is none or it cannot be read)."""
    if (where / "compare.json").is_file():
        try:
            meta: dict[str, Any] = json.loads((where / "compare.json").read_text(encoding="utf-8"))
            return meta
        except (OSError, ValueError):
            return {}
    return {}


def _compare_runs(where: Path, table: Any) -> Any:
    """A compare's per-run table with eta (compare_runs.parquet), or the plain table where it
    is missing or unreadable."""
    import pandas as pd

    if (where / "compare_runs.parquet").is_file():
        try:
            return stored_times(pd.read_parquet(where / "compare_runs.parquet"))
        except Exception:  # unreadable: the plain table, without eta
            return table
    return table


def _band(curves: Any, c: int, label: str, stopped: set[str] | None = None) -> Band:
    """Configuration c's band: the quantiles of its runs' covered fractions at each time, a run
    in `stopped` (ended on reaching its fraction) held at its last value after its end."""
    sub = curves[curves["config"] == c]
    if sub.empty:
        lo = med = hi = np.zeros(0)
        return Band(label, np.zeros(0), lo, med, hi, 0)
    wide = sub.pivot_table(index="time", columns="run_id", values="covered_fraction")
    stopped = stopped or set()
    if stopped:  # held up to the last time of any run
        times = np.unique(curves["time"].to_numpy(dtype=float))
        wide = wide.reindex(np.union1d(wide.index.to_numpy(dtype=float), times))
    w, keep = pad_stopped_curves(wide.to_numpy(dtype=float), [r in stopped for r in wide.columns])
    lo, med, hi = quantile_band(w[keep])
    return Band(label, wide.index.to_numpy(dtype=float)[keep], lo, med, hi, int(wide.shape[1]))


_T_KEYS = ("t50", "t90", "t99")
ROW_KEYS = ("label", "runs", "ok", "failed", *_T_KEYS, "cov50", "final", "dmin", "t_lb90",
            "eta90", *(f"{k}_{q}" for k in _T_KEYS for q in ("q25", "q75", "text")))  # fmt: skip
"""The table's values, in order: T(f) as its median (+inf: never), q25, q75 (`io.statistics.
time_summary`) and the cell's text (`time_cell`, as in compare.md and sweep-report); `_columns`
gives the titles of those shown."""


def _table(
    runs: Any, present: list[int], labels: list[str], bounds: list[Any]
) -> dict[str, list[Any]]:
    """Column name -> one value per configuration in `present` (`_row`)."""
    rows: dict[str, list[Any]] = {k: [] for k in ROW_KEYS}
    for j, c in enumerate(present):
        rsub = runs[runs["config"] == c]
        row = _row(labels[c], rsub, bounds[j] if j < len(bounds) else None)
        for k in ROW_KEYS:
            rows[k].append(row[k])
    return rows


def _row(label: str, rsub: Any, b: Any) -> dict[str, Any]:
    """One configuration's row from its runs `rsub` and its bound `b` (or None): median, q25,
    q75 and text over the ok runs of T(f) (a run that never reached f later than every time,
    `io.statistics`), the covered fraction at 50 s and at the end, the least pair distance,
    T_lb(90 %), eta(90 %) (compare's, or T_lb / T of each run, 0 for a run that never reached
    90 %); NaN where there is none."""
    ok = rsub[rsub["status"] == "ok"]
    row: dict[str, Any] = {"label": label, "runs": len(rsub), "ok": len(ok),
                           "failed": int((rsub["status"] == "failed").sum())}  # fmt: skip
    for f, col in zip(FRACTIONS, _T_KEYS, strict=True):
        name = f"time_to_{f:g}"
        ts = time_summary(ok[name] if name in ok else [])
        row[col], row[f"{col}_q25"], row[f"{col}_q75"] = ts.median, ts.q25, ts.q75
        row[f"{col}_text"] = time_cell(ts)
    row["cov50"] = _median(ok["coverage_at_50"]) if "coverage_at_50" in ok else math.nan
    row["final"] = _median(ok["coverage_fraction"]) if "coverage_fraction" in ok else math.nan
    d = ok["min_pair_distance"].astype(float) if "min_pair_distance" in ok else []
    row["dmin"] = float(np.nanmin(d)) if len(d) and np.isfinite(d).any() else math.nan
    t_lb = float(b.t_lb(0.9)) if b is not None else math.nan
    row["t_lb90"] = t_lb
    if "eta_0.9" in ok:
        row["eta90"] = _median(ok["eta_0.9"])
    elif b is not None and "time_to_0.9" in ok:
        tf = np.asarray(ok["time_to_0.9"], dtype=float)
        row["eta90"] = _median(np.where(np.isinf(tf), 0.0, t_lb / tf))
    else:
        row["eta90"] = math.nan
    return row


def _least_bound(bounds: list[Any]) -> tuple[FloatArray, FloatArray] | None:
    """(t (401,), f (401,)): the least T_lb(f) over the configurations' bounds on f in [0, 1]
    (no strategy of any of them covers f before t); None without bounds."""
    found = [b for b in bounds if b is not None]
    if not found:
        return None
    fr = np.linspace(0.0, 1.0, 401)
    return np.min([np.asarray(b.t_lb(fr), dtype=float) for b in found], axis=0), fr


def _columns(is_compare: bool) -> list[tuple[str, str]]:
    """(key of ROW_KEYS, title) of each column of the table."""
    return [
        ("label", "policy" if is_compare else "configuration"),
        ("runs", "runs"), ("ok", "ok"), ("failed", "failed"),
        ("t50_text", "T(50 %) [s]"), ("t90_text", "T(90 %) [s]"), ("t99_text", "T(99 %) [s]"),
        ("cov50", "covered at 50 s"), ("final", "covered at the end"),
        ("dmin", "min pair distance [m]"), ("t_lb90", "T_lb(90 %) [s]"), ("eta90", "η(90 %)"),
    ]  # fmt: skip


def write_sweep_view(out: str | os.PathLike[str], path: str | os.PathLike[str]) -> Path:
    """Write the page of the sweep or compare directory `out` to `path`; returns the path."""
    return write_sweep_page(sweep_view_data(out), path)
