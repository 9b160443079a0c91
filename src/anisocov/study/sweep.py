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
died) becomes a row with status "failed" and its error; the other runs go on. A run cut short
(Ctrl-C, SIGTERM) is never recorded; a lost scheduler or a cluster without workers stops the
sweep, and every run is accounted for: planned = ok + failed + not run (`SweepOutcome`).

This module runs a sweep into its directory and accounts for every run. The pieces: the sweep
file's schema and validation in `config.sweep_spec`, the plan in `sweep_plan`, one run (here,
or in a child process under a time limit) in `sweep_runs`, the cluster in `sweep_dask`, the
run records and tables in `io.sweep_store`, the report in `sweep_report`.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..config.sweep_spec import SweepError, SweepSpec, check_run_count, load_sweep, parse_sweep
from ..io.outdir import OutdirError, lock_outdir
from ..io.sweep_store import (
    CURVES_FILE,
    PLAN_FILE,
    RESULTS_DIR,
    RUNS_DIR,
    TABLE_CSV,
    TABLE_PARQUET,
    build_tables,
    describe_configuration,
    is_done,
    load_sweep_dir,
    read_records,
    write_json,
    write_tables,
)
from . import deadline, sweep_dask
from .sweep_dask import WORKER_TIMEOUT_S, Stopped, check_workers
from .sweep_plan import Plan, check_trust, make_plan
from .sweep_report import make_report
from .sweep_runs import RunTask, check_run_timeout, run_locally

if TYPE_CHECKING:
    import pandas as pd

log = logging.getLogger("anisocov.sweep")

