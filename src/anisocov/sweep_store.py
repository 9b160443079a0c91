"""A sweep's storage: run records (the resume state) and the results tables, written
atomically (docs/sweeps.md, "Output").
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .sweep_spec import _number

log = logging.getLogger("anisocov.sweep")

PLAN_FILE, RUNS_DIR, RESULTS_DIR = "sweep.json", "runs", "results"
TABLE_PARQUET, TABLE_CSV, CURVES_FILE = "results.parquet", "results.csv", "curves.parquet"


def _write_atomic(path: Path, write: Callable[[str], None]) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _write_json(path: Path, data: Any) -> None:
    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(data, f, allow_nan=True)
            f.flush()
            os.fsync(f.fileno())

    _write_atomic(path, write)


def read_records(out: Path) -> dict[str, dict[str, Any]]:
    """Every readable run record under out/runs/, by run id."""
    recs = {}
    for p in sorted((out / RUNS_DIR).glob("*.json")):
        try:
            rec = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            log.warning("ignoring unreadable run record %s (the run will be redone)", p)
            continue
        if isinstance(rec, dict) and rec.get("run_id") == p.stem:
            recs[p.stem] = rec
    return recs


_PREFIX = {"coverage_at": "coverage_at", "time_to_fraction": "time_to", "mode_fractions": "mode"}
_SKIP = {"scenario", "seed"}


def flatten_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """A summary's scalars as columns: coverage_at.50 -> coverage_at_50, time_to_fraction.0.9
    -> time_to_0.9, mode_fractions.transit -> mode_transit; a list -> its length."""
    out: dict[str, Any] = {}
    for k, v in summary.items():
        if k in _SKIP:
            continue
        if isinstance(v, dict):
            for kk, vv in v.items():
                out[f"{_PREFIX.get(k, k)}_{kk}"] = vv
        elif isinstance(v, list):
            out[k] = len(v)
        else:
            out[k] = v
    return out


def _column(values: list[Any]) -> Any:
    """A column Parquet can hold: nullable integers, floats (None -> NaN), booleans or strings;
    anything else (or a mix) as JSON text."""
    import pandas as pd

    present = [v for v in values if v is not None]
    if not present:
        return pd.Series([float("nan")] * len(values), dtype="float64")
    if all(isinstance(v, bool) for v in present):
        return pd.Series(values, dtype="boolean")
    if all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pd.Series(values, dtype="Int64")
    if all(_number(v) for v in present):
        return pd.Series([float("nan") if v is None else v for v in values], dtype="float64")
    if all(isinstance(v, str) for v in present):
        return pd.Series(values, dtype="string")
    return pd.Series([None if v is None else json.dumps(v) for v in values], dtype="string")


def build_tables(plan_json: dict[str, Any], recs: dict[str, dict[str, Any]]) -> tuple[Any, Any]:
    """The results table and the curves table of the planned runs that have a record."""
    import numpy as np
    import pandas as pd

    keys = plan_json["keys"]
    configs = plan_json["configurations"]
    rows, curves = [], []
    for run in plan_json["runs"]:
        rec = recs.get(run["run_id"])
        if rec is None:
            continue
        row: dict[str, Any] = {"run_id": run["run_id"], "config": run["config"]}
        row.update({k: configs[run["config"]][k] for k in keys})
        row.update(seed=run["seed"], status=rec["status"], error=rec.get("error"))
        row["safety_radius"] = rec.get("safety_radius")
        row.update(flatten_summary(rec.get("summary") or {}))
        rows.append(row)
        c = rec.get("curve")
        if rec["status"] == "ok" and c and c["time"]:
            curves.append((run["run_id"], c["time"], c["covered_fraction"]))
    columns: dict[str, list[Any]] = {}
    for i, row in enumerate(rows):
        for k, v in row.items():
            columns.setdefault(k, [None] * len(rows))[i] = v
    table = pd.DataFrame({k: _column(v) for k, v in columns.items()})
    if not rows:
        table = pd.DataFrame(columns=["run_id", "config", *keys, "seed", "status", "error"])
    curve_df = pd.DataFrame(
        {
            "run_id": pd.Series([rid for rid, t, _ in curves for _ in t], dtype="string"),
            "time": np.array([x for _, t, _ in curves for x in t], dtype=float),
            "covered_fraction": np.array([x for _, _, f in curves for x in f], dtype=float),
        }
    )
    return table, curve_df


def write_tables(out: Path, table: Any, curves: Any) -> list[Path]:
    """results.parquet, results.csv and curves.parquet, each written atomically."""
    paths = [out / TABLE_PARQUET, out / TABLE_CSV, out / CURVES_FILE]
    _write_atomic(paths[0], lambda tmp: table.to_parquet(tmp, index=False))
    _write_atomic(paths[1], lambda tmp: table.to_csv(tmp, index=False))
    _write_atomic(paths[2], lambda tmp: curves.to_parquet(tmp, index=False))
    return paths
