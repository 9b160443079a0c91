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

This module plans and runs; the sweep file's schema and validation live in `sweep_spec`, the
run records and tables in `sweep_store`.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import logging
import math
import os
import shutil
import signal
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Collection, Iterator
from concurrent.futures import CancelledError
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..config.scenario import (
    ScenarioError,
    apply_overrides,
    read_scenario_dict,
    scenario_from_dict,
    set_dotted,
    split_key,
)
from ..config.sweep_spec import SweepError, SweepSpec, check_run_count, load_sweep, parse_sweep
from ..io.outdir import OutdirError, lock_outdir
from ..io.sweep_store import (
    CURVES_FILE,
    PLAN_FILE,
    RESULTS_DIR,
    RUNS_DIR,
    TABLE_CSV,
    TABLE_PARQUET,
    _write_json,
    build_tables,
    describe_configuration,
    is_done,
    load_sweep_dir,
    read_records,
    write_tables,
)
from ..io.sweep_store import one_line as _one_line
from . import deadline
from .sweep_report import make_report

if TYPE_CHECKING:
    import pandas as pd

log = logging.getLogger("anisocov.sweep")

TABLE_EVERY_S = 60.0  # while a sweep runs, the table is rewritten at most this often
WORKER_TIMEOUT_S = 60.0  # a cluster without workers for this long stops the sweep
IN_FLIGHT = 1024  # runs submitted to a cluster at a time (the rest wait in the plan)
POLL_S = 1.0  # how often a waiting sweep checks on its cluster
CLOSE_TIMEOUT_S = 10.0
WORKERS_PER_CPU = 4  # the largest local cluster: this many worker processes per CPU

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
    keys = split_key(dotted)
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
    """What a worker needs for one run (small, picklable). timeout: the run's wall-time limit
    [s] (`--run-timeout`; None: none), see `execute_limited`; trust_code: the run may import
    code its scenario names (`--trust-code`)."""

    run_id: str
    config: int
    seed: int
    scenario: dict[str, Any]
    curve_step: float
    result_dir: str | None = None
    timeout: float | None = None
    trust_code: bool = False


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
    from ..sim.simulation import Simulation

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
        sim = Simulation(scn, task.seed, trust_code=task.trust_code)
        result = sim.run()
        if sim.interrupted:  # Ctrl-C (or SIGTERM) in this process: no record, the sweep stops
            raise _RunInterrupted(getattr(sim, "stop_signal", None) or signal.SIGINT)
        if not result.summary.get("complete"):
            t = result.summary.get("t_final")
            raise RuntimeError(f"the run stopped at t = {t} s, before its final time")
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


class _RunInterrupted(KeyboardInterrupt):
    """A run in this process stopped by a signal (SIGINT or SIGTERM) before its final time."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    def __reduce__(self) -> tuple[type[_RunInterrupted], tuple[int]]:  # from a child process
        return type(self), (self.signum,)


def _failed_record(task: RunTask, err: BaseException) -> dict[str, Any]:
    """The record of a run whose task itself failed (a worker died, a pickling error, a run
    stopped at its time limit)."""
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


class RunTimeoutError(Exception):
    """A run that did not finish within its time limit (`--run-timeout`); it was killed."""


class RunProcessError(Exception):
    """The process of a run under a time limit could not start, or ended without its record."""


_CHILD_PRELOAD = ("anisocov.study.sweep", "anisocov.sim.simulation", "anisocov.sim.result")
"""What a run's child process imports before the clock of its first run starts."""


def execute_limited(task: RunTask) -> dict[str, Any]:
    """`execute(task)` in a child process of this thread, killed when it takes longer than
    `task.timeout` seconds (`deadline.call`: a run stuck inside one step cannot be stopped in
    the process that runs it). A run over its limit, or whose process died, is recorded as
    failed with its reason; the record of any other run is the one `execute` gives, bit for
    bit. Never raises for a failing run."""
    assert task.timeout is not None
    started = time.perf_counter()
    try:
        rec: dict[str, Any] = deadline.call(execute, task, task.timeout, _CHILD_PRELOAD)
        return rec
    except deadline.DeadlineExceeded as stop:
        err: Exception = RunTimeoutError(f"run timed out after {task.timeout:g} s (--run-timeout)")
        pid = stop.pid
    except deadline.ChildFailed as stop:
        err, pid = RunProcessError(f"the run's process {stop}"), stop.pid
    rec = _failed_record(task, err)
    rec.update(host=socket.gethostname(), pid=pid, elapsed_s=time.perf_counter() - started)
    log.info("run %s failed: %s", task.run_id, rec["error"])
    return rec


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


class _Stopped(Exception):
    """The cluster cannot go on (scheduler lost, no workers): the runs left are not run."""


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


