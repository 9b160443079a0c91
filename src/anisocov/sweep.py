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

This module plans and runs; the sweep file's schema and validation live in `sweep_spec`, the
run records and tables in `sweep_store`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import socket
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .scenario import (
    ScenarioError,
    apply_overrides,
    read_scenario_dict,
    scenario_from_dict,
    set_dotted,
)
from .sweep_spec import SweepError, SweepSpec, load_sweep, parse_sweep
from .sweep_store import (
    CURVES_FILE,
    PLAN_FILE,
    RESULTS_DIR,
    RUNS_DIR,
    TABLE_PARQUET,
    _write_json,
    build_tables,
    read_records,
    write_tables,
)

if TYPE_CHECKING:
    import pandas as pd

log = logging.getLogger("anisocov.sweep")

TABLE_EVERY_S = 60.0  # while a sweep runs, the table is rewritten at most this often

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