TABLE_EVERY_S = 60.0  # while a sweep runs, the table is rewritten at most this often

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
    """What `run_sweep` did: the table, and how many runs ran now, were found done, or were not
    run (total = ok + failed + not_run; `stopped` says why runs were not run)."""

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
    stopped: str = ""
    interrupted: bool = False

    @property
    def ok(self) -> int:
        return len(self.table) - self.failed

    @property
    def not_run(self) -> int:
        return self.total - len(self.table)

    def account(self) -> str:
        """'6 runs: 1 ok, 0 failed, 5 not run'."""
        return f"{self.total} runs: {self.ok} ok, {self.failed} failed, {self.not_run} not run"


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM during a run in this process: `signum`) stopped a sweep; `outcome`
    holds the table of the runs done and the account. The runs not run are run by the same
    call again (resume); the exception that stopped it is the __cause__."""

    def __init__(self, outcome: SweepOutcome, signum: int = signal.SIGINT) -> None:
        super().__init__(f"sweep interrupted: {outcome.account()}")
        self.outcome = outcome
        self.signum = signum


def _tqdm_progress(total: int, initial: int) -> tuple[Callable[[SweepProgress], None], Any]:
    """The sweep's bar on stderr: tqdm on a terminal, else a plain line every few percent
    (`study.progress`)."""
    from .progress import progress_bar

    bar = progress_bar(
        total, "sweep", "run", sys.stderr, initial=initial, dynamic_ncols=True, smoothing=0.05
    )

    def update(p: SweepProgress) -> None:
        bar.update(p.done - bar.n)
        bar.set_postfix_str(f"ok {p.ok + p.reused}, failed {p.failed}, remaining {p.remaining}")

    return update, bar


def _to_stderr(line: str) -> None:
    """A note for the person at the terminal (with the progress bar), not a result."""
    print(line, file=sys.stderr, flush=True)


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} exists and is not a directory")
    try:  # the lock of the process that writes into it is not a file of a sweep
        entries = [p.name for p in out.iterdir()] if out.is_dir() else []
        entries = [name for name in entries if not name.startswith(".anisocov")]
    except OSError as err:
        raise SweepError(f"--out {out} cannot be read: {err.strerror or err}") from None
    if entries and PLAN_FILE not in entries and RUNS_DIR not in entries:
        raise SweepError(
            f"--out {out} is not empty and holds no sweep ({PLAN_FILE}); choose a new "
            "directory, or the directory of the sweep to resume"
        )


def _replaces_a_sweep(out: Path, plan_json: dict[str, Any], overwrite: bool) -> bool:
    """Whether `out` holds a sweep to replace (overwrite). A sweep there is continued when
    this plan has every one of its runs (the same sweep, or one with more seeds or values);
    any other is refused without --overwrite."""
    path = out / PLAN_FILE
    if not path.is_file():
        return overwrite and (out / RUNS_DIR).is_dir()
    if overwrite:
        return True
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
        old_runs = {r["run_id"] for r in old["runs"]}
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise SweepError(
            f"{path} cannot be read ({type(err).__name__}); choose a new --out, or give "
            "--overwrite to replace that sweep"
        ) from None
    missing = old_runs - {r["run_id"] for r in plan_json["runs"]}
    if missing:
        raise SweepError(
            f"--out {out} holds another sweep: {len(missing)} of its {len(old_runs)} runs are "
            "not in this plan (a different sweep file, base scenario or `set`); choose a new "
            "--out, or give --overwrite to replace that sweep and its records"
        )
    return False


def _clear_sweep(out: Path) -> None:
    """Remove the sweep in `out` (its plan, records, tables, results and report) and nothing
    else."""
    for name in (RUNS_DIR, RESULTS_DIR, "report"):
        if (out / name).is_dir():
            shutil.rmtree(out / name)
    for name in (PLAN_FILE, TABLE_PARQUET, TABLE_CSV, CURVES_FILE):
        (out / name).unlink(missing_ok=True)


def _make_out(out: Path) -> None:
    """Create out/runs and prove it writable (a probe file), before any run is computed or a
    cluster started (`hold_out` removes what it made when the sweep does not start)."""
    try:
        (out / RUNS_DIR).mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out / RUNS_DIR, prefix=".probe-", suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise SweepError(f"--out {out} is not writable: {err.strerror or err}") from None


def _remove_empty(dirs: list[Path]) -> None:
    for d in dirs:
        with contextlib.suppress(OSError):
            d.rmdir()


def _kept_seeds(keep_results: bool | Collection[int]) -> frozenset[int] | None:
    """The seeds whose result.nc is kept: None for every seed (True), none for False, or the
    seeds given (compare keeps seed 0's for its trajectory panels)."""
    if keep_results is True:
        return None
    if keep_results is False:
        return frozenset()
    return frozenset(int(s) for s in keep_results)


def hold_out(out: Path, stack: contextlib.ExitStack) -> None:
    """Lock `out` until `stack` closes, as `anisocov run` locks its --out
    (`outdir.lock_outdir`): a second sweep or compare into the same directory, while this one
    holds it, is refused (SweepError, one line) instead of writing the same records and tables
    at the same time. The directories made here and empty when the stack closes (a start that
    was refused or failed) are removed again."""
    _check_out(out)
    created = [p for p in [out / RUNS_DIR, out, *out.parents] if not p.exists()]
    stack.callback(_remove_empty, created)  # runs after the lock's release: out is then empty
    try:
        lock_outdir(out, stack)
    except OutdirError as err:
        raise SweepError(str(err)) from None


def run_sweep(
    sweep_file: str | Path | dict[str, Any] | SweepSpec,
    out: str | Path,
    scheduler: Any = None,
    workers: int | None = None,
    keep_results: bool | Collection[int] = False,
    retry_failed: bool = False,
    progress: bool | Callable[[SweepProgress], None] = False,
    overwrite: bool = False,
    worker_timeout: float = WORKER_TIMEOUT_S,
    run_timeout: float | None = None,
    trust_code: bool = False,
    *,
    _locked: bool = False,
) -> SweepOutcome:
    """Run (or resume) a sweep into `out`; see `sweep` for the arguments. Raises
    SweepInterrupted (a KeyboardInterrupt) after Ctrl-C, with the account. `_locked`: the
    caller holds the lock of `out` (`hold_out`; compare holds it over its own files too)."""
    t0 = time.perf_counter()
    if isinstance(sweep_file, SweepSpec):
        spec, root = sweep_file, Path.cwd()
        check_run_count(spec)
    elif isinstance(sweep_file, dict):
        spec, root = parse_sweep(sweep_file), Path.cwd()
    else:
        spec, root = load_sweep(sweep_file)
    check_workers(workers)
    if workers is not None and scheduler is not None:
        raise SweepError("workers applies to the local cluster only; not with a scheduler")
    if not 0 < worker_timeout < math.inf:
        raise SweepError(
            f"worker timeout must be a positive number of seconds, got {worker_timeout}"
        )
    timeout = check_run_timeout(run_timeout)
    out = Path(out)
    _check_out(out)
    plan = make_plan(spec, root)
    check_trust(plan, trust_code)
    plan_json = plan.to_json()
    replace = _replaces_a_sweep(out, plan_json, overwrite)
    with contextlib.ExitStack() as held:
        if not _locked:
            hold_out(out, held)
        return _run_plan(
            t0, plan, plan_json, out, replace, scheduler, workers, keep_results,
            retry_failed, progress, worker_timeout, timeout, trust_code,
        )  # fmt: skip


def _tasks(
    plan: Plan,
    records: dict[str, dict[str, Any]],
    result_root: Path,
    keep_results: bool | Collection[int],
    run_timeout: float | None,
    trust_code: bool,
) -> list[RunTask]:
    """The runs of the plan not in `records`, as tasks (in table order)."""
    kept = _kept_seeds(keep_results)
    return [
        RunTask(
            rid,
            c,
            seed,
            plan.scenarios[c],
            plan.spec.curve_step,
            str(result_root / rid) if kept is None or seed in kept else None,
            run_timeout,
            trust_code,
        )
        for rid, c, seed in plan.runs
        if rid not in records
    ]


@dataclass
class _Recorder:
    """The records of a sweep as its runs finish: each written to runs/<run_id>.json at once,
    counted in `prog` (and given to `callback`), the tables rewritten every TABLE_EVERY_S."""

    out: Path
    plan_json: dict[str, Any]
    records: dict[str, dict[str, Any]]
    prog: SweepProgress
    callback: Callable[[SweepProgress], None] | None = None

    def take(self, stream: Iterator[dict[str, Any]]) -> str:
        """Record every record of `stream`; why the stream stopped early ("" when it did not)."""
        last_table = time.perf_counter()
        try:
            for rec in stream:
                write_json(self.out / RUNS_DIR / f"{rec['run_id']}.json", rec)
                self.records[rec["run_id"]] = rec
                if rec["status"] == "ok":
                    self.prog.ok += 1
                else:
                    self.prog.failed += 1
                    log.info("run %s failed: %s", rec["run_id"], rec["error"])
                if self.callback is not None:
                    self.callback(self.prog)
                if time.perf_counter() - last_table > TABLE_EVERY_S:
                    write_tables(self.out, *build_tables(self.plan_json, self.records))
                    last_table = time.perf_counter()
        except Stopped as err:
            return str(err)
        except OSError as err:
            return f"cannot write into {self.out}: {err.strerror or err}"
        return ""

    def tables(self, stopped: str) -> tuple[Any, list[Path], str]:
        """The table of the records (written as results.parquet, .csv and curves.parquet),
        the paths written, and `stopped` or why the tables could not be written."""
        table, curves = build_tables(self.plan_json, self.records)
        try:
            written = write_tables(self.out, table, curves)
        except OSError as err:
            written = []
            stopped = stopped or f"cannot write the tables into {self.out}: {err.strerror or err}"
        return table, written, stopped


def _start_runs(
    stack: contextlib.ExitStack,
    todo: list[RunTask],
    scheduler: Any,
    workers: int | None,
    worker_timeout: float,
    run_timeout: float | None,
    announce: Callable[[str], None] | None = None,
) -> tuple[Iterator[dict[str, Any]], str]:
    """The stream of the records of `todo` and a description of where they run: a cluster
    (connected now; closed when `stack` closes) or this process. On a cluster, `announce`
    (if given) is handed the line naming its dashboard's address, as soon as it is up."""
    description = "synchronous (in this process)" if todo else "nothing left to run"
    if todo and scheduler != "synchronous":
        stack.enter_context(sweep_dask.quiet_distributed())
        client, closers, description = sweep_dask.connect(scheduler, workers, worker_timeout)
        stack.callback(sweep_dask.close_all, closers)
        link = sweep_dask.dashboard_link(client)
        if announce is not None and link is not None:
            announce(f"anisocov: Dask dashboard ({description}): {link}")
        return sweep_dask.run_on_cluster(client, todo, worker_timeout), description
    if todo and run_timeout is not None:  # the runs' child process ends with the sweep
        stack.callback(deadline.close_child)
    return run_locally(todo), description


def _run_plan(
    t0: float,
    plan: Plan,
    plan_json: dict[str, Any],
    out: Path,
    replace: bool,
    scheduler: Any,
    workers: int | None,
    keep_results: bool | Collection[int],
    retry_failed: bool,
    progress: bool | Callable[[SweepProgress], None],
    worker_timeout: float,
    run_timeout: float | None,
    trust_code: bool = False,
) -> SweepOutcome:
    """`run_sweep` once everything is checked and `out` is held."""
    _make_out(out)  # fails here, before anything runs, when out is not writable
    records = {} if replace else read_records(out)
    planned = {r for r, _, _ in plan.runs}
    records = {k: v for k, v in records.items() if k in planned and is_done(v)}
    if retry_failed:
        records = {k: v for k, v in records.items() if v.get("status") == "ok"}
    result_root = (out / RESULTS_DIR).resolve()
    todo = _tasks(plan, records, result_root, keep_results, run_timeout, trust_code)
    prog = SweepProgress(total=len(plan.runs), reused=len(records))
    recorder = _Recorder(out, plan_json, records, prog, progress if callable(progress) else None)
    started = interrupted = False
    stopped = ""
    cause: BaseException | None = None
    table: Any = None
    written: list[Path] = []
    try:
        with contextlib.ExitStack() as stack:
            stream, description = _start_runs(
                stack, todo, scheduler, workers, worker_timeout, run_timeout,
                _to_stderr if progress is True else None,
            )  # fmt: skip
            if progress is True:  # after the cluster is up: a failed start prints one line
                recorder.callback, bar = _tqdm_progress(prog.total, prog.reused)
                stack.callback(bar.close)
                recorder.callback(prog)
            # everything is checked: from here on the directory is written
            if replace:
                _clear_sweep(out)
                (out / RUNS_DIR).mkdir()
            write_json(out / PLAN_FILE, plan_json)
            started = True
            log.info("%d runs planned, %d already done; %s", prog.total, prog.reused, description)
            stopped = recorder.take(stream)
    except KeyboardInterrupt as err:
        if not started:
            raise
        interrupted, stopped, cause = True, "interrupted", err
    finally:
        if started:  # also after an interruption: the table of the runs done so far
            table, written, stopped = recorder.tables(stopped)
    failed = int((table["status"] == "failed").sum()) if len(table) else 0
    outcome = SweepOutcome(
        out, table, written, prog.total, prog.ok + prog.failed, prog.reused, failed,
        time.perf_counter() - t0, description, records, stopped, interrupted,
    )  # fmt: skip
    if outcome.not_run and not stopped:  # pragma: no cover - every run is accounted for
        outcome.stopped = "runs left undone"
    if interrupted:
        raise SweepInterrupted(outcome, getattr(cause, "signum", signal.SIGINT)) from cause
    return outcome


def sweep(
    sweep_file: str | Path | dict[str, Any],
    out: str | Path,
    scheduler: Any = None,
    workers: int | None = None,
    keep_results: bool | Collection[int] = False,
    retry_failed: bool = False,
    progress: bool | Callable[[SweepProgress], None] = False,
    overwrite: bool = False,
    worker_timeout: float = WORKER_TIMEOUT_S,
    run_timeout: float | None = None,
    trust_code: bool = False,
) -> pd.DataFrame:
    """Run a parameter sweep and return its table, one row per run (docs/sweeps.md).

    sweep_file: a sweep TOML file, or the same content as a dict (paths relative to the
    current directory). out: output directory (new, or a sweep's to resume: runs recorded there
    are not run again). scheduler: None starts a local dask.distributed cluster of `workers`
    processes (default: one per CPU); an address such as "tcp://10.0.0.5:8786" or a
    dask.distributed.Client uses an existing cluster; "synchronous" runs in this process.
    keep_results: also save each run's result.nc under out/results/<run_id>/ (True), or only
    those of the seeds listed (a collection of seeds).
    retry_failed: run again the runs recorded as failed. progress: True for a progress bar on
    stderr, or a callable given a `SweepProgress` after every run. overwrite: replace a
    different sweep found in `out` (otherwise refused). worker_timeout: seconds to wait for a
    cluster's first worker, and that a cluster may go without workers, before the sweep stops.
    run_timeout: the most seconds of wall time one run may take (None: no limit); a run over
    it is killed (with a limit every run is done in a child process, `execute_limited`) and
    recorded as failed, "RunTimeoutError: run timed out after ... s (--run-timeout)".
    trust_code: the runs may import and run code their scenarios name (a "module:Class"
    policy, a learned model); without it such a sweep is refused before anything runs.

    The table has a row per run recorded; `table.attrs["sweep"]` counts them, and "not_run"
    with "stopped" (the reason) says what a lost cluster left undone. Ctrl-C raises
    SweepInterrupted (a KeyboardInterrupt) after recording the runs done.
    """
    outcome = run_sweep(
        sweep_file,
        out,
        scheduler,
        workers,
        keep_results,
        retry_failed,
        progress,
        overwrite,
        worker_timeout,
        run_timeout,
        trust_code,
    )
    if outcome.stopped:
        log.warning(
            "sweep stopped: %s; %s (the same call resumes)", outcome.stopped, outcome.account()
        )
    table: pd.DataFrame = outcome.table
    table.attrs["sweep"] = {
        "executed": outcome.executed,
        "reused": outcome.reused,
        "failed": outcome.failed,
        "not_run": outcome.not_run,
        "stopped": outcome.stopped,
        "wall_time_s": outcome.wall_time_s,
    }
    return table


def sweep_report(out: str | Path) -> list[Path]:
    """Figures and a markdown table of a sweep's results into out/report/ (docs/sweeps.md)."""
    return make_report(Path(out))


__all__ = [
    "SweepError",
    "SweepInterrupted",
    "SweepOutcome",
    "SweepProgress",
    "SweepSpec",
    "check_run_timeout",
    "check_workers",
    "describe_configuration",
    "load_sweep",
    "load_sweep_dir",
    "make_plan",
    "parse_sweep",
    "run_sweep",
    "sweep",
    "sweep_report",
]