def check_workers(workers: int | None) -> None:
    """Refuse a local cluster size that is not 1 ... WORKERS_PER_CPU x the CPUs this process
    may use: every worker is a process that runs one run at a time, so more than a few per
    CPU only divides the same CPUs (and adds a process's memory each)."""
    if workers is None:
        return
    cpus = _cpu_count()
    most = WORKERS_PER_CPU * cpus
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= most:
        raise SweepError(
            f"--workers must be an integer from 1 to {most} ({WORKERS_PER_CPU} per CPU; "
            f"{cpus} CPUs here), got {workers!r}"
        )


def check_run_timeout(run_timeout: float | None) -> float | None:
    """None (no limit), or a finite number of seconds > 0 (as a float)."""
    if run_timeout is None:
        return None
    if (
        isinstance(run_timeout, bool)
        or not isinstance(run_timeout, int | float)
        or not 0 < run_timeout < math.inf
    ):
        raise SweepError(
            f"--run-timeout must be a finite number of seconds > 0, got {run_timeout!r}"
        )
    if os.name != "posix":  # pragma: no cover - deadline needs select on pipes, process groups
        raise SweepError("--run-timeout needs a POSIX system (Linux, macOS)")
    return float(run_timeout)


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


def _iter_local(tasks: list[RunTask]) -> Iterator[dict[str, Any]]:
    for task in tasks:
        yield execute(task) if task.timeout is None else execute_limited(task)


def _n_workers(client: Any) -> int:
    return len(client.nthreads())


def _iter_dask(
    client: Any, tasks: list[RunTask], worker_timeout: float
) -> Iterator[dict[str, Any]]:
    """Records of `tasks` run on the cluster, as they finish. At most IN_FLIGHT tasks are
    submitted at a time (a long plan streams). Raises _Stopped when the scheduler is lost or
    the cluster has had no worker for `worker_timeout` seconds."""
    from distributed import wait

    queue = iter(tasks)
    pending: dict[Any, RunTask] = {}
    idle_since: float | None = None

    def submit() -> None:
        for task in itertools.islice(queue, max(0, IN_FLIGHT - len(pending))):
            run = execute if task.timeout is None else execute_limited
            pending[client.submit(run, task, pure=False)] = task

    try:
        submit()
        while pending:
            try:
                done, _ = wait(list(pending), timeout=POLL_S, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            except CancelledError:  # FuturesCancelledError: the scheduler is gone
                done = {f for f in pending if f.done()}
            lost = False
            for fut in done:
                task = pending.pop(fut)
                if fut.cancelled():  # not the run's fault: left undone, redone on resume
                    log.info("run %s was cancelled by the cluster", task.run_id)
                    lost = True
                    continue
                try:
                    rec = fut.result()
                except Exception as err:  # the worker died (KilledWorker) or similar
                    rec = _failed_record(task, err)
                fut.release()
                yield rec
            if client.status != "running":
                raise _Stopped("lost the connection to the scheduler")
            if lost:
                raise _Stopped("the cluster cancelled runs (scheduler restarted or lost?)")
            if not done:
                now = time.monotonic()
                if _n_workers(client):
                    idle_since = None
                elif idle_since is None:
                    idle_since = now
                elif now - idle_since > worker_timeout:
                    raise _Stopped(
                        f"the cluster has had no workers for {worker_timeout:g} s "
                        "(--worker-timeout)"
                    )
            submit()
    finally:
        if pending and client.status == "running":
            with contextlib.suppress(Exception):
                client.cancel(list(pending))


def _wait_for_workers(client: Any, where: str, worker_timeout: float) -> int:
    try:
        client.wait_for_workers(1, timeout=worker_timeout)
    except TimeoutError:
        raise SweepError(
            f"{where}: no worker joined the cluster within {worker_timeout:g} s; start workers "
            "(`dask worker ADDRESS`) or wait longer with --worker-timeout"
        ) from None
    return _n_workers(client)


# Ctrl-C in a terminal reaches the local workers too: they leave it to this process, which
# records what is done and closes the cluster (a worker would die with a traceback).
_WORKER_IGNORES_SIGINT = """
import signal, threading
if threading.current_thread() is threading.main_thread():
    signal.signal(signal.SIGINT, signal.SIG_IGN)
"""


def _connect(
    scheduler: Any, workers: int | None, worker_timeout: float
) -> tuple[Any, list[Any], str]:
    """A dask Client with at least one worker, the objects to close afterwards, and a
    description."""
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
            preload=[_WORKER_IGNORES_SIGINT],
        )
        client = Client(cluster)
        return client, [client, cluster], f"local cluster, {n} worker processes"
    if isinstance(scheduler, str):
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as err:
            raise SweepError(f"--scheduler {scheduler}: cannot connect: {err}") from None
        try:
            n = _wait_for_workers(client, f"--scheduler {scheduler}", worker_timeout)
        except BaseException:
            _close_all([client])
            raise
        return client, [client], f"cluster at {scheduler}, {n} workers"
    _wait_for_workers(scheduler, "the given client", worker_timeout)  # a dask Client
    return scheduler, [], f"given client {scheduler}"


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
        if dlog.level == logging.ERROR:  # not silenced by _close_all: a lost client may
            dlog.setLevel(level)  # still log its failed reconnection after this


