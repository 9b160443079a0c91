"""Parameter sweeps: many runs of one scenario on Dask, one table row per run (docs/sweeps.md).

A sweep file (TOML) names a base scenario, fixed overrides, the parameters to vary (lists or
ranges, combined as a full grid or zipped) and the seeds. `sweep()` plans every run, skips those
already recorded in the output directory (so an interrupted sweep resumes where it stopped),
runs the rest on a `dask.distributed` cluster (a local one sized to the machine by default, or an
existing one given by its address) and returns the table:

    DIR/sweep.json           the plan: the sweep, its configurations and runs
    DIR/runs/<run_id>.json   one record per finished run (the resume state), written atomically
    DIR/results.parquet      one row per run: run_id, config, the varied keys, seed, status,
    DIR/results.csv          error, and the summary's scalars flattened
    DIR/curves.parquet       covered fraction over time of every ok run (long format)
    DIR/results/<run_id>/    result.nc and summary.json, with keep_results only

A run that fails (an invalid configuration, an exception in the simulation, a worker that
died) becomes a row with status "failed" and its error; the other runs go on.
"""

from __future__ import annotations

import contextlib
import difflib
import hashlib
import itertools
import json
import logging
import math
import os
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .scenario import (
    Scenario,
    ScenarioError,
    apply_overrides,
    parse_override,
    read_scenario_dict,
    scenario_from_dict,
    set_dotted,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

if TYPE_CHECKING:
    import pandas as pd

log = logging.getLogger("anisocov.sweep")

PLAN_FILE, RUNS_DIR, RESULTS_DIR = "sweep.json", "runs", "results"
TABLE_PARQUET, TABLE_CSV, CURVES_FILE = "results.parquet", "results.csv", "curves.parquet"
TABLE_EVERY_S = 60.0  # while a sweep runs, the table is rewritten at most this often


class SweepError(ScenarioError):
    """A sweep that cannot be started: bad sweep file, output directory or scheduler."""


# ------------------------------------------------------------------------------ the sweep file


def _number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _sig(x: float) -> float:
    """x rounded to 12 significant digits: 0.1 + 2 * 0.1 -> 0.3, not 0.30000000000000004."""
    return float(f"{x:.12g}")


def _range_values(where: str, table: dict[str, Any], count_key: str) -> tuple[Any, ...]:
    """{start, stop, num} (linspace, both ends) or {start, stop, step} (stop excluded)."""
    forms = {"num": ("start", "stop", "num"), "step": ("start", "stop", "step")}
    allowed = forms[count_key]
    for k in table:
        if k not in allowed:
            guess = difflib.get_close_matches(str(k), [*allowed, "num", "step"], n=1)
            hint = f"; did you mean '{guess[0]}'?" if guess else ""
            raise ValueError(
                f"{where}: unknown key '{k}'{hint} (a range is {{ start, stop, num }} or "
                "{ start, stop, step })"
            )
    for k in allowed:
        if k not in table:
            raise ValueError(f"{where}: the range needs '{k}' (got keys {', '.join(table)})")
        if not _number(table[k]) or not math.isfinite(table[k]):
            raise ValueError(f"{where}.{k}: must be a finite number, got {table[k]!r}")
    start, stop = table["start"], table["stop"]
    if count_key == "num":
        num = table["num"]
        if not isinstance(num, int) or num < 1:
            raise ValueError(f"{where}.num: must be an integer >= 1, got {num!r}")
        if num == 1:
            return (_sig(float(start)),)
        return tuple(_sig(start + (stop - start) * k / (num - 1)) for k in range(num))
    step = table["step"]
    if step == 0:
        raise ValueError(f"{where}.step: must not be 0")
    if all(isinstance(table[k], int) for k in allowed):
        values: tuple[Any, ...] = tuple(range(start, stop, step))
    else:
        n = math.ceil((stop - start) / step - 1e-9)
        values = tuple(_sig(start + k * step) for k in range(max(0, n)))
    if not values:
        raise ValueError(
            f"{where}: the range start = {start}, stop = {stop}, step = {step} is empty "
            "(stop is excluded)"
        )
    return values


def _values(where: str, raw: Any) -> tuple[Any, ...]:
    """The values of one varied key: a non-empty list, or a range table."""
    if isinstance(raw, list):
        if not raw:
            raise ValueError(f"{where}: empty list; give at least one value")
        for a, b in itertools.combinations(range(len(raw)), 2):
            if raw[a] == raw[b]:
                raise ValueError(f"{where}: the value {raw[a]!r} is listed twice")
        return tuple(raw)
    if isinstance(raw, dict):
        return _range_values(where, raw, "step" if "step" in raw else "num")
    raise ValueError(
        f"{where}: must be a list of values or a range {{ start, stop, num }} / "
        f"{{ start, stop, step }}, got {raw!r}"
    )


def _model_of(ann: Any) -> type[BaseModel] | None:
    return ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None


def check_scenario_key(dotted: str, where: str) -> None:
    """Check that a dotted key names one value of a scenario (`coverage.k_u`), with a
    did-you-mean suggestion when it does not. Raises ValueError."""
    keys = [k.strip() for k in dotted.split(".")]
    if not all(keys):
        raise ValueError(f"{where}: empty key in '{dotted}'")
    model: type[BaseModel] = Scenario
    for depth, k in enumerate(keys):
        path = ".".join(keys[: depth + 1])
        fields = model.model_fields
        if k not in fields:
            allowed = sorted(fields)
            guess = difflib.get_close_matches(k.lower(), allowed, n=1)
            hint = f"; did you mean '{guess[0]}'?" if guess else ""
            raise ValueError(
                f"{where}: unknown scenario key '{path}'{hint} (allowed here: {', '.join(allowed)})"
            )
        sub = _model_of(fields[k].annotation)
        last = depth == len(keys) - 1
        if sub is None and not last:
            raise ValueError(f"{where}: '{path}' is a value, not a section")
        if sub is not None and last:
            raise ValueError(
                f"{where}: '{path}' is a section; name one of its keys "
                f"({', '.join(sorted(sub.model_fields))})"
            )
        if sub is not None:
            model = sub
    if keys == ["seed"]:
        raise ValueError(f"{where}: vary the seed with the `seeds` key, not 'seed'")


class SweepSpec(BaseModel):
    """A sweep file, validated. `vary` maps dotted scenario keys to their values (ranges are
    expanded); `seeds` is the expanded list."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, populate_by_name=True)

    name: str = Field("", description="used in report titles")
    description: str = ""
    base: str = Field("paper", description="built-in scenario name or file (relative to here)")
    fixed: tuple[str, ...] = Field((), alias="set", description="key=value overrides, all runs")
    seeds: tuple[int, ...] = Field((0,), description="a list, or { start, stop[, step] }")
    mode: Literal["grid", "zip"] = "grid"
    vary: dict[str, tuple[Any, ...]] = Field(default_factory=dict)
    curve_step: float = Field(1.0, gt=0, description="sampling step of curves.parquet [s]")

    @field_validator("fixed", mode="before")
    @classmethod
    def _fixed(cls, v: Any) -> tuple[str, ...]:
        if not isinstance(v, list | tuple) or not all(isinstance(x, str) for x in v):
            raise ValueError(f'set: must be a list of "key=value" strings, got {v!r}')
        for item in v:
            if "=" not in item:
                raise ValueError(f"set: expected key=value (e.g. coverage.k_u=1.0), got '{item}'")
            check_scenario_key(item.split("=", 1)[0].strip(), f"set '{item}'")
        return tuple(v)

    @field_validator("seeds", mode="before")
    @classmethod
    def _seeds(cls, v: Any) -> tuple[int, ...]:
        if isinstance(v, dict):
            for k in v:
                if k not in ("start", "stop", "step"):
                    guess = difflib.get_close_matches(str(k), ["start", "stop", "step"], n=1)
                    hint = f"; did you mean '{guess[0]}'?" if guess else ""
                    raise ValueError(
                        f"seeds: unknown key '{k}'{hint} (a seed range is "
                        "{ start, stop, step }, stop excluded)"
                    )
            bad = [k for k, x in v.items() if not isinstance(x, int) or isinstance(x, bool)]
            if bad or "stop" not in v:
                raise ValueError(
                    f"seeds: a range needs integer start (default 0), stop and step "
                    f"(default 1), got {v!r}"
                )
            if v.get("step", 1) < 1:
                raise ValueError(f"seeds.step: must be >= 1, got {v['step']}")
            v = list(range(v.get("start", 0), v["stop"], v.get("step", 1)))
            if not v:
                raise ValueError("seeds: the range is empty (stop is excluded)")
        if not isinstance(v, list | tuple) or not v:
            raise ValueError(f"seeds: must be a non-empty list of integers or a range, got {v!r}")
        for s in v:
            if not isinstance(s, int) or isinstance(s, bool) or s < 0:
                raise ValueError(f"seeds: every seed must be an integer >= 0, got {s!r}")
        if len(set(v)) != len(v):
            twice = next(s for s in v if list(v).count(s) > 1)
            raise ValueError(f"seeds: seed {twice} is listed twice")
        return tuple(v)

    @field_validator("vary", mode="before")
    @classmethod
    def _vary(cls, v: Any) -> dict[str, tuple[Any, ...]]:
        if not isinstance(v, dict):
            raise ValueError(f"vary: must be a table of key = values, got {v!r}")
        out = {}
        for key, raw in v.items():
            check_scenario_key(key, f"vary '{key}'")
            out[key] = _values(f"vary.'{key}'", raw)
        return out

    @property
    def keys(self) -> list[str]:
        """The varied dotted keys, in file order."""
        return list(self.vary)

    def configurations(self) -> list[dict[str, Any]]:
        """Every configuration: {dotted key: value}, grid in file order (last key fastest)."""
        if not self.vary:
            return [{}]
        keys = self.keys
        columns = [self.vary[k] for k in keys]
        rows: Iterator[tuple[Any, ...]] = (
            zip(*columns, strict=True) if self.mode == "zip" else itertools.product(*columns)
        )
        return [dict(zip(keys, r, strict=True)) for r in rows]


def _spec_error(err: ValidationError, source: str) -> SweepError:
    lines = []
    allowed = sorted(f.alias or n for n, f in SweepSpec.model_fields.items())
    for e in err.errors()[:5]:
        loc = ".".join(str(p) for p in e["loc"])
        if e["type"] == "extra_forbidden":
            key = str(e["loc"][-1])
            guess = difflib.get_close_matches(key.lower(), allowed, n=1)
            hint = f"; did you mean '{guess[0]}'?" if guess else ""
            lines.append(f"unknown key '{loc}'{hint} (allowed here: {', '.join(allowed)})")
            continue
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "value_error" or msg.startswith(loc):
            lines.append(msg)
        else:
            lines.append(f"{loc}: {msg} (got {e.get('input')!r})")
    return SweepError(f"{source}: " + "; ".join(lines))


def parse_sweep(data: dict[str, Any], source: str = "sweep") -> SweepSpec:
    """Validate the mapping of a sweep file; raises SweepError with one message."""
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as err:
        raise _spec_error(err, source) from None
    if spec.mode == "zip":
        lengths = {k: len(v) for k, v in spec.vary.items()}
        if len(set(lengths.values())) > 1:
            shown = ", ".join(f"{k}: {n}" for k, n in lengths.items())
            raise SweepError(f'{source}: mode = "zip" needs lists of equal length, got {shown}')
    fixed = {".".join(parse_override(s)[0]) for s in spec.fixed}
    both = [k for k in spec.keys if ".".join(x.strip() for x in k.split(".")) in fixed]
    if both:
        raise SweepError(f"{source}: '{both[0]}' is both fixed in `set` and varied in `vary`")
    configs = spec.configurations()
    for a, b in itertools.combinations(range(len(configs)), 2):
        if configs[a] == configs[b]:
            raise SweepError(f"{source}: configurations {a} and {b} are the same: {configs[a]}")
    return spec


def load_sweep(path: str | Path) -> tuple[SweepSpec, Path]:
    """Read and validate a sweep file; returns the spec and the directory it lies in."""
    p = Path(path)
    if not p.is_file():
        raise SweepError(f"sweep file '{path}' does not exist")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise SweepError(f"{path}: not valid TOML: {err}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SweepError(f"{path}: cannot be read: {err}") from None
    return parse_sweep(data, str(path)), p.parent


# ---------------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class Plan:
    """Every run of a sweep: configurations (values and raw scenario mapping) x seeds."""

    spec: SweepSpec
    base: str
    configs: list[dict[str, Any]]
    scenarios: list[dict[str, Any]]
    runs: list[tuple[str, int, int]]  # (run_id, config index, seed), in table order

    def to_json(self) -> dict[str, Any]:
        return {
            "spec": self.spec.model_dump(mode="json", by_alias=True),
            "base": self.base,
            "keys": self.spec.keys,
            "configurations": self.configs,
            "runs": [{"run_id": r, "config": c, "seed": s} for r, c, s in self.runs],
        }


def _set_key(data: dict[str, Any], dotted: str, value: Any) -> None:
    keys = [k.strip() for k in dotted.split(".")]
    try:
        set_dotted(data, keys, value, f"vary '{dotted}'", " in the base scenario")
    except ScenarioError as err:
        raise SweepError(str(err)) from None


def run_id(scenario: dict[str, Any], seed: int) -> str:
    """A run's identity: a hash of its full scenario mapping and its seed (16 hex digits)."""
    text = json.dumps({"scenario": scenario, "seed": seed}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def make_plan(spec: SweepSpec, root: Path | None = None) -> Plan:
    """Resolve the base scenario (a path relative to `root`, else a built-in name), apply the
    fixed overrides and each configuration; name every run."""
    base = spec.base
    if root is not None and (root / base).is_file():
        base = str(root / base)
    try:
        data = apply_overrides(read_scenario_dict(base), list(spec.fixed))
    except ScenarioError as err:
        raise SweepError(f"base scenario: {err}") from None
    configs = spec.configurations()
    scenarios = []
    for cfg in configs:
        scn = json.loads(json.dumps(data))  # a deep copy that is plain JSON
        for k, v in cfg.items():
            _set_key(scn, k, v)
        scenarios.append(scn)
    runs = [(run_id(scn, seed), c, seed) for c, scn in enumerate(scenarios) for seed in spec.seeds]
    return Plan(spec, base, configs, scenarios, runs)


# ------------------------------------------------------------------------------------- a run


@dataclass(frozen=True)
class RunTask:
    """What a worker needs for one run (small, picklable)."""

    run_id: str
    config: int
    seed: int
    scenario: dict[str, Any]
    curve_step: float
    result_dir: str | None = None


def _one_line(err: BaseException) -> str:
    return " ".join(f"{type(err).__name__}: {err}".split())


def _curve(ds: Any, step: float) -> dict[str, list[float]]:
    """covered_fraction sampled at the first recorded instant at or after each multiple of
    `step`, plus the final instant."""
    import numpy as np

    t = np.asarray(ds["time"].values, dtype=float)
    f = np.asarray(ds["covered_fraction"].values, dtype=float)
    if t.size == 0:
        return {"time": [], "covered_fraction": []}
    grid = np.arange(0.0, t[-1] + step, step)
    idx = np.unique(np.append(np.searchsorted(t, grid - 1e-9 * step), t.size - 1))
    idx = idx[idx < t.size]
    return {"time": np.round(t[idx], 9).tolist(), "covered_fraction": f[idx].tolist()}


def _plain(x: Any) -> Any:
    """JSON for NumPy scalars and arrays."""
    import numpy as np

    if isinstance(x, np.generic | np.ndarray):
        return x.tolist()
    raise TypeError(f"cannot write {type(x).__name__} to JSON")


def execute(task: RunTask) -> dict[str, Any]:
    """Run one task and return its record; never raises for a failing run."""
    from .simulation import Simulation

    started = time.perf_counter()
    rec: dict[str, Any] = {
        "run_id": task.run_id,
        "config": task.config,
        "seed": task.seed,
        "status": "failed",
        "error": None,
        "safety_radius": None,
        "summary": None,
        "curve": None,
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "finished_at": None,
    }
    try:
        scn = scenario_from_dict(task.scenario)
        rec["safety_radius"] = scn.avoidance.safety_radius
        result = Simulation(scn, task.seed).run()
        rec["summary"] = json.loads(json.dumps(result.summary, default=_plain))
        rec["curve"] = _curve(result.dataset, task.curve_step)
        if task.result_dir is not None:
            result.save(task.result_dir)
        rec["status"] = "ok"
    except Exception as err:  # a failing run becomes a row; the sweep goes on
        rec["error"] = _one_line(err)
    rec["elapsed_s"] = time.perf_counter() - started
    rec["finished_at"] = datetime.now(timezone.utc).isoformat(timespec="milliseconds")
    return rec


def _failed_record(task: RunTask, err: BaseException) -> dict[str, Any]:
    """The record of a run whose task itself failed (a worker died, a pickling error)."""
    return {
        "run_id": task.run_id,
        "config": task.config,
        "seed": task.seed,
        "status": "failed",
        "error": _one_line(err),
        "safety_radius": None,
        "summary": None,
        "curve": None,
        "finished_at": datetime.now(timezone.utc).isoformat(timespec="milliseconds"),
    }


# ------------------------------------------------------------------------------------ storage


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


# ---------------------------------------------------------------------------------- running


@dataclass
class SweepProgress:
    """Counts while a sweep runs (given to a progress callback after every finished run)."""

    total: int
    reused: int
    ok: int = 0
    failed: int = 0

    @property
    def done(self) -> int:
        return self.reused + self.ok + self.failed

    @property
    def remaining(self) -> int:
        return self.total - self.done


@dataclass
class SweepOutcome:
    """What `run_sweep` did: the table, and how many runs ran now or were found done."""

    out: Path
    table: Any  # pandas.DataFrame
    written: list[Path]
    total: int
    executed: int
    reused: int
    failed: int
    wall_time_s: float
    scheduler: str = ""
    records: dict[str, dict[str, Any]] = field(default_factory=dict, repr=False)


def _tqdm_progress(total: int, initial: int) -> tuple[Callable[[SweepProgress], None], Any]:
    from tqdm import tqdm

    bar = tqdm(
        total=total,
        initial=initial,
        unit="run",
        desc="sweep",
        file=sys.stderr,
        dynamic_ncols=True,
        smoothing=0.05,
    )

    def update(p: SweepProgress) -> None:
        bar.update(p.done - bar.n)
        bar.set_postfix_str(f"ok {p.ok + p.reused}, failed {p.failed}, remaining {p.remaining}")

    return update, bar


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} exists and is not a directory")
    try:
        entries = [p.name for p in out.iterdir()] if out.is_dir() else []
    except OSError as err:
        raise SweepError(f"--out {out} cannot be read: {err.strerror or err}") from None
    if entries and PLAN_FILE not in entries and RUNS_DIR not in entries:
        raise SweepError(
            f"--out {out} is not empty and holds no sweep ({PLAN_FILE}); choose a new "
            "directory, or the directory of the sweep to resume"
        )


def _iter_local(tasks: list[RunTask]) -> Iterator[dict[str, Any]]:
    for task in tasks:
        yield execute(task)


def _iter_dask(client: Any, tasks: list[RunTask]) -> Iterator[dict[str, Any]]:
    from dask.distributed import as_completed

    futures = {client.submit(execute, t, pure=False): t for t in tasks}
    try:
        for fut in as_completed(list(futures)):
            task = futures[fut]
            if fut.cancelled():  # not the run's fault: left undone, redone on resume
                log.warning("run %s was cancelled by the cluster", task.run_id)
                continue
            try:
                rec = fut.result()
            except Exception as err:  # the worker died (KilledWorker) or similar
                rec = _failed_record(task, err)
            fut.release()
            yield rec
    finally:
        client.cancel([f for f in futures if not f.done()])


def _connect(scheduler: Any, workers: int | None) -> tuple[Any, list[Any], str]:
    """A dask Client, the objects to close afterwards, and a description."""
    from dask.distributed import Client, LocalCluster

    if scheduler is None:
        n = workers if workers is not None else _cpu_count()
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # a free port: never "8787 already in use"
            silence_logs=logging.ERROR,
            env={"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"},
        )
        client = Client(cluster)
        return client, [client, cluster], f"local cluster, {n} worker processes"
    if isinstance(scheduler, str):
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as err:
            raise SweepError(f"--scheduler {scheduler}: cannot connect: {err}") from None
        n = len(client.scheduler_info().get("workers", {}))
        return client, [client], f"cluster at {scheduler}, {n} workers"
    return scheduler, [], f"given client {scheduler}"  # a dask.distributed.Client


