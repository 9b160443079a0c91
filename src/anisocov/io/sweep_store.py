"""A sweep's storage: run records (the resume state) and the results tables, written
atomically with the permissions of an ordinary file (the umask), as a run's files are
(docs/sweeps.md, "Outputs"). The table's columns and their types are declared here, in one
place (`RUN_COLUMNS`, `SUMMARY_COLUMNS`), so that every sweep's table has the same schema.

It is also where a finished sweep directory is read back (`load_sweep_dir`) and its
configurations are named (`describe_configuration`), for the report and for `compare`: the
modules that read sweeps (sweep_report, compare) import this one, never `sweep` (which runs
them), so the imports go one way: sweep -> sweep_report -> sweep_store -> sweep_spec.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..config.sweep_spec import SweepError, is_number
from .atomic import write_atomic
from .statistics import stored_times

log = logging.getLogger("anisocov.sweep")

PLAN_FILE, RUNS_DIR, RESULTS_DIR = "sweep.json", "runs", "results"
TABLE_PARQUET, TABLE_CSV, CURVES_FILE = "results.parquet", "results.csv", "curves.parquet"


def write_json(path: Path, data: Any) -> None:
    write_atomic(path, json.dumps(data, allow_nan=True))


def is_done(rec: dict[str, Any]) -> bool:
    """A record that counts as done on resume: a failed run, or an ok run that reached its
    final time (a record of an ok run cut short, as older versions wrote after Ctrl-C, is
    redone)."""
    if rec.get("status") == "failed":
        return True
    summary = rec.get("summary")
    return (
        rec.get("status") == "ok" and isinstance(summary, dict) and summary.get("complete") is True
    )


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


# ------------------------------------------------------------------------- the table schema
# Column types as pandas dtypes: "string" (Parquet string), "Int64" (int64), "float64",
# "boolean" (bool); every one nullable, so a column keeps its type when all its values are
# missing (the `error` column of a sweep whose runs all succeeded is an all-null string).
STRING, INT, FLOAT, BOOL = "string", "Int64", "float64", "boolean"

RUN_COLUMNS: dict[str, str] = {
    "run_id": STRING,
    "config": INT,
    # ... one column per varied key here, typed by the plan's values (`key_dtype`)
    "seed": INT,
    "status": STRING,
    "error": STRING,
    "safety_radius": FLOAT,
}
"""The columns of every row, failed or ok, in table order."""

SUMMARY_COLUMNS: dict[str, str] = {
    "complete": BOOL,
    "t_final": FLOAT,
    "duration_s": FLOAT,
    "stop_reason": STRING,
    "stopped_at_s": FLOAT,
    "stop_at_covered": FLOAT,
    "coverage_fraction": FLOAT,
    "normalized_error": FLOAT,
    "coverage_at_*": FLOAT,
    "error_at_*": FLOAT,
    "time_to_*": FLOAT,
    "min_pair_distance": FLOAT,
    "min_obstacle_clearance": FLOAT,
    "steps_below_safety_radius": INT,
    "steps_inside_obstacle_clearance": INT,
    "steps_outside_domain": INT,
    "steps_guard_braked": INT,
    "steps_guard_limited": INT,
    "steps_speed_limited": INT,
    "steps_turn_limited": INT,
    "steps_blind_closing": INT,
    "avoidance_sign_flips": INT,
    "supervisor_activations": INT,
    "mode_*": FLOAT,
    "k_av": FLOAT,
    "coverage_law": STRING,
    "coverage_memory": STRING,
    "policy": STRING,
    "max_speed": FLOAT,
    "max_turn_rate": FLOAT,
    "path_length_per_agent": FLOAT,
    "jump_length_per_agent": FLOAT,
    "speed_max": FLOAT,
    "speed_mean": FLOAT,
    "turn_rate_max": FLOAT,
    "wall_time_s": FLOAT,
    "steps": INT,
    "kernel": STRING,
    "anisocov_version": STRING,
    "network_*": FLOAT,  # under [network] only: messages, bytes_sent, ..., bytes_per_agent_second
}
"""The flattened summary's columns (`flatten_summary`), in table order; `prefix_*` stands for
one column per entry of a summary table (checkpoints, fractions, modes). The fixed ones are
in every table, also when every run failed; a summary key declared nowhere here still becomes
a column (after these, typed by its values) and is logged: declare it."""


def summary_dtype(name: str) -> str | None:
    """The declared type of a summary column, or None when it is not declared."""
    if name in SUMMARY_COLUMNS:
        return SUMMARY_COLUMNS[name]
    for pattern, dtype in SUMMARY_COLUMNS.items():
        if pattern.endswith("*") and name.startswith(pattern[:-1]):
            return dtype
    return None


def key_dtype(values: list[Any]) -> str:
    """The type of a varied key's column, from all its planned values: booleans, integers,
    numbers (floats), strings, or JSON text for anything else or a mix."""
    if values and all(isinstance(v, bool) for v in values):
        return BOOL
    if values and all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return INT
    if values and all(is_number(v) for v in values):
        return FLOAT
    if all(isinstance(v, str) for v in values):
        return STRING
    return "json"


def _infer(values: list[Any]) -> str:
    present = [v for v in values if v is not None]
    return key_dtype(present) if present else FLOAT


def _typed(name: str, values: list[Any], dtype: str) -> Any:
    """A column of the declared type; None is the missing value of every type."""
    import pandas as pd

    if dtype == "json":
        return pd.Series([None if v is None else json.dumps(v) for v in values], dtype=STRING)
    if dtype == FLOAT:
        values = [float("nan") if v is None else v for v in values]
    elif dtype == STRING:
        values = [v if v is None or isinstance(v, str) else json.dumps(v) for v in values]
    try:
        return pd.Series(values, dtype=dtype)
    except (TypeError, ValueError) as err:
        raise ValueError(f"column '{name}' is declared {dtype}, but holds {values[:3]!r}") from err


def _summary_order(names: list[str]) -> list[str]:
    """The summary columns seen, plus every fixed declared one, in declared order; columns of a
    `prefix_*` slot in the order seen; undeclared ones last."""
    ordered: list[str] = []
    for pattern in SUMMARY_COLUMNS:
        if pattern.endswith("*"):
            ordered += [n for n in names if n.startswith(pattern[:-1]) and n not in ordered]
        else:
            ordered.append(pattern)
    return ordered + [n for n in names if n not in ordered]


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
    dtypes = {"run_id": STRING, "config": INT}
    dtypes.update({k: key_dtype([cfg[k] for cfg in configs]) for k in keys})
    dtypes.update({k: t for k, t in RUN_COLUMNS.items() if k not in dtypes})
    summary = [k for k in columns if k not in dtypes]
    for name in _summary_order(summary):
        declared = summary_dtype(name)
        if declared is None:
            log.debug("summary column '%s' has no declared type (sweep_store)", name)
        dtypes[name] = declared or _infer(columns[name])
    n = len(rows)
    table = pd.DataFrame(
        {k: _typed(k, columns.get(k, [None] * n), t) for k, t in dtypes.items()}, index=range(n)
    )
    table = stored_times(table)  # never as +inf (io.statistics)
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
    write_atomic(paths[0], lambda tmp: table.to_parquet(tmp, index=False))
    write_atomic(paths[1], lambda tmp: table.to_csv(tmp, index=False))
    write_atomic(paths[2], lambda tmp: curves.to_parquet(tmp, index=False))
    return paths


# ------------------------------------------------------------------ reading a sweep back


def one_line(err: BaseException) -> str:
    """'ValueError: the message' on one line (a failed run's `error`)."""
    return " ".join(f"{type(err).__name__}: {err}".split())


def _read_tables(out: Path) -> tuple[Any, Any] | None:
    """results.parquet and curves.parquet, or None when either is missing or unreadable."""
    import pandas as pd

    if not ((out / TABLE_PARQUET).is_file() and (out / CURVES_FILE).is_file()):
        return None
    try:
        return pd.read_parquet(out / TABLE_PARQUET), pd.read_parquet(out / CURVES_FILE)
    except Exception as err:  # pyarrow raises ArrowInvalid, OSError and others for bad files
        log.warning(
            "the tables in %s cannot be read (%s); rebuilt from %s/", out, one_line(err), RUNS_DIR
        )
        return None


def load_sweep_dir(out: str | Path) -> tuple[dict[str, Any], Any, Any]:
    """(plan, results table, curves table) of a sweep directory; the tables are rebuilt from
    the run records when they are missing or cannot be read."""
    out = Path(out)
    if not (out / PLAN_FILE).is_file():
        raise SweepError(f"{out} is not a sweep directory (no {PLAN_FILE})")
    try:
        plan_json = json.loads((out / PLAN_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise SweepError(f"{out / PLAN_FILE} cannot be read: {err}") from None
    tables = _read_tables(out)
    if tables is None:
        planned = {r["run_id"] for r in plan_json.get("runs", [])}
        recs = {k: v for k, v in read_records(out).items() if k in planned and is_done(v)}
        tables = build_tables(plan_json, recs)
    table, curves = tables
    return plan_json, stored_times(table), curves  # a table of before issue 26 reads the same


def describe_configuration(keys: Sequence[str], config: dict[str, Any]) -> str:
    """'k_u=0.25, memory=own': the last part of each dotted key, unless that is ambiguous."""
    short = [k.rsplit(".", 1)[-1] for k in keys]
    names = [s if short.count(s) == 1 else k for s, k in zip(short, keys, strict=True)]
    return ", ".join(f"{n}={config[k]}" for n, k in zip(names, keys, strict=True)) or "all runs"