def _silence_distributed() -> None:
    """After the scheduler is lost: the client's failed reconnection and close log tracebacks
    from its own thread, also after close() returns; the sweep has said what happened."""
    names = [n for n in logging.root.manager.loggerDict if n.split(".")[0] == "distributed"]
    for name in ["distributed", *names]:
        logging.getLogger(name).setLevel(logging.CRITICAL)


def _close_all(closers: list[Any]) -> None:
    from dask.distributed import Client

    for obj in closers:
        try:
            if isinstance(obj, Client) and obj.status != "running":
                # a client that lost its scheduler: no waiting, no reconnection tracebacks
                _silence_distributed()
                obj.close(timeout=1)
            else:
                obj.close(timeout=CLOSE_TIMEOUT_S)
        except Exception:  # pragma: no cover - shutdown noise
            log.debug("error while closing %s", obj, exc_info=True)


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
    _check_trust(plan, trust_code)
    plan_json = plan.to_json()
    replace = _replaces_a_sweep(out, plan_json, overwrite)
    with contextlib.ExitStack() as held:
        if not _locked:
            hold_out(out, held)
        return _run_plan(
            t0, spec, plan, plan_json, out, replace, scheduler, workers, keep_results,
            retry_failed, progress, worker_timeout, timeout, trust_code,
        )  # fmt: skip


def _check_trust(plan: Plan, trust_code: bool) -> None:
    """SweepError (one line) when a configuration names code to run and the user did not pass
    `trust_code` (`--trust-code`): nothing is imported or written."""
    from ..policies import TRUST_HINT, named_code

    if trust_code:
        return
    for c, data in enumerate(plan.scenarios):
        code = named_code(data)
        if code:
            raise SweepError(f"configuration {c}: {'; '.join(code)}: {TRUST_HINT}")


def _run_plan(
    t0: float,
    spec: SweepSpec,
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
    runs_dir = out / RUNS_DIR
    records = {} if replace else read_records(out)
    planned = {r for r, _, _ in plan.runs}
    records = {k: v for k, v in records.items() if k in planned and is_done(v)}
    if retry_failed:
        records = {k: v for k, v in records.items() if v.get("status") == "ok"}
    result_root = (out / RESULTS_DIR).resolve()
    kept = _kept_seeds(keep_results)
    todo = [
        RunTask(
            rid,
            c,
            seed,
            plan.scenarios[c],
            spec.curve_step,
            str(result_root / rid) if kept is None or seed in kept else None,
            run_timeout,
            trust_code,
        )
        for rid, c, seed in plan.runs
        if rid not in records
    ]
    prog = SweepProgress(total=len(plan.runs), reused=len(records))
    callback: Callable[[SweepProgress], None] | None = progress if callable(progress) else None
    description = "synchronous (in this process)" if todo else "nothing left to run"
    started = interrupted = False
    stopped = ""
    cause: BaseException | None = None
    table: Any = None
    written: list[Path] = []
    try:
        with contextlib.ExitStack() as stack:
            client = None
            if todo and scheduler != "synchronous":
                stack.enter_context(_quiet_distributed())
                client, closers, description = _connect(scheduler, workers, worker_timeout)
                stack.callback(_close_all, closers)
            elif todo and run_timeout is not None:  # the runs' child process ends with the sweep
                stack.callback(deadline.close_child)
            if progress is True:  # after the cluster is up: a failed start prints one line
                callback, bar = _tqdm_progress(prog.total, prog.reused)
                stack.callback(bar.close)
                callback(prog)
            # everything is checked: from here on the directory is written
            if replace:
                _clear_sweep(out)
                runs_dir.mkdir()
            _write_json(out / PLAN_FILE, plan_json)
            started = True
            log.info("%d runs planned, %d already done; %s", prog.total, prog.reused, description)
            stream = (
                _iter_dask(client, todo, worker_timeout)
                if client is not None
                else _iter_local(todo)
            )
            last_table = time.perf_counter()
            try:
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
            except _Stopped as err:
                stopped = str(err)
            except OSError as err:
                stopped = f"cannot write into {out}: {err.strerror or err}"
    except KeyboardInterrupt as err:
        if not started:
            raise
        interrupted = True
        stopped = "interrupted"
        cause = err
    finally:
        if started:  # also after an interruption: the table of the runs done so far
            table, curves = build_tables(plan_json, records)
            try:
                written = write_tables(out, table, curves)
            except OSError as err:
                stopped = stopped or f"cannot write the tables into {out}: {err.strerror or err}"
    failed = int((table["status"] == "failed").sum()) if len(table) else 0
    outcome = SweepOutcome(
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
        stopped,
        interrupted,
    )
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