@contextlib.contextmanager
def _quiet_distributed() -> Iterator[None]:
    """Keep dask.distributed's INFO lines (cluster start and stop, every worker) and its
    load warnings off the terminal while a sweep runs; errors still show."""
    import distributed  # noqa: F401  (it configures its loggers when first imported)

    dlog = logging.getLogger("distributed")
    level = dlog.level
    dlog.setLevel(logging.ERROR)
    try:
        yield
    finally:
        dlog.setLevel(level)


def _close_all(closers: list[Any]) -> None:
    for obj in closers:
        try:
            obj.close()
        except Exception:  # pragma: no cover - shutdown noise
            log.debug("error while closing %s", obj, exc_info=True)


def run_sweep(
    sweep_file: str | Path | dict[str, Any] | SweepSpec,
    out: str | Path,
    scheduler: Any = None,
    workers: int | None = None,
    keep_results: bool = False,
    retry_failed: bool = False,
    progress: bool | Callable[[SweepProgress], None] = False,
) -> SweepOutcome:
    """Run (or resume) a sweep into `out`; see `sweep` for the arguments."""
    t0 = time.perf_counter()
    if isinstance(sweep_file, SweepSpec):
        spec, root = sweep_file, Path.cwd()
    elif isinstance(sweep_file, dict):
        spec, root = parse_sweep(sweep_file), Path.cwd()
    else:
        spec, root = load_sweep(sweep_file)
    if workers is not None and workers < 1:
        raise SweepError(f"workers must be >= 1, got {workers}")
    if workers is not None and scheduler is not None:
        raise SweepError("workers applies to the local cluster only; not with a scheduler")
    out = Path(out)
    _check_out(out)
    plan = make_plan(spec, root)
    plan_json = plan.to_json()
    runs_dir = out / RUNS_DIR
    records = read_records(out) if runs_dir.is_dir() else {}
    planned = {r for r, _, _ in plan.runs}
    records = {k: v for k, v in records.items() if k in planned}
    if retry_failed:
        records = {k: v for k, v in records.items() if v.get("status") == "ok"}
    result_root = (out / RESULTS_DIR).resolve()
    todo = [
        RunTask(
            rid,
            c,
            seed,
            plan.scenarios[c],
            spec.curve_step,
            str(result_root / rid) if keep_results else None,
        )
        for rid, c, seed in plan.runs
        if rid not in records
    ]
    prog = SweepProgress(total=len(plan.runs), reused=len(records))
    bar = None
    callback: Callable[[SweepProgress], None] | None = None
    if progress is True:
        callback, bar = _tqdm_progress(prog.total, prog.reused)
        callback(prog)
    elif callable(progress):
        callback = progress

    description = "synchronous (in this process)" if todo else "nothing left to run"
    started = False
    try:
        with contextlib.ExitStack() as stack:
            if bar is not None:
                stack.callback(bar.close)
            client = None
            if todo and scheduler != "synchronous":
                stack.enter_context(_quiet_distributed())
                client, closers, description = _connect(scheduler, workers)
                stack.callback(_close_all, closers)
            # everything is checked: from here on the directory is written
            runs_dir.mkdir(parents=True, exist_ok=True)
            _write_json(out / PLAN_FILE, plan_json)
            started = True
            log.info("%d runs planned, %d already done; %s", prog.total, prog.reused, description)
            stream = _iter_dask(client, todo) if client is not None else _iter_local(todo)
            last_table = time.perf_counter()
            for rec in stream:
                _write_json(runs_dir / f"{rec['run_id']}.json", rec)
                records[rec["run_id"]] = rec
                if rec["status"] == "ok":
                    prog.ok += 1
                else:
                    prog.failed += 1
                    log.info("run %s failed: %s", rec["run_id"], rec["error"])
                if callback is not None:
                    callback(prog)
                if time.perf_counter() - last_table > TABLE_EVERY_S:
                    write_tables(out, *build_tables(plan_json, records))
                    last_table = time.perf_counter()
    finally:
        if started:  # also after an interruption: the table of the runs done so far
            table, curves = build_tables(plan_json, records)
            written = write_tables(out, table, curves)
    failed = int((table["status"] == "failed").sum()) if len(table) else 0
    return SweepOutcome(
        out,
        table,
        written,
        prog.total,
        prog.ok + prog.failed,
        prog.reused,
        failed,
        time.perf_counter() - t0,
        description,
        records,
    )


def sweep(
    sweep_file: str | Path | dict[str, Any],
    out: str | Path,
    scheduler: Any = None,
    workers: int | None = None,
    keep_results: bool = False,
    retry_failed: bool = False,
    progress: bool | Callable[[SweepProgress], None] = False,
) -> pd.DataFrame:
    """Run a parameter sweep and return its table, one row per run (docs/sweeps.md).

    sweep_file: a sweep TOML file, or the same content as a dict (paths relative to the
    current directory). out: output directory (new, or a sweep's to resume: runs recorded there
    are not run again). scheduler: None starts a local dask.distributed cluster of `workers`
    processes (default: one per CPU); an address such as "tcp://10.0.0.5:8786" or a
    dask.distributed.Client uses an existing cluster; "synchronous" runs in this process.
    keep_results: also save each run's result.nc under out/results/<run_id>/.
    retry_failed: run again the runs recorded as failed. progress: True for a progress bar on
    stderr, or a callable given a `SweepProgress` after every run.
    """
    outcome = run_sweep(sweep_file, out, scheduler, workers, keep_results, retry_failed, progress)
    table: pd.DataFrame = outcome.table
    table.attrs["sweep"] = {
        "executed": outcome.executed,
        "reused": outcome.reused,
        "failed": outcome.failed,
        "wall_time_s": outcome.wall_time_s,
    }
    return table


def sweep_report(out: str | Path) -> list[Path]:
    """Figures and a markdown table of a sweep's results into out/report/ (docs/sweeps.md)."""
    from .sweep_report import make_report

    return make_report(Path(out))


def load_sweep_dir(out: str | Path) -> tuple[dict[str, Any], Any, Any]:
    """(plan, results table, curves table) of a sweep directory; the tables are rebuilt from
    the run records when they are missing."""
    import pandas as pd

    out = Path(out)
    if not (out / PLAN_FILE).is_file():
        raise SweepError(f"{out} is not a sweep directory (no {PLAN_FILE})")
    try:
        plan_json = json.loads((out / PLAN_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise SweepError(f"{out / PLAN_FILE} cannot be read: {err}") from None
    if (out / TABLE_PARQUET).is_file() and (out / CURVES_FILE).is_file():
        return plan_json, pd.read_parquet(out / TABLE_PARQUET), pd.read_parquet(out / CURVES_FILE)
    table, curves = build_tables(plan_json, read_records(out))
    return plan_json, table, curves


def describe_configuration(keys: Sequence[str], config: dict[str, Any]) -> str:
    """'k_u=0.25, memory=own': the last part of each dotted key, unless that is ambiguous."""
    short = [k.rsplit(".", 1)[-1] for k in keys]
    names = [s if short.count(s) == 1 else k for s, k in zip(short, keys, strict=True)]
    return ", ".join(f"{n}={config[k]}" for n, k in zip(names, keys, strict=True)) or "all runs"


__all__ = [
    "SweepError",
    "SweepOutcome",
    "SweepProgress",
    "SweepSpec",
    "load_sweep",
    "load_sweep_dir",
    "make_plan",
    "parse_sweep",
    "run_sweep",
    "sweep",
    "sweep_report",
]
